//! Face pruning: per-face error, threshold, and the authors' single-pass cleanup
//! (`TMNet/auxiliary/utils.py` `prune`, spec section 4.2-4.3).
//!
//! Removed faces are kept in the face array and flagged `alive[f] == false`; the authors encode them
//! as `[0, 0, 0]` rows instead, which matters in one place ([`cleanup`] step 3).
#![forbid(unsafe_code)]

use alloc::vec;
use alloc::vec::Vec;

use super::boundary::boundary_edges;

/// Per-face error: `face_err[f] = max(0, max over samples s with sample_face[s] == f of e_s^2)`.
///
/// Faces without a sample get 0 (so they are never pruned, as in the authors' code). A NaN estimate
/// makes its face `+inf` (always pruned: an error the model cannot estimate is not trusted). Samples
/// whose face id is `>= n_faces` are ignored; if the two slices differ in length the extra entries of
/// the longer one are ignored. Squares are computed in `f32` (`e * e`).
pub fn face_errors(n_faces: usize, sample_face: &[u32], sample_err: &[f32]) -> Vec<f32> {
    let mut out = vec![0.0f32; n_faces];
    for (&f, &e) in sample_face.iter().zip(sample_err) {
        if let Some(slot) = out.get_mut(f as usize) {
            let sq = if e.is_nan() { f32::INFINITY } else { e * e };
            if sq > *slot {
                *slot = sq;
            }
        }
    }
    out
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
    pub fn removed(&self) -> usize {
        self.removed_pinch + self.removed_single_use
    }
}

/// The authors' cleanup after thresholding, one pass, exactly (`utils.py:230-253`):
///
/// 1. boundary edges of the live faces ([`boundary_edges`]: undirected edges used by exactly one live face);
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
pub fn cleanup(faces: &[[u32; 3]], alive: &mut [bool]) -> CleanupReport {
    let nf = faces.len().min(alive.len());
    let faces = &faces[..nf];
    let alive = &mut alive[..nf];

    // Steps 1-2: pinch vertices = vertices with more than two boundary-edge endpoints.
    let mut ends: Vec<u32> = Vec::new();
    for e in boundary_edges(faces, alive) {
        ends.push(e[0]);
        ends.push(e[1]);
    }
    ends.sort_unstable();
    let pinch = runs(&ends)
        .filter(|&(_, c)| c > 2)
        .map(|(v, _)| v)
        .collect::<Vec<u32>>();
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
    let mut entries: Vec<u32> = Vec::with_capacity(nf * 3);
    for (f, &a) in faces.iter().zip(alive.iter()) {
        if a {
            entries.extend_from_slice(f);
        } else {
            entries.extend_from_slice(&[0, 0, 0]);
        }
    }
    entries.sort_unstable();
    let single = runs(&entries)
        .filter(|&(_, c)| c == 1)
        .map(|(v, _)| v)
        .collect::<Vec<u32>>();
    let mut removed_single_use = 0;
    if !single.is_empty() {
        for (f, a) in faces.iter().zip(alive.iter_mut()) {
            if *a && f.iter().any(|v| single.binary_search(v).is_ok()) {
                *a = false;
                removed_single_use += 1;
            }
        }
    }
    CleanupReport {
        pinch_vertices: pinch,
        removed_pinch,
        removed_single_use,
    }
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
