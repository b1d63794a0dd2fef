//! Which network a state dict holds, and the key map from its (PyTorch) names to the compact
//! format's canonical, batch-norm-folded names.
//!
//! One table ([`LayerMap`]) drives verification (the keys and shapes expected), conversion (what
//! is folded into what) and export (the inverse).

use std::collections::HashSet;

use tmnet_lite::config::names;

use crate::error::Problem;
use crate::tensor::{shape_string, StateDict, TensorDType};

/// The five heads: (canonical name, authors' module prefix, output width, stage).
pub const HEADS: [(&str, &str, usize, usize); 5] = [
    ("deform1", "decoder.0", 3, 1),
    ("estimate1", "estimate", 1, 1),
    ("deform2", "decoder2.0", 3, 2),
    ("estimate2", "estimate2", 1, 2),
    ("refine", "refine", 2, 3),
];

/// The authors' prefix of a canonical head name.
pub fn head_source(canon: &str) -> Option<&'static str> {
    HEADS.iter().find(|h| h.0 == canon).map(|h| h.1)
}

/// What a state dict is.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum Layout {
    /// The authors' `SVR_TMNet` (`encoder.*`, `decoder.0.*`, `estimate.*`, `decoder2.0.*`,
    /// `estimate2.*`, `refine.*`), full or partial.
    SvrTmnet {
        /// Stages whose heads are all present and trained (0..=3): a subnet-1 checkpoint gives 1.
        stages_present: usize,
        /// Heads (authors' prefixes) whose keys are present but whose batch norms were never
        /// trained (running stats at their initial values, `num_batches_tracked` 0).
        untrained: Vec<String>,
        /// Heads (authors' prefixes) with no keys at all.
        absent: Vec<String>,
    },
    /// AtlasNet v1 `SVR_AtlasNet_SPHERE`: `encoder.*` + `decoder.0.*` only (a stage-1-only model).
    AtlasNetSphere,
    /// torchvision `resnet18`: `conv1`, `bn1`, `layer1..4`, `fc` without a prefix (encoder only).
    TorchvisionResnet18,
    /// The authors' `Pretrain` autoencoder: `pc_encoder.*` (PointNet) + `encoder.*` + `decoder.0.*`.
    PretrainAE,
    /// Already in tmnet-lite's canonical names (a compact file, or safetensors written with them).
    Compact,
    /// Our trainer's checkpoint (`tmnet-lite-train`, burn names: `encoder.fc_w`, `heads.<h>.*`);
    /// converted with the run's `config.json` by [`crate::convert_trainer`].
    Trainer,
    /// Nothing recognizable.
    Unknown {
        /// Why, with a few of the keys.
        reason: String,
    },
}

impl Layout {
    /// A short, stable name.
    pub fn name(&self) -> &'static str {
        match self {
            Layout::SvrTmnet { .. } => "svr-tmnet",
            Layout::AtlasNetSphere => "atlasnet-sphere",
            Layout::TorchvisionResnet18 => "torchvision-resnet18",
            Layout::PretrainAE => "pretrain-ae",
            Layout::Compact => "tmnet-lite-canonical",
            Layout::Trainer => "tmnet-lite-train",
            Layout::Unknown { .. } => "unknown",
        }
    }
}

