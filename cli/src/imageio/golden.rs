//! Golden test of the CLI's framing: [`super::frame`] on the bundled examples, the shared renders
//! and photos (when `../shared/data` is there), synthetic images and mask files, compared with
//! `cli/tests/fixtures/framing-golden.txt`. The fixture was written by the framing code the CLI had
//! before framing moved into the core (`tmnet_lite::framing`), so this test holds the move to "the
//! same bytes". Regenerate (only for an intended change): `TMNET_BLESS=1 cargo test -p
//! tmnet-lite-cli --bin tmnet-lite framing_golden`.

use std::path::{Path, PathBuf};

use image::{GrayImage, RgbaImage};

use super::{decode_named, frame, FramingOptions, Loaded};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn shared() -> PathBuf {
    match std::env::var_os("TMNET_SHARED") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => repo().join("..").join("shared"),
    }
}

fn fnv(bytes: &[u8]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for &b in bytes {
        h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
    }
    h
}

fn files(dir: &Path) -> Vec<PathBuf> {
    let image = |p: &PathBuf| p.extension().and_then(|e| e.to_str()).is_some_and(|e| ["png", "jpg", "jpeg"].contains(&e.to_ascii_lowercase().as_str()));
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir).map(|d| d.filter_map(|e| e.ok()).map(|e| e.path()).filter(image).collect()).unwrap_or_default();
    v.sort();
    v
}

fn load(p: &Path) -> Loaded {
    decode_named(&std::fs::read(p).unwrap(), u64::MAX, Some(p)).unwrap()
}

fn opts(fill: f32, crop: bool, bg: [u8; 3], size: u32) -> FramingOptions {
    FramingOptions { fill, crop, background: bg, size }
}

/// One line: the case, a hash of the framed pixels, and every piece of metadata (crop as f32 bits).
fn line(name: &str, img: &Loaded, mask: Option<&Path>, o: &FramingOptions) -> String {
    match frame(img, mask.map_or(super::Silhouette::Auto, super::Silhouette::Mask), o, u64::MAX) {
        Ok(f) => {
            let crop: Vec<String> = f.crop.iter().map(|v| format!("{:08x}", v.to_bits())).collect();
            format!(
                "{name} {}x{} {:016x} {} crop={} bbox={:?} src={:?} warnings={:?}",
                f.rgb.width(),
                f.rgb.height(),
                fnv(f.rgb.as_raw()),
                f.mask_name(),
                crop.join(","),
                f.bbox,
                f.source_size,
                f.warnings
            )
        }
        Err(e) => format!("{name} error code={:?}", e.code),
    }
}

/// Synthetic inputs: soft alpha, an opaque textured photo, a flat image, and mask files.
fn synthetic(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let save = |name: &str, img: &RgbaImage| -> PathBuf {
        let p = dir.join(name);
        img.save(&p).unwrap();
        p
    };
    // Soft edges: alpha falls off over 6 px around an off-centre ellipse; colours vary.
    let soft = RgbaImage::from_fn(150, 90, |x, y| {
        let (dx, dy) = ((x as f32 - 100.0) / 30.0, (y as f32 - 40.0) / 20.0);
        let d = (dx * dx + dy * dy).sqrt();
        let a = ((1.0 - d) * 6.0 + 0.5).clamp(0.0, 1.0);
        image::Rgba([(x * 255 / 150) as u8, (y * 255 / 90) as u8, 90, (a * 255.0) as u8])
    });
    // An opaque "photo": a dark textured object on a noisy light background.
    let mut s = 12345u32;
    let mut noise = move || {
        s = s.wrapping_mul(1_103_515_245).wrapping_add(12345);
        (s >> 24) as i32 - 128
    };
    let photo = RgbaImage::from_fn(160, 120, |x, y| {
        let inside = (40..110).contains(&x) && (30..100).contains(&y) && !((65..85).contains(&x) && (55..75).contains(&y));
        let n = noise() / 16;
        let base = if inside { 60 + (x as i32 % 7) * 5 } else { 225 };
        let v = (base + n).clamp(0, 255) as u8;
        image::Rgba([v, v.saturating_add(10), v.saturating_sub(20), 255])
    });
    let flat = RgbaImage::from_pixel(50, 40, image::Rgba([120, 130, 140, 255]));
    let full = RgbaImage::from_fn(60, 60, |x, y| image::Rgba([(x * 4) as u8, (y * 4) as u8, 30, 255]));
    let clear = RgbaImage::from_pixel(20, 20, image::Rgba([10, 20, 30, 0]));
    for (name, img) in [("soft", &soft), ("photo", &photo), ("flat", &flat), ("full", &full), ("clear", &clear)] {
        let p = save(&format!("{name}.png"), img);
        let l = load(&p);
        for (k, o) in [opts(0.7, true, [255, 255, 255], 64), opts(0.45, true, [0, 0, 0], 224), opts(0.7, false, [10, 200, 30], 137)].iter().enumerate() {
            out.push(line(&format!("synthetic/{name}#{k}"), &l, None, o));
        }
    }
    // Mask files for the bundled chair: grey, RGBA (alpha is the mask), soft, larger (same aspect),
    // another aspect (stretched, with a warning), empty.
    let chair = load(&repo().join("examples/images/chair.png"));
    let (w, h) = chair.rgba.dimensions();
    let grey = |name: &str, mw: u32, mh: u32, f: &dyn Fn(u32, u32) -> u8| -> PathBuf {
        let p = dir.join(name);
        GrayImage::from_fn(mw, mh, |x, y| image::Luma([f(x, y)])).save(&p).unwrap();
        p
    };
    let left = |x: u32, y: u32, mw: u32, mh: u32| x < mw / 2 && y > mh / 5 && y < 4 * mh / 5;
    let masks = [
        grey("m-left.png", w, h, &|x, y| if left(x, y, w, h) { 255 } else { 0 }),
        grey("m-soft.png", w, h, &|x, y| ((x * 255) / w.max(1)).min(255) as u8 / if y < h / 2 { 1 } else { 2 }),
        grey("m-big.png", 2 * w, 2 * h, &|x, y| if left(x, y, 2 * w, 2 * h) { 255 } else { 0 }),
        grey("m-wide.png", 100, 30, &|x, y| if (20..70).contains(&x) && (5..25).contains(&y) { 230 } else { 10 }),
        grey("m-empty.png", w, h, &|_, _| 0),
        save("m-alpha.png", &RgbaImage::from_fn(w, h, |x, y| image::Rgba([255, 255, 255, if left(x, y, w, h) { 255 } else { 40 }]))),
        save("m-colour.png", &RgbaImage::from_fn(w, h, |x, y| image::Rgba([(x * 2) as u8, 200, (y * 2) as u8, 255]))),
    ];
    for m in &masks {
        let name = m.file_name().unwrap().to_string_lossy().into_owned();
        for (k, o) in [opts(0.7, true, [255, 255, 255], 64), opts(0.9, false, [0, 0, 0], 224)].iter().enumerate() {
            // The temporary directory's name (it has the process id) is not part of the case.
            out.push(line(&format!("mask/{name}#{k}"), &chair, Some(m), o).replace(&*dir.to_string_lossy(), "$TMP"));
        }
    }
    out
}

