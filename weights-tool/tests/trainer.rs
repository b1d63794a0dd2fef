//! Our own trainer's checkpoints: a real 4-step run of `tmnet-lite-train` with a tiny architecture
//! (`fixtures/trainer_run/`, written by `tests/gen_trainer_fixture.sh`), its burnpack
//! `ckpt/model.bpk` read natively and converted with the run's `config.json`, against the trainer's
//! export of the same checkpoint from before the two shared one conversion
//! (`trainer_export_f32.tmw`: f32, no BN recalibration, batch norm folded in f32 by the trainer's
//! own code; `train export` now calls [`convert_trainer`], and
//! `train/tests/export_is_the_weights_tools.rs` checks that it writes what `tmnet-weights convert`
//! writes, byte for byte).
mod common;

use std::path::PathBuf;
use std::process::Command;

use common::fixture;
use tmnet_lite::{Engine, EngineOptions, ImageView, ModelConfig, ReconstructOptions, Weights};
use tmnet_lite_weights::{
    checkpoint_source, convert_trainer, read_checkpoint, verify, verify_trainer, ConvertOptions, ImportErrorKind, Layout, Severity, SourceFormat, StateDict, TrainerRun,
};

fn run_dir() -> PathBuf {
    fixture("trainer_run")
}

fn load() -> (StateDict, TrainerRun) {
    let d = run_dir();
    let bytes = std::fs::read(d.join("ckpt/model.bpk")).expect("fixture trainer_run/ckpt/model.bpk (regenerate with tests/gen_trainer_fixture.sh)");
    let sd = read_checkpoint(&bytes).unwrap();
    let config = std::fs::read_to_string(d.join("config.json")).unwrap();
    let state = std::fs::read_to_string(d.join("ckpt/state.json")).unwrap();
    (sd, TrainerRun::from_json(&config, Some(&state)).unwrap())
}

/// Distance in units in the last place between two finite f32 of the same sign (0 when equal).
fn ulps(a: f32, b: f32) -> u32 {
    if a == b {
        return 0;
    }
    let key = |x: f32| {
        let i = x.to_bits() as i32;
        if i < 0 {
            i32::MIN - i
        } else {
            i
        }
    };
    (key(a) as i64 - key(b) as i64).unsigned_abs().min(u32::MAX as u64) as u32
}

#[test]
fn reads_the_burnpack_checkpoint() {
    let (sd, run) = load();
    assert_eq!(sd.format, SourceFormat::Burnpack);
    assert_eq!(tmnet_lite_weights::detect_layout(&sd), Layout::Trainer);
    // 2 + 4 * 2 blocks * 2 convs * (weight + 4 BN) + 3 projections * 5 + fc 2 + 5 heads.
    assert_eq!(sd.get("encoder.conv1.weight").unwrap().shape, vec![2, 3, 7, 7]);
    assert_eq!(sd.get("heads.4.wo").unwrap().shape, vec![6, 2]);
    assert_eq!(run.enc_widths, [2, 4, 8, 16]);
    assert_eq!((run.input_size, run.latent, run.head_widths.clone(), run.stages_trained), (64, 8, vec![12, 6], Some(3)));
    // Batch norms moved off their initial state in training (so folding is really exercised).
    let var = sd.get("heads.2.bn1.running_var").unwrap().to_f64().unwrap();
    assert!(var.iter().any(|&v| (v - 1.0).abs() > 1e-3), "{var:?}");
    // verify without a config infers the same architecture and finds nothing wrong.
    let problems = verify(&sd);
    assert!(problems.iter().all(|p| p.severity != Severity::Error), "{problems:?}");
    assert_eq!(TrainerRun::infer(&sd).head_widths, run.head_widths);
}

