//! `--closed`: a watertight mesh by screened Poisson surface reconstruction (Kazhdan & Hoppe 2013),
//! as in the TMNet paper's PSR post-processing: >= 100 000 oriented samples (area-weighted points
//! on the reconstructed surface with their face normals) -> the implicit function of the
//! `poisson_reconstruction` crate -> its zero level set.
//!
//! The level set is extracted here, not with the crate's marching cubes, because a watertight result
//! is the point of the option: marching *tetrahedra* on a uniform grid with the Kuhn (Freudenthal)
//! split of every cube into six tetrahedra is a consistent triangulation of space, so every output
//! edge lies in a tetrahedron face shared by exactly two tetrahedra and is used by exactly two
//! triangles. Grid corners outside the evaluation box count as outside, which closes the surface
//! at the box. Vertices are identified by grid edge, so the mesh is indexed, not a soup.

use std::collections::{HashMap, HashSet};

use nalgebra::{Point3, Vector3};
use poisson_reconstruction::PoissonReconstruction;
use rayon::prelude::*;
use tmnet_lite::mesh::Mesh;

/// Options of the surface reconstruction.
#[derive(Debug, Clone, Copy)]
pub struct ClosedOptions {
    /// Oriented samples taken from the mesh.
    pub samples: usize,
    /// Octree depth of the solver: the grid has `2^depth` cells along the longest side.
    pub depth: usize,
    /// Screening weight (0 = plain Poisson).
    pub screening: f64,
    /// Seed of the sampling.
    pub seed: u64,
}

/// What the reconstruction did.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct ClosedReport {
    pub samples: usize,
    pub depth: usize,
    pub screening: f64,
    pub grid_cells: usize,
    pub evaluations: usize,
    pub sample_ms: f64,
    pub solve_ms: f64,
    pub extract_ms: f64,
}

struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// Area-weighted samples with unit face normals.
pub fn oriented_samples(mesh: &Mesh, n: usize, seed: u64) -> anyhow::Result<(Vec<Point3<f64>>, Vec<Vector3<f64>>)> {
    let p = |i: u32| {
        let v = mesh.positions[i as usize];
        Vector3::new(v[0] as f64, v[1] as f64, v[2] as f64)
    };
    let mut cum = Vec::with_capacity(mesh.faces.len());
    let mut total = 0.0;
    let mut normals = Vec::with_capacity(mesh.faces.len());
    for f in &mesh.faces {
        let (a, b, c) = (p(f[0]), p(f[1]), p(f[2]));
        let cr = (b - a).cross(&(c - a));
        let area = cr.norm() * 0.5;
        total += if area.is_finite() { area } else { 0.0 };
        cum.push(total);
        normals.push(if area > 0.0 { cr / (2.0 * area) } else { Vector3::zeros() });
    }
    if !(total > 0.0) {
        anyhow::bail!("the mesh has no area to sample ({} faces)", mesh.faces.len());
    }
    let mut rng = SplitMix64(seed ^ 0xC105_ED00_5EED_0001);
    let mut pts = Vec::with_capacity(n);
    let mut nrm = Vec::with_capacity(n);
    for _ in 0..n {
        let r = rng.unit() * total;
        let fi = cum.partition_point(|&c| c <= r).min(cum.len() - 1);
        let f = mesh.faces[fi];
        let (a, b, c) = (p(f[0]), p(f[1]), p(f[2]));
        let (u, v) = (rng.unit(), rng.unit());
        let su = u.sqrt();
        let x = a * (1.0 - su) + b * (su * (1.0 - v)) + c * (su * v);
        pts.push(Point3::from(x));
        nrm.push(normals[fi]);
    }
    Ok((pts, nrm))
}

