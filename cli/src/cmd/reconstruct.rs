//! `tmnet-lite reconstruct IMAGE... -o OUT`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;
use tmnet_lite::config::EncoderKind;
use tmnet_lite::mesh::Mesh;
use tmnet_lite::{Engine, ImageView, ReconstructOptions, Reconstruction};

use crate::args::ReconstructArgs;
use crate::exit::{from_core, CliError, CliResult, Code};
use crate::imageio::{self, FramingOptions, Silhouette};
use crate::output::{self, Format};
use crate::pointio;
use crate::report::{ErrorJson, ModelJson, TimingsJson};
use crate::ui::Ui;

/// One input's `--json` object.
#[derive(Debug, Serialize)]
pub struct Report {
    pub input: String,
    pub ok: bool,
    pub output: String,
    pub format: Format,
    pub model: ModelJson,
    pub isa: String,
    /// The per-point MLP heads' kernel (f32 GEMM, or the bf16 kernel with `--precision bf16`).
    pub head_kernel: String,
    pub threads: usize,
    pub seed: u64,
    pub stages: usize,
    pub prune: bool,
    /// Counts of the mesh written to `output`.
    pub vertices: usize,
    pub faces: usize,
    pub boundary_loops: usize,
    pub euler_characteristic: i64,
    pub stats: StatsJson,
    pub timings_ms: TimingsJson,
    /// The input image and how it was framed (image inputs).
    pub image: Option<ImageJson>,
    /// The input point cloud (`--points`).
    pub points: Option<PointsJson>,
    pub intermediate: Vec<StageJson>,
    pub closed: Option<ClosedJson>,
    pub warnings: Vec<String>,
}

#[derive(Debug, Serialize)]
pub struct StatsJson {
    pub pruned1: usize,
    pub pruned2: usize,
    pub refined_vertices: usize,
}

#[derive(Debug, Serialize)]
pub struct ImageJson {
    pub width: u32,
    pub height: u32,
    pub mask: &'static str,
    /// Object pixels of the source image's mask (every pixel for `none`).
    pub mask_area: u64,
    /// `--box`: left, top, width, height in source pixels.
    pub r#box: Option<[f32; 4]>,
    /// Square crop in source pixels: x, y, side.
    pub crop: [f32; 3],
    pub fill: Option<f32>,
    pub bbox: Option<[u32; 4]>,
    pub model_input: u32,
    pub saved_input: Option<String>,
}

#[derive(Debug, Serialize)]
pub struct PointsJson {
    pub count: usize,
    pub format: &'static str,
    /// Axis-aligned bounds: min xyz, max xyz.
    pub bounds: [[f32; 3]; 2],
}

#[derive(Debug, Serialize)]
pub struct StageJson {
    pub stage: &'static str,
    pub path: String,
    pub vertices: usize,
    pub faces: usize,
    pub boundary_loops: usize,
}

#[derive(Debug, Serialize)]
pub struct ClosedJson {
    pub watertight: bool,
    pub open_edges: usize,
    /// The TMNet mesh the samples came from.
    pub source_vertices: usize,
    pub source_faces: usize,
    pub source_boundary_loops: usize,
    #[serde(flatten)]
    pub report: serde_json::Map<String, serde_json::Value>,
}

struct Ctx<'a> {
    args: &'a ReconstructArgs,
    engine: Engine<'static>,
    opts: ReconstructOptions,
    model: ModelJson,
    model_ms: f64,
    ui: Ui,
    plan: Vec<(PathBuf, Format)>,
    /// The inputs: images, or point clouds with `--points`.
    inputs: &'a [PathBuf],
    points: bool,
    /// `--max-pixels`, at most the engine's limit.
    max_pixels: u64,
}

/// Run the command; returns the exit code (the first failing input's, or 0). With `--json`, an
/// error before any input is processed (usage, model) is also reported as one JSON object.
pub fn run(args: &ReconstructArgs) -> CliResult<Code> {
    match setup(args) {
        Ok(ctx) => Ok(process(&ctx)),
        Err(e) => {
            if args.json {
                let obj = serde_json::json!({"ok": false, "output": args.output.display().to_string(), "error": ErrorJson::from(&e)});
                crate::ui::out(&obj.to_string());
            }
            Err(e)
        }
    }
}