/// Decide which network `sd` holds.
pub fn detect_layout(sd: &StateDict) -> Layout {
    if sd.format == crate::SourceFormat::Burnpack || (sd.contains("encoder.fc_w") && sd.has_prefix("heads.")) {
        return Layout::Trainer;
    }
    if sd.compact_metadata.is_some()
        || sd.contains("encoder.conv1.bias")
        || sd.contains("deform1.l1.weight")
        || sd.contains("pointnet.conv1.weight")
    {
        return Layout::Compact;
    }
    if sd.has_prefix("pc_encoder.") {
        return Layout::PretrainAE;
    }
    if sd.contains("conv1.weight") && sd.has_prefix("layer1.") && !sd.has_prefix("encoder.") {
        return Layout::TorchvisionResnet18;
    }
    let any_head = |p: &str| sd.has_prefix(&format!("{p}."));
    if sd.has_prefix("encoder.") || any_head("decoder.0") {
        if sd.has_prefix("decoder.1.") {
            return Layout::Unknown {
                reason: "AtlasNet with several patch decoders (decoder.1.* present): only the single-sphere model maps to TMNet".into(),
            };
        }
        let others = ["estimate", "decoder2.0", "estimate2", "refine"];
        if !others.iter().any(|p| any_head(p)) {
            return Layout::AtlasNetSphere;
        }
        let hidden = hidden_layers(sd, "decoder.0");
        let mut untrained = Vec::new();
        let mut absent = Vec::new();
        for (_, src, _, _) in HEADS {
            if !any_head(src) {
                absent.push(src.to_string());
            } else if head_untrained(sd, src, hidden) {
                untrained.push(src.to_string());
            }
        }
        let ok = |src: &str| !absent.iter().any(|a| a == src) && !untrained.iter().any(|a| a == src);
        let mut stages_present = 0;
        for stage in 1..=3 {
            if HEADS.iter().filter(|h| h.3 == stage).all(|h| ok(h.1)) {
                stages_present = stage;
            } else {
                break;
            }
        }
        return Layout::SvrTmnet { stages_present, untrained, absent };
    }
    let sample: Vec<&str> = sd.tensors.iter().take(6).map(|(n, _)| n.as_str()).collect();
    Layout::Unknown {
        reason: format!(
            "keys match no known layout (SVR_TMNet, AtlasNet sphere, torchvision resnet18, Pretrain AE, tmnet-lite); first keys: {}",
            sample.join(", ")
        ),
    }
}

/// Number of hidden (batch-normed) layers of a head: how many `bn<i>` exist (3 for the authors').
pub(crate) fn hidden_layers(sd: &StateDict, src: &str) -> usize {
    let n = (1..=8).take_while(|i| sd.contains(&format!("{src}.bn{i}.weight")) || sd.contains(&format!("{src}.bn{i}.running_mean"))).count();
    if n == 0 {
        3
    } else {
        n
    }
}

/// A batch norm at its initial state: running mean 0, running var 1, never updated.
fn bn_at_init(sd: &StateDict, bn: &str) -> Option<bool> {
    let mean = sd.get(&format!("{bn}.running_mean"))?.to_f64()?;
    let var = sd.get(&format!("{bn}.running_var"))?.to_f64()?;
    let nbt_zero = match sd.get(&format!("{bn}.num_batches_tracked")) {
        Some(t) => t.to_i64().is_some_and(|v| v.iter().all(|&x| x == 0)),
        None => true,
    };
    Some(nbt_zero && mean.iter().all(|&m| m == 0.0) && var.iter().all(|&v| v == 1.0))
}

/// Whether every batch norm of the head under `src` is at its initial state.
pub(crate) fn head_untrained(sd: &StateDict, src: &str, hidden: usize) -> bool {
    let states: Vec<Option<bool>> = (1..=hidden).map(|i| bn_at_init(sd, &format!("{src}.bn{i}"))).collect();
    !states.is_empty() && states.iter().all(|s| *s == Some(true))
}

/// Sizes of the network, inferred from the tensors.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Dims {
    /// Input channels of the image encoder (3).
    pub in_ch: usize,
    /// ResNet base width (64 in the authors' model; layers are w, 2w, 4w, 8w).
    pub width: usize,
    /// Latent size (1024).
    pub latent: usize,
    /// Hidden widths of every head ([1027, 513, 256]).
    pub head: Vec<usize>,
    /// PointNet widths ([64, 128, 1024]).
    pub point: [usize; 3],
}

/// A dimension of `key`, capped so that widths derived from it cannot overflow (a crafted shape with
/// a zero dimension may declare huge others); a mismatch is then reported as a shape problem.
fn dim(sd: &StateDict, key: &str, axis: usize) -> Option<usize> {
    sd.get(key).and_then(|t| t.shape.get(axis).copied()).map(|d| d.min(1 << 24))
}

