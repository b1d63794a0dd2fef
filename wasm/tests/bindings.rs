//! The JS-facing API on wasm32 (Node, wasm-bindgen-test): reconstruction through the bindings,
//! errors raised as JS exceptions (never traps), and the same mesh as the native build
//! (`tests/native.rs` writes it; run that first).
#![cfg(target_arch = "wasm32")]

mod common;

use js_sys::{Object, Reflect, Uint8Array};
use wasm_bindgen::prelude::*;
use wasm_bindgen_test::wasm_bindgen_test;

use common::MeshFile;
use tmnet_lite::framing::{self, FramingOptions, MaskView};
use tmnet_lite::Weights;
use tmnet_lite_wasm::{
    build_flavour, is_relaxed_simd_build, is_simd_build, version, MeshResult, Reconstructor,
};

#[wasm_bindgen(module = "fs")]
extern "C" {
    #[wasm_bindgen(catch, js_name = readFileSync)]
    fn read_file_sync(path: &str) -> Result<JsValue, JsValue>;
}

fn env_var(key: &str) -> Option<String> {
    let process = Reflect::get(&js_sys::global(), &"process".into()).ok()?;
    let env = Reflect::get(&process, &"env".into()).ok()?;
    Reflect::get(&env, &key.into()).ok()?.as_string()
}

fn js(s: &str) -> JsValue {
    JsValue::from_str(s)
}

fn options(pairs: &[(&str, JsValue)]) -> JsValue {
    let o = Object::new();
    for (k, v) in pairs {
        Reflect::set(&o, &js(k), v).unwrap();
    }
    o.into()
}

fn seed_opts() -> JsValue {
    options(&[("seed", js_sys::BigInt::from(common::SEED).into())])
}

fn reconstructor() -> Reconstructor {
    Reconstructor::new(common::model_bytes()).expect("the test model loads")
}

fn reconstruct(r: &Reconstructor) -> MeshResult {
    let img = common::test_image(common::IMAGE);
    r.reconstruct(
        &img,
        common::IMAGE as u32,
        common::IMAGE as u32,
        seed_opts(),
    )
    .expect("reconstruct")
}

/// The error must be a JS `Error` named TmnetError with the core's kind and message.
fn assert_js_error(e: JsValue, kind: &str, contains: &str) {
    let err: js_sys::Error = e.dyn_into().expect("a JS Error instance");
    let msg = String::from(err.message());
    assert_eq!(String::from(err.name()), "TmnetError");
    assert_eq!(
        Reflect::get(&err, &js("kind"))
            .unwrap()
            .as_string()
            .as_deref(),
        Some(kind),
        "{msg}"
    );
    assert!(msg.starts_with(&format!("{kind} error: ")), "{msg}");
    assert!(
        msg.contains(contains),
        "'{msg}' should contain '{contains}'"
    );
}

#[wasm_bindgen_test]
fn version_and_build_flavour() {
    assert_eq!(version(), env!("CARGO_PKG_VERSION"));
    assert_eq!(is_simd_build(), cfg!(target_feature = "simd128"));
    let relaxed = cfg!(all(
        target_feature = "simd128",
        target_feature = "relaxed-simd"
    ));
    assert_eq!(is_relaxed_simd_build(), relaxed);
    let want = if relaxed {
        "relaxed"
    } else if cfg!(target_feature = "simd128") {
        "simd"
    } else {
        "baseline"
    };
    assert_eq!(build_flavour(), want);
    let r = reconstructor();
    assert_eq!(
        r.isa(),
        if cfg!(target_feature = "simd128") {
            "simd128"
        } else {
            "generic"
        }
    );
}

