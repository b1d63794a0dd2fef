//! `tmnet-lite eval DATASET`: reconstruct every test shape of a dataset (read with
//! `tmnet_lite_data::Dataset`) with the engine, and score the meshes against the shapes' ground-truth
//! points with `tmnet_lite_eval::Evaluator` (Chamfer, EMD, F-score; per category and column).

use std::path::PathBuf;

use clap::Args;
use tmnet_lite::ImageView;
use tmnet_lite_data::dataset::{Dataset, Split};
use tmnet_lite_eval::{EvalConfig, EvalItem, Evaluator, GroundTruth};

use crate::args::{EngineArgs, PipelineArgs};
use crate::exit::{from_core, CliError, CliResult, Code};
use crate::imageio::{self, FramingOptions, Loaded};
use crate::output;
use crate::ui::Ui;

/// Which meshes to score: the paper's ablations (Table 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Column {
    /// The deform-only baseline: stage 1's deformation of the sphere, no pruning.
    Baseline,
    /// Topology modification: every deform + prune stage, no boundary refinement.
    Topology,
    /// The full model: every stage the model has (topology modification + boundary refinement).
    #[value(alias = "tmnet")]
    Full,
}

impl Column {
    /// The column's heading for a model with `model_stages` stages (a model without a refinement
    /// head has no "+ boundary refinement" step: its full column says so).
    fn label(self, model_stages: usize) -> &'static str {
        match self {
            Column::Baseline => "baseline (deform only)",
            Column::Topology => "+ topology modification",
            Column::Full if model_stages < 3 => "full (every stage; no refinement head)",
            Column::Full => "+ boundary refinement",
        }
    }

    /// (stages, prune) for a model with `model_stages` stages.
    fn plan(self, model_stages: usize) -> (usize, bool) {
        match self {
            Column::Baseline => (1, false),
            Column::Topology => (model_stages.min(2), true),
            Column::Full => (model_stages, true),
        }
    }
}

/// Metric protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Protocol {
    /// The paper's: 10 000 points, all GT points, ICP alignment, CD + EMD (+ F-score).
    Paper,
    /// The authors' README: 2048 points each side, no ICP.
    Readme,
    /// The literature's: both shapes normalised to bounding-box centre 0 / diagonal 1, 10 000
    /// points each side, no ICP, CD and F-score at 1 % and 2 % of the diagonal (no EMD).
    Bbox,
    /// As `bbox`, with rigid ICP alignment after the normalisation.
    BboxIcp,
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Dataset folder (with manifest.json), as written by `tmnet-lite-data build`.
    #[arg(value_name = "DATASET")]
    pub dataset: PathBuf,
    /// Split to evaluate.
    #[arg(long, default_value = "test", value_parser = ["train", "val", "test"])]
    pub split: String,
    /// Only these categories (comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub categories: Option<Vec<String>>,
    /// Views per shape (the first N; 0 = all).
    #[arg(long, default_value_t = 1)]
    pub views: usize,
    /// Point-cloud (TMNet-AE) models: points per input cloud, drawn from each shape's ground-truth
    /// points (the same draw every run; the paper's 2500).
    #[arg(long, default_value_t = 2500)]
    pub input_points: usize,
    /// At most this many shapes (evenly spaced over the split).
    #[arg(long, value_name = "N")]
    pub max_shapes: Option<usize>,
    /// Columns (comma-separated): baseline, topology, full (alias tmnet).
    #[arg(long, value_enum, value_delimiter = ',', default_value = "baseline,topology,full")]
    pub columns: Vec<Column>,
    /// The paper's threshold sweep: one extra column `tau=T` per value, the full model with
    /// thresholds (T, T * tau2/tau1 of the model), e.g. 0.02,0.05,0.1,0.2,0.5. A value `T1/T2`
    /// sets both stages' thresholds (column `tau=T1/T2`, not drawn by --tau-plot).
    #[arg(long, value_name = "T[/T2],...", value_delimiter = ',', value_parser = parse_sweep_tau)]
    pub tau_sweep: Vec<SweepTau>,
    /// Draw the sweep (CD and both directional terms against tau) into this PNG.
    #[arg(long, value_name = "FILE.png", requires = "tau_sweep")]
    pub tau_plot: Option<PathBuf>,
    /// The estimator's ceiling: one extra column `oracle tau=T` per value, stage 1's mesh pruned by
    /// the *true* distance of its samples to the ground-truth points (max d^2 per face > T / 10, then
    /// the authors' cleanup; no stage 2, no refinement). What a perfect stage-1 estimator would give.
    #[arg(long, value_name = "T,...", value_delimiter = ',')]
    pub oracle_tau: Vec<f32>,
    /// Metric protocol.
    #[arg(long, value_enum, default_value = "paper")]
    pub protocol: Protocol,
    /// Skip the EMD (the slowest metric).
    #[arg(long)]
    pub no_emd: bool,
    /// Re-frame the renders like photos (crop + centre to --fill); default: feed them as rendered,
    /// which is how the model saw its training images.
    #[arg(long)]
    pub reframe: bool,
    /// Fill fraction for --reframe.
    #[arg(long, default_value_t = 0.7)]
    pub fill: f32,
    /// Write the report here too (.json: JSON, otherwise Markdown).
    #[arg(short, long, value_name = "FILE")]
    pub output: Option<PathBuf>,
    /// Print the JSON report on stdout instead of Markdown.
    #[arg(long)]
    pub json: bool,
    /// No progress bar.
    #[arg(short, long)]
    pub quiet: bool,
    #[command(flatten)]
    pub engine: EngineArgs,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
}

