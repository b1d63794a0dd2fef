//! Shared by the hostile-input suites (`proptest_*.rs`, `alloc_bounds.rs`, `concurrency.rs`): a tiny
//! but complete model (every tensor a real reconstruction needs, a few KB), re-sealing of edited
//! files, and the checks every accepted file must pass.
#![allow(dead_code)]

use tmnet_lite::config::{names, EstimatorInput, TemplateKind};
use tmnet_lite::format::{checksum64, HEADER_LEN};
use tmnet_lite::{DType, Engine, EngineOptions, ModelConfig, Weights, WeightsWriter};

/// A deterministic value stream (LCG), in [-1, 1).
pub struct Lcg(pub u64);

impl Lcg {
    pub fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
}

/// What the tiny model looks like.
#[derive(Clone, Copy, Debug)]
pub struct Tiny {
    /// Store the head weights as this dtype (f32, f16, bf16 or i8).
    pub head_dtype: DType,
    /// Embed an icosphere of this level as the template instead of the built-in sphere.
    pub embedded_template: Option<u32>,
    /// Weight seed.
    pub seed: u64,
    /// Head weight scale (large values saturate tanh/sigmoid; non-finite ones give NaN outputs).
    pub head_scale: f32,
    /// What the estimators take per sample (`xyz+stretch`: a fourth first-layer column).
    pub estimator_input: EstimatorInput,
    /// Zero the estimators' xyz columns (their estimate then depends on the latent and, with
    /// `xyz+stretch`, the face stretch only).
    pub zero_estimator_xyz: bool,
}

impl Default for Tiny {
    fn default() -> Self {
        Tiny { head_dtype: DType::F32, embedded_template: Some(1), seed: 7, head_scale: 1.5, estimator_input: EstimatorInput::XYZ, zero_estimator_xyz: false }
    }
}

/// The config of [`tiny_model`]: ResNet-18 of base width 1 at 32 px, latent 4, one hidden layer of
/// 6 in every head, three stages, 300 samples.
pub fn tiny_config(t: &Tiny) -> ModelConfig {
    let mut cfg = ModelConfig::authors_svr();
    cfg.input_size = 32;
    cfg.latent = 4;
    cfg.encoder_width = 1;
    cfg.head_widths = vec![6];
    cfg.num_samples = 300;
    cfg.tau = [0.5, 0.3];
    if t.embedded_template.is_some() {
        cfg.template = TemplateKind::Embedded;
    }
    cfg.estimator_input = t.estimator_input;
    cfg
}

/// A complete, loadable model of a few KB.
pub fn tiny_model(t: &Tiny) -> Vec<u8> {
    synthetic_model(&tiny_config(t), t, DType::F32)
}