#[wasm_bindgen_test]
fn reconstruct_through_the_bindings() {
    let r = reconstructor();
    let cfg = r.config();
    assert_eq!(
        Reflect::get(&cfg, &js("inputSize")).unwrap().as_f64(),
        Some(64.0)
    );
    assert_eq!(
        Reflect::get(&cfg, &js("templateFaces")).unwrap().as_f64(),
        Some(5120.0)
    );
    let m = reconstruct(&r);
    let (nv, nf) = (m.vertex_count() as usize, m.face_count() as usize);
    assert!(nf > 1000 && nv > 500, "{nv} vertices, {nf} faces");
    let pos = m.positions().to_vec();
    let idx = m.indices().to_vec();
    assert_eq!(pos.len(), 3 * nv);
    assert_eq!(idx.len(), 3 * nf);
    assert!(idx.iter().all(|&i| (i as usize) < nv));
    assert!(pos.iter().all(|p| p.is_finite()));
    let stage = m.face_stage().to_vec();
    assert_eq!(stage.len(), 5120);
    assert_eq!(stage.iter().filter(|&&s| s == 0).count(), nf);
    assert!(stage.contains(&1) && stage.contains(&2));
    assert_eq!(m.template_positions().length(), 3 * 2562);
    assert_eq!(m.template_indices().to_vec(), r.template_indices().to_vec());
    let boundary = m.boundary_vertices().to_vec();
    assert!(!boundary.is_empty() && boundary.windows(2).all(|w| w[0] < w[1]));
    assert_eq!(m.face_errors(1).unwrap().length(), 5120);
    assert_js_error(
        m.face_errors(3).unwrap_err(),
        "invalid-options",
        "stage must be 1 or 2",
    );

    let t = m.timings();
    let total = Reflect::get(&t, &js("totalMs")).unwrap().as_f64().unwrap();
    let enc = Reflect::get(&t, &js("encoderMs"))
        .unwrap()
        .as_f64()
        .unwrap();
    assert!(
        total > 0.0 && enc >= 0.0 && enc <= total,
        "performance.now clock: total {total}, encoder {enc}"
    );
    let s = m.stats();
    assert_eq!(
        Reflect::get(&s, &js("faces")).unwrap().as_f64(),
        Some(nf as f64)
    );
    assert_eq!(m.isa(), r.isa());

    let obj = String::from_utf8(m.to_obj().unwrap()).unwrap();
    assert_eq!(obj.lines().filter(|l| l.starts_with("v ")).count(), nv);
    assert_eq!(obj.lines().filter(|l| l.starts_with("f ")).count(), nf);
    let ply = m.to_ply().unwrap();
    assert!(ply.starts_with(b"ply\nformat binary_little_endian 1.0\n"));
    assert!(String::from_utf8(m.to_ply_ascii().unwrap())
        .unwrap()
        .contains(&format!("element face {nf}\n")));

    // The same seed gives the same mesh; options reach the core.
    let again = reconstruct(&r);
    assert_eq!(again.indices().to_vec(), idx);
    assert_eq!(again.positions().to_vec(), pos);
    let img = common::test_image(common::IMAGE);
    let one = r
        .reconstruct(
            &img,
            96,
            96,
            options(&[("stages", 1.into()), ("prune", false.into())]),
        )
        .unwrap();
    assert_eq!(one.face_count(), 5120);
    assert_eq!(
        Reflect::get(&one.stats(), &js("stages")).unwrap().as_f64(),
        Some(1.0)
    );
    let rgb: Vec<u8> = img
        .chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    assert!(
        r.reconstruct_rgb(&rgb, 96, 96, JsValue::UNDEFINED)
            .unwrap()
            .face_count()
            > 0
    );
}

#[wasm_bindgen_test]
fn bindings_equal_the_core_called_directly() {
    let r = reconstructor();
    let m = reconstruct(&r);
    let engine = tmnet_lite::Engine::new(
        Weights::from_vec(common::model_bytes()).unwrap(),
        Default::default(),
    )
    .unwrap();
    let img = common::test_image(common::IMAGE);
    let view = tmnet_lite::ImageView::rgba(&img, 96, 96);
    let opts = tmnet_lite::ReconstructOptions {
        seed: common::SEED,
        ..Default::default()
    };
    // Framed by the core, as the CLI and the C API frame it.
    let framed = framing::frame(&view, None, &FramingOptions::for_model(engine.config())).unwrap();
    let direct = engine.reconstruct(&framed.view(), &opts).unwrap();
    assert_eq!(m.reconstruction().mesh, direct.mesh);
    assert_eq!(m.reconstruction().face_stage, direct.face_stage);
    let f = m.framed().expect("framed by default");
    assert_eq!((f.mask_source, f.crop, f.bbox), (framed.mask_source, framed.crop, framed.bbox));
    // `frame: false`: the image as it is.
    let raw = r
        .reconstruct(
            &img,
            96,
            96,
            options(&[
                ("seed", js_sys::BigInt::from(common::SEED).into()),
                ("frame", false.into()),
            ]),
        )
        .unwrap();
    assert_eq!(raw.reconstruction().mesh, engine.reconstruct(&view, &opts).unwrap().mesh);
    assert!(raw.framing().is_null() && raw.framed().is_none());
}

