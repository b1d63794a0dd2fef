//! Seeded area-weighted surface sampling, exactly as `docs/sampling.md` (normative) specifies.
#![forbid(unsafe_code)]

use alloc::vec::Vec;

use super::rng::SplitMix64;
use crate::error::{bail, try_collect, try_with_capacity, Result};
use crate::mesh::check_alive;

/// Most samples one call may draw (`n + min_per_face * live_faces`).
pub const MAX_SAMPLES: usize = 10_000_000;

/// Points on the surface and the face each lies on.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Samples {
    /// Sample positions.
    pub points: Vec<[f32; 3]>,
    /// For each sample, the index into the `faces` array it was drawn from (ascending).
    pub face: Vec<u32>,
}

impl Samples {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// Twice the area, `|(b - a) x (c - a)|`, in f64 from the f32 coordinates (numpy `np.cross` term order,
/// squares summed x, y, z left to right).
#[inline]
pub fn face_weight(a: [f32; 3], b: [f32; 3], c: [f32; 3]) -> f64 {
    let u = [
        b[0] as f64 - a[0] as f64,
        b[1] as f64 - a[1] as f64,
        b[2] as f64 - a[2] as f64,
    ];
    let v = [
        c[0] as f64 - a[0] as f64,
        c[1] as f64 - a[1] as f64,
        c[2] as f64 - a[2] as f64,
    ];
    let x = u[1] * v[2] - u[2] * v[1];
    let y = u[2] * v[0] - u[0] * v[2];
    let z = u[0] * v[1] - u[1] * v[0];
    libm::sqrt(x * x + y * y + z * z)
}

/// Step 3 of `docs/sampling.md`: the first index whose running weight `cum[i]` reaches `pick` (numpy
/// `searchsorted(side='left')`), clipped to the last index (0 for an empty table). `cum` must be
/// non-decreasing. The data builder's and the trainer's own samplers pick their faces with it too.
#[inline]
pub fn pick_index(cum: &[f64], pick: f64) -> usize {
    cum.partition_point(|&c| c < pick)
        .min(cum.len().saturating_sub(1))
}

/// Draw `n` area-weighted samples (plus `min_per_face` per live face) on the live faces.
///
/// Exactly `docs/sampling.md`:
/// 1. `w_f` = [`face_weight`] of every live face (`alive[f]`), in f64;
/// 2. `cum` = running f64 sum in face order, `total = cum.last()`; `total` zero or non-finite (or no
///    live face) is an [`ErrorKind::DegenerateMesh`](crate::ErrorKind::DegenerateMesh) error;
/// 3. coverage mode: the id list starts with `min_per_face` copies of every live face id, in face
///    order; then `n` draws `pick = next_f64() * total`, each mapped to the first live face with
///    `cum >= pick` (numpy `searchsorted(side='left')`), clipped to the last live face ([`pick_index`]);
/// 4. all `M = n + min_per_face * live` ids are sorted ascending;
/// 5. `M` values `r1 = next_f64()`, then `M` values `r2 = next_f64()`;
/// 6. sample `i`: if `r1 + r2 > 1` (f64) then `r1 = 1 - r1`, `r2 = 1 - r2`; then in f32, with `r1`, `r2`
///    rounded to f32, per coordinate `p = a + r1 * (b - a) + r2 * (c - a)` evaluated left to right
///    (`(a + r1*(b-a)) + r2*(c-a)`, no fused multiply-add).
///
/// The stream draws exactly `n + 2 M` values (none before an error is returned).
///
/// Errors: `alive.len() != faces.len()` or `M > MAX_SAMPLES`:
/// [`ErrorKind::InvalidOptions`](crate::ErrorKind::InvalidOptions); a live face with an index out of
/// range: [`ErrorKind::DegenerateMesh`](crate::ErrorKind::DegenerateMesh).
pub fn sample_surface(
    positions: &[[f32; 3]],
    faces: &[[u32; 3]],
    alive: &[bool],
    n: usize,
    min_per_face: usize,
    rng: &mut SplitMix64,
) -> Result<Samples> {
    check_alive(faces, alive)?;
    if n > MAX_SAMPLES {
        bail!(InvalidOptions, "{n} samples requested (at most {MAX_SAMPLES})");
    }
    if faces.len() > u32::MAX as usize {
        bail!(DegenerateMesh, "too many faces ({})", faces.len());
    }
    let nv = positions.len();
    const WHAT: &str = "the surface samples";
    let n_live = alive.iter().filter(|&&a| a).count();
    let mut live: Vec<u32> = try_with_capacity(n_live, WHAT)?;
    let mut cum: Vec<f64> = try_with_capacity(n_live, WHAT)?;
    let mut acc = 0.0f64;
    for (i, (f, &a)) in faces.iter().zip(alive).enumerate() {
        if !a {
            continue;
        }
        if f.iter().any(|&v| v as usize >= nv) {
            bail!(
                DegenerateMesh,
                "face {i} {:?} has an index out of range (vertex count {nv})",
                f
            );
        }
        acc += face_weight(
            positions[f[0] as usize],
            positions[f[1] as usize],
            positions[f[2] as usize],
        );
        cum.push(acc);
        live.push(i as u32);
    }
    let total = acc;
    if live.is_empty() {
        bail!(DegenerateMesh, "no live faces to sample");
    }
    if !(total.is_finite() && total > 0.0) {
        bail!(
            DegenerateMesh,
            "total face area is {total} (zero or non-finite vertices)"
        );
    }
    let m = match min_per_face.checked_mul(live.len()).and_then(|c| c.checked_add(n)) {
        Some(m) if m <= MAX_SAMPLES => m,
        _ => bail!(
            InvalidOptions,
            "{n} samples + {min_per_face} per face x {} live faces exceeds {MAX_SAMPLES}",
            live.len()
        ),
    };

    let mut ids: Vec<u32> = try_with_capacity(m, WHAT)?;
    for &f in &live {
        for _ in 0..min_per_face {
            ids.push(f);
        }
    }
    for _ in 0..n {
        let pick = rng.next_f64() * total;
        // total is finite and every weight is >= 0, so cum is non-decreasing: binary search is valid.
        ids.push(live[pick_index(&cum, pick)]);
    }
    ids.sort_unstable();

    // All r1 first, then the r2 stream is consumed sample by sample.
    let r1: Vec<f64> = try_collect((0..m).map(|_| rng.next_f64()), WHAT)?;
    let mut points = try_with_capacity(m, WHAT)?;
    for i in 0..m {
        let (mut s, mut t) = (r1[i], rng.next_f64());
        if s + t > 1.0 {
            s = 1.0 - s;
            t = 1.0 - t;
        }
        let (s, t) = (s as f32, t as f32);
        let f = faces[ids[i] as usize];
        let (a, b, c) = (
            positions[f[0] as usize],
            positions[f[1] as usize],
            positions[f[2] as usize],
        );
        let mut p = [0.0f32; 3];
        for k in 0..3 {
            p[k] = a[k] + s * (b[k] - a[k]) + t * (c[k] - a[k]);
        }
        points.push(p);
    }
    Ok(Samples { points, face: ids })
}
