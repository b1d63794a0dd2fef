//! Synthetic model files for the test suites, benchmarks and fuzz targets of every crate (feature
//! `testing`; not part of the inference API, and not built without the feature).
//!
//! One writer, [`write_model`], enumerates every tensor a [`ModelConfig`] needs ([`tensor_slots`]:
//! the encoder, the heads of every stage, in the order the loaders read them) and asks the caller
//! for each tensor's values and storage type; an embedded template follows when the config declares
//! one. Two families of fixtures fill it:
//!
//! * [`synthetic_model`] (and [`tiny_model`] with [`tiny_config`], a complete model of a few KB):
//!   seeded random weights of any configuration, for the hostile-input, allocation, concurrency
//!   and engine suites and the fuzz targets;
//! * [`structured_model`]: heads whose first six hidden units carry relu(+-x, +-y, +-z) of the
//!   input point unchanged through every layer, so a suite decides what each stage does by choosing
//!   the output layers (squash the sphere, prune a cap, move the boundary): the CLI, C API and wasm
//!   suites, whose meshes are easy to predict and to look at.
//!
//! Everything is integer arithmetic or exactly rounded `f32` operations, so native and wasm32
//! builds write the same bytes.

use alloc::format;
use alloc::string::String;
use alloc::vec;
use alloc::vec::Vec;

use crate::config::{names, EncoderKind, ModelConfig, TemplateKind};
use crate::format::{checksum64, DType, WeightsWriter, HEADER_LEN};

/// What a tensor of a model file is, for the fixtures that give each kind its own scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SlotKind {
    /// A ResNet-18 convolution's weight `[out, in, k, k]`. `gain` is 1 for the stem and the first
    /// convolution of a block, 0.5 for the second and the downsample (residual branches start small).
    ConvWeight { fan_in: usize, gain: f32 },
    /// A ResNet-18 convolution's bias `[out]` (batch norm folded into it).
    ConvBias,
    /// The encoder's fully connected layer `[latent, 8 width]`.
    FcWeight { fan_in: usize },
    /// Its bias `[latent]`.
    FcBias,
    /// A PointNet layer's weight `[out, in]` (the three shared per-point layers and the fc).
    PointWeight { fan_in: usize },
    /// Its bias.
    PointBias,
    /// Layer `layer` (1-based) of head `head` (index into [`names::HEADS`]); `last` for the output
    /// layer.
    HeadWeight { head: usize, layer: usize, last: bool, fan_in: usize },
    /// Its bias.
    HeadBias { head: usize, layer: usize, last: bool },
}

/// One tensor a model of some configuration needs.
#[derive(Clone, Debug, PartialEq)]
pub struct Slot {
    /// Canonical name ([`names`]).
    pub name: String,
    /// Shape, row-major.
    pub shape: Vec<usize>,
    /// What it is.
    pub kind: SlotKind,
}

impl Slot {
    /// Number of values.
    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }
}