#[wasm_bindgen_test]
fn framing_options_through_the_bindings() {
    let r = reconstructor();
    let img = common::test_image(common::IMAGE);
    let n = common::IMAGE;
    let engine = tmnet_lite::Engine::new(
        Weights::from_vec(common::model_bytes()).unwrap(),
        Default::default(),
    )
    .unwrap();
    // A mask (the left half), fill and crop: the same mesh as the core's framing with them.
    let mask: Vec<u8> = (0..n * n).map(|i| if i % n < n / 2 { 255 } else { 0 }).collect();
    let o = options(&[
        ("seed", js_sys::BigInt::from(common::SEED).into()),
        ("mask", Uint8Array::from(&mask[..]).into()),
        ("fill", 0.5.into()),
        ("crop", false.into()),
    ]);
    let m = r.reconstruct(&img, n as u32, n as u32, o).unwrap();
    let fo = FramingOptions {
        fill: 0.5,
        crop: false,
        ..FramingOptions::for_model(engine.config())
    };
    let framed = framing::frame(
        &tmnet_lite::ImageView::rgba(&img, n, n),
        Some(MaskView::U8(&mask)),
        &fo,
    )
    .unwrap();
    let opts = tmnet_lite::ReconstructOptions {
        seed: common::SEED,
        ..Default::default()
    };
    assert_eq!(m.reconstruction().mesh, engine.reconstruct(&framed.view(), &opts).unwrap().mesh);
    let info = m.framing();
    assert_eq!(Reflect::get(&info, &js("maskSource")).unwrap().as_string().as_deref(), Some("given"));
    // A Float32Array mask equals the same Uint8Array mask.
    let m32: Vec<f32> = mask.iter().map(|&v| v as f32 / 255.0).collect();
    let o32 = options(&[
        ("seed", js_sys::BigInt::from(common::SEED).into()),
        ("mask", js_sys::Float32Array::from(&m32[..]).into()),
        ("fill", 0.5.into()),
        ("crop", false.into()),
    ]);
    assert_eq!(r.reconstruct(&img, n as u32, n as u32, o32).unwrap().reconstruction().mesh, m.reconstruction().mesh);
    // An opaque RGB image: the border estimate, with a warning.
    let rgb: Vec<u8> = img
        .chunks_exact(4)
        .flat_map(|p| if p[3] == 255 { [p[0], p[1], p[2]] } else { [250, 250, 250] })
        .collect();
    let info = r.reconstruct_rgb(&rgb, n as u32, n as u32, JsValue::UNDEFINED).unwrap().framing();
    assert_eq!(Reflect::get(&info, &js("maskSource")).unwrap().as_string().as_deref(), Some("border-estimate"));
    let warnings: js_sys::Array = Reflect::get(&info, &js("warnings")).unwrap().dyn_into().unwrap();
    assert_eq!(Reflect::get(&warnings.get(0), &js("kind")).unwrap().as_string().as_deref(), Some("border-estimate"));

    // Errors: the core's kinds.
    let bad = |o: JsValue| r.reconstruct(&img, n as u32, n as u32, o).unwrap_err();
    assert_js_error(bad(options(&[("mask", Uint8Array::from(&mask[1..]).into())])), "invalid-mask", "one per pixel");
    assert_js_error(bad(options(&[("mask", Uint8Array::new_with_length((n * n) as u32).into())])), "invalid-mask", "empty");
    assert_js_error(bad(options(&[("mask", js("all"))])), "invalid-options", "option 'mask' must be");
    assert_js_error(bad(options(&[("fill", 1.5.into())])), "invalid-options", "fill");
    assert_js_error(bad(options(&[("crop", 1.into())])), "invalid-options", "crop");
    assert_js_error(
        bad(options(&[("frame", false.into()), ("mask", Uint8Array::from(&mask[..]).into())])),
        "invalid-options",
        "need framing",
    );
    assert_js_error(
        r.reconstruct(&[0; 16 * 16 * 4], 16, 16, JsValue::UNDEFINED).unwrap_err(),
        "invalid-mask",
        "alpha mask is empty",
    );
}

