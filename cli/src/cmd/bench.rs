//! `tmnet-lite bench`: per-stage timings (best of N runs), the ISA, and the encoder's GFLOP/s.

use serde_json::json;
use tmnet_lite::Timings;
use tmnet_lite::ImageView;

use crate::args::BenchArgs;
use crate::exit::{from_core, CliResult, Code};
use crate::imageio::{self, FramingOptions, Loaded};

/// A synthetic input: a two-tone "table" silhouette with transparency.
fn synthetic() -> Loaded {
    let n = 256u32;
    let rgba = image::RgbaImage::from_fn(n, n, |x, y| {
        let (x, y) = (x as i32, y as i32);
        let top = (60..196).contains(&x) && (70..95).contains(&y);
        let leg = ((70..90).contains(&x) || (166..186).contains(&x)) && (95..200).contains(&y);
        if top || leg {
            image::Rgba([150 + (x % 50) as u8, 110, 70, 255])
        } else {
            image::Rgba([0, 0, 0, 0])
        }
    });
    Loaded { rgba, has_alpha: true }
}

const FIELDS: [&str; 11] = ["encoder", "deform1", "sample1", "estimate1", "prune1", "deform2", "sample2", "estimate2", "prune2", "refine", "total"];

fn values(t: &Timings) -> [f64; 11] {
    [t.encoder_ms, t.deform1_ms, t.sample1_ms, t.estimate1_ms, t.prune1_ms, t.deform2_ms, t.sample2_ms, t.estimate2_ms, t.prune2_ms, t.refine_ms, t.total_ms]
}

pub fn run(a: &BenchArgs) -> CliResult<Code> {
    let (engine, model) = crate::cmd::load_engine(&a.engine)?;
    let opts = crate::cmd::reconstruct_options(&a.pipeline, false)?;
    let cfg = engine.config();
    let (max_pixels, lowered) = imageio::pixel_limit(a.image_opts.max_pixels);
    if let Some(w) = lowered {
        eprintln!("warning: {w}");
    }
    let (loaded, image_name) = match &a.image {
        Some(p) => (imageio::load(p, max_pixels)?, p.display().to_string()),
        None => (synthetic(), "synthetic".to_string()),
    };
    let fo = FramingOptions { fill: a.image_opts.fill, crop: !a.image_opts.no_crop, background: cfg.background, size: cfg.input_size as u32 };
    let framed = imageio::frame(&loaded, a.image_opts.silhouette(0), &fo, max_pixels)?;
    let n = framed.rgb.width() as usize;
    let view = ImageView::rgb(framed.rgb.as_raw(), n, n);
    for _ in 0..a.warmup {
        engine.reconstruct(&view, &opts).map_err(|e| from_core(e, "warm-up"))?;
    }
    let mut runs: Vec<[f64; 11]> = Vec::new();
    let mut last = None;
    for _ in 0..a.runs {
        let r = engine.reconstruct(&view, &opts).map_err(|e| from_core(e, "bench run"))?;
        runs.push(values(&r.timings));
        last = Some(r);
    }
    let last = last.expect("at least one run");
    let best: Vec<f64> = (0..11).map(|i| runs.iter().map(|r| r[i]).fold(f64::INFINITY, f64::min)).collect();
    let median: Vec<f64> = (0..11)
        .map(|i| {
            let mut v: Vec<f64> = runs.iter().map(|r| r[i]).collect();
            v.sort_by(|a, b| a.total_cmp(b));
            v[v.len() / 2]
        })
        .collect();
    let macs = engine.encoder_macs();
    let gflops = if best[0] > 0.0 { 2.0 * macs as f64 / (best[0] * 1e-3) / 1e9 } else { 0.0 };
    let obj = |v: &[f64]| FIELDS.iter().zip(v).map(|(k, x)| (k.to_string(), json!(x))).collect::<serde_json::Map<_, _>>();
    if a.json {
        let o = json!({
            "model": model,
            "image": image_name,
            "isa": engine.isa().name(),
            "head_kernel": engine.head_kernel_name(),
            "available_isas": tmnet_lite::Isa::available().iter().map(|i| i.name()).collect::<Vec<_>>(),
            "threads": engine.threads(),
            "runs": a.runs,
            "warmup": a.warmup,
            "stages": last.stats.stages,
            "prune": opts.prune,
            "vertices": last.mesh.positions.len(),
            "faces": last.mesh.faces.len(),
            "encoder_macs": macs,
            "encoder_gflops": gflops,
            "best_ms": obj(&best),
            "median_ms": obj(&median),
        });
        outln!("{o}");
    } else {
        outln!("model {} ({}), image {image_name}", model.name, model.path.as_deref().unwrap_or("bundled"));
        outln!("isa {} (heads: {}), {} thread(s), {} run(s) after {} warm-up, {} stage(s), prune {}", engine.isa().name(), engine.head_kernel_name(), engine.threads(), a.runs, a.warmup, last.stats.stages, opts.prune);
        outln!("{:<10} {:>10} {:>10}", "stage", "best ms", "median ms");
        for (i, k) in FIELDS.iter().enumerate() {
            outln!("{k:<10} {:>10.2} {:>10.2}", best[i], median[i]);
        }
        outln!("encoder: {:.3} GMAC per image, {gflops:.1} GFLOP/s (best run)", macs as f64 / 1e9);
        outln!("mesh: {} vertices, {} faces", last.mesh.positions.len(), last.mesh.faces.len());
    }
    Ok(Code::Ok)
}
