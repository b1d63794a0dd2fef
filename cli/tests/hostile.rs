//! Hostile inputs to the `tmnet-lite` binary (issue 27): devices, FIFOs, directories and oversized
//! files given as the model, an image, a mask or a point cloud; outputs that would overwrite an
//! input; truncated images.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Output, Stdio};
use std::time::{Duration, Instant};

use common::*;

/// A fresh, empty directory under the system's temporary directory.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tmnet-cli-hostile-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Run `tmnet-lite ARGS`, killing it (and failing) if it is still running after 30 s. On unix its
/// address space is capped at 8 GiB (`ulimit -v`), so a regression that reads a device without
/// bound aborts quickly instead of exhausting the machine's memory.
fn run_bounded(args: &[&str]) -> Output {
    let mut cmd = if cfg!(unix) && Path::new("/bin/sh").exists() {
        let mut c = std::process::Command::new("/bin/sh");
        c.arg("-c").arg("ulimit -v 8388608 2>/dev/null; exec \"$0\" \"$@\"").arg(env!("CARGO_BIN_EXE_tmnet-lite")).env_remove("TMNET_MODEL");
        c
    } else {
        bin()
    };
    let mut child = cmd.args(args).stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("tmnet-lite {args:?} still running after 30 s (blocked or reading without bound)");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

fn expect(args: &[&str], code: i32, needles: &[&str]) -> String {
    let o = run_bounded(args);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(code), "args {args:?}\nstderr: {e}");
    for n in needles {
        assert!(e.contains(n), "expected {n:?} in stderr of {args:?}: {e}");
    }
    e
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn dir_names(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

fn example(name: &str) -> PathBuf {
    repo_root().join("examples/images").join(name)
}

fn xyz() -> String {
    (0..500)
        .map(|i| {
            let t = i as f32 * 0.1;
            format!("{} {} {}\n", 0.4 * t.cos(), (i as f32 / 250.0) - 1.0, 0.4 * t.sin())
        })
        .collect()
}

#[cfg(unix)]
#[test]
fn devices_through_symlinks_are_typed_errors_at_once() {
    let d = scratch("dev");
    let out = d.join("o.obj");
    let img = example("chair.png");
    let m = model().display().to_string();
    let z = |name: &str| {
        let p = d.join(name);
        std::os::unix::fs::symlink("/dev/zero", &p).unwrap();
        p
    };
    let (zm, zi, zp) = (z("z.tmw"), z("z.png"), z("z.xyz"));
    let t0 = Instant::now();
    expect(&["reconstruct", s(&img), "-o", s(&out), "--model", s(&zm)], 5, &["z.tmw", "character device"]);
    expect(&["inspect", s(&zm)], 5, &["z.tmw", "character device"]);
    let o = bin().args(["reconstruct", s(&img), "-o", s(&out)]).env("TMNET_MODEL", &zm).output().unwrap();
    assert_eq!(o.status.code(), Some(5), "{}", stderr(&o));
    expect(&["reconstruct", s(&zi), "-o", s(&out), "--model", &m], 3, &["z.png", "character device"]);
    expect(&["reconstruct", s(&img), "--mask", s(&zi), "-o", s(&out), "--model", &m], 3, &["z.png", "character device"]);
    expect(&["reconstruct", "--points", s(&zp), "-o", s(&out), "--model", s(points_model())], 3, &["z.xyz", "character device"]);
    assert!(t0.elapsed() < Duration::from_secs(60), "took {:?}", t0.elapsed());
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&d);
}

#[cfg(unix)]
#[test]
fn fifos_are_refused_without_blocking() {
    let d = scratch("fifo");
    let fifo = |name: &str| -> Option<PathBuf> {
        let p = d.join(name);
        match std::process::Command::new("mkfifo").arg(&p).status() {
            Ok(st) if st.success() => Some(p),
            _ => None,
        }
    };
    let Some(fm) = fifo("m.tmw") else {
        eprintln!("mkfifo unavailable: skipped");
        return;
    };
    let (fi, fp) = (fifo("i.png").unwrap(), fifo("p.ply").unwrap());
    let out = d.join("o.obj");
    let img = example("chair.png");
    let m = model().display().to_string();
    expect(&["reconstruct", s(&img), "-o", s(&out), "--model", s(&fm)], 5, &["m.tmw", "FIFO"]);
    expect(&["reconstruct", s(&fi), "-o", s(&out), "--model", &m], 3, &["i.png", "FIFO"]);
    expect(&["reconstruct", s(&img), "--mask", s(&fi), "-o", s(&out), "--model", &m], 3, &["i.png", "FIFO"]);
    expect(&["reconstruct", "--points", s(&fp), "-o", s(&out), "--model", s(points_model())], 3, &["p.ply", "FIFO"]);
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn directories_and_oversized_files_are_refused_before_reading() {
    let d = scratch("kinds");
    let out = d.join("o.obj");
    let m = model().display().to_string();
    let sub = d.join("folder.png");
    std::fs::create_dir(&sub).unwrap();
    expect(&["reconstruct", s(&sub), "-o", s(&out), "--model", &m], 3, &["folder.png", "a directory"]);
    expect(&["reconstruct", s(&example("chair.png")), "-o", s(&out), "--model", s(&sub)], 5, &["folder.png", "a directory"]);
    // Sparse files one byte over the limits: refused from their size, nothing is read.
    let big = |name: &str, len: u64| {
        let p = d.join(name);
        std::fs::File::create(&p).unwrap().set_len(len).unwrap();
        p
    };
    let bi = big("big.png", (256 << 20) + 1);
    expect(&["reconstruct", s(&bi), "-o", s(&out), "--model", &m], 4, &["big.png", "above the limit", "256 MiB"]);
    let bm = big("big.tmw", (1 << 30) + 1);
    expect(&["reconstruct", s(&example("chair.png")), "-o", s(&out), "--model", s(&bm)], 5, &["big.tmw", "above the limit", "1 GiB"]);
    let bp = big("big.xyz", (256 << 20) + 1);
    expect(&["reconstruct", "--points", s(&bp), "-o", s(&out), "--model", s(points_model())], 4, &["big.xyz", "above the limit", "256 MiB"]);
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn outputs_never_overwrite_inputs() {
    let d = scratch("same");
    let m = model().display().to_string();
    // An image whose name has a mesh extension (formats are detected from the content).
    let img = d.join("chair.glb");
    std::fs::copy(example("chair.png"), &img).unwrap();
    let mask = d.join("mask.png");
    std::fs::copy(example("chair.png"), &mask).unwrap();
    let model_copy = d.join("model.ply");
    std::fs::copy(model(), &model_copy).unwrap();
    let cloud = d.join("cloud.obj");
    std::fs::write(&cloud, xyz().lines().map(|l| format!("v {l}\n")).collect::<String>()).unwrap();
    let staged = d.join("o.stage1.obj");
    std::fs::write(&staged, xyz()).unwrap();
    let snapshot = |d: &Path| -> Vec<(String, Vec<u8>)> { dir_names(d).into_iter().map(|n| (n.clone(), std::fs::read(d.join(&n)).unwrap_or_default())).collect() };
    let before = snapshot(&d);
    let pm = points_model().display().to_string();
    expect(&["reconstruct", s(&img), "-o", s(&img), "--model", &m], 2, &["-o", s(&img), "input image", "same file"]);
    let spelled = d.join(".").join("chair.glb");
    expect(&["reconstruct", s(&img), "-o", s(&spelled), "--model", &m], 2, &["same file"]);
    expect(&["reconstruct", s(&img), "-o", s(&d.join("x.obj")), "--save-input", s(&img), "--model", &m], 2, &["--save-input", "input image", "same file"]);
    expect(&["reconstruct", s(&img), "--mask", s(&mask), "-o", s(&d.join("x.obj")), "--save-input", s(&mask), "--model", &m], 2, &["--mask file", s(&mask)]);
    expect(&["reconstruct", s(&img), "-o", s(&model_copy), "--model", s(&model_copy)], 2, &["model", s(&model_copy), "same file"]);
    expect(&["reconstruct", "--points", s(&cloud), "-o", s(&cloud), "--model", &pm], 2, &["input point cloud", s(&cloud)]);
    // --keep-intermediate writes o.stage1.obj beside o.obj: that is an input here.
    expect(&["reconstruct", "--points", s(&staged), "-o", s(&d.join("o.obj")), "--keep-intermediate", "--model", &pm], 2, &["--keep-intermediate", s(&staged)]);
    #[cfg(unix)]
    {
        let link = d.join("link.obj");
        std::os::unix::fs::symlink(&cloud, &link).unwrap();
        expect(&["reconstruct", "--points", s(&cloud), "-o", s(&link), "--model", &pm], 2, &[s(&link), s(&cloud), "same file"]);
        std::fs::remove_file(&link).unwrap();
    }
    assert_eq!(snapshot(&d), before, "every input untouched, nothing written");
    // A different output in the same folder is fine.
    let o = run_bounded(&["reconstruct", "--points", s(&cloud), "-o", s(&d.join("mesh.obj")), "--model", &pm, "--min-samples-per-face", "3"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn truncated_images_are_input_errors() {
    let d = scratch("truncated");
    let m = model().display().to_string();
    let png = std::fs::read(example("chair.png")).unwrap();
    // The example as a JPEG (no alpha: composited onto white first).
    let rgba = image::load_from_memory(&png).unwrap().to_rgba8();
    let rgb = image::RgbImage::from_fn(rgba.width(), rgba.height(), |x, y| {
        let p = rgba.get_pixel(x, y);
        let a = p[3] as f32 / 255.0;
        image::Rgb([0, 1, 2].map(|c| (p[c] as f32 * a + 255.0 * (1.0 - a)).round() as u8))
    });
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 90).encode_image(&rgb).unwrap();
    let full = d.join("full.jpg");
    std::fs::write(&full, &jpeg).unwrap();
    let out = d.join("o.obj");
    let o = run_bounded(&["reconstruct", s(&full), "-o", s(&out), "--model", &m]);
    assert!(o.status.success(), "the whole JPEG reconstructs: {}", stderr(&o));
    std::fs::remove_file(&out).unwrap();
    for (name, bytes) in [("half.jpg", &jpeg[..jpeg.len() / 2]), ("third.jpg", &jpeg[..jpeg.len() / 3]), ("half.png", &png[..png.len() / 2])] {
        let p = d.join(name);
        std::fs::write(&p, bytes).unwrap();
        expect(&["reconstruct", s(&p), "-o", s(&out), "--model", &m], 3, &[name, "truncated"]);
        // As a mask too.
        expect(&["reconstruct", s(&full), "--mask", s(&p), "-o", s(&out), "--model", &m], 3, &[name, "truncated"]);
        assert!(!out.exists(), "nothing written for {name}");
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// `--save-input` is written with the meshes, after the reconstruction succeeded: a run that fails
/// afterwards (here: the mesh cannot be written) leaves neither the framed image nor any
/// intermediate (issue 27, item 5).
#[test]
fn save_input_is_not_left_behind_when_the_run_fails() {
    let d = scratch("save-input");
    let m = model().display().to_string();
    let img = example("chair.png");
    let framed = d.join("framed.png");
    // -o inside a regular file, and inside a folder that does not exist: exit 6.
    std::fs::write(d.join("blocker"), b"not a folder").unwrap();
    for out in [d.join("blocker").join("o.obj"), d.join("missing").join("o.obj")] {
        expect(&["reconstruct", s(&img), "-o", s(&out), "--save-input", s(&framed), "--model", &m], 6, &[s(&out)]);
        assert!(!framed.exists(), "--save-input left behind for -o {}", out.display());
    }
    // The main output is a folder (a template names it, so it is not taken as an output folder):
    // the intermediates and the framed image are written first, then removed again.
    let target = d.join("chair.obj");
    std::fs::create_dir(&target).unwrap();
    let template = d.join("{stem}.obj");
    expect(&["reconstruct", s(&img), "-o", s(&template), "--keep-intermediate", "--save-input", s(&framed), "--model", &m], 6, &["chair.obj"]);
    assert_eq!(dir_names(&d), ["blocker", "chair.obj"], "nothing left but what was there");
    assert!(dir_names(&target).is_empty());
    // The same run with a writable output writes the framed image too.
    let ok = d.join("ok.obj");
    let o = run_bounded(&["reconstruct", s(&img), "-o", s(&ok), "--save-input", s(&framed), "--model", &m]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(ok.is_file() && framed.is_file());
    assert_eq!(image::open(&framed).unwrap().width() as usize, INPUT);
    let _ = std::fs::remove_dir_all(&d);
}

/// TGA has no signature: a file named `.tga` (any case) is decoded as TGA when its content matches
/// no other format; the same bytes under another name are an unknown format (issue 27, item 7).
#[test]
fn tga_is_recognised_by_its_extension() {
    let d = scratch("tga");
    let m = model().display().to_string();
    let rgba = image::open(example("chair.png")).unwrap().to_rgba8();
    let tga = d.join("chair.tga");
    rgba.save_with_format(&tga, image::ImageFormat::Tga).unwrap();
    let upper = d.join("CHAIR.TGA");
    std::fs::copy(&tga, &upper).unwrap();
    let other = d.join("chair.img");
    std::fs::copy(&tga, &other).unwrap();
    let (from_png, from_tga, from_upper) = (d.join("png.obj"), d.join("tga.obj"), d.join("upper.obj"));
    for (input, out) in [(example("chair.png"), &from_png), (tga.clone(), &from_tga), (upper.clone(), &from_upper)] {
        let o = run_bounded(&["reconstruct", s(&input), "-o", s(out), "--model", &m]);
        assert!(o.status.success(), "{}: {}", input.display(), stderr(&o));
    }
    let png_mesh = std::fs::read(&from_png).unwrap();
    assert!(std::fs::read(&from_tga).unwrap() == png_mesh, "the TGA gives the PNG's mesh");
    assert!(std::fs::read(&from_upper).unwrap() == png_mesh);
    // As a mask too.
    let o = run_bounded(&["reconstruct", s(&example("chair.png")), "--mask", s(&tga), "-o", s(&d.join("masked.obj")), "--model", &m]);
    assert!(o.status.success(), "{}", stderr(&o));
    expect(&["reconstruct", s(&other), "-o", s(&d.join("x.obj")), "--model", &m], 3, &["chair.img", "unknown image format", ".tga"]);
    // Garbage named .tga: an input error, not a crash.
    let junk = d.join("junk.tga");
    std::fs::write(&junk, b"\x00\x00\x63this is not a TGA file at all").unwrap();
    let o = run_bounded(&["reconstruct", s(&junk), "-o", s(&d.join("x.obj")), "--model", &m]);
    assert!(matches!(o.status.code(), Some(3) | Some(4)), "{:?}: {}", o.status, stderr(&o));
    assert!(!d.join("x.obj").exists());
    let _ = std::fs::remove_dir_all(&d);
}

/// `--precision bf16` on a CPU without AVX512-BF16 is a usage error (exit 2) naming the missing
/// instruction sets, checked before the model is read (issue 27, item 7: it was exit 5).
#[test]
fn bf16_without_avx512_bf16_is_a_usage_error() {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512bf16") {
        eprintln!("this CPU has AVX512-BF16: skipped");
        return;
    }
    let d = scratch("bf16");
    let out = d.join("o.obj");
    let m = model().display().to_string();
    let img = example("chair.png");
    let e = expect(&["reconstruct", s(&img), "-o", s(&out), "--precision", "bf16", "--model", &m], 2, &["--precision bf16", "AVX512-BF16", "lacks"]);
    #[cfg(target_arch = "x86_64")]
    assert!(e.contains("avx512bf16"), "names the missing instruction set: {e}");
    let _ = e;
    expect(&["bench", "-n", "1", "--warmup", "0", "--precision", "bf16", "--model", &m], 2, &["AVX512-BF16"]);
    // Before the model: a missing model does not change the answer.
    expect(&["reconstruct", s(&img), "-o", s(&out), "--precision", "bf16", "--model", s(&d.join("none.tmw"))], 2, &["AVX512-BF16"]);
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&d);
}

/// `--threads` above 64 (the engine's maximum) is a usage error, not a silent clamp (issue 27,
/// item 7); 64 itself is accepted and used.
#[test]
fn threads_above_the_maximum_are_usage_errors() {
    let d = scratch("threads");
    let cloud = d.join("c.xyz");
    std::fs::write(&cloud, xyz()).unwrap();
    let out = d.join("o.obj");
    let pm = points_model().display().to_string();
    for n in ["65", "10000", "18446744073709551615"] {
        expect(&["reconstruct", "--points", s(&cloud), "-o", s(&out), "--threads", n, "--model", &pm], 2, &["--threads", "64"]);
    }
    expect(&["bench", "-n", "1", "--threads", "65", "--model", s(model())], 2, &["--threads", "64"]);
    assert!(!out.exists());
    let o = run_bounded(&["reconstruct", "--points", s(&cloud), "-o", s(&out), "--threads", "64", "--json", "--model", &pm]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    assert_eq!(j["threads"], 64);
    let _ = std::fs::remove_dir_all(&d);
}

/// `--closed-depth` stops at 8 (about 0.65 GB peak; depth 9 needed 4.5 GB, depth 10 8.6 GB):
/// deeper is a usage error before anything runs (issue 27, item 3).
#[test]
fn closed_depth_is_capped_where_the_grid_fits() {
    let d = scratch("depth");
    let out = d.join("o.obj");
    let m = model().display().to_string();
    let t0 = Instant::now();
    for depth in ["9", "10", "255"] {
        expect(&["reconstruct", s(&example("chair.png")), "-o", s(&out), "--closed", "--closed-depth", depth, "--model", &m], 2, &["--closed-depth", "3..=8"]);
    }
    assert!(t0.elapsed() < Duration::from_secs(20), "refused at once: {:?}", t0.elapsed());
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&d);
}

/// A 100-byte PNG whose header declares 60000 x 60000 pixels is refused from its header (exit 4)
/// whatever `--max-pixels` says: values above the engine's 2^26 are lowered to it with a warning,
/// so the decoder never allocates for it (issue 27, item 3; it asked for 14 GB before).
#[test]
fn huge_png_headers_are_refused_whatever_max_pixels_says() {
    let d = scratch("huge");
    let png = d.join("huge.png");
    std::fs::write(&png, png_header(60000, 60000)).unwrap();
    let out = d.join("o.obj");
    let m = model().display().to_string();
    let t0 = Instant::now();
    expect(&["reconstruct", s(&png), "-o", s(&out), "--model", &m], 4, &["60000x60000", "above the limit of 67108864"]);
    for raised in ["4000000000", "18446744073709551615"] {
        let e = expect(&["reconstruct", s(&png), "-o", s(&out), "--max-pixels", raised, "--model", &m], 4, &["60000x60000", "above the limit of 67108864"]);
        assert!(e.contains("warning: --max-pixels") && e.contains("engine's limit"), "{e}");
        // As a mask, and in bench.
        expect(&["reconstruct", s(&example("chair.png")), "--mask", s(&png), "-o", s(&out), "--max-pixels", raised, "--model", &m], 4, &["60000x60000"]);
        expect(&["bench", "--image", s(&png), "--max-pixels", raised, "--model", &m], 4, &["60000x60000"]);
    }
    // --quiet drops the warning, not the error.
    let e = expect(&["reconstruct", s(&png), "-o", s(&out), "--max-pixels", "4000000000", "-q", "--model", &m], 4, &["60000x60000"]);
    assert!(!e.contains("warning"), "{e}");
    // A lower --max-pixels still applies.
    expect(&["reconstruct", s(&example("chair.png")), "-o", s(&out), "--max-pixels", "1000", "--model", &m], 4, &["above the limit of 1000", "--max-pixels"]);
    assert!(t0.elapsed() < Duration::from_secs(60), "refused from the header: {:?}", t0.elapsed());
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&d);
}

/// docs/security.md: `input_size` is checked (32..=1024) for image models only; a point-cloud
/// model's is not used and not checked, and the shipped point-cloud model loads (issue 27, item 7).
#[test]
fn point_cloud_models_do_not_use_input_size() {
    use tmnet_lite::format::MetaValue;
    for (arch, encoder) in [("tmnet-svr", "resnet18"), ("tmnet-ae", "pointnet")] {
        for size in [0u32, 31, 1025, u32::MAX] {
            let mut meta = config().to_metadata();
            meta.set("arch", MetaValue::Str(arch.into()));
            meta.set("encoder", MetaValue::Str(encoder.into()));
            meta.set("input_size", MetaValue::U32(size));
            let r = tmnet_lite::ModelConfig::from_metadata(&meta);
            assert_eq!(r.is_ok(), arch == "tmnet-ae", "{arch} input_size {size}: {r:?}");
        }
    }
    let ae = repo_root().join("models/tmnet-lite-ae.tmw");
    if ae.is_file() {
        let o = run_bounded(&["inspect", s(&ae)]);
        assert!(o.status.success() && stdout(&o).contains("loadable:  yes"), "{}{}", stdout(&o), stderr(&o));
    }
}
