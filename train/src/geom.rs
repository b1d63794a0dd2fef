//! Geometry outside the autograd graph: mesh connectivity, nearest neighbours
//! (k-d tree), area-weighted surface sampling, face pruning and boundary pairs.
//!
//! Everything here works on plain `f32` arrays; the trainer only feeds indices and fixed
//! barycentric weights back into the graph, so values and gradients are the same as the
//! authors' dense formulations.

use rand::Rng;
use tmnet_lite::topology as topo;

/// Undirected edges with their (up to two) incident faces' opposite vertices.
#[derive(Debug, Clone)]
pub struct EdgeInfo {
    /// Edge endpoints (a < b).
    pub edges: Vec<[u32; 2]>,
    /// Opposite vertices of the two incident faces (`u32::MAX` when the edge is a boundary edge).
    pub opposite: Vec<[u32; 2]>,
}

/// Edges of the non-removed faces.
pub fn edge_info(faces: &[[u32; 3]]) -> EdgeInfo {
    let mut map: std::collections::HashMap<(u32, u32), usize> = std::collections::HashMap::with_capacity(faces.len() * 2);
    let mut edges = Vec::with_capacity(faces.len() * 3 / 2);
    let mut opposite: Vec<[u32; 2]> = Vec::with_capacity(faces.len() * 3 / 2);
    for f in faces {
        for k in 0..3 {
            let (a, b, c) = (f[k], f[(k + 1) % 3], f[(k + 2) % 3]);
            let key = (a.min(b), a.max(b));
            match map.get(&key) {
                Some(&i) => {
                    if opposite[i][1] == u32::MAX {
                        opposite[i][1] = c;
                    }
                }
                None => {
                    map.insert(key, edges.len());
                    edges.push([key.0, key.1]);
                    opposite.push([c, u32::MAX]);
                }
            }
        }
    }
    EdgeInfo { edges, opposite }
}

// ---------------------------------------------------------------------------------------------
// k-d tree
// ---------------------------------------------------------------------------------------------

/// A static 3-d tree over points for exact nearest-neighbour queries (implicit layout: each
/// node is a slice whose median element is the splitting point).
#[derive(Debug, Clone)]
pub struct KdTree {
    pts: Vec<[f32; 3]>,
    idx: Vec<u32>,
    /// Split axis of the node whose median sits at this position.
    axis: Vec<u8>,
}

const LEAF: usize = 8;

impl KdTree {
    /// Build over `points`: median splits on the axis of widest extent.
    pub fn new(points: &[[f32; 3]]) -> KdTree {
        let mut items: Vec<([f32; 3], u32)> = points.iter().enumerate().map(|(i, &p)| (p, i as u32)).collect();
        let mut axis = vec![0u8; items.len()];
        fn build(items: &mut [([f32; 3], u32)], axis: &mut [u8]) {
            if items.len() <= LEAF {
                return;
            }
            let mut lo = [f32::INFINITY; 3];
            let mut hi = [f32::NEG_INFINITY; 3];
            for (p, _) in items.iter() {
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
            let ax = (0..3).max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b]))).unwrap_or(0);
            let mid = items.len() / 2;
            items.select_nth_unstable_by(mid, |a, b| a.0[ax].total_cmp(&b.0[ax]));
            axis[mid] = ax as u8;
            let (left, right) = items.split_at_mut(mid);
            let (al, ar) = axis.split_at_mut(mid);
            build(left, al);
            build(&mut right[1..], &mut ar[1..]);
        }
        build(&mut items, &mut axis);
        KdTree { pts: items.iter().map(|x| x.0).collect(), idx: items.iter().map(|x| x.1).collect(), axis }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.pts.len()
    }

    /// Whether the tree is empty.
    pub fn is_empty(&self) -> bool {
        self.pts.is_empty()
    }

    /// Nearest point: (original index, squared distance).
    pub fn nearest(&self, q: [f32; 3]) -> (u32, f32) {
        let mut best = (0u32, f32::INFINITY);
        self.search(0, self.pts.len(), q, &mut best);
        best
    }

    fn search(&self, lo: usize, hi: usize, q: [f32; 3], best: &mut (u32, f32)) {
        let n = hi - lo;
        if n <= LEAF {
            for i in lo..hi {
                let d = sq(self.pts[i], q);
                if d < best.1 {
                    *best = (self.idx[i], d);
                }
            }
            return;
        }
        let mid = lo + n / 2;
        let ax = self.axis[mid] as usize;
        let p = self.pts[mid];
        let d = sq(p, q);
        if d < best.1 {
            *best = (self.idx[mid], d);
        }
        let diff = q[ax] - p[ax];
        let (first, second) = if diff < 0.0 { ((lo, mid), (mid + 1, hi)) } else { ((mid + 1, hi), (lo, mid)) };
        self.search(first.0, first.1, q, best);
        if diff * diff < best.1 {
            self.search(second.0, second.1, q, best);
        }
    }

    /// Nearest neighbour of every query: (indices, squared distances).
    pub fn nearest_all(&self, queries: &[[f32; 3]]) -> (Vec<u32>, Vec<f32>) {
        let mut idx = Vec::with_capacity(queries.len());
        let mut d = Vec::with_capacity(queries.len());
        for &q in queries {
            let (i, di) = self.nearest(q);
            idx.push(i);
            d.push(di);
        }
        (idx, d)
    }
}

