//! Our own trainer's checkpoints (`tmnet-lite-train`, burn 0.22): `<run>/ckpt/model.bpk` (a
//! burnpack file, [`crate::burnpack`]) with burn's parameter names, plus the run's `config.json`
//! (architecture, thresholds, input, template) and `ckpt/state.json` (which stages are trained).
//!
//! This is the one conversion of trainer checkpoints to the compact format: `tmnet-weights convert
//! RUN_DIR` calls [`convert_trainer`] on the run's files, and `tmnet-lite train export`
//! (`train/src/export.rs`) calls it on the checkpoint's `model.bpk` (after `--recalibrate`, on its
//! recalibrated model serialised the same way) with the run described by [`TrainerRun::from_json`],
//! so one checkpoint gives one file whichever entry point made it. Batch norm is folded in f64 and
//! rounded once, like every other conversion of this tool (the trainer's former copy of this map
//! folded in f32: docs/weights-tool.md measures the difference):
//!
//! | burn name | canonical | how |
//! |---|---|---|
//! | `encoder.conv1.weight` + `encoder.bn1.{gamma,beta,running_mean,running_var}` | `encoder.conv1.{weight,bias}` | conv (no bias) + BN folded |
//! | `encoder.layers.<l>.<b>.conv<c>.weight` + `.bn<c>.*` | `encoder.layer<l+1>.<b>.conv<c>.*` | same |
//! | `encoder.layers.<l>.0.down.weight` + `.down_bn.*` | `encoder.layer<l+1>.0.downsample.*` | same |
//! | `encoder.fc_w` `[in, latent]`, `encoder.fc_b` | `encoder.fc.{weight,bias}` | transposed |
//! | `heads.<h>.w1x` `[p, h1]` and `.w1z` `[latent, h1]`, `.b1`, `.bn1.*` | `<head>.l1.*` (`[h1, p + latent]`) | rows stacked (xyz first), transposed, BN folded |
//! | `heads.<h>.hidden.<i>.{w,b,bn.*}` | `<head>.l<i+2>.*` | transposed, BN folded |
//! | `heads.<h>.wo`, `.bo` | `<head>.l<n>.*` (last layer) | transposed |
//!
//! `<head>` is `names::HEADS[h]` (deform1, estimate1, deform2, estimate2, refine); `p` is 3, or
//! for the two estimators the width of the run's estimator input (`arch.est_stretch`,
//! `arch.est_fourier`: [`EstimatorInput::point_dim`]). In an image run `pointnet.*` (the
//! autoencoder pretraining's encoder) is not part of the model and is ignored; in a points run
//! (`config.json` `"input": "points"`, TMNet-AE) `pointnet.layers.<i>.{w,b,bn.*}` and
//! `pointnet.fc.*` become `pointnet.conv<i+1>.*` and `pointnet.fc.*` (transposed, BN folded) and
//! the run's unused ResNet is ignored. A square-template run (`"template": "square"`) embeds the
//! grid it trained on (`template.vertices` f32, `template.faces` u32).

use std::collections::HashSet;

use serde_json::Value as Json;
use tmnet_lite::config::{names, EstimatorInput, ModelConfig};
use tmnet_lite::format::MetaValue;
use tmnet_lite::DType;

use crate::convert::{fold_bn, write_items, Bn, ConvertOptions, ConvertReport, Item, Out};
use crate::error::{ibail, ierr, ImportError, Problem, Result, Severity};
use crate::layout::Layout;
use crate::tensor::{shape_string, StateDict};