/// Every weight and bias tensor a model of `cfg` needs, in file order: the encoder (ResNet-18 of
/// `cfg.encoder_width`: stem, then per block conv1, conv2 and the downsample of the first block of
/// layers 2-4, then fc; or the PointNet 3-64-128-1024 + fc), then the five heads layer by layer
/// (weight, then bias), each with the input width its kind takes (`3 + latent` for the deformation
/// and refinement heads, `estimator_input.point_dim() + latent` for the estimators).
pub fn tensor_slots(cfg: &ModelConfig) -> Vec<Slot> {
    let mut out = Vec::new();
    let mut push = |name: String, shape: Vec<usize>, kind: SlotKind| out.push(Slot { name, shape, kind });
    if cfg.encoder == EncoderKind::PointNet {
        for (name, o, i) in [("pointnet.conv1", 64, 3), ("pointnet.conv2", 128, 64), ("pointnet.conv3", 1024, 128), ("pointnet.fc", cfg.latent, 1024)]
        {
            push(format!("{name}.weight"), vec![o, i], SlotKind::PointWeight { fan_in: i });
            push(format!("{name}.bias"), vec![o], SlotKind::PointBias);
        }
    } else {
        let c = cfg.encoder_width;
        let mut conv = |name: String, o: usize, i: usize, k: usize, gain: f32| {
            push(format!("{name}.weight"), vec![o, i, k, k], SlotKind::ConvWeight { fan_in: i * k * k, gain });
            push(format!("{name}.bias"), vec![o], SlotKind::ConvBias);
        };
        conv("encoder.conv1".into(), c, 3, 7, 1.0);
        let mut cin = c;
        for (l, width) in [c, 2 * c, 4 * c, 8 * c].into_iter().enumerate() {
            for b in 0..2 {
                let i = if b == 0 { cin } else { width };
                conv(names::encoder_block_conv(l + 1, b, 1), width, i, 3, 1.0);
                conv(names::encoder_block_conv(l + 1, b, 2), width, width, 3, 0.5);
                if b == 0 && l > 0 {
                    conv(names::encoder_downsample(l + 1), width, i, 1, 0.5);
                }
            }
            cin = width;
        }
        push("encoder.fc.weight".into(), vec![cfg.latent, 8 * c], SlotKind::FcWeight { fan_in: 8 * c });
        push("encoder.fc.bias".into(), vec![cfg.latent], SlotKind::FcBias);
    }
    for (h, head) in names::HEADS.iter().enumerate() {
        let pdim = if head.starts_with("estimate") { cfg.estimator_input.point_dim() } else { 3 };
        let mut dims = vec![pdim + cfg.latent];
        dims.extend(&cfg.head_widths);
        dims.push(names::HEAD_OUT[h]);
        for l in 0..dims.len() - 1 {
            let last = l + 2 == dims.len();
            push(names::head_weight(head, l + 1), vec![dims[l + 1], dims[l]], SlotKind::HeadWeight { head: h, layer: l + 1, last, fan_in: dims[l] });
            push(names::head_bias(head, l + 1), vec![dims[l + 1]], SlotKind::HeadBias { head: h, layer: l + 1, last });
        }
    }
    out
}

/// The bytes of a model file of `cfg`: its metadata, every tensor of [`tensor_slots`] with the
/// values and storage type `fill` gives, or left out where it gives `None` (a model without an
/// estimator, a stage-1 file, a file missing a tensor) (int8 is stored per output channel; a tensor int8 cannot
/// hold, such as a bias or non-finite values, falls back to f32), then `template`'s positions
/// (f32) and faces (u32) as `template.vertices` / `template.faces` when given, stored as given so
/// that the engine's own validation sees them (a config with `TemplateKind::Embedded` needs one).
///
/// # Panics
/// If `fill` returns the wrong number of values (a fixture bug, not an input error).
pub fn write_model(
    cfg: &ModelConfig,
    template: Option<(&[[f32; 3]], &[[u32; 3]])>,
    fill: &mut dyn FnMut(&Slot) -> Option<(Vec<f32>, DType)>,
) -> Vec<u8> {
    let mut w = WeightsWriter::new();
    w.meta_all(&cfg.to_metadata());
    for slot in tensor_slots(cfg) {
        let Some((v, dtype)) = fill(&slot) else { continue };
        assert_eq!(v.len(), slot.numel(), "values for '{}'", slot.name);
        let stored = match dtype {
            DType::I8 => w.i8_per_channel(&slot.name, &slot.shape, &v).map(drop),
            d => w.f32(&slot.name, &slot.shape, &v, d).map(drop),
        };
        if stored.is_err() {
            w.f32(&slot.name, &slot.shape, &v, DType::F32).expect("f32 holds any value");
        }
    }
    if let Some((tv, tf)) = template {
        let v: Vec<f32> = tv.iter().flatten().copied().collect();
        let f: Vec<u32> = tf.iter().flatten().copied().collect();
        w.f32("template.vertices", &[tv.len(), 3], &v, DType::F32).expect("template vertices");
        w.u32("template.faces", &[tf.len(), 3], &f).expect("template faces");
    }
    w.to_bytes()
}