impl Dims {
    /// Infer sizes from `sd`, whose encoder keys start with `enc` ("encoder." or "" for torchvision).
    pub fn infer(sd: &StateDict, enc: &str) -> Dims {
        let width = dim(sd, &format!("{enc}conv1.weight"), 0).unwrap_or(64);
        let in_ch = dim(sd, &format!("{enc}conv1.weight"), 1).unwrap_or(3);
        let head_src = HEADS.iter().map(|h| h.1).find(|p| sd.contains(&format!("{p}.conv1.weight")));
        let latent = dim(sd, &format!("{enc}fc.weight"), 0)
            .or_else(|| dim(sd, "pc_encoder.1.weight", 0))
            .or_else(|| head_src.and_then(|p| dim(sd, &format!("{p}.conv1.weight"), 1)).map(|c| c.saturating_sub(3)))
            .unwrap_or(1024);
        let head = match head_src {
            Some(p) => {
                let n = hidden_layers(sd, p);
                let rule = authors_head(latent, n);
                (1..=n).map(|i| dim(sd, &format!("{p}.conv{i}.weight"), 0).unwrap_or(rule[i - 1])).collect()
            }
            None => authors_head(latent, 3),
        };
        let p = |i: usize, d: usize| dim(sd, &format!("pc_encoder.0.conv{i}.weight"), 0).unwrap_or(d);
        Dims { in_ch, width, latent, head, point: [p(1, 64), p(2, 128), p(3, 1024)] }
    }
}

/// The authors' head widths: C, C/2, C/4 with C = 3 + latent (extended by halving).
pub fn authors_head(latent: usize, n: usize) -> Vec<usize> {
    let c = 3 + latent;
    (0..n).map(|i| (c >> i).max(1)).collect()
}

/// One canonical (folded) layer and the source keys it is made from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LayerMap {
    /// Canonical prefix: `<canon>.weight`, `<canon>.bias` in the compact file.
    pub canon: String,
    /// Source module prefix of the conv / linear (`<conv>.weight`, `<conv>.bias`).
    pub conv: String,
    /// Whether the source conv has a bias.
    pub conv_bias: bool,
    /// Source batch-norm prefix folded into it.
    pub bn: Option<String>,
    /// Source weight shape ([out, in, kh, kw], [out, in, 1] or [out, in]).
    pub weight_shape: Vec<usize>,
    /// Whether the compact weight drops the trailing 1 (Conv1d [out, in, 1] -> [out, in]).
    pub squeeze: bool,
}

impl LayerMap {
    /// Output channels.
    pub fn out(&self) -> usize {
        self.weight_shape[0]
    }
    /// The compact weight shape.
    pub fn compact_shape(&self) -> Vec<usize> {
        if self.squeeze {
            self.weight_shape[..self.weight_shape.len() - 1].to_vec()
        } else {
            self.weight_shape.clone()
        }
    }
    /// Every source key with its expected shape; `num_batches_tracked` last and marked optional.
    pub fn source_keys(&self) -> Vec<(String, Vec<usize>, bool)> {
        let mut v = vec![(format!("{}.weight", self.conv), self.weight_shape.clone(), false)];
        if self.conv_bias {
            v.push((format!("{}.bias", self.conv), vec![self.out()], false));
        }
        if let Some(bn) = &self.bn {
            for p in ["weight", "bias", "running_mean", "running_var"] {
                v.push((format!("{bn}.{p}"), vec![self.out()], false));
            }
            v.push((format!("{bn}.num_batches_tracked"), vec![], true));
        }
        v
    }
}

/// Layers in the order their source module registers them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Block {
    /// The layers.
    pub layers: Vec<LayerMap>,
    /// Whether the source lists every conv before every batch norm (the heads and PointNet do;
    /// the ResNet interleaves them).
    pub convs_first: bool,
}

