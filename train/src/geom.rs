//! Geometry outside the autograd graph: mesh connectivity, area-weighted surface sampling, face
//! pruning and boundary pairs. Nearest neighbours and the Chamfer distance are the core's
//! (`tmnet_lite::geometry`: the kd-tree and CD the evaluation reports).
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
///
/// Not the core's sampler (`docs/sampling.md`) on purpose: the trainer draws from its per-step
/// `rand` streams, one face and its `(r1, r2)` per sample in turn, in `f32`, and returns the
/// barycentric weights its graph differentiates through. It shares the core's face pick
/// ([`topology::sampling::pick_index`](tmnet_lite::topology::sampling::pick_index)).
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
        let fi = topo::sampling::pick_index(&cum, pick);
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
                    if r < 0.01 * case as f32 / 4.0 { f32::NAN } else if tmnet_lite::geometry::sq_dist(*p, c) < 0.3 || r > 0.97 { 0.2 } else { 0.05 * r }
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