/// The weights tool's conversion against the trainer's former export (its own f32 fold, the
/// fixture's `trainer_export_f32.tmw`): same tensors, names, shapes and order. Tensors without
/// batch norm (`encoder.fc.*` and the last layer of every head: pure transposes) are
/// bit-identical. Batch-norm-folded tensors differ only by rounding: the tool folds in f64 and
/// rounds once, the former trainer code computed `s = gamma / sqrt(var + eps)` and the products in
/// f32 (about 5 roundings). Error analysis bounds folded weights by 5 ulp and folded biases by
/// `4 u (|s b| + |s mean| + |beta|)` (`u = 2^-24`; a per-element ulp bound is meaningless for a
/// bias because of the cancellation). Measured on this fixture: weights within 2 ulp, biases
/// within 2.5 u of that sum.
#[test]
fn conversion_equals_the_trainers_own_export() {
    let (sd, run) = load();
    let (ours, report) = convert_trainer(&sd, &run, &ConvertOptions::default()).unwrap();
    assert!(report.warnings.is_empty(), "{:?}", report.warnings);
    let ours = Weights::from_vec(ours).unwrap();
    let theirs_bytes = std::fs::read(run_dir().join("trainer_export_f32.tmw")).unwrap();
    let theirs = Weights::from_bytes(&theirs_bytes).unwrap();
    let names = |w: &Weights| w.tensors().iter().map(|t| (t.name.clone(), t.shape.clone(), t.dtype)).collect::<Vec<_>>();
    assert_eq!(names(&ours), names(&theirs), "tensor names, shapes, dtypes and order");

    let (mut exact, mut folded, mut worst_w, mut worst_b) = (0, 0, 0u32, 0f64);
    for t in theirs.tensors() {
        let a = ours.f32(&t.name, &t.shape).unwrap();
        let b = theirs.f32(&t.name, &t.shape).unwrap();
        let last = t.name.starts_with("encoder.fc.") || t.name.contains(&format!(".l{}.", run.head_widths.len() + 1));
        if last {
            assert!(a.iter().zip(b.iter()).all(|(x, y)| x.to_bits() == y.to_bits()), "{} must be bit-identical", t.name);
            exact += 1;
            continue;
        }
        folded += 1;
        if t.name.ends_with(".weight") {
            let u = a.iter().zip(b.iter()).map(|(&x, &y)| ulps(x, y)).max().unwrap_or(0);
            worst_w = worst_w.max(u);
            assert!(u <= 5, "{}: {} ulp from the trainer's fold", t.name, u);
        } else {
            // Bias: the terms of the fold, from the checkpoint.
            let terms = fold_terms(&sd, &t.name);
            for (i, (&x, &y)) in a.iter().zip(b.iter()).enumerate() {
                let u = f32::EPSILON as f64 / 2.0;
                let tol = 4.0 * u * terms[i];
                let d = (x as f64 - y as f64).abs();
                worst_b = worst_b.max(d / (u * terms[i]).max(f64::MIN_POSITIVE));
                assert!(d <= tol, "{}[{}]: {} vs trainer {} (terms {})", t.name, i, x, y, terms[i]);
            }
        }
    }
    eprintln!("{exact} tensors bit-identical, {folded} folded: weights within {worst_w} ulp, biases within {worst_b:.2} u of the sum of their terms");
    assert!(exact >= 12 && folded > 40);

    // The configuration is the run's, with the ResNet's real base width.
    let c = ModelConfig::from_metadata(ours.metadata()).unwrap();
    let t = ModelConfig::from_metadata(theirs.metadata()).unwrap();
    assert_eq!((c.input_size, c.latent, c.head_widths.clone(), c.stages, c.tau, c.name.clone()), (t.input_size, t.latent, t.head_widths.clone(), t.stages, t.tau, t.name.clone()));
    assert_eq!(c.encoder_width, 2);

    // The converted file runs in the core engine.
    let e = Engine::new(ours, EngineOptions { isa: None, threads: 1, clock: None, ..Default::default() }).unwrap();
    let px: Vec<u8> = (0..64 * 64).flat_map(|i| [(i % 64 * 4) as u8, (i / 64 * 4) as u8, 128, 255]).collect();
    let r = e.reconstruct(&ImageView::rgba(&px, 64, 64), &ReconstructOptions::default()).unwrap();
    assert!(!r.mesh.faces.is_empty());
    assert!(r.mesh.positions.iter().flatten().all(|x| x.is_finite()));
}