#[inline]
pub(crate) fn sq(a: [f32; 3], b: [f32; 3]) -> f32 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}

/// Squared-distance Chamfer (authors: mean d1 + mean d2, no 1/2, no sqrt).
pub fn chamfer(a: &[[f32; 3]], b: &[[f32; 3]]) -> f32 {
    if a.is_empty() || b.is_empty() {
        return f32::NAN;
    }
    let ta = KdTree::new(a);
    let tb = KdTree::new(b);
    let d1: f64 = a.iter().map(|&p| tb.nearest(p).1 as f64).sum::<f64>() / a.len() as f64;
    let d2: f64 = b.iter().map(|&p| ta.nearest(p).1 as f64).sum::<f64>() / b.len() as f64;
    (d1 + d2) as f32
}

// ---------------------------------------------------------------------------------------------
// Surface sampling
// ---------------------------------------------------------------------------------------------

/// Area-weighted samples on a mesh with fixed barycentric weights.
#[derive(Debug, Clone, Default)]
pub struct Samples {
    /// Face index of each sample (into the face list given to [`sample_surface`]).
    pub face: Vec<u32>,
    /// Vertex indices of each sample's face.
    pub corners: Vec<[u32; 3]>,
    /// Barycentric weights (w0, w1, w2) of the three corners.
    pub weights: Vec<[f32; 3]>,
    /// Sample positions.
    pub points: Vec<[f32; 3]>,
}

/// `n` area-weighted samples on (`v`, `faces`) as the authors do (`utils.py:105-166`):
/// face by area, `r1 + r2 > 1` folded, `p = a + r1 (b - a) + r2 (c - a)`. Faces with zero area
/// are never picked. Returns empty samples when the mesh has no area.
pub fn sample_surface<R: Rng>(v: &[[f32; 3]], faces: &[[u32; 3]], n: usize, rng: &mut R) -> Samples {
    let mut cum = Vec::with_capacity(faces.len());
    let mut total = 0f64;
    for f in faces {
        let (a, b, c) = (v[f[0] as usize], v[f[1] as usize], v[f[2] as usize]);
        let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let cr = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
        total += ((cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2]) as f64).sqrt();
        cum.push(total);
    }
    let mut s = Samples::default();
    if total.is_nan() || total <= 0.0 {
        return s;
    }
    for _ in 0..n {
        let pick = rng.random::<f64>() * total;
        let fi = cum.partition_point(|&c| c < pick).min(faces.len() - 1);
        let f = faces[fi];
        let (mut r1, mut r2) = (rng.random::<f32>(), rng.random::<f32>());
        if r1 + r2 > 1.0 {
            r1 = 1.0 - r1;
            r2 = 1.0 - r2;
        }
        let w = [1.0 - r1 - r2, r1, r2];
        let (a, b, c) = (v[f[0] as usize], v[f[1] as usize], v[f[2] as usize]);
        let p = [
            w[0] * a[0] + w[1] * b[0] + w[2] * c[0],
            w[0] * a[1] + w[1] * b[1] + w[2] * c[1],
            w[0] * a[2] + w[1] * b[2] + w[2] * c[2],
        ];
        s.face.push(fi as u32);
        s.corners.push(f);
        s.weights.push(w);
        s.points.push(p);
    }
    s
}

