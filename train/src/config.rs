//! Run configuration: architecture, staged schedule, loss weights. Stored as `config.json` in the
//! run directory when a run starts; resuming reads it back so a resumed run follows the same
//! schedule.

use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};

use crate::model::Arch;

/// What a stage trains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StageKind {
    /// Point-cloud autoencoder pretraining (PointNet -> latent -> deform1 on random sphere points).
    Ae,
    /// SVR pretraining: encoder (+ deform1 unless frozen) on the vertex Chamfer only.
    Pretrain,
    /// Subnet 1: encoder + deform1 + estimate1 (vertex Chamfer, error MSE, edge, smooth, normal).
    Subnet1,
    /// Subnet 2: deform2 + estimate2 on the stage-1-pruned mesh (frozen encoder, cached latents).
    Subnet2,
    /// Subnet 3: boundary refinement (frozen rest, cached latents).
    Subnet3,
    /// End-to-end fine-tune of everything with the subnet-1 and subnet-2 losses.
    Finetune,
    /// Both error estimators alone (frozen encoder and deformations, cached latents): estimate1
    /// on samples of the stage-1 mesh, estimate2 on the stage-2 mesh of the stage-1-pruned faces.
    /// Cheap steps for what topology modification needs most (`train eval --oracle` bounds it).
    Estimate,
}

impl StageKind {
    /// Parse a stage name.
    pub fn parse(s: &str) -> Result<Self> {
        Ok(match s {
            "ae" => StageKind::Ae,
            "pretrain" => StageKind::Pretrain,
            "subnet1" | "s1" => StageKind::Subnet1,
            "subnet2" | "s2" => StageKind::Subnet2,
            "subnet3" | "s3" => StageKind::Subnet3,
            "finetune" | "ft" => StageKind::Finetune,
            "estimate" | "est" => StageKind::Estimate,
            o => bail!("unknown stage '{o}' (ae, pretrain, subnet1, subnet2, subnet3, finetune, estimate)"),
        })
    }
    /// Name.
    pub fn name(self) -> &'static str {
        match self {
            StageKind::Ae => "ae",
            StageKind::Pretrain => "pretrain",
            StageKind::Subnet1 => "subnet1",
            StageKind::Subnet2 => "subnet2",
            StageKind::Subnet3 => "subnet3",
            StageKind::Finetune => "finetune",
            StageKind::Estimate => "estimate",
        }
    }
    /// Whether the encoder is frozen (latents can be cached).
    pub fn frozen_encoder(self) -> bool {
        matches!(self, StageKind::Subnet2 | StageKind::Subnet3 | StageKind::Estimate)
    }
}

/// What the network reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InputKind {
    /// Rendered views through the ResNet-18 (single-view reconstruction).
    #[default]
    Image,
    /// Point clouds sampled from the ground truth through the PointNet (the paper's shape
    /// autoencoding, TMNet-AE): every subnet's latent comes from the PointNet instead.
    Points,
}

impl InputKind {
    /// Parse `image` / `points`.
    pub fn parse(s: &str) -> Result<Self> {
        Ok(match s {
            "image" | "images" | "svr" => InputKind::Image,
            "points" | "point" | "ae" => InputKind::Points,
            o => bail!("unknown input '{o}' (image, points)"),
        })
    }
}

/// One stage of the schedule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stage {
    /// What it trains.
    pub kind: StageKind,
    /// Optimizer steps.
    pub steps: usize,
    /// Initial learning rate (Adam).
    pub lr: f64,
    /// Learning-rate drops: (fraction of the stage, multiplier).
    pub lr_drops: Vec<(f64, f64)>,
    /// Loss weights this stage trains with instead of the run's (`name`, value), e.g.
    /// `subnet3:300+s3_boundary=0.05`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub weights: Vec<(String, f64)>,
}

impl Stage {
    /// Learning rate at `step`.
    pub fn lr_at(&self, step: usize) -> f64 {
        let f = step as f64 / self.steps.max(1) as f64;
        let mut lr = self.lr;
        for &(at, m) in &self.lr_drops {
            if f >= at {
                lr = self.lr * m;
            }
        }
        lr
    }
}

