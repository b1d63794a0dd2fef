//! The TMNet stages in the authors' order (`generate.py`):
//!
//! 1. stage 1: `V1 = deform1([V0 ; z])` (absolute coordinates);
//!    sample the surface, estimate the error, prune faces with `max e^2 > tau1 / 10`, clean up;
//! 2. stage 2: `V2 = V1 + deform2([V1 ; z])` (all vertices); sample, estimate, prune with tau2, clean up;
//! 3. stage 3: move every open-boundary vertex by `alpha u1 + beta u2` in the plane of its two
//!    boundary edges, `(alpha, beta) = refine([v ; z])`.
//!
//! Sampling uses the seeded stream of `docs/sampling.md`, so one input and one seed give one mesh.

use alloc::vec::Vec;

use crate::config::ModelConfig;
use crate::engine::Head;
use crate::error::{bail, try_collect, try_vec, Result};
use crate::kernels::Scratch;
use crate::mesh::Mesh;
use crate::simd::Isa;
use crate::config::EstimatorInput;
use crate::topology::{boundary, features, prune, refine, rng::SplitMix64, sampling, stretch};


/// What the stages need of a model: its configuration and template, its heads, a clock and the
/// instruction set the heads run with. [`Engine`](crate::Engine) implements it; the stages know
/// nothing else of the engine (weights, packing, threads).
pub trait Model {
    /// The architecture and defaults (stages, tau, samples, estimator input).
    fn config(&self) -> &ModelConfig;
    /// The template mesh: positions and faces.
    fn template(&self) -> (&[[f32; 3]], &[[u32; 3]]);
    /// True when the model has this head.
    fn has_head(&self, head: Head) -> bool;
    /// `head` on `[point ; latent]` for each point: the outputs, row-major.
    fn run_head(&self, head: Head, latent: &[f32], points: &[[f32; 3]], scratch: &mut Scratch) -> Result<Vec<f32>>;
    /// `head` on `[row ; latent]` for rows of the head's point width (richer estimator inputs).
    fn run_head_rows(&self, head: Head, latent: &[f32], rows: &[f32], scratch: &mut Scratch) -> Result<Vec<f32>>;
    /// Milliseconds on the model's clock (0 without one).
    fn now(&self) -> f64;
    /// The instruction set the heads run with.
    fn isa(&self) -> Isa;
}

/// Default seed of the sampling stream.
pub const DEFAULT_SEED: u64 = 0x5EED_7A4E_7000_0001;

/// Options of one reconstruction.
#[derive(Debug, Clone, PartialEq)]
pub struct ReconstructOptions {
    /// Stages to run (1..=3); `None` runs every stage the model has.
    pub stages: Option<usize>,
    /// Prune faces (false: the deform-only baseline, no pruning and no refinement).
    pub prune: bool,
    /// Thresholds for stages 1 and 2 (`None`: the model's, by default 0.1 and 0.05).
    pub tau: Option<[f32; 2]>,
    /// Surface samples per estimate (`None`: the model's, by default 10 000).
    pub num_samples: Option<usize>,
    /// Extra samples every live face gets before the area-weighted ones (0 = the authors' scheme).
    pub min_samples_per_face: usize,
    /// Seed of the sampling stream.
    pub seed: u64,
    /// Also return each stage's mesh.
    pub keep_stages: bool,
}

impl Default for ReconstructOptions {
    fn default() -> Self {
        ReconstructOptions { stages: None, prune: true, tau: None, num_samples: None, min_samples_per_face: 0, seed: DEFAULT_SEED, keep_stages: false }
    }
}

/// Which intermediate mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StageKind {
    /// V1 on every template face.
    Stage1,
    /// V1 after the first prune.
    Pruned1,
    /// V2 on the faces kept by the first prune.
    Stage2,
    /// V2 after the second prune.
    Pruned2,
    /// V3 (boundary refined) on the faces kept by the second prune.
    Refined,
}

impl StageKind {
    /// File-name suffix (`_gen`, `_gen_pruned`, ... in the authors' `generate.py`).
    pub fn name(self) -> &'static str {
        match self {
            StageKind::Stage1 => "stage1",
            StageKind::Pruned1 => "pruned1",
            StageKind::Stage2 => "stage2",
            StageKind::Pruned2 => "pruned2",
            StageKind::Refined => "refined",
        }
    }
}

/// One intermediate mesh.
#[derive(Debug, Clone)]
pub struct StageMesh {
    /// Which stage.
    pub kind: StageKind,
    /// The compacted mesh.
    pub mesh: Mesh,
}