/// `|s b| + |s mean| + |beta|` per output of the batch-norm-folded bias `name`.
fn fold_terms(sd: &StateDict, name: &str) -> Vec<f64> {
    let base = name.strip_suffix(".bias").unwrap();
    let heads = tmnet_lite::config::names::HEADS;
    let (bn, bias) = if let Some(h) = heads.iter().position(|h| base.starts_with(&format!("{h}."))) {
        let l: usize = base.rsplit(".l").next().unwrap().parse().unwrap();
        if l == 1 {
            (format!("heads.{h}.bn1"), Some(format!("heads.{h}.b1")))
        } else {
            (format!("heads.{h}.hidden.{}.bn", l - 2), Some(format!("heads.{h}.hidden.{}.b", l - 2)))
        }
    } else if base == "encoder.conv1" {
        ("encoder.bn1".to_string(), None)
    } else {
        // encoder.layer<L>.<B>.conv<C> | encoder.layer<L>.0.downsample
        let rest = base.strip_prefix("encoder.layer").unwrap();
        let mut it = rest.split('.');
        let l: usize = it.next().unwrap().parse().unwrap();
        let b = it.next().unwrap();
        let c = it.next().unwrap();
        let p = format!("encoder.layers.{}.{b}", l - 1);
        (if c == "downsample" { format!("{p}.down_bn") } else { format!("{p}.bn{}", &c[4..]) }, None)
    };
    let v = |k: String| sd.get(&k).unwrap_or_else(|| panic!("{k}")).to_f64().unwrap();
    let (g, beta, m, var) = (v(format!("{bn}.gamma")), v(format!("{bn}.beta")), v(format!("{bn}.running_mean")), v(format!("{bn}.running_var")));
    let b = bias.map(v);
    (0..g.len())
        .map(|i| {
            let s = (g[i] / (var[i] + 1e-5).sqrt()).abs();
            let sb = b.as_ref().map_or(0.0, |b| (s * b[i]).abs());
            sb + s * m[i].abs() + beta[i].abs()
        })
        .collect()
}

