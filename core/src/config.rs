//! Architecture metadata: what a weights file declares about the network it holds.
//!
//! Keys (all optional unless marked; defaults are the authors' configuration):
//!
//! | key | type | default | meaning |
//! |---|---|---|---|
//! | `arch` (required) | str | | `tmnet-svr` (image in) or `tmnet-ae` (point cloud in) |
//! | `encoder` | str | `resnet18` / `pointnet` | image or point encoder |
//! | `input_size` | u32 | 224 | square input side in pixels |
//! | `latent` | u32 | 1024 | latent size |
//! | `encoder_width` | u32 | 64 | ResNet-18 base width (stages are w, 2w, 4w, 8w channels) |
//! | `head_widths` | u32[] | [1027, 513, 256] | hidden widths of every MLP head |
//! | `stages` | u32 | from tensors | number of trained stages (1: deform only, 2: + stage 2, 3: + refine) |
//! | `tau` | f32[] | [0.1, 0.05] | pruning thresholds (face pruned if max e^2 > tau/10) |
//! | `num_samples` | u32 | 10000 | surface samples per estimate |
//! | `background` | u32[] | [0, 0, 0] | RGB the image's alpha is composited onto |
//! | `pixel_mean`, `pixel_std` | f32[] | none | optional per-channel normalization after /255 |
//! | `template` | str | `sphere2562` | `sphere2562` (built in) or `embedded` (tensors `template.vertices`, `template.faces`) |
//! | `estimator_input` | str | `xyz` | per-sample input of the error estimators: `xyz` (the authors'), `xyz+stretch` (also the log stretch of the sample's face, `topology::stretch`), `xyz+fourierL` / `xyz+stretch+fourierL` (also `L` octaves of Fourier features, `topology::features`) |
//! | `name`, `description`, `source` | str | | provenance |

use alloc::string::String;
use alloc::vec::Vec;

use crate::error::{bail, Result};
use crate::format::{MetaValue, Metadata};

/// Which encoder feeds the heads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EncoderKind {
    /// ResNet-18 on an RGB image.
    ResNet18,
    /// PointNet on a point cloud (the paper's shape autoencoding).
    PointNet,
}

/// Which initial mesh the deformation starts from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TemplateKind {
    /// The authors' level-4 icosphere (2562 vertices, 5120 faces).
    Sphere2562,
    /// A template stored in the weights file (`template.vertices` `[V,3]` f32, `template.faces` `[F,3]` u32).
    Embedded,
}

/// What the error estimators see of each surface sample (besides the latent): its position, and
/// optionally the log stretch of its face (`topology::stretch`) and Fourier features of its
/// position (`topology::features`). Metadata names: `xyz` (the authors'), `xyz+stretch`,
/// `xyz+fourierL`, `xyz+stretch+fourierL` (`L` octaves, 1..=[`EstimatorInput::MAX_FOURIER`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EstimatorInput {
    /// The sample's face stretch follows xyz.
    pub stretch: bool,
    /// Octaves of Fourier features (0: none): `sin(2^k pi p)`, `cos(2^k pi p)` per coordinate.
    pub fourier: u8,
}

impl EstimatorInput {
    /// The authors' `[xyz; z]`.
    pub const XYZ: EstimatorInput = EstimatorInput { stretch: false, fourier: 0 };
    /// `[xyz; s; z]`.
    pub const XYZ_STRETCH: EstimatorInput = EstimatorInput { stretch: true, fourier: 0 };
    /// Most Fourier octaves a file may declare.
    pub const MAX_FOURIER: u8 = 12;

    /// The metadata value, e.g. `xyz`, `xyz+stretch`, `xyz+fourier6`.
    pub fn name(self) -> String {
        let mut n = String::from("xyz");
        if self.stretch {
            n.push_str("+stretch");
        }
        if self.fourier > 0 {
            n.push_str(&alloc::format!("+fourier{}", self.fourier));
        }
        n
    }

    /// Parse a metadata value written by [`EstimatorInput::name`] (`None` for anything else).
    pub fn parse(s: &str) -> Option<EstimatorInput> {
        let mut parts = s.split('+');
        if parts.next() != Some("xyz") {
            return None;
        }
        let mut out = EstimatorInput::XYZ;
        let mut rest: Vec<&str> = parts.collect();
        if rest.first() == Some(&"stretch") {
            out.stretch = true;
            rest.remove(0);
        }
        match rest.as_slice() {
            [] => {}
            [f] => {
                let l: u8 = f.strip_prefix("fourier")?.parse().ok()?;
                if l == 0 || l > Self::MAX_FOURIER || alloc::format!("fourier{l}") != *f {
                    return None;
                }
                out.fourier = l;
            }
            _ => return None,
        }
        Some(out)
    }

    /// The input whose rows have `d` values (`None` if none has): the width decides it, since
    /// `3 + 6 L` is odd and `4 + 6 L` even.
    pub fn from_point_dim(d: usize) -> Option<EstimatorInput> {
        let stretch = d >= 4 && d.is_multiple_of(2);
        let rest = d.checked_sub(3 + stretch as usize)?;
        if !rest.is_multiple_of(6) || rest / 6 > Self::MAX_FOURIER as usize {
            return None;
        }
        Some(EstimatorInput { stretch, fourier: (rest / 6) as u8 })
    }

