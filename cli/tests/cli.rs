//! End-to-end tests of the `tmnet-lite` binary on renders and photos from `../shared/data/images`
//! (or `$TMNET_SHARED/data/images`), with a small synthetic model so they do not depend on the
//! trained one. Meshes are read back with third-party crates (tobj, gltf).

mod common;

use std::path::Path;

use common::*;
use serde_json::Value;

fn json_lines(s: &str) -> Vec<Value> {
    s.lines().filter(|l| !l.trim().is_empty()).map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("bad JSON line {l:?}: {e}"))).collect()
}

fn model_arg() -> String {
    model().display().to_string()
}

fn dir_names(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

#[test]
fn render_to_obj_with_json() {
    let d = tempdir("obj");
    let out = d.join("chair.obj");
    let o = run(&["reconstruct", render("p2m_chair_0.png").to_str().unwrap(), "-o", out.to_str().unwrap(), "--model", &model_arg(), "--json", "--min-samples-per-face", "3"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = &json_lines(&stdout(&o))[0];
    assert_eq!(j["ok"], true);
    assert_eq!(j["output"], out.display().to_string());
    assert_eq!(j["format"], "obj");
    assert_eq!(j["stages"], 3);
    assert_eq!(j["prune"], true);
    assert_eq!(j["model"]["name"], "cli-test-synthetic");
    assert_eq!(j["model"]["source"], "flag");
    let isa = j["isa"].as_str().unwrap();
    assert!(["generic", "avx2", "avx512", "neon", "simd128"].contains(&isa), "{isa}");
    for k in ["encoder", "deform1", "sample1", "estimate1", "prune1", "deform2", "sample2", "estimate2", "prune2", "refine", "reconstruct", "total", "write", "decode", "frame", "model_load"] {
        assert!(j["timings_ms"][k].as_f64().unwrap() >= 0.0, "timing {k}");
    }
    assert!(j["timings_ms"]["encoder"].as_f64().unwrap() > 0.0);
    let (pos, faces) = read_obj(&out);
    assert_eq!(j["vertices"].as_u64().unwrap() as usize, pos.len());
    assert_eq!(j["faces"].as_u64().unwrap() as usize, faces.len());
    // The synthetic model prunes a cap at stage 1 and another at stage 2.
    assert!(faces.len() < 5120 && faces.len() > 2000, "{} faces", faces.len());
    assert_eq!(j["boundary_loops"], 2, "{j}");
    assert!(j["stats"]["pruned1"].as_u64().unwrap() > 0);
    assert!(j["stats"]["pruned2"].as_u64().unwrap() > 0);
    assert!(pos.iter().all(|p| p.iter().all(|v| v.is_finite() && v.abs() <= 1.0)));
    assert_eq!(j["image"]["mask"], "alpha");
    assert_eq!(j["image"]["model_input"], 64);
    assert!(j["closed"].is_null());
    assert_eq!(dir_names(&d), vec!["chair.obj"], "no temporary file left");
}

#[test]
fn photo_to_glb_warns_about_the_border_estimate() {
    let d = tempdir("glb");
    let out = d.join("mug.glb");
    let framed = d.join("mug-input.png");
    let o = run(&[
        "reconstruct",
        photo("coffee_mug.jpg").to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--model",
        &model_arg(),
        "--json",
        "--save-input",
        framed.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("warning:") && stderr(&o).contains("estimating the background from the image border"), "{}", stderr(&o));
    let j = &json_lines(&stdout(&o))[0];
    assert_eq!(j["image"]["mask"], "border-estimate");
    assert_eq!(j["warnings"].as_array().unwrap().len(), 1);
    let (pos, nrm, faces) = read_glb(&out);
    assert_eq!(j["vertices"].as_u64().unwrap() as usize, pos.len());
    assert_eq!(j["faces"].as_u64().unwrap() as usize, faces.len());
    assert_eq!(nrm.len(), pos.len());
    assert!(nrm.iter().all(|n| ((n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt() - 1.0).abs() < 1e-3));
    assert!(faces.iter().all(|f| f.iter().all(|&i| (i as usize) < pos.len())));
    // The framed input is the model's size, white outside the object.
    let img = image::open(&framed).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (64, 64));
    assert_eq!(img.get_pixel(0, 0).0, [255, 255, 255]);
}

#[test]
fn batch_to_directory_with_intermediates_and_ply() {
    let d = tempdir("batch");
    let outdir = d.join("meshes");
    let inputs = [render("p2m_car_0.png"), render("onet_chair_0.jpg"), render("r2n2_chair_0.png")];
    let mut args: Vec<String> = vec!["reconstruct".into()];
    args.extend(inputs.iter().map(|p| p.display().to_string()));
    args.extend(["-o".into(), outdir.display().to_string(), "--format".into(), "ply".into(), "--model".into(), model_arg(), "--keep-intermediate".into(), "--json".into()]);
    let o = bin().args(&args).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let lines = json_lines(&stdout(&o));
    assert_eq!(lines.len(), 3);
    for (j, input) in lines.iter().zip(&inputs) {
        let stem = input.file_stem().unwrap().to_str().unwrap();
        let out = outdir.join(format!("{stem}.ply"));
        assert_eq!(j["output"], out.display().to_string());
        let (v, f) = read_ply_counts(&out);
        assert_eq!((v as u64, f as u64), (j["vertices"].as_u64().unwrap(), j["faces"].as_u64().unwrap()));
        let stages: Vec<&str> = j["intermediate"].as_array().unwrap().iter().map(|s| s["stage"].as_str().unwrap()).collect();
        assert_eq!(stages, ["stage1", "pruned1", "stage2", "pruned2", "refined"]);
        for s in j["intermediate"].as_array().unwrap() {
            let p = Path::new(s["path"].as_str().unwrap());
            assert_eq!(p.file_name().unwrap().to_str().unwrap(), format!("{stem}.{}.ply", s["stage"].as_str().unwrap()));
            let (v, f) = read_ply_counts(p);
            assert_eq!(f as u64, s["faces"].as_u64().unwrap());
            assert!(v > 0);
        }
        assert_eq!(j["intermediate"][0]["faces"], 5120, "stage 1 keeps every template face");
    }
    assert_eq!(dir_names(&outdir).len(), 3 * 6);
}

#[test]
fn baseline_stages_and_determinism() {
    let d = tempdir("baseline");
    let img = render("p2m_table_0.png");
    let go = |name: &str, extra: &[&str]| -> Value {
        let out = d.join(name);
        let mut a = vec!["reconstruct", img.to_str().unwrap(), "-o", out.to_str().unwrap(), "--model", model().to_str().unwrap(), "--json"];
        a.extend_from_slice(extra);
        let o = run(&a);
        assert!(o.status.success(), "{}", stderr(&o));
        json_lines(&stdout(&o)).remove(0)
    };
    let base = go("base.obj", &["--no-prune"]);
    assert_eq!(base["faces"], 5120);
    assert_eq!(base["boundary_loops"], 0);
    assert_eq!(base["euler_characteristic"], 2);
    let s1 = go("s1.obj", &["--stages", "1", "--min-samples-per-face", "3"]);
    assert_eq!(s1["stages"], 1);
    assert_eq!(s1["boundary_loops"], 1);
    assert_eq!(s1["timings_ms"]["deform2"], 0.0);
    // Without extra samples some small faces get none and survive inside the cap: more loops.
    let ragged = go("ragged.obj", &["--stages", "1"]);
    assert!(ragged["boundary_loops"].as_u64().unwrap() >= 1);
    let a = go("a.obj", &["--seed", "7"]);
    let b = go("b.obj", &["--seed", "7", "--threads", "1"]);
    assert_eq!(a["faces"], b["faces"]);
    assert_eq!(b["threads"], 1);
    assert_eq!(std::fs::read(d.join("a.obj")).unwrap(), std::fs::read(d.join("b.obj")).unwrap());
    // Bad stage count: a usage error from clap.
    let o = run(&["reconstruct", img.to_str().unwrap(), "-o", d.join("x.obj").to_str().unwrap(), "--stages", "4"]);
    assert_eq!(o.status.code(), Some(2));
    // --tau T1,T2: thresholds no estimate reaches keep every face; the model's own prune some.
    let keep = go("keep.obj", &["--tau", "100,100"]);
    assert_eq!(keep["faces"], 5120, "{keep}");
    assert_eq!((keep["stats"]["pruned1"].as_u64(), keep["stats"]["pruned2"].as_u64()), (Some(0), Some(0)));
    let o = run(&["reconstruct", img.to_str().unwrap(), "-o", d.join("x.obj").to_str().unwrap(), "--model", model().to_str().unwrap(), "--tau", "0.1"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("two non-negative numbers"), "{}", stderr(&o));
}

#[test]
fn mask_file_is_used() {
    let d = tempdir("mask");
    // A mask that keeps only the left half of the render's object.
    let img = render("p2m_chair_0.png");
    let (w, h) = image::image_dimensions(&img).unwrap();
    let mask = image::GrayImage::from_fn(w, h, |x, y| image::Luma([if x < w / 2 && y > h / 4 && y < 3 * h / 4 { 255 } else { 0 }]));
    let mpath = d.join("mask.png");
    mask.save(&mpath).unwrap();
    let out = d.join("m.obj");
    let o = run(&["reconstruct", img.to_str().unwrap(), "--mask", mpath.to_str().unwrap(), "-o", out.to_str().unwrap(), "--model", &model_arg(), "--json", "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).is_empty(), "--quiet: {}", stderr(&o));
    let j = &json_lines(&stdout(&o))[0];
    assert_eq!(j["image"]["mask"], "file");
    let bb = j["image"]["bbox"].as_array().unwrap();
    assert!(bb[2].as_u64().unwrap() <= (w / 2) as u64);
}

#[test]
fn a_box_cuts_the_object_out_of_a_photo() {
    let d = tempdir("box");
    // A render's object (its alpha is the truth) pasted onto a real photo at a known place.
    let obj = image::open(render("p2m_chair_0.png")).unwrap().into_rgba8();
    let mut photo = image::open(photo("library.jpg")).unwrap().into_rgba8();
    let (px, py) = (photo.width() / 3, photo.height() / 4);
    image::imageops::overlay(&mut photo, &obj, px as i64, py as i64);
    let opaque = image::DynamicImage::ImageRgba8(photo).into_rgb8();
    let img = d.join("pasted.png");
    opaque.save(&img).unwrap();
    let truth: Vec<(u32, u32)> = obj.enumerate_pixels().filter(|p| p.2[3] >= 128).map(|(x, y, _)| (x + px, y + py)).collect();
    let (x0, y0) = (truth.iter().map(|p| p.0).min().unwrap(), truth.iter().map(|p| p.1).min().unwrap());
    let (x1, y1) = (truth.iter().map(|p| p.0).max().unwrap() + 1, truth.iter().map(|p| p.1).max().unwrap() + 1);
    // The true box grown by 10 %.
    let (gw, gh) = ((x1 - x0) as f32 * 0.05, (y1 - y0) as f32 * 0.05);
    let b = format!("{},{},{},{}", x0 as f32 - gw, y0 as f32 - gh, (x1 - x0) as f32 + 2.0 * gw, (y1 - y0) as f32 + 2.0 * gh);
    let (out, seen) = (d.join("b.obj"), d.join("seen.png"));
    let m = model_arg();
    let o = run(&["reconstruct", img.to_str().unwrap(), "--box", &b, "-o", out.to_str().unwrap(), "--model", &m, "--json", "--save-input", seen.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stderr(&o).contains("border"), "a box is not the border estimate: {}", stderr(&o));
    let j = &json_lines(&stdout(&o))[0];
    assert_eq!(j["image"]["mask"], "box", "{j}");
    let jb: Vec<f64> = j["image"]["box"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert_eq!(jb.len(), 4);
    // The cut is about the object: its area near the truth's, its bounding box inside the prompt.
    let area = j["image"]["mask_area"].as_u64().unwrap() as f64;
    assert!(area > 0.6 * truth.len() as f64 && area < 1.5 * truth.len() as f64, "cut {area} px, truth {} px", truth.len());
    let bb: Vec<f64> = j["image"]["bbox"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert!(bb[0] >= jb[0] - 1.0 && bb[1] >= jb[1] - 1.0 && bb[2] <= jb[0] + jb[2] + 1.0 && bb[3] <= jb[1] + jb[3] + 1.0, "{bb:?} in {jb:?}");
    let (pos, faces) = read_obj(&out);
    assert!(!pos.is_empty() && !faces.is_empty());
    // --save-input is the cut-out on the model's background: its corners are background.
    let s = image::open(&seen).unwrap().into_rgb8();
    let bg = s.get_pixel(0, 0);
    assert_eq!(s.get_pixel(s.width() - 1, s.height() - 1), bg);
    // An object stroke (white) left of the box joins the cut: the strokes reach the core.
    let (sx, sy) = (x0 - 30, y0 + 10);
    let strokes = image::GrayImage::from_fn(opaque.width(), opaque.height(), |x, y| image::Luma([if (sx..sx + 10).contains(&x) && (sy..sy + 10).contains(&y) { 255 } else { 128 }]));
    let sp = d.join("strokes.png");
    strokes.save(&sp).unwrap();
    let o = run(&["reconstruct", img.to_str().unwrap(), "--box", &b, "--strokes", sp.to_str().unwrap(), "-o", d.join("s.obj").to_str().unwrap(), "--model", &m, "--json", "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let js = &json_lines(&stdout(&o))[0];
    assert!(js["image"]["mask_area"].as_u64().unwrap() as f64 >= area + 90.0, "{js}");
    assert_eq!(js["image"]["bbox"][0].as_u64().unwrap(), sx as u64, "{js}");

    // Malformed boxes: usage errors (exit 2) that say what is wrong, and no output file.
    let bad = d.join("bad.obj");
    let bad_s = bad.to_str().unwrap();
    let w = opaque.width();
    let outside = format!("{},{},10,10", w + 5, 3);
    for (args, needle) in [
        (vec!["--box", "1,2,3"], "four numbers"),
        (vec!["--box", "NaN,2,3,4"], "not finite"),
        (vec!["--box", "1,2,inf,4"], "not finite"),
        (vec!["--box", "1,2,0,4"], "must be positive"),
        (vec!["--box", "1,2,-5,4"], "must be positive"),
        (vec!["--box", "a,2,3,4"], "not a number"),
        (vec!["--box", &outside], "outside"),
        (vec!["--box", "1,2,3,4", "--box", "1,2,3,4"], "one box per image"),
        (vec!["--box", "1,2,3,4", "--mask", sp.to_str().unwrap()], "cannot be used with"),
        (vec!["--strokes", sp.to_str().unwrap()], "--box"),
    ] {
        let mut a = vec!["reconstruct", img.to_str().unwrap(), "-o", bad_s, "--model", &m];
        a.extend(args.iter().copied());
        expect_failure(&a, 2, needle);
        assert!(!bad.exists(), "{args:?}");
    }
}

fn expect_failure(args: &[&str], code: i32, needle: &str) -> Value {
    let o = run(args);
    assert_eq!(o.status.code(), Some(code), "args {args:?}\nstderr: {}", stderr(&o));
    assert!(stderr(&o).contains(needle), "expected {needle:?} in stderr: {}", stderr(&o));
    json_lines(&stdout(&o)).into_iter().next().unwrap_or(Value::Null)
}

#[test]
fn input_errors_have_codes_and_leave_no_file() {
    let d = tempdir("errors");
    let out = d.join("out.obj");
    let m = model_arg();
    let png = |name: &str, bytes: &[u8]| {
        let p = d.join(name);
        std::fs::write(&p, bytes).unwrap();
        p.display().to_string()
    };
    // Corrupt PNG: a valid header, then garbage instead of image data.
    let corrupt = png("corrupt.png", &png_with_idat(64, 64, b"garbage, not a zlib stream at all"));
    let j = expect_failure(&["reconstruct", &corrupt, "-o", out.to_str().unwrap(), "--model", &m, "--json"], 3, "corrupt.png");
    assert_eq!(j["ok"], false);
    assert_eq!(j["error"]["code"], 3);
    assert_eq!(j["error"]["name"], "input");
    // Zero-size: an empty file, and a PNG whose header says 0x0.
    let empty = png("empty.png", b"");
    expect_failure(&["reconstruct", &empty, "-o", out.to_str().unwrap(), "--model", &m], 3, "empty");
    let zero = png("zero.png", &png_header(0, 0));
    expect_failure(&["reconstruct", &zero, "-o", out.to_str().unwrap(), "--model", &m], 3, "zero.png");
    // 30000x30000 header: rejected from the header, before decoding (fast, no 3.6 GB allocation).
    let huge = png("huge.png", &png_header(30000, 30000));
    expect_failure(&["reconstruct", &huge, "-o", out.to_str().unwrap(), "--model", &m], 4, "30000x30000");
    expect_failure(&["reconstruct", &huge, "-o", out.to_str().unwrap(), "--model", &m, "--max-pixels", "100"], 4, "--max-pixels");
    // Missing file.
    let missing = d.join("nope.png");
    expect_failure(&["reconstruct", missing.to_str().unwrap(), "-o", out.to_str().unwrap(), "--model", &m], 3, "no such file");
    let names = dir_names(&d);
    assert!(!names.iter().any(|n| n.contains("out.obj")), "{names:?}");

    // Unwritable output: the parent "directory" is a regular file.
    let blocker = png("blocker", b"x");
    let bad_out = Path::new(&blocker).join("out.obj");
    let ok_img = render("p2m_chair_0.png");
    let before = dir_names(&d);
    expect_failure(&["reconstruct", ok_img.to_str().unwrap(), "-o", bad_out.to_str().unwrap(), "--model", &m], 6, "out.obj");
    assert_eq!(dir_names(&d), before, "no file left behind");

    // A batch with one bad input: the others are written, the exit code is the first failure's.
    let outdir = d.join("batch");
    let o = run(&["reconstruct", ok_img.to_str().unwrap(), &corrupt, "-o", outdir.to_str().unwrap(), "--model", &m, "--json"]);
    assert_eq!(o.status.code(), Some(3));
    let lines = json_lines(&stdout(&o));
    assert_eq!((lines[0]["ok"].as_bool(), lines[1]["ok"].as_bool()), (Some(true), Some(false)));
    assert_eq!(dir_names(&outdir), vec!["p2m_chair_0.obj"]);

    // Unknown extension: a usage error before anything runs.
    expect_failure(&["reconstruct", ok_img.to_str().unwrap(), "-o", d.join("x.stl").to_str().unwrap(), "--model", &m], 2, ".obj, .ply or .glb");
}

#[test]
fn model_errors() {
    let d = tempdir("model-errors");
    let img = render("p2m_chair_0.png");
    let out = d.join("o.obj");
    let missing = d.join("missing.tmw");
    let o = bin().args(["reconstruct", img.to_str().unwrap(), "-o", out.to_str().unwrap()]).env("TMNET_MODEL", &missing).output().unwrap();
    assert_eq!(o.status.code(), Some(5), "{}", stderr(&o));
    assert!(stderr(&o).contains("TMNET_MODEL") && stderr(&o).contains("no such file"), "{}", stderr(&o));
    let junk = d.join("junk.tmw");
    std::fs::write(&junk, b"TMNW not really a model").unwrap();
    expect_failure(&["reconstruct", img.to_str().unwrap(), "-o", out.to_str().unwrap(), "--model", junk.to_str().unwrap()], 5, "junk.tmw");
    expect_failure(&["inspect", junk.to_str().unwrap()], 5, "junk.tmw");
    let j = expect_failure(&["reconstruct", img.to_str().unwrap(), "-o", out.to_str().unwrap(), "--model", junk.to_str().unwrap(), "--json"], 5, "junk.tmw");
    assert_eq!((j["ok"].as_bool(), j["error"]["code"].as_i64()), (Some(false), Some(5)));
    assert_eq!(dir_names(&d), vec!["junk.tmw"]);
}

#[test]
fn inspect_shows_header_config_and_tensors() {
    let o = run(&["inspect", &model_arg(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(j["format"], "TMNW");
    assert_eq!(j["version"], "1.1");
    assert_eq!(j["config"]["estimator_input"], "xyz");
    assert_eq!(j["checksum_ok"], true);
    assert_eq!(j["loadable"], true);
    assert_eq!(j["config"]["input_size"], 64);
    assert_eq!(j["config"]["latent"], 32);
    assert_eq!(j["metadata"]["name"], "cli-test-synthetic");
    let n = j["tensor_count"].as_u64().unwrap();
    assert_eq!(j["tensors"].as_array().unwrap().len() as u64, n);
    assert!(j["tensors"].as_array().unwrap().iter().any(|t| t["name"] == "encoder.conv1.weight" && t["dtype"] == "f16"));
    assert!(j["parameters"].as_u64().unwrap() > 11_000_000);
    let o = run(&["inspect", &model_arg(), "--tensors"]);
    assert!(o.status.success());
    let s = stdout(&o);
    assert!(s.contains("checksum:") && s.contains("verified") && s.contains("deform1.l1.weight"), "{s}");
}

#[test]
fn bench_reports_best_timings_and_gflops() {
    let o = run(&["bench", "--model", &model_arg(), "--runs", "2", "--warmup", "0", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(j["runs"], 2);
    assert!(j["encoder_gflops"].as_f64().unwrap() > 0.0);
    assert!(j["encoder_macs"].as_u64().unwrap() > 100_000_000);
    assert!(j["best_ms"]["encoder"].as_f64().unwrap() <= j["median_ms"]["encoder"].as_f64().unwrap());
    assert!(j["best_ms"]["total"].as_f64().unwrap() > 0.0);
    assert!(j["isa"].is_string());
}

#[cfg(feature = "closed")]
#[test]
fn closed_output_is_watertight_on_the_examples() {
    let ex = examples();
    assert!(ex.len() >= 3, "examples/images has {} images", ex.len());
    let d = tempdir("closed");
    // All examples in one batch (one model load), OBJ for tobj.
    let mut args: Vec<String> = vec!["reconstruct".into()];
    args.extend(ex.iter().map(|p| p.display().to_string()));
    args.extend(["-o".into(), d.display().to_string(), "--closed".into(), "--model".into(), model_arg(), "--json".into()]);
    let o = bin().args(&args).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    for j in json_lines(&stdout(&o)) {
        assert_eq!(j["closed"]["watertight"], true, "{j}");
        assert!(j["closed"]["samples"].as_u64().unwrap() >= 100_000);
        assert_eq!(j["boundary_loops"], 0);
        assert!(j["closed"]["source_boundary_loops"].as_u64().unwrap() > 0, "the source mesh had holes");
        let (pos, faces) = read_obj(Path::new(j["output"].as_str().unwrap()));
        assert!(faces.len() > 1000);
        assert_eq!(open_edges(&faces), 0, "every edge is shared by exactly two faces");
        assert!(faces.iter().all(|f| f[0] != f[1] && f[1] != f[2] && f[0] != f[2]));
        assert_eq!(j["vertices"].as_u64().unwrap() as usize, pos.len());
    }
}

#[cfg(feature = "closed")]
#[test]
fn closed_glb_reads_back() {
    let d = tempdir("closed-glb");
    let out = d.join("c.glb");
    let o = run(&["reconstruct", render("p2m_airplane_0.png").to_str().unwrap(), "-o", out.to_str().unwrap(), "--closed", "--closed-depth", "6", "--model", &model_arg()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (_, _, faces) = read_glb(&out);
    assert_eq!(open_edges(&faces), 0);
}

/// The trained default model on a bundled example (skipped when models/tmnet-lite-default.tmw is absent).
#[test]
fn default_model_on_an_example() {
    let Some(m) = shipped_model() else { return };
    let ex = examples();
    let d = tempdir("default-model");
    let out = d.join("e.obj");
    let o = bin().args(["reconstruct", ex[0].to_str().unwrap(), "-o", out.to_str().unwrap(), "--json"]).env("TMNET_MODEL", &m).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let j = &json_lines(&stdout(&o))[0];
    let (_, faces) = read_obj(&out);
    assert!(!faces.is_empty());
    assert_eq!(j["faces"].as_u64().unwrap() as usize, faces.len());
}

#[cfg(all(feature = "data", feature = "eval"))]
#[test]
fn data_build_then_eval() {
    let d = tempdir("eval");
    let ds = d.join("ds");
    let o = run(&["data", "build", "--out", ds.to_str().unwrap(), "--procedural-per-category", "2", "--views", "1", "--categories", "chair,table", "--points", "1000", "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(ds.join("manifest.json").is_file());
    let report = d.join("report.md");
    let o = run(&[
        "eval", ds.to_str().unwrap(), "--model", &model_arg(), "--split", "train", "--max-shapes", "2", "--protocol", "readme", "--no-emd", "--json", "-q", "-o",
        report.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: Value = serde_json::from_str(&stdout(&o)).unwrap();
    let cols: Vec<&str> = j["columns"].as_array().unwrap().iter().map(|c| c["column"].as_str().unwrap()).collect();
    assert_eq!(cols, ["baseline (deform only)", "+ topology modification", "+ boundary refinement"]);
    assert!(j["columns"][0]["class_mean"]["cd"].as_f64().unwrap() > 0.0);
    assert!(std::fs::read_to_string(&report).unwrap().contains("| category |"));
    // The tau sweep: one column per threshold and the plot. tau = 100 prunes nothing, so that
    // column equals the baseline carried through every stage; tau = 0 prunes every face.
    let plot = d.join("tau.png");
    let o = run(&[
        "eval", ds.to_str().unwrap(), "--model", &model_arg(), "--split", "train", "--max-shapes", "2", "--protocol", "readme", "--no-emd", "--json", "-q",
        "--columns", "baseline", "--tau-sweep", "0.1,100,100/0", "--tau-plot", plot.to_str().unwrap(), "--min-samples-per-face", "3",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: Value = serde_json::from_str(&stdout(&o)).unwrap();
    let cols: Vec<&str> = j["columns"].as_array().unwrap().iter().map(|c| c["column"].as_str().unwrap()).collect();
    assert_eq!(cols, ["baseline (deform only)", "tau=0.1", "tau=100", "tau=100/0"]);
    let cd = |i: usize| j["columns"][i]["class_mean"]["cd"].as_f64().unwrap();
    assert!(cd(1) > 0.0 && cd(2) > 0.0 && cd(1) != cd(2), "{} {}", cd(1), cd(2));
    // `100/0`: stage 1 prunes nothing, stage 2 prunes every face it can (a threshold of its own).
    assert_ne!(j["columns"][3]["class_mean"]["cd"].as_f64(), Some(cd(2)), "a stage-2 threshold of its own changes the column");
    let png = std::fs::read(&plot).unwrap();
    assert!(png.starts_with(b"\x89PNG"), "tau plot is a PNG");
    // The oracle columns: stage 1 pruned by the true distance to the GT. A threshold nothing exceeds
    // gives the baseline's mesh (same samples, same metrics); a small one removes far faces, so the
    // prediction -> GT term falls.
    let o = run(&[
        "eval", ds.to_str().unwrap(), "--model", &model_arg(), "--split", "train", "--max-shapes", "2", "--protocol", "readme", "--no-emd", "--json", "-q",
        "--columns", "baseline", "--oracle-tau", "1000,0.3",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: Value = serde_json::from_str(&stdout(&o)).unwrap();
    let cols: Vec<&str> = j["columns"].as_array().unwrap().iter().map(|c| c["column"].as_str().unwrap()).collect();
    assert_eq!(cols, ["baseline (deform only)", "oracle tau=1000", "oracle tau=0.3"]);
    let m = |i: usize, k: &str| j["columns"][i]["class_mean"][k].as_f64().unwrap();
    assert_eq!(m(1, "cd"), m(0, "cd"), "an oracle that prunes nothing is the baseline");
    assert!(m(2, "a_to_b") < m(0, "a_to_b"), "oracle {} baseline {}", m(2, "a_to_b"), m(0, "a_to_b"));
    expect_failure(&["eval", ds.to_str().unwrap(), "--model", &model_arg(), "--oracle-tau=-1"], 2, "--oracle-tau");
    expect_failure(&["eval", ds.to_str().unwrap(), "--model", &model_arg(), "--tau-sweep=0.1,-1"], 2, "--tau-sweep");
    expect_failure(&["eval", ds.to_str().unwrap(), "--model", &model_arg(), "--tau-sweep=0.1/x"], 2, "--tau-sweep");
    // A point-cloud (TMNet-AE) model reads each shape's own GT points, the same draw every run,
    // and the input size changes the result.
    let ae = points_model().to_str().unwrap();
    let ae_eval = |n: &str| {
        let o = run(&["eval", ds.to_str().unwrap(), "--model", ae, "--split", "train", "--max-shapes", "2", "--protocol", "readme", "--no-emd", "--json", "-q", "--input-points", n]);
        assert!(o.status.success(), "{}", stderr(&o));
        let j: Value = serde_json::from_str(&stdout(&o)).unwrap();
        assert_eq!(j["columns"].as_array().unwrap().len(), 3);
        j["columns"][0]["class_mean"]["cd"].as_f64().unwrap()
    };
    let (a, b, c) = (ae_eval("500"), ae_eval("500"), ae_eval("100"));
    assert!(a > 0.0 && a == b && a != c, "{a} {b} {c}");
    // A folder that is not a dataset.
    expect_failure(&["eval", d.to_str().unwrap(), "--model", &model_arg()], 3, "manifest.json");
}

/// 2500 points on a wavy closed surface (the paper's autoencoder input size), deterministic.
fn cloud() -> Vec<[f32; 3]> {
    let n = 2500;
    (0..n)
        .map(|i| {
            // Fibonacci sphere, radially modulated.
            let y = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
            let r = (1.0 - y * y).sqrt();
            let phi = i as f32 * 2.399_963;
            let s = 0.45 * (1.0 + 0.2 * (3.0 * phi).sin() * r);
            [s * r * phi.cos(), s * y, s * r * phi.sin()]
        })
        .collect()
}

#[test]
fn point_clouds_in_three_formats_give_one_mesh() {
    let d = tempdir("points");
    let pts = cloud();
    let xyz: String = pts.iter().map(|p| format!("{} {} {}\n", p[0], p[1], p[2])).collect();
    std::fs::write(d.join("a.xyz"), format!("# x y z\n{xyz}")).unwrap();
    let obj: String = pts.iter().map(|p| format!("v {} {} {}\n", p[0], p[1], p[2])).collect();
    std::fs::write(d.join("b.obj"), format!("o cloud\n{obj}")).unwrap();
    let mut ply = format!("ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nend_header\n", pts.len()).into_bytes();
    for p in &pts {
        for c in p {
            ply.extend_from_slice(&c.to_le_bytes());
        }
    }
    std::fs::write(d.join("c.ply"), &ply).unwrap();
    let out = d.join("out");
    let m = points_model().display().to_string();
    let ins: Vec<String> = ["a.xyz", "b.obj", "c.ply"].iter().map(|n| d.join(n).display().to_string()).collect();
    let mut args = vec!["reconstruct", "--model", &m, "-o", out.to_str().unwrap(), "--json", "--min-samples-per-face", "3", "--points"];
    args.extend(ins.iter().map(String::as_str));
    let o = run(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let lines = json_lines(&stdout(&o));
    assert_eq!(lines.len(), 3);
    for (j, fmt) in lines.iter().zip(["xyz", "obj", "ply"]) {
        assert_eq!(j["ok"], true, "{j}");
        assert_eq!(j["points"]["count"], 2500);
        assert_eq!(j["points"]["format"], fmt);
        assert!(j["image"].is_null());
        assert_eq!(j["model"]["name"], "cli-test-synthetic-ae");
        assert_eq!(j["stages"], 3);
        assert!(j["timings_ms"]["encoder"].as_f64().unwrap() > 0.0);
    }
    // The same points (ASCII decimal round-trips f32 exactly) give the same mesh.
    let names = dir_names(&out);
    assert_eq!(names.len(), 3, "{names:?}");
    let read: Vec<_> = names.iter().map(|n| read_obj(&out.join(n))).collect();
    assert!(read[0].1.len() > 2000, "{} faces", read[0].1.len());
    assert_eq!(lines[0]["faces"].as_u64().unwrap() as usize, read[0].1.len());
    for r in &read[1..] {
        assert_eq!(r, &read[0]);
    }
    assert!(lines[0]["stats"]["pruned1"].as_u64().unwrap() > 0);
    // The engine's answer for the same points, through the library.
    let bytes = std::fs::read(points_model()).unwrap();
    let engine = tmnet_lite::Engine::new(tmnet_lite::Weights::from_bytes(&bytes).unwrap(), Default::default()).unwrap();
    let opts = tmnet_lite::ReconstructOptions { min_samples_per_face: 3, ..Default::default() };
    let rec = engine.reconstruct_points(&pts, &opts).unwrap();
    assert_eq!(rec.mesh.faces.len(), read[0].1.len());
}

#[test]
fn point_cloud_errors() {
    let d = tempdir("points-errors");
    let out = d.join("o.obj");
    let o = out.to_str().unwrap();
    let pm = points_model().display().to_string();
    let im = model_arg();
    let f = |name: &str, bytes: &[u8]| {
        let p = d.join(name);
        std::fs::write(&p, bytes).unwrap();
        p.display().to_string()
    };
    let good = f("g.xyz", b"0 0 0\n0.1 0.2 0.3\n-0.2 0.1 0\n");
    // Wrong kind of model for the input, both ways: usage errors.
    expect_failure(&["reconstruct", "--points", &good, "-o", o, "--model", &im], 2, "point-cloud model");
    expect_failure(&["reconstruct", &render("p2m_chair_0.png").display().to_string(), "-o", o, "--model", &pm], 2, "--points");
    // Bad files: input errors naming the file and the line.
    let bad = f("bad.xyz", b"0 0 0\n1 2 oops\n");
    let j = expect_failure(&["reconstruct", "--points", &bad, "-o", o, "--model", &pm, "--json"], 3, "line 2: 'oops' is not a number");
    assert_eq!(j["error"]["name"], "input");
    let trunc = f("t.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0");
    expect_failure(&["reconstruct", "--points", &trunc, "-o", o, "--model", &pm], 3, "the file has 4");
    expect_failure(&["reconstruct", "--points", &good, "-o", o, "--model", &pm, "--max-points", "2"], 4, "--max-points");
    expect_failure(&["reconstruct", "--points", &f("e.xyz", b""), "-o", o, "--model", &pm], 3, "empty");
    expect_failure(&["reconstruct", "--points", &d.join("missing.ply").display().to_string(), "-o", o, "--model", &pm], 3, "missing.ply");
    assert!(!out.exists(), "no output left behind");
}

/// The shipped image model reconstructs shapes it never saw (procedural shapes of a seed other
/// than the training set's, 48 of chair, table, bench, plane), on the literature's protocol
/// (`--protocol bbox`, issue #22): full TMNet's class-mean F-score at 2 % of the diagonal at least
/// 0.76 and its class-mean CD x1000 at most 0.95, and the two stages help: full TMNet's CD is at
/// most 88 % of its own deform-only baseline's in the class mean and on chairs, at most 80 % on
/// tables, and no category more than 5 % worse (`docs/results.md` has the test-split figures).
/// Measured (session 17: `lt` continued to 4800 steps, + `es` + `d2` + `e2` warm from session
/// 16's): F@2 % 0.768, CD 1.085 -> 0.921 (85 %), chair 1.948 -> 1.675 (86 %), table 70 %, bench
/// 88 %, plane 0.666 -> 0.681 (102 %: the second stage does not help these planes; on the
/// validation split it does, -6 %). Session 16's file gave F@2 % 0.762 and CD 0.980 and fails
/// the CD bound; session 14's 0.726 and 1.223; the native-trainer default (`fr4`) about 0.33 at 2 %.
#[cfg(all(feature = "data", feature = "eval"))]
#[test]
fn default_model_reconstructs_unseen_shapes_and_topology_modification_helps() {
    let Some(m) = shipped_model() else { return };
    let d = tempdir("default-topology");
    let ds = d.join("ds");
    let o = run(&["data", "build", "--out", ds.to_str().unwrap(), "--procedural-per-category", "12", "--views", "1", "--categories", "chair,table,bench,plane", "--seed", "8", "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(&["eval", ds.to_str().unwrap(), "--model", m.to_str().unwrap(), "--split", "train", "--protocol", "bbox", "--json", "-q", "--columns", "baseline,full"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: Value = serde_json::from_str(&stdout(&o)).unwrap();
    let (base, full) = (&j["columns"][0], &j["columns"][1]);
    assert_eq!(full["class_mean"]["fscore_thresholds"][1].as_f64(), Some(0.02));
    let f2 = full["class_mean"]["fscore"][1].as_f64().unwrap();
    assert!(f2 >= 0.76, "full TMNet, class-mean F-score at 2 %: {f2}");
    let (b, f) = (base["class_mean"]["cd"].as_f64().unwrap(), full["class_mean"]["cd"].as_f64().unwrap());
    assert!(f * 1000.0 <= 0.95, "full TMNet, class-mean CD x1000: {}", f * 1000.0);
    assert!(f <= 0.88 * b, "class-mean CD: full {f} vs deform-only {b}");
    let cats = base["categories"].as_array().unwrap();
    assert_eq!(cats.len(), 4);
    for (cb, cf) in cats.iter().zip(full["categories"].as_array().unwrap()) {
        let (x, y) = (cb["cd"].as_f64().unwrap(), cf["cd"].as_f64().unwrap());
        assert!(y <= x * 1.05, "{}: full {y} vs deform-only {x}", cb["category"]);
        if cb["category"] == "chair" {
            assert!(y <= 0.88 * x, "chair: full {y} vs deform-only {x}");
        }
        if cb["category"] == "table" {
            assert!(y <= 0.80 * x, "table: full {y} vs deform-only {x}");
        }
    }
}

/// The shipped TMNet-AE (`models/tmnet-lite-ae.tmw`) reconstructs unseen procedural shapes (seed 8,
/// not the training set's 2019) from 2500 of their GT points: F-score at 2 % of the diagonal,
/// literature protocol (`--protocol bbox`), deform only, class mean at least 0.75 (issue #22's
/// criterion 2) and every category at least 0.6 (`docs/results.md` has the test split). Measured
/// (`ae3`, session 15): 0.777 (plane 0.872, bench 0.881, chair 0.635, table 0.719); session 10's
/// `ae1` gives 0.722 (chair 0.566) and fails, the burn-trained `ae2` 0.184.
#[cfg(all(feature = "data", feature = "eval"))]
#[test]
fn ae_model_reconstructs_unseen_shapes() {
    let Some(m) = shipped_file("tmnet-lite-ae.tmw") else { return };
    let d = tempdir("ae-unseen");
    let ds = d.join("ds");
    let o = run(&["data", "build", "--out", ds.to_str().unwrap(), "--procedural-per-category", "12", "--views", "1", "--categories", "chair,table,bench,plane", "--seed", "8", "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(&["eval", ds.to_str().unwrap(), "--model", m.to_str().unwrap(), "--split", "train", "--protocol", "bbox", "--json", "-q", "--columns", "baseline"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: Value = serde_json::from_str(&stdout(&o)).unwrap();
    let base = &j["columns"][0];
    assert_eq!(base["class_mean"]["fscore_thresholds"][1].as_f64(), Some(0.02));
    let f = base["class_mean"]["fscore"][1].as_f64().unwrap();
    assert!(f >= 0.75, "class-mean F-score at 2 %: {f}");
    for c in base["categories"].as_array().unwrap() {
        let fc = c["fscore"][1].as_f64().unwrap();
        assert!(fc >= 0.6, "{}: F-score at 2 % {fc}", c["category"]);
    }
}

/// `models/tmnet-lite-default.tmw`, or `None` (and a note on stderr) in a checkout without it.
fn shipped_model() -> Option<std::path::PathBuf> {
    shipped_file("tmnet-lite-default.tmw")
}

/// `models/NAME`, or `None` (and a note on stderr) in a checkout without it.
fn shipped_file(name: &str) -> Option<std::path::PathBuf> {
    let m = repo_root().join("models").join(name);
    if m.is_file() {
        Some(m)
    } else {
        eprintln!("skipped: {} does not exist", m.display());
        None
    }
}
