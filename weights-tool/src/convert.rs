//! Conversion to the compact format: key map, batch-norm folding, storage type, metadata, and a
//! read-back of the written file that measures every tensor's error.

use std::collections::HashMap;

use serde_json::Value as Json;
use tmnet_lite::config::{EncoderKind, ModelConfig};
use tmnet_lite::format::{MetaValue, Metadata};
use tmnet_lite::{DType, Weights, WeightsWriter};

use crate::error::{ibail, ierr, ImportError, Problem, Result, Severity};
use crate::layout::{
    check_keys, detect_layout, encoder_block, head_block, pointnet_blocks, report_unused, Block, Dims, LayerMap, Layout, HEADS,
};
use crate::tensor::{StateDict, Tensor, TensorDType};

/// PyTorch's default batch-norm epsilon.
pub const DEFAULT_EPS: f64 = 1e-5;
/// safetensors `__metadata__` keys written by [`crate::export_safetensors`] so that a round trip
/// restores the compact file exactly.
pub mod meta_keys {
    /// Typed copy of the compact metadata (JSON `[[key, type, value], ...]`, f32 as raw bits).
    pub const METADATA: &str = "tmnet_lite.metadata";
    /// The compact file's tensor order and dtypes (JSON `[[name, dtype], ...]`).
    pub const TENSORS: &str = "tmnet_lite.tensors";
    /// The epsilon of the identity batch norms.
    pub const EPS: &str = "tmnet_lite.bn_eps";
    /// Where the export came from.
    pub const SOURCE: &str = "tmnet_lite.source";
}

/// Which model to build when a checkpoint could give more than one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Target {
    /// What the layout implies (the Pretrain AE gives a `tmnet-ae`).
    #[default]
    Auto,
    /// An image-input model (`tmnet-svr`); from a Pretrain file: its ResNet encoder + decoder.0.
    Svr,
    /// A point-cloud-input model (`tmnet-ae`), only from a Pretrain file.
    Ae,
}

/// How to convert.
#[derive(Debug, Clone, PartialEq)]
pub struct ConvertOptions {
    /// Storage type of the float tensors: f32, f16, bf16 or i8 (weights per-output-channel
    /// symmetric int8, biases stay f32). `None`: f32, or what the input recorded (a tmnet-lite
    /// export, or a compact file, keeps its dtypes).
    pub dtype: Option<DType>,
    /// Number of stages to build (1..=3). `None`: every stage whose heads are present and trained;
    /// a checkpoint with untrained heads is refused unless this is given.
    pub stages: Option<usize>,
    /// Input image side written to the metadata (`None`: 224, or what the input recorded).
    pub input_size: Option<usize>,
    /// Batch-norm epsilon used for folding.
    pub eps: f64,
    /// Model name for the metadata (`None`: the architecture name, or what the input recorded).
    pub name: Option<String>,
    /// What the input was (e.g. its file name and hash), prefixed to the `source` metadata.
    pub source: Option<String>,
    /// Which model to build.
    pub target: Target,
    /// Build even from heads that look untrained.
    pub force: bool,
    /// With `dtype` i8: the storage of the first layer of every head (`<head>.l1.weight`), `None`
    /// for i8 like the rest. That layer's rows mix the xyz columns with the latent columns, and one
    /// per-row int8 scale set by the larger of the two can lose the other (see
    /// docs/weights-tool.md, "What reduced precision does"); f16 there costs `heads x h1 x (3 +
    /// latent)` x 1 byte more.
    pub i8_head_l1: Option<DType>,
}

impl Default for ConvertOptions {
    fn default() -> Self {
        ConvertOptions {
            dtype: None,
            stages: None,
            input_size: None,
            eps: DEFAULT_EPS,
            name: None,
            source: None,
            target: Target::Auto,
            force: false,
            i8_head_l1: None,
        }
    }
}

/// What one written tensor is and how far it is from the exact (f64) value.
#[derive(Debug, Clone, PartialEq)]
pub struct TensorReport {
    /// Canonical name.
    pub name: String,
    /// Stored type.
    pub dtype: DType,
    /// Shape.
    pub shape: Vec<usize>,
    /// Stored bytes.
    pub bytes: usize,
    /// Largest absolute exact value.
    pub max_abs: f64,
    /// Largest absolute difference between the stored value (as the core decodes it) and the exact
    /// folded value computed in f64.
    pub max_abs_err: f64,
    /// Source keys it was made from.
    pub sources: Vec<String>,
}

/// What a conversion did.
#[derive(Debug, Clone)]
pub struct ConvertReport {
    /// The detected layout.
    pub layout: Layout,
    /// The configuration written.
    pub config: ModelConfig,
    /// Every tensor written, in file order.
    pub tensors: Vec<TensorReport>,
    /// Things the user should know (untrained heads built by force, partial models...).
    pub warnings: Vec<String>,
    /// Notes from reading and checking (shared storages, ignored keys...).
    pub notes: Vec<String>,
}