/// What a trainer run declares about its network (from `config.json` and `ckpt/state.json`).
#[derive(Debug, Clone, PartialEq)]
pub struct TrainerRun {
    /// Square input side in pixels (`arch.input_size`).
    pub input_size: usize,
    /// Latent size (`arch.latent`).
    pub latent: usize,
    /// Hidden widths of every head (`arch.head_widths`).
    pub head_widths: Vec<usize>,
    /// ResNet stage widths (`arch.enc_widths`).
    pub enc_widths: [usize; 4],
    /// Pruning thresholds (`tau`).
    pub tau: [f32; 2],
    /// Highest stage with trained weights (`state.json` `stages_trained`), when known.
    pub stages_trained: Option<usize>,
    /// Steps done (`state.json` `global_step`), when known.
    pub global_step: Option<usize>,
    /// A point-cloud run (`"input": "points"`, TMNet-AE): the PointNet is the encoder.
    pub points: bool,
    /// The run deformed the unit square (`"template": "square"`, the trainer's
    /// [`tmnet_lite::mesh::template::ABLATION_SQUARE_SIDE`] grid): the model embeds it.
    pub square: bool,
    /// What the error estimators see per sample (`arch.est_stretch`, `arch.est_fourier`; absent:
    /// the authors' xyz): their first layer's xyz part `heads.<1|3>.w1x` has
    /// [`EstimatorInput::point_dim`] rows, and the metadata declares it (`estimator_input`).
    pub estimator_input: EstimatorInput,
    /// Training wall time in seconds (`state.json` `elapsed_s`), when known: the description
    /// states it in hours.
    pub elapsed_s: Option<f64>,
}

fn bad_config(what: &str) -> ImportError {
    ierr!(Format, "trainer config.json: {}", what)
}

impl TrainerRun {
    /// Read a run's `config.json` (required) and `ckpt/state.json` (optional).
    pub fn from_json(config_json: &str, state_json: Option<&str>) -> Result<Self> {
        let c: Json = serde_json::from_str(config_json).map_err(|e| bad_config(&format!("not valid JSON: {e}")))?;
        let arch = c.get("arch").ok_or_else(|| bad_config("no 'arch' object (is this a tmnet-lite-train run configuration?)"))?;
        let num = |v: Option<&Json>, what: &str| -> Result<usize> {
            v.and_then(Json::as_u64)
                .filter(|&x| (1..=1 << 20).contains(&x))
                .map(|x| x as usize)
                .ok_or_else(|| bad_config(&format!("'{what}' is missing or not an integer in 1..=2^20")))
        };
        let input_size = num(arch.get("input_size"), "arch.input_size")?;
        let latent = num(arch.get("latent"), "arch.latent")?;
        let hw = arch.get("head_widths").and_then(Json::as_array).ok_or_else(|| bad_config("'arch.head_widths' is missing"))?;
        if hw.is_empty() || hw.len() > 8 {
            return Err(bad_config(&format!("'arch.head_widths' has {} entries (1..=8)", hw.len())));
        }
        let head_widths = hw.iter().map(|w| num(Some(w), "arch.head_widths[]")).collect::<Result<Vec<_>>>()?;
        let ew = arch.get("enc_widths").and_then(Json::as_array).filter(|a| a.len() == 4).ok_or_else(|| bad_config("'arch.enc_widths' must hold 4 widths"))?;
        let mut enc_widths = [0; 4];
        for (i, w) in ew.iter().enumerate() {
            enc_widths[i] = num(Some(w), "arch.enc_widths[]")?;
        }
        let est_stretch = match arch.get("est_stretch") {
            None => false,
            Some(v) => v.as_bool().ok_or_else(|| bad_config("'arch.est_stretch' must be true or false"))?,
        };
        let est_fourier = match arch.get("est_fourier") {
            None => 0,
            Some(v) => v
                .as_u64()
                .filter(|&l| l <= EstimatorInput::MAX_FOURIER as u64)
                .ok_or_else(|| bad_config(&format!("'arch.est_fourier' must be an integer in 0..={}", EstimatorInput::MAX_FOURIER)))? as u8,
        };
        let estimator_input = EstimatorInput { stretch: est_stretch, fourier: est_fourier };
        let tau = match c.get("tau").and_then(Json::as_array).map(|a| a.iter().map(Json::as_f64).collect::<Option<Vec<f64>>>()) {
            Some(Some(t)) if t.len() == 2 => [t[0] as f32, t[1] as f32],
            None => [0.1, 0.05],
            _ => return Err(bad_config("'tau' must be two numbers")),
        };
        let (mut stages_trained, mut global_step, mut elapsed_s) = (None, None, None);
        if let Some(s) = state_json {
            let s: Json = serde_json::from_str(s).map_err(|e| ierr!(Format, "trainer state.json: not valid JSON: {e}"))?;
            stages_trained = s.get("stages_trained").and_then(Json::as_u64).map(|x| x.min(3) as usize);
            global_step = s.get("global_step").and_then(Json::as_u64).map(|x| x as usize);
            elapsed_s = s.get("elapsed_s").and_then(Json::as_f64).filter(|t| t.is_finite() && *t >= 0.0);
        }
        let points = match c.get("input").map(|v| v.as_str()) {
            None | Some(Some("image")) => false,
            Some(Some("points")) => true,
            _ => return Err(bad_config("'input' must be \"image\" or \"points\"")),
        };
        let square = match c.get("template").map(|v| v.as_str()) {
            None | Some(Some("sphere")) => false,
            Some(Some("square")) => true,
            _ => return Err(bad_config("'template' must be \"sphere\" or \"square\"")),
        };
        Ok(TrainerRun { input_size, latent, head_widths, enc_widths, tau, stages_trained, global_step, points, square, estimator_input, elapsed_s })
    }