/// One `--tau-sweep` value: stage 1's threshold, and stage 2's when given as `T1/T2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepTau {
    pub first: f32,
    pub second: Option<f32>,
}

impl SweepTau {
    /// The column's name: `tau=T` (parsed back by `tmnet_lite_eval::parse_tau_column` for the
    /// plot) or `tau=T1/T2`.
    fn label(&self) -> String {
        match self.second {
            Some(t2) => format!("tau={}/{t2}", self.first),
            None => format!("tau={}", self.first),
        }
    }
}

fn parse_sweep_tau(s: &str) -> Result<SweepTau, String> {
    let one = |v: &str| -> Result<f32, String> {
        match v.trim().parse::<f32>() {
            Ok(t) if t.is_finite() && t >= 0.0 => Ok(t),
            Ok(_) => Err(format!("{v}: thresholds must be finite and non-negative")),
            Err(_) => Err(format!("{v}: not a number (expected T or T1/T2)")),
        }
    };
    match s.split_once('/') {
        Some((a, b)) => Ok(SweepTau { first: one(a)?, second: Some(one(b)?) }),
        None => Ok(SweepTau { first: one(s)?, second: None }),
    }
}

fn to_loaded(img: &tmnet_lite_data::RgbaImage) -> CliResult<Loaded> {
    let rgba = image::RgbaImage::from_raw(img.width, img.height, img.data.clone())
        .ok_or_else(|| CliError::msg(Code::Input, "a dataset view has an inconsistent size"))?;
    let has_alpha = rgba.pixels().any(|p| p[3] < 255);
    Ok(Loaded { rgba, has_alpha })
}

