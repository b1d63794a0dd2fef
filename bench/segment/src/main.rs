//! Benchmark of box-prompted segmentation (issue #25, `docs/segmentation.md`).
//!
//! Each case renders one of the shared meshes (`../shared/data/meshes`, R2N2-style renderer of the
//! data crate, random view, material and lights) and composites it onto one of the shared real
//! photos (`../shared/data/images/photos`, upscaled to about `--megapixels` pixels) at a random
//! position, its larger bounding-box side covering 30-90 % of the frame (the binding side: the
//! sprite's width over the photo's width or its height over the photo's height, whichever is
//! larger), with light colour jitter (the object's per-channel gains and brightness, a global
//! white-balance shift) and a Gaussian blur of the whole composite (sigma 0-1.5 px). The true mask
//! is the render's alpha >= 128. The prompt is the true box grown by 5-15 % of its width and of
//! its height (a random share of the growth on each side), clipped by the core.
//!
//! Scored per case: IoU of the binary mask against the truth for (a) `segment::grabcut` with the
//! box and (b) the border estimate of `framing::frame` (read back through the public API: the
//! whole image framed at its own size twice, onto black and onto white; a pixel is object where
//! the two agree), and the time of each call on one core, per megapixel.
//!
//! `cargo run --release -p tmnet-lite-bench-segment -- --cases 60 --seed 1`

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Parser;
use image::imageops::FilterType;
use tmnet_lite::framing::{self, FramingOptions, MaskSource};
use tmnet_lite::segment::{self, Prompt, Rect, SegmentOptions};
use tmnet_lite::ImageView;
use tmnet_lite_data::camera::{Camera, R2N2_DISTANCE_SCALE, R2N2_FOV_DEG};
use tmnet_lite_data::procedural::random_material;
use tmnet_lite_data::real;
use tmnet_lite_data::render::{render_mesh, RenderMesh, RenderOptions, RgbaImage};
use tmnet_lite_data::rng::Rng;

#[derive(Parser, Debug)]
#[command(about = "Box-prompted segmentation benchmark: GrabCut vs the border estimate on renders composited onto real photos")]
struct Args {
    /// Number of composites.
    #[arg(long, default_value_t = 60)]
    cases: usize,
    /// Seed of everything random (mesh, photo, view, placement, jitter, box).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The shared data folder (meshes/ and images/photos/).
    #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data"))]
    data: PathBuf,
    /// Photo size in megapixels (each photo is resized to about this many pixels, aspect kept).
    #[arg(long, default_value_t = 1.0)]
    megapixels: f64,
    /// GrabCut iterations (default: the core's).
    #[arg(long)]
    iterations: Option<u32>,
    /// Components per colour mixture.
    #[arg(long)]
    components: Option<usize>,
    /// Smoothness weight gamma.
    #[arg(long)]
    gamma: Option<f32>,
    /// Longer side of the cut grid.
    #[arg(long)]
    max_side: Option<usize>,
    /// Guided-filter radius (grid pixels; 0 = bilinear).
    #[arg(long)]
    refine_radius: Option<usize>,
    /// Guided-filter regularisation.
    #[arg(long)]
    refine_eps: Option<f32>,
    /// Smallest kept object component (fraction of the largest).
    #[arg(long)]
    min_island: Option<f32>,
    /// Background band of the colour model (box sides; 0 = all known background).
    #[arg(long)]
    local_background: Option<f32>,
    /// Also run GrabCut with these settings on the same composites (repeatable): comma-separated
    /// `key=value` over the options above, e.g. `gamma=25,iterations=8`; one table row each.
    #[arg(long)]
    variant: Vec<String>,
    /// Print one row per case.
    #[arg(long)]
    per_case: bool,
    /// Write each case's composite, truth and masks as PNG here (for inspection).
    #[arg(long)]
    save: Option<PathBuf>,
}

/// One scored case.
struct CaseResult {
    photo: String,
    mesh: String,
    source: String,
    scale: f32,
    blur: f32,
    megapixels: f64,
    /// One per variant.
    grabcut: Vec<Timed>,
    border_source: MaskSource,
    /// IoU of the truth itself after a round trip through a grid of the first options' size
    /// (area average, bilinear back, threshold 0.5): what a perfect cut on that grid scores
    /// without edge-aware refinement.
    grid_ceiling: f64,
    /// One `frame` call.
    border: Timed,
}