fn setup(args: &ReconstructArgs) -> CliResult<Ctx<'_>> {
    if !args.image.mask.is_empty() && args.image.mask.len() != args.images.len() {
        return Err(CliError::msg(
            Code::Usage,
            format!("{} --mask file(s) for {} image(s): give one mask per image, in order, or none", args.image.mask.len(), args.images.len()),
        ));
    }
    if !args.image.boxes.is_empty() && args.image.boxes.len() != args.images.len() {
        return Err(CliError::msg(
            Code::Usage,
            format!("{} --box value(s) for {} image(s): give one box per image, in order, or none", args.image.boxes.len(), args.images.len()),
        ));
    }
    if !args.image.strokes.is_empty() && args.image.strokes.len() != args.image.boxes.len() {
        return Err(CliError::msg(
            Code::Usage,
            format!("{} --strokes file(s) for {} --box value(s): give one strokes file per box, in order, or none", args.image.strokes.len(), args.image.boxes.len()),
        ));
    }
    let points = !args.points.is_empty();
    let inputs: &[PathBuf] = if points { &args.points } else { &args.images };
    let plan = output::plan_outputs(inputs, &args.output, args.format)?;
    if let Some(s) = &args.save_input {
        let t = s.to_string_lossy();
        if args.images.len() > 1 && !(t.contains("{stem}") || t.contains("{index}")) {
            return Err(CliError::msg(Code::Usage, "--save-input with several images needs {stem} or {index} in the file name"));
        }
    }
    check_no_overwrite(args, inputs, &plan)?;
    let ui = Ui::new(args.quiet, inputs.len());
    let (max_pixels, lowered) = imageio::pixel_limit(args.image.max_pixels);
    if let Some(w) = lowered {
        ui.warn(&w);
    }
    let t0 = Instant::now();
    let (engine, model) = crate::cmd::load_engine(&args.engine)?;
    let model_ms = t0.elapsed().as_secs_f64() * 1e3;
    let encoder = engine.config().encoder;
    match (points, encoder) {
        (true, EncoderKind::ResNet18) => {
            return Err(CliError::msg(Code::Usage, format!("--points needs a point-cloud model (encoder pointnet); model '{}' encodes images", model.name)))
        }
        (false, EncoderKind::PointNet) => {
            return Err(CliError::msg(Code::Usage, format!("model '{}' encodes point clouds: give the inputs with --points", model.name)))
        }
        _ => {}
    }
    let opts = crate::cmd::reconstruct_options(&args.pipeline, args.keep_intermediate)?;
    Ok(Ctx { args, engine, opts, model, model_ms, ui, plan, inputs, points, max_pixels })
}

/// Every file this run may write (`-o` per input, the intermediates of `--keep-intermediate`,
/// `--save-input`) against every file it reads (images, masks, point clouds, the model): one that
/// resolves to the same file is a usage error, before anything is read or written.
fn check_no_overwrite(args: &ReconstructArgs, inputs: &[PathBuf], plan: &[(PathBuf, Format)]) -> CliResult<()> {
    let kind = if args.points.is_empty() { "input image" } else { "input point cloud" };
    let mut reads: Vec<(&str, PathBuf)> = inputs.iter().map(|p| (kind, p.clone())).collect();
    reads.extend(args.image.mask.iter().map(|p| ("--mask file", p.clone())));
    reads.extend(args.image.strokes.iter().map(|p| ("--strokes file", p.clone())));
    if let Some(m) = crate::model::input_path(args.engine.model.as_deref()) {
        reads.push(("model", m));
    }
    const STAGES: [&str; 5] = ["stage1", "pruned1", "stage2", "pruned2", "refined"];
    let mut writes: Vec<(&str, PathBuf)> = Vec::new();
    for (i, (out, _)) in plan.iter().enumerate() {
        writes.push(("-o", out.clone()));
        if args.keep_intermediate {
            writes.extend(STAGES.iter().map(|s| ("--keep-intermediate", output::sibling(out, s))));
        }
        if let (Some(t), false) = (&args.save_input, args.images.is_empty()) {
            writes.push(("--save-input", expand(t, &inputs[i], i)));
        }
    }
    match tmnet_lite_fsio::first_clash(writes.iter().map(|(_, p)| p), reads.iter().map(|(_, p)| p)) {
        Some((w, r)) => {
            let ((flag, w), (what, r)) = (&writes[w], &reads[r]);
            Err(CliError::msg(
                Code::Usage,
                format!("{flag} {} would overwrite the {what} {} (the same file): choose another output path", w.display(), r.display()),
            ))
        }
        None => Ok(()),
    }
}

