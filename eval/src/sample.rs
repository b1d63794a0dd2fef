//! Seeded, area-uniform surface sampling and point subsampling.
//!
//! [`sample_mesh`] is the core's sampler (`tmnet_lite::topology::sampling::sample_surface`, steps 1–6 of
//! `docs/sampling.md`) on every face, with the SplitMix64 state started at `seed`: face picked by the
//! cumulative area (f64, `searchsorted` left), face ids sorted, then all `r1`, then all `r2`, the
//! parallelogram fold `r1 + r2 > 1 -> (1 - r1, 1 - r2)`, and `p = a + r1 (b - a) + r2 (c - a)` in `f32`.
//! The fold makes the density uniform on each triangle, so the samples are uniform over the surface.
//! One sampler for the pipeline's error estimates and the metrics' point sets.

use tmnet_lite::topology::sampling::{sample_surface, MAX_SAMPLES};
use tmnet_lite::ErrorKind;

use crate::rng::SplitMix64;

/// Why sampling failed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SampleError {
    /// A face refers to a vertex that does not exist.
    BadIndex { face: usize },
    /// Total area is zero or not finite (no faces, all degenerate, or NaN coordinates).
    NoArea,
    /// More than [`MAX_SAMPLES`] points asked for in one call, or no memory for them.
    TooLarge { n: usize },
}

impl core::fmt::Display for SampleError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SampleError::BadIndex { face } => write!(f, "face {face} has a vertex index out of range"),
            SampleError::NoArea => write!(f, "mesh has no (finite, non-zero) surface area to sample"),
            SampleError::TooLarge { n } => {
                write!(f, "{n} samples cannot be drawn in one call (more than {MAX_SAMPLES}, or out of memory)")
            }
        }
    }
}

impl std::error::Error for SampleError {}

/// `n` area-uniform samples on the triangle mesh `(positions, faces)`; the same inputs and seed always
/// give the same points. Returns an empty vector when the mesh cannot be sampled (see
/// [`try_sample_mesh`] for the reason).
pub fn sample_mesh(positions: &[[f32; 3]], faces: &[[u32; 3]], n: usize, seed: u64) -> Vec<[f32; 3]> {
    try_sample_mesh(positions, faces, n, seed).unwrap_or_default()
}

/// [`sample_mesh`] with an error for meshes that cannot be sampled.
pub fn try_sample_mesh(
    positions: &[[f32; 3]],
    faces: &[[u32; 3]],
    n: usize,
    seed: u64,
) -> Result<Vec<[f32; 3]>, SampleError> {
    // The core reports a bad index as a message; the first bad face, by number, is checked here.
    if let Some(face) = faces.iter().position(|f| f.iter().any(|&i| i as usize >= positions.len())) {
        return Err(SampleError::BadIndex { face });
    }
    let alive = vec![true; faces.len()];
    match sample_surface(positions, faces, &alive, n, 0, &mut SplitMix64::new(seed)) {
        Ok(s) => Ok(s.points),
        Err(e) if e.kind() == ErrorKind::DegenerateMesh => Err(SampleError::NoArea),
        Err(_) => Err(SampleError::TooLarge { n }),
    }
}

/// `n` distinct points of `points` chosen uniformly without replacement (partial Fisher–Yates, seeded),
/// in the order drawn. When `n >= points.len()` all points are returned, in their original order.
pub fn subsample(points: &[[f32; 3]], n: usize, seed: u64) -> Vec<[f32; 3]> {
    if n >= points.len() {
        return points.to_vec();
    }
    let mut idx: Vec<u32> = (0..points.len() as u32).collect();
    let mut rng = SplitMix64::new(seed);
    for i in 0..n {
        let j = i + rng.below((points.len() - i) as u64) as usize;
        idx.swap(i, j);
    }
    idx[..n].iter().map(|&i| points[i as usize]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deterministic_and_on_surface() {
        // Unit square (z = 0) split in two, plus a triangle of area 1 at z = 1 (square area 1 too).
        let pos = [
            [0.0f32, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [2.0, 0.0, 1.0],
            [0.0, 1.0, 1.0],
        ];
        let faces = [[0u32, 1, 2], [0, 2, 3], [4, 5, 6]];
        let s = sample_mesh(&pos, &faces, 20000, 42);
        assert_eq!(s, sample_mesh(&pos, &faces, 20000, 42));
        assert_ne!(s, sample_mesh(&pos, &faces, 20000, 43));
        let top = s.iter().filter(|p| p[2] == 1.0).count() as f64 / s.len() as f64;
        assert!((top - 0.5).abs() < 0.02, "area weighting: {top}");
        for p in &s {
            if p[2] == 0.0 {
                assert!((0.0..=1.0).contains(&p[0]) && (0.0..=1.0).contains(&p[1]));
            } else {
                assert!(p[0] / 2.0 + p[1] <= 1.0 + 1e-6 && p[0] >= 0.0 && p[1] >= 0.0);
            }
        }
        // Uniform within the square: the mean is its centre.
        let sq: Vec<_> = s.iter().filter(|p| p[2] == 0.0).collect();
        let mx = sq.iter().map(|p| p[0] as f64).sum::<f64>() / sq.len() as f64;
        let my = sq.iter().map(|p| p[1] as f64).sum::<f64>() / sq.len() as f64;
        assert!((mx - 0.5).abs() < 0.01 && (my - 0.5).abs() < 0.01, "{mx} {my}");
    }

    #[test]
    fn errors() {
        let pos = [[0.0f32; 3], [1.0, 0.0, 0.0]];
        assert_eq!(try_sample_mesh(&pos, &[[0, 1, 2]], 5, 0), Err(SampleError::BadIndex { face: 0 }));
        assert_eq!(try_sample_mesh(&pos, &[[0, 1, 1]], 5, 0), Err(SampleError::NoArea));
        assert_eq!(try_sample_mesh(&pos, &[], 5, 0), Err(SampleError::NoArea));
        assert!(sample_mesh(&pos, &[], 5, 0).is_empty());
        let tri = [[0.0f32; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let n = MAX_SAMPLES + 1;
        assert_eq!(try_sample_mesh(&tri, &[[0, 1, 2]], n, 0), Err(SampleError::TooLarge { n }));
    }

    #[test]
    fn subsample_distinct() {
        let pts: Vec<[f32; 3]> = (0..100).map(|i| [i as f32, 0.0, 0.0]).collect();
        let s = subsample(&pts, 30, 1);
        let mut xs: Vec<i32> = s.iter().map(|p| p[0] as i32).collect();
        xs.sort();
        xs.dedup();
        assert_eq!(xs.len(), 30);
        assert_eq!(s, subsample(&pts, 30, 1));
        assert_eq!(subsample(&pts, 500, 1), pts);
    }
}