/// The ResNet-18 encoder. `src` is the source prefix ("encoder." or "" for torchvision).
pub fn encoder_block(src: &str, d: &Dims) -> Block {
    let w = d.width;
    let mut l = vec![LayerMap {
        canon: "encoder.conv1".into(),
        conv: format!("{src}conv1"),
        conv_bias: false,
        bn: Some(format!("{src}bn1")),
        weight_shape: vec![w, d.in_ch, 7, 7],
        squeeze: false,
    }];
    for layer in 1..=4usize {
        let planes = w << (layer - 1);
        let inplanes = if layer == 1 { w } else { planes / 2 };
        for block in 0..2usize {
            let cin = if block == 0 { inplanes } else { planes };
            for conv in 1..=2usize {
                let canon = names::encoder_block_conv(layer, block, conv);
                l.push(LayerMap {
                    conv: format!("{src}layer{layer}.{block}.conv{conv}"),
                    bn: Some(format!("{src}layer{layer}.{block}.bn{conv}")),
                    canon,
                    conv_bias: false,
                    weight_shape: vec![planes, if conv == 1 { cin } else { planes }, 3, 3],
                    squeeze: false,
                });
            }
            if block == 0 && layer > 1 {
                l.push(LayerMap {
                    canon: names::encoder_downsample(layer),
                    conv: format!("{src}layer{layer}.0.downsample.0"),
                    conv_bias: false,
                    bn: Some(format!("{src}layer{layer}.0.downsample.1")),
                    weight_shape: vec![planes, inplanes, 1, 1],
                    squeeze: false,
                });
            }
        }
    }
    l.push(LayerMap {
        canon: "encoder.fc".into(),
        conv: format!("{src}fc"),
        conv_bias: true,
        bn: None,
        weight_shape: vec![d.latent, 8 * w],
        squeeze: false,
    });
    Block { layers: l, convs_first: false }
}

/// One head (`canon` e.g. "deform1", `src` e.g. "decoder.0", `k` output width).
pub fn head_block(canon: &str, src: &str, k: usize, d: &Dims) -> Block {
    head_block_with_input(canon, src, k, d, 3)
}

/// [`head_block`] for a head whose per-point input has `point_dim` values before the latent (an
/// estimator with `estimator_input` other than `xyz`: `EstimatorInput::point_dim`).
pub fn head_block_with_input(canon: &str, src: &str, k: usize, d: &Dims, point_dim: usize) -> Block {
    let mut l = Vec::new();
    let mut cin = point_dim + d.latent;
    for (i, &h) in d.head.iter().enumerate() {
        l.push(LayerMap {
            canon: format!("{canon}.l{}", i + 1),
            conv: format!("{src}.conv{}", i + 1),
            conv_bias: true,
            bn: Some(format!("{src}.bn{}", i + 1)),
            weight_shape: vec![h, cin, 1],
            squeeze: true,
        });
        cin = h;
    }
    let n = d.head.len() + 1;
    l.push(LayerMap { canon: format!("{canon}.l{n}"), conv: format!("{src}.conv{n}"), conv_bias: true, bn: None, weight_shape: vec![k, cin, 1], squeeze: true });
    Block { layers: l, convs_first: true }
}

/// The PointNet encoder of the authors' `Pretrain` (`pc_encoder.0` convs + `pc_encoder.1/2` fc+BN).
pub fn pointnet_blocks(d: &Dims) -> Vec<Block> {
    let [p1, p2, p3] = d.point;
    let convs = [(1, p1, 3), (2, p2, p1), (3, p3, p2)]
        .iter()
        .map(|&(i, o, c)| LayerMap {
            canon: format!("pointnet.conv{i}"),
            conv: format!("pc_encoder.0.conv{i}"),
            conv_bias: true,
            bn: Some(format!("pc_encoder.0.bn{i}")),
            weight_shape: vec![o, c, 1],
            squeeze: true,
        })
        .collect();
    let fc = LayerMap {
        canon: "pointnet.fc".into(),
        conv: "pc_encoder.1".into(),
        conv_bias: true,
        bn: Some("pc_encoder.2".into()),
        weight_shape: vec![d.latent, p3],
        squeeze: false,
    };
    vec![Block { layers: convs, convs_first: true }, Block { layers: vec![fc], convs_first: false }]
}

