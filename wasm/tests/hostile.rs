//! Hostile input through the JS API on wasm32 (wasm-bindgen-test under Node, run by
//! scripts/test-wasm.sh): garbage and damaged weights bytes, zero-size images, wrong buffer lengths,
//! sizes whose byte counts overflow a 32-bit `usize`, and out-of-range options each raise a JS
//! exception (a `TmnetError` with a kind), never a trap; the module keeps working afterwards.
#![cfg(target_arch = "wasm32")]

mod common;

use js_sys::{Object, Reflect};
use wasm_bindgen::prelude::*;
use wasm_bindgen_test::wasm_bindgen_test;

use tmnet_lite::format::{checksum64, HEADER_LEN};
use tmnet_lite_wasm::Reconstructor;

/// A JS `Error` named TmnetError whose `kind` is one of `kinds`.
fn assert_tmnet_error(e: JsValue, kinds: &[&str], what: &str) {
    let err: js_sys::Error = e
        .dyn_into()
        .unwrap_or_else(|v| panic!("{what}: not a JS Error: {v:?}"));
    assert_eq!(String::from(err.name()), "TmnetError", "{what}");
    let kind = Reflect::get(&err, &"kind".into())
        .unwrap()
        .as_string()
        .unwrap_or_default();
    assert!(
        kinds.contains(&kind.as_str()),
        "{what}: kind '{kind}' ({})",
        String::from(err.message())
    );
}

fn reseal(b: &mut [u8]) {
    if b.len() >= HEADER_LEN {
        let s = checksum64(&b[HEADER_LEN..]);
        b[56..64].copy_from_slice(&s.to_le_bytes());
    }
}

fn opts(pairs: &[(&str, JsValue)]) -> JsValue {
    let o = Object::new();
    for (k, v) in pairs {
        Reflect::set(&o, &JsValue::from_str(k), v).unwrap();
    }
    o.into()
}

#[wasm_bindgen_test]
fn garbage_and_damaged_weights_raise_js_errors() {
    const WEIGHTS_KINDS: &[&str] = &[
        "format",
        "checksum",
        "unsupported-version",
        "limit-exceeded",
        "missing-tensor",
        "shape-mismatch",
        "config",
    ];
    let mut rng = common::Rng::new(0x5EED);
    // Random bytes of many lengths, bare and behind the magic.
    for len in [0usize, 1, 4, 63, 64, 65, 200, 4096] {
        let mut b: Vec<u8> = (0..len).map(|_| rng.next_u64() as u8).collect();
        assert_tmnet_error(
            Reconstructor::new(b.clone()).unwrap_err(),
            WEIGHTS_KINDS,
            "random bytes",
        );
        if len >= 8 {
            b[..4].copy_from_slice(b"TMNW");
            b[4..8].copy_from_slice(&[1, 0, 0, 0]);
            reseal(&mut b);
            assert_tmnet_error(
                Reconstructor::new(b).unwrap_err(),
                WEIGHTS_KINDS,
                "TMNW + random bytes",
            );
        }
    }
    let model = common::model_bytes();
    // Truncations, bit flips (as stored and re-sealed), and header fields set to extremes.
    for i in 0..48 {
        let cut = (rng.next_u64() as usize) % model.len();
        assert_tmnet_error(
            Reconstructor::new(model[..cut].to_vec()).unwrap_err(),
            WEIGHTS_KINDS,
            "truncated",
        );
        let mut b = model.clone();
        let at = if i % 2 == 0 {
            (rng.next_u64() as usize) % 1024
        } else {
            (rng.next_u64() as usize) % b.len()
        };
        b[at] ^= 1 << (i % 8);
        assert_tmnet_error(
            Reconstructor::new(b.clone()).unwrap_err(),
            WEIGHTS_KINDS,
            "bit flip",
        );
        reseal(&mut b);
        // A re-sealed flip in the tensor data is a valid (different) model; anything else must be an error.
        if let Err(e) = Reconstructor::new(b) {
            assert_tmnet_error(e, WEIGHTS_KINDS, "re-sealed bit flip");
        }
    }
    for at in [16usize, 24, 32, 40, 48, 52] {
        for v in [0u64, u32::MAX as u64, u64::MAX] {
            let mut b = model.clone();
            let w = if at >= 48 { 4 } else { 8 };
            b[at..at + w].copy_from_slice(&v.to_le_bytes()[..w]);
            reseal(&mut b);
            assert_tmnet_error(
                Reconstructor::new(b).unwrap_err(),
                WEIGHTS_KINDS,
                "header field",
            );
        }
    }
    // A well-formed file the engine cannot use (metadata only).
    let mut w = tmnet_lite::WeightsWriter::new();
    w.meta_all(tmnet_lite::Weights::from_bytes(&model).unwrap().metadata());
    assert_tmnet_error(
        Reconstructor::new(w.to_bytes()).unwrap_err(),
        &["missing-tensor"],
        "no tensors",
    );
}