/// A score with the time it took.
#[derive(Clone, Copy, Default)]
struct Timed {
    iou: f64,
    /// Wall-clock milliseconds.
    wall_ms: f64,
    /// CPU milliseconds of the calling thread (the wall time where the OS does not tell).
    cpu_ms: f64,
}

/// CPU time of the calling thread in nanoseconds (Linux: `/proc/thread-self/schedstat`, time on
/// the CPU); `None` elsewhere. The machine this runs on may be busy: CPU time is what the call
/// would take on an idle core (less cache and frequency effects), wall time is what it took here.
fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

/// Run `f`, returning its result, wall and CPU milliseconds.
fn timed<T>(f: impl FnOnce() -> T) -> (T, f64, f64) {
    let (c0, t0) = (thread_cpu_ns(), Instant::now());
    let out = f();
    let wall = t0.elapsed().as_secs_f64() * 1e3;
    let cpu = match (c0, thread_cpu_ns()) {
        (Some(a), Some(b)) => b.saturating_sub(a) as f64 / 1e6,
        _ => wall,
    };
    (out, wall, cpu)
}

fn parse_variant(base: SegmentOptions, spec: &str) -> Result<SegmentOptions, String> {
    let mut o = base;
    for kv in spec.split(',').filter(|s| !s.is_empty()) {
        let (k, v) = kv.split_once('=').ok_or_else(|| format!("--variant {spec}: `{kv}` is not key=value"))?;
        let bad = |e: &dyn std::fmt::Display| format!("--variant {spec}: {k}: {e}");
        match k.trim() {
            "iterations" => o.iterations = v.parse().map_err(|e| bad(&e))?,
            "components" => o.components = v.parse().map_err(|e| bad(&e))?,
            "gamma" => o.gamma = v.parse().map_err(|e| bad(&e))?,
            "max_side" => o.max_side = v.parse().map_err(|e| bad(&e))?,
            "refine_radius" => o.refine_radius = v.parse().map_err(|e| bad(&e))?,
            "refine_eps" => o.refine_eps = v.parse().map_err(|e| bad(&e))?,
            "min_island" => o.min_island = v.parse().map_err(|e| bad(&e))?,
            "local_background" => o.local_background = v.parse().map_err(|e| bad(&e))?,
            "region_margin" => o.region_margin = v.parse().map_err(|e| bad(&e))?,
            "edge_prior" => o.edge_prior = v.parse().map_err(|e| bad(&e))?,
            other => return Err(format!("--variant {spec}: unknown option `{other}`")),
        }
    }
    Ok(o)
}

