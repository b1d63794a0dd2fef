//! `--closed`: a watertight mesh by Poisson surface reconstruction (Kazhdan, Bolitho & Hoppe 2006),
//! as in the TMNet paper's PSR post-processing.
//!
//! 1. **Samples**: `samples` (>= 100 000 by default) area-weighted points on the reconstructed,
//!    open surface, each with its face's unit normal.
//! 2. **Vector field**: the normals, each weighted by its share of the surface area, are splatted
//!    trilinearly onto a uniform cubic grid of `2^depth` cells per side (the samples' bounding box
//!    spans 80 % of it) and smoothed with a separable [1 2 1]/4 filter.
//! 3. **Poisson equation**: `lap(chi) = div(V)` with `chi = 0` on the grid boundary, solved by
//!    geometric multigrid (V-cycles, weighted Jacobi smoothing, full-weighting restriction,
//!    trilinear prolongation) to a relative residual of 1e-5.
//! 4. **Iso-surface**: the level `chi = mean of chi at the samples`, extracted by marching
//!    tetrahedra over the Kuhn (Freudenthal) split of every cube into six tetrahedra. That split is
//!    a consistent triangulation of space, so every output edge lies in a tetrahedron face shared
//!    by exactly two tetrahedra and is used by exactly two triangles: the mesh is watertight by
//!    construction (and checked: `open_edges`). Boundary nodes are outside (`chi = 0` there), so the
//!    surface never leaves the grid. Vertices are identified by grid edge; faces point outwards.
//!
//! (The `poisson_reconstruction` crate was tried first: its adaptive solver took several minutes
//! for 100 000 samples at depth 6 on this project's 2-core machines, so the solver is written here,
//! on a uniform grid, where a V-cycle costs a few passes over the grid.)

use std::collections::HashMap;

use rayon::prelude::*;
use tmnet_lite::mesh::Mesh;
use tmnet_lite::topology::rng::SplitMix64;

/// Options of the surface reconstruction.
#[derive(Debug, Clone, Copy)]
pub struct ClosedOptions {
    /// Oriented samples taken from the mesh.
    pub samples: usize,
    /// The grid has `2^depth` cells per side.
    pub depth: usize,
    /// Seed of the sampling.
    pub seed: u64,
}

/// What the reconstruction did.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct ClosedReport {
    pub samples: usize,
    pub depth: usize,
    /// Grid cells per side.
    pub grid: usize,
    /// Multigrid V-cycles run.
    pub cycles: usize,
    /// Final relative residual of the Poisson solve.
    pub residual: f64,
    pub sample_ms: f64,
    pub solve_ms: f64,
    pub extract_ms: f64,
}

type V3 = [f64; 3];

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Area-weighted samples with unit face normals, and the total area.
pub fn oriented_samples(mesh: &Mesh, n: usize, seed: u64) -> anyhow::Result<(Vec<V3>, Vec<V3>, f64)> {
    let p = |i: u32| mesh.positions[i as usize].map(|v| v as f64);
    let mut cum = Vec::with_capacity(mesh.faces.len());
    let mut normals = Vec::with_capacity(mesh.faces.len());
    let mut total = 0.0;
    for f in &mesh.faces {
        let (a, b, c) = (p(f[0]), p(f[1]), p(f[2]));
        let cr = cross(sub(b, a), sub(c, a));
        let len = dot(cr, cr).sqrt();
        let area = if len.is_finite() { len * 0.5 } else { 0.0 };
        total += area;
        cum.push(total);
        normals.push(if area > 0.0 { cr.map(|v| v / len) } else { [0.0; 3] });
    }
    if total.is_nan() || total <= 0.0 {
        anyhow::bail!("the mesh has no area to sample ({} faces)", mesh.faces.len());
    }
    let mut rng = SplitMix64::new(seed ^ 0xC105_ED00_5EED_0001);
    let mut pts = Vec::with_capacity(n);
    let mut nrm = Vec::with_capacity(n);
    for _ in 0..n {
        let r = rng.next_f64() * total;
        let fi = cum.partition_point(|&c| c <= r).min(cum.len() - 1);
        let f = mesh.faces[fi];
        let (a, b, c) = (p(f[0]), p(f[1]), p(f[2]));
        let (u, v) = (rng.next_f64(), rng.next_f64());
        let su = u.sqrt();
        let (wa, wb, wc) = (1.0 - su, su * (1.0 - v), su * v);
        pts.push([0, 1, 2].map(|k| a[k] * wa + b[k] * wb + c[k] * wc));
        nrm.push(normals[fi]);
    }
    Ok((pts, nrm, total))
}