fn process(ctx: &Ctx<'_>) -> Code {
    let args = ctx.args;
    let plan = &ctx.plan;
    let mut first_failure = Code::Ok;
    for (i, (input, (out, fmt))) in ctx.inputs.iter().zip(plan.iter()).enumerate() {
        ctx.ui.start(input);
        match one(ctx, i, input, args.image.silhouette(i), out, *fmt) {
            Ok(rep) => {
                if args.json {
                    ctx.ui.stdout(&serde_json::to_string(&rep).expect("serializable"));
                } else {
                    ctx.ui.info(&format!(
                        "{} -> {}: {} vertices, {} faces, {} boundary loop(s) [{:.0} ms, {}]",
                        input.display(),
                        out.display(),
                        rep.vertices,
                        rep.faces,
                        rep.boundary_loops,
                        rep.timings_ms.total,
                        rep.isa
                    ));
                }
            }
            Err(e) => {
                if first_failure == Code::Ok {
                    first_failure = e.code;
                }
                ctx.ui.error(&format!("{}: {e}", input.display()));
                if args.json {
                    let obj = serde_json::json!({
                        "input": input.display().to_string(),
                        "ok": false,
                        "output": out.display().to_string(),
                        "error": ErrorJson::from(&e),
                    });
                    ctx.ui.stdout(&obj.to_string());
                }
            }
        }
        ctx.ui.done();
    }
    ctx.ui.finish();
    first_failure
}

fn expand(template: &Path, input: &Path, index: usize) -> PathBuf {
    let stem = input.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    PathBuf::from(template.to_string_lossy().replace("{stem}", &stem).replace("{index}", &index.to_string()))
}

fn one(ctx: &Ctx<'_>, index: usize, input: &Path, silhouette: Silhouette<'_>, out: &Path, fmt: Format) -> CliResult<Report> {
    let t_start = Instant::now();
    let acquired = if ctx.points { from_points(ctx, input)? } else { from_image(ctx, index, input, silhouette)? };
    let t_rec = Instant::now();
    // (A pipeline whose pruning removes every face is an error of the core, never an empty mesh.)
    finish(ctx, input, out, fmt, acquired, t_start, t_rec)
}

/// One input, reconstructed; nothing written yet.
struct Acquired {
    rec: Reconstruction,
    image: Option<ImageJson>,
    points: Option<PointsJson>,
    warnings: Vec<String>,
    /// `--save-input`: the file and its PNG bytes, written by [`finish`] with the meshes (so that a
    /// run that fails leaves none of them).
    save_input: Option<(PathBuf, Vec<u8>)>,
    t_decoded: Instant,
    t_framed: Instant,
}

fn from_points(ctx: &Ctx<'_>, input: &Path) -> CliResult<Acquired> {
    let cloud = pointio::load(input, ctx.args.max_points)?;
    let t_decoded = Instant::now();
    let mut bounds = [[f32::INFINITY; 3], [f32::NEG_INFINITY; 3]];
    for p in &cloud.points {
        for k in 0..3 {
            bounds[0][k] = bounds[0][k].min(p[k]);
            bounds[1][k] = bounds[1][k].max(p[k]);
        }
    }
    let rec = ctx.engine.reconstruct_points(&cloud.points, &ctx.opts).map_err(|e| from_core(e, input.display()))?;
    let pj = PointsJson { count: cloud.points.len(), format: cloud.format.name(), bounds };
    Ok(Acquired { rec, image: None, points: Some(pj), warnings: Vec::new(), save_input: None, t_decoded, t_framed: t_decoded })
}

fn from_image(ctx: &Ctx<'_>, index: usize, input: &Path, silhouette: Silhouette<'_>) -> CliResult<Acquired> {
    let a = ctx.args;
    let cfg = ctx.engine.config();
    let loaded = imageio::load(input, ctx.max_pixels)?;
    let t_decoded = Instant::now();
    let fo = FramingOptions { fill: a.image.fill, crop: !a.image.no_crop, background: cfg.background, size: cfg.input_size as u32 };
    let framed = imageio::frame(&loaded, silhouette, &fo, ctx.max_pixels).map_err(|e| CliError { code: e.code, error: e.error.context(input.display().to_string()) })?;
    for w in &framed.warnings {
        ctx.ui.warn(&format!("{}: {w}", input.display()));
    }
    // Encoded now, written with the meshes once everything else has succeeded.
    let save_input = match &a.save_input {
        Some(t) => {
            let p = expand(t, input, index);
            let mut png = Vec::new();
            framed.rgb.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).map_err(|e| CliError::msg(Code::Failure, e))?;
            Some((p, png))
        }
        None => None,
    };
    let saved_input = save_input.as_ref().map(|(p, _)| p.display().to_string());
    let t_framed = Instant::now();
    let n = framed.rgb.width() as usize;
    let view = ImageView::rgb(framed.rgb.as_raw(), n, n);
    let rec: Reconstruction = ctx.engine.reconstruct(&view, &ctx.opts).map_err(|e| from_core(e, input.display()))?;
    let image = ImageJson {
        width: framed.source_size[0],
        height: framed.source_size[1],
        mask: framed.mask_name(),
        mask_area: framed.mask_area,
        r#box: match silhouette {
            Silhouette::Box { rect, .. } => Some(rect),
            _ => None,
        },
        crop: framed.crop,
        fill: (!a.image.no_crop).then_some(a.image.fill),
        bbox: framed.bbox,
        model_input: n as u32,
        saved_input,
    };
    Ok(Acquired { rec, image: Some(image), points: None, warnings: framed.warnings, save_input, t_decoded, t_framed })
}