fn cases(dir: &Path) -> (Vec<String>, bool) {
    let mut out = Vec::new();
    for p in files(&repo().join("examples/images")) {
        let name = format!("examples/{}", p.file_name().unwrap().to_string_lossy());
        let l = load(&p);
        for (k, o) in [
            opts(0.7, true, [255, 255, 255], 64),
            opts(0.7, true, [0, 0, 0], 224),
            opts(0.7, false, [255, 255, 255], 224),
            opts(1.0, true, [255, 255, 255], 137),
            opts(0.3, true, [40, 80, 120], 100),
        ]
        .iter()
        .enumerate()
        {
            out.push(line(&format!("{name}#{k}"), &l, None, o));
        }
    }
    out.extend(synthetic(dir));
    let images = shared().join("data/images");
    let have_shared = images.is_dir();
    for sub in ["renders", "photos"] {
        for p in files(&images.join(sub)) {
            let name = format!("shared/{sub}/{}", p.file_name().unwrap().to_string_lossy());
            let l = load(&p);
            out.push(line(&format!("{name}#0"), &l, None, &opts(0.7, true, [255, 255, 255], 224)));
            out.push(line(&format!("{name}#1"), &l, None, &opts(0.6, false, [0, 0, 0], 64)));
        }
    }
    (out, have_shared)
}

#[test]
fn framing_golden() {
    let dir = std::env::temp_dir().join(format!("tmnet-framing-golden-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let (got, have_shared) = cases(&dir);
    let _ = std::fs::remove_dir_all(&dir);
    let fixture = repo().join("cli/tests/fixtures/framing-golden.txt");
    if std::env::var_os("TMNET_BLESS").is_some_and(|v| v == "1") {
        assert!(have_shared, "bless with ../shared/data present, so the fixture covers the shared images");
        std::fs::create_dir_all(fixture.parent().unwrap()).unwrap();
        std::fs::write(&fixture, got.join("\n") + "\n").unwrap();
        eprintln!("wrote {} ({} cases)", fixture.display(), got.len());
        return;
    }
    let want = std::fs::read_to_string(&fixture).unwrap();
    let want: Vec<&str> = want.lines().filter(|l| have_shared || !l.starts_with("shared/")).collect();
    let mut diff = Vec::new();
    for (g, w) in got.iter().zip(&want) {
        if g != w {
            diff.push(format!("  want: {w}\n  got:  {g}"));
        }
    }
    assert_eq!(got.len(), want.len(), "case count");
    assert!(diff.is_empty(), "{} of {} framings differ from {}:\n{}", diff.len(), got.len(), fixture.display(), diff.join("\n"));
    eprintln!("{} framings equal the golden bytes{}", got.len(), if have_shared { "" } else { " (shared images absent: skipped)" });
}