/// Source keys of `blocks` in the source's state_dict order, with expected shapes and whether optional.
pub fn source_keys(blocks: &[Block]) -> Vec<(String, Vec<usize>, bool)> {
    let mut out = Vec::new();
    for b in blocks {
        if b.convs_first {
            for l in &b.layers {
                out.extend(l.source_keys().into_iter().filter(|(k, _, _)| k.starts_with(&format!("{}.", l.conv))));
            }
            for l in &b.layers {
                out.extend(l.source_keys().into_iter().filter(|(k, _, _)| !k.starts_with(&format!("{}.", l.conv))));
            }
        } else {
            for l in &b.layers {
                out.extend(l.source_keys());
            }
        }
    }
    out
}

/// Check `sd` against the keys `blocks` need: every problem, named by source key.
pub(crate) fn check_keys(sd: &StateDict, blocks: &[Block], problems: &mut Vec<Problem>) -> HashSet<String> {
    let mut used = HashSet::new();
    for (key, shape, optional) in source_keys(blocks) {
        used.insert(key.clone());
        let Some(t) = sd.get(&key) else {
            if !optional {
                problems.push(Problem::error(Some(&key), format!("missing (expected shape {})", shape_string(&shape))));
            }
            continue;
        };
        if optional {
            if t.dtype != TensorDType::I64 || t.numel() != 1 {
                problems.push(Problem::warning(Some(&key), format!("expected an int64 scalar, found {} {}", t.dtype.name(), t.shape_string())));
            }
            continue;
        }
        check_values(&key, t, &shape, "the layout", key.ends_with(".running_var"), problems);
    }
    used
}

/// The checks every floating-point tensor of a conversion gets (the authors' layouts and trainer
/// runs alike): `shape` (which `needs` names in the message), a floating-point dtype, finite
/// values, and no negative element in a batch-norm variance (`is_var`). Pushes the first problem
/// and returns false, or returns true.
pub(crate) fn check_values(key: &str, t: &crate::tensor::Tensor, shape: &[usize], needs: &str, is_var: bool, problems: &mut Vec<Problem>) -> bool {
    if t.shape != shape {
        problems.push(Problem::error(Some(key), format!("shape {} but {needs} needs {}", t.shape_string(), shape_string(shape))));
        return false;
    }
    let Some(v) = t.to_f64() else {
        problems.push(Problem::error(Some(key), format!("dtype {} is not floating point", t.dtype.name())));
        return false;
    };
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        problems.push(Problem::error(Some(key), format!("element {} is {} (not finite)", i, v[i])));
        return false;
    }
    if is_var {
        if let Some(i) = v.iter().position(|&x| x < 0.0) {
            problems.push(Problem::error(Some(key), format!("element {} is negative ({})", i, v[i])));
            return false;
        }
    }
    true
}