#[test]
fn stages_and_problems_are_checked() {
    let (sd, run) = load();
    // Fewer stages: only the heads they need.
    let (b, r) = convert_trainer(&sd, &run, &ConvertOptions { stages: Some(1), ..Default::default() }).unwrap();
    let w = Weights::from_vec(b).unwrap();
    assert_eq!(r.config.stages, 1);
    assert!(w.get("estimate1.l3.weight").is_some() && w.get("deform2.l1.weight").is_none());
    // More stages than trained: refused, or built with a warning when forced.
    let early = TrainerRun { stages_trained: Some(1), ..run.clone() };
    let e = convert_trainer(&sd, &early, &ConvertOptions::default()).map(|(_, r)| r.config.stages).unwrap();
    assert_eq!(e, 1);
    let err = convert_trainer(&sd, &early, &ConvertOptions { stages: Some(3), ..Default::default() }).unwrap_err();
    assert_eq!(err.kind(), ImportErrorKind::Untrained, "{err}");
    let (_, r) = convert_trainer(&sd, &early, &ConvertOptions { stages: Some(3), force: true, ..Default::default() }).unwrap();
    assert_eq!(r.warnings.len(), 1);
    let ae_only = TrainerRun { stages_trained: Some(0), ..run.clone() };
    assert_eq!(convert_trainer(&sd, &ae_only, &ConvertOptions::default()).unwrap_err().kind(), ImportErrorKind::Untrained);
    // A config that does not match the checkpoint: every problem, by burn name.
    let wrong = TrainerRun { latent: 9, ..run.clone() };
    let err = convert_trainer(&sd, &wrong, &ConvertOptions::default()).unwrap_err();
    assert_eq!(err.kind(), ImportErrorKind::Invalid);
    let keys: Vec<&str> = err.problems().iter().filter(|p| p.severity == Severity::Error).filter_map(|p| p.key.as_deref()).collect();
    assert!(keys.contains(&"encoder.fc_w") && keys.contains(&"heads.0.w1z") && keys.contains(&"heads.4.w1z"), "{keys:?}");
    // Missing and corrupt tensors.
    let mut broken = sd.clone();
    broken.tensors.retain(|(n, _)| n != "heads.1.bn1.gamma");
    let i = broken.tensors.iter().position(|(n, _)| n == "encoder.bn1.running_var").unwrap();
    broken.tensors[i].1.data[..4].copy_from_slice(&(-1f32).to_le_bytes());
    let p = verify_trainer(&broken, &run, None);
    let msgs: Vec<String> = p.iter().filter(|p| p.severity == Severity::Error).map(|p| p.to_string()).collect();
    assert_eq!(msgs.len(), 2, "{msgs:?}");
    assert!(msgs[0].contains("encoder.bn1.running_var") && msgs[0].contains("negative"), "{msgs:?}");
    assert!(msgs[1].contains("heads.1.bn1.gamma") && msgs[1].contains("missing"), "{msgs:?}");
    // ResNet widths the core cannot represent.
    let odd = TrainerRun { enc_widths: [2, 4, 8, 12], ..run.clone() };
    assert_eq!(convert_trainer(&sd, &odd, &ConvertOptions::default()).unwrap_err().kind(), ImportErrorKind::Unsupported);
    // The plain converter explains what it needs.
    let err = tmnet_lite_weights::convert(&sd, &ConvertOptions::default()).unwrap_err();
    assert!(err.message().contains("config.json"), "{err}");
}