/// The watertight surface of `mesh`.
pub fn reconstruct(mesh: &Mesh, opts: &ClosedOptions) -> anyhow::Result<(Mesh, ClosedReport)> {
    if opts.depth < 2 || opts.depth > 10 {
        anyhow::bail!("--closed-depth {} is out of range 2..=10", opts.depth);
    }
    let t0 = std::time::Instant::now();
    let (pts, nrm) = oriented_samples(mesh, opts.samples, opts.seed)?;
    let t1 = std::time::Instant::now();
    let density_depth = opts.depth.saturating_sub(1).max(1);
    let psr = PoissonReconstruction::from_points_and_normals(&pts, &nrm, opts.screening, density_depth, opts.depth, 10);
    let t2 = std::time::Instant::now();
    let (out, cells, evals) = extract(&psr, &pts, opts.depth);
    let t3 = std::time::Instant::now();
    if out.faces.is_empty() {
        anyhow::bail!("surface reconstruction found no surface (the samples do not enclose a volume)");
    }
    let ms = |a: std::time::Instant, b: std::time::Instant| (b - a).as_secs_f64() * 1e3;
    Ok((
        out,
        ClosedReport {
            samples: opts.samples,
            depth: opts.depth,
            screening: opts.screening,
            grid_cells: cells,
            evaluations: evals,
            sample_ms: ms(t0, t1),
            solve_ms: ms(t1, t2),
            extract_ms: ms(t2, t3),
        },
    ))
}

type Key = [i32; 3];

/// Kuhn split: the six tetrahedra (as cube-corner offsets) sharing the main diagonal (0,0,0)-(1,1,1).
const TETS: [[Key; 4]; 6] = {
    const fn tet(a: usize, b: usize) -> [Key; 4] {
        let mut e = [[0i32; 3]; 4];
        e[1][a] = 1;
        e[2][a] = 1;
        e[2][b] = 1;
        e[3] = [1, 1, 1];
        e
    }
    [tet(0, 1), tet(0, 2), tet(1, 0), tet(1, 2), tet(2, 0), tet(2, 1)]
};

/// Marching tetrahedra over the cubes the surface passes through, found by flooding out from the
/// cubes that hold samples. Returns the mesh, the number of cubes visited and of evaluations.
fn extract(psr: &PoissonReconstruction, pts: &[Point3<f64>], depth: usize) -> (Mesh, usize, usize) {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for p in pts {
        lo = lo.inf(&p.coords);
        hi = hi.sup(&p.coords);
    }
    let extent = (hi - lo).max().max(1e-9);
    let h = extent / (1u64 << depth) as f64;
    // Evaluation box: the samples' box plus a margin of 4 cells.
    let origin = lo - Vector3::repeat(4.0 * h);
    let n = [0, 1, 2].map(|k| (((hi[k] - lo[k]) / h).ceil() as i32) + 8);
    let pos = |k: &Key| Point3::from(origin + Vector3::new(k[0] as f64, k[1] as f64, k[2] as f64) * h);
    let in_box = |k: &Key| (0..3).all(|a| k[a] >= 0 && k[a] <= n[a]);
    // Which sign is outside: the majority at the corners of the box.
    let mut s = 0.0;
    for c in 0..8 {
        let k = [if c & 1 == 1 { n[0] } else { 0 }, if c & 2 == 2 { n[1] } else { 0 }, if c & 4 == 4 { n[2] } else { 0 }];
        s += psr.eval(&pos(&k)).signum();
    }
    let out_sign = if s >= 0.0 { 1.0 } else { -1.0 };

    // Corner values, evaluated in parallel batches; `f64::INFINITY * out_sign` outside the box.
    let mut values: HashMap<Key, f64> = HashMap::new();
    let mut evals = 0usize;
    let mut ensure = |cubes: &[Key], values: &mut HashMap<Key, f64>| {
        let mut need: Vec<Key> = Vec::new();
        let mut seen: HashSet<Key> = HashSet::new();
        for c in cubes {
            for d in 0..8 {
                let k = [c[0] + (d & 1), c[1] + ((d >> 1) & 1), c[2] + ((d >> 2) & 1)];
                if !values.contains_key(&k) && seen.insert(k) {
                    need.push(k);
                }
            }
        }
        evals += need.len();
        let got: Vec<f64> = need
            .par_iter()
            .map(|k| if in_box(k) { psr.eval(&pos(k)) * out_sign } else { 1.0 })
            .collect();
        for (k, v) in need.into_iter().zip(got) {
            // Signs: > 0 outside, <= 0 inside; exact zeros count as outside.
            values.insert(k, if v == 0.0 { f64::MIN_POSITIVE } else { v });
        }
    };
    let inside = |v: f64| v < 0.0;

    let mut visited: HashSet<Key> = HashSet::new();
    let mut frontier: Vec<Key> = Vec::new();
    for p in pts {
        let k = [0, 1, 2].map(|a| ((p[a] - origin[a]) / h).floor() as i32);
        if visited.insert(k) {
            frontier.push(k);
        }
    }
    let cube_lo = -1;
    let cube_hi = [n[0], n[1], n[2]];
    let mut vert_ids: HashMap<(Key, Key), u32> = HashMap::new();
    let mut positions: Vec<[f32; 3]> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    while !frontier.is_empty() {
        ensure(&frontier, &mut values);
        let mut next = Vec::new();
        for c in std::mem::take(&mut frontier) {
            let corner = |d: &Key| [c[0] + d[0], c[1] + d[1], c[2] + d[2]];
            let vals: Vec<f64> = (0..8).map(|d| values[&[c[0] + (d & 1), c[1] + ((d >> 1) & 1), c[2] + ((d >> 2) & 1)]]).collect();
            let any_in = vals.iter().any(|&v| inside(v));
            let any_out = vals.iter().any(|&v| !inside(v));
            if !(any_in && any_out) {
                continue;
            }
            for tet in &TETS {
                let ks = tet.map(|d| corner(&d));
                let vs = ks.map(|k| values[&k]);
                emit(&ks, &vs, &pos, &mut vert_ids, &mut positions, &mut faces);
            }
            for dz in -1..=1 {
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let k = [c[0] + dx, c[1] + dy, c[2] + dz];
                        if (0..3).all(|a| k[a] >= cube_lo && k[a] <= cube_hi[a]) && visited.insert(k) {
                            next.push(k);
                        }
                    }
                }
            }
        }
        frontier = next;
    }
    (Mesh::new(positions, faces), visited.len(), evals)
}