impl ConvertReport {
    /// The largest error of any tensor.
    pub fn max_abs_err(&self) -> f64 {
        self.tensors.iter().map(|t| t.max_abs_err).fold(0.0, f64::max)
    }
}

/// Batch-norm parameters, as f64.
pub struct Bn<'a> {
    /// gamma.
    pub weight: &'a [f64],
    /// beta.
    pub bias: &'a [f64],
    /// Running mean.
    pub mean: &'a [f64],
    /// Running variance.
    pub var: &'a [f64],
}

/// Fold `bn` into a conv/linear with weight `w` (`out` rows) and optional bias (zero if absent):
/// `s = gamma / sqrt(var + eps)`, `W' = s * W`, `b' = s * (b - mean) + beta`, all in f64.
pub fn fold_bn(w: &[f64], out: usize, bias: Option<&[f64]>, bn: Option<&Bn<'_>>, eps: f64) -> (Vec<f64>, Vec<f64>) {
    let per = w.len().checked_div(out).unwrap_or(0);
    let b: Vec<f64> = bias.map(|b| b.to_vec()).unwrap_or_else(|| vec![0.0; out]);
    let Some(bn) = bn else {
        return (w.to_vec(), b);
    };
    let mut wf = Vec::with_capacity(w.len());
    let mut bf = Vec::with_capacity(out);
    for o in 0..out {
        let s = bn.weight[o] / (bn.var[o] + eps).sqrt();
        wf.extend(w[o * per..(o + 1) * per].iter().map(|&x| s * x));
        bf.push(s * (b[o] - bn.mean[o]) + bn.bias[o]);
    }
    (wf, bf)
}

/// The running variance that makes a batch norm with weight 1, bias 0, mean 0 the exact identity
/// for f32 values: `fl32(var + eps) == 1` and `|1 / sqrt(var + eps) - 1| < 2^-26` in f64, so
/// folding it (in f32 or f64) returns every f32 weight and bias bit for bit.
pub fn identity_var(eps: f64) -> f32 {
    let v0 = (1.0 - eps) as f32;
    let mut best = v0;
    let mut best_d = f64::INFINITY;
    let mut v = v0;
    for _ in 0..4 {
        v = f32::from_bits(v.to_bits() - 1);
    }
    for _ in 0..9 {
        let d = (1.0 / (v as f64 + eps).sqrt() - 1.0).abs();
        if v + eps as f32 == 1.0 && d < best_d {
            best = v;
            best_d = d;
        }
        v = f32::from_bits(v.to_bits() + 1);
    }
    best
}

fn f64s(sd: &StateDict, key: &str) -> Result<Vec<f64>> {
    let t = sd.get(key).ok_or_else(|| ierr!(MissingKey, "key '{}' is missing", key))?;
    t.to_f64().ok_or_else(|| ierr!(ShapeMismatch, "key '{}' has dtype {}, not floating point", key, t.dtype.name()))
}

/// One folded tensor ready to write.
pub(crate) struct Out {
    pub(crate) name: String,
    pub(crate) shape: Vec<usize>,
    pub(crate) values: Vec<f64>,
    pub(crate) sources: Vec<String>,
}

fn fold_layer(sd: &StateDict, l: &LayerMap, eps: f64) -> Result<[Out; 2]> {
    let w = f64s(sd, &format!("{}.weight", l.conv))?;
    let b = if l.conv_bias { Some(f64s(sd, &format!("{}.bias", l.conv))?) } else { None };
    let mut sources = vec![format!("{}.weight", l.conv)];
    if l.conv_bias {
        sources.push(format!("{}.bias", l.conv));
    }
    let (wf, bf) = match &l.bn {
        Some(bn) => {
            let g = f64s(sd, &format!("{bn}.weight"))?;
            let be = f64s(sd, &format!("{bn}.bias"))?;
            let m = f64s(sd, &format!("{bn}.running_mean"))?;
            let v = f64s(sd, &format!("{bn}.running_var"))?;
            sources.push(format!("{bn}.*"));
            fold_bn(&w, l.out(), b.as_deref(), Some(&Bn { weight: &g, bias: &be, mean: &m, var: &v }), eps)
        }
        None => fold_bn(&w, l.out(), b.as_deref(), None, eps),
    };
    Ok([
        Out { name: format!("{}.weight", l.canon), shape: l.compact_shape(), values: wf, sources: sources.clone() },
        Out { name: format!("{}.bias", l.canon), shape: vec![l.out()], values: bf, sources },
    ])
}

