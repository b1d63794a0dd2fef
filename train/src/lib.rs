//! # tmnet-lite-train
//!
//! Trainer for tmnet-lite on burn 0.22 (Flex CPU backend): the authors' staged schedule
//! (optional SVR pretraining, subnet 1, subnet 2, subnet 3, optional fine-tune), their losses and
//! weights, checkpoints every N steps and on SIGINT, resume after `kill -9`, a background data
//! loader, progress bar, CSV logs and a loss-curve PNG, validation Chamfer, and export to the
//! core's compact weights format.
//!
//! The CLI crate wires `tmnet-lite train ...` to [`run`] with [`TrainArgs`].

#![deny(missing_debug_implementations)]

pub mod config;
pub mod data;
pub mod dataset;
pub mod eval;
pub mod export;
pub mod fast;
pub mod geom;
pub mod import;
pub mod infer;
pub mod loss;
pub mod model;
pub mod plot;
pub mod steps;
pub mod train;

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand, ValueEnum};

pub use config::{InputKind, RunConfig, Stage, StageKind, TemplateChoice};
pub use model::{Arch, TmNet};

/// `tmnet-lite train ...`
#[derive(Debug, Clone, Args)]
pub struct TrainArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: TrainCommand,
}

/// Trainer subcommands.
#[derive(Debug, Clone, Subcommand)]
#[allow(clippy::large_enum_variant)] // parsed once per process
pub enum TrainCommand {
    /// Create a run directory and train it (resumes instead when it already has a checkpoint
    /// with the same configuration).
    Start(StartArgs),
    /// Continue a run from its latest checkpoint with its stored schedule.
    Resume(ResumeArgs),
    /// Export a run's checkpoint to the compact weights format.
    Export(ExportArgs),
    /// Evaluate a run's checkpoint per category: deform-only baseline vs full TMNet.
    Eval(EvalArgs),
    /// Draw the loss curves of a run as a PNG.
    Plot(PlotArgs),
}

/// Options shared by every invocation that trains.
#[derive(Debug, Clone, Args)]
pub struct SessionArgs {
    /// Worker threads for burn and the geometry (keep low on a shared machine).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Stop (with a checkpoint) after this many steps in this invocation.
    #[arg(long)]
    pub max_steps: Option<usize>,
    /// Stop (with a checkpoint) after this many seconds in this invocation.
    #[arg(long)]
    pub max_seconds: Option<f64>,
    /// Gradients of the `ae` stage: `burn` (autodiff) or `fast` (the hand-written step on the
    /// core's kernels, checked against burn's gradients). Other stages always use burn; the
    /// checkpoints, optimizer state and exported files are the same either way.
    #[arg(long, value_enum, default_value_t = fast::Backend::Burn)]
    pub backend: fast::Backend,
}

