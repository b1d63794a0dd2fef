//! What storing weights in fewer bits does to a reconstruction: run the same full reconstruction
//! (same input, same sampling seed) with a reference model (normally the f32 conversion) and with
//! each other model (f16, bf16, int8 conversions of the same checkpoint), and measure the
//! differences: weights, latent, template vertices, pruned faces, and the Chamfer distance between
//! the final meshes (seeded surface samples, `tmnet_lite_eval`). With a target point cloud (a
//! ground truth, or an independent reference reconstruction such as the PyTorch golden mesh), it
//! also gives each model's CD to the target and its change against the reference model's.

use tmnet_lite::{Engine, EngineOptions, ImageView, ReconstructOptions, Weights};
use tmnet_lite_eval::{chamfer, sample_mesh, Chamfer};

use crate::error::{ierr, Result};

/// The input every model reconstructs.
#[derive(Debug, Clone, Copy)]
pub enum CompareInput<'a> {
    /// An image, preprocessed by each engine (`Engine::preprocess`).
    Image(ImageView<'a>),
    /// An already preprocessed `[3, S, S]` tensor (channel-major), as the golden fixtures hold.
    Tensor(&'a [f32]),
}

/// How to reconstruct and measure.
#[derive(Debug, Clone, PartialEq)]
pub struct CompareOptions {
    /// Reconstruction options (sampling seed, samples, thresholds), the same for every model.
    pub reconstruct: ReconstructOptions,
    /// Surface samples per mesh for the Chamfer distances.
    pub cd_points: usize,
    /// Seed of those samples (the same for every mesh).
    pub cd_seed: u64,
    /// Engine threads.
    pub threads: usize,
    /// Also run the deform-only baseline (no pruning, no refinement: every mesh has the template's
    /// topology, so the same sampling seed puts samples at the same barycentric positions and the
    /// CD measures the geometric change alone, free of sampling noise).
    pub deform_only: bool,
}

impl Default for CompareOptions {
    fn default() -> Self {
        CompareOptions { reconstruct: ReconstructOptions::default(), cd_points: 10_000, cd_seed: 0x00C0_4DA2_E000_0001, threads: 1, deform_only: true }
    }
}

/// One model's figures.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelFigures {
    /// The label given.
    pub label: String,
    /// File size in bytes.
    pub bytes: usize,
    /// Storage types of its tensors ("f16", "i8+f32", ...).
    pub dtypes: String,
    /// Largest `|w - w_ref|` of any weight or bias (decoded as the core decodes it), and its tensor.
    pub max_weight_err: (f64, String),
    /// `max |z - z_ref|` and `max |z_ref|`.
    pub latent_err: (f32, f32),
    /// Deform-only baseline (when asked): largest vertex distance from the reference's, and the CD
    /// between the two meshes.
    pub deform_only: Option<(f32, Chamfer)>,
    /// Largest distance of a template vertex from its position in the reference reconstruction
    /// (final positions, before compaction).
    pub max_vertex_err: f32,
    /// Template faces whose fate (kept, pruned at 1, pruned at 2) differs from the reference's.
    pub faces_differing: usize,
    /// Faces of the final mesh.
    pub faces: usize,
    /// CD between this model's final mesh and the reference model's (0 for the reference).
    pub cd_to_reference: Chamfer,
    /// CD to the target point cloud, when one was given.
    pub cd_to_target: Option<Chamfer>,
}

impl ModelFigures {
    /// `(cd_to_target - reference's cd_to_target) / reference's`, when there is a target.
    pub fn target_change(&self, reference: &ModelFigures) -> Option<f64> {
        Some((self.cd_to_target?.cd - reference.cd_to_target?.cd) / reference.cd_to_target?.cd)
    }
}

fn dtypes(w: &Weights<'_>) -> String {
    let mut v: Vec<&str> = Vec::new();
    for t in w.tensors() {
        let n = t.dtype.name();
        if !v.contains(&n) {
            v.push(n);
        }
    }
    v.join("+")
}

struct Run {
    z: Vec<f32>,
    rec: tmnet_lite::Reconstruction,
    samples: Vec<[f32; 3]>,
    /// Deform-only mesh positions and samples.
    base: Option<Base>,
}

/// Deform-only reconstruction: template vertex positions and surface samples.
type Base = (Vec<[f32; 3]>, Vec<[f32; 3]>);

fn run(w: Weights<'_>, input: &CompareInput<'_>, o: &CompareOptions) -> Result<Run> {
    let e = Engine::new(w, EngineOptions { isa: None, threads: o.threads.max(1), clock: None, ..Default::default() })?;
    let z = match input {
        CompareInput::Image(img) => e.encode_image(img)?,
        CompareInput::Tensor(x) => e.encode_tensor(x)?,
    };
    let rec = e.reconstruct_latent(&z, &o.reconstruct)?;
    let samples = sample_mesh(&rec.mesh.positions, &rec.mesh.faces, o.cd_points, o.cd_seed);
    if samples.is_empty() {
        return Err(ierr!(Invalid, "the reconstruction has no surface to sample ({} faces)", rec.mesh.faces.len()));
    }
    let base = if o.deform_only {
        let b = e.reconstruct_latent(&z, &ReconstructOptions { prune: false, keep_stages: false, ..o.reconstruct.clone() })?;
        let s = sample_mesh(&b.mesh.positions, &b.mesh.faces, o.cd_points, o.cd_seed);
        Some((b.mesh.positions, s))
    } else {
        None
    };
    Ok(Run { z, rec, samples, base })
}

