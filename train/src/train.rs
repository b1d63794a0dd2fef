//! The training loop: staged schedule, checkpoints (every N steps, at stage ends and on SIGINT;
//! atomic so a `kill -9` leaves the last complete one), resume, CSV logs, validation.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use burn::module::{Module, Param};
use burn::nn::BatchNorm;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::store::ModuleRecord;
use burn::tensor::Device;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::{Deserialize, Serialize};

use crate::config::{RunConfig, StageKind};
use crate::data::{self, Plan, Shapes, Source};
use crate::model::{Head, Hidden, TmNet};
use crate::steps::{self, FrozenCache, Geo};

/// Progress of a run (saved with every checkpoint).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct State {
    /// Current stage index.
    pub stage: usize,
    /// Next step within the stage.
    pub step: usize,
    /// Steps done over all stages.
    pub global_step: usize,
    /// Training wall time so far (seconds, over all sessions).
    pub elapsed_s: f64,
    /// Highest stage (1..=3) the network has trained weights for.
    pub stages_trained: usize,
    /// Whole schedule finished.
    pub done: bool,
}

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Install the SIGINT/SIGTERM handler (once).
pub fn install_interrupt_handler() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = ctrlc::set_handler(|| {
            if INTERRUPTED.swap(true, Ordering::SeqCst) {
                eprintln!("second interrupt: exiting without checkpoint");
                std::process::exit(130);
            }
            eprintln!("interrupt: saving a checkpoint after this step");
        });
    });
}

/// Request a stop at the next step boundary (tests).
pub fn request_stop() {
    INTERRUPTED.store(true, Ordering::SeqCst);
}

/// Paths inside a run directory.
#[derive(Debug, Clone)]
pub struct RunDir(pub PathBuf);

impl RunDir {
    /// `config.json`.
    pub fn config(&self) -> PathBuf {
        self.0.join("config.json")
    }
    /// The current checkpoint directory.
    pub fn ckpt(&self) -> PathBuf {
        self.0.join("ckpt")
    }
    /// `log.csv`.
    pub fn log(&self) -> PathBuf {
        self.0.join("log.csv")
    }
    /// `val.csv`.
    pub fn val(&self) -> PathBuf {
        self.0.join("val.csv")
    }
    /// Read the configuration.
    pub fn read_config(&self) -> Result<RunConfig> {
        let s = fs::read_to_string(self.config()).with_context(|| format!("reading {}", self.config().display()))?;
        Ok(serde_json::from_str(&s)?)
    }
    /// Latest complete checkpoint directory, if any (falls back to the previous one when a
    /// crash happened between the two renames).
    pub fn latest_ckpt(&self) -> Option<PathBuf> {
        [self.ckpt(), self.0.join("ckpt.old")].into_iter().find(|d| d.join("state.json").exists() && d.join("model.bpk").exists())
    }
}

/// Load the network of the latest checkpoint (or a fresh one) and its state.
pub fn load_model(run: &RunDir, cfg: &RunConfig, dev: &Device) -> Result<(TmNet, State, Option<PathBuf>)> {
    let ae = cfg.schedule.iter().any(|s| s.kind == StageKind::Ae) || cfg.input == crate::config::InputKind::Points;
    let model = TmNet::with_pointnet(&cfg.arch, cfg.seed, ae, dev);
    match run.latest_ckpt() {
        Some(d) => {
            let state: State = serde_json::from_str(&fs::read_to_string(d.join("state.json"))?)?;
            let rec = ModuleRecord::load(d.join("model.bpk")).map_err(|e| anyhow::anyhow!("{e}"))?;
            let model = model.try_load_record(rec).map_err(|e| anyhow::anyhow!("loading checkpoint: {e}"))?;
            Ok((model, state, Some(d)))
        }
        None => match &cfg.init {
            // A run started from a model file (`start --init`): its weights, and the stages it
            // holds count as trained (export and validation use them).
            Some(init) => {
                let bytes = fs::read(&init.path).with_context(|| format!("reading the run's initial model {}", init.path))?;
                let w = crate::import::parse(&bytes).with_context(|| format!("the run's initial model {}", init.path))?;
                let sum = w.checksum();
                if sum != init.checksum {
                    bail!("{} is not the model this run started from (checksum {sum:#x}, the run recorded {:#x})", init.path, init.checksum);
                }
                let (model, info) = crate::import::import_fresh(&w, Some(&cfg.arch), &init.fresh, cfg.seed, dev)?;
                if info.arch != cfg.arch {
                    bail!("{} declares {:?}, the run {:?}", init.path, info.arch, cfg.arch);
                }
                Ok((model, State { stages_trained: info.stages, ..State::default() }, None))
            }
            None => Ok((model, State::default(), None)),
        },
    }
}