pub fn run(a: &EvalArgs) -> CliResult<Code> {
    if a.oracle_tau.iter().any(|t| !t.is_finite() || *t < 0.0) {
        return Err(CliError::msg(Code::Usage, format!("--oracle-tau {:?}: thresholds must be finite and non-negative", a.oracle_tau)));
    }
    let ds = Dataset::open(&a.dataset).map_err(|e| CliError::msg(Code::Input, e))?;
    let split = Split::parse(&a.split).expect("clap checked the split");
    let mut shapes: Vec<_> = ds
        .shapes(split)
        .into_iter()
        .filter(|s| a.categories.as_ref().is_none_or(|c| c.contains(&s.category)))
        .collect();
    if let Some(m) = a.max_shapes {
        if m > 0 && shapes.len() > m {
            let n = shapes.len();
            shapes = (0..m).map(|i| shapes[i * n / m]).collect();
        }
    }
    if shapes.is_empty() {
        return Err(CliError::msg(Code::Input, format!("{}: no {} shapes to evaluate", a.dataset.display(), a.split)));
    }
    let (engine, model) = crate::cmd::load_engine(&a.engine)?;
    let cfg = engine.config().clone();
    let mut columns: Vec<Column> = Vec::new();
    for c in &a.columns {
        if !columns.contains(c) {
            columns.push(*c);
        }
    }
    let ratio = if cfg.tau[0] > 0.0 { cfg.tau[1] / cfg.tau[0] } else { 0.5 };
    let point_model = cfg.encoder == tmnet_lite::config::EncoderKind::PointNet;
    let bar_total: usize = shapes.iter().map(|s| if point_model { 1 } else if a.views == 0 { s.n_views } else { a.views.min(s.n_views) }).sum();
    let ui = Ui::new(a.quiet, bar_total.max(2));
    ui.note(&format!(
        "evaluating {} {} shape(s), {bar_total} view(s), columns {:?}, model {}",
        shapes.len(),
        a.split,
        columns,
        model.name
    ));
    // Every column's options, the same for every view.
    let base = crate::cmd::reconstruct_options(&a.pipeline, false)?;
    let mut runs: Vec<(String, tmnet_lite::ReconstructOptions)> = columns
        .iter()
        .map(|c| {
            let (stages, prune) = c.plan(cfg.stages);
            (c.label(cfg.stages).to_string(), tmnet_lite::ReconstructOptions { stages: Some(stages), prune, ..base.clone() })
        })
        .collect();
    for t in &a.tau_sweep {
        let tau = match t.second {
            Some(t2) => [t.first, t2],
            None => [t.first, t.first * ratio],
        };
        runs.push((t.label(), tmnet_lite::ReconstructOptions { tau: Some(tau), prune: true, ..base.clone() }));
    }
    let stage1 = tmnet_lite::ReconstructOptions { stages: Some(1), prune: false, ..base.clone() };
    let mut items = Vec::new();
    let mut gt = GroundTruth::new();
    let mut failures = 0usize;
    for s in &shapes {
        let pc = ds.load_points(s).map_err(|e| CliError::msg(Code::Input, e))?;
        if point_model {
            // TMNet-AE: the input is a cloud of the shape's own GT points (no view).
            let cloud = input_cloud(&pc.points, a.input_points, &s.id);
            ui.start(std::path::Path::new(&s.id));
            let z = engine.encode_points(&cloud).map_err(|e| from_core(e, &s.id))?;
            for (label, opts) in &runs {
                match engine.reconstruct_latent(&z, opts) {
                    Ok(r) => items.push(EvalItem { category: s.category.clone(), id: s.id.clone(), column: label.clone(), positions: r.mesh.positions, faces: r.mesh.faces }),
                    Err(e) => {
                        failures += 1;
                        ui.warn(&format!("{}", from_core(e, &s.id)));
                        items.push(EvalItem { category: s.category.clone(), id: s.id.clone(), column: label.clone(), positions: vec![], faces: vec![] });
                    }
                }
            }
            failures += oracle_columns(&engine, &z, &pc.points, &a.oracle_tau, &stage1, &s.category, &s.id, &ui, &mut items)?;
            gt.insert(format!("{}/{}", s.category, s.id), pc.points.clone());
            ui.done();
            continue;
        }
        let n_views = if a.views == 0 { s.n_views } else { a.views.min(s.n_views) };
        for v in 0..n_views {
            let view = ds.load_view(s, v).map_err(|e| CliError::msg(Code::Input, e))?;
            let loaded = to_loaded(&view)?;
            let fo = FramingOptions { fill: a.fill, crop: a.reframe, background: cfg.background, size: cfg.input_size as u32 };
            let framed = imageio::frame(&loaded, imageio::Silhouette::Auto, &fo, u64::MAX)?;
            let n = framed.rgb.width() as usize;
            let iv = ImageView::rgb(framed.rgb.as_raw(), n, n);
            let id = if n_views > 1 { format!("{}#{v}", s.id) } else { s.id.clone() };
            ui.start(std::path::Path::new(&id));
            // One encoding per view, shared by every column.
            let z = engine.encode_image(&iv).map_err(|e| from_core(e, &id))?;
            for (label, opts) in &runs {
                match engine.reconstruct_latent(&z, opts) {
                    Ok(r) => items.push(EvalItem { category: s.category.clone(), id: id.clone(), column: label.clone(), positions: r.mesh.positions, faces: r.mesh.faces }),
                    Err(e) => {
                        failures += 1;
                        let e = from_core(e, &id);
                        ui.warn(&format!("{e}"));
                        items.push(EvalItem { category: s.category.clone(), id: id.clone(), column: label.clone(), positions: vec![], faces: vec![] });
                    }
                }
            }
            failures += oracle_columns(&engine, &z, &pc.points, &a.oracle_tau, &stage1, &s.category, &id, &ui, &mut items)?;
            gt.insert(format!("{}/{}", s.category, id), pc.points.clone());
            ui.done();
        }
    }
    let mut ec = match a.protocol {
        Protocol::Paper => EvalConfig::paper(),
        Protocol::Readme => EvalConfig::readme(),
        Protocol::Bbox => EvalConfig::bbox(),
        Protocol::BboxIcp => EvalConfig::bbox_icp(),
    };
    if a.no_emd {
        ec.emd = false;
    }
    if failures > 0 {
        ui.warn(&format!("{failures} reconstruction(s) failed; they count as failed shapes in the report"));
    }
    ui.finish();
    if !a.tau_sweep.is_empty() {
        ec.keep_per_shape = true;
    }
    let ev = Evaluator::new(ec);
    let report = ev.evaluate(&items, &gt, &|_| {});
    if let Some(p) = &a.tau_plot {
        let pts = tmnet_lite_eval::tau_points_from_shapes(&report.shapes, tmnet_lite_eval::parse_tau_column);
        let opts = tmnet_lite_eval::PlotOptions { title: format!("tau sweep: {} ({} split, {} shapes)", model.name, a.split, shapes.len()), ..Default::default() };
        let mut png = Vec::new();
        tmnet_lite_eval::render_tau_sweep(&pts, &opts)
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .map_err(|e| CliError::msg(Code::Failure, format!("tau plot: {e}")))?;
        output::write_atomic(p, &png)?;
    }
    let text = if a.json { report.to_json() } else { report.to_markdown() };
    outln!("{text}");
    if let Some(p) = &a.output {
        let body = if p.extension().is_some_and(|e| e.eq_ignore_ascii_case("json")) { report.to_json() } else { report.to_markdown() };
        output::write_atomic(p, body.as_bytes())?;
    }
    Ok(Code::Ok)
}