fn main() {
    let args = Args::parse();
    if let Err(e) = run(&args) {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

fn run(args: &Args) -> Result<(), String> {
    let mut opts = SegmentOptions::default();
    if let Some(v) = args.iterations {
        opts.iterations = v;
    }
    if let Some(v) = args.components {
        opts.components = v;
    }
    if let Some(v) = args.gamma {
        opts.gamma = v;
    }
    if let Some(v) = args.max_side {
        opts.max_side = v;
    }
    if let Some(v) = args.refine_radius {
        opts.refine_radius = v;
    }
    if let Some(v) = args.refine_eps {
        opts.refine_eps = v;
    }
    if let Some(v) = args.min_island {
        opts.min_island = v;
    }
    if let Some(v) = args.local_background {
        opts.local_background = v;
    }
    opts.validate().map_err(|e| e.to_string())?;
    let mut variants = vec![(String::from("GrabCut, box prompt (`segment::grabcut`)"), opts)];
    for v in &args.variant {
        let o = parse_variant(opts, v)?;
        o.validate().map_err(|e| format!("--variant {v}: {e}"))?;
        variants.push((format!("GrabCut, {v}"), o));
    }

    let meshes = real::discover(&args.data.join("meshes")).map_err(|e| format!("meshes: {}", e.0))?;
    if meshes.is_empty() {
        return Err(format!("no meshes under {}", args.data.join("meshes").display()));
    }
    let photo_dir = args.data.join("images/photos");
    let mut photos: Vec<PathBuf> = std::fs::read_dir(&photo_dir)
        .map_err(|e| format!("{}: {e}", photo_dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "jpg" || x == "jpeg" || x == "png"))
        .collect();
    photos.sort();
    if photos.is_empty() {
        return Err(format!("no photos under {}", photo_dir.display()));
    }
    if let Some(dir) = &args.save {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    let mut cache: Vec<Option<image::RgbImage>> = vec![None; photos.len()];

    let mut results = Vec::with_capacity(args.cases);
    let t_all = Instant::now();
    for case in 0..args.cases {
        let mut rng = Rng::derive(args.seed, &format!("segment-case-{case}"));
        let pi = rng.int(0, photos.len() as i64 - 1) as usize;
        if cache[pi].is_none() {
            cache[pi] = Some(load_photo(&photos[pi], args.megapixels)?);
        }
        let photo = cache[pi].as_ref().unwrap();
        let info = rng.pick(&meshes).clone();
        let r = run_case(args, &variants, &mut rng, case, photo, &info)?;
        let r = CaseResult { photo: photos[pi].file_stem().unwrap().to_string_lossy().into_owned(), ..r };
        if args.per_case {
            eprintln!(
                "case {case:3} {:20} {:48} scale {:.2} blur {:.2}: grabcut {} ({:.0} CPU ms/MP), border {:.3} [{}], grid ceiling {:.3}",
                r.photo,
                r.mesh,
                r.scale,
                r.blur,
                r.grabcut.iter().map(|g| format!("{:.3}", g.iou)).collect::<Vec<_>>().join(" "),
                r.grabcut[0].cpu_ms / r.megapixels,
                r.border.iou,
                r.border_source.as_str(),
                r.grid_ceiling
            );
        }
        results.push(r);
    }
    let wall = t_all.elapsed().as_secs_f64();
    print_report(args, &variants, &results, wall);
    Ok(())
}

/// Decode a photo and resize it to about `mp` megapixels (aspect kept, Catmull-Rom).
fn load_photo(path: &Path, mp: f64) -> Result<image::RgbImage, String> {
    let img = image::open(path).map_err(|e| format!("{}: {e}", path.display()))?.to_rgb8();
    let s = (mp * 1e6 / (img.width() as f64 * img.height() as f64)).sqrt();
    let (w, h) = ((img.width() as f64 * s).round().max(16.0) as u32, (img.height() as f64 * s).round().max(16.0) as u32);
    Ok(image::imageops::resize(&img, w, h, FilterType::CatmullRom))
}

/// Bounding box `[x0, y0, x1, y1)` of the pixels with alpha >= `min_alpha`.
fn alpha_bounds(img: &RgbaImage, min_alpha: u8) -> Option<[u32; 4]> {
    let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
    for y in 0..img.height {
        for x in 0..img.width {
            if img.data[((y * img.width + x) * 4 + 3) as usize] >= min_alpha {
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x + 1);
                y1 = y1.max(y + 1);
            }
        }
    }
    (x1 > x0).then_some([x0, y0, x1, y1])
}

fn run_case(args: &Args, variants: &[(String, SegmentOptions)], rng: &mut Rng, case: usize, photo: &image::RgbImage, info: &real::RealMeshInfo) -> Result<CaseResult, String> {
    let (pw, ph) = (photo.width(), photo.height());
    let (mesh, _, _) = real::prepare(info).map_err(|e| format!("{}: {}", info.rel, e.0))?;
    let camera = Camera::new(rng.range(0.0, 360.0), rng.range(10.0, 35.0), rng.range(0.65, 0.95) * R2N2_DISTANCE_SCALE, R2N2_FOV_DEG);
    let material = random_material(rng);
    let lighting = tmnet_lite_data::dataset::jitter_lighting(rng);
    let rmesh = RenderMesh::single(&mesh, &material);
    // A small render finds the silhouette's extent; the real one is sized so the sprite covers
    // `scale` of the frame along its binding side.
    let probe_size = 160u32;
    let probe = render_mesh(&rmesh, &camera, &RenderOptions { size: probe_size, supersample: 1, lighting });
    let pb = alpha_bounds(&probe, 1).ok_or_else(|| format!("{}: empty render", info.rel))?;
    let (fw, fh) = ((pb[2] - pb[0]) as f64 / probe_size as f64, (pb[3] - pb[1]) as f64 / probe_size as f64);
    let scale = rng.range(0.3, 0.9);
    // Sprite size in photo pixels: max(sw / pw, sh / ph) = scale.
    let k = scale as f64 / (fw / pw as f64).max(fh / ph as f64);
    let size = (k.round() as u32).clamp(32, 4096);
    let sprite = render_mesh(&rmesh, &camera, &RenderOptions { size, supersample: 2, lighting });
    let [sx0, sy0, sx1, sy1] = alpha_bounds(&sprite, 1).ok_or_else(|| format!("{}: empty render", info.rel))?;
    let (sw, sh) = ((sx1 - sx0).min(pw), (sy1 - sy0).min(ph));
    let (ox, oy) = (rng.int(0, (pw - sw) as i64) as u32, rng.int(0, (ph - sh) as i64) as u32);

    // Colour jitter: the object's gains and brightness, then a global white balance.
    let bright = rng.range(0.8, 1.2);
    let gains: [f32; 3] = [rng.range(0.92, 1.08), rng.range(0.92, 1.08), rng.range(0.92, 1.08)];
    let wb: [f32; 3] = [rng.range(0.95, 1.05), rng.range(0.95, 1.05), rng.range(0.95, 1.05)];
    let blur = rng.range(0.0, 1.5);

    let n = (pw * ph) as usize;
    let mut comp: Vec<f32> = photo.as_raw().iter().map(|&v| v as f32).collect();
    let mut truth = vec![false; n];
    for y in 0..sh {
        for x in 0..sw {
            let s = (((sy0 + y) * sprite.width + sx0 + x) * 4) as usize;
            let a = sprite.data[s + 3];
            if a == 0 {
                continue;
            }
            let af = a as f32 / 255.0;
            let d = ((oy + y) * pw + ox + x) as usize;
            truth[d] = a >= 128;
            for c in 0..3 {
                let fg = (sprite.data[s + c] as f32 * gains[c] * bright).min(255.0);
                comp[d * 3 + c] = fg * af + comp[d * 3 + c] * (1.0 - af);
            }
        }
    }
    for px in comp.chunks_exact_mut(3) {
        for c in 0..3 {
            px[c] *= wb[c];
        }
    }
    gaussian_blur(&mut comp, pw as usize, ph as usize, blur);
    let rgb: Vec<u8> = comp.iter().map(|&v| v.round().clamp(0.0, 255.0) as u8).collect();
    drop(comp);
    let view = ImageView::rgb(&rgb, pw as usize, ph as usize);

    // The prompt: the true box grown by 5-15 % of its size per axis, split at random between sides.
    let tb = bounds(&truth, pw as usize, ph as usize).ok_or("empty truth mask")?;
    let (bw, bh) = ((tb[2] - tb[0]) as f32, (tb[3] - tb[1]) as f32);
    let (gx, gy) = (rng.range(0.05, 0.15) * bw, rng.range(0.05, 0.15) * bh);
    let (lx, ly) = (rng.range(0.25, 0.75), rng.range(0.25, 0.75));
    let rect = Rect::new(tb[0] as f32 - gx * lx, tb[1] as f32 - gy * ly, bw + gx, bh + gy);

    let mut grabcut = Vec::with_capacity(variants.len());
    let mut gc = Vec::new();
    for (vi, (_, opts)) in variants.iter().enumerate() {
        let (seg, wall_ms, cpu_ms) = timed(|| segment::grabcut(&view, &Prompt::new(rect), opts));
        let seg = seg.map_err(|e| format!("case {case}: grabcut: {e}"))?;
        let m: Vec<bool> = (0..n).map(|i| seg.is_object(i)).collect();
        grabcut.push(Timed { iou: iou(&m, &truth), wall_ms, cpu_ms });
        if vi == 0 {
            gc = m;
        }
    }
    let (border, border_source, border_t) = border_estimate(&view)?;
    let grid_ceiling = grid_round_trip(&truth, pw as usize, ph as usize, variants[0].1.max_side);

    if let Some(dir) = &args.save {
        let stem = format!("case{case:03}");
        let save = |name: &str, img: image::DynamicImage| img.save(dir.join(format!("{stem}_{name}.png"))).map_err(|e| e.to_string());
        save("image", image::DynamicImage::ImageRgb8(image::RgbImage::from_raw(pw, ph, rgb.clone()).unwrap()))?;
        let grey = |m: &[bool]| image::DynamicImage::ImageLuma8(image::GrayImage::from_raw(pw, ph, m.iter().map(|&b| if b { 255 } else { 0 }).collect()).unwrap());
        save("truth", grey(&truth))?;
        save("grabcut", grey(&gc))?;
        save("border", grey(&border))?;
        // The box's neighbourhood with the errors coloured: object kept (the photo), wrongly
        // kept (red), missed (blue), background (dimmed); the prompt box in yellow.
        let [bx0, by0, bx1, by1] = [rect.x.max(0.0) as u32, rect.y.max(0.0) as u32, ((rect.x + rect.width) as u32).min(pw - 1), ((rect.y + rect.height) as u32).min(ph - 1)];
        let m = ((bx1 - bx0).max(by1 - by0) / 10).max(4);
        let (cx0, cy0, cx1, cy1) = (bx0.saturating_sub(m), by0.saturating_sub(m), (bx1 + m).min(pw), (by1 + m).min(ph));
        let mut ov = image::RgbImage::new(cx1 - cx0, cy1 - cy0);
        for y in cy0..cy1 {
            for x in cx0..cx1 {
                let i = (y * pw + x) as usize;
                let p = [rgb[i * 3], rgb[i * 3 + 1], rgb[i * 3 + 2]];
                let c = match (gc[i], truth[i]) {
                    (true, true) => p,
                    (true, false) => [255, p[1] / 3, p[2] / 3],
                    (false, true) => [p[0] / 3, p[1] / 3, 255],
                    (false, false) => p.map(|v| v / 3),
                };
                let edge = ((x == bx0 || x == bx1) && (by0..=by1).contains(&y)) || ((y == by0 || y == by1) && (bx0..=bx1).contains(&x));
                ov.put_pixel(x - cx0, y - cy0, image::Rgb(if edge { [255, 255, 0] } else { c }));
            }
        }
        save("overlay", image::DynamicImage::ImageRgb8(ov))?;
    }
    Ok(CaseResult {
        photo: String::new(),
        mesh: info.id.clone(),
        source: info.source.clone(),
        scale,
        blur,
        megapixels: n as f64 / 1e6,
        grabcut,
        border_source,
        border: Timed { iou: iou(&border, &truth), ..border_t },
        grid_ceiling,
    })
}

/// The framing's own mask for an image with no mask and no alpha (the border estimate, or the
/// whole image when the estimate finds nothing), read back through `framing::frame`: framed
/// uncropped at its own size onto black and onto white, a pixel is object where both agree.
/// Returns the mask, where the framing says it came from and the time of the first call.
fn border_estimate(view: &ImageView<'_>) -> Result<(Vec<bool>, MaskSource, Timed), String> {
    let (w, h) = (view.width, view.height);
    let side = w.max(h);
    let frame = |bg: u8| framing::frame(view, None, &FramingOptions { fill: 1.0, crop: false, background: [bg; 3], size: side as u32 }).map_err(|e| format!("framing: {e}"));
    let (a, wall_ms, cpu_ms) = timed(|| frame(0));
    let (a, b) = (a?, frame(255)?);
    // The image sits in the square where the framing puts it (padding split as it rounds it).
    let ox = (-(w as f32 / 2.0 - side as f32 / 2.0)).round() as usize;
    let oy = (-(h as f32 / 2.0 - side as f32 / 2.0)).round() as usize;
    let mut m = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let o = ((oy + y) * side + ox + x) * 3;
            m[y * w + x] = a.rgb[o..o + 3] == b.rgb[o..o + 3];
        }
    }
    Ok((m, a.mask_source, Timed { iou: 0.0, wall_ms, cpu_ms }))
}

