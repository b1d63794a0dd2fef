//! Deterministic SVR_TMNet weights ("detweights"), bit-identical to `tests/gen/detweights.py`.
//!
//! Normative spec: `tests/gen/README.md`, section "detweights". In short: each state_dict tensor
//! (state_dict order, C order within a tensor) draws `u = next_f64() * 2 - 1` from its own SplitMix64
//! stream seeded with `seed ^ fnv1a64(name)`, computes its value in f64 by the rule of the table below
//! and rounds once to f32.

use crate::rng::{fnv1a64, SplitMix64};

/// The detweights seed used by every committed fixture.
pub const DEFAULT_SEED: u64 = 0x7E57_DE70_0000_0001;
/// Value of every `*.num_batches_tracked` (int64 scalar).
pub const NUM_BATCHES_TRACKED: i64 = 6185;

/// Gain of `encoder.conv1.weight`.
pub const GAIN_STEM: f64 = 4.0;
/// Gain of `encoder.layerL.B.conv2.weight`.
pub const GAIN_BLOCK_CONV2: f64 = 1.2;
/// Gain of `encoder.layerL.0.downsample.0.weight`.
pub const GAIN_DOWNSAMPLE: f64 = 1.2;
/// Gain of `encoder.fc.weight`.
pub const GAIN_FC: f64 = 2.0;
/// Scale (not divided by sqrt(fan_in)) of the xyz input columns `[:, 0..3, :]` of every head's conv1.
pub const XYZ_SCALE: f64 = 4.0;

/// Gain of `encoder.layerL.B.conv1.weight` and of head conv1..conv3 weights: sqrt(6).
pub fn gain_he() -> f64 {
    6.0f64.sqrt()
}

/// The five heads, in state_dict order.
pub const HEADS: [&str; 5] = ["decoder.0", "decoder2.0", "estimate", "estimate2", "refine"];

/// Gain of `<head>.conv4.weight`.
pub fn conv4_gain(head: &str) -> f64 {
    match head {
        "decoder.0" => 0.5,
        "decoder2.0" => 0.25,
        "estimate" | "estimate2" => 1.5,
        "refine" => 0.15,
        _ => panic!("not a head: {head}"),
    }
}

/// Architecture knobs; key names are the same for every configuration.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ArchCfg {
    /// ResNet base width (64 in the original: channels 64/128/256/512).
    pub enc_width: usize,
    /// Latent size (1024 in the original).
    pub latent: usize,
}

impl ArchCfg {
    /// The authors' SVR_TMNet (237 tensors, Appendix A of tmnet-official-code.md).
    pub const FULL: ArchCfg = ArchCfg {
        enc_width: 64,
        latent: 1024,
    };
    /// Small test variant: ResNet widths 16/32/64/128, latent 64, heads 67-33-16.
    pub const SMALL: ArchCfg = ArchCfg {
        enc_width: 16,
        latent: 64,
    };

    /// Head widths (C, C/2, C/4) with C = 3 + latent (the authors' integer division).
    pub fn head_widths(&self) -> [usize; 3] {
        let c = 3 + self.latent;
        [c, c / 2, c / 4]
    }