/// `train start`.
#[derive(Debug, Clone, Args)]
pub struct StartArgs {
    /// Run directory (config, checkpoints, logs).
    #[arg(long)]
    pub run_dir: PathBuf,
    /// Dataset root (tmnet-lite-data format) or `synthetic:N`.
    #[arg(long)]
    pub data: String,
    /// Start from a compact model file (`.tmw`, e.g. the shipped default) instead of fresh
    /// weights: its input size, latent and head widths replace `--input-size`, `--latent` and
    /// `--head-widths`; `--input` and `--template` must match it.
    #[arg(long)]
    pub init: Option<PathBuf>,
    /// With --init: heads to start fresh (seeded initialisation) instead of from the file,
    /// comma-separated (deform1, estimate1, deform2, estimate2, refine), e.g. to train new
    /// estimators on the file's deformations.
    #[arg(long, value_delimiter = ',', requires = "init")]
    pub init_fresh: Vec<String>,
    /// Stages `kind:steps[@lr],...` with kind in ae, pretrain, subnet1, subnet2, subnet3, finetune.
    #[arg(long, default_value = "subnet1:6000,subnet2:1500,subnet3:600")]
    pub schedule: String,
    /// Default Adam learning rate.
    #[arg(long, default_value_t = 1e-3)]
    pub lr: f64,
    /// Images per step.
    #[arg(long, default_value_t = 8)]
    pub batch: usize,
    /// Input image side.
    #[arg(long, default_value_t = 128)]
    pub input_size: usize,
    /// Latent size.
    #[arg(long, default_value_t = 512)]
    pub latent: usize,
    /// Hidden widths of the heads.
    #[arg(long, value_delimiter = ',', default_value = "512,256,128")]
    pub head_widths: Vec<usize>,
    /// GT points per image in the Chamfer terms.
    #[arg(long, default_value_t = 2562)]
    pub gt_points: usize,
    /// Mesh samples per image (error targets, sample Chamfer).
    #[arg(long, default_value_t = 2500)]
    pub samples: usize,
    /// Samples used to estimate errors when pruning.
    #[arg(long, default_value_t = 10000)]
    pub prune_samples: usize,
    /// Pruning thresholds of stage 1 and 2.
    #[arg(long, value_delimiter = ',', default_value = "0.1,0.05")]
    pub tau: Vec<f32>,
    /// Seed.
    #[arg(long, default_value_t = 6185)]
    pub seed: u64,
    /// Categories (comma separated; empty: all).
    #[arg(long, value_delimiter = ',')]
    pub categories: Vec<String>,
    /// Use only views 0..N for training (0: all).
    #[arg(long, default_value_t = 0)]
    pub max_views: usize,
    /// Checkpoint every N steps.
    #[arg(long, default_value_t = 100)]
    pub ckpt_every: usize,
    /// Batches of precise batch-norm statistics for the frozen encoder and stage-1 heads at the
    /// start of subnet 2 (0: keep the training EMA).
    #[arg(long, default_value_t = 20)]
    pub recalibrate_at_subnet2: usize,
    /// Validate every N steps (0: every epoch).
    #[arg(long, default_value_t = 0)]
    pub val_every: usize,
    /// Validation shapes.
    #[arg(long, default_value_t = 64)]
    pub val_shapes: usize,
    /// Log a line every N steps (when no progress bar is shown).
    #[arg(long, default_value_t = 10)]
    pub log_every: usize,
    /// What the network reads: `image` (the ResNet on rendered views) or `points` (the PointNet on
    /// clouds of `--input-points` GT points: TMNet-AE).
    #[arg(long, default_value = "image")]
    pub input: String,
    /// Points per input cloud with `--input points`.
    #[arg(long, default_value_t = 2500)]
    pub input_points: usize,
    /// Class balance of the `estimate` stage's error loss around each stage's threshold (0: the
    /// authors' plain MSE; 1: samples beyond sqrt(tau/10) weigh as much in total as the rest).
    #[arg(long, default_value_t = 0.0)]
    pub est_balance: f64,
    /// Initial mesh: `sphere` (the authors' 2562 vertices) or `square` (a 51 x 51 grid on the
    /// unit square, embedded in exported models: the paper's initial-mesh ablation).
    #[arg(long, default_value = "sphere")]
    pub template: String,
    /// Keep every batch norm in inference mode while training (fixed running statistics; gamma
    /// and beta still train): the trained function is the exported one. For fine-tuning, e.g.
    /// with --init.
    #[arg(long)]
    pub frozen_bn: bool,
    /// The error estimators also see the log stretch of each sample's face (model files declare
    /// `estimator_input = xyz+stretch`). With --init of a file without it, the estimators start
    /// with a zero weight on the stretch (the file's function) and learn to use it.
    #[arg(long)]
    pub est_stretch: bool,
    /// The error estimators also see L octaves of Fourier features of each sample's position
    /// (`sin/cos(2^k pi x)`, k < L; model files declare `estimator_input = xyz+fourierL`). With
    /// --init of a file without them, the new inputs start at zero weight.
    #[arg(long, default_value_t = 0, value_name = "L", value_parser = clap::value_parser!(u8).range(0..=12))]
    pub est_fourier: u8,
    /// Overwrite an existing run directory's configuration (dangerous).
    #[arg(long)]
    pub force: bool,
    /// Session options.
    #[command(flatten)]
    pub session: SessionArgs,
}