struct Plan {
    blocks: Vec<Block>,
    config: ModelConfig,
    warnings: Vec<String>,
}

fn heads_listing(v: &[String]) -> String {
    v.iter().map(|s| format!("{s}.*")).collect::<Vec<_>>().join(", ")
}

fn plan(sd: &StateDict, layout: &Layout, o: &ConvertOptions) -> Result<Plan> {
    if let Some(s) = o.stages {
        if !(1..=3).contains(&s) {
            ibail!(InvalidOptions, "stages {} is out of range 1..=3", s);
        }
    }
    let mut warnings = Vec::new();
    let mut config = ModelConfig::authors_svr();
    config.input_size = o.input_size.unwrap_or(224);
    let d = Dims::infer(sd, if *layout == Layout::TorchvisionResnet18 { "" } else { "encoder." });
    config.latent = d.latent;
    config.encoder_width = d.width;
    config.head_widths = d.head.clone();
    let one_stage = |what: &str| -> Result<()> {
        match o.stages {
            Some(s) if s > 1 => ibail!(MissingKey, "{} has only stage-1 weights (decoder.0); {} stages were asked for", what, s),
            _ => Ok(()),
        }
    };
    let check_trained = |src: &str, warnings: &mut Vec<String>| -> Result<()> {
        if crate::layout::head_untrained(sd, src, d.head.len()) {
            if !o.force {
                ibail!(Untrained, "{src}.* is untrained (every batch norm at its initial state); pass force to build anyway");
            }
            warnings.push(format!("{src}.* looks untrained (batch norms at their initial state); built anyway (force)"));
        }
        Ok(())
    };
    let blocks = match layout {
        Layout::Unknown { reason } => ibail!(UnknownLayout, "{}", reason),
        Layout::Compact => unreachable_compact()?,
        Layout::Trainer => ibail!(
            InvalidOptions,
            "a tmnet-lite-train checkpoint needs its run's config.json for the architecture: convert it with convert_trainer \
             (the command line finds config.json beside ckpt/, or takes --config)"
        ),
        Layout::TorchvisionResnet18 => {
            if o.target == Target::Ae {
                ibail!(InvalidOptions, "a torchvision resnet18 cannot become a point-cloud (tmnet-ae) model");
            }
            one_stage("a torchvision resnet18 file")?;
            config.stages = 1;
            warnings.push(format!(
                "encoder-only file: torchvision resnet18 (fc [{}, {}]) has no heads; the result initializes an encoder, it cannot reconstruct",
                d.latent,
                8 * d.width
            ));
            vec![encoder_block("", &d)]
        }
        Layout::AtlasNetSphere => {
            if o.target == Target::Ae {
                ibail!(InvalidOptions, "an AtlasNet SVR checkpoint cannot become a point-cloud (tmnet-ae) model");
            }
            one_stage("an AtlasNet sphere checkpoint")?;
            check_trained("decoder.0", &mut warnings)?;
            config.stages = 1;
            warnings.push("AtlasNet v1 sphere checkpoint: a stage-1-only model (decoder.0 -> deform1) with no error estimator".into());
            vec![encoder_block("encoder.", &d), head_block("deform1", "decoder.0", 3, &d)]
        }
        Layout::PretrainAE => {
            one_stage("a Pretrain autoencoder checkpoint")?;
            check_trained("decoder.0", &mut warnings)?;
            config.stages = 1;
            if o.target == Target::Svr {
                warnings.push("Pretrain checkpoint built as an image model: its ResNet encoder (SVR pretraining) + decoder.0".into());
                vec![encoder_block("encoder.", &d), head_block("deform1", "decoder.0", 3, &d)]
            } else {
                config.encoder = EncoderKind::PointNet;
                config.name = "tmnet-ae".into();
                let mut b = pointnet_blocks(&d);
                b.push(head_block("deform1", "decoder.0", 3, &d));
                b
            }
        }
        Layout::SvrTmnet { stages_present, untrained, absent } => {
            if o.target == Target::Ae {
                ibail!(InvalidOptions, "an SVR_TMNet checkpoint has no point-cloud encoder: it cannot become a tmnet-ae model");
            }
            let stages = match o.stages {
                Some(s) => {
                    let need: Vec<&str> = HEADS.iter().filter(|h| h.3 <= s).map(|h| h.1).collect();
                    let missing: Vec<String> = need.iter().filter(|n| absent.iter().any(|a| a == *n)).map(|n| n.to_string()).collect();
                    if !missing.is_empty() {
                        ibail!(MissingKey, "a stage-{} model needs {} which the checkpoint lacks", s, heads_listing(&missing));
                    }
                    let bad: Vec<String> = need.iter().filter(|n| untrained.iter().any(|a| a == *n)).map(|n| n.to_string()).collect();
                    if !bad.is_empty() {
                        if !o.force {
                            ibail!(
                                Untrained,
                                "a stage-{} model needs {} but they are untrained (batch norms at their initial state, num_batches_tracked 0); \
                                 build fewer stages (the checkpoint has {} trained) or force",
                                s,
                                heads_listing(&bad),
                                stages_present
                            );
                        }
                        warnings.push(format!("{} look untrained; built anyway (force)", heads_listing(&bad)));
                    }
                    s
                }
                None => {
                    let beyond: Vec<String> = untrained.clone();
                    if !beyond.is_empty() {
                        if *stages_present == 0 {
                            ibail!(Untrained, "{} are untrained, including stage 1: nothing to build (force with an explicit stage count to build anyway)", heads_listing(&beyond));
                        }
                        ibail!(
                            Untrained,
                            "{} are untrained (batch norms at their initial state, num_batches_tracked 0): this looks like a subnet-{} checkpoint; \
                             ask for {} stage(s) (--stages {}) to build a stage-{} model",
                            heads_listing(&beyond),
                            stages_present,
                            stages_present,
                            stages_present,
                            stages_present
                        );
                    }
                    if *stages_present == 0 {
                        ibail!(MissingKey, "stage 1 is incomplete: {} absent", heads_listing(absent));
                    }
                    if *stages_present < 3 {
                        warnings.push(format!("{} absent: building a stage-{} model", heads_listing(absent), stages_present));
                    }
                    *stages_present
                }
            };
            config.stages = stages;
            let mut b = vec![encoder_block("encoder.", &d)];
            for (canon, src, k, stage) in HEADS {
                if stage <= stages {
                    b.push(head_block(canon, src, k, &d));
                }
            }
            b
        }
    };
    if let Some(n) = &o.name {
        config.name = n.clone();
    }
    config.validate().map_err(ImportError::from)?;
    Ok(Plan { blocks, config, warnings })
}