/// Milliseconds spent in each step (zeros when no clock is available).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[allow(missing_docs)]
pub struct Timings {
    pub encoder_ms: f64,
    pub deform1_ms: f64,
    pub sample1_ms: f64,
    pub estimate1_ms: f64,
    pub prune1_ms: f64,
    pub deform2_ms: f64,
    pub sample2_ms: f64,
    pub estimate2_ms: f64,
    pub prune2_ms: f64,
    pub refine_ms: f64,
    pub total_ms: f64,
}

/// Counts describing the result.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Stages that ran.
    pub stages: usize,
    /// Faces removed by threshold + cleanup at stage 1.
    pub pruned1: usize,
    /// Faces removed at stage 2.
    pub pruned2: usize,
    /// Open-boundary vertices refined at stage 3.
    pub refined_vertices: usize,
}

/// The result of one reconstruction.
#[derive(Debug, Clone)]
pub struct Reconstruction {
    /// The final mesh (unreferenced vertices dropped, indices remapped).
    pub mesh: Mesh,
    /// Every intermediate mesh, when asked for.
    pub stages: Vec<StageMesh>,
    /// Final positions of every template vertex (before compaction), for viewers.
    pub template_positions: Vec<[f32; 3]>,
    /// Per template face: 0 kept, 1 pruned at stage 1, 2 pruned at stage 2.
    pub face_stage: Vec<u8>,
    /// Per template face predicted error (max e^2 over its samples) at stages 1 and 2 (empty if not run).
    pub face_errors: [Vec<f32>; 2],
    /// Per-step timings.
    pub timings: Timings,
    /// The instruction set used.
    pub isa: Isa,
    /// Counts.
    pub stats: Stats,
}


/// Run the decoders for latent `z`.
#[allow(unused_assignments)]
pub(crate) fn run<M: Model + ?Sized>(engine: &M, z: &[f32], opts: &ReconstructOptions, encoder_ms: f64) -> Result<Reconstruction> {
    let cfg = engine.config();
    let stages = opts.stages.unwrap_or(cfg.stages);
    if !(1..=3).contains(&stages) {
        bail!(InvalidOptions, "stages must be 1, 2 or 3, got {}", stages);
    }
    if stages > cfg.stages {
        bail!(InvalidOptions, "{} stage(s) asked, but the model was trained for {}", stages, cfg.stages);
    }
    let tau = opts.tau.unwrap_or(cfg.tau);
    if tau.iter().any(|t| !t.is_finite() || *t < 0.0) {
        bail!(InvalidOptions, "thresholds {:?} must be finite and non-negative", tau);
    }
    let n_samples = opts.num_samples.unwrap_or(cfg.num_samples);
    if n_samples == 0 || n_samples > 10_000_000 || opts.min_samples_per_face > 1000 {
        bail!(InvalidOptions, "num_samples {} must be in 1..=10000000 and min_samples_per_face {} in 0..=1000", n_samples, opts.min_samples_per_face);
    }

    let t_start = engine.now() - encoder_ms;
    let mut t = Timings { encoder_ms, ..Timings::default() };
    let mut stats = Stats { stages, ..Stats::default() };
    let mut scratch = Scratch::default();
    let (v0, faces) = engine.template();
    let nf = faces.len();
    let mut alive = try_vec(nf, true, "the per-face masks")?;
    let mut face_stage = try_vec(nf, 0u8, "the per-face masks")?;
    let mut face_errors: [Vec<f32>; 2] = [Vec::new(), Vec::new()];
    let mut kept: Vec<StageMesh> = Vec::new();
    let keep = |kept: &mut Vec<StageMesh>, kind, pos: &[[f32; 3]], alive: &[bool]| -> Result<()> {
        if opts.keep_stages {
            kept.push(StageMesh { kind, mesh: Mesh::compact(pos, faces, alive)? });
        }
        Ok(())
    };
    let mut clock = engine.now();
    macro_rules! lap {
        ($slot:expr) => {{
            let now = engine.now();
            $slot = now - clock;
            clock = now;
        }};
    }

    // Stage 1: absolute deformation of the template.
    let out = engine.run_head(Head::Deform1, z, v0, &mut scratch)?;
    let mut pos: Vec<[f32; 3]> = try_collect(out.chunks_exact(3).map(|c| [c[0], c[1], c[2]]), "the deformed vertices")?;
    drop(out);
    lap!(t.deform1_ms);
    keep(&mut kept, StageKind::Stage1, &pos, &alive)?;

    let sampling = Sampling { num_samples: n_samples, min_samples_per_face: opts.min_samples_per_face, seed: opts.seed };
    if opts.prune && engine.has_head(Head::Estimate1) {
        let o = estimate_and_prune(engine, z, &pos, &mut alive, 1, tau[0], &sampling, &mut scratch)?;
        (stats.pruned1, face_errors[0]) = (o.pruned, o.face_errors);
        (t.sample1_ms, t.estimate1_ms, t.prune1_ms) = (o.sample_ms, o.estimate_ms, o.prune_ms);
        for (s, &al) in face_stage.iter_mut().zip(&alive) {
            if !al {
                *s = 1;
            }
        }
        keep(&mut kept, StageKind::Pruned1, &pos, &alive)?;
    }
    clock = engine.now();

    if stages >= 2 {
        pos = deform2(engine, z, &pos, &mut scratch)?;
        lap!(t.deform2_ms);
        keep(&mut kept, StageKind::Stage2, &pos, &alive)?;
        if opts.prune {
            let o = estimate_and_prune(engine, z, &pos, &mut alive, 2, tau[1], &sampling, &mut scratch)?;
            (stats.pruned2, face_errors[1]) = (o.pruned, o.face_errors);
            (t.sample2_ms, t.estimate2_ms, t.prune2_ms) = (o.sample_ms, o.estimate_ms, o.prune_ms);
            for (s, &al) in face_stage.iter_mut().zip(&alive) {
                if !al && *s == 0 {
                    *s = 2;
                }
            }
            keep(&mut kept, StageKind::Pruned2, &pos, &alive)?;
        }
        clock = engine.now();
    }

    if stages >= 3 && opts.prune {
        stats.refined_vertices = refine_boundary(engine, z, &mut pos, &alive, &mut scratch)?;
        lap!(t.refine_ms);
        keep(&mut kept, StageKind::Refined, &pos, &alive)?;
    }

    let mesh = Mesh::compact(&pos, faces, &alive)?;
    t.total_ms = engine.now() - t_start;
    Ok(Reconstruction { mesh, stages: kept, template_positions: pos, face_stage, face_errors, timings: t, isa: engine.isa(), stats })
}

