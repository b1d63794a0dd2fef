//! Point-to-point rigid ICP (Besl & McKay 1992), used by the paper's protocol to align each prediction
//! to its ground truth before CD/EMD ("we apply ICP on all the results for finer alignment").
//!
//! Each iteration matches every (transformed) source point to its nearest target point with a kd-tree
//! and solves the orthogonal Procrustes / Kabsch problem in closed form. The 3x3 Kabsch step uses Horn's
//! unit-quaternion method (the rotation is the top eigenvector of a symmetric 4x4 matrix built from the
//! cross-covariance, found with cyclic Jacobi rotations): it is equivalent to the SVD solution with the
//! reflection fix, always returns a proper rotation, and needs no SVD code.

// Small fixed-size matrix code reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

use serde::{Deserialize, Serialize};

use crate::kdtree::KdTree;

/// Options of [`icp`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IcpOptions {
    /// Maximum number of correspondence/solve rounds.
    pub max_iterations: usize,
    /// Stop when the RMSE changes by at most `tolerance * rmse` between rounds.
    pub tolerance: f64,
    /// Ignore pairs farther apart than this (None: use all pairs).
    pub max_correspondence_distance: Option<f64>,
}

impl Default for IcpOptions {
    fn default() -> Self {
        Self { max_iterations: 50, tolerance: 1e-9, max_correspondence_distance: None }
    }
}

/// A rigid motion `x -> r x + t` mapping the source onto the target, with the final fit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rigid {
    /// Rotation, row-major (`(r x)_i = sum_j r[i][j] x_j`).
    pub r: [[f64; 3]; 3],
    /// Translation.
    pub t: [f64; 3],
    /// RMS nearest-neighbour distance of the transformed source to the target (pairs kept).
    pub rmse: f64,
    /// Rounds run.
    pub iterations: usize,
}

impl Rigid {
    /// The identity motion.
    pub fn identity() -> Self {
        Self { r: IDENT, t: [0.0; 3], rmse: f64::NAN, iterations: 0 }
    }

    /// Applies the motion to one point (in `f64`).
    #[inline]
    pub fn apply_f64(&self, p: &[f32; 3]) -> [f64; 3] {
        transform(&self.r, &self.t, p)
    }

    /// Rotation angle of `r` in radians.
    pub fn angle(&self) -> f64 {
        rotation_angle(&self.r)
    }
}

const IDENT: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

#[inline]
fn transform(r: &[[f64; 3]; 3], t: &[f64; 3], p: &[f32; 3]) -> [f64; 3] {
    let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
    [
        r[0][0] * x + r[0][1] * y + r[0][2] * z + t[0],
        r[1][0] * x + r[1][1] * y + r[1][2] * z + t[1],
        r[2][0] * x + r[2][1] * y + r[2][2] * z + t[2],
    ]
}

/// Applies `rigid` to `points` (computed in `f64`, stored as `f32`).
pub fn apply(rigid: &Rigid, points: &[[f32; 3]]) -> Vec<[f32; 3]> {
    points
        .iter()
        .map(|p| {
            let q = rigid.apply_f64(p);
            [q[0] as f32, q[1] as f32, q[2] as f32]
        })
        .collect()
}

/// Angle (radians) of a rotation matrix, robust near 0 and pi.
pub fn rotation_angle(r: &[[f64; 3]; 3]) -> f64 {
    let s = ((r[2][1] - r[1][2]).powi(2) + (r[0][2] - r[2][0]).powi(2) + (r[1][0] - r[0][1]).powi(2)).sqrt() * 0.5;
    let c = (r[0][0] + r[1][1] + r[2][2] - 1.0) * 0.5;
    s.atan2(c)
}

