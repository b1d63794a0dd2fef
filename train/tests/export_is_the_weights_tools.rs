//! One conversion of a trainer checkpoint: `tmnet-lite train export` and `tmnet-weights convert`
//! of the same run write byte-identical `.tmw` files (same dtype and stages, no batch-norm
//! recalibration), so the two entry points cannot drift apart again. The weights tool's side is
//! what its `convert` command does for a run directory: `ckpt/model.bpk` read with
//! `read_checkpoint`, the run described by `config.json` and `ckpt/state.json`, the source named by
//! `checkpoint_source` (weights-tool/tests/trainer.rs checks that the command is exactly this
//! call).

use std::path::{Path, PathBuf};

use tmnet_lite::DType;
use tmnet_lite_train::config::{self, InputKind, RunConfig, TemplateChoice, Weights};
use tmnet_lite_train::model::Arch;
use tmnet_lite_train::{ExportArgs, ExportDType, TrainArgs, TrainCommand};
use tmnet_lite_weights::{checkpoint_source, convert_trainer, read_checkpoint, ConvertOptions, TrainerRun};

/// A few steps of every subnet with a tiny network (ResNet widths 2-16, as the weights tool's
/// trainer fixture), so every batch norm has moved off its initial statistics.
fn tiny_run(dir: &Path, input: InputKind, template: TemplateChoice, est_stretch: bool) {
    let cfg = RunConfig {
        arch: Arch { input_size: 64, latent: 8, head_widths: vec![12, 6], enc_widths: [2, 4, 8, 16], est_stretch, est_fourier: 0 },
        schedule: config::parse_schedule("subnet1:2@2e-3,subnet2:1,subnet3:1", 1e-3).unwrap(),
        weights: Weights::default(),
        batch: 2,
        gt_points: 200,
        samples: 200,
        prune_samples: 400,
        tau: [0.1, 0.05],
        seed: 6185,
        data: "synthetic:4".into(),
        categories: vec![],
        max_views: 0,
        ckpt_every: 100,
        val_every: 100,
        val_shapes: 1,
        log_every: 1,
        recalibrate_at_subnet2: 0,
        input,
        input_points: 200,
        template,
        init: None,
        frozen_bn: false,
    };
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("config.json"), serde_json::to_string_pretty(&cfg).unwrap()).unwrap();
    let st = tmnet_lite_train::train::train(dir, &tmnet_lite_train::train::Session { max_steps: None, max_seconds: None, quiet_bar: true, backend: Default::default() }).unwrap();
    assert!(st.done && st.stages_trained == 3, "{st:?}");
}

/// `train export --run-dir DIR --out OUT --dtype D [--stages N] --recalibrate 0`.
fn trainer_export(dir: &Path, out: &Path, dtype: ExportDType, stages: Option<usize>) -> Vec<u8> {
    let args = ExportArgs { run_dir: dir.to_path_buf(), out: out.to_path_buf(), dtype, stages, recalibrate: 0, tau: None, threads: 1 };
    tmnet_lite_train::run(TrainArgs { command: TrainCommand::Export(args) }).unwrap();
    std::fs::read(out).unwrap()
}

/// `tmnet-weights convert DIR -o OUT --dtype D [--stages N]`.
fn weights_tool_convert(dir: &Path, dtype: DType, stages: Option<usize>) -> Vec<u8> {
    let bpk = std::fs::read(dir.join("ckpt/model.bpk")).unwrap();
    let sd = read_checkpoint(&bpk).unwrap();
    let config = std::fs::read_to_string(dir.join("config.json")).unwrap();
    let state = std::fs::read_to_string(dir.join("ckpt/state.json")).unwrap();
    let run = TrainerRun::from_json(&config, Some(&state)).unwrap();
    let opts = ConvertOptions { dtype: Some(dtype), stages, source: Some(checkpoint_source("model.bpk", &bpk)), ..Default::default() };
    convert_trainer(&sd, &run, &opts).unwrap().0
}

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tmnet-export-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn check_identical(dir: &Path, cases: &[(ExportDType, DType, Option<usize>)]) {
    for (i, &(ours, theirs, stages)) in cases.iter().enumerate() {
        let a = trainer_export(dir, &dir.join(format!("export{i}.tmw")), ours, stages);
        let b = weights_tool_convert(dir, theirs, stages);
        assert!(a == b, "{theirs:?} stages {stages:?}: train export and tmnet-weights convert differ ({} vs {} bytes)", a.len(), b.len());
        let w = tmnet_lite::Weights::from_bytes(&a).unwrap();
        let c = tmnet_lite::ModelConfig::from_metadata(w.metadata()).unwrap();
        assert_eq!(c.stages, stages.unwrap_or(3));
        assert!(w.metadata().str("description").unwrap().starts_with("tmnet-lite-train: 4 steps ("), "{:?}", w.metadata().str("description"));
    }
}

#[test]
fn an_image_run_exports_what_the_weights_tool_converts() {
    let d = tempdir("image");
    tiny_run(&d, InputKind::Image, TemplateChoice::Sphere, true);
    check_identical(&d, &[(ExportDType::F32, DType::F32, None), (ExportDType::F16, DType::F16, Some(2)), (ExportDType::Bf16, DType::BF16, Some(1))]);
    // The file is the run's: an image model whose estimators see the face stretch.
    let bytes = std::fs::read(d.join("export0.tmw")).unwrap();
    let w = tmnet_lite::Weights::from_bytes(&bytes).unwrap();
    let m = w.metadata();
    assert_eq!((m.str("name"), m.str("arch"), m.str("estimator_input")), (Some("tmnet-lite-default"), Some("tmnet-svr"), Some("xyz+stretch")));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_square_template_points_run_exports_what_the_weights_tool_converts() {
    let d = tempdir("points-square");
    tiny_run(&d, InputKind::Points, TemplateChoice::Square, false);
    check_identical(&d, &[(ExportDType::F32, DType::F32, None), (ExportDType::F16, DType::F16, None)]);
    let bytes = std::fs::read(d.join("export0.tmw")).unwrap();
    let w = tmnet_lite::Weights::from_bytes(&bytes).unwrap();
    assert_eq!((w.metadata().str("name"), w.metadata().str("arch")), (Some("tmnet-lite-ae-square"), Some("tmnet-ae")));
    assert!(w.get("template.vertices").is_some() && w.get("pointnet.fc.weight").is_some() && w.get("encoder.conv1.weight").is_none());
    let _ = std::fs::remove_dir_all(&d);
}