/// How the surface is sampled for the error estimates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sampling {
    /// Area-weighted samples per estimate.
    pub num_samples: usize,
    /// Extra samples per live face (0 = the authors' scheme).
    pub min_samples_per_face: usize,
    /// Seed of the stream (mixed with the stage number).
    pub seed: u64,
}

/// What one estimate-and-prune step did.
#[derive(Debug, Clone, PartialEq)]
pub struct PruneOutcome {
    /// Faces removed by the threshold and the cleanup.
    pub pruned: usize,
    /// Per template face: max e^2 over its samples (0 where unsampled).
    pub face_errors: Vec<f32>,
    /// Time spent sampling, estimating and pruning (ms).
    pub sample_ms: f64,
    #[allow(missing_docs)]
    pub estimate_ms: f64,
    #[allow(missing_docs)]
    pub prune_ms: f64,
}

/// One topology-modification step at `stage` (1 or 2): sample the live faces of (`positions`,
/// template faces) per `docs/sampling.md`, run the stage's error estimator, remove faces whose
/// max e^2 exceeds `tau / 10`, then the authors' cleanup. Updates `alive`.
#[allow(clippy::too_many_arguments)]
pub fn estimate_and_prune(
    engine: &(impl Model + ?Sized),
    z: &[f32],
    positions: &[[f32; 3]],
    alive: &mut [bool],
    stage: u32,
    tau: f32,
    sampling: &Sampling,
    scratch: &mut Scratch,
) -> Result<PruneOutcome> {
    // prune_on_errors refuses any stage but 1 and 2 before it asks for errors.
    let head = if stage == 1 { Head::Estimate1 } else { Head::Estimate2 };
    let (template, faces) = engine.template();
    let input = engine.config().estimator_input;
    prune_on_errors(engine, positions, alive, stage, tau, sampling, |samples| {
        if input == EstimatorInput::XYZ {
            return engine.run_head(head, z, &samples.points, scratch);
        }
        // Richer estimator inputs: each sample's row also carries its face's log stretch and/or
        // Fourier features of its position (`topology::features`).
        let stretch: Vec<f32> = if input.stretch {
            let per_face = stretch::try_face_stretches(positions, template, faces)?;
            try_collect(samples.face.iter().map(|&f| per_face[f as usize]), "the samples' stretch")?
        } else {
            Vec::new()
        };
        let rows = features::try_estimator_rows(input, &samples.points, &stretch)?;
        engine.run_head_rows(head, z, &rows, scratch)
    })
}