#[wasm_bindgen_test]
fn box_prompts_through_the_bindings() {
    use tmnet_lite::segment::{self, Prompt, Rect, SegmentOptions};
    let r = reconstructor();
    let n = common::IMAGE;
    // The test image made opaque (a photo has no alpha): the object on a light background.
    let img: Vec<u8> = common::test_image(n)
        .chunks_exact(4)
        .flat_map(|p| if p[3] == 255 { [p[0], p[1], p[2], 255] } else { [235, 238, 240, 255] })
        .collect();
    let engine = tmnet_lite::Engine::new(Weights::from_vec(common::model_bytes()).unwrap(), Default::default()).unwrap();
    let q = n as f64 / 8.0;
    let b = [q, q, 6.0 * q, 6.0 * q];
    let jbox = || -> JsValue { b.iter().map(|&v| JsValue::from(v)).collect::<js_sys::Array>().into() };
    let prompt = Prompt::new(Rect::new(b[0] as f32, b[1] as f32, b[2] as f32, b[3] as f32));
    let view = tmnet_lite::ImageView::rgba(&img, n, n);
    // segmentBox is the core's GrabCut, byte for byte.
    let core = segment::grabcut(&view, &prompt, &SegmentOptions::default()).unwrap();
    let mask = tmnet_lite_wasm::segment_box(&img, n as u32, n as u32, jbox(), JsValue::UNDEFINED).unwrap();
    assert_eq!(mask.to_vec(), core.alpha);
    // Strokes: an object stroke outside the box joins the cut.
    let mut strokes = vec![0u8; n * n];
    strokes[1] = segment::STROKE_OBJECT;
    let m2 = tmnet_lite_wasm::segment_box(&img, n as u32, n as u32, jbox(), Uint8Array::from(&strokes[..]).into()).unwrap();
    assert_eq!(m2.to_vec(), segment::grabcut(&view, &prompt.with_strokes(&strokes), &SegmentOptions::default()).unwrap().alpha);
    assert_eq!(m2.get_index(1), 255);
    // reconstruct with a box: the core's frame_prompt, then the engine.
    let o = options(&[("seed", js_sys::BigInt::from(common::SEED).into()), ("box", jbox())]);
    let m = r.reconstruct(&img, n as u32, n as u32, o).unwrap();
    let (f, _) = framing::frame_prompt(&view, &prompt, &SegmentOptions::default(), &FramingOptions::for_model(engine.config())).unwrap();
    let opts = tmnet_lite::ReconstructOptions { seed: common::SEED, ..Default::default() };
    assert_eq!(m.reconstruction().mesh, engine.reconstruct(&f.view(), &opts).unwrap().mesh);
    let info = m.framing();
    assert_eq!(Reflect::get(&info, &js("maskSource")).unwrap().as_string().as_deref(), Some("box"));
    assert_eq!(Reflect::get(&info, &js("maskArea")).unwrap().as_f64(), Some(core.area() as f64));

    // Malformed prompts: typed JS errors, never a trap.
    let arr = |v: &[f64]| -> JsValue { v.iter().map(|&x| JsValue::from(x)).collect::<js_sys::Array>().into() };
    let seg_err = |bx: JsValue, st: JsValue| tmnet_lite_wasm::segment_box(&img, n as u32, n as u32, bx, st).unwrap_err();
    assert_js_error(seg_err(arr(&[f64::NAN, 0.0, 4.0, 4.0]), JsValue::UNDEFINED), "invalid-prompt", "non-finite");
    assert_js_error(seg_err(arr(&[1.0, 1.0, 0.0, 4.0]), JsValue::UNDEFINED), "invalid-prompt", "zero area");
    assert_js_error(seg_err(arr(&[1.0, 1.0, -3.0, 4.0]), JsValue::UNDEFINED), "invalid-prompt", "negative");
    assert_js_error(seg_err(arr(&[1e6, 1.0, 3.0, 4.0]), JsValue::UNDEFINED), "invalid-prompt", "outside");
    assert_js_error(seg_err(arr(&[1.0, 1.0, 3.0]), JsValue::UNDEFINED), "invalid-prompt", "four numbers");
    assert_js_error(seg_err(js("1,2,3,4"), JsValue::UNDEFINED), "invalid-prompt", "four numbers");
    assert_js_error(seg_err(jbox(), Uint8Array::from(&strokes[1..]).into()), "invalid-prompt", "stroke buffer");
    assert_js_error(seg_err(jbox(), js("strokes")), "invalid-prompt", "Uint8Array");
    let bad = |o: JsValue| r.reconstruct(&img, n as u32, n as u32, o).unwrap_err();
    assert_js_error(bad(options(&[("box", arr(&[1.0, 1.0, 0.0, 4.0]))])), "invalid-prompt", "zero area");
    assert_js_error(bad(options(&[("box", jbox()), ("mask", Uint8Array::from(&core.alpha[..]).into())])), "invalid-options", "give one");
    assert_js_error(bad(options(&[("strokes", Uint8Array::from(&strokes[..]).into())])), "invalid-options", "give 'box' too");
    assert_js_error(bad(options(&[("frame", false.into()), ("box", jbox())])), "invalid-options", "need framing");
}

