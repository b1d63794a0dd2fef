//! docs/sampling.md transcribed literally (no SIMD, no reordering), as a cross-check of the Python
//! reference (`tests/gen/reference_pipeline.py`) and a readable oracle for the engine's sampler.

use crate::rng::SplitMix64;

/// Area-weighted sampling of `n` points on the live faces (`k = 0`, the authors' scheme).
/// Returns (points, face ids sorted ascending) or an error when the total area is 0 / not finite.
pub fn sample_points(
    v: &[[f32; 3]],
    f: &[[u32; 3]],
    live: &[bool],
    n: usize,
    seed: u64,
    stage: u64,
) -> Result<(Vec<[f32; 3]>, Vec<u32>), String> {
    assert_eq!(f.len(), live.len());
    let mut rng = SplitMix64::for_stage(seed, stage);
    let ids: Vec<u32> = (0..f.len() as u32).filter(|&i| live[i as usize]).collect();
    if ids.is_empty() {
        return Err("no live faces".into());
    }
    // 1-2: w_f = |(b-a) x (c-a)| in f64 from f32 coordinates; running sum in face order
    let mut cum = Vec::with_capacity(ids.len());
    let mut acc = 0.0f64;
    for &i in &ids {
        let [ia, ib, ic] = f[i as usize];
        let a = v[ia as usize].map(f64::from);
        let b = v[ib as usize].map(f64::from);
        let c = v[ic as usize].map(f64::from);
        let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let ac = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let cx = ab[1] * ac[2] - ab[2] * ac[1];
        let cy = ab[2] * ac[0] - ab[0] * ac[2];
        let cz = ab[0] * ac[1] - ab[1] * ac[0];
        acc += ((cx * cx + cy * cy) + cz * cz).sqrt();
        cum.push(acc);
    }
    let total = acc;
    if total == 0.0 || !total.is_finite() {
        return Err(format!("total area {total}"));
    }
    // 3: picks -> first face with cum >= pick (searchsorted left), clipped
    let mut fid: Vec<u32> = (0..n)
        .map(|_| {
            let pick = rng.next_f64() * total;
            let k = cum.partition_point(|&c| c < pick).min(ids.len() - 1);
            ids[k]
        })
        .collect();
    // 4: sort
    fid.sort_unstable();
    // 5: all r1, then all r2
    let r1: Vec<f64> = (0..n).map(|_| rng.next_f64()).collect();
    let r2: Vec<f64> = (0..n).map(|_| rng.next_f64()).collect();
    // 6: fold and interpolate in f32
    let pts = (0..n)
        .map(|i| {
            let (mut s, mut t) = (r1[i], r2[i]);
            if s + t > 1.0 {
                s = 1.0 - s;
                t = 1.0 - t;
            }
            let (s, t) = (s as f32, t as f32);
            let [ia, ib, ic] = f[fid[i] as usize];
            let (a, b, c) = (v[ia as usize], v[ib as usize], v[ic as usize]);
            [0, 1, 2].map(|k| a[k] + s * (b[k] - a[k]) + t * (c[k] - a[k]))
        })
        .collect();
    Ok((pts, fid))
}