fn save_ckpt(run: &RunDir, model: &TmNet, optim: &ModuleOptimizer, state: &State) -> Result<()> {
    let tmp = run.0.join("ckpt.tmp");
    let _ = fs::remove_dir_all(&tmp);
    fs::create_dir_all(&tmp)?;
    model.clone().save_file(tmp.join("model.bpk")).map_err(|e| anyhow::anyhow!("{e}"))?;
    optim.save(tmp.join("optim.bpk")).map_err(|e| anyhow::anyhow!("{e}"))?;
    fs::write(tmp.join("state.json"), serde_json::to_string_pretty(state)?)?;
    // fsync the files so a crash after the rename never sees a partial checkpoint.
    for f in ["model.bpk", "optim.bpk", "state.json"] {
        fs::File::open(tmp.join(f))?.sync_all()?;
    }
    let cur = run.ckpt();
    let old = run.0.join("ckpt.old");
    let _ = fs::remove_dir_all(&old);
    if cur.exists() {
        fs::rename(&cur, &old)?;
    }
    fs::rename(&tmp, &cur)?;
    let _ = fs::remove_dir_all(&old);
    Ok(())
}

/// Open the configured data for a split.
pub fn open_source(cfg: &RunConfig, split: &str) -> Result<Arc<dyn Source>> {
    if let Some(rest) = cfg.data.strip_prefix("synthetic:") {
        let n: usize = rest.parse().context("synthetic:N")?;
        let (n, seed) = match split {
            "train" => (n, 1),
            "val" => ((n / 4).max(2), 2),
            _ => ((n / 4).max(2), 3),
        };
        return Ok(Arc::new(data::SyntheticSource { n, n_views: 4, seed, points: 2000 }));
    }
    Ok(Arc::new(crate::dataset::DatasetSource::open(Path::new(&cfg.data), split, &cfg.categories)?))
}

/// A fresh-parameter copy of a head (new parameter ids, same values and statistics).
fn copy_head(h: &Head, dev: &Device) -> Head {
    fn p1(p: &Param<burn::tensor::Tensor<1>>, dev: &Device) -> Param<burn::tensor::Tensor<1>> {
        Param::from_tensor(p.val().detach().to_device(dev))
    }
    fn p2(p: &Param<burn::tensor::Tensor<2>>, dev: &Device) -> Param<burn::tensor::Tensor<2>> {
        Param::from_tensor(p.val().detach().to_device(dev))
    }
    fn bn(b: &BatchNorm, dev: &Device) -> BatchNorm {
        let mut n = burn::nn::BatchNormConfig::new(b.gamma.val().dims()[0]).with_epsilon(b.epsilon).with_momentum(b.momentum).init(dev);
        n.gamma = p1(&b.gamma, dev);
        n.beta = p1(&b.beta, dev);
        n.running_mean = burn::module::RunningState::new(b.running_mean.value().to_device(dev));
        n.running_var = burn::module::RunningState::new(b.running_var.value().to_device(dev));
        n
    }
    Head {
        w1x: p2(&h.w1x, dev),
        w1z: p2(&h.w1z, dev),
        b1: p1(&h.b1, dev),
        bn1: bn(&h.bn1, dev),
        hidden: h.hidden.iter().map(|l| Hidden { w: p2(&l.w, dev), b: p1(&l.b, dev), bn: bn(&l.bn, dev) }).collect(),
        wo: p2(&h.wo, dev),
        bo: p1(&h.bo, dev),
    }
}

