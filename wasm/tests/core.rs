//! A representative subset of the core's tests, run on wasm32 (Node, through wasm-bindgen-test) and
//! natively (`unsupported = test`): kernels against their scalar references on every ISA this build
//! has (simd128 + generic in the +simd128 and the +simd128,+relaxed-simd builds), the weights
//! format, the seeded sampling against the numpy transcription of docs/sampling.md, and a whole
//! reconstruction of the random test model.

mod common;
#[path = "../../core/tests/support/sampling_reference.rs"]
mod sampling_reference;

use tmnet_lite::kernels::{self, reference, Act, ConvShape, Ctx, Epilogue, Scratch};
use tmnet_lite::{
    Engine, EngineOptions, ErrorKind, ImageView, Isa, ReconstructOptions, Weights, WeightsWriter,
};
use wasm_bindgen_test::wasm_bindgen_test;

fn close(got: &[f32], want: &[f32], tol: f32, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= tol * (1.0 + w.abs()),
            "{what}: element {i}: got {g}, want {w}"
        );
    }
}

#[wasm_bindgen_test(unsupported = test)]
fn simd_build_uses_simd128() {
    let isas = tmnet_lite::simd::available();
    assert_eq!(*isas.last().unwrap(), Isa::Generic);
    if cfg!(all(target_arch = "wasm32", target_feature = "simd128")) {
        // The silent perf cliff: a +simd128 build must pick the simd128 kernels.
        assert_eq!(tmnet_lite::simd::detect(), Isa::Simd128);
        assert!(
            kernels::kernel_name(Isa::Simd128).starts_with("simd128"),
            "{}",
            kernels::kernel_name(Isa::Simd128)
        );
    } else if cfg!(target_arch = "wasm32") {
        assert_eq!(isas, vec![Isa::Generic]);
    }
}

/// The kernels' multiply-add on wasm32: two roundings in a `+simd128` build; in a
/// `+simd128,+relaxed-simd` build `f32x4.relaxed_madd`, which the engine may fuse (one rounding)
/// or not. `(1 + 2^-12)^2 - (1 + 2^-11)` is `2^-24` fused and 0 unfused. Prints which one ran.
#[wasm_bindgen_test(unsupported = test)]
fn simd128_fma_rounding() {
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    {
        use tmnet_lite::simd::{Simd, Simd128};
        let s = Simd128::try_new().unwrap();
        let a = core::hint::black_box(1.0 + f32::powi(2.0, -12));
        let c = core::hint::black_box(-(1.0 + f32::powi(2.0, -11)));
        // Four equal lanes, each 0 or 2^-24: their sum is exact.
        let got = s.reduce_add(s.fma(s.splat(a), s.splat(a), s.splat(c))) / 4.0;
        let fused = f32::powi(2.0, -24);
        if cfg!(target_feature = "relaxed-simd") {
            assert!(got == 0.0 || got == fused, "relaxed madd gave {got}");
            wasm_bindgen_test::console_log!(
                "relaxed-simd build: f32x4.relaxed_madd is {} on this engine",
                if got == fused { "fused" } else { "not fused" }
            );
        } else {
            assert_eq!(got, 0.0, "simd128 multiply-add must round twice");
        }
    }
}

#[wasm_bindgen_test(unsupported = test)]
fn gemm_matches_reference_on_every_isa() {
    let mut rng = common::Rng::new(11);
    for isa in tmnet_lite::simd::available() {
        let ctx = Ctx::with(isa, 1);
        let mut s = Scratch::new();
        for &(m, n, k) in &[
            (1, 1, 1),
            (3, 5, 7),
            (8, 8, 8),
            (17, 33, 9),
            (64, 10, 130),
            (5, 257, 3),
        ] {
            for act in [Act::None, Act::Relu, Act::Tanh, Act::Sigmoid] {
                let a = rng.fill(m * k, 1.0);
                let b = rng.fill(k * n, 1.0);
                let bias = rng.fill(m, 0.5);
                let res = rng.fill(m * n, 0.5);
                let epi = Epilogue {
                    bias: Some(&bias),
                    residual: Some(&res),
                    act,
                };
                let mut got = vec![0.0; m * n];
                let mut want = vec![0.0; m * n];
                kernels::gemm(&ctx, &mut s, m, n, k, &a, k, &b, n, &mut got, n, epi);
                reference::gemm(m, n, k, &a, k, &b, n, &mut want, n, epi);
                close(
                    &got,
                    &want,
                    2e-5,
                    &format!("{isa} gemm {m}x{n}x{k} {act:?}"),
                );
            }
        }
    }
}