/// Point-to-point ICP aligning `source` to `target`; returns the motion to apply to `source`.
/// Empty inputs give the identity with NaN RMSE.
pub fn icp(source: &[[f32; 3]], target: &[[f32; 3]], opts: &IcpOptions) -> Rigid {
    if source.is_empty() || target.is_empty() {
        return Rigid::identity();
    }
    let tree = KdTree::new(target);
    let max_d2 = opts.max_correspondence_distance.map_or(f64::INFINITY, |d| d * d);
    let mut r = IDENT;
    let mut t = [0.0; 3];
    let mut prev = f64::INFINITY;
    let mut iterations = 0;
    let mut rmse;
    loop {
        // Correspondences under the current motion: (target index, squared distance) per source point.
        let pairs = crate::chamfer::map_queries(source, |p| {
            let x = transform(&r, &t, p);
            let q = [x[0] as f32, x[1] as f32, x[2] as f32];
            let (j, _) = tree.nearest(q).unwrap_or((0, 0.0));
            let g = &target[j as usize];
            let d2 = (x[0] - g[0] as f64).powi(2) + (x[1] - g[1] as f64).powi(2) + (x[2] - g[2] as f64).powi(2);
            (j, d2)
        });
        let kept: Vec<(usize, u32)> =
            pairs.iter().enumerate().filter(|(_, (_, d2))| *d2 <= max_d2).map(|(i, (j, _))| (i, *j)).collect();
        let sum: f64 = pairs.iter().filter(|(_, d2)| *d2 <= max_d2).map(|(_, d2)| d2).sum();
        rmse = if kept.is_empty() { f64::NAN } else { (sum / kept.len() as f64).sqrt() };
        let converged = (prev - rmse).abs() <= opts.tolerance * rmse.max(f64::MIN_POSITIVE) || rmse == 0.0;
        if kept.len() < 3 || converged || iterations >= opts.max_iterations || !rmse.is_finite() {
            break;
        }
        prev = rmse;
        let src: Vec<[f64; 3]> = kept.iter().map(|&(i, _)| to64(&source[i])).collect();
        let dst: Vec<[f64; 3]> = kept.iter().map(|&(_, j)| to64(&target[j as usize])).collect();
        (r, t) = kabsch(&src, &dst);
        iterations += 1;
    }
    Rigid { r, t, rmse, iterations }
}

fn to64(p: &[f32; 3]) -> [f64; 3] {
    [p[0] as f64, p[1] as f64, p[2] as f64]
}

/// Least-squares rigid motion `(r, t)` with `r src_i + t ~ dst_i` (equal lengths, at least 1 pair;
/// with fewer than 3 non-collinear pairs the rotation is not unique and one minimiser is returned).
pub fn kabsch(src: &[[f64; 3]], dst: &[[f64; 3]]) -> ([[f64; 3]; 3], [f64; 3]) {
    assert_eq!(src.len(), dst.len());
    let n = src.len().max(1) as f64;
    let mut cs = [0.0; 3];
    let mut cd = [0.0; 3];
    for (s, d) in src.iter().zip(dst) {
        for k in 0..3 {
            cs[k] += s[k];
            cd[k] += d[k];
        }
    }
    for k in 0..3 {
        cs[k] /= n;
        cd[k] /= n;
    }
    // Cross-covariance m[a][b] = sum (s_a - cs_a)(d_b - cd_b).
    let mut m = [[0.0f64; 3]; 3];
    for (s, d) in src.iter().zip(dst) {
        let sc = [s[0] - cs[0], s[1] - cs[1], s[2] - cs[2]];
        let dc = [d[0] - cd[0], d[1] - cd[1], d[2] - cd[2]];
        for a in 0..3 {
            for b in 0..3 {
                m[a][b] += sc[a] * dc[b];
            }
        }
    }
    let (sxx, sxy, sxz) = (m[0][0], m[0][1], m[0][2]);
    let (syx, syy, syz) = (m[1][0], m[1][1], m[1][2]);
    let (szx, szy, szz) = (m[2][0], m[2][1], m[2][2]);
    let nm = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let q = top_eigenvector4(nm);
    let r = quat_to_matrix(q);
    let rc = [
        r[0][0] * cs[0] + r[0][1] * cs[1] + r[0][2] * cs[2],
        r[1][0] * cs[0] + r[1][1] * cs[1] + r[1][2] * cs[2],
        r[2][0] * cs[0] + r[2][1] * cs[1] + r[2][2] * cs[2],
    ];
    (r, [cd[0] - rc[0], cd[1] - rc[1], cd[2] - rc[2]])
}

