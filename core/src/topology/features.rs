//! What the error estimators see of each surface sample: the rows fed to an estimator head for the
//! model's [`EstimatorInput`].
//!
//! A row is `[x, y, z]`, then the log stretch of the sample's face when the input has it
//! ([`super::stretch`]), then for each octave `k = 0..L` the Fourier features
//! `sin(2^k pi x), sin(2^k pi y), sin(2^k pi z), cos(2^k pi x), cos(2^k pi y), cos(2^k pi z)`.
//!
//! Why Fourier features: a per-point MLP on raw coordinates learns smooth functions of position
//! first (its spectral bias), while the estimators must tell a chair's slats from the gaps between
//! them a few centimetres apart. Sines and cosines of the position at rising frequencies give the
//! first layer that detail directly (Tancik et al., NeurIPS 2020). The trainer builds its rows with
//! this module, so training and inference see the same bits.
#![forbid(unsafe_code)]

use alloc::vec::Vec;

use crate::config::EstimatorInput;
use crate::error::{expect_alloc, try_with_capacity, Result};

/// `2^k pi` in `f32` for octave `k` (exact powers of two times `f32` pi).
fn freq(k: u8) -> f32 {
    core::f32::consts::PI * (1u32 << k) as f32
}

/// Append the Fourier features of `p` (`6 * octaves` values) to `out`.
pub fn push_fourier(out: &mut Vec<f32>, p: [f32; 3], octaves: u8) {
    for k in 0..octaves {
        let w = freq(k);
        let a = [p[0] * w, p[1] * w, p[2] * w];
        out.extend(a.iter().map(|&t| libm::sinf(t)));
        out.extend(a.iter().map(|&t| libm::cosf(t)));
    }
}

/// One row per point of `points` (`input.point_dim()` values each, row-major). `stretch[i]` is the
/// log stretch of point `i`'s face and is read only when the input has the stretch (then it must
/// have one value per point; missing values count as 0).
#[cfg_attr(not(feature = "internals"), allow(dead_code))]
pub fn estimator_rows(input: EstimatorInput, points: &[[f32; 3]], stretch: &[f32]) -> Vec<f32> {
    expect_alloc(try_estimator_rows(input, points, stretch))
}

/// [`estimator_rows`] with fallible allocation (the pipeline's estimates): one reservation of
/// exactly the rows' length, so the pushes below never grow it.
pub(crate) fn try_estimator_rows(input: EstimatorInput, points: &[[f32; 3]], stretch: &[f32]) -> Result<Vec<f32>> {
    let mut out = try_with_capacity(points.len() * input.point_dim(), "the estimator's input rows")?;
    for (i, &p) in points.iter().enumerate() {
        out.extend_from_slice(&p);
        if input.stretch {
            out.push(stretch.get(i).copied().unwrap_or(0.0));
        }
        push_fourier(&mut out, p, input.fourier);
    }
    Ok(out)
}
