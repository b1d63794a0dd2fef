//! The hand-written `ae` step (`fast::ae`) against burn's autodiff: loss, every parameter
//! gradient and the running statistics on the same weights and batch, in both batch-norm modes;
//! and a short training run of each backend through the trainer, whose loss curves must agree
//! and whose checkpoints resume and export.

use std::path::Path;

use burn::tensor::Device;
use tmnet_lite_train::config::{self, InputKind, RunConfig, StageKind, TemplateChoice, Weights};
use tmnet_lite_train::data::{Batch, Shapes};
use tmnet_lite_train::fast::ae::{self, AeNet};
use tmnet_lite_train::fast::{Backend, Kern};
use tmnet_lite_train::model::{Arch, TmNet};
use tmnet_lite_train::steps;
use tmnet_lite_train::train::{self, Session};
use tmnet_lite_train::{ExportArgs, ExportDType, TrainArgs, TrainCommand};

fn config(frozen_bn: bool) -> RunConfig {
    RunConfig {
        arch: Arch { input_size: 32, latent: 40, head_widths: vec![48, 24, 12], enc_widths: [8, 8, 8, 8], est_stretch: false, est_fourier: 0 },
        schedule: config::parse_schedule("ae:20@1e-3", 1e-3).unwrap(),
        weights: Weights::default(),
        batch: 3,
        gt_points: 157,
        samples: 100,
        prune_samples: 100,
        tau: [0.1, 0.05],
        seed: 11,
        data: "synthetic:16".into(),
        categories: vec![],
        max_views: 0,
        ckpt_every: 7,
        val_every: 0,
        val_shapes: 2,
        log_every: 5,
        recalibrate_at_subnet2: 0,
        input: InputKind::Image,
        input_points: 2500,
        template: TemplateChoice::Sphere,
        init: None,
        frozen_bn,
    }
}

fn batch(cfg: &RunConfig, step: usize, items: &[usize]) -> Batch {
    let shapes = Shapes::new(train::open_source(cfg, "train").unwrap());
    Batch { step, items: items.iter().map(|&i| (i, 0)).collect(), images: Vec::new(), shapes: items.iter().map(|&i| shapes.get(i).unwrap()).collect() }
}

fn max_abs(v: &[f32]) -> f32 {
    v.iter().fold(0f32, |a, x| a.max(x.abs()))
}

/// Loss, gradients (max |fast - burn| / max |burn| per tensor below 1e-4) and running
/// statistics of one step. In training mode the biases in front of a batch norm have an exactly
/// zero gradient (the batch mean removes them): there both must be zero up to rounding.
fn compare(frozen_bn: bool) {
    let cfg = config(frozen_bn);
    let dev = Device::flex().autodiff();
    let model = TmNet::with_pointnet(&cfg.arch, 5, true, &dev);
    // Move the running statistics off their initial values first (frozen mode normalises with them).
    let model = steps::configure(model, StageKind::Ae, false, false);
    let _ = steps::autoencoder(&model, &batch(&cfg, 1, &[8, 9, 10, 11, 12, 13, 14, 15]), &cfg, &dev);
    let model = steps::configure(model, StageKind::Ae, false, frozen_bn);
    // Eight items: the global layer's training-mode batch norm normalises over the batch, and
    // over three items its statistics amplify rounding (relative differences of 1e-4 to burn).
    let b = batch(&cfg, 0, &[0, 1, 2, 3, 4, 5, 6, 7]);

    let mut net = AeNet::from_model(&model);
    assert!(net.batch_norms().iter().all(|bn| bn.train == !frozen_bn), "the batch norms' modes follow the stage configuration");
    let mut k = Kern::new(2);
    let (inputs, template) = steps::ae_inputs(&b, &cfg);
    let (loss_fast, g_fast) = ae::step(&mut net, &mut k, &inputs, &template, |out| steps::ae_targets(out, &b, &cfg));
    let (loss_burn, metrics) = steps::autoencoder(&model, &b, &cfg, &dev);
    assert!((loss_fast - metrics[0].1).abs() <= 1e-5 * metrics[0].1.abs(), "loss {loss_fast} vs burn {}", metrics[0].1);
    let g_burn = AeNet::burn_gradients(&model, loss_burn);

    let names = net.param_names();
    let global = g_burn.params().iter().map(|g| max_abs(g)).fold(0f32, f32::max);
    assert!(global > 0.0);
    let mut worst = (0f32, String::new());
    for ((name, gf), gb) in names.iter().zip(g_fast.params()).zip(g_burn.params()) {
        assert_eq!(gf.len(), gb.len(), "{name}");
        let diff = gf.iter().zip(gb).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
        // Zero in training mode: a bias in front of a batch norm, and the last per-point layer's
        // beta (its gradient is the sum over the batch of the pooled features' gradient, which the
        // global layer's training-mode batch norm makes zero).
        let structural_zero = !frozen_bn && (name.ends_with(".b") || name.ends_with("b1") || name == "pointnet.layers.2.bn.beta");
        if structural_zero {
            assert!(max_abs(gf) <= 1e-5 * global && max_abs(gb) <= 1e-5 * global, "{name}: {} / {} should be zero (scale {global})", max_abs(gf), max_abs(gb));
            continue;
        }
        let scale = max_abs(gb);
        assert!(scale > 0.0, "{name}: burn gives no gradient");
        let rel = diff / scale;
        eprintln!("  {name}: {rel:.2e}");
        if rel > worst.0 {
            worst = (rel, name.clone());
        }
    }
    assert!(worst.0 <= 1e-4, "{}: max |fast - burn| / max |burn| = {:.2e} (frozen_bn {frozen_bn})", worst.1, worst.0);
    eprintln!("frozen_bn {frozen_bn}: loss {loss_fast} vs {}; worst gradient {:.2e} ({})", metrics[0].1, worst.0, worst.1);
    // Running statistics after the step: burn updated its own in the forward pass.
    let after = AeNet::from_model(&model);
    for (f, b) in net.batch_norms().iter().zip(after.batch_norms()) {
        for (x, y) in f.running_mean.iter().chain(&f.running_var).zip(b.running_mean.iter().chain(&b.running_var)) {
            assert!((x - y).abs() <= 1e-5 * (1.0 + y.abs()), "running statistic {x} vs {y}");
        }
    }
}

