//! Boundary refinement (stage 3): move each boundary vertex inside the plane of its two boundary
//! edges (`TMNet/generate/generate.py:96-128`, `model.py:170-174`, spec section 2).
#![forbid(unsafe_code)]

use alloc::vec::Vec;

use crate::error::{expect_alloc, try_collect, try_with_capacity, Result};

/// The point the refine MLP is evaluated at for each pair: `p_v` of `(v, a, b)`, one per pair (so a
/// vertex with several pairs appears several times, as in the original). A pair whose `v` is out of
/// range gets `[0, 0, 0]` (and is skipped by [`apply`]).
#[cfg_attr(not(feature = "internals"), allow(dead_code))]
pub fn boundary_refine_inputs(positions: &[[f32; 3]], pairs: &[[u32; 3]]) -> Vec<[f32; 3]> {
    expect_alloc(try_boundary_refine_inputs(positions, pairs))
}

/// [`boundary_refine_inputs`] with fallible allocation (the pipeline's stage 3).
pub(crate) fn try_boundary_refine_inputs(positions: &[[f32; 3]], pairs: &[[u32; 3]]) -> Result<Vec<[f32; 3]>> {
    try_collect(pairs.iter().map(|p| positions.get(p[0] as usize).copied().unwrap_or([0.0; 3])), "the refinement's inputs")
}

/// `(p - q) / ||(p - q) + 1e-6||` with the `1e-6` added to each component inside the norm (f32).
#[inline]
pub fn edge_unit(from: [f32; 3], to: [f32; 3]) -> [f32; 3] {
    let d = [to[0] - from[0], to[1] - from[1], to[2] - from[2]];
    let e = [d[0] + 1e-6, d[1] + 1e-6, d[2] + 1e-6];
    let norm = libm::sqrtf(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
    [d[0] / norm, d[1] / norm, d[2] / norm]
}

/// Apply the refinement: for pair `k = (v, a, b)` with `(alpha, beta) = alpha_beta[k]` (the refine
/// MLP's tanh outputs),
/// `p_v' = (alpha * u1 + beta * u2) + p_v`, `u1 = edge_unit(p_v, p_a)`, `u2 = edge_unit(p_v, p_b)`
/// (the authors' `outs1 * vector1 + outs2 * vector2 + points`, f32).
///
/// All displacements are computed from the positions as they are on entry, then written in pair
/// order, so when a vertex has several pairs the **last** one wins (see
/// [`crate::topology::boundary::boundary_pairs`]). Pairs with any index out of range are skipped; if
/// `pairs` and `alpha_beta` differ in length the extra entries are ignored. Non-finite inputs propagate
/// into the written positions but never panic. Returns the number of pairs applied.
#[cfg_attr(not(feature = "internals"), allow(dead_code))]
pub fn apply(positions: &mut [[f32; 3]], pairs: &[[u32; 3]], alpha_beta: &[[f32; 2]]) -> usize {
    expect_alloc(try_apply(positions, pairs, alpha_beta))
}

/// [`apply`] with fallible allocation (the pipeline's stage 3); `positions` are untouched on an
/// error.
pub(crate) fn try_apply(positions: &mut [[f32; 3]], pairs: &[[u32; 3]], alpha_beta: &[[f32; 2]]) -> Result<usize> {
    let n = positions.len();
    let mut writes: Vec<(usize, [f32; 3])> = try_with_capacity(pairs.len().min(alpha_beta.len()), "the refined positions")?;
    for (pair, ab) in pairs.iter().zip(alpha_beta) {
        let [v, a, b] = [pair[0] as usize, pair[1] as usize, pair[2] as usize];
        if v >= n || a >= n || b >= n {
            continue;
        }
        let (pv, pa, pb) = (positions[v], positions[a], positions[b]);
        let (u1, u2) = (edge_unit(pv, pa), edge_unit(pv, pb));
        let (alpha, beta) = (ab[0], ab[1]);
        let mut out = [0.0f32; 3];
        for k in 0..3 {
            out[k] = (alpha * u1[k] + beta * u2[k]) + pv[k];
        }
        writes.push((v, out));
    }
    let applied = writes.len();
    for (v, p) in writes {
        positions[v] = p;
    }
    Ok(applied)
}