/// A cubic grid of `n = m + 1` nodes per side, spacing `h`, node `(i, j, k)` at `origin + h (i, j, k)`.
#[derive(Debug, Clone, Copy)]
struct Grid {
    n: usize,
    h: f64,
    origin: V3,
}

impl Grid {
    #[inline]
    fn idx(&self, i: usize, j: usize, k: usize) -> usize {
        (k * self.n + j) * self.n + i
    }
    fn len(&self) -> usize {
        self.n * self.n * self.n
    }
    /// Cell and fractional position of `p` (clamped inside).
    fn locate(&self, p: V3) -> ([usize; 3], V3) {
        let mut c = [0usize; 3];
        let mut t = [0f64; 3];
        for a in 0..3 {
            let x = ((p[a] - self.origin[a]) / self.h).clamp(0.0, (self.n - 1) as f64 - 1e-9);
            c[a] = (x.floor() as usize).min(self.n - 2);
            t[a] = x - c[a] as f64;
        }
        (c, t)
    }
    fn trilinear(&self, u: &[f64], p: V3) -> f64 {
        let (c, t) = self.locate(p);
        let mut s = 0.0;
        for d in 0..8 {
            let (dx, dy, dz) = (d & 1, (d >> 1) & 1, (d >> 2) & 1);
            let w = (if dx == 1 { t[0] } else { 1.0 - t[0] }) * (if dy == 1 { t[1] } else { 1.0 - t[1] }) * (if dz == 1 { t[2] } else { 1.0 - t[2] });
            s += w * u[self.idx(c[0] + dx, c[1] + dy, c[2] + dz)];
        }
        s
    }
}

