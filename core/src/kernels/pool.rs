//! Pooling.

use super::{check_len, out_dim};

/// Max pooling over `k x k` windows (PyTorch `MaxPool2d(k, stride, pad)`, `ceil_mode=False`):
/// padding counts as `-inf`, output is `c x oh x ow` with `oh = (h + 2 pad - k) / stride + 1`.
///
/// Panics when `stride == 0`, `k == 0`, the window does not fit, or a slice is too short.
#[allow(clippy::too_many_arguments)]
pub fn max_pool2d(input: &[f32], c: usize, h: usize, w: usize, k: usize, stride: usize, pad: usize, out: &mut [f32]) {
    assert!(stride > 0 && k > 0, "tmnet-lite max_pool2d: k and stride must be > 0");
    assert!(h + 2 * pad >= k && w + 2 * pad >= k, "tmnet-lite max_pool2d: window larger than the padded input");
    let (oh, ow) = (out_dim(h, k, stride, pad), out_dim(w, k, stride, pad));
    check_len("input", input.len(), c * h * w);
    check_len("out", out.len(), c * oh * ow);
    // Separable: the max over window rows first (contiguous, vectorisable), then over columns.
    let mut rowmax = alloc::vec![0.0f32; w];
    for ch in 0..c {
        let plane = &input[ch * h * w..(ch + 1) * h * w];
        for oy in 0..oh {
            let y0 = (oy * stride) as isize - pad as isize;
            let ys = y0.max(0) as usize..((y0 + k as isize).min(h as isize)).max(0) as usize;
            rowmax.fill(f32::NEG_INFINITY);
            for y in ys {
                for (m, &v) in rowmax.iter_mut().zip(&plane[y * w..(y + 1) * w]) {
                    *m = if v > *m { v } else { *m };
                }
            }
            let orow = &mut out[(ch * oh + oy) * ow..(ch * oh + oy + 1) * ow];
            for (ox, o) in orow.iter_mut().enumerate() {
                let x0 = (ox * stride) as isize - pad as isize;
                let xs = x0.max(0) as usize..((x0 + k as isize).min(w as isize)).max(0) as usize;
                let mut m = f32::NEG_INFINITY;
                for &v in &rowmax[xs] {
                    m = if v > m { v } else { m };
                }
                *o = m;
            }
        }
    }
}

/// Mean of each `h x w` channel plane: `out[ch] = sum(plane) / (h * w)` (0 for an empty plane).
pub fn global_avg_pool(input: &[f32], c: usize, h: usize, w: usize, out: &mut [f32]) {
    let hw = h * w;
    check_len("input", input.len(), c * hw);
    check_len("out", out.len(), c);
    for (ch, o) in out[..c].iter_mut().enumerate() {
        let plane = &input[ch * hw..(ch + 1) * hw];
        // Eight independent partial sums (vectorisable, fixed order).
        let mut acc = [0.0f32; 8];
        let chunks = plane.chunks_exact(8);
        let rest = chunks.remainder();
        for ch8 in chunks {
            for (a, v) in acc.iter_mut().zip(ch8) {
                *a += *v;
            }
        }
        let mut sum = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
        for v in rest {
            sum += *v;
        }
        *o = if hw == 0 { 0.0 } else { sum / hw as f32 };
    }
}