    /// The sizes implied by the tensors alone (for `verify` without a `config.json`), the
    /// estimators' input from the width of `heads.1.w1x`; input size and thresholds are the
    /// trainer's defaults (128, [0.1, 0.05]).
    pub fn infer(sd: &StateDict) -> Self {
        let d = |k: &str, a: usize| sd.get(k).and_then(|t| t.shape.get(a).copied()).unwrap_or(1).clamp(1, 1 << 20);
        let enc_widths = [
            d("encoder.conv1.weight", 0),
            d("encoder.layers.1.0.conv1.weight", 0),
            d("encoder.layers.2.0.conv1.weight", 0),
            d("encoder.layers.3.0.conv1.weight", 0),
        ];
        let mut head_widths = vec![d("heads.0.w1x", 1)];
        for i in 0..8 {
            match sd.get(&format!("heads.0.hidden.{i}.w")).and_then(|t| t.shape.get(1).copied()) {
                Some(w) => head_widths.push(w.clamp(1, 1 << 20)),
                None => break,
            }
        }
        let estimator_input = sd.get("heads.1.w1x").and_then(|t| t.shape.first().copied()).and_then(EstimatorInput::from_point_dim).unwrap_or(EstimatorInput::XYZ);
        TrainerRun {
            input_size: 128,
            latent: d("encoder.fc_w", 1),
            head_widths,
            enc_widths,
            tau: [0.1, 0.05],
            stages_trained: None,
            global_step: None,
            points: false,
            square: false,
            estimator_input,
            elapsed_s: None,
        }
    }

    /// The configuration a conversion of this run with `stages` stages writes (validated): the
    /// run's input size, latent, head widths, thresholds and estimator input; `encoder_width` the
    /// ResNet's base width (an image run's widths must be w, 2w, 4w, 8w, all the core's ResNet-18
    /// can represent); an embedded template for a square-template run; the name the trainer has
    /// always written, `tmnet-lite-default` (image) or `tmnet-lite-ae` (points), with `-square`
    /// appended for a square-template run.
    pub fn model_config(&self, stages: usize) -> Result<ModelConfig> {
        let w = self.enc_widths;
        if !self.points && w != [w[0], 2 * w[0], 4 * w[0], 8 * w[0]] {
            ibail!(
                Unsupported,
                "the run's ResNet widths {:?} are not w, 2w, 4w, 8w: the core's ResNet-18 (metadata encoder_width) cannot represent them",
                w
            );
        }
        let mut c = ModelConfig::authors_svr();
        c.input_size = self.input_size;
        c.latent = self.latent;
        // A points run records its (unused) ResNet's width too, as the trainer always did.
        c.encoder_width = w[0];
        c.head_widths = self.head_widths.clone();
        c.stages = stages;
        c.tau = self.tau;
        c.estimator_input = self.estimator_input;
        c.name = "tmnet-lite-default".into();
        if self.points {
            c.encoder = tmnet_lite::config::EncoderKind::PointNet;
            c.name = "tmnet-lite-ae".into();
        }
        if self.square {
            c.template = tmnet_lite::config::TemplateKind::Embedded;
            c.name.push_str("-square");
        }
        c.validate()?;
        Ok(c)
    }

