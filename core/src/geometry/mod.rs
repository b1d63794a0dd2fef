//! Point-set geometry that every crate shares: an exact nearest-neighbour [`KdTree`] and the Chamfer
//! distance ([`chamfer()`]) the evaluation, the trainer and the tools report.
//!
//! Points are plain `[f32; 3]`. Every distance here is squared, so nothing needs a square root. The
//! search compares `f32` distances; the Chamfer terms recompute the distance to the neighbour it found
//! in `f64` from the `f32` coordinates (see [`chamfer()`]), so they agree with a float64 reference to
//! about 1e-7. One implementation serves everybody, so the trainer's validation CD, the evaluation's
//! tables and the weights tool's comparisons are the same function of the same points.
//!
//! The module uses nothing else of this crate (its tests draw points with
//! [`SplitMix64`](crate::topology::SplitMix64)). Seeded surface sampling, the other half of a
//! point-set metric, is [`crate::topology::sampling`] (`docs/sampling.md`).
#![forbid(unsafe_code)]

pub mod chamfer;
pub mod kdtree;

#[cfg(test)]
mod tests;

pub use chamfer::{chamfer, nn_sq_dist_f64, nn_sq_dists_f64, Chamfer};
pub use kdtree::KdTree;

/// Squared Euclidean distance in `f32`, summed x, y, z left to right (no fused multiply-add), the
/// distance the kd-tree search compares.
#[inline(always)]
pub fn sq_dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    let dz = a[2] - b[2];
    dx * dx + dy * dy + dz * dz
}

/// Squared Euclidean distance in `f64` from `f32` coordinates (each coordinate widened before the
/// difference), the distance the Chamfer terms report.
#[inline(always)]
pub fn sq_dist_f64(a: [f32; 3], b: [f32; 3]) -> f64 {
    let dx = a[0] as f64 - b[0] as f64;
    let dy = a[1] as f64 - b[1] as f64;
    let dz = a[2] as f64 - b[2] as f64;
    dx * dx + dy * dy + dz * dz
}

/// The axis-aligned bounding box `(lo, hi)` of `points`, per coordinate `f32::min` / `f32::max`
/// (NaN coordinates are skipped). An empty set gives `lo = +inf`, `hi = -inf`.
pub fn bounding_box<'a>(points: impl IntoIterator<Item = &'a [f32; 3]>) -> ([f32; 3], [f32; 3]) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// The axis (0, 1, 2) along which the box `lo..hi` is widest; ties go to the lower axis. The split
/// axis of the kd-trees here and of the evaluation's EMD price tree.
pub fn widest_axis(lo: [f32; 3], hi: [f32; 3]) -> usize {
    let ext = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
    if ext[0] >= ext[1] && ext[0] >= ext[2] {
        0
    } else if ext[1] >= ext[2] {
        1
    } else {
        2
    }
}