/// Parse `kind:steps[@lr][+weight=value...],...` (e.g.
/// `subnet1:6000@1e-3,subnet2:2000,subnet3:1000+s3_boundary=0.05`).
pub fn parse_schedule(s: &str, default_lr: f64) -> Result<Vec<Stage>> {
    let mut out = Vec::new();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (kind, rest) = part.split_once(':').ok_or_else(|| anyhow::anyhow!("stage '{part}' must be kind:steps[@lr][+weight=value]"))?;
        let mut fields = rest.split('+');
        let head = fields.next().unwrap_or("");
        let (steps, lr) = match head.split_once('@') {
            Some((a, b)) => (a, b.parse::<f64>()?),
            None => (head, default_lr),
        };
        let mut weights = Vec::new();
        for f in fields {
            let (k, v) = f.split_once('=').ok_or_else(|| anyhow::anyhow!("'{f}' in stage '{part}' must be weight=value"))?;
            let v: f64 = v.parse().map_err(|_| anyhow::anyhow!("weight '{k}' in stage '{part}': '{v}' is not a number"))?;
            // Checked here so a typo fails at `start` / `resume`, not when the stage begins.
            Weights::default().set(k, v)?;
            weights.push((k.to_string(), v));
        }
        let kind = StageKind::parse(kind)?;
        out.push(Stage { kind, steps: steps.parse()?, lr, lr_drops: vec![(0.7, 0.1), (0.93, 0.01)], weights });
    }
    if out.is_empty() {
        bail!("the schedule has no stage");
    }
    Ok(out)
}

/// Loss weights (authors' defaults, `train_subnet{1,2,3}.py`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Weights {
    /// Subnet 1: error-estimation MSE.
    pub s1_err: f64,
    /// Subnet 1: mean squared edge length.
    pub s1_edge: f64,
    /// Subnet 1: smoothness (sum over edges, per image).
    pub s1_smooth: f64,
    /// Subnet 1: normal consistency.
    pub s1_normal: f64,
    /// Subnet 2: error-estimation MSE.
    pub s2_err: f64,
    /// Subnet 2: normal.
    pub s2_normal: f64,
    /// Subnet 2: edge.
    pub s2_edge: f64,
    /// Subnet 2: smoothness.
    pub s2_smooth: f64,
    /// Subnet 3: boundary straightness.
    pub s3_boundary: f64,
    /// Subnet 3: displacement (L1).
    pub s3_disp: f64,
    /// `estimate` stage: class balance of the error MSE around each stage's threshold
    /// ([`crate::loss::balanced_mse`]; 0 = the authors' plain MSE).
    #[serde(default)]
    pub est_balance: f64,
    /// `estimate` stage: weight of a decision term added to the error loss
    /// ([`crate::loss::threshold_hinge`]: squared distance of each estimate to the far side of a
    /// 10 % margin around the prune threshold when it lies on the wrong side; 0 = off).
    #[serde(default)]
    pub est_margin: f64,
}

impl Weights {
    /// Set the weight called `name` (a field name, e.g. `s3_boundary`; the names are the
    /// serialized fields, so the list cannot drift from the struct).
    pub fn set(&mut self, name: &str, v: f64) -> Result<()> {
        if !v.is_finite() || v < 0.0 {
            bail!("loss weight {name} must be finite and >= 0, got {v}");
        }
        let mut fields = serde_json::to_value(&*self)?;
        let obj = fields.as_object_mut().expect("Weights serializes to an object");
        match obj.get_mut(name) {
            Some(slot) => *slot = serde_json::Value::from(v),
            None => bail!("unknown loss weight '{name}' ({})", obj.keys().cloned().collect::<Vec<_>>().join(", ")),
        }
        *self = serde_json::from_value(fields)?;
        Ok(())
    }
}

impl RunConfig {
    /// The configuration stage `st` trains with: the run's, with the stage's weight overrides.
    pub fn for_stage(&self, st: &Stage) -> Result<RunConfig> {
        let mut c = self.clone();
        for (k, v) in &st.weights {
            c.weights.set(k, *v)?;
        }
        Ok(c)
    }
}

impl Default for Weights {
    fn default() -> Self {
        Weights {
            s1_err: 1.0,
            s1_edge: 0.05,
            s1_smooth: 5e-7,
            s1_normal: 1e-3,
            s2_err: 1.0,
            s2_normal: 5e-3,
            s2_edge: 0.05,
            s2_smooth: 2e-7,
            s3_boundary: 0.5,
            s3_disp: 0.2,
            est_balance: 0.0,
            est_margin: 0.0,
        }
    }
}

