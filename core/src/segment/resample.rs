//! Between the photo and the cut grid: area-average downscaling (colours and strokes), and the
//! edge-aware way back up, a colour-guided filter (He, Sun & Tang, "Guided Image Filtering", PAMI
//! 2013) in its fast form (He & Sun, "Fast Guided Filter", 2015): the local linear model
//! `q = a . I + b` is fitted on the cut grid, its coefficients are interpolated bilinearly to
//! full resolution and applied to the full-resolution colours, so the mask follows the photo's
//! own edges while nothing of full size but the output is allocated.

use alloc::vec::Vec;

use super::gmm::invert_sym3;
use crate::error::{try_collect, try_vec, try_with_capacity, Result};
use crate::preprocess::ImageView;

/// What the resampling buffers are called in an out-of-memory error.
const WHAT: &str = "the segmentation's resampling";
/// What the guided filter's buffers are called in an out-of-memory error.
const FILTER: &str = "the segmentation's guided filter";

/// Footprint bounds: output cell `o` of `out` covers input `[b[o], b[o + 1])` of `n` (`out <= n`).
pub fn footprints(n: usize, out: usize) -> Result<Vec<usize>> {
    try_collect((0..out + 1).map(|o| ((o as u64 * n as u64) / out as u64) as usize), WHAT)
}

/// The output cell of every input index, from [`footprints`].
fn cell_of(bounds: &[usize]) -> Result<Vec<u32>> {
    let mut m = try_with_capacity(*bounds.last().unwrap_or(&0), WHAT)?;
    for o in 0..bounds.len().saturating_sub(1) {
        m.extend(core::iter::repeat_n(o as u32, bounds[o + 1] - bounds[o]));
    }
    Ok(m)
}

/// Area-average `img` (RGB of RGB8 or RGBA8; alpha ignored) onto a `cw x ch` grid, colours 0..255.
pub fn downsample(img: &ImageView<'_>, cw: usize, ch: usize) -> Result<Vec<[f32; 3]>> {
    let (w, h, c) = (img.width, img.height, img.format.channels());
    let (xs, ys) = (footprints(w, cw)?, footprints(h, ch)?);
    let xmap = cell_of(&xs)?;
    let mut out = try_vec(cw * ch, [0f32; 3], WHAT)?;
    let mut acc = try_vec(cw, [0u64; 3], WHAT)?;
    for oy in 0..ch {
        acc.iter_mut().for_each(|a| *a = [0; 3]);
        for y in ys[oy]..ys[oy + 1] {
            let row = &img.data[y * img.stride..y * img.stride + w * c];
            for (px, &ox) in row.chunks_exact(c).zip(&xmap) {
                let a = &mut acc[ox as usize];
                a[0] += px[0] as u64;
                a[1] += px[1] as u64;
                a[2] += px[2] as u64;
            }
        }
        let rows = (ys[oy + 1] - ys[oy]) as u64;
        for ox in 0..cw {
            let n = ((xs[ox + 1] - xs[ox]) as u64 * rows) as f64;
            let a = acc[ox];
            out[oy * cw + ox] = [(a[0] as f64 / n) as f32, (a[1] as f64 / n) as f32, (a[2] as f64 / n) as f32];
        }
    }
    Ok(out)
}

/// Strokes onto the grid: a cell takes the stroke most of its stroked pixels have (object on a
/// tie), or none. `hints` holds 0 (none), 1 (background), 2 (object) per full-resolution pixel.
pub fn downsample_hints(hints: &[u8], w: usize, h: usize, cw: usize, ch: usize) -> Result<Vec<u8>> {
    let (xs, ys) = (footprints(w, cw)?, footprints(h, ch)?);
    let xmap = cell_of(&xs)?;
    let mut out = try_vec(cw * ch, 0u8, WHAT)?;
    let mut acc = try_vec(cw, [0u64; 2], WHAT)?;
    for oy in 0..ch {
        acc.iter_mut().for_each(|a| *a = [0; 2]);
        for y in ys[oy]..ys[oy + 1] {
            for (&v, &ox) in hints[y * w..(y + 1) * w].iter().zip(&xmap) {
                match v {
                    1 => acc[ox as usize][0] += 1,
                    2 => acc[ox as usize][1] += 1,
                    _ => {}
                }
            }
        }
        for ox in 0..cw {
            let [bg, fg] = acc[ox];
            out[oy * cw + ox] = if fg > 0 && fg >= bg {
                2
            } else if bg > 0 {
                1
            } else {
                0
            };
        }
    }
    Ok(out)
}