    /// Preset whose conv4.bias constants apply (see [`conv4_bias_const`]).
    pub fn preset(&self) -> Option<Preset> {
        match (self.enc_width, self.latent) {
            (64, 1024) => Some(Preset::Full),
            (16, 64) => Some(Preset::Small),
            _ => None,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Preset {
    Full,
    Small,
}

/// `<head>.conv4.bias` constants (no RNG use) for a preset; `None` = ordinary bias rule.
pub fn conv4_bias_const(preset: Option<Preset>, head: &str) -> Option<&'static [f64]> {
    match (preset?, head) {
        (Preset::Full, "decoder.0") => Some(&[-1.6, -1.4, -0.1]),
        (Preset::Full, "estimate") => Some(&[-1.5]),
        (Preset::Full, "estimate2") => Some(&[-4.0]),
        (Preset::Small, "decoder.0") => Some(&[0.0, -0.4, 0.0]),
        (Preset::Small, "estimate") => Some(&[-4.25]),
        (Preset::Small, "estimate2") => Some(&[-5.25]),
        _ => None,
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DType {
    F32,
    I64,
}

impl DType {
    /// numpy/torch dtype name ("float32" / "int64").
    pub fn name(&self) -> &'static str {
        match self {
            DType::F32 => "float32",
            DType::I64 => "int64",
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum TensorData {
    F32(Vec<f32>),
    I64(Vec<i64>),
}

#[derive(Clone, Debug, PartialEq)]
pub struct NamedTensor {
    pub name: String,
    pub shape: Vec<usize>,
    pub data: TensorData,
}

impl NamedTensor {
    pub fn dtype(&self) -> DType {
        match self.data {
            TensorData::F32(_) => DType::F32,
            TensorData::I64(_) => DType::I64,
        }
    }

    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }

    /// C-order little-endian bytes (what torch writes as storage data).
    pub fn le_bytes(&self) -> Vec<u8> {
        match &self.data {
            TensorData::F32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            TensorData::I64(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        }
    }

    pub fn as_f32(&self) -> &[f32] {
        match &self.data {
            TensorData::F32(v) => v,
            TensorData::I64(_) => panic!("{} is int64", self.name),
        }
    }
}

/// (name, shape, dtype) of every SVR_TMNet state_dict entry, in state_dict order.
pub fn arch_keys(cfg: &ArchCfg) -> Vec<(String, Vec<usize>, DType)> {
    let mut out: Vec<(String, Vec<usize>, DType)> = Vec::new();
    let w = cfg.enc_width;
    let lat = cfg.latent;
    let head = cfg.head_widths();
    fn bn(out: &mut Vec<(String, Vec<usize>, DType)>, p: &str, c: usize) {
        for s in ["weight", "bias", "running_mean", "running_var"] {
            out.push((format!("{p}.{s}"), vec![c], DType::F32));
        }
        out.push((format!("{p}.num_batches_tracked"), vec![], DType::I64));
    }
    out.push(("encoder.conv1.weight".into(), vec![w, 3, 7, 7], DType::F32));
    bn(&mut out, "encoder.bn1", w);
    let mut inpl = w;
    for (li, planes) in [w, 2 * w, 4 * w, 8 * w].into_iter().enumerate() {
        for b in 0..2 {
            let p = format!("encoder.layer{}.{}", li + 1, b);
            let cin = if b == 0 { inpl } else { planes };
            out.push((
                format!("{p}.conv1.weight"),
                vec![planes, cin, 3, 3],
                DType::F32,
            ));
            bn(&mut out, &format!("{p}.bn1"), planes);
            out.push((
                format!("{p}.conv2.weight"),
                vec![planes, planes, 3, 3],
                DType::F32,
            ));
            bn(&mut out, &format!("{p}.bn2"), planes);
            if b == 0 && li > 0 {
                out.push((
                    format!("{p}.downsample.0.weight"),
                    vec![planes, cin, 1, 1],
                    DType::F32,
                ));
                bn(&mut out, &format!("{p}.downsample.1"), planes);
            }
        }
        inpl = planes;
    }
    out.push(("encoder.fc.weight".into(), vec![lat, 8 * w], DType::F32));
    out.push(("encoder.fc.bias".into(), vec![lat], DType::F32));
    for (h, k) in [
        ("decoder.0", 3),
        ("decoder2.0", 3),
        ("estimate", 1),
        ("estimate2", 1),
        ("refine", 2),
    ] {
        let ins = [head[0], head[0], head[1], head[2]];
        let outs = [head[0], head[1], head[2], k];
        for i in 0..4 {
            out.push((
                format!("{h}.conv{}.weight", i + 1),
                vec![outs[i], ins[i], 1],
                DType::F32,
            ));
            out.push((format!("{h}.conv{}.bias", i + 1), vec![outs[i]], DType::F32));
        }
        for (i, c) in head.iter().enumerate() {
            bn(&mut out, &format!("{h}.bn{}", i + 1), *c);
        }
    }
    out
}

fn head_of(name: &str) -> Option<&'static str> {
    ["decoder.0", "decoder2.0", "estimate2", "estimate", "refine"]
        .into_iter()
        .find(|h| name.len() > h.len() && name.starts_with(h) && name.as_bytes()[h.len()] == b'.')
}

/// `Some(param)` if `name` is a BatchNorm weight/bias/running_mean/running_var.
fn bn_param(name: &str) -> Option<&str> {
    let (module, param) = name.rsplit_once('.')?;
    if !matches!(param, "weight" | "bias" | "running_mean" | "running_var") {
        return None;
    }
    let last = module.rsplit('.').next().unwrap_or(module);
    let is_bn =
        last.len() > 2 && last.starts_with("bn") && last[2..].bytes().all(|b| b.is_ascii_digit());
    let is_ds = module == "downsample.1" || module.ends_with(".downsample.1");
    (is_bn || is_ds).then_some(param)
}

fn encoder_gain(name: &str) -> f64 {
    if name == "encoder.fc.weight" {
        GAIN_FC
    } else if name == "encoder.conv1.weight" {
        GAIN_STEM
    } else if name.ends_with(".downsample.0.weight") {
        GAIN_DOWNSAMPLE
    } else if name.ends_with(".conv2.weight") {
        GAIN_BLOCK_CONV2
    } else if name.ends_with(".conv1.weight") {
        gain_he()
    } else {
        panic!("no encoder gain rule for {name}")
    }
}

fn draws(seed: u64, name: &str, n: usize) -> impl Iterator<Item = f64> {
    let mut rng = SplitMix64::new(seed ^ fnv1a64(name.as_bytes()));
    (0..n).map(move |_| rng.next_f64() * 2.0 - 1.0)
}

/// One tensor per the detweights rules (`preset` selects the conv4.bias constants).
pub fn tensor_for(seed: u64, name: &str, shape: &[usize], preset: Option<Preset>) -> NamedTensor {
    let n: usize = shape.iter().product();
    let mk = |data| NamedTensor {
        name: name.to_string(),
        shape: shape.to_vec(),
        data,
    };
    if name.ends_with(".num_batches_tracked") {
        return mk(TensorData::I64(vec![NUM_BATCHES_TRACKED; n]));
    }
    let f = |g: &dyn Fn(usize, f64) -> f64| -> TensorData {
        TensorData::F32(
            draws(seed, name, n)
                .enumerate()
                .map(|(i, u)| g(i, u) as f32)
                .collect(),
        )
    };
    if let Some(param) = bn_param(name) {
        return mk(match param {
            "weight" => f(&|_, u| 1.0 + 0.2 * u),
            "bias" | "running_mean" => f(&|_, u| 0.1 * u),
            "running_var" => f(&|_, u| 0.75 + 0.25 * u),
            _ => unreachable!(),
        });
    }
    let head = head_of(name);
    if let Some(h) = head {
        if name[h.len()..] == *".conv4.bias" {
            if let Some(c) = conv4_bias_const(preset, h) {
                assert_eq!(c.len(), n, "{name}");
                return mk(TensorData::F32(c.iter().map(|&x| x as f32).collect()));
            }
        }
    }
    if shape.len() >= 2 {
        let fan_in: usize = shape[1..].iter().product();
        let gain = match head {
            None => encoder_gain(name),
            Some(h) if name.ends_with(".conv4.weight") => conv4_gain(h),
            Some(_) => gain_he(),
        };
        let scale = gain / (fan_in as f64).sqrt();
        if head.is_some() && name.ends_with(".conv1.weight") {
            let inner: usize = shape[2..].iter().product();
            let cin = shape[1];
            return mk(f(&|i, u| {
                if (i / inner) % cin < 3 {
                    u * XYZ_SCALE
                } else {
                    u * scale
                }
            }));
        }
        return mk(f(&|_, u| u * scale));
    }
    mk(f(&|_, u| 0.1 * u))
}

/// The full detweights state_dict for `cfg`, in SVR_TMNet state_dict order.
pub fn svr_tmnet_state_dict(seed: u64, cfg: &ArchCfg) -> Vec<NamedTensor> {
    let preset = cfg.preset();
    arch_keys(cfg)
        .into_iter()
        .map(|(name, shape, _)| tensor_for(seed, &name, &shape, preset))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_count_and_params() {
        let k = arch_keys(&ArchCfg::FULL);
        assert_eq!(k.len(), 237);
        let n: usize = k.iter().map(|(_, s, _)| s.iter().product::<usize>()).sum();
        assert_eq!(n, 20_323_469); // 20,295,874 parameters + 27,595 buffer elements
        assert_eq!(arch_keys(&ArchCfg::SMALL).len(), 237);
        assert_eq!(ArchCfg::SMALL.head_widths(), [67, 33, 16]);
    }

    #[test]
    fn rules() {
        assert_eq!(
            bn_param("encoder.layer2.0.downsample.1.running_var"),
            Some("running_var")
        );
        assert_eq!(bn_param("refine.bn3.weight"), Some("weight"));
        assert_eq!(bn_param("refine.conv3.weight"), None);
        assert_eq!(bn_param("encoder.layer2.0.downsample.0.weight"), None);
        assert_eq!(head_of("estimate2.conv1.bias"), Some("estimate2"));
        assert_eq!(head_of("estimate.conv1.bias"), Some("estimate"));
        assert_eq!(head_of("encoder.fc.bias"), None);
    }
}