/// Everything that defines a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunConfig {
    /// Network.
    pub arch: Arch,
    /// Stages in order.
    pub schedule: Vec<Stage>,
    /// Loss weights.
    pub weights: Weights,
    /// Images per step.
    pub batch: usize,
    /// GT points per image for the Chamfer terms (authors: 2562 for subnet 1, 10000 later).
    pub gt_points: usize,
    /// Mesh samples per image for the error-estimation targets and sample Chamfer.
    pub samples: usize,
    /// Surface samples used to estimate errors for pruning (authors: 10000).
    pub prune_samples: usize,
    /// Pruning thresholds (authors: 0.1, 0.05; face pruned if max e^2 > tau/10).
    pub tau: [f32; 2],
    /// Seed of everything.
    pub seed: u64,
    /// Dataset root (or `synthetic:N` for the built-in procedural set).
    pub data: String,
    /// Categories to train on (empty: all).
    pub categories: Vec<String>,
    /// Use only views `0..max_views` for training (0: all).
    pub max_views: usize,
    /// Checkpoint every this many steps.
    pub ckpt_every: usize,
    /// Validation every this many steps (0: once per epoch).
    pub val_every: usize,
    /// Validation shapes (first N of the val split, view 0).
    pub val_shapes: usize,
    /// Log a line every this many steps.
    pub log_every: usize,
    /// Batches of precise batch-norm statistics computed for the frozen encoder and stage-1 heads
    /// when subnet 2 starts (0: keep the training EMA).
    #[serde(default = "default_recalibrate_at_subnet2")]
    pub recalibrate_at_subnet2: usize,
    /// Images (SVR) or point clouds (TMNet-AE).
    #[serde(default)]
    pub input: InputKind,
    /// Points per input cloud when `input` is `points` (the paper: 2500).
    #[serde(default = "default_input_points")]
    pub input_points: usize,
    /// Initial mesh.
    #[serde(default)]
    pub template: TemplateChoice,
    /// Train with every batch norm in inference mode (running statistics fixed, gamma and beta
    /// still trained), so the trained function is the exported one: no train/eval gap. Meant for
    /// fine-tuning a network whose statistics are already right, e.g. one started with `--init`.
    #[serde(default)]
    pub frozen_bn: bool,
    /// The model file the run started from (`start --init`; none: fresh weights from `seed`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init: Option<InitModel>,
}

/// A compact model file a run starts from (see [`crate::import`]).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct InitModel {
    /// Path as given to `start --init`.
    pub path: String,
    /// The file's checksum (a different file at the path is refused).
    pub checksum: u64,
    /// Stages the file holds trained heads for.
    pub stages: usize,
    /// Heads (`names::HEADS`) left at their fresh initialisation instead of the file's weights.
    #[serde(default)]
    pub fresh: Vec<String>,
}

/// The initial mesh stage 1 deforms (the paper's initial-mesh ablation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TemplateChoice {
    /// The authors' 2562-vertex sphere (built into the core).
    #[default]
    Sphere,
    /// A [`SQUARE_SIDE`] x [`SQUARE_SIDE`] vertex grid on the unit square (2601 vertices, 5000
    /// faces; exported embedded in the weights file).
    Square,
}

/// Vertices per side of the unit-square template (2601 vertices, close to the sphere's 2562).
pub const SQUARE_SIDE: usize = tmnet_lite::mesh::template::ABLATION_SQUARE_SIDE;

impl TemplateChoice {
    /// `sphere` or `square`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "sphere" => Ok(TemplateChoice::Sphere),
            "square" => Ok(TemplateChoice::Square),
            o => bail!("unknown template '{o}' (sphere, square)"),
        }
    }
    /// The template mesh (the core's construction, so training and inference share it).
    pub fn mesh(self) -> tmnet_lite::mesh::Mesh {
        match self {
            TemplateChoice::Sphere => tmnet_lite::mesh::template::sphere2562(),
            TemplateChoice::Square => tmnet_lite::mesh::template::unit_square(SQUARE_SIDE).expect("SQUARE_SIDE is in range"),
        }
    }
}

fn default_input_points() -> usize {
    2500
}

fn default_recalibrate_at_subnet2() -> usize {
    20
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_parses_learning_rates_and_weight_overrides() {
        let s = parse_schedule("subnet1:10@2e-3, estimate:5+est_balance=1, subnet3:3@1e-4+s3_boundary=0.05+s3_disp=0.1", 1e-3).unwrap();
        assert_eq!(s.len(), 3);
        assert_eq!((s[0].kind, s[0].steps, s[0].lr), (StageKind::Subnet1, 10, 2e-3));
        assert!(s[0].weights.is_empty());
        assert_eq!((s[1].kind, s[1].lr), (StageKind::Estimate, 1e-3));
        assert_eq!(s[1].weights, vec![("est_balance".to_string(), 1.0)]);
        assert_eq!(s[2].weights, vec![("s3_boundary".to_string(), 0.05), ("s3_disp".to_string(), 0.1)]);
        let mut cfg_weights = Weights::default();
        for (k, v) in &s[2].weights {
            cfg_weights.set(k, *v).unwrap();
        }
        assert_eq!((cfg_weights.s3_boundary, cfg_weights.s3_disp, cfg_weights.s1_err), (0.05, 0.1, 1.0));
        for bad in ["subnet3:3+s3_bondary=1", "subnet3:3+s3_boundary", "subnet3:3+s3_boundary=x", "subnet3:3+s3_boundary=-1", "nope:3", "subnet1"] {
            assert!(parse_schedule(bad, 1e-3).is_err(), "{bad} must be refused");
        }
    }
}
