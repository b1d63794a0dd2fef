//! The facade every front end calls: load weights once, then reconstruct meshes.

use alloc::vec::Vec;

use crate::config::{names, EncoderKind, ModelConfig, TemplateKind};
use crate::error::{bail, err, Result};
use crate::format::Weights;
use crate::kernels::{Act, Ctx, Scratch};
use crate::nn::{self, PointNet, ResNet18, Store};
use crate::pipeline::{self, ReconstructOptions, Reconstruction};
use crate::preprocess::{self, ImageView};
use crate::simd::{self, Isa};

/// A millisecond clock for per-stage timings (wasm passes `performance.now`).
pub type Clock = fn() -> f64;

/// How an [`Engine`] runs.
#[derive(Debug, Clone, Copy, Default)]
pub struct EngineOptions {
    /// Force an instruction set (tests, benches); `None` picks the best available.
    pub isa: Option<Isa>,
    /// Worker threads for the kernels; 0 = all available cores (1 without `std`).
    pub threads: usize,
    /// Clock for timings; `None` uses `std::time::Instant` where available, else reports zeros.
    pub clock: Option<Clock>,
}

/// The five MLP heads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Head {
    /// Stage-1 deformation (absolute coordinates).
    Deform1,
    /// Stage-1 error estimator.
    Estimate1,
    /// Stage-2 deformation (offsets).
    Deform2,
    /// Stage-2 error estimator.
    Estimate2,
    /// Boundary refinement (alpha, beta).
    Refine,
}

impl Head {
    /// All heads in pipeline order.
    pub const ALL: [Head; 5] = [Head::Deform1, Head::Estimate1, Head::Deform2, Head::Estimate2, Head::Refine];

    fn index(self) -> usize {
        self as usize
    }

    /// Canonical tensor-name prefix.
    pub fn name(self) -> &'static str {
        names::HEADS[self.index()]
    }

    /// Values per point.
    pub fn out_dim(self) -> usize {
        names::HEAD_OUT[self.index()]
    }

    /// The stage that needs this head.
    pub fn stage(self) -> usize {
        match self {
            Head::Deform1 | Head::Estimate1 => 1,
            Head::Deform2 | Head::Estimate2 => 2,
            Head::Refine => 3,
        }
    }
}

#[derive(Debug)]
enum Encoder {
    Image(ResNet18),
    Points(PointNet),
}

/// The initial mesh.
#[derive(Debug, Clone)]
pub(crate) struct Template {
    pub positions: Vec<[f32; 3]>,
    pub faces: Vec<[u32; 3]>,
}

/// A loaded model, ready to reconstruct. `Send + Sync`: one engine can serve many threads.
#[derive(Debug)]
pub struct Engine<'w> {
    weights: Weights<'w>,
    cfg: ModelConfig,
    encoder: Encoder,
    heads: [Option<nn::Head>; 5],
    pub(crate) template: Template,
    pub(crate) ctx: Ctx,
    pub(crate) clock: Option<Clock>,
}

#[cfg(all(feature = "std", not(all(target_arch = "wasm32", target_os = "unknown"))))]
fn std_clock() -> f64 {
    use std::sync::OnceLock;
    use std::time::Instant;
    static START: OnceLock<Instant> = OnceLock::new();
    START.get_or_init(Instant::now).elapsed().as_secs_f64() * 1e3
}

fn default_clock() -> Option<Clock> {
    #[cfg(all(feature = "std", not(all(target_arch = "wasm32", target_os = "unknown"))))]
    {
        Some(std_clock)
    }
    #[cfg(not(all(feature = "std", not(all(target_arch = "wasm32", target_os = "unknown")))))]
    {
        None
    }
}

fn default_threads() -> usize {
    #[cfg(feature = "std")]
    {
        std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1).min(16)
    }
    #[cfg(not(feature = "std"))]
    {
        1
    }
}