/// Triangles of one tetrahedron, oriented with their normal from inside to outside.
fn emit(
    ks: &[Key; 4],
    vs: &[f64; 4],
    pos: &dyn Fn(&Key) -> Point3<f64>,
    ids: &mut HashMap<(Key, Key), u32>,
    positions: &mut Vec<[f32; 3]>,
    faces: &mut Vec<[u32; 3]>,
) {
    let ins: Vec<usize> = (0..4).filter(|&i| vs[i] < 0.0).collect();
    let outs: Vec<usize> = (0..4).filter(|&i| vs[i] >= 0.0).collect();
    if ins.is_empty() || outs.is_empty() {
        return;
    }
    let mut vert = |a: usize, b: usize| -> (u32, Vector3<f64>) {
        let (ka, kb) = if ks[a] < ks[b] { (ks[a], ks[b]) } else { (ks[b], ks[a]) };
        let (pa, pb) = (pos(&ks[a]).coords, pos(&ks[b]).coords);
        let mid = (pa + pb) * 0.5;
        let id = *ids.entry((ka, kb)).or_insert_with(|| {
            let t = (vs[a] / (vs[a] - vs[b])).clamp(1e-3, 1.0 - 1e-3);
            let p = pa + (pb - pa) * t;
            positions.push([p[0] as f32, p[1] as f32, p[2] as f32]);
            (positions.len() - 1) as u32
        });
        (id, mid)
    };
    let centroid = |ix: &[usize]| ix.iter().map(|&i| pos(&ks[i]).coords).sum::<Vector3<f64>>() / ix.len() as f64;
    let dir = centroid(&outs) - centroid(&ins);
    let mut push = |tri: [(u32, Vector3<f64>); 3]| {
        let nrm = (tri[1].1 - tri[0].1).cross(&(tri[2].1 - tri[0].1));
        if nrm.dot(&dir) >= 0.0 {
            faces.push([tri[0].0, tri[1].0, tri[2].0]);
        } else {
            faces.push([tri[0].0, tri[2].0, tri[1].0]);
        }
    };
    match (ins.len(), outs.len()) {
        (1, 3) => {
            let a = ins[0];
            push([vert(a, outs[0]), vert(a, outs[1]), vert(a, outs[2])]);
        }
        (3, 1) => {
            let a = outs[0];
            push([vert(ins[0], a), vert(ins[1], a), vert(ins[2], a)]);
        }
        _ => {
            let (i0, i1, o0, o1) = (ins[0], ins[1], outs[0], outs[1]);
            // Quad i0o0 - i0o1 - i1o1 - i1o0, split along i0o0 - i1o1.
            let (a, b, c, d) = (vert(i0, o0), vert(i0, o1), vert(i1, o1), vert(i1, o0));
            push([a, b, c]);
            push([a, c, d]);
        }
    }
}