/// A deterministic value stream (64-bit LCG, the high 24 bits), uniform in [-1, 1).
#[derive(Clone, Debug)]
pub struct Lcg(pub u64);

impl Lcg {
    /// The next value.
    pub fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
}

/// What [`synthetic_model`] makes.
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
    pub estimator_input: crate::config::EstimatorInput,
    /// Zero the estimators' xyz columns (their estimate then depends on the latent and, with
    /// `xyz+stretch`, the face stretch only).
    pub zero_estimator_xyz: bool,
}

impl Default for Tiny {
    fn default() -> Self {
        Tiny {
            head_dtype: DType::F32,
            embedded_template: Some(1),
            seed: 7,
            head_scale: 1.5,
            estimator_input: crate::config::EstimatorInput::XYZ,
            zero_estimator_xyz: false,
        }
    }
}

/// The config of [`tiny_model`]: ResNet-18 of base width 1 at 32 px, latent 4, one hidden layer of
/// 6 in every head, three stages, 300 samples, thresholds (0.5, 0.3).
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

/// A complete, loadable model of a few KB: [`synthetic_model`] of [`tiny_config`].
pub fn tiny_model(t: &Tiny) -> Vec<u8> {
    synthetic_model(&tiny_config(t), t, DType::F32)
}

/// Seeded random weights for any configuration `cfg` (the seed and scales of `t`, and with
/// `t.embedded_template` an icosphere of that level as the template):
/// convolutions uniform in +-sqrt(2 / fan_in) stored as `encoder_dtype` (biases +-0.05, f32), the
/// encoder fc +-0.5 (f32), PointNet layers +-sqrt(2 / fan_in) as `encoder_dtype`, head layers
/// +-`head_scale` / sqrt(fan_in) as `t.head_dtype` (biases +-0.1, f32).
pub fn synthetic_model(cfg: &ModelConfig, t: &Tiny, encoder_dtype: DType) -> Vec<u8> {
    let mut rng = Lcg(t.seed);
    let template = t.embedded_template.map(|level| crate::mesh::template::icosphere(level).expect("icosphere level"));
    let zero_xyz = t.zero_estimator_xyz;
    let mut fill = |s: &Slot| {
        let (scale, dtype, zero_cols) = match s.kind {
            SlotKind::ConvWeight { fan_in, .. } | SlotKind::PointWeight { fan_in } => (libm::sqrtf(2.0 / fan_in as f32), encoder_dtype, 0),
            SlotKind::ConvBias => (0.05, DType::F32, 0),
            SlotKind::PointBias | SlotKind::FcBias | SlotKind::HeadBias { .. } => (0.1, DType::F32, 0),
            SlotKind::FcWeight { .. } => (0.5, DType::F32, 0),
            SlotKind::HeadWeight { head, layer, fan_in, .. } => {
                let zero = if layer == 1 && names::HEADS[head].starts_with("estimate") && zero_xyz { 3 } else { 0 };
                (t.head_scale / libm::sqrtf(fan_in as f32), t.head_dtype, zero)
            }
        };
        let cols = *s.shape.last().unwrap_or(&1);
        let v = (0..s.numel()).map(|i| rng.next() * scale * if i % cols < zero_cols { 0.0 } else { 1.0 }).collect();
        Some((v, dtype))
    };
    write_model(cfg, template.as_ref().map(|m| (&m.positions[..], &m.faces[..])), &mut fill)
}

/// SplitMix64 ([`crate::topology::rng::SplitMix64`]) mapped to uniform `f32` in [-1, 1): the value
/// stream of [`structured_model`], also handed to its output-layer closures.
#[derive(Clone, Debug)]
pub struct Values(pub crate::topology::rng::SplitMix64);