const COLS: [&str; 13] = ["loss", "cd", "err", "edge", "normal", "smooth", "faces", "pairs", "boundary", "disp", "lr", "step_s", "err2"];

/// Keep only log rows up to `global_step` (rows written after the last checkpoint of a killed
/// run are dropped, so the resumed run's rows follow without duplicates).
fn truncate_csv(path: &Path, global_step: usize) -> Result<()> {
    if !path.exists() {
        return Ok(());
    }
    let text = fs::read_to_string(path)?;
    let mut out = String::new();
    for (i, line) in text.lines().enumerate() {
        let keep = i == 0 || line.split(',').next().and_then(|g| g.parse::<usize>().ok()).is_some_and(|g| g <= global_step);
        if keep {
            out.push_str(line);
            out.push('\n');
        }
    }
    fs::write(path, out)?;
    Ok(())
}

/// A log started by an older trainer whose columns are a prefix of today's: widen its header
/// (its rows simply lack the new trailing fields).
fn widen_header(path: &Path, header: &str) -> Result<()> {
    if !path.exists() {
        return Ok(());
    }
    let text = fs::read_to_string(path)?;
    let first = text.lines().next().unwrap_or("");
    if first != header && header.starts_with(first) && !first.is_empty() {
        let rest = text.split_once('\n').map_or("", |r| r.1);
        let tmp = path.with_extension("csv.partial");
        fs::write(&tmp, format!("{header}\n{rest}"))?;
        fs::rename(&tmp, path)?;
    }
    Ok(())
}

fn append(path: &Path, header: &str, row: &str) -> Result<()> {
    let new = !path.exists();
    let mut f = fs::OpenOptions::new().create(true).append(true).open(path)?;
    if new {
        writeln!(f, "{header}")?;
    }
    writeln!(f, "{row}")?;
    Ok(())
}

/// Options of one training invocation (not part of the run's identity).
#[derive(Debug, Clone, Default)]
pub struct Session {
    /// Stop after this many steps in this invocation (checkpointing first).
    pub max_steps: Option<usize>,
    /// Stop after this many seconds in this invocation (checkpointing first).
    pub max_seconds: Option<f64>,
    /// Print a line per log interval even when a progress bar is shown.
    pub quiet_bar: bool,
    /// Which implementation computes the gradients of the stages that have a fast path (`ae`).
    /// The weights, checkpoints and optimizer state are the same either way.
    pub backend: crate::fast::Backend,
}

/// What a step hands to the optimizer: burn's graph of the loss, or gradients computed by hand.
enum StepGrads {
    Graph(burn::tensor::Tensor<1>),
    Grads(GradientsParams),
}

/// Which stage count a stage kind completes.
fn stage_level(kind: StageKind) -> usize {
    match kind {
        StageKind::Ae => 0,
        StageKind::Pretrain | StageKind::Subnet1 => 1,
        StageKind::Subnet2 => 2,
        StageKind::Subnet3 | StageKind::Finetune => 3,
        StageKind::Estimate => 2,
    }
}