#[test]
fn command_line_finds_the_run_configuration() {
    let tmp = std::env::temp_dir().join(format!("tmnet-weights-trainer-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let out = tmp.join("t.tmw");
    let bin = env!("CARGO_BIN_EXE_tmnet-weights");
    // A run directory, or the checkpoint file itself (config.json one level up).
    for input in [run_dir(), run_dir().join("ckpt/model.bpk")] {
        let o = Command::new(bin).arg("convert").arg(&input).arg("-o").arg(&out).args(["--dtype", "f16"]).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(text.contains("tmnet-lite-train layout, 3 stage(s)"), "{text}");
        assert!(text.contains("deform1.l1.weight") && text.contains("max err"), "{text}");
        let w = Weights::from_bytes(&std::fs::read(&out).unwrap()).unwrap().tensors().len();
        assert_eq!(w, Weights::from_bytes(&std::fs::read(run_dir().join("trainer_export_f32.tmw")).unwrap()).unwrap().tensors().len());
    }
    // Without a config: a clear error.
    let lone = tmp.join("model.bpk");
    std::fs::copy(run_dir().join("ckpt/model.bpk"), &lone).unwrap();
    let o = Command::new(bin).arg("convert").arg(&lone).arg("-o").arg(&out).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--config"), "{}", String::from_utf8_lossy(&o.stderr));
    let o = Command::new(bin).arg("convert").arg(&lone).arg("-o").arg(&out).arg("--config").arg(run_dir().join("config.json")).args(["--stages", "2"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = Command::new(bin).arg("verify").arg(run_dir()).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    let _ = std::fs::remove_dir_all(&tmp);
}

/// `compare` on the trainer checkpoint: converted in memory to each storage type, the same
/// reconstruction from a .npy input tensor, one JSON object with every figure.
#[test]
fn compare_command_measures_each_storage_type() {
    let tmp = std::env::temp_dir().join(format!("tmnet-weights-compare-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    // A [3, 64, 64] float32 .npy (version 1.0, header padded to 64 bytes as numpy does).
    let mut header = String::from("{'descr': '<f4', 'fortran_order': False, 'shape': (3, 64, 64), }");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut npy = b"\x93NUMPY\x01\x00".to_vec();
    npy.extend((header.len() as u16).to_le_bytes());
    npy.extend(header.as_bytes());
    for i in 0..3 * 64 * 64 {
        npy.extend((((i * 37) % 101) as f32 / 50.0 - 1.0).to_le_bytes());
    }
    let npy_path = tmp.join("x.npy");
    std::fs::write(&npy_path, npy).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_tmnet-weights"))
        .arg("compare")
        .arg(run_dir())
        // Thresholds no estimate reaches: the tiny random model would otherwise prune every face.
        .args(["--dtypes", "f32,f16,bf16,i8", "--i8-head-l1", "f16", "--points", "3000", "--tau", "100,100", "--json", "--npy"])
        .arg(&npy_path)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let models = j["models"].as_array().unwrap();
    let labels: Vec<&str> = models.iter().map(|m| m["model"].as_str().unwrap()).collect();
    assert_eq!(labels, ["f32", "f16", "bf16", "i8", "i8/l1:f16"]);
    assert_eq!(models[0]["cd_to_reference"].as_f64(), Some(0.0));
    for m in &models[1..] {
        let cd = m["cd_to_reference"].as_f64().unwrap();
        assert!(cd.is_finite() && cd >= 0.0, "{m}");
        assert!(m["conversion_max_abs_err"].as_f64().unwrap() > 0.0, "{m}");
        assert!(m["faces"].as_u64().unwrap() > 0, "{m}");
    }
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn a_points_run_converts_to_a_pointnet_model() {
    // The fixture's heads plus a PointNet under the trainer's burn names (as `TmNet::with_pointnet`
    // stores it: dense `[in, out]` weights, bias, batch norm), seeded values.
    let (mut sd, run) = load();
    let mut state = 0x5eed_u64;
    let mut next = move || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((state >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    };
    let widths = [3usize, 64, 128, 1024, run.latent];
    let names: Vec<String> = (0..3).map(|i| format!("pointnet.layers.{i}")).chain(std::iter::once("pointnet.fc".to_string())).collect();
    let mut layers = Vec::new();
    for (i, p) in names.iter().enumerate() {
        let (cin, cout) = (widths[i], widths[i + 1]);
        let w: Vec<f32> = (0..cin * cout).map(|_| next() * (3.0 / cin as f32).sqrt()).collect();
        let b: Vec<f32> = (0..cout).map(|_| next() * 0.1).collect();
        let g: Vec<f32> = (0..cout).map(|_| 1.0 + 0.2 * next()).collect();
        let be: Vec<f32> = (0..cout).map(|_| 0.1 * next()).collect();
        let m: Vec<f32> = (0..cout).map(|_| 0.1 * next()).collect();
        let v: Vec<f32> = (0..cout).map(|_| 0.75 + 0.25 * next()).collect();
        for (suffix, shape, vals) in [
            ("w", vec![cin, cout], &w),
            ("b", vec![cout], &b),
            ("bn.gamma", vec![cout], &g),
            ("bn.beta", vec![cout], &be),
            ("bn.running_mean", vec![cout], &m),
            ("bn.running_var", vec![cout], &v),
        ] {
            sd.push(format!("{p}.{suffix}"), tmnet_lite_weights::Tensor::from_f32(&shape, vals)).unwrap();
        }
        layers.push((cin, cout, w, b, g, be, m, v));
    }
    let image = convert_trainer(&sd, &run, &ConvertOptions::default()).unwrap();
    assert!(Weights::from_vec(image.0).unwrap().get("pointnet.fc.weight").is_none(), "an image run ignores its PointNet");
    let points = TrainerRun { points: true, ..run.clone() };
    let err = convert_trainer(&sd, &points, &ConvertOptions { target: tmnet_lite_weights::Target::Svr, ..Default::default() }).unwrap_err();
    assert_eq!(err.kind(), ImportErrorKind::InvalidOptions, "{err}");
    let (bytes, report) = convert_trainer(&sd, &points, &ConvertOptions::default()).unwrap();
    assert_eq!(report.config.encoder, tmnet_lite::config::EncoderKind::PointNet);
    // The trainer's metadata for a points run: its name, the run's input size and ResNet width.
    assert_eq!((report.config.name.as_str(), report.config.input_size, report.config.encoder_width), ("tmnet-lite-ae", 64, 2));
    let w = Weights::from_vec(bytes).unwrap();
    assert!(w.get("encoder.conv1.weight").is_none(), "the points run's unused ResNet is not exported");
    assert_eq!(w.get("pointnet.conv3.weight").unwrap().info.shape, vec![1024, 128]);
    // The engine's latent against a scalar PointNet on the raw tensors (f64, BN eps 1e-5).
    let cloud: Vec<[f32; 3]> = (0..300).map(|i| [(i as f32 * 0.37).sin() * 0.5, (i as f32 * 0.11).cos() * 0.4, (i % 23) as f32 / 23.0 - 0.5]).collect();
    // (c_in, c_out, weight, bias, gamma, beta, running mean, running var)
    type Layer = (usize, usize, Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>);
    let dense = |x: &[f64], l: &Layer| -> Vec<f64> {
        let (cin, cout, w, b, g, be, m, v) = l;
        (0..*cout)
            .map(|o| {
                let y = (0..*cin).map(|i| x[i] * w[i * cout + o] as f64).sum::<f64>() + b[o] as f64;
                (y - m[o] as f64) / (v[o] as f64 + 1e-5).sqrt() * g[o] as f64 + be[o] as f64
            })
            .collect()
    };
    let mut feat = vec![f64::NEG_INFINITY; 1024];
    for p in &cloud {
        let x: Vec<f64> = p.iter().map(|&c| c as f64).collect();
        let h: Vec<f64> = dense(&x, &layers[0]).into_iter().map(|v| v.max(0.0)).collect();
        let h: Vec<f64> = dense(&h, &layers[1]).into_iter().map(|v| v.max(0.0)).collect();
        for (f, v) in feat.iter_mut().zip(dense(&h, &layers[2])) {
            *f = f.max(v);
        }
    }
    let z_ref: Vec<f64> = dense(&feat, &layers[3]).into_iter().map(|v| v.max(0.0)).collect();
    let e = Engine::new(w, EngineOptions::default()).unwrap();
    let z = e.encode_points(&cloud).unwrap();
    let scale = z_ref.iter().fold(1e-3f64, |m, v| m.max(v.abs()));
    for (k, (a, b)) in z.iter().zip(&z_ref).enumerate() {
        assert!((*a as f64 - b).abs() <= 1e-4 * scale, "z[{k}] = {a} vs {b}");
    }
    assert!(e.reconstruct_points(&cloud, &ReconstructOptions::default()).is_ok());
}

#[test]
fn a_square_template_run_embeds_its_template() {
    // `"template": "square"` in config.json: the converted model carries the trainer's grid
    // (f32 / u32 even when the weights are f16) and the engine deforms it.
    let (sd, run) = load();
    let config = std::fs::read_to_string(run_dir().join("config.json")).unwrap();
    let mut c: serde_json::Value = serde_json::from_str(&config).unwrap();
    c["template"] = serde_json::Value::from("square");
    let square = TrainerRun::from_json(&c.to_string(), None).unwrap();
    assert!(square.square && !run.square);
    let opts = ConvertOptions { dtype: Some(tmnet_lite::DType::F16), ..Default::default() };
    let (bytes, report) = convert_trainer(&sd, &square, &opts).unwrap();
    assert_eq!(report.config.template, tmnet_lite::config::TemplateKind::Embedded);
    let w = Weights::from_vec(bytes).unwrap();
    // The trainer's name for it.
    assert_eq!(w.metadata().str("name"), Some("tmnet-lite-default-square"));
    let points_square = TrainerRun { points: true, ..square.clone() };
    assert_eq!(points_square.model_config(3).unwrap().name, "tmnet-lite-ae-square");
    assert_eq!(w.get("template.vertices").unwrap().info.dtype, tmnet_lite::DType::F32);
    let e = Engine::new(w, EngineOptions::default()).unwrap();
    let want = tmnet_lite::mesh::template::unit_square(tmnet_lite::mesh::template::ABLATION_SQUARE_SIDE).unwrap();
    assert_eq!(e.template().0, &want.positions[..]);
    assert_eq!(e.template().1, &want.faces[..]);
    c["template"] = serde_json::Value::from("torus");
    let err = TrainerRun::from_json(&c.to_string(), None).unwrap_err();
    assert!(err.to_string().contains("template"), "{err}");
}

/// `tmnet-weights convert RUN_DIR` is [`convert_trainer`] of the run's files with
/// [`checkpoint_source`] as the source and no other option: the call `train export` makes for the
/// same checkpoint (with the same dtype), so the command and the trainer write the same bytes.
#[test]
fn command_line_is_the_library_conversion() {
    let tmp = std::env::temp_dir().join(format!("tmnet-weights-trainer-lib-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let (sd, run) = load();
    let bpk = std::fs::read(run_dir().join("ckpt/model.bpk")).unwrap();
    for (flag, dtype) in [("f32", tmnet_lite::DType::F32), ("f16", tmnet_lite::DType::F16), ("bf16", tmnet_lite::DType::BF16)] {
        let out = tmp.join(format!("{flag}.tmw"));
        let o = Command::new(env!("CARGO_BIN_EXE_tmnet-weights")).arg("convert").arg(run_dir()).arg("-o").arg(&out).args(["--dtype", flag, "-q"]).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let opts = ConvertOptions { dtype: Some(dtype), source: Some(checkpoint_source("model.bpk", &bpk)), ..Default::default() };
        let (lib, _) = convert_trainer(&sd, &run, &opts).unwrap();
        assert!(std::fs::read(&out).unwrap() == lib, "{flag}: the command's file is not the library's");
    }
    let _ = std::fs::remove_dir_all(&tmp);
}

/// The metadata the trainer's export has always written: its model name, its description of the
/// run (steps, hours, stages trained), the checkpoint it came from, the run's sizes.
#[test]
fn metadata_is_the_trainers() {
    let (sd, run) = load();
    let bpk = std::fs::read(run_dir().join("ckpt/model.bpk")).unwrap();
    let opts = ConvertOptions { source: Some(checkpoint_source("model.bpk", &bpk)), ..Default::default() };
    let (bytes, report) = convert_trainer(&sd, &run, &opts).unwrap();
    let w = Weights::from_vec(bytes).unwrap();
    let m = w.metadata();
    assert_eq!(m.str("name"), Some("tmnet-lite-default"));
    // state.json: 4 steps in 1.35 s, 3 stages.
    assert_eq!(m.str("description"), Some("tmnet-lite-train: 4 steps (0.0 h), stages trained 3"));
    let source = m.str("source").unwrap();
    assert!(source.starts_with(&format!("model.bpk (sha256 {}): tmnet-lite-train burnpack checkpoint", &tmnet_lite_weights::sha256_hex(&bpk)[..16])), "{source}");
    assert!(source.ends_with("BN folded in f64 (eps 1e-5)"), "{source}");
    assert_eq!((report.config.input_size, report.config.encoder_width), (64, 2));
    // Without state.json the description says what is unknown.
    let config = std::fs::read_to_string(run_dir().join("config.json")).unwrap();
    let bare = TrainerRun::from_json(&config, None).unwrap();
    assert_eq!((bare.global_step, bare.elapsed_s), (None, None));
    let (bytes, _) = convert_trainer(&sd, &bare, &ConvertOptions { stages: Some(3), ..Default::default() }).unwrap();
    assert!(Weights::from_vec(bytes).unwrap().metadata().str("description").unwrap().contains("no state.json"));
    // A name given replaces the trainer's.
    let (bytes, _) = convert_trainer(&sd, &run, &ConvertOptions { name: Some("mine".into()), ..Default::default() }).unwrap();
    assert_eq!(Weights::from_vec(bytes).unwrap().metadata().str("name"), Some("mine"));
}

/// `--est-stretch` / `--est-fourier L` runs: the estimators' `w1x` has the wider rows, the
/// converted first layer `[h1, point_dim + latent]` keeps them first, and the metadata declares
/// the input.
#[test]
fn an_estimator_input_run_converts_its_wide_estimators() {
    let (sd, run) = load();
    let config = std::fs::read_to_string(run_dir().join("config.json")).unwrap();
    let state = std::fs::read_to_string(run_dir().join("ckpt/state.json")).unwrap();
    let mut c: serde_json::Value = serde_json::from_str(&config).unwrap();
    c["arch"]["est_stretch"] = true.into();
    c["arch"]["est_fourier"] = 2.into();
    let wide = TrainerRun::from_json(&c.to_string(), Some(&state)).unwrap();
    let input = tmnet_lite::config::EstimatorInput { stretch: true, fourier: 2 };
    assert_eq!(wide.estimator_input, input);
    let pd = input.point_dim();
    assert_eq!(pd, 16);
    // The fixture's estimators, widened: the xyz rows, then extra rows of seeded values.
    let mut sd = sd;
    let h1 = run.head_widths[0];
    for h in [1, 3] {
        let name = format!("heads.{h}.w1x");
        let i = sd.tensors.iter().position(|(n, _)| *n == name).unwrap();
        let mut v: Vec<f32> = sd.tensors[i].1.to_f64().unwrap().iter().map(|&x| x as f32).collect();
        v.extend((0..(pd - 3) * h1).map(|k| ((k * 37 % 101) as f32 / 101.0 - 0.5) * 0.1));
        sd.tensors[i].1 = tmnet_lite_weights::Tensor::from_f32(&[pd, h1], &v);
    }
    // The xyz-only description of the run no longer fits the checkpoint.
    let err = convert_trainer(&sd, &run, &ConvertOptions::default()).unwrap_err();
    assert!(err.problems().iter().any(|p| p.key.as_deref() == Some("heads.1.w1x")), "{err}");
    let (bytes, report) = convert_trainer(&sd, &wide, &ConvertOptions::default()).unwrap();
    assert_eq!(report.config.estimator_input, input);
    let w = Weights::from_vec(bytes).unwrap();
    assert_eq!(w.metadata().str("estimator_input"), Some("xyz+stretch+fourier2"));
    assert_eq!(w.get("estimate1.l1.weight").unwrap().info.shape, vec![h1, pd + run.latent]);
    assert_eq!(w.get("deform1.l1.weight").unwrap().info.shape, vec![h1, 3 + run.latent]);
    assert!(Engine::new(w, EngineOptions::default()).is_ok());
    // verify without a config infers the input from the width.
    assert_eq!(TrainerRun::infer(&sd).estimator_input, input);
    assert!(verify(&sd).iter().all(|p| p.severity != Severity::Error));
    // Values the trainer cannot have written are refused.
    c["arch"]["est_fourier"] = 13.into();
    assert!(TrainerRun::from_json(&c.to_string(), None).unwrap_err().to_string().contains("est_fourier"));
    c["arch"]["est_fourier"] = 0.into();
    c["arch"]["est_stretch"] = "yes".into();
    assert!(TrainerRun::from_json(&c.to_string(), None).unwrap_err().to_string().contains("est_stretch"));
}