    /// The `description` metadata: the trainer's wording, `tmnet-lite-train: N steps (H h), stages
    /// trained S`, from `state.json`.
    fn description(&self) -> String {
        match (self.global_step, self.stages_trained) {
            (Some(steps), Some(trained)) => {
                let hours = self.elapsed_s.map(|s| format!(" ({:.1} h)", s / 3600.0)).unwrap_or_default();
                format!("tmnet-lite-train: {steps} steps{hours}, stages trained {trained}")
            }
            _ => "tmnet-lite-train checkpoint (no state.json: steps and stages trained unknown)".into(),
        }
    }
}

/// One canonical layer: where its pieces are in the checkpoint.
struct Layer {
    canon: String,
    /// Weight sources. Convs: one `[out, in, k, k]` tensor. Dense: `[in_i, out]` tensors whose rows
    /// are stacked (the first layer of a head: xyz rows, then latent rows).
    weights: Vec<(String, Vec<usize>)>,
    dense: bool,
    bias: Option<String>,
    bn: Option<String>,
    out: usize,
}

impl Layer {
    fn conv(canon: String, w: String, shape: [usize; 4], bn: String) -> Self {
        Layer { canon, weights: vec![(w, shape.to_vec())], dense: false, bias: None, bn: Some(bn), out: shape[0] }
    }
    fn compact_shape(&self) -> Vec<usize> {
        if self.dense {
            vec![self.out, self.weights.iter().map(|(_, s)| s[0]).sum()]
        } else {
            self.weights[0].1.clone()
        }
    }
}

fn heads_for(stages: usize) -> usize {
    match stages {
        1 => 2,
        2 => 4,
        _ => 5,
    }
}

/// The PointNet of a points run: `pointnet.layers.<i>.{w,b,bn.*}` (3-64-128-1024) and
/// `pointnet.fc.*` (1024 -> latent), every one dense + BN.
fn pointnet_layers(run: &TrainerRun) -> Vec<Layer> {
    let widths = [3, 64, 128, 1024];
    let mut v: Vec<Layer> = (0..3)
        .map(|i| Layer {
            canon: format!("pointnet.conv{}", i + 1),
            weights: vec![(format!("pointnet.layers.{i}.w"), vec![widths[i], widths[i + 1]])],
            dense: true,
            bias: Some(format!("pointnet.layers.{i}.b")),
            bn: Some(format!("pointnet.layers.{i}.bn")),
            out: widths[i + 1],
        })
        .collect();
    v.push(Layer {
        canon: "pointnet.fc".into(),
        weights: vec![("pointnet.fc.w".into(), vec![1024, run.latent])],
        dense: true,
        bias: Some("pointnet.fc.b".into()),
        bn: Some("pointnet.fc.bn".into()),
        out: run.latent,
    });
    v
}