/// The `--oracle-tau` columns of one input (latent `z`): pushes one item per threshold, returns how
/// many failed (every face pruned).
#[allow(clippy::too_many_arguments)]
fn oracle_columns(
    engine: &tmnet_lite::Engine<'_>,
    z: &[f32],
    gt_points: &[[f32; 3]],
    taus: &[f32],
    stage1: &tmnet_lite::ReconstructOptions,
    category: &str,
    id: &str,
    ui: &Ui,
    items: &mut Vec<EvalItem>,
) -> CliResult<usize> {
    if taus.is_empty() {
        return Ok(0);
    }
    let v1 = engine.reconstruct_latent(z, stage1).map_err(|e| from_core(e, id))?.template_positions;
    let tree = tmnet_lite_eval::KdTree::new(gt_points);
    let sampling = tmnet_lite::Sampling {
        num_samples: stage1.num_samples.unwrap_or(engine.config().num_samples),
        min_samples_per_face: stage1.min_samples_per_face,
        seed: stage1.seed,
    };
    let faces = engine.template().1;
    let mut failures = 0;
    for &t in taus {
        // Stage 1's mesh pruned as the pipeline prunes it, each sample's error its true distance to
        // the nearest ground-truth point.
        let mut alive = vec![true; faces.len()];
        let pruned = engine.prune_on_errors(&v1, &mut alive, 1, t, &sampling, |samples| {
            Ok(samples.points.iter().map(|&p| tree.nearest(p).map_or(f32::INFINITY, |(_, d2)| d2.sqrt())).collect())
        })
        .and_then(|_| tmnet_lite::Mesh::compact(&v1, faces, &alive));
        let (positions, faces) = match pruned {
            Ok(m) => (m.positions, m.faces),
            Err(e) => {
                failures += 1;
                ui.warn(&format!("{} (the oracle at tau {t})", from_core(e, id)));
                (vec![], vec![])
            }
        };
        items.push(EvalItem { category: category.to_string(), id: id.to_string(), column: format!("oracle tau={t}"), positions, faces });
    }
    Ok(failures)
}

/// `n` of `points` without replacement (all of them, in order, when there are at most `n`), by a
/// SplitMix64 stream seeded with the FNV-1a hash of the shape id: the same cloud every run.
fn input_cloud(points: &[[f32; 3]], n: usize, id: &str) -> Vec<[f32; 3]> {
    if points.len() <= n {
        return points.to_vec();
    }
    let mut state = id.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3));
    let mut next = || {
        state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    };
    let mut idx: Vec<usize> = (0..points.len()).collect();
    for i in 0..n {
        let j = i + (next() % (points.len() - i) as u64) as usize;
        idx.swap(i, j);
    }
    idx[..n].iter().map(|&i| points[i]).collect()
}