    /// Per-sample input width: 3, +1 with the stretch, +6 per Fourier octave.
    pub fn point_dim(self) -> usize {
        3 + self.stretch as usize + 6 * self.fourier as usize
    }
}

/// The network a weights file declares.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelConfig {
    /// Encoder type.
    pub encoder: EncoderKind,
    /// Input image side (ResNet) in pixels.
    pub input_size: usize,
    /// Latent size.
    pub latent: usize,
    /// ResNet-18 base width (64 in the authors' model).
    pub encoder_width: usize,
    /// Hidden widths of each MLP head (3 layers in the authors' layout).
    pub head_widths: Vec<usize>,
    /// Number of stages the file has weights for (1..=3).
    pub stages: usize,
    /// Default thresholds for stage 1 and 2.
    pub tau: [f32; 2],
    /// Default number of surface samples per estimate.
    pub num_samples: usize,
    /// Background RGB under transparent pixels.
    pub background: [u8; 3],
    /// Optional per-channel mean subtracted after scaling to [0, 1].
    pub pixel_mean: Option<[f32; 3]>,
    /// Optional per-channel std divided after the mean.
    pub pixel_std: Option<[f32; 3]>,
    /// Initial mesh.
    pub template: TemplateKind,
    /// What the error estimators see per sample.
    pub estimator_input: EstimatorInput,
    /// Human-readable model name.
    pub name: String,
}

impl ModelConfig {
    /// The authors' SVR_TMNet configuration.
    pub fn authors_svr() -> Self {
        ModelConfig {
            encoder: EncoderKind::ResNet18,
            input_size: 224,
            latent: 1024,
            encoder_width: 64,
            head_widths: alloc::vec![1027, 513, 256],
            stages: 3,
            tau: [0.1, 0.05],
            num_samples: 10_000,
            background: [0, 0, 0],
            pixel_mean: None,
            pixel_std: None,
            template: TemplateKind::Sphere2562,
            estimator_input: EstimatorInput::XYZ,
            name: String::from("tmnet-svr"),
        }
    }

    /// Read and validate the configuration from file metadata.
    pub fn from_metadata(meta: &Metadata) -> Result<Self> {
        let arch = match meta.str("arch") {
            Some(a) => a,
            None => bail!(Config, "metadata key 'arch' is missing"),
        };
        let mut c = Self::authors_svr();
        c.encoder = match (arch, meta.str("encoder")) {
            ("tmnet-svr", None | Some("resnet18")) => EncoderKind::ResNet18,
            ("tmnet-ae", None | Some("pointnet")) => EncoderKind::PointNet,
            (a, e) => bail!(Config, "unsupported architecture '{}' with encoder {:?}", a, e),
        };
        let u = |k: &str, d: usize| meta.u32(k).map(|v| v as usize).unwrap_or(d);
        c.input_size = u("input_size", 224);
        c.latent = u("latent", 1024);
        c.encoder_width = u("encoder_width", 64);
        if let Some(w) = meta.u32s("head_widths") {
            c.head_widths = w.iter().map(|&v| v as usize).collect();
        }
        c.stages = u("stages", 3);
        if let Some(t) = meta.f32s("tau") {
            if t.len() != 2 {
                bail!(Config, "metadata 'tau' has {} values, expected 2", t.len());
            }
            c.tau = [t[0], t[1]];
        }
        c.num_samples = u("num_samples", 10_000);
        if let Some(b) = meta.u32s("background") {
            if b.len() != 3 || b.iter().any(|&v| v > 255) {
                bail!(Config, "metadata 'background' must be 3 values in 0..=255");
            }
            c.background = [b[0] as u8, b[1] as u8, b[2] as u8];
        }
        let rgb = |k: &str| -> Result<Option<[f32; 3]>> {
            match meta.f32s(k) {
                None => Ok(None),
                Some(v) if v.len() == 3 && v.iter().all(|x| x.is_finite()) => Ok(Some([v[0], v[1], v[2]])),
                Some(_) => bail!(Config, "metadata '{}' must be 3 finite values", k),
            }
        };
        c.pixel_mean = rgb("pixel_mean")?;
        c.pixel_std = rgb("pixel_std")?;
        if let Some(s) = c.pixel_std {
            if s.iter().any(|&v| v <= 0.0) {
                bail!(Config, "metadata 'pixel_std' must be positive");
            }
        }
        c.template = match meta.str("template") {
            None | Some("sphere2562") => TemplateKind::Sphere2562,
            Some("embedded") => TemplateKind::Embedded,
            Some(t) => bail!(Config, "unknown template '{}'", t),
        };
        c.estimator_input = match meta.str("estimator_input") {
            None => EstimatorInput::XYZ,
            Some(t) => match EstimatorInput::parse(t) {
                Some(e) => e,
                None => bail!(
                    Config,
                    "unknown estimator_input '{}' (expected xyz, xyz+stretch, xyz+fourierL or xyz+stretch+fourierL with L in 1..={})",
                    t,
                    EstimatorInput::MAX_FOURIER
                ),
            },
        };
        c.name = String::from(meta.str("name").unwrap_or(arch));
        c.validate()?;
        Ok(c)
    }