fn unreachable_compact() -> Result<Vec<Block>> {
    ibail!(UnknownLayout, "internal: canonical layouts are converted by convert_compact")
}

/// Encode metadata as typed JSON (f32 as raw bits, so it round-trips exactly).
pub(crate) fn metadata_to_json(m: &Metadata) -> String {
    let items: Vec<Json> = m
        .entries()
        .iter()
        .map(|(k, v)| {
            let (t, val) = match v {
                MetaValue::U32(x) => ("u32", Json::from(*x)),
                MetaValue::F32(x) => ("f32", Json::from(x.to_bits())),
                MetaValue::Str(s) => ("str", Json::from(s.as_str())),
                MetaValue::U32s(a) => ("u32s", Json::from(a.clone())),
                MetaValue::F32s(a) => ("f32s", Json::from(a.iter().map(|x| x.to_bits()).collect::<Vec<_>>())),
            };
            Json::Array(vec![Json::from(k.as_str()), Json::from(t), val])
        })
        .collect();
    Json::Array(items).to_string()
}

pub(crate) fn metadata_from_json(s: &str) -> Result<Metadata> {
    let bad = || ierr!(Format, "safetensors __metadata__ '{}' is malformed", meta_keys::METADATA);
    let j: Json = serde_json::from_str(s).map_err(|_| bad())?;
    let mut m = Metadata::new();
    for e in j.as_array().ok_or_else(bad)? {
        let a = e.as_array().filter(|a| a.len() == 3).ok_or_else(bad)?;
        let k = a[0].as_str().ok_or_else(bad)?;
        let u32_of = |x: &Json| x.as_u64().and_then(|v| u32::try_from(v).ok()).ok_or_else(bad);
        let arr = |x: &Json| -> Result<Vec<u32>> { x.as_array().ok_or_else(bad)?.iter().map(u32_of).collect() };
        let v = match a[1].as_str().ok_or_else(bad)? {
            "u32" => MetaValue::U32(u32_of(&a[2])?),
            "f32" => MetaValue::F32(f32::from_bits(u32_of(&a[2])?)),
            "str" => MetaValue::Str(a[2].as_str().ok_or_else(bad)?.into()),
            "u32s" => MetaValue::U32s(arr(&a[2])?),
            "f32s" => MetaValue::F32s(arr(&a[2])?.into_iter().map(f32::from_bits).collect()),
            _ => return Err(bad()),
        };
        m.set(k, v);
    }
    Ok(m)
}

fn dtype_from_name(s: &str) -> Option<DType> {
    Some(match s {
        "f32" => DType::F32,
        "f16" => DType::F16,
        "bf16" => DType::BF16,
        "i8" => DType::I8,
        "u32" => DType::U32,
        "i64" => DType::I64,
        _ => return None,
    })
}

