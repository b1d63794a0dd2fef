//! Images of any geometry (stable-Rust property tests, run in CI): width, height and stride are
//! arbitrary `usize`s (products overflow), the buffer any length, the alpha mode and normalization
//! anything the config reader accepts. Valid geometry gives a CHW tensor of finite values; anything
//! else a typed error, before any allocation sized by the claimed geometry.

use proptest::prelude::*;
use tmnet_lite::preprocess::{image_to_tensor_with, resize_rgba_pil, AlphaMode, MAX_PIXELS};
use tmnet_lite::{ErrorKind, ImageView, ModelConfig, PixelFormat};

fn any_size() -> impl Strategy<Value = usize> {
    prop_oneof![0..80usize, Just(usize::MAX), Just(usize::MAX / 3), Just(1 << 30), Just(1 << 32), Just((1 << 13) + 1), any::<usize>()]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn any_geometry_is_a_tensor_or_a_typed_error(
        width in any_size(),
        height in any_size(),
        stride_extra in prop_oneof![0..8usize, any::<usize>()],
        rgb in any::<bool>(),
        composite in any::<bool>(),
        len in 0..20_000usize,
        size in 1..80usize,
        bg in any::<[u8; 3]>(),
        norm in prop::option::of(([-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0], [0.01f32..2.0, 0.01f32..2.0, 0.01f32..2.0])),
    ) {
        let data: Vec<u8> = (0..len).map(|i| (i * 131 % 251) as u8).collect();
        let format = if rgb { PixelFormat::Rgb8 } else { PixelFormat::Rgba8 };
        let stride = width.saturating_mul(format.channels()).saturating_add(stride_extra);
        let view = ImageView { data: &data, width, height, stride, format };
        let mut cfg = ModelConfig::authors_svr();
        cfg.background = bg;
        if let Some((m, s)) = norm {
            cfg.pixel_mean = Some(m);
            cfg.pixel_std = Some(s);
        }
        let mode = if composite { AlphaMode::Composite } else { AlphaMode::Straight };
        match image_to_tensor_with(&view, size, &cfg, mode) {
            Ok(t) => {
                prop_assert!(width * height <= MAX_PIXELS);
                prop_assert_eq!(t.len(), 3 * size * size);
                prop_assert!(t.iter().all(|v| v.is_finite()));
            }
            Err(e) => prop_assert!(matches!(e.kind(), ErrorKind::InvalidImage | ErrorKind::LimitExceeded), "{e}"),
        }
        // The packed constructors take any width without overflowing.
        let _ = ImageView::rgba(&data, width, height).validate();
        let _ = ImageView::rgb(&data, width, height).validate();
    }

    #[test]
    fn the_resize_takes_any_consistent_sizes(w in 0..40usize, h in 0..40usize, ow in 1..120usize, oh in 1..120usize, seed in any::<u8>()) {
        let px: Vec<u8> = (0..w * h * 4).map(|i| (i as u8).wrapping_mul(seed)).collect();
        prop_assert_eq!(resize_rgba_pil(&px, w, h, ow, oh).len(), ow * oh * 4);
    }
}

#[test]
fn widths_that_overflow_the_stride_are_errors() {
    // Regression: `ImageView::rgba(.., width, ..)` computed `width * 4` unchecked, a panic (a trap on
    // wasm32, where a JS width of 2^30 overflows a 32-bit usize) in builds with overflow checks.
    for w in [usize::MAX, usize::MAX / 4 + 1, 1 << 62] {
        let e = ImageView::rgba(&[], w, 1).validate().unwrap_err();
        assert_eq!(e.kind(), ErrorKind::LimitExceeded, "{e}");
        let e = ImageView::rgb(&[0; 16], w, 2).validate().unwrap_err();
        assert_eq!(e.kind(), ErrorKind::LimitExceeded, "{e}");
    }
    let e = ImageView::rgba(&[], 1 << 20, 0).validate().unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidImage);
}
