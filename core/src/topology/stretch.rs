//! Face stretch: how much the deformation enlarged a face against the template, the extra
//! estimator input of models with `estimator_input = xyz+stretch` ([`crate::config::EstimatorInput`]).
//!
//! A sphere deformed onto a chair or a table spans the gaps between legs, slats and top with faces
//! pulled far larger than their template triangles; the authors' estimators see only each sample's
//! position and must infer this from the latent. With `xyz+stretch` each sample also carries
//! `ln(area(face in the deformed mesh) / area(face in the template))` (both areas floored at
//! [`MIN_AREA`], the log clamped to `[-CLAMP, CLAMP]`), computed here for inference and by the
//! trainer (which calls this module) for training, so the two agree bit for bit.
#![forbid(unsafe_code)]

use alloc::vec::Vec;

use crate::error::{expect_alloc, try_collect, Result};

/// Areas below this count as this area (degenerate faces).
pub const MIN_AREA: f32 = 1e-12;
/// The log stretch is clamped to `[-CLAMP, CLAMP]`.
pub const CLAMP: f32 = 8.0;

/// Twice the area of triangle (`a`, `b`, `c`), in `f32`.
pub fn area2(a: [f32; 3], b: [f32; 3], c: [f32; 3]) -> f32 {
    let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let x = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
    libm::sqrtf(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
}

/// The log stretch of face `f`: `ln(area in positions / area in template)`, floored and clamped.
pub fn face_stretch(positions: &[[f32; 3]], template: &[[f32; 3]], f: [u32; 3]) -> f32 {
    let [a, b, c] = f.map(|i| i as usize);
    let num = area2(positions[a], positions[b], positions[c]).max(MIN_AREA);
    let den = area2(template[a], template[b], template[c]).max(MIN_AREA);
    libm::logf(num / den).clamp(-CLAMP, CLAMP)
}

/// [`face_stretch`] of every face in `faces` (vertex indices into both vertex lists, which have
/// the same length).
#[cfg_attr(not(feature = "internals"), allow(dead_code))]
pub fn face_stretches(positions: &[[f32; 3]], template: &[[f32; 3]], faces: &[[u32; 3]]) -> Vec<f32> {
    expect_alloc(try_face_stretches(positions, template, faces))
}

/// [`face_stretches`] with fallible allocation (the pipeline's estimates).
pub(crate) fn try_face_stretches(positions: &[[f32; 3]], template: &[[f32; 3]], faces: &[[u32; 3]]) -> Result<Vec<f32>> {
    try_collect(faces.iter().map(|&f| face_stretch(positions, template, f)), "the per-face stretch")
}
