//! Face pruning: per-face error, threshold, and the authors' single-pass cleanup
//! (`TMNet/auxiliary/utils.py` `prune`, spec section 4.2-4.3).
//!
//! Removed faces are kept in the face array and flagged `alive[f] == false`; the authors encode them
//! as `[0, 0, 0]` rows instead, which matters in one place ([`cleanup`] step 3).
#![forbid(unsafe_code)]

use alloc::vec::Vec;

use crate::error::{expect_alloc, try_vec, try_with_capacity, Result};
use crate::mesh::edges::try_boundary_edges;

/// Per-face error: `face_err[f] = max(0, max over samples s with sample_face[s] == f of e_s^2)`.
///
/// Faces without a sample get 0 (so they are never pruned, as in the authors' code). A NaN estimate
/// makes its face `+inf` (always pruned: an error the model cannot estimate is not trusted). Samples
/// whose face id is `>= n_faces` are ignored; if the two slices differ in length the extra entries of
/// the longer one are ignored. Squares are computed in `f32` (`e * e`).
#[cfg_attr(not(feature = "internals"), allow(dead_code))]
pub fn face_errors(n_faces: usize, sample_face: &[u32], sample_err: &[f32]) -> Vec<f32> {
    expect_alloc(try_face_errors(n_faces, sample_face, sample_err))
}

/// [`face_errors`] with fallible allocation (the pipeline's pruning).
pub(crate) fn try_face_errors(n_faces: usize, sample_face: &[u32], sample_err: &[f32]) -> Result<Vec<f32>> {
    let mut out = try_vec(n_faces, 0.0f32, "the per-face errors")?;
    for (&f, &e) in sample_face.iter().zip(sample_err) {
        if let Some(slot) = out.get_mut(f as usize) {
            let sq = if e.is_nan() { f32::INFINITY } else { e * e };
            if sq > *slot {
                *slot = sq;
            }
        }
    }
    Ok(out)
}

/// The prune threshold for `tau`: `tau / 10` in `f32` (the authors' `pool='max'` rule).
pub fn threshold(tau: f32) -> f32 {
    tau / 10.0
}

/// Remove every live face with `face_err[f] > tau / 10` (compared in `f32`); returns how many faces
/// were removed. Stage 1 uses `tau = 0.1`, stage 2 `tau = 0.05`.
///
/// Only faces that have both an `alive` and a `face_err` entry are considered. A NaN `tau` removes
/// nothing (validate options before calling); a NaN `face_err` entry is not removed either, so build
/// `face_err` with [`face_errors`], which turns NaN estimates into `+inf`.
pub fn prune(alive: &mut [bool], face_err: &[f32], tau: f32) -> usize {
    let thr = threshold(tau);
    let mut removed = 0;
    for (a, &e) in alive.iter_mut().zip(face_err) {
        if *a && e > thr {
            *a = false;
            removed += 1;
        }
    }
    removed
}

/// What [`cleanup`] removed.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct CleanupReport {
    /// Vertices that lay on more than two boundary edges after thresholding (ascending).
    pub pinch_vertices: Vec<u32>,
    /// Faces removed because they contained a pinch vertex (step 2).
    pub removed_pinch: usize,
    /// Faces removed because they contained a vertex used by exactly one face (step 3).
    pub removed_single_use: usize,
}

impl CleanupReport {
    /// Total faces removed.
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn removed(&self) -> usize {
        self.removed_pinch + self.removed_single_use
    }
}