/// Mean over the `(2r + 1)^2` window, clipped at the borders (divides by the pixels inside).
pub fn box_mean(src: &[f32], w: usize, h: usize, r: usize) -> Result<Vec<f32>> {
    let mut tmp = try_vec(w * h, 0f32, FILTER)?;
    let mut pre = try_vec(w.max(h) + 1, 0f64, FILTER)?;
    for y in 0..h {
        let row = &src[y * w..(y + 1) * w];
        for x in 0..w {
            pre[x + 1] = pre[x] + row[x] as f64;
        }
        for x in 0..w {
            let (lo, hi) = (x.saturating_sub(r), (x + r + 1).min(w));
            tmp[y * w + x] = ((pre[hi] - pre[lo]) / (hi - lo) as f64) as f32;
        }
    }
    let mut out = try_vec(w * h, 0f32, FILTER)?;
    for x in 0..w {
        for y in 0..h {
            pre[y + 1] = pre[y] + tmp[y * w + x] as f64;
        }
        for y in 0..h {
            let (lo, hi) = (y.saturating_sub(r), (y + r + 1).min(h));
            out[y * w + x] = ((pre[hi] - pre[lo]) / (hi - lo) as f64) as f32;
        }
    }
    Ok(out)
}

/// Guided-filter coefficients `(a_r, a_g, a_b, b)` (already window-averaged) of input `p` with
/// guide `guide` (colours 0..255, scaled to 0..1), window radius `r`, regularisation `eps`.
/// `r == 0` gives `a = 0, b = p`: plain interpolation of `p`.
pub fn guided_coefficients(guide: &[[f32; 3]], p: &[f32], w: usize, h: usize, r: usize, eps: f32) -> Result<Vec<[f32; 4]>> {
    if r == 0 {
        return try_collect(p.iter().map(|&v| [0.0, 0.0, 0.0, v]), FILTER);
    }
    let s = 1.0 / 255.0;
    let ch = |f: &dyn Fn(usize) -> f32| -> Result<Vec<f32>> { box_mean(&try_collect((0..w * h).map(f), FILTER)?, w, h, r) };
    let g = |i: usize, c: usize| guide[i][c] * s;
    let mi = [ch(&|i| g(i, 0))?, ch(&|i| g(i, 1))?, ch(&|i| g(i, 2))?];
    let mp = ch(&|i| p[i])?;
    let mut ii: Vec<Vec<f32>> = Vec::with_capacity(6);
    for (a, b) in [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)] {
        ii.push(ch(&|i| g(i, a) * g(i, b))?);
    }
    let ip = [ch(&|i| g(i, 0) * p[i])?, ch(&|i| g(i, 1) * p[i])?, ch(&|i| g(i, 2) * p[i])?];
    let eps = eps as f64;
    let mut coef = [try_vec(w * h, 0f32, FILTER)?, try_vec(w * h, 0f32, FILTER)?, try_vec(w * h, 0f32, FILTER)?, try_vec(w * h, 0f32, FILTER)?];
    for i in 0..w * h {
        let m = [mi[0][i] as f64, mi[1][i] as f64, mi[2][i] as f64];
        let mpi = mp[i] as f64;
        let sigma = [
            ii[0][i] as f64 - m[0] * m[0] + eps,
            ii[1][i] as f64 - m[0] * m[1],
            ii[2][i] as f64 - m[0] * m[2],
            ii[3][i] as f64 - m[1] * m[1] + eps,
            ii[4][i] as f64 - m[1] * m[2],
            ii[5][i] as f64 - m[2] * m[2] + eps,
        ];
        let cov = [ip[0][i] as f64 - m[0] * mpi, ip[1][i] as f64 - m[1] * mpi, ip[2][i] as f64 - m[2] * mpi];
        let (v, det) = invert_sym3(sigma);
        let a = if det > 0.0 && det.is_finite() {
            [
                v[0] * cov[0] + v[1] * cov[1] + v[2] * cov[2],
                v[1] * cov[0] + v[3] * cov[1] + v[4] * cov[2],
                v[2] * cov[0] + v[4] * cov[1] + v[5] * cov[2],
            ]
        } else {
            [0.0; 3]
        };
        let b = mpi - a[0] * m[0] - a[1] * m[1] - a[2] * m[2];
        coef[0][i] = (a[0] * s as f64) as f32;
        coef[1][i] = (a[1] * s as f64) as f32;
        coef[2][i] = (a[2] * s as f64) as f32;
        coef[3][i] = b as f32;
    }
    drop((mi, mp, ii, ip));
    let avg = [box_mean(&coef[0], w, h, r)?, box_mean(&coef[1], w, h, r)?, box_mean(&coef[2], w, h, r)?, box_mean(&coef[3], w, h, r)?];
    drop(coef);
    try_collect((0..w * h).map(|i| [avg[0][i], avg[1][i], avg[2][i], avg[3][i]]), FILTER)
}

/// Bilinear taps: for each output index, (low cell, high cell, weight of the high cell).
fn taps(n_out: usize, n_in: usize) -> Result<Vec<(u32, u32, f32)>> {
    let scale = n_in as f64 / n_out as f64;
    try_collect(
        (0..n_out).map(|o| {
            let u = ((o as f64 + 0.5) * scale - 0.5).clamp(0.0, (n_in - 1) as f64);
            let lo = libm::floor(u) as usize;
            let hi = (lo + 1).min(n_in - 1);
            (lo as u32, hi as u32, (u - lo as f64) as f32)
        }),
        WHAT,
    )
}