#[wasm_bindgen_test(unsupported = test)]
fn conv2d_matches_reference_on_every_isa() {
    let mut rng = common::Rng::new(12);
    let shapes = [
        ConvShape {
            c_in: 3,
            h: 20,
            w: 17,
            c_out: 8,
            kh: 7,
            kw: 7,
            stride: 2,
            pad: 3,
        },
        ConvShape {
            c_in: 8,
            h: 9,
            w: 9,
            c_out: 8,
            kh: 3,
            kw: 3,
            stride: 1,
            pad: 1,
        },
        ConvShape {
            c_in: 8,
            h: 9,
            w: 10,
            c_out: 16,
            kh: 3,
            kw: 3,
            stride: 2,
            pad: 1,
        },
        ConvShape {
            c_in: 16,
            h: 5,
            w: 5,
            c_out: 5,
            kh: 1,
            kw: 1,
            stride: 2,
            pad: 0,
        },
    ];
    for isa in tmnet_lite::simd::available() {
        let ctx = Ctx::with(isa, 1);
        let mut s = Scratch::new();
        for shape in shapes {
            for (relu, with_res) in [(false, false), (true, true)] {
                let input = rng.fill(shape.c_in * shape.h * shape.w, 1.0);
                let weight = rng.fill(shape.c_out * shape.c_in * shape.kh * shape.kw, 0.5);
                let bias = rng.fill(shape.c_out, 0.5);
                let n_out = shape.c_out * shape.out_h() * shape.out_w();
                let res = rng.fill(n_out, 1.0);
                let res = with_res.then_some(res.as_slice());
                let mut got = vec![0.0; n_out];
                let mut want = vec![0.0; n_out];
                kernels::conv2d(
                    &ctx, &mut s, &input, shape, &weight, &bias, res, relu, &mut got,
                );
                reference::conv2d(&input, shape, &weight, &bias, res, relu, &mut want);
                close(&got, &want, 2e-5, &format!("{isa} conv {shape:?}"));
            }
        }
    }
}

#[wasm_bindgen_test(unsupported = test)]
fn activations_match_reference_on_every_isa() {
    let xs: Vec<f32> = (-2000..=2000)
        .map(|i| i as f32 * 0.01)
        .chain([f32::MIN_POSITIVE, -0.0, 88.0, -88.0, 1e-8])
        .collect();
    for isa in tmnet_lite::simd::available() {
        for act in [Act::Relu, Act::Tanh, Act::Sigmoid] {
            let mut got = xs.clone();
            kernels::act_inplace(isa, &mut got, act);
            let want: Vec<f32> = xs.iter().map(|&x| reference::act(x, act)).collect();
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                assert!(
                    (g - w).abs() <= 1e-6 + 4.0 * f32::EPSILON * w.abs(),
                    "{isa} {act:?}({}) = {g}, want {w}",
                    xs[i]
                );
            }
        }
    }
}