#[wasm_bindgen_test]
fn bad_input_raises_js_errors() {
    // Bad weights bytes.
    assert_js_error(
        Reconstructor::new(vec![1, 2, 3]).unwrap_err(),
        "format",
        "header",
    );
    let mut bad = common::model_bytes();
    bad[0] = b'X';
    assert_js_error(Reconstructor::new(bad).unwrap_err(), "format", "magic");
    let mut bad = common::model_bytes();
    let n = bad.len();
    bad[n - 3] ^= 0x10;
    let err: js_sys::Error = Reconstructor::new(bad).unwrap_err().dyn_into().unwrap();
    assert_eq!(String::from(err.name()), "TmnetError");

    let r = reconstructor();
    let img = common::test_image(common::IMAGE);
    // Zero-size image.
    assert_js_error(
        r.reconstruct(&img, 0, 96, JsValue::UNDEFINED).unwrap_err(),
        "invalid-image",
        "width and height must be positive",
    );
    assert_js_error(
        r.reconstruct(&[], 0, 0, JsValue::UNDEFINED).unwrap_err(),
        "invalid-image",
        "0x0",
    );
    // Wrong buffer length.
    assert_js_error(
        r.reconstruct(&img[..img.len() - 4], 96, 96, JsValue::UNDEFINED)
            .unwrap_err(),
        "invalid-image",
        "buffer has 36860 bytes",
    );
    assert_js_error(
        r.reconstruct(&img, 97, 96, JsValue::UNDEFINED).unwrap_err(),
        "invalid-image",
        "buffer has",
    );
    assert_js_error(
        r.reconstruct(&img, 100_000, 100_000, JsValue::UNDEFINED)
            .unwrap_err(),
        "limit-exceeded",
        "pixels",
    );
    // Bad options: checked by the core or by the conversions.
    assert_js_error(
        r.reconstruct(&img, 96, 96, options(&[("stages", 5.into())]))
            .unwrap_err(),
        "invalid-options",
        "stages",
    );
    assert_js_error(
        r.reconstruct(&img, 96, 96, options(&[("tau", (-1.0).into())]))
            .unwrap_err(),
        "invalid-options",
        "tau",
    );
    assert_js_error(
        r.reconstruct(&img, 96, 96, options(&[("seeed", 1.into())]))
            .unwrap_err(),
        "invalid-options",
        "unknown reconstruct option key 'seeed'",
    );
    assert_js_error(
        r.reconstruct(&img, 96, 96, options(&[("seed", (-1.0).into())]))
            .unwrap_err(),
        "invalid-options",
        "seed",
    );
    assert_js_error(
        r.reconstruct(&img, 96, 96, js("fast")).unwrap_err(),
        "invalid-options",
        "must be an object",
    );
    assert_js_error(
        Reconstructor::with_options(common::model_bytes(), options(&[("isa", js("avx2"))]))
            .unwrap_err(),
        "invalid-options",
        "avx2",
    );
    // The module still works after every error.
    assert!(reconstruct(&r).face_count() > 0);
}

#[wasm_bindgen_test]
fn same_mesh_as_native() {
    let path = env_var("TMNET_NATIVE_MESH").unwrap_or_else(common::default_native_mesh_path);
    let buf = read_file_sync(&path)
        .unwrap_or_else(|e| panic!("cannot read {path} ({e:?}): run `cargo test -p tmnet-lite-wasm --test native` natively first"));
    let native = MeshFile::from_bytes(&Uint8Array::new(&buf).to_vec()).unwrap();
    let r = reconstructor();
    let m = reconstruct(&r);
    let w = Weights::from_bytes(&common::model_bytes())
        .unwrap()
        .checksum();
    let pos = m.positions().to_vec();
    let idx = m.indices().to_vec();
    let ours = MeshFile {
        model_checksum: w,
        positions: pos.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        faces: idx.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        face_stage: m.face_stage().to_vec(),
    };
    let d = native
        .compare(&ours)
        .unwrap_or_else(|e| panic!("wasm ({}) vs native: {e}", r.isa()));
    web_sys_log(&format!(
        "native vs wasm ({}): {} vertices, {} faces identical; max vertex difference {:e}",
        r.isa(),
        ours.positions.len(),
        ours.faces.len(),
        d
    ));
    assert!(d <= 1e-4, "max vertex difference {d}");
}

fn web_sys_log(s: &str) {
    wasm_bindgen_test::console_log!("{}", s);
}