/// The truth through a grid whose longer side is `max_side` and back (see `CaseResult::grid_ceiling`).
fn grid_round_trip(truth: &[bool], w: usize, h: usize, max_side: usize) -> f64 {
    let s = (max_side as f64 / w.max(h) as f64).min(1.0);
    let (cw, ch) = (((w as f64 * s).round() as usize).max(1), ((h as f64 * s).round() as usize).max(1));
    let mut grid = vec![0f64; cw * ch];
    let mut cnt = vec![0f64; cw * ch];
    for y in 0..h {
        for x in 0..w {
            let g = (y * ch / h) * cw + x * cw / w;
            grid[g] += truth[y * w + x] as u8 as f64;
            cnt[g] += 1.0;
        }
    }
    grid.iter_mut().zip(&cnt).for_each(|(g, c)| *g /= c.max(1.0));
    let tap = |o: usize, n: usize, cn: usize| {
        let u = ((o as f64 + 0.5) * cn as f64 / n as f64 - 0.5).clamp(0.0, (cn - 1) as f64);
        let lo = u.floor() as usize;
        (lo, (lo + 1).min(cn - 1), u - lo as f64)
    };
    let m: Vec<bool> = (0..w * h)
        .map(|i| {
            let (x0, x1, fx) = tap(i % w, w, cw);
            let (y0, y1, fy) = tap(i / w, h, ch);
            let r0 = grid[y0 * cw + x0] * (1.0 - fx) + grid[y0 * cw + x1] * fx;
            let r1 = grid[y1 * cw + x0] * (1.0 - fx) + grid[y1 * cw + x1] * fx;
            r0 * (1.0 - fy) + r1 * fy >= 0.5
        })
        .collect();
    iou(&m, truth)
}