/// Edges used by other than exactly two faces (0 for a watertight mesh), and whether any face is
/// degenerate in its indices.
pub fn open_edges(mesh: &Mesh) -> usize {
    let mut count: HashMap<(u32, u32), u32> = HashMap::new();
    for f in &mesh.faces {
        for (a, b) in [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])] {
            *count.entry((a.min(b), a.max(b))).or_insert(0) += 1;
        }
    }
    count.values().filter(|&&c| c != 2).count()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn icosphere() -> Mesh {
        // An octahedron subdivided twice and projected on the unit sphere (outward faces).
        let mut pos: Vec<[f32; 3]> = vec![[1., 0., 0.], [-1., 0., 0.], [0., 1., 0.], [0., -1., 0.], [0., 0., 1.], [0., 0., -1.]];
        let mut faces: Vec<[u32; 3]> = vec![[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]];
        for _ in 0..3 {
            let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
            let mut nf = Vec::new();
            for f in &faces {
                let mut m = [0u32; 3];
                for e in 0..3 {
                    let (a, b) = (f[e], f[(e + 1) % 3]);
                    let key = (a.min(b), a.max(b));
                    m[e] = *mid.entry(key).or_insert_with(|| {
                        let (pa, pb) = (pos[a as usize], pos[b as usize]);
                        let p = [0, 1, 2].map(|k| (pa[k] + pb[k]) / 2.0);
                        let l = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                        pos.push(p.map(|v| v / l));
                        (pos.len() - 1) as u32
                    });
                }
                nf.extend([[f[0], m[0], m[2]], [m[0], f[1], m[1]], [m[2], m[1], f[2]], [m[0], m[1], m[2]]]);
            }
            faces = nf;
        }
        Mesh::new(pos, faces)
    }

    #[test]
    fn kuhn_tets_tile_the_cube() {
        // Six tetrahedra of volume 1/6 each.
        let vol: f64 = TETS
            .iter()
            .map(|t| {
                let v = |k: &Key| Vector3::new(k[0] as f64, k[1] as f64, k[2] as f64);
                ((v(&t[1]) - v(&t[0])).cross(&(v(&t[2]) - v(&t[0]))).dot(&(v(&t[3]) - v(&t[0]))) / 6.0).abs()
            })
            .sum();
        assert!((vol - 1.0).abs() < 1e-12);
    }

    #[test]
    fn open_sphere_becomes_watertight() {
        let mut m = icosphere();
        // Cut a cap off: an open mesh with one boundary loop.
        let keep: Vec<bool> = m.faces.iter().map(|f| f.iter().all(|&i| m.positions[i as usize][2] < 0.7)).collect();
        m.faces = m.faces.iter().zip(&keep).filter(|(_, &k)| k).map(|(f, _)| *f).collect();
        assert!(open_edges(&m) > 0);
        let (c, rep) = reconstruct(&m, &ClosedOptions { samples: 20_000, depth: 5, screening: 0.5, seed: 1 }).unwrap();
        assert_eq!(open_edges(&c), 0, "{rep:?}");
        assert!(c.faces.len() > 100);
        // Roughly the unit sphere, outward oriented: positive signed volume.
        let vol: f64 = c
            .faces
            .iter()
            .map(|f| {
                let v = |i: u32| {
                    let p = c.positions[i as usize];
                    Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)
                };
                v(f[0]).cross(&v(f[1])).dot(&v(f[2])) / 6.0
            })
            .sum();
        assert!(vol > 2.0 && vol < 6.0, "volume {vol}");
    }
}