#[wasm_bindgen_test]
fn bad_images_and_options_raise_js_errors() {
    let r = Reconstructor::new(common::model_bytes()).unwrap();
    let img = common::test_image(common::IMAGE);
    let n = common::IMAGE as u32;
    let image_kinds = &["invalid-image", "limit-exceeded"][..];
    let rgb_len = common::IMAGE * common::IMAGE * 3;
    // (what, pixels, width, height, also as RGB)
    let cases: Vec<(&str, &[u8], u32, u32, bool)> = vec![
        ("zero width", &img, 0, n, true),
        ("zero height", &img, n, 0, true),
        ("empty", &[], 0, 0, true),
        ("empty buffer", &[], n, n, true),
        ("one byte short", &img[..img.len() - 1], n, n, false),
        (
            "one row short",
            &img[..img.len() - 4 * common::IMAGE],
            n,
            n,
            false,
        ),
        ("rgb one byte short", &img[..rgb_len - 1], n, n, true),
        // width * 4 overflows a 32-bit usize (this trapped before the constructors saturated).
        ("width 2^30", &img, 1 << 30, 1, true),
        ("width 2^31", &img, 1 << 31, 1, true),
        ("width u32::MAX", &img, u32::MAX, 1, true),
        ("u32::MAX squared", &img, u32::MAX, u32::MAX, true),
        ("height u32::MAX", &img, 1, u32::MAX, true),
    ];
    for (what, px, w, h, rgb) in &cases {
        assert_tmnet_error(
            r.reconstruct(px, *w, *h, JsValue::UNDEFINED).unwrap_err(),
            image_kinds,
            what,
        );
        if *rgb {
            assert_tmnet_error(
                r.reconstruct_rgb(px, *w, *h, JsValue::UNDEFINED)
                    .unwrap_err(),
                image_kinds,
                what,
            );
        }
    }
    let option_cases: Vec<(&str, JsValue)> = vec![
        (
            "tau NaN",
            opts(&[(
                "tau",
                js_sys::Array::of2(&f64::NAN.into(), &0.1.into()).into(),
            )]),
        ),
        (
            "tau inf",
            opts(&[(
                "tau",
                js_sys::Array::of2(&0.1.into(), &f64::INFINITY.into()).into(),
            )]),
        ),
        ("numSamples 0", opts(&[("numSamples", 0.into())])),
        ("numSamples huge", opts(&[("numSamples", 4e9.into())])),
        (
            "numSamples Infinity",
            opts(&[("numSamples", f64::INFINITY.into())]),
        ),
        ("numSamples 1.5", opts(&[("numSamples", 1.5.into())])),
        (
            "minSamplesPerFace huge",
            opts(&[("minSamplesPerFace", 100_000.into())]),
        ),
        ("stages 0", opts(&[("stages", 0.into())])),
        ("seed string", opts(&[("seed", JsValue::from_str("7"))])),
        (
            "seed negative BigInt",
            opts(&[("seed", js_sys::BigInt::from(-1i64).into())]),
        ),
        ("prune number", opts(&[("prune", 1.into())])),
        ("options array", js_sys::Array::new().into()),
    ];
    for (what, o) in option_cases {
        assert_tmnet_error(
            r.reconstruct(&img, n, n, o).unwrap_err(),
            &["invalid-options"],
            what,
        );
    }
    // Still usable.
    let m = r.reconstruct(&img, n, n, JsValue::UNDEFINED).unwrap();
    assert!(m.face_count() > 0);
    assert_tmnet_error(
        m.face_errors(3).unwrap_err(),
        &["invalid-options"],
        "faceErrors(3)",
    );
}