fn bounds(m: &[bool], w: usize, h: usize) -> Option<[usize; 4]> {
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for y in 0..h {
        for x in 0..w {
            if m[y * w + x] {
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x + 1);
                y1 = y1.max(y + 1);
            }
        }
    }
    (x1 > x0).then_some([x0, y0, x1, y1])
}

fn iou(a: &[bool], b: &[bool]) -> f64 {
    let (mut i, mut u) = (0usize, 0usize);
    for (&x, &y) in a.iter().zip(b) {
        i += (x && y) as usize;
        u += (x || y) as usize;
    }
    i as f64 / u.max(1) as f64
}

/// Separable Gaussian blur of packed RGB `f32` in place (sigma in pixels; below 0.05: none).
fn gaussian_blur(px: &mut [f32], w: usize, h: usize, sigma: f32) {
    if sigma < 0.05 {
        return;
    }
    let r = (3.0 * sigma).ceil() as usize;
    let mut k: Vec<f32> = (0..=2 * r).map(|i| (-((i as f32 - r as f32).powi(2)) / (2.0 * sigma * sigma)).exp()).collect();
    let sum: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= sum);
    let mut tmp = vec![0f32; px.len()];
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0f32; 3];
            for (j, &kv) in k.iter().enumerate() {
                let xx = (x + j).saturating_sub(r).min(w - 1);
                let s = (y * w + xx) * 3;
                for c in 0..3 {
                    acc[c] += kv * px[s + c];
                }
            }
            tmp[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&acc);
        }
    }
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0f32; 3];
            for (j, &kv) in k.iter().enumerate() {
                let yy = (y + j).saturating_sub(r).min(h - 1);
                let s = (yy * w + x) * 3;
                for c in 0..3 {
                    acc[c] += kv * tmp[s + c];
                }
            }
            px[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&acc);
        }
    }
}