/// The recorded tensor order and dtypes of a tmnet-lite export.
fn recorded_tensors(sd: &StateDict) -> Result<Option<Vec<(String, DType)>>> {
    let Some(s) = sd.meta(meta_keys::TENSORS) else { return Ok(None) };
    let bad = || ierr!(Format, "safetensors __metadata__ '{}' is malformed", meta_keys::TENSORS);
    let j: Json = serde_json::from_str(s).map_err(|_| bad())?;
    let mut out = Vec::new();
    for e in j.as_array().ok_or_else(bad)? {
        let a = e.as_array().filter(|a| a.len() == 2).ok_or_else(bad)?;
        let name = a[0].as_str().ok_or_else(bad)?;
        let dt = a[1].as_str().and_then(dtype_from_name).ok_or_else(bad)?;
        out.push((name.to_owned(), dt));
    }
    Ok(Some(out))
}

/// Raw pass-through tensors (the embedded template and the like).
fn passthrough(sd: &StateDict) -> Vec<(String, Tensor)> {
    sd.tensors.iter().filter(|(n, _)| n.starts_with("template.")).cloned().collect()
}

pub(crate) enum Item {
    Float(Out),
    Raw(String, Tensor),
}

impl Item {
    fn name(&self) -> &str {
        match self {
            Item::Float(o) => &o.name,
            Item::Raw(n, _) => n,
        }
    }
}

pub(crate) fn write_items(items: Vec<Item>, meta: &Metadata, dtype_of: &dyn Fn(&str, usize) -> DType) -> Result<(Vec<u8>, Vec<TensorReport>)> {
    let mut w = WeightsWriter::new();
    w.meta_all(meta);
    let mut exact: HashMap<String, (Vec<f64>, Vec<String>)> = HashMap::new();
    for it in items {
        match it {
            Item::Float(o) => {
                let dt = dtype_of(&o.name, o.shape.len());
                let v32: Vec<f32> = o.values.iter().map(|&x| x as f32).collect();
                if let Some(i) = v32.iter().position(|x| !x.is_finite()) {
                    ibail!(Invalid, "tensor '{}' (from {}): element {} is {} after folding", o.name, o.sources.join(", "), i, v32[i]);
                }
                match dt {
                    DType::I8 => {
                        w.i8_per_channel(&o.name, &o.shape, &v32)?;
                    }
                    DType::F32 | DType::F16 | DType::BF16 => {
                        w.f32(&o.name, &o.shape, &v32, dt)?;
                    }
                    other => ibail!(InvalidOptions, "tensor '{}': cannot store floats as {}", o.name, other.name()),
                }
                exact.insert(o.name, (o.values, o.sources));
            }
            Item::Raw(n, t) => {
                let dt = t.dtype.to_compact().ok_or_else(|| ierr!(Unsupported, "tensor '{}': dtype {} has no compact equivalent", n, t.dtype.name()))?;
                w.raw(&n, dt, &t.shape, t.data)?;
            }
        }
    }
    let bytes = w.to_bytes();
    let parsed = Weights::from_bytes(&bytes)?;
    ModelConfig::from_metadata(parsed.metadata())?;
    let mut reports = Vec::new();
    for info in parsed.tensors() {
        let (max_abs, err, sources) = match exact.get(&info.name) {
            Some((vals, src)) => {
                let got = parsed.f32(&info.name, &info.shape)?;
                let mut e = 0f64;
                let mut m = 0f64;
                for (&g, &x) in got.iter().zip(vals) {
                    e = e.max((g as f64 - x).abs());
                    m = m.max(x.abs());
                }
                (m, e, src.clone())
            }
            None => (0.0, 0.0, Vec::new()),
        };
        reports.push(TensorReport { name: info.name.clone(), dtype: info.dtype, shape: info.shape.clone(), bytes: info.len, max_abs, max_abs_err: err, sources });
    }
    Ok((bytes, reports))
}

/// Default storage type for `name` given a requested float type: int8 only for weights of rank >= 2
/// (biases stay f32).
pub(crate) fn requested(o: &ConvertOptions, dtype: DType, name: &str, rank: usize) -> DType {
    if dtype != DType::I8 {
        return dtype;
    }
    if !(name.ends_with(".weight") && rank >= 2) {
        return DType::F32;
    }
    let head_l1 = name.ends_with(".l1.weight") && tmnet_lite::config::names::HEADS.iter().any(|h| name.starts_with(&format!("{h}.")));
    match o.i8_head_l1 {
        Some(d) if head_l1 => d,
        _ => DType::I8,
    }
}