    /// Check ranges (also used for configurations built in code).
    pub fn validate(&self) -> Result<()> {
        if self.estimator_input.fourier > EstimatorInput::MAX_FOURIER {
            bail!(Config, "estimator_input has {} Fourier octaves (at most {})", self.estimator_input.fourier, EstimatorInput::MAX_FOURIER);
        }
        if self.encoder == EncoderKind::ResNet18 && !(32..=1024).contains(&self.input_size) {
            bail!(Config, "input_size {} is out of range 32..=1024", self.input_size);
        }
        if !(1..=512).contains(&self.encoder_width) {
            bail!(Config, "encoder_width {} is out of range 1..=512", self.encoder_width);
        }
        if !(1..=8192).contains(&self.latent) {
            bail!(Config, "latent {} is out of range 1..=8192", self.latent);
        }
        if self.head_widths.is_empty() || self.head_widths.len() > 8 || self.head_widths.iter().any(|&w| w == 0 || w > 8192) {
            bail!(Config, "head_widths {:?} must be 1..=8 widths in 1..=8192", self.head_widths);
        }
        if !(1..=3).contains(&self.stages) {
            bail!(Config, "stages {} is out of range 1..=3", self.stages);
        }
        if self.tau.iter().any(|t| !t.is_finite() || *t < 0.0) {
            bail!(Config, "tau {:?} must be finite and non-negative", self.tau);
        }
        if !(1..=1_000_000).contains(&self.num_samples) {
            bail!(Config, "num_samples {} is out of range 1..=1000000", self.num_samples);
        }
        Ok(())
    }

    /// The metadata entries that describe this configuration (for writers).
    pub fn to_metadata(&self) -> Metadata {
        let mut m = Metadata::new();
        let (arch, enc) = match self.encoder {
            EncoderKind::ResNet18 => ("tmnet-svr", "resnet18"),
            EncoderKind::PointNet => ("tmnet-ae", "pointnet"),
        };
        m.set("arch", MetaValue::Str(arch.into()));
        m.set("encoder", MetaValue::Str(enc.into()));
        m.set("input_size", MetaValue::U32(self.input_size as u32));
        m.set("latent", MetaValue::U32(self.latent as u32));
        m.set("encoder_width", MetaValue::U32(self.encoder_width as u32));
        m.set("head_widths", MetaValue::U32s(self.head_widths.iter().map(|&w| w as u32).collect()));
        m.set("stages", MetaValue::U32(self.stages as u32));
        m.set("tau", MetaValue::F32s(self.tau.to_vec()));
        m.set("num_samples", MetaValue::U32(self.num_samples as u32));
        m.set("background", MetaValue::U32s(self.background.iter().map(|&b| b as u32).collect()));
        if let Some(v) = self.pixel_mean {
            m.set("pixel_mean", MetaValue::F32s(v.to_vec()));
        }
        if let Some(v) = self.pixel_std {
            m.set("pixel_std", MetaValue::F32s(v.to_vec()));
        }
        m.set(
            "template",
            MetaValue::Str(match self.template {
                TemplateKind::Sphere2562 => "sphere2562".into(),
                TemplateKind::Embedded => "embedded".into(),
            }),
        );
        if self.estimator_input != EstimatorInput::XYZ {
            m.set("estimator_input", MetaValue::Str(self.estimator_input.name()));
        }
        m.set("name", MetaValue::Str(self.name.clone()));
        m
    }
}

/// Canonical tensor names of the compact format (batch norm already folded into the weights).
pub mod names {
    use alloc::format;
    use alloc::string::String;

    /// The five MLP heads, in pipeline order.
    pub const HEADS: [&str; 5] = ["deform1", "estimate1", "deform2", "estimate2", "refine"];
    /// Output width of each head in [`HEADS`].
    pub const HEAD_OUT: [usize; 5] = [3, 1, 3, 1, 2];

    /// `<head>.l<i>.weight` (`[out, in]`) for layer `i` (1-based; the last layer has no batch norm).
    pub fn head_weight(head: &str, layer: usize) -> String {
        format!("{head}.l{layer}.weight")
    }
    /// `<head>.l<i>.bias` (`[out]`).
    pub fn head_bias(head: &str, layer: usize) -> String {
        format!("{head}.l{layer}.bias")
    }
    /// Encoder conv: `encoder.conv1`, `encoder.layer<L>.<B>.conv<C>`, `encoder.layer<L>.0.downsample`;
    /// each with `.weight` (`[out, in, kh, kw]`) and `.bias` (`[out]`).
    pub fn encoder_block_conv(layer: usize, block: usize, conv: usize) -> String {
        format!("encoder.layer{layer}.{block}.conv{conv}")
    }
    /// `encoder.layer<L>.0.downsample`.
    pub fn encoder_downsample(layer: usize) -> String {
        format!("encoder.layer{layer}.0.downsample")
    }
}