impl<'w> Engine<'w> {
    /// Build an engine from parsed weights: validates the architecture metadata and every tensor's
    /// presence and shape, and borrows aligned f32 tensors without copying.
    pub fn new(weights: Weights<'w>, opts: EngineOptions) -> Result<Self> {
        let mut cfg = ModelConfig::from_metadata(weights.metadata())?;
        if weights.metadata().get("encoder_width").is_none() {
            // Files written before the key existed: the stem's output channels are the base width.
            if let Some(t) = weights.get("encoder.conv1.weight") {
                cfg.encoder_width = t.info.shape.first().copied().unwrap_or(64);
                cfg.validate()?;
            }
        }
        let isa = match opts.isa {
            Some(i) if !i.is_available() => bail!(InvalidOptions, "instruction set '{}' is not available on this machine", i.name()),
            Some(i) => i,
            None => simd::detect(),
        };
        let threads = if opts.threads == 0 { default_threads() } else { opts.threads.min(64) };
        let encoder = match cfg.encoder {
            EncoderKind::ResNet18 => Encoder::Image(ResNet18::load(&weights, cfg.input_size, cfg.encoder_width, cfg.latent)?),
            EncoderKind::PointNet => Encoder::Points(PointNet::load(&weights, cfg.latent)?),
        };
        let mut heads: [Option<nn::Head>; 5] = Default::default();
        for h in Head::ALL {
            if h.stage() > cfg.stages {
                continue;
            }
            // A stage-1-only model converted from AtlasNet or the authors' point-cloud pretraining has
            // no estimator: it deforms but cannot prune.
            if h == Head::Estimate1 && cfg.stages == 1 && weights.get(&names::head_weight(h.name(), 1)).is_none() {
                continue;
            }
            let act = match h {
                Head::Estimate1 | Head::Estimate2 => Act::Sigmoid,
                _ => Act::Tanh,
            };
            heads[h.index()] = Some(nn::Head::load(&weights, h.name(), cfg.latent, &cfg.head_widths, h.out_dim(), act)?);
        }
        let template = match cfg.template {
            TemplateKind::Sphere2562 => {
                let m = crate::mesh::template::sphere2562();
                Template { positions: m.positions, faces: m.faces }
            }
            TemplateKind::Embedded => load_template(&weights)?,
        };
        Ok(Engine {
            weights,
            cfg,
            encoder,
            heads,
            template,
            ctx: Ctx { isa, threads },
            clock: opts.clock.or_else(default_clock),
        })
    }

    /// The architecture the weights declare.
    pub fn config(&self) -> &ModelConfig {
        &self.cfg
    }

