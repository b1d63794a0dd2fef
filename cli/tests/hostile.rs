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
    let bp = big("big.xyz", (1 << 30) + 1);
    expect(&["reconstruct", "--points", s(&bp), "-o", s(&out), "--model", s(points_model())], 4, &["big.xyz", "above the limit"]);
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
