//! Undirected edges of a triangle list: keys, the boundary edges (used by exactly one live face)
//! and the number of boundary loops. Shared by [`Mesh`](super::Mesh)'s statistics and the
//! topology stages (`crate::topology::boundary` re-exports the boundary functions).
#![forbid(unsafe_code)]

use alloc::vec::Vec;

use crate::error::{expect_alloc, try_with_capacity, Result};

/// Undirected edge keys `min << 32 | max` of the three sides of every (live) face, in face order.
pub(crate) fn edge_keys(faces: &[[u32; 3]], alive: Option<&[bool]>) -> Result<Vec<u64>> {
    let mut out = try_with_capacity(faces.len() * 3, "the mesh's edge keys")?;
    for (i, f) in faces.iter().enumerate() {
        if let Some(alive) = alive {
            if !alive.get(i).copied().unwrap_or(false) {
                continue;
            }
        }
        for (a, b) in [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])] {
            out.push(edge_key(a, b));
        }
    }
    Ok(out)
}

#[inline]
pub(crate) fn edge_key(a: u32, b: u32) -> u64 {
    let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
    ((lo as u64) << 32) | hi as u64
}

#[inline]
pub(crate) fn edge_from_key(k: u64) -> [u32; 2] {
    [(k >> 32) as u32, k as u32]
}

/// Undirected edges `[a, b]` (`a <= b`) used by exactly one live face, sorted ascending.
/// Panics when the edge list cannot be allocated (the pipeline's stages return an
/// [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory) error instead).
pub fn boundary_edges(faces: &[[u32; 3]], alive: &[bool]) -> Vec<[u32; 2]> {
    expect_alloc(try_boundary_edges(faces, alive))
}

/// [`boundary_edges`] with fallible allocation.
pub(crate) fn try_boundary_edges(faces: &[[u32; 3]], alive: &[bool]) -> Result<Vec<[u32; 2]>> {
    let mut keys = edge_keys(faces, Some(alive))?;
    keys.sort_unstable();
    // The keys used once: counted, then collected into a list of exactly that length.
    let n = single_keys(&keys).count();
    let mut out = try_with_capacity(n, "the boundary edges")?;
    out.extend(single_keys(&keys).map(edge_from_key));
    Ok(out)
}

/// The keys that appear exactly once in the sorted `keys`, ascending.
fn single_keys(keys: &[u64]) -> impl Iterator<Item = u64> + '_ {
    let mut i = 0;
    core::iter::from_fn(move || {
        while i < keys.len() {
            let k = keys[i];
            let mut j = i + 1;
            while j < keys.len() && keys[j] == k {
                j += 1;
            }
            let once = j - i == 1;
            i = j;
            if once {
                return Some(k);
            }
        }
        None
    })
}

/// Number of connected components of the graph formed by the boundary edges (a closed mesh has 0;
/// two loops sharing a pinch vertex count as one).
pub fn boundary_loops(faces: &[[u32; 3]], alive: &[bool]) -> usize {
    let edges = boundary_edges(faces, alive);
    let mut verts: Vec<u32> = edges.iter().flat_map(|e| [e[0], e[1]]).collect();
    verts.sort_unstable();
    verts.dedup();
    // Union-find over dense ids (position in `verts`).
    let mut parent: Vec<usize> = (0..verts.len()).collect();
    fn find(parent: &mut [usize], mut x: usize) -> usize {
        while parent[x] != x {
            parent[x] = parent[parent[x]];
            x = parent[x];
        }
        x
    }
    let mut components = verts.len();
    for e in &edges {
        // Both endpoints are in `verts` by construction.
        let a = verts.binary_search(&e[0]).unwrap_or(0);
        let b = verts.binary_search(&e[1]).unwrap_or(0);
        let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
        if ra != rb {
            parent[ra] = rb;
            components -= 1;
        }
    }
    components
}
