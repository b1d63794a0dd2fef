//! Boundary edges, vertices, loops and the boundary pairs of the refinement stage
//! (`TMNet/auxiliary/utils.py` `get_boundary`, spec section 4.4).
//!
//! Every function takes the full face array plus the `alive` mask; a face counts only if it has an
//! `alive` entry that is `true`. Each live face contributes its three sides `{f0,f1}, {f1,f2}, {f2,f0}`
//! as undirected edges, degenerate faces included (as the authors' code does). Indices are only
//! compared, never used to address memory, so garbage indices cannot cause a panic.
#![forbid(unsafe_code)]

use alloc::vec;
use alloc::vec::Vec;

use crate::error::{expect_alloc, try_with_capacity, Result};
use crate::mesh::edges::try_boundary_edges;

// Boundary edges and loops are plain mesh facts (the mesh's own statistics use them); they live
// in `mesh::edges` and are part of this module's API too.
pub use crate::mesh::edges::{boundary_edges, boundary_loops};

/// Vertices on at least one boundary edge, sorted ascending (the authors' `boundary_point`).
pub fn boundary_vertices(faces: &[[u32; 3]], alive: &[bool]) -> Vec<u32> {
    let mut v: Vec<u32> = boundary_edges(faces, alive).iter().flat_map(|e| [e[0], e[1]]).collect();
    v.sort_unstable();
    v.dedup();
    v
}

/// Boundary pairs `(v, a, b)` for the refinement stage: `v` a boundary vertex, `a` and `b` two of its
/// neighbours along boundary edges.
///
/// For each boundary vertex `v` (ascending), let `n_0 < n_1 < ... < n_{d-1}` be its neighbours over its
/// `d` boundary edges, sorted ascending by vertex index (our rule: the authors' order comes from an
/// unstable `argsort` and is unspecified). The pairs are `(v, n_i, n_{i+1})` for `i` in `0..d-1`:
/// a vertex on 2 boundary edges gives one pair `(v, n_0, n_1)`, one on `2k` edges (a pinch vertex the
/// cleanup did not remove) gives `2k - 1` pairs, one on a single edge gives none. This is the authors'
/// "every row whose next row has the same first vertex" rule; their cyclic wrap from the last row to
/// the first (which indexes out of bounds when it fires) is not reproduced.
///
/// The boundary refinement (the pipeline's stage 3) writes the pairs in this order, so for a vertex
/// with several pairs the **last** one, `(v, n_{d-2}, n_{d-1})`, wins (the authors' `scatter`).
///
/// A self-loop edge `[v, v]` (from a degenerate face) contributes neighbour `v` twice, as in the original.
pub fn boundary_pairs(faces: &[[u32; 3]], alive: &[bool]) -> Vec<[u32; 3]> {
    expect_alloc(try_boundary_pairs(faces, alive))
}

/// [`boundary_pairs`] with fallible allocation (the pipeline's stage 3).
pub(crate) fn try_boundary_pairs(faces: &[[u32; 3]], alive: &[bool]) -> Result<Vec<[u32; 3]>> {
    const WHAT: &str = "the boundary pairs";
    let edges = try_boundary_edges(faces, alive)?;
    let mut directed: Vec<(u32, u32)> = try_with_capacity(edges.len() * 2, WHAT)?;
    for e in &edges {
        directed.push((e[0], e[1]));
        directed.push((e[1], e[0]));
    }
    directed.sort_unstable();
    let n = directed.windows(2).filter(|w| w[0].0 == w[1].0).count();
    let mut pairs = try_with_capacity(n, WHAT)?;
    pairs.extend(directed.windows(2).filter(|w| w[0].0 == w[1].0).map(|w| [w[0].0, w[0].1, w[1].1]));
    Ok(pairs)
}

/// Per-vertex boundary-edge count (`degree[v]` for `v < n_vertices`; indices `>= n_vertices` ignored).
pub fn boundary_degrees(faces: &[[u32; 3]], alive: &[bool], n_vertices: usize) -> Vec<u32> {
    let mut deg = vec![0u32; n_vertices];
    for e in boundary_edges(faces, alive) {
        for v in e {
            if let Some(d) = deg.get_mut(v as usize) {
                *d += 1;
            }
        }
    }
    deg
}
