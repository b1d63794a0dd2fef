//! Gaussian mixture models of RGB colour (0..255 per channel) for GrabCut: Orchard-Bouman
//! initialisation (Orchard & Bouman, "Color Quantization of Images", IEEE TSP 1991: split the
//! cluster with the largest variance along its principal axis, through its mean), per-component
//! fitting, and the data term of Rother et al.: for each component
//! `-ln pi_k + 1/2 ln det Sigma_k + 1/2 (z - mu_k)^T Sigma_k^-1 (z - mu_k)`, minimised over `k`.
//! The constant `3/2 ln 2 pi` is left out (it is the same for both models).
//!
//! Statistics are accumulated in `f64` in pixel order, so the fit is deterministic.

use alloc::vec::Vec;

/// Most components a model may have.
pub const MAX_COMPONENTS: usize = 8;

/// Added to every covariance diagonal (colour levels squared): keeps flat colours (a synthetic
/// image, a saturated region) from giving a singular covariance.
pub const VARIANCE_FLOOR: f64 = 2.0;

/// Cost of a colour under an empty model: the uniform density on the RGB cube, `3 ln 256`.
pub const EMPTY_COST: f32 = 16.635_532;

/// Per-component sums: count, sum of colours, sum of outer products (upper triangle
/// `rr rg rb gg gb bb`).
#[derive(Debug, Clone, Copy, Default)]
pub struct Stats {
    n: f64,
    s: [f64; 3],
    ss: [f64; 6],
}

impl Stats {
    /// Add one colour.
    #[cfg(test)]
    pub fn add(&mut self, z: [f32; 3]) {
        self.add_weighted(z, 1.0);
    }

    /// Add one colour counted `wt` times.
    #[inline]
    pub fn add_weighted(&mut self, z: [f32; 3], wt: f64) {
        let (r, g, b) = (z[0] as f64, z[1] as f64, z[2] as f64);
        self.n += wt;
        self.s[0] += wt * r;
        self.s[1] += wt * g;
        self.s[2] += wt * b;
        self.ss[0] += wt * r * r;
        self.ss[1] += wt * r * g;
        self.ss[2] += wt * r * b;
        self.ss[3] += wt * g * g;
        self.ss[4] += wt * g * b;
        self.ss[5] += wt * b * b;
    }

    /// Mean and covariance (upper triangle, floor not added); `None` when empty.
    fn moments(&self) -> Option<([f64; 3], [f64; 6])> {
        if self.n <= 0.0 {
            return None;
        }
        let m = [self.s[0] / self.n, self.s[1] / self.n, self.s[2] / self.n];
        let c = [
            self.ss[0] / self.n - m[0] * m[0],
            self.ss[1] / self.n - m[0] * m[1],
            self.ss[2] / self.n - m[0] * m[2],
            self.ss[3] / self.n - m[1] * m[1],
            self.ss[4] / self.n - m[1] * m[2],
            self.ss[5] / self.n - m[2] * m[2],
        ];
        Some((m, c))
    }
}

/// One fitted component.
#[derive(Debug, Clone, Copy, Default)]
struct Component {
    mean: [f32; 3],
    /// Inverse covariance, upper triangle.
    inv: [f32; 6],
    /// `-ln pi + 1/2 ln det Sigma`.
    offset: f32,
}

/// A colour mixture (possibly empty: then every colour costs [`EMPTY_COST`]).
#[derive(Debug, Clone, Default)]
pub struct Gmm {
    comps: Vec<Component>,
}

impl Gmm {
    /// Fit one component per non-empty entry of `stats` (empty entries are dropped).
    pub fn fit(stats: &[Stats]) -> Gmm {
        let total: f64 = stats.iter().map(|s| s.n).sum();
        let mut comps = Vec::with_capacity(stats.len());
        for st in stats {
            let Some((m, mut c)) = st.moments() else { continue };
            c[0] += VARIANCE_FLOOR;
            c[3] += VARIANCE_FLOOR;
            c[5] += VARIANCE_FLOOR;
            let (inv, det) = invert_sym3(c);
            if !(det.is_finite() && det > 0.0) {
                continue;
            }
            let weight = st.n / total;
            comps.push(Component {
                mean: [m[0] as f32, m[1] as f32, m[2] as f32],
                inv: inv.map(|v| v as f32),
                offset: (-libm::log(weight) + 0.5 * libm::log(det)) as f32,
            });
        }
        Gmm { comps }
    }