/// The log stretch of each sample's face (`tmnet_lite::topology::stretch`, the same function the
/// core computes at inference): the estimators' fourth input with `Arch::est_stretch`. Faces that
/// a deformation stretches across empty space (between chair legs, under a table top) have a
/// large one.
pub fn sample_stretch(v: &[[f32; 3]], template: &[[f32; 3]], corners: &[[u32; 3]]) -> Vec<f32> {
    corners.iter().map(|&c| tmnet_lite::topology::stretch::face_stretch(v, template, c)).collect()
}

// ---------------------------------------------------------------------------------------------
// Pruning and boundaries: the core's own (`tmnet_lite::topology`), on face lists
// ---------------------------------------------------------------------------------------------

// The trainer keeps each stage's live faces as a list (an ordered subsequence of the template's
// faces); the core works on the template's face array with an `alive` mask, where removed rows
// matter (its cleanup counts them as `[0, 0, 0]`, as the authors' code does). These wrappers convert
// and call the core, so the model trains on the pruning it ships with (issue #24).

/// Boundary edges (used by exactly one face) of `faces`, sorted: `tmnet_lite::topology::boundary_edges`.
pub fn boundary_edges(faces: &[[u32; 3]]) -> Vec<[u32; 2]> {
    topo::boundary_edges(faces, &vec![true; faces.len()])
}

/// Each face of `kept` as its row in `template`. `kept` must be an ordered subsequence of
/// `template` (what the template itself and every [`prune`] result are).
fn template_rows(template: &[[u32; 3]], kept: &[[u32; 3]]) -> Vec<usize> {
    let mut rows = Vec::with_capacity(kept.len());
    let mut j = 0;
    for f in kept {
        while j < template.len() && template[j] != *f {
            j += 1;
        }
        assert!(j < template.len(), "pruned faces must be an ordered subsequence of the template's faces");
        rows.push(j);
        j += 1;
    }
    rows
}

/// The core's `estimate_and_prune` step on face lists: `kept` the live faces (an ordered
/// subsequence of `template`), `sample_face[s]` the row in `kept` of sample `s`, `err` its unsquared
/// error. Per face the max `e^2` (NaN: always pruned), faces over `tau / 10` removed, then the authors'
/// single-pass cleanup over the template's face array. Returns the live faces after the step.
pub fn prune(template: &[[u32; 3]], kept: &[[u32; 3]], sample_face: &[u32], err: &[f32], tau: f32) -> Vec<[u32; 3]> {
    let rows = template_rows(template, kept);
    let mut alive = alive_of(template, &rows);
    // A sample of a face outside `kept` maps to an index the core ignores.
    let on_template: Vec<u32> = sample_face.iter().map(|&f| rows.get(f as usize).map_or(u32::MAX, |&r| r as u32)).collect();
    let face_err = topo::face_errors(template.len(), &on_template, err);
    topo::prune(&mut alive, &face_err, tau);
    topo::cleanup(template, &mut alive);
    live(template, &alive)
}

/// The core's cleanup (`tmnet_lite::topology::cleanup`) of the live faces `kept` of `template`.
pub fn cleanup(template: &[[u32; 3]], kept: &[[u32; 3]]) -> Vec<[u32; 3]> {
    let mut alive = alive_of(template, &template_rows(template, kept));
    topo::cleanup(template, &mut alive);
    live(template, &alive)
}

/// The `alive` mask over `template` with exactly `rows` live.
fn alive_of(template: &[[u32; 3]], rows: &[usize]) -> Vec<bool> {
    let mut alive = vec![false; template.len()];
    for &r in rows {
        alive[r] = true;
    }
    alive
}

fn live(template: &[[u32; 3]], alive: &[bool]) -> Vec<[u32; 3]> {
    template.iter().zip(alive).filter(|(_, &a)| a).map(|(f, _)| *f).collect()
}

/// Boundary triples `(v, a, b)` of `faces` for the refinement stage: the core's
/// `tmnet_lite::topology::boundary_pairs` (ascending; a vertex with several triples writes the
/// last one, as in the authors' scatter).
pub fn boundary_pairs(faces: &[[u32; 3]]) -> Vec<[u32; 3]> {
    topo::boundary_pairs(faces, &vec![true; faces.len()])
}

