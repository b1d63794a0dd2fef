//! Writes what the web demo needs besides the wasm builds, into `web/pkg/` (or the directory given):
//!
//! * `models/test-model.tmw`: the seeded random-weights test model (`tests/common`), always;
//! * `models/tmnet-lite-default.tmw`: a link to `models/tmnet-lite-default.tmw` of the repo, if present;
//! * `samples/*.png`: the repo's `examples/images/*.png`, or generated placeholders when there are none;
//! * `manifest.json`: the samples, the model the page loads (default model, else the test model with
//!   a note), and for every sample the mesh size the **native** engine gives (default options), which
//!   the headless browser test compares with what the page shows.
//!
//! ```sh
//! cargo run --profile test -p tmnet-lite-wasm --example demo_assets -- web/pkg
//! ```
//! Native only (it decodes PNGs with the `png` crate, a native dev-dependency).

#[cfg(target_arch = "wasm32")]
fn main() {}

#[cfg(not(target_arch = "wasm32"))]
#[path = "../tests/common/mod.rs"]
mod common;

#[cfg(not(target_arch = "wasm32"))]
fn main() {
    if let Err(e) = native::run() {
        eprintln!("demo_assets: {e}");
        std::process::exit(1);
    }
}

#[cfg(not(target_arch = "wasm32"))]
mod native {
    use std::fmt::Write as _;
    use std::path::{Path, PathBuf};

    use super::common;
    use tmnet_lite::{Engine, EngineOptions, ImageView, ReconstructOptions, Weights};

    type Res<T> = Result<T, String>;

    const DEFAULT_MODEL: &str = "models/tmnet-lite-default.tmw";