impl Values {
    /// A stream started at `seed`.
    pub fn new(seed: u64) -> Self {
        Values(crate::topology::rng::SplitMix64::new(seed))
    }
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }
    /// The next value.
    pub fn next(&mut self) -> f32 {
        ((self.0.next_u64() >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
    /// `n` values times `scale`.
    pub fn fill(&mut self, n: usize, scale: f32) -> Vec<f32> {
        (0..n).map(|_| self.next() * scale).collect()
    }
}

/// A weight scale: a constant, or one that shrinks with the fan-in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Scale {
    /// Uniform in +-c.
    Fixed(f32),
    /// Uniform in +-c / sqrt(fan_in).
    FanIn(f32),
    /// Uniform in +-sqrt(c / fan_in) (c = 6: variance 2 / fan_in, He's).
    SqrtFanIn(f32),
}

impl Scale {
    fn of(self, fan_in: usize) -> f32 {
        match self {
            Scale::Fixed(c) => c,
            Scale::FanIn(c) => c / libm::sqrtf(fan_in as f32),
            Scale::SqrtFanIn(c) => libm::sqrtf(c / fan_in as f32),
        }
    }
}

/// The output layer of one head of a [`structured_model`]: given the value stream and the last
/// hidden width `k` (units 0..6 carry relu(+x, +y, +z, -x, -y, -z)), its weights `[out, k]` and
/// bias `[out]`.
pub type OutputLayer<'a> = &'a dyn Fn(&mut Values, usize) -> (Vec<f32>, Vec<f32>);

/// What a [`structured_model`] looks like; every suite picks its own encoder scales and output
/// layers.
#[derive(Clone, Copy)]
pub struct Structured<'a> {
    /// Seed of the value stream.
    pub seed: u64,
    /// Storage type of the encoder's convolution weights (biases and everything else f32).
    pub conv_dtype: DType,
    /// Convolution weights: `gain x this` (see [`SlotKind::ConvWeight`]); PointNet layers the same
    /// with gain 1.
    pub conv: Scale,
    /// Convolution and PointNet biases.
    pub conv_bias: f32,
    /// The encoder fc's weights.
    pub fc: Scale,
    /// The encoder fc's bias.
    pub fc_bias: f32,
    /// The random features of the heads' hidden layers (units 6 and up).
    pub hidden: Scale,
    /// Random biases of the hidden units 6 and up (`None`: all hidden biases zero, no values drawn).
    pub hidden_bias: Option<f32>,
    /// Random features of hidden layers 2 and up do not read the carried units (the carried
    /// coordinates then reach the output only through units 0..6).
    pub isolate_carried: bool,
    /// The output layers of deform1, estimate1, deform2, estimate2 and refine.
    pub outputs: [OutputLayer<'a>; 5],
}

impl core::fmt::Debug for Structured<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Structured").field("seed", &self.seed).field("conv", &self.conv).field("hidden", &self.hidden).finish_non_exhaustive()
    }
}

/// The configuration of the CLI, C API and wasm suites' structured models (each adjusts what it
/// needs): ResNet-18 of base width 8 on 64 px inputs, latent 32, heads 32-16-8, three stages,
/// thresholds (0.1, 0.05), 2000 samples, a white background, the built-in sphere; named `name`.
pub fn structured_config(name: &str) -> ModelConfig {
    let mut c = ModelConfig::authors_svr();
    c.encoder = EncoderKind::ResNet18;
    c.input_size = 64;
    c.latent = 32;
    c.encoder_width = 8;
    c.head_widths = vec![32, 16, 8];
    c.stages = 3;
    c.tau = [0.1, 0.05];
    c.num_samples = 2000;
    c.background = [255, 255, 255];
    c.template = TemplateKind::Sphere2562;
    c.name = name.into();
    c
}