/// `train resume`.
#[derive(Debug, Clone, Args)]
pub struct ResumeArgs {
    /// Run directory.
    #[arg(long)]
    pub run_dir: PathBuf,
    /// Change the remaining schedule first (finished stages and the current stage's kind stay;
    /// a stage written without `@lr` keeps its stored learning rate, an appended one gets the
    /// run's most common one).
    #[arg(long)]
    pub schedule: Option<String>,
    /// Session options.
    #[command(flatten)]
    pub session: SessionArgs,
}

/// Storage type of exported weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ExportDType {
    /// 32-bit floats.
    F32,
    /// IEEE half.
    F16,
    /// bfloat16.
    Bf16,
}

/// `train export`.
#[derive(Debug, Clone, Args)]
pub struct ExportArgs {
    /// Run directory.
    #[arg(long)]
    pub run_dir: PathBuf,
    /// Output file (`.tmw`).
    #[arg(long)]
    pub out: PathBuf,
    /// Storage type.
    #[arg(long, value_enum, default_value_t = ExportDType::F16)]
    pub dtype: ExportDType,
    /// Stages to declare (default: what the checkpoint has trained).
    #[arg(long)]
    pub stages: Option<usize>,
    /// Recompute batch-norm statistics over this many training batches before folding
    /// (precise BN, encoder then heads in inference order; 0: keep the training EMA).
    #[arg(long, default_value_t = 50)]
    pub recalibrate: usize,
    /// Pruning thresholds written into the model (default: the run's), e.g. chosen on the val
    /// split with `tmnet-lite eval --tau-sweep`.
    #[arg(long, value_name = "T1,T2", value_delimiter = ',')]
    pub tau: Option<Vec<f32>>,
    /// Worker threads (for the recalibration).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
}

/// `train eval`.
#[derive(Debug, Clone, Args)]
pub struct EvalArgs {
    /// Run directory.
    #[arg(long)]
    pub run_dir: PathBuf,
    /// Split.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// At most this many shapes per category (0: all).
    #[arg(long, default_value_t = 0)]
    pub per_category: usize,
    /// Chamfer points (mesh samples and GT points).
    #[arg(long, default_value_t = 2500)]
    pub points: usize,
    /// Write the results as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Evaluate this exported weights file with the core engine instead of the checkpoint.
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Override the pruning thresholds (two values).
    #[arg(long, value_delimiter = ',')]
    pub tau: Vec<f32>,
    /// Prune on each sample's true distance to the ground truth instead of the error
    /// estimators (the upper bound of topology modification on the same deformations).
    #[arg(long)]
    pub oracle: bool,
    /// Run the pipeline up to this stage (default: what the checkpoint has trained).
    #[arg(long)]
    pub stages: Option<usize>,
    /// Worker threads.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
}