    /// The weights this engine runs.
    pub fn weights(&self) -> &Weights<'w> {
        &self.weights
    }

    /// The instruction set the kernels use.
    pub fn isa(&self) -> Isa {
        self.ctx.isa
    }

    /// Kernel worker threads.
    pub fn threads(&self) -> usize {
        self.ctx.threads
    }

    /// The initial mesh (positions, faces).
    pub fn template(&self) -> (&[[f32; 3]], &[[u32; 3]]) {
        (&self.template.positions, &self.template.faces)
    }

    /// Multiply-adds of one encoder pass (0 for the point encoder).
    pub fn encoder_macs(&self) -> u64 {
        match &self.encoder {
            Encoder::Image(r) => r.macs(),
            Encoder::Points(_) => 0,
        }
    }

    /// Multiply-adds per point of `head` (0 if absent).
    pub fn head_macs_per_point(&self, head: Head) -> u64 {
        self.heads[head.index()].as_ref().map_or(0, |h| h.macs_per_point())
    }

    /// True when the weights include `head`.
    pub fn has_head(&self, head: Head) -> bool {
        self.heads[head.index()].is_some()
    }

    pub(crate) fn now(&self) -> f64 {
        self.clock.map_or(0.0, |c| c())
    }

    /// The preprocessed model input of `image` (CHW f32, `input_size` square).
    pub fn preprocess(&self, image: &ImageView<'_>) -> Result<Vec<f32>> {
        preprocess::image_to_tensor(image, self.cfg.input_size, &self.cfg)
    }

    /// Encode an already preprocessed CHW input to the latent vector.
    pub fn encode_tensor(&self, chw: &[f32]) -> Result<Vec<f32>> {
        match &self.encoder {
            Encoder::Image(r) => r.forward(&Store::new(&self.weights), &self.ctx, &mut Scratch::default(), chw),
            Encoder::Points(_) => bail!(InvalidOptions, "this model encodes point clouds, not images"),
        }
    }

    /// Preprocess and encode an image.
    pub fn encode_image(&self, image: &ImageView<'_>) -> Result<Vec<f32>> {
        let x = self.preprocess(image)?;
        self.encode_tensor(&x)
    }

    /// Encode a point cloud (point-cloud models only).
    pub fn encode_points(&self, points: &[[f32; 3]]) -> Result<Vec<f32>> {
        match &self.encoder {
            Encoder::Points(p) => p.forward(&Store::new(&self.weights), &self.ctx, &mut Scratch::default(), points),
            Encoder::Image(_) => bail!(InvalidOptions, "this model encodes images, not point clouds"),
        }
    }

    /// Evaluate `head` at `points` for `latent`: one row of `head.out_dim()` values per point, after the
    /// head's tanh or sigmoid.
    pub fn head(&self, head: Head, latent: &[f32], points: &[[f32; 3]]) -> Result<Vec<f32>> {
        let h = self.heads[head.index()]
            .as_ref()
            .ok_or_else(|| err!(InvalidOptions, "the model has no '{}' head (it was trained for {} stage(s))", head.name(), self.cfg.stages))?;
        let st = Store::new(&self.weights);
        let bias = h.latent_bias(&st, &self.ctx, latent)?;
        Ok(h.forward(&st, &self.ctx, &mut Scratch::default(), &bias, points))
    }

    pub(crate) fn head_with(&self, head: Head, latent: &[f32], points: &[[f32; 3]], s: &mut Scratch) -> Result<Vec<f32>> {
        let h = self.heads[head.index()]
            .as_ref()
            .ok_or_else(|| err!(InvalidOptions, "the model has no '{}' head (it was trained for {} stage(s))", head.name(), self.cfg.stages))?;
        let st = Store::new(&self.weights);
        let bias = h.latent_bias(&st, &self.ctx, latent)?;
        Ok(h.forward(&st, &self.ctx, s, &bias, points))
    }

    /// Reconstruct a mesh from an image.
    pub fn reconstruct(&self, image: &ImageView<'_>, opts: &ReconstructOptions) -> Result<Reconstruction> {
        let t0 = self.now();
        let z = self.encode_image(image)?;
        let enc = self.now() - t0;
        pipeline::run(self, &z, opts, enc)
    }

    /// Reconstruct a mesh from a point cloud (point-cloud models).
    pub fn reconstruct_points(&self, points: &[[f32; 3]], opts: &ReconstructOptions) -> Result<Reconstruction> {
        let t0 = self.now();
        let z = self.encode_points(points)?;
        let enc = self.now() - t0;
        pipeline::run(self, &z, opts, enc)
    }

    /// Run the decoders on a given latent vector.
    pub fn reconstruct_latent(&self, latent: &[f32], opts: &ReconstructOptions) -> Result<Reconstruction> {
        if latent.len() != self.cfg.latent {
            bail!(InvalidOptions, "latent has {} values, the model expects {}", latent.len(), self.cfg.latent);
        }
        pipeline::run(self, latent, opts, 0.0)
    }
}

fn load_template(w: &Weights<'_>) -> Result<Template> {
    let v = w.get("template.vertices").ok_or_else(|| err!(MissingTensor, "tensor 'template.vertices' is missing (template = embedded)"))?;
    let f = w.get("template.faces").ok_or_else(|| err!(MissingTensor, "tensor 'template.faces' is missing (template = embedded)"))?;
    if v.info.shape.len() != 2 || v.info.shape[1] != 3 || f.info.shape.len() != 2 || f.info.shape[1] != 3 {
        bail!(ShapeMismatch, "template tensors must be [V,3] and [F,3], got {:?} and {:?}", v.info.shape, f.info.shape);
    }
    let pv = v.to_f32()?;
    let fv = f.to_u32()?;
    let nv = v.info.shape[0];
    if nv == 0 || fv.is_empty() || fv.iter().any(|&i| i as usize >= nv) || pv.iter().any(|x| !x.is_finite()) {
        bail!(Config, "embedded template has out-of-range face indices or non-finite vertices");
    }
    Ok(Template {
        positions: pv.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        faces: fv.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
    })
}