/// [`tiny_model`] for any configuration `cfg`: its encoder (ResNet-18 of `cfg.encoder_width`, or
/// the PointNet 3-64-128-1024 of a point-cloud model) with the weights stored as `encoder_dtype`
/// (biases f32), every head with `cfg.head_widths` (`t.head_dtype`), and the template, seed and
/// scales of `t`. With `tiny_config(t)` and f32 it is exactly [`tiny_model`].
pub fn synthetic_model(cfg: &ModelConfig, t: &Tiny, encoder_dtype: DType) -> Vec<u8> {
    let cfg = cfg.clone();
    let mut w = WeightsWriter::new();
    w.meta_all(&cfg.to_metadata());
    let mut rng = Lcg(t.seed);
    let mut put_with = |w: &mut WeightsWriter, name: &str, shape: &[usize], scale: f32, dtype: DType, zero_cols: usize| {
        let n: usize = shape.iter().product();
        let cols = *shape.last().unwrap_or(&1);
        let v: Vec<f32> = (0..n).map(|i| rng.next() * scale * if i % cols < zero_cols { 0.0 } else { 1.0 }).collect();
        if dtype == DType::I8 {
            w.i8_per_channel(name, shape, &v).unwrap();
        } else {
            w.f32(name, shape, &v, dtype).unwrap();
        }
    };
    let mut put = |w: &mut WeightsWriter, name: &str, shape: &[usize], scale: f32, dtype: DType| put_with(w, name, shape, scale, dtype, 0);
    if cfg.encoder == tmnet_lite::config::EncoderKind::PointNet {
        for (name, o, i) in [("pointnet.conv1", 64, 3), ("pointnet.conv2", 128, 64), ("pointnet.conv3", 1024, 128), ("pointnet.fc", cfg.latent, 1024)] {
            put(&mut w, &format!("{name}.weight"), &[o, i], (2.0 / i as f32).sqrt(), encoder_dtype);
            put(&mut w, &format!("{name}.bias"), &[o], 0.1, DType::F32);
        }
    } else {
        let c = cfg.encoder_width;
        let mut conv = |w: &mut WeightsWriter, name: &str, o: usize, i: usize, k: usize| {
            put(w, &format!("{name}.weight"), &[o, i, k, k], (2.0 / (i * k * k) as f32).sqrt(), encoder_dtype);
            put(w, &format!("{name}.bias"), &[o], 0.05, DType::F32);
        };
        conv(&mut w, "encoder.conv1", c, 3, 7);
        let mut cin = c;
        for (l, width) in [c, 2 * c, 4 * c, 8 * c].into_iter().enumerate() {
            for b in 0..2 {
                let i = if b == 0 { cin } else { width };
                conv(&mut w, &format!("encoder.layer{}.{b}.conv1", l + 1), width, i, 3);
                conv(&mut w, &format!("encoder.layer{}.{b}.conv2", l + 1), width, width, 3);
                if b == 0 && l > 0 {
                    conv(&mut w, &format!("encoder.layer{}.0.downsample", l + 1), width, i, 1);
                }
            }
            cin = width;
        }
        put(&mut w, "encoder.fc.weight", &[cfg.latent, 8 * c], 0.5, DType::F32);
        put(&mut w, "encoder.fc.bias", &[cfg.latent], 0.1, DType::F32);
    }
    for (h, head) in names::HEADS.iter().enumerate() {
        let estimator = head.starts_with("estimate");
        let pdim = if estimator { cfg.estimator_input.point_dim() } else { 3 };
        let mut dims = vec![pdim + cfg.latent];
        dims.extend(&cfg.head_widths);
        dims.push(names::HEAD_OUT[h]);
        for l in 0..dims.len() - 1 {
            let zero = if l == 0 && estimator && t.zero_estimator_xyz { 3 } else { 0 };
            put_with(&mut w, &names::head_weight(head, l + 1), &[dims[l + 1], dims[l]], t.head_scale / (dims[l] as f32).sqrt(), t.head_dtype, zero);
            put_with(&mut w, &names::head_bias(head, l + 1), &[dims[l + 1]], 0.1, DType::F32, 0);
        }
    }
    if let Some(level) = t.embedded_template {
        let m = tmnet_lite::mesh::template::icosphere(level).unwrap();
        let v: Vec<f32> = m.positions.iter().flatten().copied().collect();
        let f: Vec<u32> = m.faces.iter().flatten().copied().collect();
        w.f32("template.vertices", &[m.positions.len(), 3], &v, DType::F32).unwrap();
        w.u32("template.faces", &[m.faces.len(), 3], &f).unwrap();
    }
    w.to_bytes()
}

/// The tensors of model file `bytes` (f32, template faces u32) under other metadata `meta`.
pub fn with_metadata(bytes: &[u8], meta: &tmnet_lite::format::Metadata) -> Vec<u8> {
    let w = tmnet_lite::Weights::from_bytes(bytes).unwrap();
    let mut out = WeightsWriter::new();
    out.meta_all(meta);
    for t in w.tensors() {
        let v = w.get(&t.name).unwrap();
        if t.name.starts_with("template.faces") {
            out.u32(&t.name, &t.shape, &v.to_u32().unwrap()).unwrap();
        } else {
            out.f32(&t.name, &t.shape, &v.to_f32().unwrap(), DType::F32).unwrap();
        }
    }
    out.to_bytes()
}

/// Recompute the checksum of an edited file so that only the structural checks can reject it.
pub fn reseal(b: &mut [u8]) {
    if b.len() >= HEADER_LEN {
        let s = checksum64(&b[HEADER_LEN..]);
        b[56..64].copy_from_slice(&s.to_le_bytes());
    }
}

pub fn engine_opts() -> EngineOptions {
    EngineOptions { threads: 1, ..Default::default() }
}

/// Parse `bytes`; when the reader accepts them, check every invariant a caller relies on (every
/// tensor inside the file, aligned, of the declared length, every conversion total) and try to
/// build an engine. Returns whether the file was accepted.
pub fn exercise(bytes: &[u8]) -> bool {
    let Ok(w) = Weights::from_bytes(bytes) else {
        return false;
    };
    for t in w.tensors() {
        assert!(t.offset.checked_add(t.len).is_some_and(|e| e <= bytes.len()), "tensor '{}' outside the file", t.name);
        assert_eq!(t.offset % 64, 0);
        assert_eq!(t.len, t.numel() * t.dtype.size());
        let v = w.get(&t.name).expect("listed tensor is found");
        assert_eq!(v.bytes.len(), t.len);
        let _ = w.f32(&t.name, &t.shape);
        let _ = v.to_u32();
        let _ = v.to_i8();
    }
    if let Ok(e) = Engine::new(w, engine_opts()) {
        let (v, f) = e.template();
        assert!(f.iter().flatten().all(|&i| (i as usize) < v.len()), "template index out of range");
    }
    true
}