/// `train plot`.
#[derive(Debug, Clone, Args)]
pub struct PlotArgs {
    /// Run directory.
    #[arg(long)]
    pub run_dir: PathBuf,
    /// Output PNG (default: `<run-dir>/loss.png`).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

fn init_threads(n: usize) {
    let n = n.max(1);
    // Ignore the error when a pool already exists (tests, repeated calls).
    let _ = rayon::ThreadPoolBuilder::new().num_threads(n).build_global();
}

fn session(s: &SessionArgs) -> train::Session {
    train::Session { max_steps: s.max_steps, max_seconds: s.max_seconds, quiet_bar: false, backend: s.backend }
}

/// Build the run configuration of `start`.
pub fn run_config(a: &StartArgs) -> Result<RunConfig> {
    if a.tau.len() != 2 {
        bail!("--tau needs two values");
    }
    let cfg = RunConfig {
        arch: Arch { input_size: a.input_size, latent: a.latent, head_widths: a.head_widths.clone(), enc_widths: [64, 128, 256, 512], est_stretch: a.est_stretch, est_fourier: a.est_fourier },
        schedule: config::parse_schedule(&a.schedule, a.lr)?,
        weights: config::Weights { est_balance: a.est_balance, ..config::Weights::default() },
        batch: a.batch,
        gt_points: a.gt_points,
        samples: a.samples,
        prune_samples: a.prune_samples,
        tau: [a.tau[0], a.tau[1]],
        seed: a.seed,
        data: a.data.clone(),
        categories: a.categories.clone(),
        max_views: a.max_views,
        ckpt_every: a.ckpt_every,
        val_every: a.val_every,
        val_shapes: a.val_shapes,
        log_every: a.log_every,
        recalibrate_at_subnet2: a.recalibrate_at_subnet2,
        input: config::InputKind::parse(&a.input)?,
        input_points: a.input_points,
        template: config::TemplateChoice::parse(&a.template)?,
        init: None,
        frozen_bn: a.frozen_bn,
    };
    let mut cfg = cfg;
    if let Some(path) = &a.init {
        let bytes = std::fs::read(path).with_context(|| format!("reading --init {}", path.display()))?;
        let w = import::parse(&bytes).with_context(|| format!("--init {}", path.display()))?;
        let info = import::describe(&w).with_context(|| format!("--init {}", path.display()))?;
        if info.input != cfg.input {
            bail!("--init {} is a {:?} model: pass --input {}", path.display(), info.input, if info.input == config::InputKind::Points { "points" } else { "images" });
        }
        if info.template != cfg.template {
            bail!("--init {} uses the {:?} template: pass --template {}", path.display(), info.template, if info.template == config::TemplateChoice::Square { "square" } else { "sphere" });
        }
        let checksum = w.checksum();
        cfg.arch = Arch { est_stretch: info.arch.est_stretch || a.est_stretch, est_fourier: info.arch.est_fourier.max(a.est_fourier), ..info.arch };
        for h in &a.init_fresh {
            if !tmnet_lite::config::names::HEADS.contains(&h.as_str()) {
                bail!("--init-fresh {h}: not a head (deform1, estimate1, deform2, estimate2, refine)");
            }
        }
        cfg.init = Some(config::InitModel { path: path.display().to_string(), checksum, stages: info.stages, fresh: a.init_fresh.clone() });
    }
    if cfg.input == config::InputKind::Points && !(16..=1 << 20).contains(&cfg.input_points) {
        bail!("--input-points must be in 16..=1048576");
    }
    export::model_config(&cfg.arch, 3, cfg.tau, export::ExportKind { input: cfg.input, template: cfg.template })?;
    if cfg.batch < 2 {
        bail!("--batch must be at least 2 (batch norm)");
    }
    Ok(cfg)
}

/// Run a trainer subcommand.
pub fn run(args: TrainArgs) -> Result<()> {
    match args.command {
        TrainCommand::Start(a) => {
            init_threads(a.session.threads);
            let cfg = run_config(&a)?;
            let rd = train::RunDir(a.run_dir.clone());
            std::fs::create_dir_all(&a.run_dir).with_context(|| format!("creating {}", a.run_dir.display()))?;
            if rd.config().exists() && !a.force {
                let old = rd.read_config()?;
                if old != cfg {
                    bail!("{} already holds a different run configuration (use `train resume`, or --force)", a.run_dir.display());
                }
            } else {
                std::fs::write(rd.config(), serde_json::to_string_pretty(&cfg)?)?;
            }
            let st = train::train(&a.run_dir, &session(&a.session))?;
            println!("state: stage {} step {} global {} elapsed {:.0}s done {}", st.stage, st.step, st.global_step, st.elapsed_s, st.done);
            let _ = plot::plot_run(&rd, None);
            Ok(())
        }
        TrainCommand::Resume(a) => {
            init_threads(a.session.threads);
            if let Some(s) = &a.schedule {
                train::set_schedule(&a.run_dir, s)?;
            }
            let st = train::train(&a.run_dir, &session(&a.session))?;
            println!("state: stage {} step {} global {} elapsed {:.0}s done {}", st.stage, st.step, st.global_step, st.elapsed_s, st.done);
            let _ = plot::plot_run(&train::RunDir(a.run_dir), None);
            Ok(())
        }
        TrainCommand::Export(a) => {
            let rd = train::RunDir(a.run_dir.clone());
            let cfg = rd.read_config()?;
            let dev = burn::tensor::Device::flex();
            init_threads(a.threads);
            let (model, state, ck) = train::load_model(&rd, &cfg, &burn::tensor::Device::flex().autodiff())?;
            let Some(ck) = ck else {
                bail!("{} has no checkpoint", a.run_dir.display());
            };
            let points = cfg.input == config::InputKind::Points;
            if points && a.recalibrate > 0 {
                eprintln!("note: --recalibrate is for image models (it runs the ResNet); a points run keeps its training statistics");
            }
            // Stages begun so far: the current one counts once it has taken a step.
            let begun = if state.done { cfg.schedule.len() } else { state.stage + usize::from(state.step > 0) };
            let keep = train::keeps_file_statistics(&cfg, begun);
            if keep && a.recalibrate > 0 && !points {
                eprintln!("note: this run started from {} and has not trained the encoder: its batch-norm statistics are the file's, --recalibrate is skipped", cfg.init.as_ref().map_or("", |i| i.path.as_str()));
            }
            let recalibrated = if a.recalibrate > 0 && !points && !keep { a.recalibrate } else { 0 };
            let model = if recalibrated > 0 { train::recalibrate(model, &cfg, recalibrated)? } else { model };
            let _ = &dev;
            let stages = a.stages.unwrap_or(state.stages_trained.max(1));
            let dtype = match a.dtype {
                ExportDType::F32 => tmnet_lite::DType::F32,
                ExportDType::F16 => tmnet_lite::DType::F16,
                ExportDType::Bf16 => tmnet_lite::DType::BF16,
            };
            let tau = match a.tau.as_deref() {
                None => cfg.tau,
                Some([t1, t2]) if t1.is_finite() && t2.is_finite() && *t1 >= 0.0 && *t2 >= 0.0 => [*t1, *t2],
                Some(t) => bail!("--tau needs two non-negative thresholds, got {t:?}"),
            };
            // The weights tool's conversion. Without recalibration the network is the checkpoint's,
            // so its own model.bpk is converted: `tmnet-weights convert` of the run then writes the
            // same file, hash of the burnpack in the source included.
            let from = export::Provenance { state: Some(&state), recalibrated };
            let kind = export::ExportKind { input: cfg.input, template: cfg.template };
            let (bytes, report) = if recalibrated > 0 {
                export::export(&burn::module::Module::valid(&model), &cfg.arch, stages, tau, dtype, &from, kind)?
            } else {
                let bpk = ck.join("model.bpk");
                let bpk = std::fs::read(&bpk).with_context(|| format!("reading {}", bpk.display()))?;
                export::export_burnpack(&bpk, &cfg.arch, stages, tau, dtype, &from, kind)?
            };
            for w in &report.warnings {
                eprintln!("warning: {w}");
            }
            if let Some(p) = a.out.parent() {
                std::fs::create_dir_all(p)?;
            }
            // Written beside the target and renamed: never a half-written model.
            let tmp = a.out.with_extension("tmw.partial");
            std::fs::write(&tmp, &bytes)?;
            std::fs::rename(&tmp, &a.out)?;
            println!("wrote {} ({} bytes, {} stages, step {})", a.out.display(), bytes.len(), stages, state.global_step);
            Ok(())
        }
        TrainCommand::Eval(a) => {
            init_threads(a.threads);
            eval::run_eval(&a)
        }
        TrainCommand::Plot(a) => {
            let out = plot::plot_run(&train::RunDir(a.run_dir.clone()), a.out.as_deref())?;
            println!("wrote {}", out.display());
            Ok(())
        }
    }
}
