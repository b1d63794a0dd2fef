//! A small static 3-d tree for exact nearest-neighbour queries.
//!
//! Median split on the widest axis of each node's bounding box ([`widest_axis`]), leaves of at most
//! [`LEAF_SIZE`] points stored contiguously, and a depth-first search with incremental distance to the
//! query's cell (Arya & Mount), so the far child is visited only when the query cell can still hold a
//! closer point. Distances inside the search are `f32` ([`sq_dist`]); callers that need `f64` accuracy
//! recompute the distance to the returned index ([`nn_sq_dist_f64`](super::nn_sq_dist_f64)).
//!
//! The result is deterministic: the build depends only on the points and their order, and of several
//! points at the same distance the search keeps the first it meets, so one point set and one query
//! always give one index (what makes the evaluation's numbers reproducible to the digit).
#![forbid(unsafe_code)]

use alloc::vec::Vec;

use super::{bounding_box, sq_dist, widest_axis};

/// Maximum number of points in a leaf.
pub const LEAF_SIZE: usize = 12;

#[derive(Clone, Copy, Debug)]
struct Node {
    /// 0..=2: split axis of an internal node; 3: leaf.
    dim: u32,
    split: f32,
    /// Internal: index of the right child (the left child is the next node). Leaf: first point.
    a: u32,
    /// Leaf: one past the last point.
    b: u32,
}

/// Static kd-tree over a 3-d point set. Build once, query many times; `Sync`, so queries may run in
/// parallel.
#[derive(Clone, Debug)]
pub struct KdTree {
    pts: Vec<[f32; 3]>,
    idx: Vec<u32>,
    nodes: Vec<Node>,
}

impl KdTree {
    /// Builds the tree (O(n log n)). Indices returned by queries refer to `points`.
    ///
    /// # Panics
    /// If `points.len()` does not fit in `u32`.
    pub fn new(points: &[[f32; 3]]) -> Self {
        assert!(points.len() < u32::MAX as usize, "kd-tree: too many points");
        let mut items: Vec<([f32; 3], u32)> = points
            .iter()
            .enumerate()
            .map(|(i, p)| (*p, i as u32))
            .collect();
        let mut nodes = Vec::with_capacity(2 * points.len() / LEAF_SIZE + 2);
        if !items.is_empty() {
            build(&mut items, 0, &mut nodes);
        }
        let (pts, idx) = items.into_iter().unzip();
        Self { pts, idx, nodes }
    }

    /// Number of points in the tree.
    pub fn len(&self) -> usize {
        self.pts.len()
    }

    /// Whether the tree holds no points.
    pub fn is_empty(&self) -> bool {
        self.pts.is_empty()
    }

    /// The nearest point to `q`: `(index into the build slice, squared distance in f32)`.
    /// Returns `None` for an empty tree. When no point is closer than `+inf` (NaN or infinite
    /// coordinates) the answer is the first point the tree stores, with its distance.
    #[inline]
    pub fn nearest(&self, q: [f32; 3]) -> Option<(u32, f32)> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best = (f32::INFINITY, u32::MAX);
        let mut off = [0.0f32; 3];
        self.search(0, &q, &mut off, 0.0, &mut best);
        if best.1 == u32::MAX {
            // Only possible with NaN coordinates: fall back to the first point.
            let d = sq_dist(q, self.pts[0]);
            return Some((self.idx[0], d));
        }
        Some((self.idx[best.1 as usize], best.0))
    }

    fn search(&self, n: usize, q: &[f32; 3], off: &mut [f32; 3], rd: f32, best: &mut (f32, u32)) {
        let node = self.nodes[n];
        if node.dim == 3 {
            let (s, e) = (node.a as usize, node.b as usize);
            for (k, p) in self.pts[s..e].iter().enumerate() {
                let d = sq_dist(*q, *p);
                if d < best.0 {
                    *best = (d, (s + k) as u32);
                }
            }
            return;
        }
        let dim = node.dim as usize;
        let d = q[dim] - node.split;
        let (near, far) = if d < 0.0 {
            (n + 1, node.a as usize)
        } else {
            (node.a as usize, n + 1)
        };
        self.search(near, q, off, rd, best);
        let old = off[dim];
        let new_rd = rd - old * old + d * d;
        if new_rd < best.0 {
            off[dim] = d;
            self.search(far, q, off, new_rd, best);
            off[dim] = old;
        }
    }
}

fn build(items: &mut [([f32; 3], u32)], base: usize, nodes: &mut Vec<Node>) -> usize {
    let me = nodes.len();
    let n = items.len();
    if n <= LEAF_SIZE {
        nodes.push(Node {
            dim: 3,
            split: 0.0,
            a: base as u32,
            b: (base + n) as u32,
        });
        return me;
    }
    let (lo, hi) = bounding_box(items.iter().map(|(p, _)| p));
    let dim = widest_axis(lo, hi);
    let mid = n / 2;
    items.select_nth_unstable_by(mid, |x, y| x.0[dim].total_cmp(&y.0[dim]));
    let split = items[mid].0[dim];
    nodes.push(Node {
        dim: dim as u32,
        split,
        a: 0,
        b: 0,
    });
    let (left, right) = items.split_at_mut(mid);
    build(left, base, nodes);
    let r = build(right, base + mid, nodes);
    nodes[me].a = r as u32;
    me
}