fn finish(ctx: &Ctx<'_>, input: &Path, out: &Path, fmt: Format, acquired: Acquired, t_start: Instant, t_rec: Instant) -> CliResult<Report> {
    let Acquired { rec, image, points, warnings, save_input, t_decoded, t_framed } = acquired;
    let a = ctx.args;
    let (final_mesh, closed): (Mesh, Option<ClosedJson>) = if a.closed {
        closed_mesh(&rec.mesh, a, ctx.opts.seed).map_err(|e| CliError { code: e.code, error: e.error.context(input.display().to_string()) })?
    } else {
        (rec.mesh.clone(), None)
    };
    let t_closed = Instant::now();

    // Intermediates and --save-input first; removed again if the main output cannot be written.
    let mut written: Vec<PathBuf> = Vec::new();
    let mut intermediate = Vec::new();
    let write_all = |written: &mut Vec<PathBuf>, intermediate: &mut Vec<StageJson>| -> CliResult<()> {
        for s in &rec.stages {
            let p = output::sibling(out, s.kind.name());
            output::write_atomic(&p, &fmt.encode(&s.mesh)?)?;
            written.push(p.clone());
            intermediate.push(StageJson {
                stage: s.kind.name(),
                path: p.display().to_string(),
                vertices: s.mesh.positions.len(),
                faces: s.mesh.faces.len(),
                boundary_loops: s.mesh.boundary_loop_count(),
            });
        }
        if let Some((p, png)) = &save_input {
            output::write_atomic(p, png)?;
            written.push(p.clone());
        }
        output::write_atomic(out, &fmt.encode(&final_mesh)?)
    };
    if let Err(e) = write_all(&mut written, &mut intermediate) {
        for p in &written {
            let _ = std::fs::remove_file(p);
        }
        return Err(e);
    }
    let t_end = Instant::now();
    let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
    let timings = TimingsJson::new(
        &rec.timings,
        ctx.model_ms,
        ms(t_start, t_decoded),
        ms(t_decoded, t_framed),
        ms(t_rec, t_closed),
        ms(t_closed, t_end),
        ms(t_start, t_end),
    );
    Ok(Report {
        input: input.display().to_string(),
        ok: true,
        output: out.display().to_string(),
        format: fmt,
        model: ctx.model.clone(),
        isa: rec.isa.name().to_string(),
        head_kernel: ctx.engine.head_kernel_name().to_string(),
        threads: ctx.engine.threads(),
        seed: ctx.opts.seed,
        stages: rec.stats.stages,
        prune: ctx.opts.prune,
        vertices: final_mesh.positions.len(),
        faces: final_mesh.faces.len(),
        boundary_loops: final_mesh.boundary_loop_count(),
        euler_characteristic: final_mesh.euler_characteristic(),
        stats: StatsJson { pruned1: rec.stats.pruned1, pruned2: rec.stats.pruned2, refined_vertices: rec.stats.refined_vertices },
        timings_ms: timings,
        image,
        points,
        intermediate,
        closed,
        warnings,
    })
}

#[cfg(feature = "closed")]
fn closed_mesh(mesh: &Mesh, a: &ReconstructArgs, seed: u64) -> CliResult<(Mesh, Option<ClosedJson>)> {
    use crate::closed;
    if mesh.faces.is_empty() {
        return Err(CliError::msg(Code::Failure, "--closed: the reconstructed mesh is empty, there is nothing to sample"));
    }
    let opts = closed::ClosedOptions { samples: a.closed_samples as usize, depth: a.closed_depth as usize, seed };
    let (m, report) = closed::reconstruct(mesh, &opts).map_err(|e| CliError::new(Code::Failure, e.context("surface reconstruction (--closed)")))?;
    let open = closed::open_edges(&m);
    let j = ClosedJson {
        watertight: open == 0,
        open_edges: open,
        source_vertices: mesh.positions.len(),
        source_faces: mesh.faces.len(),
        source_boundary_loops: mesh.boundary_loop_count(),
        report: match serde_json::to_value(report) {
            Ok(serde_json::Value::Object(m)) => m,
            _ => Default::default(),
        },
    };
    Ok((m, Some(j)))
}

#[cfg(not(feature = "closed"))]
fn closed_mesh(_: &Mesh, _: &ReconstructArgs, _: u64) -> CliResult<(Mesh, Option<ClosedJson>)> {
    Err(CliError::msg(Code::Usage, "--closed needs a build with the `closed` feature (on by default)"))
}