fn layers(run: &TrainerRun, stages: usize) -> Vec<Layer> {
    if run.points {
        let mut v = pointnet_layers(run);
        v.extend(head_layers(run, stages));
        return v;
    }
    let w = run.enc_widths;
    let mut v = vec![Layer::conv("encoder.conv1".into(), "encoder.conv1.weight".into(), [w[0], 3, 7, 7], "encoder.bn1".into())];
    let mut cin = w[0];
    for (l, &c) in w.iter().enumerate() {
        for b in 0..2 {
            let p = format!("encoder.layers.{l}.{b}");
            let i = if b == 0 { cin } else { c };
            v.push(Layer::conv(names::encoder_block_conv(l + 1, b, 1), format!("{p}.conv1.weight"), [c, i, 3, 3], format!("{p}.bn1")));
            v.push(Layer::conv(names::encoder_block_conv(l + 1, b, 2), format!("{p}.conv2.weight"), [c, c, 3, 3], format!("{p}.bn2")));
            if b == 0 && (l > 0 || cin != c) {
                v.push(Layer::conv(names::encoder_downsample(l + 1), format!("{p}.down.weight"), [c, cin, 1, 1], format!("{p}.down_bn")));
            }
        }
        cin = c;
    }
    v.push(Layer {
        canon: "encoder.fc".into(),
        weights: vec![("encoder.fc_w".into(), vec![w[3], run.latent])],
        dense: true,
        bias: Some("encoder.fc_b".into()),
        bn: None,
        out: run.latent,
    });
    v.extend(head_layers(run, stages));
    v
}

fn head_layers(run: &TrainerRun, stages: usize) -> Vec<Layer> {
    let mut v = Vec::new();
    for (h, head) in names::HEADS.iter().enumerate().take(heads_for(stages)) {
        let p = format!("heads.{h}");
        let hw = &run.head_widths;
        // The estimators' rows may carry more than xyz (stretch, Fourier features).
        let point_dim = if h == 1 || h == 3 { run.estimator_input.point_dim() } else { 3 };
        v.push(Layer {
            canon: format!("{head}.l1"),
            weights: vec![(format!("{p}.w1x"), vec![point_dim, hw[0]]), (format!("{p}.w1z"), vec![run.latent, hw[0]])],
            dense: true,
            bias: Some(format!("{p}.b1")),
            bn: Some(format!("{p}.bn1")),
            out: hw[0],
        });
        for i in 1..hw.len() {
            let q = format!("{p}.hidden.{}", i - 1);
            v.push(Layer {
                canon: format!("{head}.l{}", i + 1),
                weights: vec![(format!("{q}.w"), vec![hw[i - 1], hw[i]])],
                dense: true,
                bias: Some(format!("{q}.b")),
                bn: Some(format!("{q}.bn")),
                out: hw[i],
            });
        }
        let last = *hw.last().unwrap_or(&1);
        v.push(Layer {
            canon: format!("{head}.l{}", hw.len() + 1),
            weights: vec![(format!("{p}.wo"), vec![last, names::HEAD_OUT[h]])],
            dense: true,
            bias: Some(format!("{p}.bo")),
            bn: None,
            out: names::HEAD_OUT[h],
        });
    }
    v
}

/// Every checkpoint key a conversion with `stages` stages reads, with its shape.
fn keys(ls: &[Layer]) -> Vec<(String, Vec<usize>, bool)> {
    let mut k = Vec::new();
    for l in ls {
        for (n, s) in &l.weights {
            k.push((n.clone(), s.clone(), false));
        }
        if let Some(b) = &l.bias {
            k.push((b.clone(), vec![l.out], false));
        }
        if let Some(bn) = &l.bn {
            for p in ["gamma", "beta", "running_mean"] {
                k.push((format!("{bn}.{p}"), vec![l.out], false));
            }
            k.push((format!("{bn}.running_var"), vec![l.out], true));
        }
    }
    k
}