/// Validation: mean Chamfer of the stage-1 mesh and of the final mesh of the stages trained.
pub fn validate(model: &TmNet, val: &Shapes, cfg: &RunConfig, geo: &Geo, stages: usize, dev: &Device) -> Result<(f32, f32, usize)> {
    let total = val.source.len();
    let n = total.min(cfg.val_shapes);
    // Spread over the split (it is ordered by category).
    let sel: Vec<usize> = (0..n).map(|k| k * total / n.max(1)).collect();
    let mut cd1 = 0f64;
    let mut cdf = 0f64;
    let eval = model.valid();
    for chunk in sel.chunks(8) {
        let input = crate::infer::Input::for_shapes(val, chunk, cfg)?;
        let rec = crate::infer::reconstruct(&eval, &input, geo, stages, cfg.tau, cfg.prune_samples, cfg.seed ^ 0x7a1, dev, None);
        for (&i, r) in chunk.iter().zip(&rec) {
            let gt = val.get(i)?;
            cd1 += crate::infer::mesh_chamfer(&r.v1, &geo.f, &gt, 2500, cfg.seed ^ i as u64) as f64;
            let (v, f) = match stages {
                1 => (&r.v1, &geo.f),
                2 => (&r.v2, &r.f1),
                _ => (&r.v3, &r.f2),
            };
            cdf += crate::infer::mesh_chamfer(v, f, &gt, 2500, cfg.seed ^ i as u64) as f64;
        }
    }
    Ok(((cd1 / n.max(1) as f64) as f32, (cdf / n.max(1) as f64) as f32, n))
}

/// Replace the schedule of a run: stages already finished and the current stage must keep their
/// kind (the current stage's new length must not be below its progress); later stages are free.
pub fn set_schedule(dir: &Path, schedule: &str) -> Result<()> {
    let run = RunDir(dir.to_path_buf());
    let mut cfg = run.read_config()?;
    // A stage written without `@lr` keeps the learning rate of the stage it restates (same
    // position, same kind); an appended one gets the run's most common learning rate.
    let mut new = crate::config::parse_schedule(schedule, f64::NAN)?;
    let mut common: Vec<(f64, usize)> = Vec::new();
    for st in &cfg.schedule {
        match common.iter_mut().find(|c| c.0 == st.lr) {
            Some(c) => c.1 += 1,
            None => common.push((st.lr, 1)),
        }
    }
    let base = common.iter().fold(None::<(f64, usize)>, |b, c| if b.is_none_or(|b| c.1 > b.1) { Some(*c) } else { b }).map_or(1e-3, |c| c.0);
    for (i, st) in new.iter_mut().enumerate() {
        if st.lr.is_nan() {
            st.lr = cfg.schedule.get(i).filter(|o| o.kind == st.kind).map_or(base, |o| o.lr);
        }
    }
    let state = match run.latest_ckpt() {
        Some(d) => serde_json::from_str::<State>(&fs::read_to_string(d.join("state.json"))?)?,
        None => State::default(),
    };
    for i in 0..=state.stage.min(cfg.schedule.len().saturating_sub(1)) {
        if new.get(i).map(|s| s.kind) != cfg.schedule.get(i).map(|s| s.kind) {
            bail!("stage {} of the new schedule must stay {:?}", i + 1, cfg.schedule[i].kind);
        }
        if i < state.stage && new[i] != cfg.schedule[i] {
            bail!("stage {} is finished and cannot change", i + 1);
        }
    }
    if let Some(cur) = new.get(state.stage) {
        if cur.steps < state.step {
            bail!("the current stage is already at step {}", state.step);
        }
    }
    if state.done {
        let mut st = state.clone();
        if new.len() > cfg.schedule.len() {
            st.done = false;
            let d = run.ckpt();
            fs::write(d.join("state.json"), serde_json::to_string_pretty(&st)?)?;
        }
    }
    cfg.schedule = new;
    fs::write(run.config(), serde_json::to_string_pretty(&cfg)?)?;
    Ok(())
}