/// Apply grid coefficients (`cw x ch`, from [`guided_coefficients`]) to the full-resolution image:
/// `out[i] = round(255 * clamp(a . I + b, 0, 1))` with `a, b` interpolated bilinearly.
pub fn apply(coef: &[[f32; 4]], cw: usize, ch: usize, img: &ImageView<'_>, out: &mut [u8]) -> Result<()> {
    let (w, h, c) = (img.width, img.height, img.format.channels());
    let (tx, ty) = (taps(w, cw)?, taps(h, ch)?);
    // Coefficients interpolated along x for the two grid rows the current output row lies between.
    let mut rows: [(usize, Vec<[f32; 4]>); 2] = [(usize::MAX, try_vec(w, [0.0; 4], WHAT)?), (usize::MAX, try_vec(w, [0.0; 4], WHAT)?)];
    let lerp = |a: [f32; 4], b: [f32; 4], t: f32| [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t, a[3] + (b[3] - a[3]) * t];
    for (y, &(y0, y1, fy)) in ty.iter().enumerate() {
        for (slot, gy) in [(0usize, y0 as usize), (1, y1 as usize)] {
            if rows[slot].0 != gy {
                // Reuse the other slot when it already holds this grid row.
                if rows[1 - slot].0 == gy {
                    // A copy into this slot's own buffer (both hold `w` values): no allocation.
                    let [r0, r1] = &mut rows;
                    let (dst, src) = if slot == 0 { (r0, &*r1) } else { (r1, &*r0) };
                    dst.1.copy_from_slice(&src.1);
                    dst.0 = gy;
                } else {
                    let grid = &coef[gy * cw..(gy + 1) * cw];
                    for (v, &(x0, x1, fx)) in rows[slot].1.iter_mut().zip(&tx) {
                        *v = lerp(grid[x0 as usize], grid[x1 as usize], fx);
                    }
                    rows[slot].0 = gy;
                }
            }
        }
        let px = &img.data[y * img.stride..y * img.stride + w * c];
        let dst = &mut out[y * w..(y + 1) * w];
        for x in 0..w {
            let k = lerp(rows[0].1[x], rows[1].1[x], fy);
            let p = &px[x * c..x * c + 3];
            let q = k[0] * p[0] as f32 + k[1] * p[1] as f32 + k[2] * p[2] as f32 + k[3];
            dst[x] = libm::roundf(q.clamp(0.0, 1.0) * 255.0) as u8;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn footprints_cover_everything_once() {
        for (n, out) in [(10, 3), (7, 7), (1000, 333), (5, 1)] {
            let b = footprints(n, out).unwrap();
            assert_eq!((b[0], b[out]), (0, n));
            assert!(b.windows(2).all(|p| p[1] > p[0]));
            assert_eq!(cell_of(&b).unwrap().len(), n);
        }
    }

    #[test]
    fn box_mean_of_a_constant_is_the_constant() {
        let v = vec![0.25f32; 6 * 4];
        assert!(box_mean(&v, 6, 4, 2).unwrap().iter().all(|&x| (x - 0.25).abs() < 1e-7));
        // And of an impulse: spread evenly over the clipped window.
        let mut v = vec![0f32; 5 * 5];
        v[12] = 9.0;
        let m = box_mean(&v, 5, 5, 1).unwrap();
        assert!((m[12] - 1.0).abs() < 1e-6 && (m[0]).abs() < 1e-7 && (m[6] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn downsample_averages_areas() {
        // 4x2 RGB, halved: each output pixel is the mean of a 2x2 block.
        let data: Vec<u8> = (0..8u8).flat_map(|i| [i * 10, 0, 255]).collect();
        let img = ImageView::rgb(&data, 4, 2);
        let d = downsample(&img, 2, 1).unwrap();
        assert_eq!(d, vec![[(0.0 + 10.0 + 40.0 + 50.0) / 4.0, 0.0, 255.0], [(20.0 + 30.0 + 60.0 + 70.0) / 4.0, 0.0, 255.0]]);
    }

    #[test]
    fn guided_filter_keeps_a_mask_that_follows_the_guide() {
        // The guide has an edge at x = 8; the mask agrees. The filter keeps it sharp.
        let (w, h) = (16, 8);
        let guide: Vec<[f32; 3]> = (0..w * h).map(|i| if i % w < 8 { [30.0, 40.0, 50.0] } else { [220.0, 200.0, 180.0] }).collect();
        let p: Vec<f32> = (0..w * h).map(|i| if i % w < 8 { 1.0 } else { 0.0 }).collect();
        let coef = guided_coefficients(&guide, &p, w, h, 3, 1e-4).unwrap();
        let bytes: Vec<u8> = guide.iter().flat_map(|g| [g[0] as u8, g[1] as u8, g[2] as u8]).collect();
        let img = ImageView::rgb(&bytes, w, h);
        let mut out = vec![0u8; w * h];
        apply(&coef, w, h, &img, &mut out).unwrap();
        for i in 0..w * h {
            assert_eq!(out[i] >= 128, p[i] > 0.5, "pixel {i}: {}", out[i]);
        }
    }
}
