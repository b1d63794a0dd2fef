//! The kd-tree and the Chamfer terms against brute force on random point sets (empty, one point,
//! duplicates, exact ties, queries outside the cloud).

use alloc::vec;
use alloc::vec::Vec;

use super::*;
use crate::topology::SplitMix64;

/// `n` points in the box `[0, 1] x [0, 0.5] x [-1, 1]`, seeded.
fn cloud(n: usize, seed: u64) -> Vec<[f32; 3]> {
    let mut r = SplitMix64::new(seed);
    (0..n)
        .map(|_| {
            [
                r.next_f64() as f32,
                r.next_f64() as f32 * 0.5,
                r.next_f64() as f32 * 2.0 - 1.0,
            ]
        })
        .collect()
}

/// The smallest `f32` squared distance from `q` to `pts` (what the tree must find).
fn brute_f32(q: [f32; 3], pts: &[[f32; 3]]) -> f32 {
    pts.iter()
        .map(|&p| sq_dist(q, p))
        .fold(f32::INFINITY, f32::min)
}

/// Mean over `a` of the smallest `f64` squared distance to `b`.
fn brute_mean_f64(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
    a.iter()
        .map(|&p| {
            b.iter()
                .map(|&q| sq_dist_f64(p, q))
                .fold(f64::INFINITY, f64::min)
        })
        .sum::<f64>()
        / a.len() as f64
}

/// Checks every query: the distance is the brute-force minimum and the index is a point at it.
fn check_exact(pts: &[[f32; 3]], queries: &[[f32; 3]]) {
    let t = KdTree::new(pts);
    assert_eq!(t.len(), pts.len());
    for &q in queries {
        let (i, d) = t.nearest(q).unwrap();
        assert_eq!(d, brute_f32(q, pts), "query {q:?}");
        assert_eq!(sq_dist(q, pts[i as usize]), d, "query {q:?}: index {i}");
    }
}

#[test]
fn kdtree_matches_brute_force() {
    for &(n, m) in &[
        (1usize, 5usize),
        (2, 9),
        (7, 20),
        (13, 50),
        (500, 300),
        (3000, 200),
    ] {
        let pts = cloud(n, n as u64);
        // Queries inside the cloud and up to half its size outside it.
        let qs: Vec<[f32; 3]> = cloud(m, 99 + n as u64)
            .into_iter()
            .map(|q| [q[0] * 2.0 - 0.5, q[1] * 2.0 - 0.25, q[2] * 1.5])
            .collect();
        check_exact(&pts, &qs);
    }
}

#[test]
fn kdtree_empty() {
    let t = KdTree::new(&[]);
    assert!(t.is_empty());
    assert_eq!(t.len(), 0);
    assert!(t.nearest([0.0; 3]).is_none());
}

#[test]
fn kdtree_duplicates_and_ties() {
    // One point 100 times: distance 0 from itself, the same index on every query and rebuild.
    let same = vec![[0.5f32, 0.5, 0.5]; 100];
    let t = KdTree::new(&same);
    let (i, d) = t.nearest([0.5, 0.5, 0.5]).unwrap();
    assert_eq!(d, 0.0);
    assert_eq!(KdTree::new(&same).nearest([0.9, 0.1, 0.5]).unwrap().0, i);
    // Every point three times, in a shuffled order.
    let base = cloud(400, 7);
    let mut dup: Vec<[f32; 3]> = base.iter().flat_map(|&p| [p, p, p]).collect();
    let mut r = SplitMix64::new(8);
    for k in (1..dup.len()).rev() {
        dup.swap(k, r.below(k as u64 + 1) as usize);
    }
    check_exact(&dup, &cloud(300, 9));
    check_exact(&dup, &base);
    // Exact ties: the integer grid queried at cell centres and on the grid itself (power-of-two
    // coordinates, so the equal distances are equal in f32 too).
    let grid: Vec<[f32; 3]> = (0..6 * 6 * 6)
        .map(|k| [(k % 6) as f32, (k / 6 % 6) as f32, (k / 36) as f32])
        .collect();
    let centres: Vec<[f32; 3]> = grid
        .iter()
        .map(|p| [p[0] + 0.5, p[1] + 0.5, p[2] - 0.5])
        .collect();
    check_exact(&grid, &centres);
    check_exact(&grid, &grid);
    let a = KdTree::new(&grid).nearest([2.5, 2.5, 2.5]).unwrap();
    assert_eq!(KdTree::new(&grid).nearest([2.5, 2.5, 2.5]).unwrap(), a);
}

#[test]
fn kdtree_nan_query_gets_a_point() {
    let pts = cloud(50, 3);
    let (i, d) = KdTree::new(&pts).nearest([f32::NAN, 0.0, 0.0]).unwrap();
    assert!((i as usize) < pts.len());
    assert!(d.is_nan());
}

#[test]
fn chamfer_matches_brute_force() {
    for &(n, m, s) in &[
        (1usize, 1usize, 1u64),
        (10, 3, 2),
        (257, 1000, 3),
        (3000, 2500, 4),
    ] {
        let a = cloud(n, s);
        let b = cloud(m, s + 100);
        let c = chamfer(&a, &b);
        let (ab, ba) = (brute_mean_f64(&a, &b), brute_mean_f64(&b, &a));
        assert!(
            (c.a_to_b - ab).abs() <= 1e-12 * ab.max(1e-30),
            "{} vs {}",
            c.a_to_b,
            ab
        );
        assert!((c.b_to_a - ba).abs() <= 1e-12 * ba.max(1e-30));
        assert!((c.cd - (ab + ba)).abs() <= 1e-12 * (ab + ba));
        assert_eq!(c.cd, c.a_to_b + c.b_to_a);
    }
}

#[test]
fn chamfer_identity_duplicates_and_empty() {
    let a = cloud(100, 5);
    assert_eq!(chamfer(&a, &a).cd, 0.0);
    let twice: Vec<[f32; 3]> = a.iter().chain(&a).copied().collect();
    assert_eq!(chamfer(&a, &twice).cd, 0.0);
    assert!(chamfer(&a, &[]).cd.is_nan());
    assert!(chamfer(&[], &a).a_to_b.is_nan());
    assert!(chamfer(&[], &[]).cd.is_nan());
    assert!(nn_sq_dists_f64(&a, &[]).iter().all(|d| *d == f64::INFINITY));
}

#[test]
fn bounding_box_and_widest_axis() {
    assert_eq!(
        bounding_box(&[]),
        ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3])
    );
    let pts = [[1.0f32, -2.0, 3.0], [f32::NAN, 4.0, -1.0], [0.0, 0.0, 0.0]];
    let (lo, hi) = bounding_box(&pts);
    assert_eq!((lo, hi), ([0.0, -2.0, -1.0], [1.0, 4.0, 3.0]));
    assert_eq!(widest_axis(lo, hi), 1);
    // Ties go to the lower axis.
    assert_eq!(widest_axis([0.0; 3], [1.0; 3]), 0);
    assert_eq!(widest_axis([0.0; 3], [0.5, 1.0, 1.0]), 1);
    assert_eq!(widest_axis([0.0; 3], [0.5, 0.5, 1.0]), 2);
}