    fn repo_root() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .unwrap()
            .to_path_buf()
    }

    /// Straight-alpha RGBA8 of a PNG file; 16-bit samples round to round(v / 257), as web/png.js does.
    pub fn decode_png(path: &Path) -> Res<(Vec<u8>, usize, usize)> {
        let f = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut dec = png::Decoder::new(std::io::BufReader::new(f));
        dec.set_transformations(png::Transformations::EXPAND);
        let mut reader = dec
            .read_info()
            .map_err(|e| format!("{}: {e}", path.display()))?;
        let mut buf = vec![0u8; reader.output_buffer_size().ok_or("PNG too large")?];
        let info = reader
            .next_frame(&mut buf)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        let (w, h) = (info.width as usize, info.height as usize);
        let ch = info.color_type.samples();
        let wide = info.bit_depth == png::BitDepth::Sixteen;
        let sample = |row: &[u8], k: usize| -> u8 {
            if wide {
                let v = u16::from_be_bytes([row[2 * k], row[2 * k + 1]]) as u32;
                ((v + 128) / 257) as u8
            } else {
                row[k]
            }
        };
        let mut out = Vec::with_capacity(w * h * 4);
        for y in 0..h {
            let row = &buf[y * info.line_size..(y + 1) * info.line_size];
            for x in 0..w {
                let s = |k: usize| sample(row, x * ch + k);
                let px = match ch {
                    1 => [s(0), s(0), s(0), 255],
                    2 => [s(0), s(0), s(0), s(1)],
                    3 => [s(0), s(1), s(2), 255],
                    _ => [s(0), s(1), s(2), s(3)],
                };
                out.extend_from_slice(&px);
            }
        }
        Ok((out, w, h))
    }

    fn write_png(path: &Path, rgba: &[u8], w: usize, h: usize) -> Res<()> {
        let f = std::fs::File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(f), w as u32, h as u32);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header().map_err(|e| e.to_string())?;
        wr.write_image_data(rgba).map_err(|e| e.to_string())
    }

    /// A shaded chair silhouette on a transparent background (137 x 137, like a ShapeNet render).
    fn placeholder_chair() -> Vec<u8> {
        let n = 137usize;
        let mut px = vec![0u8; n * n * 4];
        let mut rect = |x0: usize, y0: usize, x1: usize, y1: usize, base: [u8; 3]| {
            for y in y0..y1 {
                for x in x0..x1 {
                    let i = (y * n + x) * 4;
                    // Darker towards the bottom and right: a hint of lighting.
                    let shade = 255
                        - ((x - x0) * 40 / (x1 - x0).max(1) + (y - y0) * 30 / (y1 - y0).max(1))
                            as u32;
                    for c in 0..3 {
                        px[i + c] = (base[c] as u32 * shade / 255) as u8;
                    }
                    px[i + 3] = 255;
                }
            }
        };
        rect(38, 18, 98, 70, [150, 95, 60]); // back
        rect(32, 70, 104, 84, [170, 110, 70]); // seat
        for x in [36, 92] {
            rect(x, 84, x + 8, 124, [120, 75, 45]); // legs
        }
        rect(60, 84, 76, 92, [110, 70, 40]); // seat support
        px
    }

    /// A mug: a body with a ring handle, anti-aliased edges.
    fn placeholder_mug() -> Vec<u8> {
        let n = 137i64;
        let mut px = vec![0u8; (n * n * 4) as usize];
        for y in 0..n {
            for x in 0..n {
                let mut cover = 0;
                for s in 0..16 {
                    let fx = x * 4 + s % 4;
                    let fy = y * 4 + s / 4;
                    let body = (120..380).contains(&fx) && (100..460).contains(&fy);
                    let (hx, hy) = (fx - 380, fy - 270);
                    let d2 = hx * hx + hy * hy;
                    let handle = fx >= 370 && (60 * 60..=110 * 110).contains(&d2);
                    if body || handle {
                        cover += 1;
                    }
                }
                let i = ((y * n + x) * 4) as usize;
                let light = 230 - (x * 90 / n) as u8;
                px[i..i + 4].copy_from_slice(&[
                    light,
                    light / 2 + 60,
                    70,
                    (cover * 255 / 16) as u8,
                ]);
            }
        }
        px
    }

    struct Sample {
        name: String,
        file: PathBuf,
    }

    fn samples(out: &Path) -> Res<(Vec<Sample>, bool)> {
        let dir = out.join("samples");
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
        let mut found: Vec<PathBuf> = std::fs::read_dir(repo_root().join("examples/images"))
            .map(|d| {
                d.filter_map(|e| e.ok())
                    .map(|e| e.path())
                    .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")))
                    .collect()
            })
            .unwrap_or_default();
        found.sort();
        let mut v = Vec::new();
        if found.is_empty() {
            for (name, px) in [
                ("placeholder-chair.png", placeholder_chair()),
                ("placeholder-mug.png", placeholder_mug()),
            ] {
                let file = dir.join(name);
                write_png(&file, &px, 137, 137)?;
                v.push(Sample {
                    name: name.into(),
                    file,
                });
            }
            let file = dir.join("placeholder-blob.png");
            write_png(
                &file,
                &common::test_image(common::IMAGE),
                common::IMAGE,
                common::IMAGE,
            )?;
            v.push(Sample {
                name: "placeholder-blob.png".into(),
                file,
            });
            return Ok((v, true));
        }
        for p in found {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            let file = dir.join(&name);
            std::fs::copy(&p, &file).map_err(|e| format!("{}: {e}", p.display()))?;
            v.push(Sample { name, file });
        }
        Ok((v, false))
    }

    fn json_str(s: &str) -> String {
        let mut o = String::from("\"");
        for c in s.chars() {
            match c {
                '"' => o.push_str("\\\""),
                '\\' => o.push_str("\\\\"),
                c if (c as u32) < 0x20 => write!(o, "\\u{:04x}", c as u32).unwrap(),
                c => o.push(c),
            }
        }
        o.push('"');
        o
    }

    /// (faces, vertices) the native engine gives for `file` with default options, framed by the
    /// core as the bindings frame it.
    fn expected(engine: &Engine<'_>, file: &Path) -> Res<(usize, usize)> {
        let (px, w, h) = decode_png(file)?;
        let err = |e: tmnet_lite::Error| format!("{}: {e}", file.display());
        let framed = tmnet_lite::framing::frame(
            &ImageView::rgba(&px, w, h),
            None,
            &tmnet_lite::framing::FramingOptions::for_model(engine.config()),
        )
        .map_err(err)?;
        let rec = engine
            .reconstruct(&framed.view(), &ReconstructOptions::default())
            .map_err(err)?;
        Ok((rec.mesh.face_count(), rec.mesh.vertex_count()))
    }

    pub fn run() -> Res<()> {
        let out = PathBuf::from(
            std::env::args()
                .nth(1)
                .unwrap_or_else(|| repo_root().join("web/pkg").to_string_lossy().into_owned()),
        );
        let models = out.join("models");
        std::fs::create_dir_all(&models).map_err(|e| e.to_string())?;
        let test_bytes = common::model_bytes();
        std::fs::write(models.join("test-model.tmw"), &test_bytes).map_err(|e| e.to_string())?;

        let default_src = repo_root().join(DEFAULT_MODEL);
        let link = models.join("tmnet-lite-default.tmw");
        let _ = std::fs::remove_file(&link);
        let default_bytes = if default_src.is_file() {
            if std::os::unix::fs::symlink(&default_src, &link).is_err() {
                std::fs::copy(&default_src, &link).map_err(|e| e.to_string())?;
            }
            Some(std::fs::read(&default_src).map_err(|e| e.to_string())?)
        } else {
            None
        };

        let (samples, placeholders) = samples(&out)?;
        let test_engine = Engine::new(
            Weights::from_bytes(&test_bytes).map_err(|e| e.to_string())?,
            EngineOptions::default(),
        )
        .map_err(|e| e.to_string())?;
        let default_engine = match &default_bytes {
            Some(b) => Some(
                Engine::new(
                    Weights::from_bytes(b).map_err(|e| format!("{DEFAULT_MODEL}: {e}"))?,
                    EngineOptions::default(),
                )
                .map_err(|e| format!("{DEFAULT_MODEL}: {e}"))?,
            ),
            None => None,
        };

        let mut j = String::from("{\n");
        writeln!(
            j,
            "  \"generator\": \"tmnet-lite-wasm demo_assets {}\",",
            env!("CARGO_PKG_VERSION")
        )
        .unwrap();
        writeln!(j, "  \"placeholderSamples\": {placeholders},").unwrap();
        let test_note = "No trained model is bundled (models/tmnet-lite-default.tmw is absent): this demo runs a small random-weights test model, so the meshes show the pipeline, not a real reconstruction.";
        let checksum = |b: &[u8]| {
            Weights::from_bytes(b)
                .map(|w| format!("{:016x}", w.checksum()))
                .map_err(|e| e.to_string())
        };
        let test_model = format!(
            "{{ \"url\": \"pkg/models/test-model.tmw\", \"name\": \"test-model\", \"test\": true, \"bytes\": {}, \"checksum\": \"{}\", \"note\": {} }}",
            test_bytes.len(),
            checksum(&test_bytes)?,
            json_str(test_note)
        );
        match &default_bytes {
            Some(b) => writeln!(
                j,
                "  \"model\": {{ \"url\": \"pkg/models/tmnet-lite-default.tmw\", \"name\": \"tmnet-lite-default\", \"test\": false, \"bytes\": {}, \"checksum\": \"{}\" }},",
                b.len(),
                checksum(b)?
            )
            .unwrap(),
            None => writeln!(j, "  \"model\": {test_model},").unwrap(),
        }
        writeln!(j, "  \"testModel\": {test_model},").unwrap();
        j.push_str("  \"samples\": [\n");
        for (i, s) in samples.iter().enumerate() {
            let (tf, tv) = expected(&test_engine, &s.file)?;
            let mut e = format!("\"test\": {{ \"faces\": {tf}, \"vertices\": {tv} }}");
            if let Some(engine) = &default_engine {
                let (df, dv) = expected(engine, &s.file)?;
                write!(
                    e,
                    ", \"default\": {{ \"faces\": {df}, \"vertices\": {dv} }}"
                )
                .unwrap();
            }
            let comma = if i + 1 < samples.len() { "," } else { "" };
            writeln!(
                j,
                "    {{ \"name\": {}, \"url\": {}, \"expected\": {{ {e} }} }}{comma}",
                json_str(&s.name),
                json_str(&format!("pkg/samples/{}", s.name))
            )
            .unwrap();
        }
        j.push_str("  ]\n}\n");
        std::fs::write(out.join("manifest.json"), &j).map_err(|e| e.to_string())?;
        eprintln!(
            "demo_assets: {} sample(s){}, model: {} -> {}",
            samples.len(),
            if placeholders {
                " (generated placeholders: examples/images/*.png not found)"
            } else {
                ""
            },
            if default_bytes.is_some() {
                DEFAULT_MODEL
            } else {
                "random test model"
            },
            out.display()
        );
        Ok(())
    }
}
