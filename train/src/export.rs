//! Export to the core's compact weights format through the weights tool's one conversion of
//! trainer checkpoints ([`tmnet_lite_weights::convert_trainer`], what `tmnet-weights convert
//! RUN_DIR` runs): burnpack bytes of the network (a checkpoint's `model.bpk`, or the in-memory
//! model serialised the way `save_ckpt` writes it) are read with the tool's burnpack reader, the
//! run is described by its configuration as the tool reads it from `config.json`
//! ([`TrainerRun::from_json`]), and the tool converts (batch norm folded in f64, eps 1e-5, into the
//! canonical names of `tmnet_lite::config::names`). So one checkpoint gives one file, whichever
//! entry point wrote it; the name map and the fold live only in `weights-tool/src/trainer.rs`.

use anyhow::{anyhow, Result};
use burn::module::Module;
use tmnet_lite::format::DType;
use tmnet_lite::ModelConfig;
use tmnet_lite_weights::{checkpoint_source, convert_trainer, read_checkpoint, ConvertOptions, ConvertReport, TrainerRun};

use crate::config::{InputKind, TemplateChoice};
use crate::model::{Arch, TmNet};
use crate::train::State;

/// What kind of model an export declares: its encoder input and its template.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ExportKind {
    /// Images (ResNet) or point clouds (PointNet).
    pub input: InputKind,
    /// The built-in sphere, or a template embedded in the file.
    pub template: TemplateChoice,
}

impl From<InputKind> for ExportKind {
    fn from(input: InputKind) -> Self {
        ExportKind { input, template: TemplateChoice::Sphere }
    }
}

/// Where exported weights come from: the file's `description` and `source` metadata.
#[derive(Debug, Clone, Copy, Default)]
pub struct Provenance<'a> {
    /// The checkpoint's progress (its `state.json`: steps, hours and stages trained, which the
    /// description states). `None`: unknown, as for a checkpoint without `state.json`.
    pub state: Option<&'a State>,
    /// Batch-norm statistics were recomputed over this many training batches before the export
    /// (0: none). The source names it, since the burnpack hash is then that of the recalibrated
    /// model, not of any file in the run.
    pub recalibrated: usize,
}

/// The run as the weights tool sees it: the `config.json` keys [`TrainerRun::from_json`] reads
/// (`arch`, `tau`, `input`, `template`), serialised exactly as the run's `config.json` holds them,
/// and the checkpoint's `state.json`.
pub fn trainer_run(arch: &Arch, tau: [f32; 2], kind: impl Into<ExportKind>, state: Option<&State>) -> Result<TrainerRun> {
    let ExportKind { input, template } = kind.into();
    let config = serde_json::json!({ "arch": arch, "tau": tau, "input": input, "template": template });
    let state = state.map(serde_json::to_string).transpose()?;
    let mut run = TrainerRun::from_json(&config.to_string(), state.as_deref()).map_err(|e| anyhow!("{e}"))?;
    // Exact, whatever a decimal round trip of the f32 thresholds gives.
    run.tau = tau;
    Ok(run)
}

/// The model configuration an export of the network declares with `stages` stages (validated):
/// the weights tool's [`TrainerRun::model_config`].
pub fn model_config(arch: &Arch, stages: usize, tau: [f32; 2], kind: impl Into<ExportKind>) -> Result<ModelConfig> {
    trainer_run(arch, tau, kind, None)?.model_config(stages.clamp(1, 3)).map_err(|e| anyhow!("{e}"))
}

/// `model`'s parameters as burnpack bytes, what `save_ckpt` writes to `ckpt/model.bpk` for it:
/// the same paths, shapes and data. (Not always the same bytes as the checkpoint a model was
/// loaded from: burn keeps the loading network's own ids for its batch-norm running statistics.)
pub fn burnpack(model: &TmNet) -> Result<Vec<u8>> {
    let bytes = model.clone().into_record().into_bytes().map_err(|e| anyhow!("serialising the model: {e}"))?;
    Ok(bytes.to_vec())
}

/// Serialize `model` (eval-mode statistics) to compact-format bytes: [`export_burnpack`] of its
/// [`burnpack`] bytes.
pub fn export(model: &TmNet, arch: &Arch, stages: usize, tau: [f32; 2], dtype: DType, from: &Provenance<'_>, kind: impl Into<ExportKind>) -> Result<(Vec<u8>, ConvertReport)> {
    export_burnpack(&burnpack(model)?, arch, stages, tau, dtype, from, kind)
}

/// Convert burnpack bytes of the trainer's network (`bpk`: a checkpoint's `model.bpk`, or
/// [`burnpack`] of a model) to compact-format bytes: an image model (ResNet encoder), or with
/// `input` points a TMNet-AE model (PointNet encoder, `pointnet.*`), with the heads of `stages`
/// stages, thresholds `tau` and float tensors stored as `dtype`. Also returns the conversion's
/// report (its warnings: stages built beyond `state.stages_trained`).
///
/// For a checkpoint's own `model.bpk` the bytes are those `tmnet-weights convert RUN_DIR --dtype
/// DTYPE [--stages N]` writes (same `config.json` and `state.json`; `train/tests` checks it).
pub fn export_burnpack(bpk: &[u8], arch: &Arch, stages: usize, tau: [f32; 2], dtype: DType, from: &Provenance<'_>, kind: impl Into<ExportKind>) -> Result<(Vec<u8>, ConvertReport)> {
    let run = trainer_run(arch, tau, kind, from.state)?;
    let sd = read_checkpoint(bpk).map_err(|e| anyhow!("reading the model's burnpack: {e}"))?;
    let label = match from.recalibrated {
        0 => "model.bpk".to_string(),
        n => format!("model.bpk with batch norm recalibrated over {n} batches"),
    };
    let opts = ConvertOptions {
        dtype: Some(dtype),
        stages: Some(stages),
        // The tool's default eps is the trainer's: every batch norm of its network has 1e-5
        // (`model::bn`).
        source: Some(checkpoint_source(&label, bpk)),
        // The trainer exports the stages asked for even when untrained (e.g. after the autoencoder
        // pretraining alone); the report's warnings say so.
        force: true,
        ..Default::default()
    };
    convert_trainer(&sd, &run, &opts).map_err(|e| anyhow!("{e}"))
}