/// The watertight surface of `mesh`.
pub fn reconstruct(mesh: &Mesh, opts: &ClosedOptions) -> anyhow::Result<(Mesh, ClosedReport)> {
    let max_depth = crate::args::MAX_CLOSED_DEPTH as usize;
    if !(3..=max_depth).contains(&opts.depth) {
        anyhow::bail!("depth {} is out of range 3..={max_depth}", opts.depth);
    }
    let t0 = std::time::Instant::now();
    let (pts, nrm, area) = oriented_samples(mesh, opts.samples, opts.seed)?;
    let t1 = std::time::Instant::now();

    let m = 1usize << opts.depth;
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in &pts {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let ext = (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max).max(1e-6);
    let h = ext / (0.8 * m as f64);
    let centre = [0, 1, 2].map(|a| (lo[a] + hi[a]) / 2.0);
    let g = Grid { n: m + 1, h, origin: centre.map(|c| c - h * m as f64 / 2.0) };

    // Splat the area-weighted normals.
    let w_sample = area / pts.len() as f64;
    let mut field = [vec![0f64; g.len()], vec![0f64; g.len()], vec![0f64; g.len()]];
    for (p, nv) in pts.iter().zip(&nrm) {
        let (c, t) = g.locate(*p);
        for d in 0..8 {
            let (dx, dy, dz) = (d & 1, (d >> 1) & 1, (d >> 2) & 1);
            let w = (if dx == 1 { t[0] } else { 1.0 - t[0] }) * (if dy == 1 { t[1] } else { 1.0 - t[1] }) * (if dz == 1 { t[2] } else { 1.0 - t[2] });
            let i = g.idx(c[0] + dx, c[1] + dy, c[2] + dz);
            for a in 0..3 {
                field[a][i] += w * w_sample * nv[a];
            }
        }
    }
    for f in field.iter_mut() {
        for axis in 0..3 {
            smooth_axis(f, &g, axis);
        }
    }
    // Divergence (central differences) at interior nodes; the splat is a density (per h^3).
    let n = g.n;
    let scale = 1.0 / (h * h * h);
    let mut rhs = vec![0f64; g.len()];
    rhs.par_chunks_mut(n * n).enumerate().for_each(|(k, plane)| {
        if k == 0 || k == n - 1 {
            return;
        }
        for j in 1..n - 1 {
            for i in 1..n - 1 {
                let dx = field[0][g.idx(i + 1, j, k)] - field[0][g.idx(i - 1, j, k)];
                let dy = field[1][g.idx(i, j + 1, k)] - field[1][g.idx(i, j - 1, k)];
                let dz = field[2][g.idx(i, j, k + 1)] - field[2][g.idx(i, j, k - 1)];
                plane[j * n + i] = (dx + dy + dz) / (2.0 * h) * scale;
            }
        }
    });
    drop(field);
    let (chi, cycles, residual) = multigrid_solve(&rhs, m, h);
    let t2 = std::time::Instant::now();

    let iso = pts.iter().map(|p| g.trilinear(&chi, *p)).sum::<f64>() / pts.len() as f64;
    let max_abs = chi.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    if !iso.is_finite() || iso.abs() <= 1e-9 * max_abs {
        anyhow::bail!("the Poisson solution is flat at the samples: the normals do not bound a volume");
    }
    // f > 0 outside (the boundary, chi = 0, is outside), f < 0 inside.
    let s = -iso.signum();
    let f: Vec<f64> = chi.iter().map(|&c| (c - iso) * s).collect();
    let out = extract(&f, &g);
    let t3 = std::time::Instant::now();
    if out.faces.is_empty() {
        anyhow::bail!("surface reconstruction found no surface");
    }
    let ms = |a: std::time::Instant, b: std::time::Instant| (b - a).as_secs_f64() * 1e3;
    Ok((out, ClosedReport { samples: opts.samples, depth: opts.depth, grid: m, cycles, residual, sample_ms: ms(t0, t1), solve_ms: ms(t1, t2), extract_ms: ms(t2, t3) }))
}

/// In-place [1 2 1]/4 along `axis` (zero outside the grid).
fn smooth_axis(f: &mut [f64], g: &Grid, axis: usize) {
    let n = g.n;
    let src = f.to_vec();
    let stride = [1, n, n * n][axis];
    f.par_chunks_mut(n * n).enumerate().for_each(|(k, plane)| {
        for j in 0..n {
            for i in 0..n {
                let c = [i, j, k][axis];
                let id = g.idx(i, j, k);
                let mut v = 2.0 * src[id];
                if c > 0 {
                    v += src[id - stride];
                }
                if c + 1 < n {
                    v += src[id + stride];
                }
                plane[j * n + i] = v * 0.25;
            }
        }
    });
}

/// One multigrid level: `m` cells per side, spacing `h`.
struct Level {
    m: usize,
    h: f64,
}

impl Level {
    fn n(&self) -> usize {
        self.m + 1
    }
}

#[inline]
fn at(n: usize, i: usize, j: usize, k: usize) -> usize {
    (k * n + j) * n + i
}

/// Residual `r = f - A u` (zero on the boundary), `A u = (sum of 6 neighbours - 6 u) / h^2`.
fn residual(u: &[f64], f: &[f64], lv: &Level) -> Vec<f64> {
    let n = lv.n();
    let ih2 = 1.0 / (lv.h * lv.h);
    let mut r = vec![0f64; n * n * n];
    r.par_chunks_mut(n * n).enumerate().for_each(|(k, plane)| {
        if k == 0 || k == n - 1 {
            return;
        }
        for j in 1..n - 1 {
            for i in 1..n - 1 {
                let c = at(n, i, j, k);
                let s = u[c - 1] + u[c + 1] + u[c - n] + u[c + n] + u[c - n * n] + u[c + n * n];
                plane[j * n + i] = f[c] - (s - 6.0 * u[c]) * ih2;
            }
        }
    });
    r
}

/// `sweeps` weighted-Jacobi sweeps (omega = 6/7), boundary fixed at 0.
fn smooth(u: &mut Vec<f64>, f: &[f64], lv: &Level, sweeps: usize) {
    let n = lv.n();
    let h2 = lv.h * lv.h;
    const OMEGA: f64 = 6.0 / 7.0;
    let mut next = vec![0f64; u.len()];
    for _ in 0..sweeps {
        let src: &[f64] = u;
        next.par_chunks_mut(n * n).enumerate().for_each(|(k, plane)| {
            if k == 0 || k == n - 1 {
                return;
            }
            for j in 1..n - 1 {
                for i in 1..n - 1 {
                    let c = at(n, i, j, k);
                    let s = src[c - 1] + src[c + 1] + src[c - n] + src[c + n] + src[c - n * n] + src[c + n * n];
                    let jac = (s - h2 * f[c]) / 6.0;
                    plane[j * n + i] = src[c] + OMEGA * (jac - src[c]);
                }
            }
        });
        std::mem::swap(u, &mut next);
    }
}

/// Full weighting of a fine grid (m cells) onto the coarse one (m/2 cells).
fn restrict(r: &[f64], fine: &Level) -> Vec<f64> {
    let nf = fine.n();
    let nc = fine.m / 2 + 1;
    let mut out = vec![0f64; nc * nc * nc];
    out.par_chunks_mut(nc * nc).enumerate().for_each(|(kc, plane)| {
        if kc == 0 || kc == nc - 1 {
            return;
        }
        for jc in 1..nc - 1 {
            for ic in 1..nc - 1 {
                let (i, j, k) = (2 * ic, 2 * jc, 2 * kc);
                let mut s = 0.0;
                for dk in 0..3 {
                    for dj in 0..3 {
                        for di in 0..3 {
                            let w = [1.0, 2.0, 1.0][di] * [1.0, 2.0, 1.0][dj] * [1.0, 2.0, 1.0][dk];
                            s += w * r[at(nf, i + di - 1, j + dj - 1, k + dk - 1)];
                        }
                    }
                }
                plane[jc * nc + ic] = s / 64.0;
            }
        }
    });
    out
}

/// Add the trilinear interpolation of the coarse correction `e` to the fine `u`.
fn prolong_add(u: &mut [f64], e: &[f64], fine: &Level) {
    let nf = fine.n();
    let nc = fine.m / 2 + 1;
    u.par_chunks_mut(nf * nf).enumerate().for_each(|(k, plane)| {
        if k == 0 || k == nf - 1 {
            return;
        }
        let ks: &[usize] = if k % 2 == 0 { &[k / 2, k / 2] } else { &[k / 2, k / 2 + 1] };
        for j in 1..nf - 1 {
            let js: &[usize] = if j % 2 == 0 { &[j / 2, j / 2] } else { &[j / 2, j / 2 + 1] };
            for i in 1..nf - 1 {
                let is: &[usize] = if i % 2 == 0 { &[i / 2, i / 2] } else { &[i / 2, i / 2 + 1] };
                let mut s = 0.0;
                for &kc in ks {
                    for &jc in js {
                        for &ic in is {
                            s += e[at(nc, ic, jc, kc)];
                        }
                    }
                }
                plane[j * nf + i] += s / 8.0;
            }
        }
    });
}

fn v_cycle(u: &mut Vec<f64>, f: &[f64], lv: &Level) {
    if lv.m <= 4 {
        smooth(u, f, lv, 60);
        return;
    }
    smooth(u, f, lv, 3);
    let r = residual(u, f, lv);
    let coarse = Level { m: lv.m / 2, h: lv.h * 2.0 };
    let fc = restrict(&r, lv);
    let mut e = vec![0f64; coarse.n().pow(3)];
    v_cycle(&mut e, &fc, &coarse);
    prolong_add(u, &e, lv);
    smooth(u, f, lv, 3);
}

fn norm(v: &[f64]) -> f64 {
    v.par_iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Solve `A u = f` (Dirichlet 0) on an `m`-cell grid: returns (u, cycles, relative residual).
fn multigrid_solve(f: &[f64], m: usize, h: f64) -> (Vec<f64>, usize, f64) {
    let lv = Level { m, h };
    let mut u = vec![0f64; f.len()];
    let f0 = norm(f);
    if f0 == 0.0 {
        return (u, 0, 0.0);
    }
    let mut rel = 1.0;
    let mut cycles = 0;
    while cycles < 30 && rel > 1e-5 {
        v_cycle(&mut u, f, &lv);
        cycles += 1;
        rel = norm(&residual(&u, f, &lv)) / f0;
    }
    (u, cycles, rel)
}

/// Kuhn split: the six tetrahedra (as cube-corner offsets) sharing the diagonal (0,0,0)-(1,1,1).
const TETS: [[[usize; 3]; 4]; 6] = {
    const fn tet(a: usize, b: usize) -> [[usize; 3]; 4] {
        let mut e = [[0usize; 3]; 4];
        e[1][a] = 1;
        e[2][a] = 1;
        e[2][b] = 1;
        e[3] = [1, 1, 1];
        e
    }
    [tet(0, 1), tet(0, 2), tet(1, 0), tet(1, 2), tet(2, 0), tet(2, 1)]
};

/// Marching tetrahedra of the level set `f = 0` (`f < 0` inside).
fn extract(f: &[f64], g: &Grid) -> Mesh {
    let n = g.n;
    let inside = |v: f64| v < 0.0;
    let mut ids: HashMap<u64, u32> = HashMap::new();
    let mut positions: Vec<[f32; 3]> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let pos = |c: usize| -> V3 {
        let (i, j, k) = (c % n, (c / n) % n, c / (n * n));
        [g.origin[0] + g.h * i as f64, g.origin[1] + g.h * j as f64, g.origin[2] + g.h * k as f64]
    };
    for k in 0..n - 1 {
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let corner = |d: [usize; 3]| g.idx(i + d[0], j + d[1], k + d[2]);
                let mut any_in = false;
                let mut any_out = false;
                for d in 0..8 {
                    let v = f[corner([d & 1, (d >> 1) & 1, (d >> 2) & 1])];
                    if inside(v) {
                        any_in = true;
                    } else {
                        any_out = true;
                    }
                }
                if !(any_in && any_out) {
                    continue;
                }
                for tet in &TETS {
                    let cs = tet.map(corner);
                    emit(&cs, f, &pos, &mut ids, &mut positions, &mut faces);
                }
            }
        }
    }
    Mesh::new(positions, faces)
}

