//! A small static 3-d tree for exact nearest-neighbour queries.
//!
//! Median split on the widest axis of each node's bounding box, leaves of at most [`LEAF_SIZE`] points
//! stored contiguously, and a depth-first search with incremental distance to the query's cell
//! (Arya & Mount), so the far child is visited only when the query cell can still hold a closer point.
//! Distances inside the search are `f32`; callers that need `f64` accuracy recompute the distance to the
//! returned index (see [`crate::nn_sq_dists_f64`]).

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
        let mut items: Vec<([f32; 3], u32)> = points.iter().enumerate().map(|(i, p)| (*p, i as u32)).collect();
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
    /// Returns `None` for an empty tree.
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
            let d = sq(&q, &self.pts[0]);
            return Some((self.idx[0], d));
        }
        Some((self.idx[best.1 as usize], best.0))
    }

    fn search(&self, n: usize, q: &[f32; 3], off: &mut [f32; 3], rd: f32, best: &mut (f32, u32)) {
        let node = self.nodes[n];
        if node.dim == 3 {
            let (s, e) = (node.a as usize, node.b as usize);
            for (k, p) in self.pts[s..e].iter().enumerate() {
                let d = sq(q, p);
                if d < best.0 {
                    *best = (d, (s + k) as u32);
                }
            }
            return;
        }
        let dim = node.dim as usize;
        let d = q[dim] - node.split;
        let (near, far) = if d < 0.0 { (n + 1, node.a as usize) } else { (node.a as usize, n + 1) };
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

#[inline(always)]
fn sq(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    let dz = a[2] - b[2];
    dx * dx + dy * dy + dz * dz
}

fn build(items: &mut [([f32; 3], u32)], base: usize, nodes: &mut Vec<Node>) -> usize {
    let me = nodes.len();
    let n = items.len();
    if n <= LEAF_SIZE {
        nodes.push(Node { dim: 3, split: 0.0, a: base as u32, b: (base + n) as u32 });
        return me;
    }
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for (p, _) in items.iter() {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let ext = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
    let dim = if ext[0] >= ext[1] && ext[0] >= ext[2] {
        0
    } else if ext[1] >= ext[2] {
        1
    } else {
        2
    };
    let mid = n / 2;
    items.select_nth_unstable_by(mid, |x, y| x.0[dim].total_cmp(&y.0[dim]));
    let split = items[mid].0[dim];
    nodes.push(Node { dim: dim as u32, split, a: 0, b: 0 });
    let (left, right) = items.split_at_mut(mid);
    build(left, base, nodes);
    let r = build(right, base + mid, nodes);
    nodes[me].a = r as u32;
    me
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    fn cloud(n: usize, seed: u64) -> Vec<[f32; 3]> {
        let mut r = SplitMix64::new(seed);
        (0..n).map(|_| [r.next_f64() as f32, r.next_f64() as f32 * 0.5, r.next_f64() as f32 * 2.0 - 1.0]).collect()
    }

    #[test]
    fn matches_brute_force() {
        for &(n, m) in &[(1usize, 5usize), (7, 20), (13, 50), (500, 300), (3000, 200)] {
            let pts = cloud(n, n as u64);
            let qs = cloud(m, 99 + n as u64);
            let t = KdTree::new(&pts);
            for q in &qs {
                let (i, d) = t.nearest(*q).unwrap();
                let bd = pts.iter().map(|p| sq(q, p)).fold(f32::INFINITY, f32::min);
                assert_eq!(d, bd);
                assert_eq!(sq(q, &pts[i as usize]), d);
            }
        }
    }

    #[test]
    fn duplicates_and_empty() {
        let pts = vec![[0.5f32, 0.5, 0.5]; 100];
        let t = KdTree::new(&pts);
        let (_, d) = t.nearest([0.5, 0.5, 0.5]).unwrap();
        assert_eq!(d, 0.0);
        assert!(KdTree::new(&[]).nearest([0.0; 3]).is_none());
    }
}