/// Report keys that no part of the conversion uses.
pub(crate) fn report_unused(sd: &StateDict, used: &HashSet<String>, problems: &mut Vec<Problem>) {
    let mut stn = 0;
    let mut enc = 0;
    let mut pn = 0;
    let mut unexpected = Vec::new();
    let mut heads = [0usize; 5];
    let head_used: Vec<bool> = HEADS.iter().map(|h| used.iter().any(|u| u.starts_with(&format!("{}.", h.1)))).collect();
    for (k, _) in &sd.tensors {
        if used.contains(k) || k.starts_with("template.") {
            continue;
        }
        let head = HEADS.iter().position(|h| k.starts_with(&format!("{}.", h.1)));
        // A whole head left out (a model with fewer stages) is reported once.
        if let Some(i) = head.filter(|&i| !head_used[i]) {
            heads[i] += 1;
            continue;
        }
        if k.starts_with("pc_encoder.0.stn.") {
            stn += 1;
        } else if k.starts_with("encoder.") && sd.has_prefix("pc_encoder.") {
            enc += 1;
        } else if k.starts_with("pc_encoder.") {
            pn += 1;
        } else {
            unexpected.push(k.clone());
        }
    }
    if stn > 0 {
        problems.push(Problem::note(
            Some("pc_encoder.0.stn.*"),
            format!("{stn} STN keys ignored: the authors build the STN but never use it (PointNetfeat trans=False)"),
        ));
    }
    if enc > 0 {
        problems.push(Problem::note(Some("encoder.*"), format!("{enc} ResNet keys not used by a point-cloud (tmnet-ae) model")));
    }
    if pn > 0 {
        problems.push(Problem::note(Some("pc_encoder.*"), format!("{pn} PointNet keys not used by an image (tmnet-svr) model")));
    }
    for (i, &n) in heads.iter().enumerate() {
        if n > 0 {
            problems.push(Problem::note(Some(&format!("{}.*", HEADS[i].1)), format!("{n} keys not used: head not part of the model built")));
        }
    }
    let shown = 32;
    for k in unexpected.iter().take(shown) {
        problems.push(Problem::warning(Some(k), "unexpected key (ignored)"));
    }
    if unexpected.len() > shown {
        problems.push(Problem::warning(None, format!("... and {} more unexpected keys (ignored)", unexpected.len() - shown)));
    }
}

/// Check every key that a conversion of `sd` would read, and list every problem at once.
///
/// Errors make [`crate::convert`] refuse; warnings (untrained or absent heads, unexpected keys)
/// and notes (shared storages, ignored STN keys) are informational.
pub fn verify(sd: &StateDict) -> Vec<Problem> {
    let mut problems = Vec::new();
    let layout = detect_layout(sd);
    let blocks: Vec<Block> = match &layout {
        Layout::Unknown { reason } => {
            problems.push(Problem::error(None, reason.clone()));
            return problems;
        }
        Layout::Compact => return crate::convert::verify_compact(sd),
        Layout::Trainer => {
            let mut p = crate::trainer::verify_trainer(sd, &crate::trainer::TrainerRun::infer(sd), None);
            p.push(Problem::note(None, "architecture inferred from the tensor shapes (no config.json given)"));
            return p;
        }
        Layout::TorchvisionResnet18 => vec![encoder_block("", &Dims::infer(sd, ""))],
        Layout::AtlasNetSphere => {
            let d = Dims::infer(sd, "encoder.");
            vec![encoder_block("encoder.", &d), head_block("deform1", "decoder.0", 3, &d)]
        }
        Layout::PretrainAE => {
            let d = Dims::infer(sd, "encoder.");
            let mut b = pointnet_blocks(&d);
            b.push(head_block("deform1", "decoder.0", 3, &d));
            if sd.has_prefix("encoder.") {
                b.insert(0, encoder_block("encoder.", &d));
            }
            b
        }
        Layout::SvrTmnet { untrained, absent, .. } => {
            let d = Dims::infer(sd, "encoder.");
            let mut b = vec![encoder_block("encoder.", &d)];
            for (canon, src, k, _) in HEADS {
                if absent.iter().any(|a| a == src) {
                    problems.push(Problem::warning(Some(&format!("{src}.*")), "absent: a model with this head's stage cannot be built"));
                    continue;
                }
                if untrained.iter().any(|a| a == src) {
                    problems.push(Problem::warning(
                        Some(&format!("{src}.*")),
                        "untrained: every batch norm is at its initial state (running mean 0, var 1, num_batches_tracked 0)",
                    ));
                }
                b.push(head_block(canon, src, k, &d));
            }
            b
        }
    };
    let used = check_keys(sd, &blocks, &mut problems);
    report_unused(sd, &used, &mut problems);
    for n in &sd.notes {
        problems.push(Problem::note(None, n.clone()));
    }
    problems.sort_by_key(|p| std::cmp::Reverse(p.severity));
    problems
}