/// Triangles of one tetrahedron (corner node indices `cs`), oriented from inside to outside.
fn emit(cs: &[usize; 4], f: &[f64], pos: &dyn Fn(usize) -> V3, ids: &mut HashMap<u64, u32>, positions: &mut Vec<[f32; 3]>, faces: &mut Vec<[u32; 3]>) {
    let vs = cs.map(|c| f[c]);
    let ins: Vec<usize> = (0..4).filter(|&i| vs[i] < 0.0).collect();
    let outs: Vec<usize> = (0..4).filter(|&i| vs[i] >= 0.0).collect();
    if ins.is_empty() || outs.is_empty() {
        return;
    }
    let mut vert = |a: usize, b: usize| -> (u32, V3) {
        let (ca, cb) = (cs[a], cs[b]);
        let key = ((ca.min(cb) as u64) << 32) | ca.max(cb) as u64;
        let (pa, pb) = (pos(ca), pos(cb));
        let id = *ids.entry(key).or_insert_with(|| {
            let t = (vs[a] / (vs[a] - vs[b])).clamp(1e-3, 1.0 - 1e-3);
            positions.push([0, 1, 2].map(|k| (pa[k] + (pb[k] - pa[k]) * t) as f32));
            (positions.len() - 1) as u32
        });
        (id, [0, 1, 2].map(|k| (pa[k] + pb[k]) * 0.5))
    };
    let centroid = |ix: &[usize]| {
        let mut c = [0.0; 3];
        for &i in ix {
            let p = pos(cs[i]);
            for k in 0..3 {
                c[k] += p[k] / ix.len() as f64;
            }
        }
        c
    };
    let dir = sub(centroid(&outs), centroid(&ins));
    let mut push = |t: [(u32, V3); 3]| {
        let nv = cross(sub(t[1].1, t[0].1), sub(t[2].1, t[0].1));
        faces.push(if dot(nv, dir) >= 0.0 { [t[0].0, t[1].0, t[2].0] } else { [t[0].0, t[2].0, t[1].0] });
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

/// Undirected edges used by other than exactly two faces (0 for a watertight mesh).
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

    /// An octahedron subdivided `levels` times and projected on the unit sphere (outward faces).
    fn sphere(levels: usize) -> Mesh {
        let mut pos: Vec<[f32; 3]> = vec![[1., 0., 0.], [-1., 0., 0.], [0., 1., 0.], [0., -1., 0.], [0., 0., 1.], [0., 0., -1.]];
        let mut faces: Vec<[u32; 3]> = vec![[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]];
        for _ in 0..levels {
            let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
            let mut nf = Vec::new();
            for f in &faces {
                let mut m = [0u32; 3];
                for e in 0..3 {
                    let (a, b) = (f[e], f[(e + 1) % 3]);
                    m[e] = *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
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

    fn signed_volume(c: &Mesh) -> f64 {
        c.faces
            .iter()
            .map(|f| {
                let v = |i: u32| c.positions[i as usize].map(|x| x as f64);
                dot(cross(v(f[0]), v(f[1])), v(f[2])) / 6.0
            })
            .sum()
    }

    #[test]
    fn kuhn_tets_tile_the_cube() {
        let vol: f64 = TETS
            .iter()
            .map(|t| {
                let v = |k: [usize; 3]| k.map(|x| x as f64);
                (dot(cross(sub(v(t[1]), v(t[0])), sub(v(t[2]), v(t[0]))), sub(v(t[3]), v(t[0]))) / 6.0).abs()
            })
            .sum();
        assert!((vol - 1.0).abs() < 1e-12);
    }

    #[test]
    fn multigrid_solves_a_poisson_problem() {
        // u = sin(pi x) sin(pi y) sin(pi z) on the unit cube: lap u = -3 pi^2 u.
        let m = 32;
        let h = 1.0 / m as f64;
        let n = m + 1;
        let pi = std::f64::consts::PI;
        let exact = |i: usize, j: usize, k: usize| (pi * i as f64 * h).sin() * (pi * j as f64 * h).sin() * (pi * k as f64 * h).sin();
        let mut f = vec![0.0; n * n * n];
        for k in 1..n - 1 {
            for j in 1..n - 1 {
                for i in 1..n - 1 {
                    f[at(n, i, j, k)] = -3.0 * pi * pi * exact(i, j, k);
                }
            }
        }
        let (u, cycles, rel) = multigrid_solve(&f, m, h);
        assert!(rel <= 1e-5 && cycles < 20, "{cycles} cycles, residual {rel}");
        let err = (0..n * n * n).map(|c| (u[c] - exact(c % n, (c / n) % n, c / (n * n))).abs()).fold(0.0, f64::max);
        assert!(err < 3e-3, "max error {err}");
    }

    #[test]
    fn open_sphere_becomes_watertight() {
        let mut m = sphere(4);
        // Cut a cap off: an open mesh with one boundary loop.
        m.faces.retain(|f| f.iter().all(|&i| m.positions[i as usize][2] < 0.7));
        assert!(open_edges(&m) > 0);
        let (c, rep) = reconstruct(&m, &ClosedOptions { samples: 100_000, depth: 6, seed: 1 }).unwrap();
        assert_eq!(open_edges(&c), 0, "{rep:?}");
        assert!(c.faces.len() > 1000);
        // Roughly the unit ball (4.19), outward oriented.
        let vol = signed_volume(&c);
        assert!(vol > 3.0 && vol < 4.6, "volume {vol}, {rep:?}");
        // Vertices near the unit sphere where it was sampled.
        let r: Vec<f32> = c.positions.iter().filter(|p| p[2] < 0.5).map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()).collect();
        let mean = r.iter().sum::<f32>() / r.len() as f32;
        assert!((mean - 1.0).abs() < 0.05, "mean radius {mean}");
    }

    #[test]
    fn depths_beyond_the_cap_are_refused_before_allocating() {
        let m = sphere(2);
        for depth in [9, 10, 63] {
            let e = reconstruct(&m, &ClosedOptions { samples: 1000, depth, seed: 1 }).unwrap_err();
            assert!(e.to_string().contains("3..=8"), "{e}");
        }
    }

    #[test]
    fn inward_normals_give_the_same_surface() {
        let mut m = sphere(3);
        for f in m.faces.iter_mut() {
            f.swap(1, 2);
        }
        let (c, _) = reconstruct(&m, &ClosedOptions { samples: 20_000, depth: 5, seed: 2 }).unwrap();
        assert_eq!(open_edges(&c), 0);
        assert!(signed_volume(&c) > 3.0);
    }
}