/// The step of [`estimate_and_prune`] with the per-sample errors from `errors` instead of the
/// stage's estimator: the same samples (same stream, same counts), the same `max e^2 > tau / 10`
/// rule and the same cleanup. `errors` gets the samples and returns one unsquared error per sample;
/// giving it each sample's true distance to the ground truth prunes as a perfect estimator would
/// (`tmnet-lite eval --oracle-tau`).
///
/// Errors: `stage` not 1 or 2, or `positions`/`alive` not covering the template:
/// [`ErrorKind::InvalidOptions`](crate::ErrorKind::InvalidOptions); `errors` failing or returning a
/// count other than one per sample: its error, or `InvalidOptions`; every face removed:
/// [`ErrorKind::DegenerateMesh`](crate::ErrorKind::DegenerateMesh).
#[allow(clippy::too_many_arguments)]
pub fn prune_on_errors(
    engine: &(impl Model + ?Sized),
    positions: &[[f32; 3]],
    alive: &mut [bool],
    stage: u32,
    tau: f32,
    sampling: &Sampling,
    errors: impl FnOnce(&sampling::Samples) -> Result<Vec<f32>>,
) -> Result<PruneOutcome> {
    let (template, faces) = engine.template();
    if stage != 1 && stage != 2 {
        bail!(InvalidOptions, "topology modification runs at stage {}: only 1 and 2 have estimators", stage);
    }
    if positions.len() != template.len() || alive.len() != faces.len() {
        bail!(InvalidOptions, "positions/alive must cover the template ({} vertices, {} faces)", template.len(), faces.len());
    }
    let c0 = engine.now();
    let mut rng = SplitMix64::for_stage(sampling.seed, stage);
    let samples = sampling::sample_surface(positions, faces, alive, sampling.num_samples, sampling.min_samples_per_face, &mut rng)?;
    let c1 = engine.now();
    let e = errors(&samples)?;
    if e.len() != samples.len() {
        bail!(InvalidOptions, "{} errors for {} samples: one per sample", e.len(), samples.len());
    }
    let c2 = engine.now();
    let face_errors = prune::try_face_errors(faces.len(), &samples.face, &e)?;
    drop((samples, e));
    let before = alive.iter().filter(|&&a| a).count();
    prune::prune(alive, &face_errors, tau);
    prune::try_cleanup(faces, alive)?;
    let after = alive.iter().filter(|&&a| a).count();
    if after == 0 && before > 0 {
        // The authors' code would go on with an empty mesh; an empty OBJ is no answer.
        bail!(
            DegenerateMesh,
            "topology modification at stage {} removed every face (every estimated error exceeds tau {}): the model's estimator does not fit this input; raise tau or reconstruct without pruning",
            stage,
            tau
        );
    }
    let pruned = before - after;
    let c3 = engine.now();
    Ok(PruneOutcome { pruned, face_errors, sample_ms: c1 - c0, estimate_ms: c2 - c1, prune_ms: c3 - c2 })
}

/// Stage 2's deformation: `V2 = V1 + deform2([V1 ; z])` for every template vertex.
pub fn deform2(engine: &(impl Model + ?Sized), z: &[f32], v1: &[[f32; 3]], scratch: &mut Scratch) -> Result<Vec<[f32; 3]>> {
    let off = engine.run_head(Head::Deform2, z, v1, scratch)?;
    try_collect(v1.iter().zip(off.chunks_exact(3)).map(|(p, d)| [p[0] + d[0], p[1] + d[1], p[2] + d[2]]), "the stage-2 vertices")
}

/// Stage 3: move every open-boundary vertex of the live faces by `alpha u1 + beta u2` in the plane
/// of its two boundary edges. Returns the number of vertices moved.
pub fn refine_boundary(engine: &(impl Model + ?Sized), z: &[f32], positions: &mut [[f32; 3]], alive: &[bool], scratch: &mut Scratch) -> Result<usize> {
    let pairs = boundary::try_boundary_pairs(engine.template().1, alive)?;
    if pairs.is_empty() {
        return Ok(0);
    }
    let inputs = refine::try_boundary_refine_inputs(positions, &pairs)?;
    let ab = engine.run_head(Head::Refine, z, &inputs, scratch)?;
    let ab: Vec<[f32; 2]> = try_collect(ab.chunks_exact(2).map(|c| [c[0], c[1]]), "the refinement's outputs")?;
    refine::try_apply(positions, &pairs, &ab)?;
    let mut moved: Vec<u32> = try_collect(pairs.iter().map(|p| p[0]), "the refined vertex list")?;
    moved.sort_unstable();
    moved.dedup();
    Ok(moved.len())
}