pub(crate) fn check_requested(o: &ConvertOptions) -> Result<()> {
    if let Some(d) = o.dtype {
        if !matches!(d, DType::F32 | DType::F16 | DType::BF16 | DType::I8) {
            ibail!(InvalidOptions, "cannot store weights as {} (choose f32, f16, bf16 or i8)", d.name());
        }
    }
    if let Some(d) = o.i8_head_l1 {
        if !matches!(d, DType::F32 | DType::F16 | DType::BF16 | DType::I8) {
            ibail!(InvalidOptions, "cannot store the heads' first layers as {} (choose f32, f16, bf16 or i8)", d.name());
        }
    }
    if !(o.eps.is_finite() && o.eps > 0.0 && o.eps < 1.0) {
        ibail!(InvalidOptions, "batch-norm eps {} must be in (0, 1)", o.eps);
    }
    Ok(())
}

/// Convert a state dict to a compact weights file.
///
/// Detects the layout, checks every key it needs (refusing with all problems at once), folds batch
/// norm (`opts.eps`), stores each tensor as asked, writes `ModelConfig::to_metadata` plus `source`
/// and `name`, then reads the file back with the core reader and reports each tensor's largest
/// absolute error against the exact f64 value.
pub fn convert(sd: &StateDict, opts: &ConvertOptions) -> Result<(Vec<u8>, ConvertReport)> {
    check_requested(opts)?;
    let layout = detect_layout(sd);
    if layout == Layout::Compact {
        return convert_compact(sd, opts, layout);
    }
    let plan = plan(sd, &layout, opts)?;
    let mut problems = Vec::new();
    let used = check_keys(sd, &plan.blocks, &mut problems);
    if problems.iter().any(|p| p.severity == Severity::Error) {
        report_unused(sd, &used, &mut problems);
        return Err(ImportError::invalid(problems));
    }
    report_unused(sd, &used, &mut problems);
    let mut items = Vec::new();
    for b in &plan.blocks {
        for l in &b.layers {
            for out in fold_layer(sd, l, opts.eps)? {
                items.push(Item::Float(out));
            }
        }
    }
    for (n, t) in passthrough(sd) {
        items.push(Item::Raw(n, t));
    }

    // Metadata: restored from a tmnet-lite export, else built from the configuration.
    let mut config = plan.config.clone();
    let recorded_meta = match sd.meta(meta_keys::METADATA) {
        Some(s) => Some(metadata_from_json(s)?),
        None => None,
    };
    let meta = match recorded_meta {
        Some(mut m) => {
            if let Some(n) = &opts.name {
                m.set("name", MetaValue::Str(n.clone()));
            }
            if let Some(s) = opts.input_size {
                m.set("input_size", MetaValue::U32(s as u32));
            }
            if m.u32("stages") != Some(config.stages as u32) {
                m.set("stages", MetaValue::U32(config.stages as u32));
            }
            config = ModelConfig::from_metadata(&m)?;
            m
        }
        None => {
            let mut m = config.to_metadata();
            let src = match &opts.source {
                Some(s) => format!("{s}: "),
                None => String::new(),
            };
            m.set(
                "source",
                MetaValue::Str(format!("{src}{} state_dict, {} layout, BN folded (eps {:e})", sd.format.as_str(), layout.name(), opts.eps)),
            );
            if layout == Layout::TorchvisionResnet18 {
                m.set("description", MetaValue::Str("encoder only (torchvision resnet18): no heads".into()));
            }
            m
        }
    };

    // Order and dtypes: recorded ones when present.
    let recorded = recorded_tensors(sd)?;
    if let Some(rec) = &recorded {
        let pos: HashMap<&str, usize> = rec.iter().enumerate().map(|(i, (n, _))| (n.as_str(), i)).collect();
        items.sort_by_key(|it| pos.get(it.name()).copied().unwrap_or(usize::MAX));
    }
    let rec_dt: HashMap<String, DType> = recorded.unwrap_or_default().into_iter().collect();
    let dtype_of = |name: &str, rank: usize| match opts.dtype {
        Some(d) => requested(opts, d, name, rank),
        None => rec_dt.get(name).copied().unwrap_or(DType::F32),
    };
    let (bytes, tensors) = write_items(items, &meta, &dtype_of)?;
    let mut notes: Vec<String> = problems.iter().filter(|p| p.severity != Severity::Error).map(|p| p.to_string()).collect();
    notes.extend(sd.notes.iter().cloned());
    Ok((bytes, ConvertReport { layout, config, tensors, warnings: plan.warnings, notes }))
}