    /// Number of components.
    #[cfg(test)]
    pub fn len(&self) -> usize {
        self.comps.len()
    }

    /// The data term of colour `z` and the component that attains it (0 for an empty model).
    #[inline]
    pub fn cost(&self, z: [f32; 3]) -> (f32, usize) {
        let mut best = (EMPTY_COST, 0);
        let mut first = true;
        for (k, c) in self.comps.iter().enumerate() {
            let d = [z[0] - c.mean[0], z[1] - c.mean[1], z[2] - c.mean[2]];
            let i = &c.inv;
            let q = d[0] * (i[0] * d[0] + 2.0 * (i[1] * d[1] + i[2] * d[2])) + d[1] * (i[3] * d[1] + 2.0 * i[4] * d[2]) + i[5] * d[2] * d[2];
            let e = c.offset + 0.5 * q;
            if first || e < best.0 {
                best = (e, k);
                first = false;
            }
        }
        best
    }
}

/// Inverse and determinant of a symmetric 3x3 matrix given by its upper triangle.
pub(super) fn invert_sym3(c: [f64; 6]) -> ([f64; 6], f64) {
    let [a, b, cc, d, e, f] = c;
    // | a b cc |
    // | b d e  |
    // | cc e f |
    let m00 = d * f - e * e;
    let m01 = cc * e - b * f;
    let m02 = b * e - cc * d;
    let det = a * m00 + b * m01 + cc * m02;
    if det == 0.0 {
        return ([0.0; 6], 0.0);
    }
    let m11 = a * f - cc * cc;
    let m12 = b * cc - a * e;
    let m22 = a * d - b * b;
    let r = 1.0 / det;
    ([m00 * r, m01 * r, m02 * r, m11 * r, m12 * r, m22 * r], det)
}

/// Eigen-decomposition of a symmetric 3x3 matrix (upper triangle) by cyclic Jacobi rotations:
/// returns the largest eigenvalue and a unit eigenvector for it.
pub fn principal_axis(c: [f64; 6]) -> (f64, [f64; 3]) {
    let mut a = [[c[0], c[1], c[2]], [c[1], c[3], c[4]], [c[2], c[4], c[5]]];
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let scale: f64 = a.iter().flatten().map(|x| x * x).sum();
    for _sweep in 0..32 {
        let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
        if off <= 1e-30 * scale || off == 0.0 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = libm::copysign(1.0, theta) / (libm::fabs(theta) + libm::sqrt(theta * theta + 1.0));
            let cs = 1.0 / libm::sqrt(t * t + 1.0);
            let sn = t * cs;
            // a = J^T a J with J = I except J[p][p] = J[q][q] = cs, J[p][q] = sn, J[q][p] = -sn.
            for row in a.iter_mut() {
                let (x, y) = (row[p], row[q]);
                row[p] = cs * x - sn * y;
                row[q] = sn * x + cs * y;
            }
            let (rp, rq) = (a[p], a[q]);
            for k in 0..3 {
                a[p][k] = cs * rp[k] - sn * rq[k];
                a[q][k] = sn * rp[k] + cs * rq[k];
            }
            for row in v.iter_mut() {
                let (x, y) = (row[p], row[q]);
                row[p] = cs * x - sn * y;
                row[q] = sn * x + cs * y;
            }
        }
    }
    let mut k = 0;
    for i in 1..3 {
        if a[i][i] > a[k][k] {
            k = i;
        }
    }
    (a[k][k], [v[0][k], v[1][k], v[2][k]])
}