#[test]
fn fast_ae_step_matches_burn_in_training_mode() {
    compare(false);
}

#[test]
fn fast_ae_step_matches_burn_with_frozen_batch_norm() {
    compare(true);
}

fn losses(dir: &Path) -> Vec<f32> {
    let text = std::fs::read_to_string(dir.join("log.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header.iter().position(|&h| h == "loss").unwrap();
    lines.map(|l| l.split(',').nth(col).unwrap().parse().unwrap()).collect()
}

fn start(dir: &Path, cfg: &RunConfig) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("config.json"), serde_json::to_string_pretty(cfg).unwrap()).unwrap();
}

/// 20 `ae` steps on `synthetic:16` (batch 8) with each backend through the trainer, and a fast
/// run stopped after 9 steps and resumed; returns the three loss curves and the fast run's
/// directory.
fn curves(frozen_bn: bool, tmp: &Path) -> (Vec<f32>, Vec<f32>, Vec<f32>, std::path::PathBuf) {
    let mut cfg = config(frozen_bn);
    cfg.batch = 8;
    cfg.input = InputKind::Points;
    cfg.input_points = cfg.gt_points;
    let run = |name: &str, backend: Backend, stop: Option<usize>| {
        let dir = tmp.join(name);
        start(&dir, &cfg);
        if let Some(s) = stop {
            train::train(&dir, &Session { max_steps: Some(s), max_seconds: None, quiet_bar: true, backend }).unwrap();
        }
        let st = train::train(&dir, &Session { max_steps: None, max_seconds: None, quiet_bar: true, backend }).unwrap();
        assert!(st.done);
        dir
    };
    let burn = run("burn", Backend::Burn, None);
    let fast = run("fast", Backend::Fast, None);
    let fast_resumed = run("fast-resumed", Backend::Fast, Some(9));
    let (lb, lf, lr) = (losses(&burn), losses(&fast), losses(&fast_resumed));
    eprintln!("frozen_bn {frozen_bn}\nburn {lb:?}\nfast {lf:?}");
    assert_eq!((lb.len(), lf.len(), lr.len()), (20, 20, 20));
    assert_eq!(lf, lr, "a resumed fast run repeats the uninterrupted one");
    (lb, lf, lr, fast)
}

/// With frozen batch norm (gradients equal to 1e-6) the two backends' loss curves agree step by
/// step within 1e-3 relative over 20 Adam steps; the fast run resumes exactly and exports a
/// model file that loads.
#[test]
fn fast_backend_follows_burns_loss_curve_resumes_and_exports() {
    let tmp = std::env::temp_dir().join(format!("tmnet-fast-ae-frozen-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let (lb, lf, _, fast) = curves(true, &tmp);
    for (i, (b, f)) in lb.iter().zip(&lf).enumerate() {
        assert!((b - f).abs() <= 1e-3 * b.abs(), "step {}: burn {b} vs fast {f}", i + 1);
    }
    assert!(lf[19] < lf[0], "the loss decreases: {lf:?}");
    // The fast run's checkpoint exports (`train export`) to a model file that loads.
    let out = tmp.join("fast.tmw");
    let args = ExportArgs { run_dir: fast.clone(), out: out.clone(), dtype: ExportDType::F32, stages: Some(1), recalibrate: 0, tau: None, threads: 1 };
    tmnet_lite_train::run(TrainArgs { command: TrainCommand::Export(args) }).unwrap();
    let bytes = std::fs::read(&out).unwrap();
    tmnet_lite_train::import::parse(&bytes).expect("the exported file loads");
    let _ = std::fs::remove_dir_all(&tmp);
}

/// With training-mode batch norm the gradients agree to about 3e-5 (the batch statistics over 8
/// latents amplify rounding), and Adam's first, sign-like steps turn that into diverging
/// trajectories after two steps: the first two losses agree within 1e-3, the last ten steps' mean
/// within 10 %.
#[test]
fn fast_backend_tracks_burns_loss_curve_in_training_mode() {
    let tmp = std::env::temp_dir().join(format!("tmnet-fast-ae-train-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let (lb, lf, _, _) = curves(false, &tmp);
    for i in 0..2 {
        assert!((lb[i] - lf[i]).abs() <= 1e-3 * lb[i].abs(), "step {}: burn {} vs fast {}", i + 1, lb[i], lf[i]);
    }
    let tail = |v: &[f32]| v[10..].iter().sum::<f32>() / 10.0;
    let (tb, tf) = (tail(&lb), tail(&lf));
    assert!((tb - tf).abs() <= 0.1 * tb, "mean loss of steps 11-20: burn {tb} vs fast {tf}");
    assert!(tf < lf[0], "the loss decreases: {lf:?}");
    let _ = std::fs::remove_dir_all(&tmp);
}