struct Summary {
    mean: f64,
    median: f64,
    min: f64,
    above: usize,
}

fn summarise(v: &[f64]) -> Summary {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let n = s.len().max(1);
    let median = if s.is_empty() {
        0.0
    } else if s.len() % 2 == 1 {
        s[s.len() / 2]
    } else {
        0.5 * (s[s.len() / 2 - 1] + s[s.len() / 2])
    };
    Summary { mean: s.iter().sum::<f64>() / n as f64, median, min: s.first().copied().unwrap_or(0.0), above: s.iter().filter(|&&x| x >= 0.9).count() }
}

fn print_report(args: &Args, variants: &[(String, SegmentOptions)], rs: &[CaseResult], wall: f64) {
    let n = rs.len();
    let mp: f64 = rs.iter().map(|r| r.megapixels).sum::<f64>() / n.max(1) as f64;
    let o = &variants[0].1;
    println!(
        "Segmentation benchmark: {n} composites (seed {}), photos resized to {:.2} MP on average; GrabCut options: iterations {}, components {}, gamma {}, max_side {}, refine_radius {}, refine_eps {}, min_island {}, local_background {}, region_margin {}, edge_prior {}; one thread; {wall:.0} s wall in all.",
        args.seed, mp, o.iterations, o.components, o.gamma, o.max_side, o.refine_radius, o.refine_eps, o.min_island, o.local_background, o.region_margin, o.edge_prior
    );
    println!();
    println!("| method | cases | mean IoU | median IoU | min IoU | IoU >= 0.90 | CPU ms / MP (mean) | CPU ms / MP (max) | wall ms / MP (mean) |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    let row = |name: &str, t: Vec<(Timed, f64)>| {
        let s = summarise(&t.iter().map(|(x, _)| x.iou).collect::<Vec<_>>());
        let per_mp = |f: &dyn Fn(&Timed) -> f64| t.iter().map(|(x, mp)| f(x) / mp).collect::<Vec<f64>>();
        let cpu = per_mp(&|x| x.cpu_ms);
        let wall = per_mp(&|x| x.wall_ms);
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        println!(
            "| {name} | {} | {:.3} | {:.3} | {:.3} | {} ({:.0} %) | {:.0} | {:.0} | {:.0} |",
            t.len(),
            s.mean,
            s.median,
            s.min,
            s.above,
            100.0 * s.above as f64 / t.len().max(1) as f64,
            mean(&cpu),
            cpu.iter().copied().fold(0.0, f64::max),
            mean(&wall)
        );
    };
    for (vi, (name, _)) in variants.iter().enumerate() {
        row(name, rs.iter().map(|r| (r.grabcut[vi], r.megapixels)).collect());
    }
    row("border estimate (`framing::frame`)", rs.iter().map(|r| (r.border, r.megapixels)).collect());
    let fell_back = rs.iter().filter(|r| r.border_source == MaskSource::None).count();
    println!();
    println!("Grid ceiling (the truth through the first options' cut grid and back, bilinear, no refinement): mean IoU {:.3}.", rs.iter().map(|r| r.grid_ceiling).sum::<f64>() / n.max(1) as f64);
    println!();
    println!("The border estimate's time is one `frame` call (the benchmark makes two to read the mask back). It found nothing usable and fell back to the whole image in {fell_back} of {n} cases.");
    println!();
    println!("By subset (mean IoU; GrabCut with the first options / border estimate):");
    println!();
    println!("| subset | cases | GrabCut | border estimate |");
    println!("|---|---:|---:|---:|");
    let sub = |name: String, f: &dyn Fn(&CaseResult) -> bool| {
        let v: Vec<&CaseResult> = rs.iter().filter(|r| f(r)).collect();
        if v.is_empty() {
            return;
        }
        let m = |g: &dyn Fn(&CaseResult) -> f64| v.iter().map(|r| g(r)).sum::<f64>() / v.len() as f64;
        println!("| {name} | {} | {:.3} | {:.3} |", v.len(), m(&|r| r.grabcut[0].iou), m(&|r| r.border.iou));
    };
    let mut sources: Vec<String> = rs.iter().map(|r| r.source.clone()).collect();
    sources.sort();
    sources.dedup();
    for s in &sources {
        sub(format!("meshes: {s}"), &|r| &r.source == s);
    }
    for (lo, hi) in [(0.3, 0.5), (0.5, 0.7), (0.7, 0.9)] {
        sub(format!("scale {lo:.1}-{hi:.1}"), &|r| r.scale >= lo && r.scale < hi);
    }
    sub("blur sigma < 0.75 px".into(), &|r| r.blur < 0.75);
    sub("blur sigma >= 0.75 px".into(), &|r| r.blur >= 0.75);
}