#[wasm_bindgen_test(unsupported = test)]
fn weights_parse_and_reject_corruption() {
    let bytes = common::model_bytes();
    let w = Weights::from_bytes(&bytes).unwrap();
    assert_eq!(w.version().0, 1);
    assert_eq!(w.metadata().str("arch"), Some("tmnet-svr"));
    assert_eq!(w.metadata().u32("input_size"), Some(common::INPUT as u32));
    assert_eq!(w.metadata().u32s("head_widths"), Some(&[32u32, 16, 8][..]));
    let conv1 = w.expect("encoder.conv1.weight", &[8, 3, 7, 7]).unwrap();
    assert_eq!(conv1.info.dtype, tmnet_lite::DType::F16);
    let fc = w.expect("encoder.fc.bias", &[common::LATENT]).unwrap();
    assert!(fc.as_f32().is_some(), "aligned f32 tensors are borrowed");
    assert!(Weights::from_vec(bytes.clone()).is_ok());

    let mut bad = bytes.clone();
    bad[0] ^= 0xFF;
    assert_eq!(
        Weights::from_bytes(&bad).unwrap_err().kind(),
        ErrorKind::Format
    );
    let mut bad = bytes.clone();
    let last = bad.len() - 1;
    bad[last] ^= 0x55;
    let e = Weights::from_bytes(&bad).unwrap_err();
    assert!(
        matches!(e.kind(), ErrorKind::Checksum | ErrorKind::Format),
        "{e}"
    );
    for n in [0, 7, 63, bytes.len() / 2, bytes.len() - 1] {
        assert!(
            Weights::from_bytes(&bytes[..n]).is_err(),
            "truncated to {n} bytes"
        );
    }

    // A file without the encoder: the engine names the missing tensor.
    let mut wr = WeightsWriter::new();
    wr.meta_all(&common::config().to_metadata());
    let e = Engine::new(
        Weights::from_vec(wr.to_bytes()).unwrap(),
        EngineOptions::default(),
    )
    .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::MissingTensor);
    assert!(e.message().contains("encoder.conv1"), "{e}");
}

/// The core's own check (`core/tests/support/sampling_reference.rs`), here on wasm32.
#[wasm_bindgen_test(unsupported = test)]
fn sampling_matches_numpy_reference() {
    sampling_reference::check_sampling_reference();
}

#[wasm_bindgen_test(unsupported = test)]
fn random_model_reconstructs_the_same_on_every_isa() {
    let bytes = common::model_bytes();
    let img = common::test_image(common::IMAGE);
    let opts = ReconstructOptions {
        seed: common::SEED,
        ..Default::default()
    };
    let mut first: Option<tmnet_lite::Mesh> = None;
    for isa in tmnet_lite::simd::available() {
        let engine = Engine::new(
            Weights::from_bytes(&bytes).unwrap(),
            EngineOptions {
                isa: Some(isa),
                threads: 1,
                clock: None,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(engine.isa(), isa);
        let rec = engine
            .reconstruct(&ImageView::rgba(&img, common::IMAGE, common::IMAGE), &opts)
            .unwrap();
        rec.mesh.validate().unwrap();
        assert_eq!(rec.face_stage.len(), 5120);
        assert_eq!(
            rec.face_stage.iter().filter(|&&s| s == 0).count(),
            rec.mesh.face_count()
        );
        assert!(
            rec.stats.pruned1 > 0 && rec.stats.pruned2 > 0,
            "{:?}",
            rec.stats
        );
        match &first {
            None => first = Some(rec.mesh),
            Some(f) => {
                assert_eq!(f.faces, rec.mesh.faces, "{isa}: faces");
                let d = f
                    .positions
                    .iter()
                    .zip(&rec.mesh.positions)
                    .flat_map(|(a, b)| (0..3).map(move |c| (a[c] - b[c]).abs()))
                    .fold(0f32, f32::max);
                assert!(d <= 1e-4, "{isa}: max vertex difference {d}");
            }
        }
    }
    // Errors of bad input are values, not panics.
    let engine = Engine::new(
        Weights::from_bytes(&bytes).unwrap(),
        EngineOptions::default(),
    )
    .unwrap();
    let e = engine
        .reconstruct(&ImageView::rgba(&img, 0, 0), &opts)
        .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidImage);
    let e = engine
        .reconstruct(
            &ImageView::rgba(&img[..100], common::IMAGE, common::IMAGE),
            &opts,
        )
        .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidImage);
    let e = engine
        .reconstruct(
            &ImageView::rgba(&img, common::IMAGE, common::IMAGE),
            &ReconstructOptions {
                stages: Some(4),
                ..opts.clone()
            },
        )
        .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidOptions);
}