fn check(sd: &StateDict, ls: &[Layer], problems: &mut Vec<Problem>) {
    let mut used = HashSet::new();
    for (key, shape, is_var) in keys(ls) {
        used.insert(key.clone());
        let Some(t) = sd.get(&key) else {
            problems.push(Problem::error(Some(&key), format!("missing (expected shape {})", shape_string(&shape))));
            continue;
        };
        crate::layout::check_values(&key, t, &shape, "the run's architecture", is_var, problems);
    }
    let (mut pointnet, mut heads) = (0, 0);
    for (k, _) in &sd.tensors {
        if used.contains(k) {
            continue;
        }
        if k.starts_with("pointnet.") {
            pointnet += 1;
        } else if k.starts_with("encoder.") && ls.iter().any(|l| l.canon.starts_with("pointnet.")) {
            // A points run still carries its (unused, untrained) ResNet.
        } else if k.starts_with("heads.") {
            heads += 1;
        } else {
            problems.push(Problem::warning(Some(k), "unexpected key (ignored)"));
        }
    }
    if pointnet > 0 {
        problems.push(Problem::note(None, format!("{pointnet} pointnet.* tensor(s) (the autoencoder pretraining's encoder) are not part of an image model: ignored")));
    }
    if heads > 0 {
        problems.push(Problem::note(None, format!("{heads} tensor(s) of heads beyond the stages built: ignored")));
    }
}

/// Check a trainer checkpoint against its run's architecture (all problems at once, by burn
/// name). `stages` defaults to 3 (every head is checked).
pub fn verify_trainer(sd: &StateDict, run: &TrainerRun, stages: Option<usize>) -> Vec<Problem> {
    let mut problems = Vec::new();
    if let Err(e) = run.model_config(stages.unwrap_or(3).clamp(1, 3)) {
        problems.push(Problem::error(None, e.to_string()));
        return problems;
    }
    check(sd, &layers(run, stages.unwrap_or(3).clamp(1, 3)), &mut problems);
    problems
}

fn f64s(sd: &StateDict, key: &str) -> Result<Vec<f64>> {
    sd.get(key).and_then(|t| t.to_f64()).ok_or_else(|| ierr!(MissingKey, "key '{}' is missing or not floating point", key))
}