fn quat_to_matrix(q: [f64; 4]) -> [[f64; 3]; 3] {
    let nrm = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let (w, x, y, z) = (q[0] / nrm, q[1] / nrm, q[2] / nrm, q[3] / nrm);
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

/// Eigenvector of the largest eigenvalue of a symmetric 4x4 matrix (cyclic Jacobi).
fn top_eigenvector4(mut a: [[f64; 4]; 4]) -> [f64; 4] {
    let mut v = [[0.0f64; 4]; 4];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _sweep in 0..50 {
        let off: f64 = (0..4)
            .flat_map(|i| (0..4).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum();
        let diag: f64 = (0..4).map(|i| a[i][i] * a[i][i]).sum();
        if off <= 1e-30 * diag.max(f64::MIN_POSITIVE) {
            break;
        }
        for p in 0..3 {
            for q in p + 1..4 {
                if a[p][q] == 0.0 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..4 {
                    let (akp, akq) = (a[k][p], a[k][q]);
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..4 {
                    let (apk, aqk) = (a[p][k], a[q][k]);
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for row in v.iter_mut() {
                    let (vkp, vkq) = (row[p], row[q]);
                    row[p] = c * vkp - s * vkq;
                    row[q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let mut best = 0;
    for i in 1..4 {
        if a[i][i] > a[best][best] {
            best = i;
        }
    }
    [v[0][best], v[1][best], v[2][best], v[3][best]]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    fn rot(axis: [f64; 3], angle: f64) -> [[f64; 3]; 3] {
        let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
        let h = angle / 2.0;
        quat_to_matrix([h.cos(), h.sin() * axis[0] / n, h.sin() * axis[1] / n, h.sin() * axis[2] / n])
    }

    fn rel_rot_err(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> f64 {
        // angle of a^T b
        let mut m = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] = (0..3).map(|k| a[k][i] * b[k][j]).sum();
            }
        }
        rotation_angle(&m)
    }

    #[test]
    fn kabsch_exact() {
        let mut rng = SplitMix64::new(3);
        let src: Vec<[f64; 3]> = (0..50).map(|_| [rng.next_f64(), rng.next_f64(), rng.next_f64()]).collect();
        for (axis, ang) in
            [([1.0, 2.0, 3.0], 0.3), ([0.0, 0.0, 1.0], 3.0), ([1.0, -1.0, 0.5], 1e-4), ([0.3, 0.2, -1.0], 0.0)]
        {
            let r = rot(axis, ang);
            let t = [0.1, -0.2, 0.3];
            let dst: Vec<[f64; 3]> = src
                .iter()
                .map(|p| [0, 1, 2].map(|i| r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2] + t[i]))
                .collect();
            let (re, te) = kabsch(&src, &dst);
            assert!(rel_rot_err(&r, &re) < 1e-10, "{ang}");
            for k in 0..3 {
                assert!((te[k] - t[k]).abs() < 1e-10);
            }
        }
    }

    #[test]
    fn icp_recovers_small_motion() {
        let mut rng = SplitMix64::new(11);
        // Points on an anisotropic box surface (no symmetry that would make the motion ambiguous).
        let target: Vec<[f32; 3]> = (0..3000)
            .map(|_| {
                let mut p = [rng.next_f64() * 1.0, rng.next_f64() * 0.6, rng.next_f64() * 0.3];
                let f = rng.below(3) as usize;
                p[f] = if rng.next_f64() < 0.5 { 0.0 } else { [1.0, 0.6, 0.3][f] };
                [p[0] as f32 - 0.5, p[1] as f32 - 0.3, p[2] as f32 - 0.15]
            })
            .collect();
        let r = rot([0.2, 1.0, 0.4], 0.15);
        let t = [0.03, -0.02, 0.01];
        // source = inverse motion of target, so icp should return (r, t).
        let source: Vec<[f32; 3]> = target
            .iter()
            .map(|p| {
                let d = [p[0] as f64 - t[0], p[1] as f64 - t[1], p[2] as f64 - t[2]];
                [0, 1, 2].map(|i| (r[0][i] * d[0] + r[1][i] * d[1] + r[2][i] * d[2]) as f32)
            })
            .collect();
        let fit = icp(&source, &target, &IcpOptions { max_iterations: 200, ..Default::default() });
        assert!(rel_rot_err(&r, &fit.r) < 1e-4, "rot err {}", rel_rot_err(&r, &fit.r));
        for k in 0..3 {
            assert!((fit.t[k] - t[k]).abs() < 1e-5, "t {:?}", fit.t);
        }
        assert!(fit.rmse < 1e-5);
        let moved = apply(&fit, &source);
        assert!(crate::chamfer(&moved, &target).cd < 1e-9);
    }
}
