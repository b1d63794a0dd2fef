//! The Chamfer distance as the TMNet authors define it: the mean squared nearest-neighbour distance in
//! each direction, summed (no 1/2, no square root; their README multiplies by 1000 for display only).
//!
//! Neighbours come from an exact [`KdTree`] search in `f32`; the distance to the neighbour found is
//! then recomputed in `f64` from the `f32` coordinates ([`sq_dist_f64`]) and the means are taken in
//! `f64`, summed in query order. The functions here run on the calling thread; the evaluation crate
//! maps [`nn_sq_dist_f64`] over its queries in parallel, which gives the same numbers.
#![forbid(unsafe_code)]

use alloc::vec::Vec;

use super::{sq_dist_f64, KdTree};

/// Chamfer distance between point sets `a` and `b` (squared Euclidean, means per direction).
///
/// `cd = a_to_b + b_to_a`. In the evaluation `a` is the prediction and `b` the ground truth, so
/// `a_to_b` is "prediction -> GT" (accuracy) and `b_to_a` "GT -> prediction" (completeness).
#[derive(Clone, Copy, Debug, PartialEq)]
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
        Self {
            a_to_b: ab,
            b_to_a: ba,
            cd: ab + ba,
        }
    }
}

fn mean(x: &[f64]) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    x.iter().sum::<f64>() / x.len() as f64
}

/// Chamfer distance (see [`Chamfer`]), one kd-tree per set. If either set is empty every field is
/// NaN.
pub fn chamfer(a: &[[f32; 3]], b: &[[f32; 3]]) -> Chamfer {
    Chamfer::from_sq_dists(&nn_sq_dists_f64(a, b), &nn_sq_dists_f64(b, a))
}

/// Squared distance from `q` to its nearest point of `reference`, found by `tree` (built over
/// `reference`) and recomputed in `f64` from the `f32` coordinates; `+inf` when `reference` is empty.
/// One query of [`chamfer()`]; the evaluation maps it over its queries in parallel.
#[inline]
pub fn nn_sq_dist_f64(tree: &KdTree, reference: &[[f32; 3]], q: [f32; 3]) -> f64 {
    match tree.nearest(q) {
        Some((i, _)) => sq_dist_f64(q, reference[i as usize]),
        None => f64::INFINITY,
    }
}

/// [`nn_sq_dist_f64`] of every point of `query` against `reference` (every entry `+inf` when
/// `reference` is empty).
pub fn nn_sq_dists_f64(query: &[[f32; 3]], reference: &[[f32; 3]]) -> Vec<f64> {
    let tree = KdTree::new(reference);
    query
        .iter()
        .map(|&q| nn_sq_dist_f64(&tree, reference, q))
        .collect()
}