/// Train (or resume) the run in `dir`.
pub fn train(dir: &Path, session: &Session) -> Result<State> {
    let run = RunDir(dir.to_path_buf());
    let cfg = run.read_config()?;
    install_interrupt_handler();
    let dev = Device::flex().autodiff();
    let plain = Device::flex();
    let (mut model, mut state, ck) = load_model(&run, &cfg, &dev)?;
    if state.done {
        eprintln!("run {} already finished ({} steps)", dir.display(), state.global_step);
        return Ok(state);
    }
    truncate_csv(&run.log(), state.global_step)?;
    truncate_csv(&run.val(), state.global_step)?;
    let train_src = open_source(&cfg, "train")?;
    if train_src.is_empty() {
        bail!("the train split is empty");
    }
    let shapes = Shapes::new(train_src.clone());
    let val = Shapes::new(open_source(&cfg, "val")?);
    let geo = Geo::new(cfg.template);
    let views: Arc<Vec<usize>> = Arc::new((0..train_src.len()).map(|i| train_src.views(i)).collect());
    let epoch_steps = train_src.len().div_ceil(cfg.batch).max(1);
    let val_every = if cfg.val_every > 0 { cfg.val_every } else { epoch_steps };
    let t_session = Instant::now();
    let mut session_steps = 0usize;
    let header = format!("global_step,stage,step,elapsed_s,{}", COLS.join(","));
    widen_header(&run.log(), &header)?;
    while state.stage < cfg.schedule.len() {
        let si = state.stage;
        let st = cfg.schedule[si].clone();
        // The losses of this stage (the run's weights with the stage's overrides).
        let scfg = cfg.for_stage(&st)?;
        let points = cfg.input == crate::config::InputKind::Points;
        if points && st.kind == StageKind::Pretrain {
            bail!("SVR pretraining trains the image encoder: it has no place in a points run");
        }
        // A run started from a model file keeps that file's eval-mode statistics until this run
        // has trained the encoder itself (recomputing them would replace the identity batch norms
        // the import folded the file's biases into), and keeps the file's stage-2 estimator.
        let from_file = keeps_file_statistics(&cfg, si);
        let file_est2 = cfg.init.as_ref().is_some_and(|i| i.stages >= 2);
        if st.kind == StageKind::Subnet2 && state.step == 0 && cfg.recalibrate_at_subnet2 > 0 && !points && !from_file {
            // From here on the encoder and the stage-1 heads are frozen and run in eval mode:
            // give them precise batch-norm statistics first (the EMA of subnet 1 lags behind the
            // weights), so stage 2 trains on the latents and V1 that inference will produce.
            model = recalibrate(model, &cfg, cfg.recalibrate_at_subnet2)?;
        }
        model = steps::configure(model, st.kind, points, cfg.frozen_bn);
        if st.kind == StageKind::Subnet2 && state.step == 0 && !file_est2 {
            // The authors alias estimate2 to estimate: start stage 2's estimator from stage 1's.
            model.heads[3] = copy_head(&model.heads[1], &dev);
            model = steps::configure(model, st.kind, points, cfg.frozen_bn);
        }
        let mut optim: ModuleOptimizer = AdamConfig::new().init();
        if state.step > 0 {
            if let Some(d) = &ck {
                if d.join("optim.bpk").exists() {
                    optim = optim.load(d.join("optim.bpk")).map_err(|e| anyhow::anyhow!("{e}"))?;
                }
            }
        }
        let frozen = model.valid();
        let mut cache = FrozenCache::new();
        let mut kern = crate::fast::Kern::default();
        let plan = Plan { seed: data::mix(cfg.seed ^ ((si as u64 + 1) * 0x1000_0001)), n: train_src.len(), views: views.clone(), max_views: cfg.max_views };
        let rx = data::spawn_loader(shapes.clone(), plan, cfg.batch, cfg.arch.input_size, state.step, st.steps, st.kind != StageKind::Ae);
        let pb = ProgressBar::with_draw_target(Some(st.steps as u64), ProgressDrawTarget::stderr_with_hz(2));
        pb.set_style(
            ProgressStyle::with_template("{prefix} {wide_bar} {pos}/{len} [{elapsed_precise} < {eta_precise}] {per_sec} {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        pb.set_prefix(format!("[{}/{}] {}", si + 1, cfg.schedule.len(), st.kind.name()));
        pb.set_position(state.step as u64);
        pb.reset_eta();
        let tty = !pb.is_hidden();
        let mut t_step = Instant::now();
        let mut stopped = false;
        let mut ema_dt: Option<f64> = None;
        while state.step < st.steps {
            let batch = rx.recv().context("loader thread stopped")??;
            debug_assert_eq!(batch.step, state.step);
            let lr = st.lr_at(state.step);
            let fast_ae = st.kind == StageKind::Ae && session.backend == crate::fast::Backend::Fast;
            let (loss, metrics) = if fast_ae {
                let (metrics, grads) = crate::fast::ae::trainer_step(&model, &batch, &scfg, &mut kern);
                (StepGrads::Grads(grads), metrics)
            } else {
                let (loss, metrics) = match st.kind {
                    StageKind::Subnet1 | StageKind::Finetune => steps::subnet1(&model, &batch, &scfg, &geo, &dev, true),
                    StageKind::Pretrain => steps::subnet1(&model, &batch, &scfg, &geo, &dev, false),
                    StageKind::Ae => steps::autoencoder(&model, &batch, &scfg, &dev),
                    StageKind::Subnet2 | StageKind::Subnet3 | StageKind::Estimate => {
                        let need_v2 = st.kind != StageKind::Subnet2;
                        steps::fill_frozen(&mut cache, &frozen, &batch, &geo, &scfg, need_v2, &plain);
                        let fr: Vec<_> = batch.items.iter().map(|k| cache[k].clone()).collect();
                        match st.kind {
                            StageKind::Subnet3 => steps::subnet3(&model, &frozen, &fr, &batch, &scfg, &geo, &dev, &plain),
                            StageKind::Estimate => steps::estimators(&model, &frozen, &fr, &batch, &scfg, &geo, &dev, &plain),
                            _ => steps::subnet2(&model, &frozen, &fr, &batch, &scfg, &geo, &dev, &plain),
                        }
                    }
                };
                (StepGrads::Graph(loss), metrics)
            };
            let lv = metrics[0].1;
            if !lv.is_finite() {
                bail!("loss is {lv} at stage {} step {}", st.kind.name(), state.step);
            }
            let tb = Instant::now();
            // Subnet 3 trains only the refinement head, which acts on boundary vertices: a batch
            // whose pruned meshes have no open boundary carries no gradient. Count the step (the
            // schedule and the data order stay fixed) but leave the weights and Adam alone.
            let no_signal = st.kind == StageKind::Subnet3 && metrics.iter().any(|m| m.0 == "pairs" && m.1 == 0.0);
            if no_signal {
                pb.println(format!("  {} step {}: no boundary vertex in the batch, nothing to train", st.kind.name(), state.step + 1));
            } else {
                let grads = match loss {
                    StepGrads::Graph(loss) => GradientsParams::from_grads(loss.backward(), &model),
                    StepGrads::Grads(grads) => grads,
                };
                model = optim.step(lr, model, grads);
            }
            let tb1 = tb.elapsed().as_secs_f64();
            if std::env::var_os("TMNET_PROFILE").is_some() {
                eprintln!("  backward {tb1:.3}s, optimizer {:.3}s", tb.elapsed().as_secs_f64() - tb1);
            }
            let dt = t_step.elapsed().as_secs_f64();
            t_step = Instant::now();
            state.step += 1;
            state.global_step += 1;
            state.elapsed_s += dt;
            session_steps += 1;
            state.stages_trained = state.stages_trained.max(stage_level(st.kind));
            let mut row = format!("{},{},{},{:.1}", state.global_step, st.kind.name(), state.step, state.elapsed_s);
            for c in COLS {
                let v = match c {
                    "lr" => Some(lr as f32),
                    "step_s" => Some(dt as f32),
                    _ => metrics.iter().find(|m| m.0 == c).map(|m| m.1),
                };
                row.push(',');
                if let Some(v) = v {
                    row.push_str(&format!("{v:.6e}"));
                }
            }
            append(&run.log(), &header, &row)?;
            let msg = metrics.iter().take(4).map(|(k, v)| format!("{k}={v:.4e}")).collect::<Vec<_>>().join(" ");
            let e = ema_dt.map_or(dt, |e| 0.9 * e + 0.1 * dt);
            ema_dt = Some(e);
            let eta_s = e * (st.steps - state.step) as f64;
            pb.set_message(format!("{msg} {dt:.2}s/step"));
            pb.set_position(state.step as u64);
            if !tty && (state.step % cfg.log_every.max(1) == 0 || state.step == 1) {
                println!(
                    "[{}] {} step {}/{} global {} {} {:.2}s/step ({:.2} img/s) elapsed {:.0}s stage eta {:.0}m",
                    si + 1,
                    st.kind.name(),
                    state.step,
                    st.steps,
                    state.global_step,
                    msg,
                    dt,
                    cfg.batch as f64 / e,
                    state.elapsed_s,
                    eta_s / 60.0
                );
            }
            let at_end = state.step == st.steps;
            if st.kind != StageKind::Ae && (state.step % val_every == 0 || at_end) {
                let (c1, cf, nv) = validate(&model, &val, &cfg, &geo, stage_level(st.kind).min(state.stages_trained), &plain)?;
                let line = format!("{},{},{},{:.6e},{:.6e},{}", state.global_step, st.kind.name(), state.step, c1, cf, nv);
                append(&run.val(), "global_step,stage,step,val_cd_stage1,val_cd_final,n", &line)?;
                let text = format!("validation ({nv} shapes): stage-1 CD {c1:.5e}, final CD {cf:.5e}");
                if tty {
                    pb.println(text);
                } else {
                    println!("{text}");
                }
            }
            let interrupted = INTERRUPTED.load(Ordering::SeqCst);
            let limit = session.max_steps.is_some_and(|m| session_steps >= m) || session.max_seconds.is_some_and(|s| t_session.elapsed().as_secs_f64() >= s);
            if at_end {
                break;
            }
            if interrupted || limit || state.step % cfg.ckpt_every.max(1) == 0 {
                save_ckpt(&run, &model, &optim, &state)?;
                if interrupted || limit {
                    stopped = true;
                    break;
                }
            }
        }
        pb.finish_and_clear();
        if stopped {
            let why = if INTERRUPTED.load(Ordering::SeqCst) { "interrupted" } else { "session limit" };
            println!("{why}: checkpoint at stage {} step {} (global {}) in {}", st.kind.name(), state.step, state.global_step, run.ckpt().display());
            return Ok(state);
        }
        state.stage += 1;
        state.step = 0;
        if state.stage == cfg.schedule.len() {
            state.done = true;
        }
        save_ckpt(&run, &model, &optim, &state)?;
        println!("stage {} done (global step {}, {:.0}s)", st.kind.name(), state.global_step, state.elapsed_s);
        if INTERRUPTED.load(Ordering::SeqCst) {
            return Ok(state);
        }
    }
    Ok(state)
}

fn set_momentum_enc(e: &mut crate::model::Encoder, m: f64) {
    e.bn1.momentum = m;
    for l in &mut e.layers {
        for b in l {
            b.bn1.momentum = m;
            b.bn2.momentum = m;
            if let Some(d) = &mut b.down_bn {
                d.momentum = m;
            }
        }
    }
}

fn set_momentum_head(h: &mut Head, m: f64) {
    h.bn1.momentum = m;
    for l in &mut h.hidden {
        l.bn.momentum = m;
    }
}

/// Whether the batch-norm statistics of a run started from a model file (`start --init`) are
/// still the import's identity ones when stage `stages_begun` begins: no earlier stage trained the
/// encoder. Recalibrating them would replace the identity batch norms that carry the file's
/// folded biases by batch statistics and change the frozen network's function (10x worse
/// Chamfer on the shipped model), so neither subnet 2's recalibration nor `export --recalibrate`
/// runs then. False for runs from fresh weights.
pub fn keeps_file_statistics(cfg: &RunConfig, stages_begun: usize) -> bool {
    cfg.init.is_some() && !cfg.schedule[..stages_begun.min(cfg.schedule.len())].iter().any(|s| steps::trainable(s.kind).0)
}

/// Precise batch-norm statistics: recompute every running mean/variance as the plain average
/// over `batches` training batches (instead of the training EMA), the encoder first, then the
/// heads on the latents of the recalibrated eval-mode encoder (and the frozen stage-1 vertices
/// for deform2/estimate2/refine inputs), so inference sees statistics of what it actually feeds
/// each layer. No parameter changes.
pub fn recalibrate(model: TmNet, cfg: &RunConfig, batches: usize) -> Result<TmNet> {
    let dev = Device::flex().autodiff();
    let plain = Device::flex();
    let src = open_source(cfg, "train")?;
    let shapes = Shapes::new(src.clone());
    let views: Arc<Vec<usize>> = Arc::new((0..src.len()).map(|i| src.views(i)).collect());
    let plan = Plan { seed: data::mix(cfg.seed ^ 0xca11b), n: src.len(), views, max_views: cfg.max_views };
    let s = cfg.arch.input_size;
    let geo = Geo::new(cfg.template);
    // Training-mode batch norm (running statistics update) but no parameter requires a gradient:
    // on the autodiff device a forward pass whose leaves require gradients keeps every saved
    // activation alive, about 0.5 GB per batch-16 batch, which ran a 20-batch export out of memory.
    // Nothing is recorded when no leaf requires a gradient. Training flags stay as they are; the
    // caller's `steps::configure` sets gradients per stage again.
    let mut model = model.no_grad();
    // 1. Encoder.
    let rx = data::spawn_loader(shapes.clone(), plan.clone(), cfg.batch, s, 0, batches, true);
    for k in 0..batches {
        let b = rx.recv()??;
        set_momentum_enc(&mut model.encoder, 1.0 / (k as f64 + 1.0));
        let x: burn::tensor::Tensor<4> = crate::loss::t2(b.images, cfg.batch, 3 * s * s, &dev).reshape([cfg.batch, 3, s, s]);
        let _ = crate::loss::to_vec(model.encoder.forward(x).detach());
    }
    set_momentum_enc(&mut model.encoder, 0.1);
    // 2. Heads, fed as at inference.
    let eval_enc = model.encoder.valid();
    let rx = data::spawn_loader(shapes, plan, cfg.batch, s, 0, batches, true);
    let n = geo.n();
    for k in 0..batches {
        let b = rx.recv()??;
        let m = 1.0 / (k as f64 + 1.0);
        for h in &mut model.heads {
            set_momentum_head(h, m);
        }
        let x: burn::tensor::Tensor<4> = crate::loss::t2(b.images, cfg.batch, 3 * s * s, &plain).reshape([cfg.batch, 3, s, s]);
        let z = crate::loss::t2(crate::loss::to_vec(eval_enc.forward(x)), cfg.batch, cfg.arch.latent, &dev);
        let mut rep = Vec::with_capacity(cfg.batch * n * 3);
        for _ in 0..cfg.batch {
            rep.extend(geo.v.iter().flatten());
        }
        let v0: burn::tensor::Tensor<3> = crate::loss::t2(rep, cfg.batch * n, 3, &dev).reshape([cfg.batch, n, 3]);
        // deform1 statistics, then every other head on the eval-mode stage-1 vertices (a stand-in
        // for their inference inputs: surface samples / V1 / boundary vertices lie on that mesh).
        let d1 = &model.heads[0];
        let _ = crate::loss::to_vec(d1.forward(v0.clone(), d1.latent_term(z.clone())).detach());
        let d1e = model.heads[0].valid();
        let v1 = d1e.forward(v0.clone().without_autodiff(), d1e.latent_term(z.clone().without_autodiff())).tanh();
        let v1: burn::tensor::Tensor<3> = crate::loss::t2(crate::loss::to_vec(v1), cfg.batch * n, 3, &dev).reshape([cfg.batch, n, 3]);
        for h in model.heads.iter().skip(1) {
            let _ = crate::loss::to_vec(h.forward(v1.clone(), h.latent_term(z.clone())).detach());
        }
    }
    for h in &mut model.heads {
        set_momentum_head(h, 0.1);
    }
    Ok(model)
}