/// Random subset of `k` indices out of `n` (with replacement when k > n).
pub fn subset<R: Rng>(n: usize, k: usize, rng: &mut R) -> Vec<u32> {
    if k >= n {
        let mut v: Vec<u32> = (0..n as u32).collect();
        while v.len() < k {
            v.push(rng.random_range(0..n as u32));
        }
        return v;
    }
    rand::seq::index::sample(rng, n, k).into_iter().map(|i| i as u32).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn template_counts() {
        let t = tmnet_lite::mesh::template::sphere2562();
        assert_eq!(t.positions.len(), 2562);
        assert_eq!(t.faces.len(), 5120);
        let e = edge_info(&t.faces);
        assert_eq!(e.edges.len(), 7680);
        assert!(e.opposite.iter().all(|o| o[1] != u32::MAX));
        assert!(boundary_edges(&t.faces).is_empty());
    }

    #[test]
    fn kdtree_matches_brute_force() {
        let mut rng = rand::rngs::SmallRng::seed_from_u64(1);
        let pts: Vec<[f32; 3]> = (0..3000).map(|_| [rng.random(), rng.random(), rng.random()]).collect();
        let t = KdTree::new(&pts);
        for _ in 0..300 {
            let q = [rng.random::<f32>() * 1.2 - 0.1, rng.random(), rng.random()];
            let (i, d) = t.nearest(q);
            let bd = pts.iter().map(|&p| sq(p, q)).fold(f32::INFINITY, f32::min);
            assert_eq!(d, bd);
            assert_eq!(sq(pts[i as usize], q), bd);
        }
    }

    #[test]
    fn prune_opens_a_hole_with_a_boundary() {
        let t = tmnet_lite::mesh::template::sphere2562();
        let mut rng = rand::rngs::SmallRng::seed_from_u64(2);
        let s = sample_surface(&t.positions, &t.faces, 10000, &mut rng);
        let err: Vec<f32> = s.points.iter().map(|p| if p[1] > 0.8 { 0.5 } else { 0.0 }).collect();
        let f1 = prune(&t.faces, &t.faces, &s.face, &err, 0.1);
        assert!(f1.len() < t.faces.len() && f1.len() > 4000);
        let pairs = boundary_pairs(&f1);
        assert!(!pairs.is_empty());
    }

    /// Two stages of pruning on face lists give exactly the core's masks (template array, `alive`,
    /// removed rows counted by the cleanup), NaN estimates included, on random error fields.
    #[test]
    fn prune_on_face_lists_is_the_cores_prune() {
        let t = tmnet_lite::mesh::template::sphere2562();
        let mut rng = rand::rngs::SmallRng::seed_from_u64(3);
        for case in 0..12 {
            let mut alive = vec![true; t.faces.len()];
            let mut kept = t.faces.clone();
            for stage in 0..2 {
                let s = sample_surface(&t.positions, &kept, 3000, &mut rng);
                // Blobs of large error plus scattered faces, some NaN.
                let c = [rng.random::<f32>() * 2.0 - 1.0, rng.random::<f32>() * 2.0 - 1.0, rng.random::<f32>() * 2.0 - 1.0];
                let err: Vec<f32> = s.points.iter().map(|p| {
                    let r: f32 = rng.random();
                    if r < 0.01 * case as f32 / 4.0 { f32::NAN } else if sq(*p, c) < 0.3 || r > 0.97 { 0.2 } else { 0.05 * r }
                }).collect();
                let tau = [0.1, 0.05][stage];
                let next = prune(&t.faces, &kept, &s.face, &err, tau);
                // The core, on the template's rows.
                let rows = template_rows(&t.faces, &kept);
                let sf: Vec<u32> = s.face.iter().map(|&f| rows[f as usize] as u32).collect();
                let fe = topo::face_errors(t.faces.len(), &sf, &err);
                topo::prune(&mut alive, &fe, tau);
                topo::cleanup(&t.faces, &mut alive);
                assert_eq!(next, live(&t.faces, &alive), "case {case}, stage {}", stage + 1);
                for (f, e) in s.face.iter().zip(&err) {
                    if e.is_nan() {
                        assert!(!next.contains(&kept[*f as usize]), "a NaN estimate prunes its face");
                    }
                }
                assert!(next.len() < kept.len(), "case {case}: something is pruned");
                kept = next;
            }
        }
    }
}
