//! The facade every front end calls: load weights once, then reconstruct meshes.

use alloc::vec::Vec;

use crate::config::{names, EncoderKind, ModelConfig, TemplateKind};
use crate::error::{bail, err, try_collect, Result};
use crate::format::Weights;
use crate::kernels::{Act, Ctx, Scratch};
use crate::nn::{self, PointNet, ResNet18, Store};
pub use crate::nn::{Packing, Precision};
use crate::pipeline::{self, Model, PruneOutcome, ReconstructOptions, Reconstruction, Sampling};
use crate::topology::sampling::Samples;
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
    /// Arithmetic of the per-point MLP heads ([`Precision::F32`] by default). [`Precision::Bf16`]
    /// is opt-in reduced precision for x86-64 CPUs with AVX512-BF16 on the [`Isa::Avx512`]
    /// kernels; elsewhere (or with another `isa` forced) [`Engine::new`] returns an
    /// `InvalidOptions` error. Its GEMMs run on AMX-BF16 tiles where the CPU has them and the OS
    /// lets this process use them (Linux with `std`), else on AVX512-BF16
    /// ([`Engine::head_kernel_name`]; `TMNET_BF16_KERNEL=avx512bf16|amx` overrides).
    pub precision: Precision,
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
    precision: Precision,
    /// Kernel scratch buffers kept between encoder calls (one per concurrent caller), so a call
    /// does not re-grow and re-fault them.
    #[cfg(feature = "std")]
    scratch: std::sync::Mutex<Vec<Scratch>>,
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
    /// presence and shape, borrows aligned f32 tensors without copying, and prepares the weights
    /// that pay for it ([`Packing::Auto`]; see [`Engine::with_packing`]).
    pub fn new(weights: Weights<'w>, opts: EngineOptions) -> Result<Self> {
        Self::with_packing(weights, opts, Packing::Auto)
    }

    /// [`Engine::new`] with a choice of how much is packed or transformed once at load
    /// ([`Packing::None`]: nothing, every layer runs on the file's bytes; [`Packing::All`]: every
    /// convolution too). [`Engine::prepared_bytes`] tells how much memory that holds.
    pub fn with_packing(weights: Weights<'w>, opts: EngineOptions, packing: Packing) -> Result<Self> {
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
        if opts.precision == Precision::Bf16 {
            if !simd::bf16_available() {
                bail!(InvalidOptions, "precision bf16 needs an x86-64 CPU with AVX512-BF16 (and AVX-512F/BW/VL), which this machine lacks");
            }
            if isa != Isa::Avx512 {
                bail!(
                    InvalidOptions,
                    "precision bf16 runs only with the avx512 instruction set, but '{}' was chosen{}",
                    isa.name(),
                    if opts.isa.is_some() { "" } else { " (TMNET_ISA)" }
                );
            }
        }
        let threads = if opts.threads == 0 { default_threads() } else { opts.threads.min(64) };
        let encoder = match cfg.encoder {
            EncoderKind::ResNet18 => Encoder::Image(ResNet18::load(&weights, isa, packing, cfg.input_size, cfg.encoder_width, cfg.latent)?),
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
            // Estimators: sigmoid, and the model's per-sample input; the others tanh on xyz.
            let (act, pdim) = match h {
                Head::Estimate1 | Head::Estimate2 => (Act::Sigmoid, cfg.estimator_input.point_dim()),
                _ => (Act::Tanh, 3),
            };
            heads[h.index()] = Some(nn::Head::load_with(&weights, isa, packing, opts.precision, h.name(), pdim, cfg.latent, &cfg.head_widths, h.out_dim(), act)?);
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
            precision: opts.precision,
            #[cfg(feature = "std")]
            scratch: std::sync::Mutex::new(Vec::new()),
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

    /// The arithmetic of the per-point MLP heads.
    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// The GEMM kernel of the MLP heads' per-point layers after the first: the bf16 one with
    /// [`Precision::Bf16`] (`amx-bf16-gemm-bf16-32x32` where this process may use AMX tiles,
    /// else `avx512bf16-gemm-bf16-8x48`), the f32 kernel of [`Engine::isa`] otherwise.
    pub fn head_kernel_name(&self) -> &'static str {
        self.heads.iter().flatten().find_map(|h| h.bf16_kernel_name()).unwrap_or_else(|| crate::kernels::kernel_name(self.ctx.isa))
    }

    /// Kernel worker threads.
    pub fn threads(&self) -> usize {
        self.ctx.threads
    }

    /// The initial mesh (positions, faces).
    pub fn template(&self) -> (&[[f32; 3]], &[[u32; 3]]) {
        (&self.template.positions, &self.template.faces)
    }

    /// Bytes this engine holds beside the weights file: packed or transformed weights and tensors
    /// converted from f16 / bf16 / int8 (the template and per-call buffers not included). Encoder
    /// convolutions that are not prepared count nothing, whatever their storage type.
    pub fn prepared_bytes(&self) -> usize {
        let enc = match &self.encoder {
            Encoder::Image(r) => r.prepared_bytes(),
            Encoder::Points(p) => p.prepared_bytes(),
        };
        enc + self.heads.iter().flatten().map(|h| h.prepared_bytes()).sum::<usize>()
    }

    /// The algorithm of each encoder convolution in forward order (`"winograd-f2x2-3x3"`,
    /// `"gemm"`, `"gemm-t"`, or `"plain"` for weights run as stored); empty for the point encoder.
    pub fn encoder_algorithms(&self) -> Vec<&'static str> {
        match &self.encoder {
            Encoder::Image(r) => r.conv_algorithms(),
            Encoder::Points(_) => Vec::new(),
        }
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
            Encoder::Image(r) => self.with_scratch(|s| r.forward(&Store::new(&self.weights), &self.ctx, s, chw)),
            Encoder::Points(_) => bail!(InvalidOptions, "this model encodes point clouds, not images"),
        }
    }

    /// Runs `f` with a scratch from the pool (a fresh one without `std`).
    fn with_scratch<T>(&self, f: impl FnOnce(&mut Scratch) -> T) -> T {
        #[cfg(feature = "std")]
        {
            let taken = self.scratch.lock().unwrap_or_else(|e| e.into_inner()).pop();
            let mut s = taken.unwrap_or_default();
            let out = f(&mut s);
            self.scratch.lock().unwrap_or_else(|e| e.into_inner()).push(s);
            out
        }
        #[cfg(not(feature = "std"))]
        {
            f(&mut Scratch::default())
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
            Encoder::Points(p) => self.with_scratch(|s| p.forward(&Store::new(&self.weights), &self.ctx, s, points)),
            Encoder::Image(_) => bail!(InvalidOptions, "this model encodes images, not point clouds"),
        }
    }

    /// Evaluate `head` at `points` for `latent`: one row of `head.out_dim()` values per point, after the
    /// head's tanh or sigmoid. For heads with 3 inputs per point (every head but the estimators of
    /// models whose `estimator_input` is not `xyz`, which take [`Engine::head_rows`]).
    pub fn head(&self, head: Head, latent: &[f32], points: &[[f32; 3]]) -> Result<Vec<f32>> {
        self.with_scratch(|s| self.head_with(head, latent, points, s))
    }

    /// [`Engine::head`] on rows of [`Engine::head_point_dim`] values per point (for the
    /// estimators: the rows of `topology::features::estimator_rows`).
    pub fn head_rows(&self, head: Head, latent: &[f32], rows: &[f32]) -> Result<Vec<f32>> {
        self.with_scratch(|s| self.head_rows_with(head, latent, rows, s))
    }

    /// Values per point `head` takes (3; the estimators: the model's
    /// `estimator_input.point_dim()`); 0 when the model lacks the head.
    pub fn head_point_dim(&self, head: Head) -> usize {
        self.heads[head.index()].as_ref().map_or(0, |h| h.point_dim())
    }

    fn loaded_head(&self, head: Head) -> Result<&nn::Head> {
        self.heads[head.index()]
            .as_ref()
            .ok_or_else(|| err!(InvalidOptions, "the model has no '{}' head (it was trained for {} stage(s))", head.name(), self.cfg.stages))
    }

    pub(crate) fn head_with(&self, head: Head, latent: &[f32], points: &[[f32; 3]], s: &mut Scratch) -> Result<Vec<f32>> {
        let pd = self.loaded_head(head)?.point_dim();
        if pd != 3 {
            bail!(InvalidOptions, "the '{}' head takes {} values per point (estimator input '{}'): use head_rows", head.name(), pd, self.cfg.estimator_input.name());
        }
        self.head_rows_with(head, latent, points.as_flattened(), s)
    }

    pub(crate) fn head_rows_with(&self, head: Head, latent: &[f32], rows: &[f32], s: &mut Scratch) -> Result<Vec<f32>> {
        let h = self.loaded_head(head)?;
        if !rows.len().is_multiple_of(h.point_dim()) {
            bail!(InvalidOptions, "the '{}' head takes {} values per point; {} values are no whole number of points", head.name(), h.point_dim(), rows.len());
        }
        let st = Store::new(&self.weights);
        let bias = h.latent_bias(&st, &self.ctx, latent)?;
        h.try_forward_rows(&st, &self.ctx, s, &bias, rows).map_err(|e| e.context(format_args!("head {}", head.name())))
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

    /// One stage's topology modification with the per-sample errors from `errors` instead of the
    /// stage's error estimator: the pipeline's samples of the live faces of (`positions`, the
    /// template's faces) for `stage` (1 or 2; the same seeded stream and counts as
    /// [`Engine::reconstruct`]), its `max e^2 > tau / 10` rule and its cleanup, updating `alive`.
    /// `errors` gets the samples and returns one unsquared error per sample; giving it each
    /// sample's true distance to the ground truth prunes as a perfect estimator would
    /// (`tmnet-lite eval --oracle-tau`). `positions` is typically
    /// [`Reconstruction::template_positions`] of a one-stage, unpruned reconstruction.
    ///
    /// Errors: `stage` not 1 or 2, or `positions`/`alive` not covering the template:
    /// [`ErrorKind::InvalidOptions`](crate::ErrorKind::InvalidOptions); `errors` failing or
    /// returning a count other than one per sample: its error, or `InvalidOptions`; every face
    /// removed: [`ErrorKind::DegenerateMesh`](crate::ErrorKind::DegenerateMesh).
    #[allow(clippy::too_many_arguments)]
    pub fn prune_on_errors(
        &self,
        positions: &[[f32; 3]],
        alive: &mut [bool],
        stage: u32,
        tau: f32,
        sampling: &Sampling,
        errors: impl FnOnce(&Samples) -> Result<Vec<f32>>,
    ) -> Result<PruneOutcome> {
        pipeline::prune_on_errors(self, positions, alive, stage, tau, sampling, errors)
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
        positions: try_collect(pv.chunks_exact(3).map(|c| [c[0], c[1], c[2]]), "the embedded template's vertices")?,
        faces: try_collect(fv.chunks_exact(3).map(|c| [c[0], c[1], c[2]]), "the embedded template's faces")?,
    })
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::*;
    use crate::config::ModelConfig;
    use crate::format::{DType, WeightsWriter};
    use alloc::format;

    fn model() -> Vec<u8> {
        model_as(DType::F32)
    }

    /// A small random model of every stage (encoder width 8, latent 16, heads 24-12-8) stored as
    /// `dtype`; every value is an f16 value, so f32 and f16 files hold the same numbers.
    fn model_as(dtype: DType) -> Vec<u8> {
        model_with(dtype, 8)
    }

    /// [`model_as`] with encoder width `width`: convolutions from an LCG, the fc and the heads
    /// from a fixed integer pattern, every value rounded to f16; int8 only for tensors of rank >= 2
    /// (per-row scales, biases f32), as the converter does.
    fn model_with(dtype: DType, width: usize) -> Vec<u8> {
        use crate::testing::{write_model, Lcg, Slot, SlotKind};
        let mut cfg = ModelConfig::authors_svr();
        (cfg.input_size, cfg.latent, cfg.encoder_width, cfg.head_widths) = (64, 16, width, alloc::vec![24, 12, 8]);
        let mut rng = Lcg(11);
        let h = |v: f32| half::f16::from_f32(v).to_f32();
        write_model(&cfg, None, &mut |s: &Slot| {
            let n = s.numel();
            let pattern = |scale: f32| (0..n).map(|i| h(((i * 7919 % 2003) as f32 / 1001.5 - 1.0) * scale)).collect();
            let v: Vec<f32> = match s.kind {
                SlotKind::ConvWeight { fan_in, .. } => (0..n).map(|_| h(rng.next() * (2.0 / fan_in as f32).sqrt())).collect(),
                SlotKind::ConvBias => (0..n).map(|_| h(rng.next() * 0.05)).collect(),
                SlotKind::FcWeight { .. } => pattern(0.2),
                SlotKind::HeadWeight { fan_in, .. } => pattern(1.5 / (fan_in as f32).sqrt()),
                _ => pattern(0.1),
            };
            Some((v, if dtype == DType::I8 && s.shape.len() < 2 { DType::F32 } else { dtype }))
        })
    }

    fn input() -> Vec<f32> {
        (0..3 * 64 * 64).map(|i| ((i * 31 % 97) as f32 / 48.5) - 1.0).collect()
    }

    #[test]
    fn more_threads_give_the_bits_of_one_thread() {
        let bytes = model();
        let x = input();
        let opts = ReconstructOptions { tau: Some([0.5, 0.3]), ..Default::default() };
        for packing in [Packing::Auto, Packing::All, Packing::None] {
            let run = |threads| {
                let e = Engine::with_packing(Weights::from_bytes(&bytes).unwrap(), EngineOptions { threads, ..Default::default() }, packing).unwrap();
                let z = e.encode_tensor(&x).unwrap();
                // Enough points for several MLP chunks, and a ragged last one.
                let pts: Vec<[f32; 3]> = (0..3 * nn::CHUNK + 37).map(|i| [(i % 13) as f32 * 0.1 - 0.6, (i % 7) as f32 * 0.2 - 0.6, (i % 5) as f32 * 0.3 - 0.6]).collect();
                let h = e.head(Head::Estimate1, &z, &pts).unwrap();
                let r = e.reconstruct_latent(&z, &opts).unwrap();
                (z, h, r.template_positions, r.mesh.faces)
            };
            let one = run(1);
            for threads in [2, 3] {
                assert!(run(threads) == one, "{packing:?}: {threads} threads differ from 1");
            }
        }
    }

    #[test]
    fn packing_choices_agree() {
        let bytes = model();
        let x = input();
        let z_of = |p| Engine::with_packing(Weights::from_bytes(&bytes).unwrap(), EngineOptions { threads: 1, ..Default::default() }, p).unwrap().encode_tensor(&x).unwrap();
        let (a, n, all) = (z_of(Packing::Auto), z_of(Packing::None), z_of(Packing::All));
        let scale = n.iter().fold(1e-3f32, |m, v| m.max(v.abs()));
        for other in [&a, &all] {
            let d = other.iter().zip(&n).fold(0f32, |m, (p, q)| m.max((p - q).abs()));
            assert!(d / scale < 1e-4, "packed and plain encoders differ by {d}");
        }
        let e = Engine::new(Weights::from_bytes(&bytes).unwrap(), EngineOptions::default()).unwrap();
        assert!(e.prepared_bytes() > 0);
        assert_eq!(e.encoder_algorithms().len(), 20);
    }

    #[test]
    fn bf16_heads_track_f32_and_reconstruct() {
        let bytes = model();
        let x = input();
        let mk = |precision, isa, threads| {
            Engine::new(Weights::from_bytes(&bytes).unwrap(), EngineOptions { isa, threads, precision, ..Default::default() })
        };
        // bf16 with any other instruction set is a typed error, on every host.
        for isa in [Isa::Avx2, Isa::Generic] {
            let e = mk(Precision::Bf16, Some(isa), 1).unwrap_err();
            assert_eq!(e.kind(), crate::ErrorKind::InvalidOptions, "{e}");
            assert!(e.message().contains("bf16"), "{e}");
        }
        if !simd::bf16_available() {
            let e = mk(Precision::Bf16, None, 1).unwrap_err();
            assert_eq!(e.kind(), crate::ErrorKind::InvalidOptions, "{e}");
            assert!(e.message().contains("AVX512-BF16"), "{e}");
            std::eprintln!("bf16_heads_track_f32_and_reconstruct: bf16 part skipped, this host has no AVX512-BF16");
            return;
        }
        #[cfg(target_arch = "x86_64")]
        bf16_part(&mk, &x);
        #[cfg(not(target_arch = "x86_64"))]
        let _ = x;
    }

    /// The bf16 half of `bf16_heads_track_f32_and_reconstruct` (x86-64 hosts with AVX512-BF16).
    #[cfg(target_arch = "x86_64")]
    fn bf16_part<'a>(mk: &dyn Fn(Precision, Option<Isa>, usize) -> Result<Engine<'a>>, x: &[f32]) {
        let e32 = mk(Precision::F32, Some(Isa::Avx512), 1).unwrap();
        let e16 = mk(Precision::Bf16, Some(Isa::Avx512), 1).unwrap();
        assert_eq!((e32.precision(), e16.precision()), (Precision::F32, Precision::Bf16));
        // The encoder stays f32.
        let z = e32.encode_tensor(x).unwrap();
        assert!(z == e16.encode_tensor(x).unwrap());
        let pts: Vec<[f32; 3]> = (0..3 * nn::CHUNK + 37).map(|i| [(i % 13) as f32 * 0.1 - 0.6, (i % 7) as f32 * 0.2 - 0.6, (i % 5) as f32 * 0.3 - 0.6]).collect();
        let e16x2 = mk(Precision::Bf16, Some(Isa::Avx512), 2).unwrap();
        for h in Head::ALL {
            let (a, b) = (e32.head(h, &z, &pts).unwrap(), e16.head(h, &z, &pts).unwrap());
            let d = a.iter().zip(&b).fold(0f32, |m, (p, q)| m.max((p - q).abs()));
            let mean = a.iter().zip(&b).map(|(p, q)| (p - q).abs() as f64).sum::<f64>() / a.len() as f64;
            std::eprintln!("bf16 vs f32, head {}: max |diff| {d:.2e}, mean {mean:.2e}", h.name());
            // Measured on this model: max 1.4e-3 (the tanh heads), mean 2.5e-4.
            assert!(d < 5e-3 && mean < 1e-3, "{}: bf16 head differs from f32 by {d} (mean {mean})", h.name());
            assert!(b == e16x2.head(h, &z, &pts).unwrap(), "bf16 {}: 2 threads differ from 1", h.name());
        }
        // Whole reconstructions: valid meshes; with thresholds that prune nothing, the faces of
        // f32. (tau (0.5, 0.3) sits right at this random model's estimator outputs, so pruning
        // there flips with the rounding: f32 keeps 17 faces, bf16 none, which is a DegenerateMesh
        // error; only validity is checked.)
        for tau in [[0.5, 0.3], [5.0, 5.0], [10.0, 10.0]] {
            let opts = ReconstructOptions { tau: Some(tau), ..Default::default() };
            let r32 = e32.reconstruct_latent(&z, &opts).unwrap();
            let r16 = match e16.reconstruct_latent(&z, &opts) {
                Ok(r) => r,
                // Pruning every face is a typed error, not an empty mesh.
                Err(e) if tau[0] < 1.0 && e.kind() == crate::ErrorKind::DegenerateMesh => {
                    std::eprintln!("tau {tau:?}: bf16 pruned every face ({e}); f32 kept {} faces", r32.mesh.faces.len());
                    continue;
                }
                Err(e) => panic!("bf16 reconstruction at tau {tau:?}: {e}"),
            };
            r16.mesh.validate().unwrap();
            std::eprintln!("tau {tau:?}: bf16 {} faces, f32 {} faces", r16.mesh.faces.len(), r32.mesh.faces.len());
            if tau[0] >= 10.0 {
                assert!(!r16.mesh.faces.is_empty() && r16.mesh.faces == r32.mesh.faces);
                let d = r16.mesh.positions.iter().flatten().zip(r32.mesh.positions.iter().flatten()).fold(0f32, |m, (p, q)| m.max((p - q).abs()));
                std::eprintln!("  max vertex |diff| {d:.2e}");
                assert!(d < 1e-2, "bf16 vertices differ from f32 by {d}");
            }
        }
        // The kernel in use: AMX tiles wherever this process may use them (unless
        // TMNET_BF16_KERNEL says otherwise).
        let want = crate::kernels::Bf16Kernel::detect().expect("bf16 available").name();
        if std::env::var_os("TMNET_BF16_KERNEL").is_none() {
            assert_eq!(want == crate::kernels::AMX_BF16_KERNEL_NAME, simd::amx_bf16_available());
        }
        assert_eq!((e16.head_kernel_name(), e16x2.head_kernel_name()), (want, want));
        assert_eq!(e32.head_kernel_name(), crate::kernels::kernel_name(Isa::Avx512));
        std::eprintln!("bf16 head kernel: {}", e16.head_kernel_name());
        // Packed bf16 head weights take half the bytes of packed f32 (the first layers' xyz
        // columns stay f32). The AMX layout pads k to 32 and rows to 16, more than the
        // 12- and 8-wide layers of this tiny model save, so there it holds only up to that.
        if want == crate::kernels::BF16_KERNEL_NAME {
            assert!(e16.prepared_bytes() < e32.prepared_bytes(), "{} vs {}", e16.prepared_bytes(), e32.prepared_bytes());
        } else {
            // Per head: layers 24x12 and 12x8 (and 8xout) padded to 16 x 32 bf16, at most 3 KB.
            assert!(e16.prepared_bytes() < e32.prepared_bytes() + 5 * 3 * 1024, "{} vs {}", e16.prepared_bytes(), e32.prepared_bytes());
        }
    }

    #[test]
    fn pruning_every_face_is_a_typed_error_not_an_empty_mesh() {
        let bytes = model();
        let e = Engine::new(Weights::from_bytes(&bytes).unwrap(), EngineOptions::default()).unwrap();
        let z = e.encode_tensor(&input()).unwrap();
        // tau 0 with a sample on every live face: every face's error (a sigmoid, > 0) exceeds
        // the threshold.
        let all = ReconstructOptions { tau: Some([0.0, 0.0]), min_samples_per_face: 1, ..Default::default() };
        let err = match e.reconstruct_latent(&z, &all) {
            Ok(r) => panic!("expected an error, got a mesh of {} faces", r.mesh.faces.len()),
            Err(err) => err,
        };
        assert_eq!(err.kind(), crate::ErrorKind::DegenerateMesh, "{err}");
        assert!(err.message().contains("removed every face"), "{err}");
        // Without pruning the same model gives the whole deformed template.
        let r = e.reconstruct_latent(&z, &ReconstructOptions { prune: false, ..Default::default() }).unwrap();
        assert_eq!(r.mesh.faces.len(), e.template().1.len());
    }

    /// The same model with every tensor widened to f32 as the loader sees it (int8 dequantized
    /// with its scales), stored as f32.
    fn f32_twin(bytes: &[u8]) -> Vec<u8> {
        let w = Weights::from_bytes(bytes).unwrap();
        let mut out = WeightsWriter::new();
        out.meta_all(w.metadata());
        for t in w.tensors() {
            match t.dtype {
                _ if t.name.ends_with(".scale") => {}
                DType::F32 | DType::F16 | DType::BF16 | DType::I8 => drop(out.f32(&t.name, &t.shape, &w.f32(&t.name, &t.shape).unwrap(), DType::F32).unwrap()),
                d => drop(out.raw(&t.name, d, &t.shape, w.get(&t.name).unwrap().bytes.to_vec()).unwrap()),
            }
        }
        out.to_bytes()
    }

    #[test]
    fn a_half_precision_file_computes_what_its_f32_twin_does() {
        let (f32s, f16s) = (model_as(DType::F32), model_as(DType::F16));
        let x = input();
        let opts = ReconstructOptions { tau: Some([0.5, 0.3]), ..Default::default() };
        let run = |bytes: &[u8], packing| {
            let e = Engine::with_packing(Weights::from_bytes(bytes).unwrap(), EngineOptions { threads: 1, ..Default::default() }, packing).unwrap();
            let z = e.encode_tensor(&x).unwrap();
            let r = e.reconstruct_latent(&z, &opts).unwrap();
            (z, r.template_positions, r.mesh.faces)
        };
        // The same algorithm for every convolution on both sides: bit for bit.
        for packing in [Packing::Auto, Packing::All, Packing::None] {
            assert!(run(&f32s, packing) == run(&f16s, packing), "{packing:?}");
        }
        // The f16 file keeps W1 of every head and every encoder convolution in f16 (widened per
        // call), not as f32.
        let e16 = Engine::with_packing(Weights::from_bytes(&f16s).unwrap(), EngineOptions::default(), Packing::None).unwrap();
        let e32 = Engine::with_packing(Weights::from_bytes(&f32s).unwrap(), EngineOptions::default(), Packing::None).unwrap();
        let w = Weights::from_bytes(&f16s).unwrap();
        let as_f32 = |keep: &dyn Fn(&str) -> bool| -> usize { w.tensors().iter().filter(|t| keep(&t.name)).map(|t| t.numel() * 4).sum() };
        let everything = as_f32(&|n| n != "template.vertices" && n != "template.faces");
        let w1s = as_f32(&|n| n.ends_with(".l1.weight") && !n.starts_with("encoder."));
        let convs = as_f32(&|n| n.starts_with("encoder.") && n.ends_with(".weight") && n != "encoder.fc.weight");
        assert!(w1s > 0 && convs > 0);
        // Everything converted except the convolutions and W1's latent columns (its xyz columns
        // are kept as f32).
        assert!(e16.prepared_bytes() <= everything - w1s - convs + 5 * 24 * 3 * 4, "{} vs {} - {} - {}", e16.prepared_bytes(), everything, w1s, convs);
        assert_eq!(e16.encoder_algorithms(), e32.encoder_algorithms());
        assert!(e16.encoder_algorithms().iter().all(|a| *a == "plain"));
        assert_eq!(e32.prepared_bytes(), 0);
    }

    #[test]
    fn narrow_encoder_weights_give_the_f32_bits_under_every_packing() {
        // Encoder width 32 at 64 pixels: layers 3-4 have convolutions above the 128 K parameters
        // that Auto always prepares and too few tiles for Winograd, so Auto runs them on the
        // file's bytes ("plain"), as it does for layer 4 of the authors' network.
        let x = input();
        // Thresholds this random model's estimators stay below (tau 0.5 / 0.3 prunes every face).
        let opts = ReconstructOptions { tau: Some([5.0, 5.0]), ..Default::default() };
        fn engine(bytes: &[u8], isa: Isa, packing: Packing, threads: usize) -> Engine<'_> {
            Engine::with_packing(Weights::from_bytes(bytes).unwrap(), EngineOptions { isa: Some(isa), threads, ..Default::default() }, packing).unwrap()
        }
        let run = |e: &Engine<'_>| {
            let z = e.encode_tensor(&x).unwrap();
            let r = e.reconstruct_latent(&z, &opts).unwrap();
            (z, r.template_positions, r.mesh.faces)
        };
        for dtype in [DType::F16, DType::BF16, DType::I8] {
            let narrow = model_with(dtype, 32);
            let twin = f32_twin(&narrow);
            let w = Weights::from_bytes(&narrow).unwrap();
            for isa in simd::available() {
                let hw = simd::widens_in_hardware(isa);
                let mut latents = Vec::new();
                for packing in [Packing::Auto, Packing::All, Packing::None] {
                    // Where the widening is software, Auto prepares every narrow convolution
                    // (here all of them), as All does.
                    let twin_packing = if packing == Packing::Auto && !hw { Packing::All } else { packing };
                    let (en, et) = (engine(&narrow, isa, packing, 1), engine(&twin, isa, twin_packing, 1));
                    let algos = en.encoder_algorithms();
                    assert_eq!(algos, et.encoder_algorithms(), "{isa} {dtype:?} {packing:?}");
                    let plain = algos.iter().filter(|a| **a == "plain").count();
                    match packing {
                        Packing::Auto => assert_eq!(plain, if hw { 7 } else { 0 }, "{isa} {dtype:?}: {algos:?}"),
                        Packing::All => assert_eq!(plain, 0),
                        Packing::None => assert_eq!(plain, algos.len()),
                    }
                    // Same algorithms, the same summation order, exact widening: bit for bit,
                    // and for any thread count.
                    let one = run(&en);
                    assert!(one == run(&et), "{isa} {dtype:?} {packing:?}: differs from the f32 twin");
                    for threads in [2, 3] {
                        assert!(one == run(&engine(&narrow, isa, packing, threads)), "{isa} {dtype:?} {packing:?}: {threads} threads differ from 1");
                    }
                    latents.push(one.0);
                }
                // Across packings the algorithms differ (Winograd, transposed GEMM): within 1e-4
                // of the largest latent value, as for f32 files (`packing_choices_agree`).
                let scale = latents[2].iter().fold(1e-3f32, |m, v| m.max(v.abs()));
                for other in &latents[..2] {
                    let d = other.iter().zip(&latents[2]).fold(0f32, |m, (p, q)| m.max((p - q).abs()));
                    assert!(d / scale < 1e-4, "{isa} {dtype:?}: packings differ by {d}");
                }
                let (na, ta, nall) = (engine(&narrow, isa, Packing::Auto, 1), engine(&twin, isa, Packing::Auto, 1), engine(&narrow, isa, Packing::All, 1));
                if !hw {
                    assert_eq!(na.prepared_bytes(), nall.prepared_bytes(), "{isa} {dtype:?}");
                    continue;
                }
                // Auto holds what the f32 twin's Auto holds, plus the converted biases and fc
                // weights (and an int8 W1): the encoder convolutions it does not prepare stay in
                // the file.
                let small: usize = w
                    .tensors()
                    .iter()
                    .filter(|t| t.dtype != DType::F32 && (t.shape.len() == 1 || t.name == "encoder.fc.weight"))
                    .map(|t| t.numel() * 4)
                    .sum();
                let w1_i8: usize = if dtype == DType::I8 { w.tensors().iter().filter(|t| t.name.ends_with(".l1.weight") && !t.name.starts_with("encoder.")).map(|t| t.numel() * 4).sum() } else { 0 };
                assert_eq!(na.prepared_bytes(), ta.prepared_bytes() + small + w1_i8, "{isa} {dtype:?}");
                let names = conv_names();
                let unprepared: usize = na.encoder_algorithms().iter().zip(&names).filter(|(a, _)| **a == "plain").map(|(_, n)| w.get(&format!("{n}.weight")).unwrap().info.numel() * 4).sum();
                assert!(unprepared > 0);
                assert!(nall.prepared_bytes() >= na.prepared_bytes() + unprepared, "{isa} {dtype:?}: All {} vs Auto {} + {unprepared}", nall.prepared_bytes(), na.prepared_bytes());
            }
        }
    }

    /// The encoder convolutions in [`Engine::encoder_algorithms`] order.
    fn conv_names() -> Vec<alloc::string::String> {
        let mut v = alloc::vec![alloc::string::String::from("encoder.conv1")];
        for l in 1..=4 {
            for b in 0..2 {
                v.push(format!("encoder.layer{l}.{b}.conv1"));
                v.push(format!("encoder.layer{l}.{b}.conv2"));
                if b == 0 && l > 1 {
                    v.push(format!("encoder.layer{l}.0.downsample"));
                }
            }
        }
        v
    }
}

/// The engine as the stages see it ([`pipeline::Model`]).
impl Model for Engine<'_> {
    fn config(&self) -> &ModelConfig {
        Engine::config(self)
    }
    fn template(&self) -> (&[[f32; 3]], &[[u32; 3]]) {
        Engine::template(self)
    }
    fn has_head(&self, head: Head) -> bool {
        Engine::has_head(self, head)
    }
    fn run_head(&self, head: Head, latent: &[f32], points: &[[f32; 3]], scratch: &mut Scratch) -> Result<Vec<f32>> {
        self.head_with(head, latent, points, scratch)
    }
    fn run_head_rows(&self, head: Head, latent: &[f32], rows: &[f32], scratch: &mut Scratch) -> Result<Vec<f32>> {
        self.head_rows_with(head, latent, rows, scratch)
    }
    fn now(&self) -> f64 {
        Engine::now(self)
    }
    fn isa(&self) -> Isa {
        Engine::isa(self)
    }
}
