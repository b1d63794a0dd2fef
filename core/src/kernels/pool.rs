//! Pooling.

use super::par;
use super::{check_len, out_dim, Ctx};
use crate::simd::{self, Isa, Simd, SimdOp};

/// Max pooling over `k x k` windows (PyTorch `MaxPool2d(k, stride, pad)`, `ceil_mode=False`):
/// padding counts as `-inf`, output is `c x oh x ow` with `oh = (h + 2 pad - k) / stride + 1`.
///
/// Panics when `stride == 0`, `k == 0`, the window does not fit, or a slice is too short.
#[allow(clippy::too_many_arguments)]
#[cfg_attr(not(feature = "internals"), allow(dead_code))]
pub fn max_pool2d(input: &[f32], c: usize, h: usize, w: usize, k: usize, stride: usize, pad: usize, out: &mut [f32]) {
    max_pool2d_isa(simd::detect(), 1, input, c, h, w, k, stride, pad, out);
}

/// [`max_pool2d`] on `ctx`'s ISA and threads (channels split over the threads; the same result
/// for any thread count).
#[allow(clippy::too_many_arguments)]
pub fn max_pool2d_ctx(ctx: &Ctx, input: &[f32], c: usize, h: usize, w: usize, k: usize, stride: usize, pad: usize, out: &mut [f32]) {
    max_pool2d_isa(ctx.isa, ctx.thread_count(), input, c, h, w, k, stride, pad, out);
}

/// [`max_pool2d`] on a given ISA and number of threads (tests run every ISA).
#[allow(clippy::too_many_arguments)]
pub(crate) fn max_pool2d_isa(
    isa: Isa,
    threads: usize,
    input: &[f32],
    c: usize,
    h: usize,
    w: usize,
    k: usize,
    stride: usize,
    pad: usize,
    out: &mut [f32],
) {
    assert!(stride > 0 && k > 0, "tmnet-lite max_pool2d: k and stride must be > 0");
    assert!(h + 2 * pad >= k && w + 2 * pad >= k, "tmnet-lite max_pool2d: window larger than the padded input");
    let (oh, ow) = (out_dim(h, k, stride, pad), out_dim(w, k, stride, pad));
    check_len("input", input.len(), c * h * w);
    check_len("out", out.len(), c * oh * ow);
    let isa = super::effective(isa);
    // Below about 64k outputs per part the hand-off costs more than it saves.
    let parts = threads.min(c).min((c * oh * ow).div_ceil(1 << 16)).max(1);
    if parts == 1 {
        simd::dispatch(isa, MaxPool { input, c, h, w, k, stride, pad, oh, ow, out });
        return;
    }
    par::run_split_mut(out, c, oh * ow, parts, |(c0, c1), out| {
        let input = &input[c0 * h * w..c1 * h * w];
        simd::dispatch(isa, MaxPool { input, c: c1 - c0, h, w, k, stride, pad, oh, ow, out });
    });
}

struct MaxPool<'a> {
    input: &'a [f32],
    c: usize,
    h: usize,
    w: usize,
    k: usize,
    stride: usize,
    pad: usize,
    oh: usize,
    ow: usize,
    out: &'a mut [f32],
}

impl SimdOp for MaxPool<'_> {
    type Output = ();

    #[inline(always)]
    fn eval<S: Simd>(self, s: S) {
        let MaxPool { input, c, h, w, k, stride, pad, oh, ow, out } = self;
        let l = S::LANES;
        let ninf = s.splat(f32::NEG_INFINITY);
        // Separable: the max over the window's rows (contiguous), written into a row padded
        // with -inf; then the max over `k` shifted loads of that row; then every `stride`-th.
        let wp = w + 2 * pad;
        let nwin = wp + 1 - k; // window starts on the padded row
        let mut padded = alloc::vec![f32::NEG_INFINITY; wp + 2 * l];
        let mut hmax = alloc::vec![f32::NEG_INFINITY; nwin.div_ceil(2 * l) * 2 * l + 2 * l];
        for ch in 0..c {
            let plane = &input[ch * h * w..(ch + 1) * h * w];
            for oy in 0..oh {
                let y0 = (oy * stride) as isize - pad as isize;
                let ys = y0.max(0) as usize..((y0 + k as isize).min(h as isize)).max(0) as usize;
                let row = &mut padded[pad..pad + w];
                let mut x = 0;
                while x < w {
                    let n = (w - x).min(l);
                    let mut m = ninf;
                    for y in ys.clone() {
                        // Safety: x + n <= w, inside row y of the plane.
                        m = s.max(unsafe { s.load_partial(plane.as_ptr().add(y * w + x), n) }, m);
                    }
                    // Safety: x + n <= w = row.len().
                    unsafe { s.store_partial(row.as_mut_ptr().add(x), n, m) };
                    x += n;
                }
                let mut x = 0;
                while x < nwin {
                    let mut m = ninf;
                    for kx in 0..k {
                        // Safety: x + kx + LANES <= nwin - 1 + k + LANES = wp + LANES <= padded.len().
                        m = s.max(unsafe { s.load(padded.as_ptr().add(x + kx)) }, m);
                    }
                    // Safety: x + LANES <= hmax.len() (rounded up with slack).
                    unsafe { s.store(hmax.as_mut_ptr().add(x), m) };
                    x += l;
                }
                let orow = &mut out[(ch * oh + oy) * ow..(ch * oh + oy + 1) * ow];
                match stride {
                    1 => orow.copy_from_slice(&hmax[..ow]),
                    2 => {
                        let mut o = 0;
                        while o < ow {
                            let n = (ow - o).min(l);
                            // Safety: 2 o + 2 LANES <= 2 ow + 2 LANES <= hmax.len().
                            unsafe {
                                let a = s.load(hmax.as_ptr().add(2 * o));
                                let b = s.load(hmax.as_ptr().add(2 * o + l));
                                let (ev, _) = s.deinterleave(a, b);
                                s.store_partial(orow.as_mut_ptr().add(o), n, ev);
                            }
                            o += n;
                        }
                    }
                    _ => {
                        for (o, v) in orow.iter_mut().enumerate() {
                            *v = hmax[o * stride];
                        }
                    }
                }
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