/// The authors' cleanup after thresholding, one pass, exactly (`utils.py:230-253`):
///
/// 1. boundary edges of the live faces ([`boundary_edges`](super::boundary_edges): undirected edges used by exactly one live face);
/// 2. every vertex lying on more than 2 boundary edges (a pinch / bow-tie point) is removed together
///    with **every** live face that contains it;
/// 3. then vertex-use counts are taken over **all** rows of the face array, where a removed row counts
///    as `[0, 0, 0]` (the authors zero removed rows; so vertex 0 gains 3 uses per removed row and is in
///    practice never "single-use" once anything was removed — reproduced deliberately); every live face
///    that contains a vertex used exactly once is removed.
///
/// Not iterated: new pinch or single-use vertices created by this pass survive (as in the original).
///
/// Order note: the authors loop over the single-use vertices in pandas `value_counts` order and zero
/// the *first* row containing each. For a vertex other than 0 that row is its one live face, so the
/// order does not matter. Vertex 0 can only be single-use when no row is removed at all; then its face
/// is removed here (we process vertices in ascending order, so 0 comes first); the original could skip
/// it if an earlier zeroed row came first, depending on pandas' tie order.
///
/// Rows beyond the shorter of `faces` / `alive` are ignored. Indices are never used to address memory,
/// so any `u32` values are safe.
#[cfg_attr(not(feature = "internals"), allow(dead_code))]
pub fn cleanup(faces: &[[u32; 3]], alive: &mut [bool]) -> CleanupReport {
    expect_alloc(try_cleanup(faces, alive))
}

/// [`cleanup`] with fallible allocation (the pipeline's pruning). On an error `alive` may already
/// have lost the faces of step 2.
pub(crate) fn try_cleanup(faces: &[[u32; 3]], alive: &mut [bool]) -> Result<CleanupReport> {
    const WHAT: &str = "the cleanup's vertex lists";
    let nf = faces.len().min(alive.len());
    let faces = &faces[..nf];
    let alive = &mut alive[..nf];

    // Steps 1-2: pinch vertices = vertices with more than two boundary-edge endpoints.
    let edges = try_boundary_edges(faces, alive)?;
    let mut ends: Vec<u32> = try_with_capacity(edges.len() * 2, WHAT)?;
    for e in edges {
        ends.push(e[0]);
        ends.push(e[1]);
    }
    ends.sort_unstable();
    let pinch = collect_counted(|| runs(&ends).filter(|&(_, c)| c > 2).map(|(v, _)| v), WHAT)?;
    let mut removed_pinch = 0;
    if !pinch.is_empty() {
        for (f, a) in faces.iter().zip(alive.iter_mut()) {
            if *a && f.iter().any(|v| pinch.binary_search(v).is_ok()) {
                *a = false;
                removed_pinch += 1;
            }
        }
    }

    // Step 3: use counts over every row, removed rows as [0, 0, 0].
    let mut entries: Vec<u32> = try_with_capacity(nf * 3, WHAT)?;
    for (f, &a) in faces.iter().zip(alive.iter()) {
        if a {
            entries.extend_from_slice(f);
        } else {
            entries.extend_from_slice(&[0, 0, 0]);
        }
    }
    entries.sort_unstable();
    let single = collect_counted(|| runs(&entries).filter(|&(_, c)| c == 1).map(|(v, _)| v), WHAT)?;
    let mut removed_single_use = 0;
    if !single.is_empty() {
        for (f, a) in faces.iter().zip(alive.iter_mut()) {
            if *a && f.iter().any(|v| single.binary_search(v).is_ok()) {
                *a = false;
                removed_single_use += 1;
            }
        }
    }
    Ok(CleanupReport {
        pinch_vertices: pinch,
        removed_pinch,
        removed_single_use,
    })
}

/// The values of `iter()` in a vector of exactly their number (counted by a first pass).
fn collect_counted<I: Iterator<Item = u32>>(iter: impl Fn() -> I, what: &str) -> Result<Vec<u32>> {
    let mut v = try_with_capacity(iter().count(), what)?;
    v.extend(iter());
    Ok(v)
}

/// `(value, run length)` of a sorted slice.
pub(crate) fn runs(sorted: &[u32]) -> impl Iterator<Item = (u32, usize)> + '_ {
    let mut i = 0;
    core::iter::from_fn(move || {
        if i >= sorted.len() {
            return None;
        }
        let v = sorted[i];
        let start = i;
        while i < sorted.len() && sorted[i] == v {
            i += 1;
        }
        Some((v, i - start))
    })
}