/// Reconstruct `input` with every model of `models` (`(label, compact file bytes)`); the first is
/// the reference. `target`: an optional point cloud every mesh is also measured against.
pub fn compare_models(models: &[(String, &[u8])], input: &CompareInput<'_>, target: Option<&[[f32; 3]]>, opts: &CompareOptions) -> Result<Vec<ModelFigures>> {
    let Some(((ref_label, ref_bytes), rest)) = models.split_first() else {
        return Err(ierr!(InvalidOptions, "no model to compare"));
    };
    let ref_w = Weights::from_bytes(ref_bytes)?;
    let reference = run(Weights::from_bytes(ref_bytes)?, input, opts)?;
    let figures = |label: &str, bytes: &[u8], w: &Weights<'_>, r: &Run| -> Result<ModelFigures> {
        let mut max_w = (0f64, String::new());
        for t in ref_w.tensors() {
            if t.name.ends_with(".scale") || !matches!(t.dtype.name(), "f32" | "f16" | "bf16" | "i8") {
                continue;
            }
            let a = ref_w.f32(&t.name, &t.shape)?;
            let b = w.f32(&t.name, &t.shape).map_err(|e| ierr!(Invalid, "{label}: tensor '{}': {e}", t.name))?;
            let d = a.iter().zip(b.iter()).fold(0f64, |m, (&x, &y)| m.max((x as f64 - y as f64).abs()));
            if d > max_w.0 || max_w.1.is_empty() {
                max_w = (d, t.name.clone());
            }
        }
        let zr = &reference.z;
        if r.z.len() != zr.len() {
            return Err(ierr!(InvalidOptions, "{label}: latent size {} differs from the reference's {}", r.z.len(), zr.len()));
        }
        let latent_err = (r.z.iter().zip(zr).fold(0f32, |m, (a, b)| m.max((a - b).abs())), zr.iter().fold(0f32, |m, v| m.max(v.abs())));
        let (tp, tr) = (&r.rec.template_positions, &reference.rec.template_positions);
        let max_vertex_err = tp.iter().zip(tr).fold(0f32, |m, (a, b)| m.max(((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()));
        let deform_only = match (&r.base, &reference.base) {
            (Some((pa, sa)), Some((pb, sb))) if pa.len() == pb.len() => {
                let d = pa.iter().zip(pb).fold(0f32, |m, (a, b)| m.max(((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()));
                Some((d, chamfer(sa, sb)))
            }
            _ => None,
        };
        let faces_differing = r.rec.face_stage.iter().zip(&reference.rec.face_stage).filter(|(a, b)| a != b).count();
        Ok(ModelFigures {
            label: label.to_string(),
            bytes: bytes.len(),
            dtypes: dtypes(w),
            max_weight_err: max_w,
            latent_err,
            deform_only,
            max_vertex_err,
            faces_differing,
            faces: r.rec.mesh.faces.len(),
            cd_to_reference: chamfer(&r.samples, &reference.samples),
            cd_to_target: target.map(|t| chamfer(&r.samples, t)),
        })
    };
    let mut out = vec![figures(ref_label, ref_bytes, &ref_w, &reference)?];
    for (label, bytes) in rest {
        let w = Weights::from_bytes(bytes)?;
        let r = run(Weights::from_bytes(bytes)?, input, opts)?;
        out.push(figures(label, bytes, &w, &r)?);
    }
    Ok(out)
}

/// The figures as a table, one row per model, with a legend.
pub fn figures_table(f: &[ModelFigures]) -> String {
    let has_base = f.first().is_some_and(|r| r.deform_only.is_some());
    let has_target = f.first().is_some_and(|r| r.cd_to_target.is_some());
    let mut s = format!("{:<10} {:>10} {:>10} {:>10} {:>10}", "model", "bytes", "dtypes", "max|dw|", "max|dz|");
    if has_base {
        s.push_str(&format!(" | {:>10} {:>11}", "base|dV|", "base CD"));
    }
    s.push_str(&format!(" | {:>5} {:>5} {:>10} {:>11}", "faces", "fdiff", "max|dV|", "CD vs ref"));
    if has_target {
        s.push_str(&format!(" {:>11} {:>9}", "CD target", "change"));
    }
    s.push('\n');
    for m in f {
        s.push_str(&format!("{:<10} {:>10} {:>10} {:>10.3e} {:>10.3e}", m.label, m.bytes, m.dtypes, m.max_weight_err.0, m.latent_err.0));
        if let Some((d, c)) = m.deform_only {
            s.push_str(&format!(" | {:>10.3e} {:>11.4e}", d, c.cd));
        } else if has_base {
            s.push_str(&format!(" | {:>10} {:>11}", "-", "-"));
        }
        s.push_str(&format!(" | {:>5} {:>5} {:>10.3e} {:>11.4e}", m.faces, m.faces_differing, m.max_vertex_err, m.cd_to_reference.cd));
        if let (Some(t), Some(r)) = (m.cd_to_target, f.first()) {
            s.push_str(&format!(" {:>11.4e} {:>+8.2}%", t.cd, m.target_change(r).unwrap_or(0.0) * 100.0));
        }
        s.push('\n');
    }
    s.push_str("dw, dz, dV: largest difference from the reference model of a weight, a latent value, a template vertex; ");
    if has_base {
        s.push_str("base: the deform-only reconstruction (no pruning, same topology); ");
    }
    s.push_str("faces, fdiff: final faces, template faces pruned differently; CD: Chamfer distance (mean squared, both ways) on seeded surface samples");
    if has_target {
        s.push_str("; change: CD to the target relative to the reference model's");
    }
    s.push('\n');
    s
}