/// Convert a trainer checkpoint (`model.bpk` read with [`crate::read_checkpoint`]) to a compact
/// file, with BN folded in f64 (`opts.eps`, the trainer's 1e-5 by default): what both
/// `tmnet-weights convert` and `tmnet-lite train export` write.
///
/// Stages: `opts.stages`, else `run.stages_trained`; a checkpoint with no trained stage (only
/// the autoencoder pretraining ran), or asked for more stages than it trained, is refused unless
/// `opts.force`. The metadata is `ModelConfig::to_metadata` of [`TrainerRun::model_config`]
/// (`opts.input_size` and `opts.name` replace the run's input size and the trainer's name),
/// `description` (steps, hours and stages trained from `state.json`, in the trainer's words) and
/// `source` (`opts.source`, then the checkpoint kind and the fold's eps). `opts.target` must be
/// `Auto`, or `Svr` for an image run and `Ae` for a points run.
pub fn convert_trainer(sd: &StateDict, run: &TrainerRun, opts: &ConvertOptions) -> Result<(Vec<u8>, ConvertReport)> {
    crate::convert::check_requested(opts)?;
    match (opts.target, run.points) {
        (crate::Target::Ae, false) => ibail!(InvalidOptions, "this trainer run reads images: it converts to an image model (tmnet-svr) only"),
        (crate::Target::Svr, true) => ibail!(InvalidOptions, "this trainer run reads point clouds (input \"points\"): it converts to a point-cloud model (tmnet-ae) only"),
        _ => {}
    }
    let mut warnings = Vec::new();
    let stages = match (opts.stages, run.stages_trained) {
        (Some(s), _) if !(1..=3).contains(&s) => ibail!(InvalidOptions, "stages {} is out of range 1..=3", s),
        (Some(s), Some(t)) if s > t => {
            if !opts.force {
                ibail!(Untrained, "{} stage(s) were asked for but the checkpoint has trained {} (state.json stages_trained); build fewer or force", s, t);
            }
            warnings.push(format!("stages {}..={} are untrained (state.json stages_trained {}); built anyway (force)", t + 1, s, t));
            s
        }
        (Some(s), _) => s,
        (None, Some(0)) => ibail!(Untrained, "the checkpoint has no trained stage (state.json stages_trained 0: only the autoencoder pretraining ran); force with an explicit stage count to build anyway"),
        (None, Some(t)) => t,
        (None, None) => {
            warnings.push("no state.json beside the checkpoint: assuming 3 trained stages (pass stages to choose)".into());
            3
        }
    };
    let mut config = run.model_config(stages)?;
    if let Some(s) = opts.input_size {
        config.input_size = s;
    }
    if let Some(n) = &opts.name {
        config.name = n.clone();
    }
    config.validate()?;
    let ls = layers(run, stages);
    let mut problems = Vec::new();
    check(sd, &ls, &mut problems);
    if problems.iter().any(|p| p.severity == Severity::Error) {
        return Err(ImportError::invalid(problems));
    }
    let mut items = Vec::new();
    for l in &ls {
        let mut sources: Vec<String> = l.weights.iter().map(|(n, _)| n.clone()).collect();
        sources.extend(l.bias.iter().cloned());
        let mut w = Vec::new();
        for (n, _) in &l.weights {
            w.extend(f64s(sd, n)?);
        }
        if l.dense {
            // [in, out] -> [out, in].
            let rows_in = w.len() / l.out.max(1);
            let mut t = vec![0f64; w.len()];
            for i in 0..rows_in {
                for j in 0..l.out {
                    t[j * rows_in + i] = w[i * l.out + j];
                }
            }
            w = t;
        }
        let b = match &l.bias {
            Some(k) => Some(f64s(sd, k)?),
            None => None,
        };
        let (wf, bf) = match &l.bn {
            Some(bn) => {
                sources.push(format!("{bn}.*"));
                let (g, be, m, v) = (
                    f64s(sd, &format!("{bn}.gamma"))?,
                    f64s(sd, &format!("{bn}.beta"))?,
                    f64s(sd, &format!("{bn}.running_mean"))?,
                    f64s(sd, &format!("{bn}.running_var"))?,
                );
                fold_bn(&w, l.out, b.as_deref(), Some(&Bn { weight: &g, bias: &be, mean: &m, var: &v }), opts.eps)
            }
            None => fold_bn(&w, l.out, b.as_deref(), None, opts.eps),
        };
        items.push(Item::Float(Out { name: format!("{}.weight", l.canon), shape: l.compact_shape(), values: wf, sources: sources.clone() }));
        items.push(Item::Float(Out { name: format!("{}.bias", l.canon), shape: vec![l.out], values: bf, sources }));
    }
    if run.square {
        // The initial mesh the run trained on, exactly (f32 / u32, whatever the weights' dtype).
        let m = tmnet_lite::mesh::template::unit_square(tmnet_lite::mesh::template::ABLATION_SQUARE_SIDE)?;
        let v: Vec<f32> = m.positions.iter().flatten().copied().collect();
        items.push(Item::Raw("template.vertices".into(), crate::tensor::Tensor::from_f32(&[m.positions.len(), 3], &v)));
        let f: Vec<u8> = m.faces.iter().flatten().flat_map(|i| i.to_le_bytes()).collect();
        items.push(Item::Raw("template.faces".into(), crate::tensor::Tensor { shape: vec![m.faces.len(), 3], dtype: crate::tensor::TensorDType::U32, data: f }));
    }
    let mut meta = config.to_metadata();
    meta.set("description", MetaValue::Str(run.description()));
    let src = opts.source.as_ref().map(|s| format!("{s}: ")).unwrap_or_default();
    meta.set("source", MetaValue::Str(format!("{src}tmnet-lite-train burnpack checkpoint (burn 0.22), BN folded in f64 (eps {:e})", opts.eps)));
    let dtype = opts.dtype.unwrap_or(DType::F32);
    let dtype_of = |name: &str, rank: usize| crate::convert::requested(opts, dtype, name, rank);
    let (bytes, tensors) = write_items(items, &meta, &dtype_of)?;
    let mut notes: Vec<String> = problems.iter().map(|p| p.to_string()).collect();
    notes.extend(sd.notes.iter().cloned());
    Ok((bytes, ConvertReport { layout: Layout::Trainer, config, tensors, warnings, notes }))
}
