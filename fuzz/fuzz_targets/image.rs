//! Image preprocessing with arbitrary geometry (width, height, stride, pixel format: sometimes any
//! `usize`), alpha mode, output size, background and normalization. Valid geometry must give a
//! CHW tensor of the right length with finite values; anything else a typed error. The Pillow
//! resize is also driven directly with arbitrary input and output sizes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tmnet_lite::preprocess::{image_to_tensor_with, resize_rgba_pil, AlphaMode};
use tmnet_lite::{ErrorKind, ImageView, ModelConfig, PixelFormat};
use tmnet_lite_fuzz::Input;

fuzz_target!(|data: &[u8]| {
    let mut inp = Input::new(data);
    let mode = inp.u8();
    let format = if mode & 1 == 0 { PixelFormat::Rgba8 } else { PixelFormat::Rgb8 };
    let alpha = if mode & 2 == 0 { AlphaMode::Straight } else { AlphaMode::Composite };
    let (width, height, stride) = if mode & 4 == 0 {
        let w = inp.u8() as usize % 64;
        let h = inp.u8() as usize % 64;
        (w, h, w * format.channels() + inp.u8() as usize % 9)
    } else {
        // Anything at all, including sizes whose products overflow.
        (inp.u64() as usize, inp.u64() as usize, inp.u64() as usize)
    };
    let size = 1 + inp.u8() as usize % 96;
    let mut cfg = ModelConfig::authors_svr();
    cfg.background = [inp.u8(), inp.u8(), inp.u8()];
    if mode & 8 != 0 {
        cfg.pixel_mean = Some([inp.f32_mixed(), inp.f32_mixed(), inp.f32_mixed()]);
    }
    if mode & 16 != 0 {
        let s = [inp.f32_mixed(), inp.f32_mixed(), inp.f32_mixed()];
        // As the config reader enforces: finite and positive.
        if s.iter().all(|v| v.is_finite() && *v > 1e-3) {
            cfg.pixel_std = Some(s);
        }
    }
    if let Some(m) = cfg.pixel_mean {
        if !m.iter().all(|v| v.is_finite()) {
            cfg.pixel_mean = None;
        }
    }
    let pixels = inp.rest();

    // The constructors must not overflow either.
    let _ = ImageView::rgba(pixels, width, height).validate();
    let _ = ImageView::rgb(pixels, width, height).validate();

    let view = ImageView { data: pixels, width, height, stride, format };
    match image_to_tensor_with(&view, size, &cfg, alpha) {
        Ok(t) => {
            assert!(view.validate().is_ok());
            assert_eq!(t.len(), 3 * size * size);
            // The config reader only requires finite means and positive stds, so extreme ones (a
            // mean of 1e38, a std of 1e-30) can overflow to infinity: that is the model's business
            // (the pipeline then fails with a typed error). Ordinary ones must give finite values.
            let ordinary = cfg.pixel_mean.is_none_or(|m| m.iter().all(|v| v.abs() <= 1e6))
                && cfg.pixel_std.is_none_or(|s| s.iter().all(|v| *v >= 1e-3));
            assert!(!ordinary || t.iter().all(|v| v.is_finite()), "non-finite model input");
        }
        Err(e) => {
            assert!(matches!(e.kind(), ErrorKind::InvalidImage | ErrorKind::LimitExceeded), "{e}");
            assert!(view.validate().is_err());
        }
    }

    // The resize on its own, for any consistent input and any output up to 200 x 200.
    if mode & 32 != 0 && width < 64 && height < 64 {
        let need = width * height * 4;
        if pixels.len() >= need {
            let ow = (stride % 200) + 1;
            let oh = ((stride / 200) % 200) + 1;
            let out = resize_rgba_pil(&pixels[..need], width, height, ow, oh);
            assert_eq!(out.len(), ow * oh * 4);
        }
    }
});
