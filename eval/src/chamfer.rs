//! Chamfer distance and F-score from exact nearest-neighbour distances.
//!
//! The kd-tree and the Chamfer terms are the core's ([`tmnet_lite::geometry`]); this module runs their
//! queries in parallel (with the `parallel` feature, same numbers either way), and adds the F-score and
//! the report's serde form of [`Chamfer`].

use serde::{Deserialize, Serialize};

pub use tmnet_lite::geometry::Chamfer;
use tmnet_lite::geometry::{nn_sq_dist_f64, KdTree};

/// Below this many queries a search stays on the calling thread.
#[cfg(feature = "parallel")]
const PAR_MIN_QUERIES: usize = 2048;

/// [`Chamfer`] (the core's, no serde in the `no_std` core) as it appears in the JSON reports: the three
/// fields by name.
#[derive(Serialize, Deserialize)]
#[serde(remote = "Chamfer")]
struct ChamferDef {
    a_to_b: f64,
    b_to_a: f64,
    cd: f64,
}

/// Serde for `Option<Chamfer>` fields (`null` when absent) through [`ChamferDef`].
pub(crate) mod opt_serde {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use super::{Chamfer, ChamferDef};

    #[derive(Serialize, Deserialize)]
    struct Wrap(#[serde(with = "ChamferDef")] Chamfer);

    pub(crate) fn serialize<S: Serializer>(c: &Option<Chamfer>, s: S) -> Result<S::Ok, S::Error> {
        c.map(Wrap).serialize(s)
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Chamfer>, D::Error> {
        Ok(Option::<Wrap>::deserialize(d)?.map(|Wrap(c)| c))
    }
}

/// Chamfer distance (see [`Chamfer`]): the core's [`tmnet_lite::geometry::chamfer()`], with the two
/// directions and the queries in parallel under the `parallel` feature. If either set is empty every
/// field is NaN.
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
/// `f32` coordinates (what the Chamfer and F-score use; agrees with a float64 reference to ~1e-7):
/// [`tmnet_lite::geometry::nn_sq_dists_f64`], in parallel.
pub fn nn_sq_dists_f64(query: &[[f32; 3]], reference: &[[f32; 3]]) -> Vec<f64> {
    if reference.is_empty() {
        return vec![f64::INFINITY; query.len()];
    }
    let tree = KdTree::new(reference);
    nn_sq_dists_f64_tree(query, reference, &tree)
}

/// [`nn_sq_dists_f64`] against a prebuilt tree over `reference`.
pub fn nn_sq_dists_f64_tree(query: &[[f32; 3]], reference: &[[f32; 3]], tree: &KdTree) -> Vec<f64> {
    map_queries(query, |q| nn_sq_dist_f64(tree, reference, *q))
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

    /// The parallel queries give the core's sequential Chamfer bit for bit (brute force: the core's
    /// tests), on both sides of the parallel threshold, and the same f32 distances as the tree.
    #[test]
    fn parallel_chamfer_is_the_cores() {
        for &(n, m, s) in &[(1usize, 1usize, 1u64), (10, 3, 2), (257, 1000, 3), (3000, 2500, 4)] {
            let (a, b) = (cloud(n, s), cloud(m, s + 100));
            assert_eq!(chamfer(&a, &b), tmnet_lite::geometry::chamfer(&a, &b));
            assert_eq!(nn_sq_dists_f64(&a, &b), tmnet_lite::geometry::nn_sq_dists_f64(&a, &b));
            let t = KdTree::new(&b);
            let f32s: Vec<f32> = a.iter().map(|&q| t.nearest(q).unwrap().1).collect();
            assert_eq!(nn_sq_dists(&a, &b), f32s);
            assert_eq!(nn_indices(&a, &b), a.iter().map(|&q| t.nearest(q).unwrap().0).collect::<Vec<_>>());
        }
        let a = cloud(100, 5);
        assert!(chamfer(&a, &[]).cd.is_nan());
        assert!(nn_sq_dists(&a, &[]).iter().all(|d| d.is_infinite()));
        assert!(nn_indices(&a, &[]).iter().all(|&i| i == u32::MAX));
    }

    /// The report's JSON form of a Chamfer: the three fields by name, `null` when absent.
    #[test]
    fn chamfer_json_round_trip() {
        #[derive(Serialize, Deserialize, PartialEq, Debug)]
        struct Row {
            #[serde(with = "opt_serde", default)]
            c: Option<Chamfer>,
        }
        let some = Row { c: Some(Chamfer { a_to_b: 0.25, b_to_a: 0.5, cd: 0.75 }) };
        let js = serde_json::to_string(&some).unwrap();
        assert_eq!(js, r#"{"c":{"a_to_b":0.25,"b_to_a":0.5,"cd":0.75}}"#);
        assert_eq!(serde_json::from_str::<Row>(&js).unwrap(), some);
        assert_eq!(serde_json::to_string(&Row { c: None }).unwrap(), r#"{"c":null}"#);
        assert_eq!(serde_json::from_str::<Row>(r#"{"c":null}"#).unwrap(), Row { c: None });
        assert_eq!(serde_json::from_str::<Row>("{}").unwrap(), Row { c: None });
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