/// Re-encode a state dict that already has canonical names (a compact file, or safetensors with
/// canonical names): change dtypes, drop stages, rename.
fn convert_compact(sd: &StateDict, opts: &ConvertOptions, layout: Layout) -> Result<(Vec<u8>, ConvertReport)> {
    let mut meta = match (&sd.compact_metadata, sd.meta(meta_keys::METADATA)) {
        (Some(m), _) => m.clone(),
        (None, Some(s)) => metadata_from_json(s)?,
        (None, None) => infer_compact_metadata(sd)?,
    };
    let mut config = ModelConfig::from_metadata(&meta)?;
    let mut warnings = Vec::new();
    if let Some(s) = opts.stages {
        if !(1..=3).contains(&s) {
            ibail!(InvalidOptions, "stages {} is out of range 1..=3", s);
        }
        if s > config.stages {
            ibail!(MissingKey, "the file has {} stage(s); {} were asked for", config.stages, s);
        }
        if s < config.stages {
            warnings.push(format!("dropping stages {}..={}", s + 1, config.stages));
        }
        config.stages = s;
        meta.set("stages", MetaValue::U32(s as u32));
    }
    if let Some(n) = &opts.name {
        meta.set("name", MetaValue::Str(n.clone()));
    }
    if let Some(s) = opts.input_size {
        meta.set("input_size", MetaValue::U32(s as u32));
    }
    let problems = verify_compact(sd);
    if problems.iter().any(|p| p.severity == Severity::Error) {
        return Err(ImportError::invalid(problems));
    }
    let dropped_head = |name: &str| HEADS.iter().any(|h| h.3 > config.stages && name.starts_with(&format!("{}.", h.0)));
    let is_i8 = |name: &str| sd.get(name).is_some_and(|t| t.dtype == TensorDType::I8);
    let mut items = Vec::new();
    for (name, t) in &sd.tensors {
        if dropped_head(name) {
            continue;
        }
        if let Some(base) = name.strip_suffix(".scale") {
            if is_i8(base) {
                if opts.dtype.is_none() {
                    items.push(Item::Raw(name.clone(), t.clone()));
                }
                continue;
            }
        }
        let values = match t.dtype {
            TensorDType::I8 => {
                let s = sd.get(&format!("{name}.scale")).and_then(|s| s.to_f64()).ok_or_else(|| ierr!(MissingKey, "int8 tensor '{}' has no '{}.scale'", name, name))?;
                let rows = t.shape.first().copied().unwrap_or(1).max(1);
                if s.len() != rows {
                    ibail!(ShapeMismatch, "'{}.scale' has {} entries for {} rows", name, s.len(), rows);
                }
                let per = (t.numel() / rows).max(1);
                Some(t.data.iter().enumerate().map(|(i, &q)| (q as i8 as f32 * s[i / per] as f32) as f64).collect::<Vec<f64>>())
            }
            _ => t.to_f64(),
        };
        match (values, opts.dtype) {
            (Some(v), Some(_)) => items.push(Item::Float(Out { name: name.clone(), shape: t.shape.clone(), values: v, sources: vec![name.clone()] })),
            _ => items.push(Item::Raw(name.clone(), t.clone())),
        }
    }
    let dtype_of = |name: &str, rank: usize| requested(opts, opts.dtype.unwrap_or(DType::F32), name, rank);
    let (bytes, tensors) = write_items(items, &meta, &dtype_of)?;
    let config = ModelConfig::from_metadata(&meta)?;
    let notes = problems.iter().map(|p| p.to_string()).chain(sd.notes.iter().cloned()).collect();
    Ok((bytes, ConvertReport { layout, config, tensors, warnings, notes }))
}

/// Metadata for canonical-named tensors that came without any (e.g. hand-made safetensors).
fn infer_compact_metadata(sd: &StateDict) -> Result<Metadata> {
    let mut c = ModelConfig::authors_svr();
    if sd.contains("pointnet.conv1.weight") {
        c.encoder = EncoderKind::PointNet;
        c.name = "tmnet-ae".into();
    }
    let fc = if c.encoder == EncoderKind::PointNet { "pointnet.fc.weight" } else { "encoder.fc.weight" };
    if let Some(&l) = sd.get(fc).and_then(|t| t.shape.first()) {
        c.latent = l;
    }
    if let Some(&w) = sd.get("encoder.conv1.weight").and_then(|t| t.shape.first()) {
        c.encoder_width = w;
    }
    let widths: Vec<usize> = (1..=8).map_while(|i| sd.get(&format!("deform1.l{i}.weight")).and_then(|t| t.shape.first().copied())).collect();
    if widths.len() >= 2 {
        c.head_widths = widths[..widths.len() - 1].to_vec();
    }
    c.stages = HEADS.iter().filter(|h| sd.contains(&format!("{}.l1.weight", h.0))).map(|h| h.3).max().unwrap_or(1);
    c.validate()?;
    let mut m = c.to_metadata();
    m.set("source", MetaValue::Str(format!("{} with canonical names, no metadata (configuration inferred from shapes)", sd.format.as_str())));
    Ok(m)
}

