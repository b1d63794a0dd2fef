//! Chamfer distance and F-score from exact nearest-neighbour distances.

use serde::{Deserialize, Serialize};

use crate::kdtree::KdTree;

/// Below this many queries a search stays on the calling thread.
#[cfg(feature = "parallel")]
const PAR_MIN_QUERIES: usize = 2048;

/// Chamfer distance between point sets `a` and `b` (squared Euclidean, means per direction).
///
/// `cd = a_to_b + b_to_a`, the authors' CD (their README multiplies by 1000 for display only).
/// In the evaluation driver `a` is the prediction and `b` the ground truth, so `a_to_b` is
/// "prediction -> GT" (accuracy) and `b_to_a` "GT -> prediction" (completeness).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Chamfer {
    /// Mean over `a` of the squared distance to the nearest point of `b`.
    pub a_to_b: f64,
    /// Mean over `b` of the squared distance to the nearest point of `a`.
    pub b_to_a: f64,
    /// `a_to_b + b_to_a`.
    pub cd: f64,
}

impl Chamfer {
    /// Builds the result from per-point squared NN distances (`a -> b` and `b -> a`).
    /// An empty direction gives NaN.
    pub fn from_sq_dists(a_to_b: &[f64], b_to_a: &[f64]) -> Self {
        let ab = mean(a_to_b);
        let ba = mean(b_to_a);
        Self { a_to_b: ab, b_to_a: ba, cd: ab + ba }
    }
}

fn mean(x: &[f64]) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    x.iter().sum::<f64>() / x.len() as f64
}

/// Chamfer distance (see [`Chamfer`]). Builds one kd-tree per set; the two directions and the queries
/// run in parallel with the `parallel` feature. If either set is empty every field is NaN.
pub fn chamfer(a: &[[f32; 3]], b: &[[f32; 3]]) -> Chamfer {
    let (ab, ba) = nn_sq_dists_both(a, b);
    Chamfer::from_sq_dists(&ab, &ba)
}

/// Squared distance from each query point to its nearest reference point (`f32`, from the search).
/// With an empty `reference` every entry is `+inf`.
pub fn nn_sq_dists(query: &[[f32; 3]], reference: &[[f32; 3]]) -> Vec<f32> {
    if reference.is_empty() {
        return vec![f32::INFINITY; query.len()];
    }
    let tree = KdTree::new(reference);
    map_queries(query, |q| tree.nearest(*q).map_or(f32::INFINITY, |(_, d)| d))
}

/// Like [`nn_sq_dists`] but the distance to the nearest point found is recomputed in `f64` from the
/// `f32` coordinates (what the Chamfer and F-score use; agrees with a float64 reference to ~1e-7).
pub fn nn_sq_dists_f64(query: &[[f32; 3]], reference: &[[f32; 3]]) -> Vec<f64> {
    if reference.is_empty() {
        return vec![f64::INFINITY; query.len()];
    }
    let tree = KdTree::new(reference);
    nn_sq_dists_f64_tree(query, reference, &tree)
}

/// [`nn_sq_dists_f64`] against a prebuilt tree over `reference`.
pub fn nn_sq_dists_f64_tree(query: &[[f32; 3]], reference: &[[f32; 3]], tree: &KdTree) -> Vec<f64> {
    map_queries(query, |q| match tree.nearest(*q) {
        Some((i, _)) => sq64(q, &reference[i as usize]),
        None => f64::INFINITY,
    })
}

/// Nearest reference index for each query (`u32::MAX` when `reference` is empty).
pub fn nn_indices(query: &[[f32; 3]], reference: &[[f32; 3]]) -> Vec<u32> {
    let tree = KdTree::new(reference);
    map_queries(query, |q| tree.nearest(*q).map_or(u32::MAX, |(i, _)| i))
}

/// Both directions at once: `(a -> b, b -> a)` squared NN distances in `f64`.
pub fn nn_sq_dists_both(a: &[[f32; 3]], b: &[[f32; 3]]) -> (Vec<f64>, Vec<f64>) {
    #[cfg(feature = "parallel")]
    {
        if a.len() + b.len() >= PAR_MIN_QUERIES {
            return rayon::join(|| nn_sq_dists_f64(a, b), || nn_sq_dists_f64(b, a));
        }
    }
    (nn_sq_dists_f64(a, b), nn_sq_dists_f64(b, a))
}

#[inline(always)]
pub(crate) fn sq64(a: &[f32; 3], b: &[f32; 3]) -> f64 {
    let dx = a[0] as f64 - b[0] as f64;
    let dy = a[1] as f64 - b[1] as f64;
    let dz = a[2] as f64 - b[2] as f64;
    dx * dx + dy * dy + dz * dz
}