/// A model of `cfg` (ResNet-18 or PointNet encoder, any head widths of at least 6 units, with
/// `template` embedded when given) whose heads carry the point's coordinates: in every hidden
/// layer units 0..6 are relu(+x, +y, +z, -x, -y, -z) of the input point (layer 1 reads the point,
/// later layers copy units 0..6), the other units are random features of the point and the latent,
/// and `spec.outputs` sets each head's output layer. Values come from one [`Values`] stream in
/// file order, so a spec always gives the same bytes.
///
/// # Panics
/// If a head's hidden width is under 6, or an output layer has the wrong shape.
pub fn structured_model(cfg: &ModelConfig, template: Option<(&[[f32; 3]], &[[u32; 3]])>, spec: &Structured<'_>) -> Vec<u8> {
    assert!(cfg.head_widths.iter().all(|&w| w >= 6), "structured heads need 6 hidden units per layer");
    let mut rng = Values::new(spec.seed);
    let mut pending_bias: Option<Vec<f32>> = None;
    let mut fill = |s: &Slot| {
        Some(match s.kind {
            SlotKind::ConvWeight { fan_in, gain } => (rng.fill(s.numel(), gain * spec.conv.of(fan_in)), spec.conv_dtype),
            SlotKind::PointWeight { fan_in } => (rng.fill(s.numel(), spec.conv.of(fan_in)), DType::F32),
            SlotKind::ConvBias | SlotKind::PointBias => (rng.fill(s.numel(), spec.conv_bias), DType::F32),
            SlotKind::FcWeight { fan_in } => (rng.fill(s.numel(), spec.fc.of(fan_in)), DType::F32),
            SlotKind::FcBias => (rng.fill(s.numel(), spec.fc_bias), DType::F32),
            SlotKind::HeadWeight { head, last: true, .. } => {
                let (o, k) = (s.shape[0], s.shape[1]);
                let (m, b) = (spec.outputs[head])(&mut rng, k);
                assert_eq!((m.len(), b.len()), (o * k, o), "output layer of {}", names::HEADS[head]);
                pending_bias = Some(b);
                (m, DType::F32)
            }
            SlotKind::HeadWeight { layer, fan_in, .. } => {
                let (o, i) = (s.shape[0], s.shape[1]);
                let mut m = rng.fill(o * i, spec.hidden.of(fan_in));
                for r in 0..6 {
                    m[r * i..(r + 1) * i].iter_mut().for_each(|v| *v = 0.0);
                    let (col, sign) = if layer == 1 { (r % 3, if r < 3 { 1.0 } else { -1.0 }) } else { (r, 1.0) };
                    m[r * i + col] = sign;
                }
                if layer > 1 && spec.isolate_carried {
                    for r in 6..o {
                        m[r * i..r * i + 6].iter_mut().for_each(|v| *v = 0.0);
                    }
                }
                if let Some(c) = spec.hidden_bias {
                    let mut b = rng.fill(o, c);
                    b[..6].iter_mut().for_each(|v| *v = 0.0);
                    pending_bias = Some(b);
                } else {
                    pending_bias = Some(vec![0.0; o]);
                }
                (m, DType::F32)
            }
            SlotKind::HeadBias { .. } => (pending_bias.take().expect("a head bias follows its weight"), DType::F32),
        })
    };
    write_model(cfg, template, &mut fill)
}

/// Output-layer weights over the last hidden width `k`: `coef (u_c - u_{c+3})` on the carried
/// coordinate `c` (that is `coef` times the coordinate) plus `noise` times random features.
pub fn coord_row(rng: &mut Values, k: usize, c: Option<usize>, coef: f32, noise: f32) -> Vec<f32> {
    let mut row = match c {
        Some(c) => carried_row(k, c, coef),
        None => vec![0.0; k],
    };
    for v in row.iter_mut().skip(6) {
        *v = noise * rng.next();
    }
    row
}

/// Output-layer weights over the last hidden width `k` that read only the carried coordinate `c`:
/// `coef (u_c - u_{c+3})`, zeros elsewhere, drawing nothing from the value stream (an estimator's
/// logit `coef * coordinate`, to which its bias sets the threshold).
pub fn carried_row(k: usize, c: usize, coef: f32) -> Vec<f32> {
    let mut row = vec![0.0; k];
    row[c] = coef;
    row[c + 3] = -coef;
    row
}

/// Recompute the checksum of an edited model file, so that only the structural checks can reject
/// it (hostile-input suites and fuzz targets edit files after writing them).
pub fn reseal(b: &mut [u8]) {
    if b.len() >= HEADER_LEN {
        let s = checksum64(&b[HEADER_LEN..]);
        b[56..64].copy_from_slice(&s.to_le_bytes());
    }
}