/// Orchard-Bouman clustering of `colours[idx[..]]` into at most `k` clusters: writes each entry's
/// cluster to `labels[idx]` (indices into `colours` / `labels`). Reorders `idx`. `weight(i)` is
/// how many times colour `i` counts.
pub fn orchard_bouman(colours: &[[f32; 3]], weight: impl Fn(usize) -> f64, idx: &mut [u32], k: usize, labels: &mut [u8]) -> crate::error::Result<()> {
    /// A cluster: the range `lo..hi` of `idx`, its mean, principal variance and axis.
    #[derive(Clone, Copy)]
    struct Cluster {
        lo: usize,
        hi: usize,
        var: f64,
        mean: [f64; 3],
        axis: [f64; 3],
    }
    let mut ranges: Vec<Cluster> = Vec::with_capacity(k);
    let describe = |idx: &[u32], lo: usize, hi: usize| {
        let mut st = Stats::default();
        for &i in &idx[lo..hi] {
            st.add_weighted(colours[i as usize], weight(i as usize));
        }
        match st.moments() {
            Some((mean, c)) if hi - lo >= 2 => {
                let (var, axis) = principal_axis(c);
                Cluster { lo, hi, var, mean, axis }
            }
            Some((mean, _)) => Cluster { lo, hi, var: 0.0, mean, axis: [0.0; 3] },
            None => Cluster { lo, hi, var: 0.0, mean: [0.0; 3], axis: [0.0; 3] },
        }
    };
    if idx.is_empty() {
        return Ok(());
    }
    // The two sides of a split, reused by every split (each at most the whole of `idx`).
    const WHAT: &str = "the segmentation's colour clusters";
    let mut below: Vec<u32> = crate::error::try_with_capacity(idx.len(), WHAT)?;
    let mut above: Vec<u32> = crate::error::try_with_capacity(idx.len(), WHAT)?;
    ranges.push(describe(idx, 0, idx.len()));
    while ranges.len() < k {
        // The cluster with the largest principal variance (first on ties).
        let mut best = 0;
        for (j, r) in ranges.iter().enumerate() {
            if r.var > ranges[best].var {
                best = j;
            }
        }
        let Cluster { lo, hi, var, mean: m, axis: e } = ranges[best];
        if var.is_nan() || var <= 1e-9 {
            break;
        }
        let thr = e[0] * m[0] + e[1] * m[1] + e[2] * m[2];
        let proj = |i: u32| {
            let z = colours[i as usize];
            e[0] * z[0] as f64 + e[1] * z[1] as f64 + e[2] * z[2] as f64
        };
        // Stable partition: entries at or below the mean plane first.
        let slice = &mut idx[lo..hi];
        below.clear();
        above.clear();
        for &i in slice.iter() {
            if proj(i) <= thr {
                below.push(i);
            } else {
                above.push(i);
            }
        }
        if below.is_empty() || above.is_empty() {
            // Cannot split along this axis (all on one side): never pick it again.
            ranges[best].var = 0.0;
            continue;
        }
        let mid = lo + below.len();
        slice[..below.len()].copy_from_slice(&below);
        slice[below.len()..].copy_from_slice(&above);
        ranges[best] = describe(idx, lo, mid);
        ranges.push(describe(idx, mid, hi));
    }
    for (j, r) in ranges.iter().enumerate() {
        for &i in &idx[r.lo..r.hi] {
            labels[i as usize] = j as u8;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::needless_range_loop)]
    use super::*;
    use alloc::vec;

    #[test]
    fn jacobi_finds_the_principal_axis() {
        let cases: [[f64; 6]; 4] = [
            [4.0, 0.0, 0.0, 1.0, 0.0, 9.0],
            [2.0, 1.0, 0.0, 2.0, 0.0, 1.0],
            [5.0, 2.0, 1.0, 4.0, -1.0, 3.0],
            [1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
        ];
        for c in cases {
            let (l, v) = principal_axis(c);
            let a = [[c[0], c[1], c[2]], [c[1], c[3], c[4]], [c[2], c[4], c[5]]];
            let av: Vec<f64> = (0..3).map(|i| (0..3).map(|j| a[i][j] * v[j]).sum()).collect();
            for i in 0..3 {
                assert!((av[i] - l * v[i]).abs() < 1e-9, "{c:?}: A v != l v");
            }
            let n: f64 = v.iter().map(|x| x * x).sum();
            assert!((n - 1.0).abs() < 1e-9);
            // l is the largest: the Rayleigh quotient of each axis is below it.
            for i in 0..3 {
                assert!(a[i][i] <= l + 1e-9);
            }
        }
        assert_eq!(principal_axis([9.0, 0.0, 0.0, 1.0, 0.0, 4.0]).0, 9.0);
        assert_eq!(principal_axis([1.0, 0.0, 0.0, 1.0, 0.0, 4.0]).1.map(f64::abs), [0.0, 0.0, 1.0]);
    }

    #[test]
    fn inverse_is_an_inverse() {
        let c = [5.0, 2.0, 1.0, 4.0, -1.0, 3.0];
        let (inv, det) = invert_sym3(c);
        assert!((det - (5.0 * 11.0 - 2.0 * 7.0 + 1.0 * (-6.0))).abs() < 1e-9);
        let a = [[c[0], c[1], c[2]], [c[1], c[3], c[4]], [c[2], c[4], c[5]]];
        let b = [[inv[0], inv[1], inv[2]], [inv[1], inv[3], inv[4]], [inv[2], inv[4], inv[5]]];
        for i in 0..3 {
            for j in 0..3 {
                let p: f64 = (0..3).map(|k| a[i][k] * b[k][j]).sum();
                assert!((p - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn orchard_bouman_separates_distinct_colours() {
        // Four well separated colour blobs, 50 pixels each (with a little spread).
        let centres = [[20.0f32, 20.0, 20.0], [230.0, 30.0, 30.0], [30.0, 220.0, 40.0], [40.0, 40.0, 210.0]];
        let mut colours = Vec::new();
        for (j, c) in centres.iter().enumerate() {
            for i in 0..50 {
                let o = ((i * 7 + j) % 5) as f32 - 2.0;
                colours.push([c[0] + o, c[1] - o, c[2] + 0.5 * o]);
            }
        }
        let mut idx: Vec<u32> = (0..colours.len() as u32).collect();
        let mut labels = vec![0u8; colours.len()];
        orchard_bouman(&colours, |_| 1.0, &mut idx, 4, &mut labels).unwrap();
        for j in 0..4 {
            let l = labels[j * 50];
            assert!(labels[j * 50..j * 50 + 50].iter().all(|&x| x == l), "blob {j} split");
            for k in 0..j {
                assert_ne!(labels[k * 50], l, "blobs {k} and {j} merged");
            }
        }
        // The fitted mixture explains each blob best by its own component and costs far colours more.
        let mut st = [Stats::default(); 4];
        for (i, c) in colours.iter().enumerate() {
            st[labels[i] as usize].add(*c);
        }
        let g = Gmm::fit(&st);
        assert_eq!(g.len(), 4);
        for (j, c) in centres.iter().enumerate() {
            let (e, k) = g.cost(*c);
            assert_eq!(k as u8, labels[j * 50], "blob {j}");
            assert!(e < g.cost([128.0, 128.0, 128.0]).0);
        }
    }

    #[test]
    fn degenerate_inputs() {
        // One colour repeated: one cluster, no split, finite costs.
        let colours = vec![[7.0f32, 7.0, 7.0]; 10];
        let mut idx: Vec<u32> = (0..10).collect();
        let mut labels = vec![9u8; 10];
        orchard_bouman(&colours, |_| 1.0, &mut idx, 5, &mut labels).unwrap();
        assert!(labels.iter().all(|&l| l == 0));
        let mut st = Stats::default();
        colours.iter().for_each(|c| st.add(*c));
        let g = Gmm::fit(&[st, Stats::default()]);
        assert_eq!(g.len(), 1);
        assert!(g.cost([7.0, 7.0, 7.0]).0.is_finite());
        // Empty: the uniform cost.
        assert_eq!(Gmm::fit(&[]).cost([1.0, 2.0, 3.0]), (EMPTY_COST, 0));
        let mut idx: Vec<u32> = Vec::new();
        orchard_bouman(&colours, |_| 1.0, &mut idx, 5, &mut labels).unwrap();
    }
}