pub(crate) fn map_queries<T: Send, F: Fn(&[f32; 3]) -> T + Sync>(query: &[[f32; 3]], f: F) -> Vec<T> {
    #[cfg(feature = "parallel")]
    {
        if query.len() >= PAR_MIN_QUERIES {
            use rayon::prelude::*;
            return query.par_iter().with_min_len(256).map(&f).collect();
        }
    }
    query.iter().map(f).collect()
}

/// Precision, recall and F-score at one threshold.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FScore {
    /// The threshold, in the unit given by `squared` when it was computed.
    pub threshold: f64,
    /// Fraction of `a` (prediction) points within the threshold of `b`.
    pub precision: f64,
    /// Fraction of `b` (ground-truth) points within the threshold of `a`.
    pub recall: f64,
    /// `2 P R / (P + R)`, 0 when both are 0. A fraction; the README prints `x100`.
    pub f: f64,
}

/// F-score of prediction `a` against ground truth `b` for each threshold (Tatarchenko et al. 2019).
///
/// A point counts when its NN distance is strictly below the threshold. With `squared = true` the
/// threshold is compared with the *squared* distance: this is how the authors' README value 0.002
/// must be read (see `docs/evaluation.md`); with `squared = false` it is a plain distance.
pub fn fscore(a: &[[f32; 3]], b: &[[f32; 3]], thresholds: &[f64], squared: bool) -> Vec<FScore> {
    let (ab, ba) = nn_sq_dists_both(a, b);
    fscore_from_sq_dists(&ab, &ba, thresholds, squared)
}

/// F-scores from precomputed squared NN distances (`a -> b`, `b -> a`), so one search serves Chamfer and
/// F-score.
pub fn fscore_from_sq_dists(a_to_b: &[f64], b_to_a: &[f64], thresholds: &[f64], squared: bool) -> Vec<FScore> {
    thresholds
        .iter()
        .map(|&t| {
            let t2 = if squared { t } else { t * t };
            let frac = |d: &[f64]| {
                if d.is_empty() {
                    0.0
                } else {
                    d.iter().filter(|&&x| x < t2).count() as f64 / d.len() as f64
                }
            };
            let precision = frac(a_to_b);
            let recall = frac(b_to_a);
            let f = if precision + recall > 0.0 { 2.0 * precision * recall / (precision + recall) } else { 0.0 };
            FScore { threshold: t, precision, recall, f }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    fn cloud(n: usize, seed: u64) -> Vec<[f32; 3]> {
        let mut r = SplitMix64::new(seed);
        (0..n).map(|_| [r.next_f64() as f32, r.next_f64() as f32, r.next_f64() as f32]).collect()
    }

    fn brute(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
        a.iter().map(|p| b.iter().map(|q| sq64(p, q)).fold(f64::INFINITY, f64::min)).sum::<f64>() / a.len() as f64
    }

    #[test]
    fn chamfer_matches_brute_force() {
        for &(n, m, s) in &[(1usize, 1usize, 1u64), (10, 3, 2), (257, 1000, 3), (3000, 2500, 4)] {
            let a = cloud(n, s);
            let b = cloud(m, s + 100);
            let c = chamfer(&a, &b);
            let (ab, ba) = (brute(&a, &b), brute(&b, &a));
            assert!((c.a_to_b - ab).abs() <= 1e-12 * ab.max(1e-30), "{} vs {}", c.a_to_b, ab);
            assert!((c.b_to_a - ba).abs() <= 1e-12 * ba.max(1e-30));
            assert!((c.cd - (ab + ba)).abs() <= 1e-12 * (ab + ba));
        }
    }

    #[test]
    fn chamfer_identity_and_empty() {
        let a = cloud(100, 5);
        let c = chamfer(&a, &a);
        assert_eq!(c.cd, 0.0);
        assert!(chamfer(&a, &[]).cd.is_nan());
        assert!(nn_sq_dists(&a, &[]).iter().all(|d| d.is_infinite()));
    }

    #[test]
    fn fscore_hand_example() {
        // a: two points; b: one point at the origin.
        let a = [[0.0f32, 0.0, 0.0], [0.1, 0.0, 0.0]];
        let b = [[0.0f32, 0.0, 0.0]];
        // Distance 0.1 (squared 0.01): threshold 0.05 on distance keeps only the first a point.
        let f = fscore(&a, &b, &[0.05, 0.2], false);
        assert_eq!(f[0].precision, 0.5);
        assert_eq!(f[0].recall, 1.0);
        assert!((f[0].f - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(f[1].f, 1.0);
        // The same on squared distance: 0.002 < 0.01, so again only one of the two.
        let g = fscore(&a, &b, &[0.002], true);
        assert_eq!(g[0].precision, 0.5);
    }
}