/// The canonical layers a compact configuration implies, with their compact names.
pub(crate) fn compact_blocks(sd: &StateDict, config: &ModelConfig) -> Vec<Block> {
    let shape0 = |k: &str, a: usize| sd.get(k).and_then(|t| t.shape.get(a).copied()).map(|d| d.min(1 << 24));
    let d = Dims {
        in_ch: shape0("encoder.conv1.weight", 1).unwrap_or(3),
        // The metadata's width (files written before `encoder_width` existed: the stem's channels).
        width: match compact_meta(sd).and_then(|m| m.u32("encoder_width")) {
            Some(_) => config.encoder_width,
            None => shape0("encoder.conv1.weight", 0).unwrap_or(config.encoder_width),
        },
        latent: config.latent,
        head: config.head_widths.clone(),
        point: [
            shape0("pointnet.conv1.weight", 0).unwrap_or(64),
            shape0("pointnet.conv2.weight", 0).unwrap_or(128),
            shape0("pointnet.conv3.weight", 0).unwrap_or(1024),
        ],
    };
    let mut blocks = match config.encoder {
        EncoderKind::ResNet18 => vec![encoder_block("encoder.", &d)],
        EncoderKind::PointNet => pointnet_blocks(&d),
    };
    for (canon, src, k, stage) in HEADS {
        if stage <= config.stages && (canon != "estimate1" || sd.contains("estimate1.l1.weight")) {
            let point_dim = if canon.starts_with("estimate") { config.estimator_input.point_dim() } else { 3 };
            blocks.push(crate::layout::head_block_with_input(canon, src, k, &d, point_dim));
        }
    }
    blocks
}

fn compact_meta(sd: &StateDict) -> Option<Metadata> {
    match (&sd.compact_metadata, sd.meta(meta_keys::METADATA)) {
        (Some(m), _) => Some(m.clone()),
        (None, Some(s)) => metadata_from_json(s).ok(),
        (None, None) => None,
    }
}

/// Verify canonical-named tensors against their metadata's configuration.
pub(crate) fn verify_compact(sd: &StateDict) -> Vec<Problem> {
    let mut problems = Vec::new();
    let meta = match (&sd.compact_metadata, sd.meta(meta_keys::METADATA)) {
        (Some(m), _) => Ok(m.clone()),
        (None, Some(s)) => metadata_from_json(s),
        (None, None) => infer_compact_metadata(sd),
    };
    let config = match meta.and_then(|m| ModelConfig::from_metadata(&m).map_err(ImportError::from)) {
        Ok(c) => c,
        Err(e) => {
            problems.push(Problem::error(None, e.to_string()));
            return problems;
        }
    };
    let mut used = std::collections::HashSet::new();
    for b in compact_blocks(sd, &config) {
        for l in &b.layers {
            for (name, shape) in [(format!("{}.weight", l.canon), l.compact_shape()), (format!("{}.bias", l.canon), vec![l.out()])] {
                used.insert(name.clone());
                match sd.get(&name) {
                    None => problems.push(Problem::error(Some(&name), format!("missing (expected shape {})", crate::tensor::shape_string(&shape)))),
                    Some(t) if t.shape != shape => problems.push(Problem::error(
                        Some(&name),
                        format!("shape {} but the configuration needs {}", t.shape_string(), crate::tensor::shape_string(&shape)),
                    )),
                    Some(t) if t.dtype == TensorDType::I8 => {
                        let sn = format!("{name}.scale");
                        used.insert(sn.clone());
                        match sd.get(&sn) {
                            Some(s) if s.shape == [shape[0]] && s.dtype.is_float() => {}
                            _ => problems.push(Problem::error(Some(&sn), format!("int8 tensor needs f32 scales of shape {}", shape[0]))),
                        }
                    }
                    Some(t) if !t.dtype.is_float() => problems.push(Problem::error(Some(&name), format!("dtype {} is not floating point", t.dtype.name()))),
                    Some(t) => {
                        if let Some(i) = t.to_f64().and_then(|v| v.iter().position(|x| !x.is_finite())) {
                            problems.push(Problem::error(Some(&name), format!("element {i} is not finite")));
                        }
                    }
                }
            }
        }
    }
    for (k, _) in &sd.tensors {
        let dropped = HEADS.iter().any(|h| h.3 > config.stages && k.starts_with(&format!("{}.", h.0)));
        if !used.contains(k) && !k.starts_with("template.") && !dropped && !k.ends_with(".scale") {
            problems.push(Problem::warning(Some(k), "unexpected tensor (kept as is)"));
        }
    }
    problems
}
