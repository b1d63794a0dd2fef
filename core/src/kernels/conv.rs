//! 2-D convolution (NCHW, batch 1) on top of the blocked GEMM.
//!
//! * 1x1, stride 1, no padding: `out = W * X` with X the `c_in x (h*w)` input as is.
//! * Everything else: the zero-padded input is copied once into `stride x stride` phase planes
//!   (`P[ci][py][px][y][x] = Xpad[ci][y*s + py][x*s + px]`, each `hq x wq`). On the phase grid
//!   (`wq` columns per output row) the im2col row of tap `(ci, ky, kx)` is the contiguous run of
//!   plane `(ci, ky % s, kx % s)` starting at `(ky / s) * wq + kx / s`, so GEMM packs B with
//!   plain vector copies from a table of row offsets. Columns `ow..wq` of each output row are
//!   computed and dropped when the result is compacted into `out` (with the residual and ReLU);
//!   when `wq == ow` (e.g. 1x1 stride 2) the GEMM writes `out` directly.

use super::gemm::{gemm_raw, with_kernel, ASrc, BSrc, GemmArgs, PackedMatrix};
use super::winograd::{self, WinogradWeights};
use super::{check_len, Act, ConvShape, Ctx, Scratch};
use crate::simd::{math, Isa, Simd, SimdOp};

/// Convolution of `input` (`c_in x h x w`) with `weight` (`c_out x (c_in*kh*kw)`, PyTorch OIHW
/// flattened) plus `bias` (`c_out`, or empty for none), then `+ residual` (`c_out x oh x ow`)
/// and ReLU when asked. `out` is `c_out x oh x ow`.
///
/// Panics when a slice is shorter than the shape needs, `stride == 0`, or the kernel is larger
/// than the padded input. For weights used more than once, [`ConvWeights`] +
/// [`conv2d_prepared`] is faster (packed weights; Winograd for 3x3 stride 1).
#[allow(clippy::too_many_arguments)]
pub fn conv2d(
    ctx: &Ctx,
    s: &mut Scratch,
    input: &[f32],
    shape: ConvShape,
    weight: &[f32],
    bias: &[f32],
    residual: Option<&[f32]>,
    relu: bool,
    out: &mut [f32],
) {
    check_conv(shape, input, bias, residual, out);
    check_len("weight", weight.len(), shape.c_out * shape.c_in * shape.kh * shape.kw);
    let k = shape.c_in * shape.kh * shape.kw;
    let a = ASrc::Direct { ptr: weight.as_ptr(), lda: k };
    // Safety: `weight` holds c_out x k floats (checked above), rows k apart.
    unsafe { conv_gemm(ctx, ctx.isa, s, input, shape, a, bias, residual, relu, out) }
}

/// Convolution weights prepared once (packed for the micro-kernel, or Winograd-transformed for
/// 3x3 stride-1 pad-1 kernels) for repeated [`conv2d_prepared`] calls.
#[derive(Clone, Debug)]
pub struct ConvWeights {
    c_in: usize,
    c_out: usize,
    kh: usize,
    kw: usize,
    stride: usize,
    pad: usize,
    kind: WeightsKind,
}

#[derive(Clone, Debug)]
enum WeightsKind {
    Winograd(WinogradWeights),
    Gemm(PackedMatrix),
}

impl ConvWeights {
    /// Prepares `weight` (`c_out x c_in x kh x kw`, OIHW) for the kernels of `isa`; `shape.h`
    /// and `shape.w` are not used (any input size may follow). Panics when `weight` is too short.
    pub fn new(isa: Isa, shape: ConvShape, weight: &[f32]) -> Self {
        let ConvShape { c_in, c_out, kh, kw, stride, pad, .. } = shape;
        let k = c_in * kh * kw;
        check_len("weight", weight.len(), c_out * k);
        let isa = super::effective(isa);
        let kind = if kh == 3 && kw == 3 && stride == 1 && pad == 1 {
            WeightsKind::Winograd(WinogradWeights::new(isa, c_out, c_in, weight))
        } else {
            WeightsKind::Gemm(PackedMatrix::new(isa, c_out, k, weight, k))
        };
        ConvWeights { c_in, c_out, kh, kw, stride, pad, kind }
    }

    /// `"winograd-f2x2-3x3"` or `"gemm"`.
    pub fn algorithm(&self) -> &'static str {
        match self.kind {
            WeightsKind::Winograd(_) => "winograd-f2x2-3x3",
            WeightsKind::Gemm(_) => "gemm",
        }
    }

    /// The ISA the weights were prepared for (the one [`conv2d_prepared`] runs).
    pub fn isa(&self) -> Isa {
        match &self.kind {
            WeightsKind::Winograd(w) => w.isa,
            WeightsKind::Gemm(p) => p.isa(),
        }
    }

    /// Whether `shape` has these weights' channels, kernel size, stride and padding.
    pub fn fits(&self, shape: &ConvShape) -> bool {
        (shape.c_in, shape.c_out, shape.kh, shape.kw, shape.stride, shape.pad)
            == (self.c_in, self.c_out, self.kh, self.kw, self.stride, self.pad)
    }
}

/// [`conv2d`] with prepared weights. Runs on the ISA the weights were prepared for.
///
/// Panics when `shape` does not match the weights ([`ConvWeights::fits`]) or a slice is too
/// short.
#[allow(clippy::too_many_arguments)]
pub fn conv2d_prepared(
    ctx: &Ctx,
    s: &mut Scratch,
    input: &[f32],
    shape: ConvShape,
    weights: &ConvWeights,
    bias: &[f32],
    residual: Option<&[f32]>,
    relu: bool,
    out: &mut [f32],
) {
    assert!(weights.fits(&shape), "tmnet-lite conv2d_prepared: shape {shape:?} does not match the prepared weights");
    check_conv(shape, input, bias, residual, out);
    if shape.out_h() == 0 || shape.out_w() == 0 || shape.c_out == 0 {
        return;
    }
    match &weights.kind {
        WeightsKind::Winograd(ww) => winograd::conv3x3(ctx, s, input, shape, ww, bias, residual, relu, out),
        // Safety: the packed matrix holds c_out x (c_in kh kw) for its own ISA's kernel.
        WeightsKind::Gemm(p) => unsafe { conv_gemm(ctx, p.isa(), s, input, shape, p.src(), bias, residual, relu, out) },
    }
}

/// Checks everything but the weights.
fn check_conv(shape: ConvShape, input: &[f32], bias: &[f32], residual: Option<&[f32]>, out: &[f32]) {
    let ConvShape { c_in, h, w, c_out, kh, kw, stride, pad } = shape;
    assert!(stride > 0, "tmnet-lite conv2d: stride must be > 0 ({shape:?})");
    assert!(kh > 0 && kw > 0, "tmnet-lite conv2d: empty kernel ({shape:?})");
    assert!(
        h + 2 * pad >= kh && w + 2 * pad >= kw,
        "tmnet-lite conv2d: kernel larger than the padded input ({shape:?})"
    );
    let n_out = c_out * shape.out_h() * shape.out_w();
    check_len("input", input.len(), c_in * h * w);
    if !bias.is_empty() {
        check_len("bias", bias.len(), c_out);
    }
    if let Some(r) = residual {
        check_len("residual", r.len(), n_out);
    }
    check_len("out", out.len(), n_out);
}

/// Convolution as a GEMM with `a` as the `c_out x (c_in kh kw)` weight matrix.
///
/// # Safety
/// `a` must hold the whole weight matrix in its layout, packed (if so) for `isa`'s kernel; the
/// other arguments must have passed [`check_conv`].
#[allow(clippy::too_many_arguments)]
unsafe fn conv_gemm(
    ctx: &Ctx,
    isa: Isa,
    s: &mut Scratch,
    input: &[f32],
    shape: ConvShape,
    a: ASrc,
    bias: &[f32],
    residual: Option<&[f32]>,
    relu: bool,
    out: &mut [f32],
) {
    let ConvShape { c_in, h, w, c_out, kh, kw, stride, pad } = shape;
    let (oh, ow) = (shape.out_h(), shape.out_w());
    let k = c_in * kh * kw;
    if c_out == 0 || oh == 0 || ow == 0 {
        return;
    }
    let act = if relu { Act::Relu } else { Act::None };
    let bias_ptr = if bias.is_empty() { core::ptr::null() } else { bias.as_ptr() };
    let threads = ctx.thread_count();

    if kh == 1 && kw == 1 && stride == 1 && pad == 0 {
        let g = GemmArgs {
            m: c_out,
            n: h * w,
            k: c_in,
            a,
            b: BSrc::Dense { ptr: input.as_ptr(), ldb: h * w },
            c: out.as_mut_ptr(),
            ldc: oh * ow,
            bias: bias_ptr,
            res: residual.map_or(core::ptr::null(), |r| r.as_ptr()),
            act,
        };
        // Safety: lengths checked above (input c_in x hw, weight c_out x c_in, out/residual
        // c_out x hw); `out` is borrowed mutably.
        unsafe { gemm_raw(isa, threads, &mut s.pack, &g) };
        return;
    }

    // Phase grid.
    let st = stride;
    let (hp, wp) = (h + 2 * pad, w + 2 * pad);
    let (hq, wq) = (hp.div_ceil(st), wp.div_ceil(st));
    let (py_n, px_n) = (st.min(kh), st.min(kw));
    let plane = hq * wq;
    let n_grid = oh * wq;

    let offsets = &mut s.offsets;
    offsets.clear();
    offsets.reserve(k);
    let mut max_off = 0;
    for ci in 0..c_in {
        for ky in 0..kh {
            for kx in 0..kw {
                let pl = (ci * py_n + ky % st) * px_n + kx % st;
                let off = pl * plane + (ky / st) * wq + kx / st;
                max_off = max_off.max(off);
                offsets.push(off);
            }
        }
    }
    // Columns past `ow` of the last output row read a little past their plane; keep those reads
    // inside the buffer (they feed only dropped columns).
    let buf_len = (c_in * py_n * px_n * plane).max(max_off + n_grid);
    let phases = s.conv_in.get(buf_len);
    fill_phases(input, shape, (py_n, px_n), (hq, wq), phases);
    let direct = wq == ow;
    let tmp_ptr = if direct { out.as_mut_ptr() } else { s.conv_out.get(c_out * n_grid).as_mut_ptr() };
    let g = GemmArgs {
        m: c_out,
        n: n_grid,
        k,
        a,
        b: BSrc::Rows { base: phases.as_ptr(), offs: s.offsets.as_ptr() },
        c: tmp_ptr,
        ldc: n_grid,
        bias: bias_ptr,
        res: if direct { residual.map_or(core::ptr::null(), |r| r.as_ptr()) } else { core::ptr::null() },
        act: if direct { act } else { Act::None },
    };
    // Safety: every B row offset plus `n_grid` is <= `buf_len` (by construction of `buf_len`),
    // `k` offsets were pushed; the weight holds c_out x k; the output (or the staging buffer,
    // sized c_out x n_grid) is exclusively borrowed; bias/residual lengths were checked.
    unsafe { gemm_raw(isa, threads, &mut s.pack, &g) };
    if !direct {
        let src = &s.conv_out.get(c_out * n_grid)[..];
        let op = Compact { src, wq, ow, rows: c_out * oh, residual, relu, out };
        with_kernel!(isa, |tok| tok.vectorize(op));
    }
}

/// Copies the zero-padded input into its stride phases (`py_n x px_n` per channel).
fn fill_phases(
    input: &[f32],
    shape: ConvShape,
    (py_n, px_n): (usize, usize),
    (hq, wq): (usize, usize),
    dst: &mut [f32],
) {
    let ConvShape { c_in, h, w, stride: st, pad, .. } = shape;
    let plane = hq * wq;
    let used = c_in * py_n * px_n * plane;
    dst[used..].fill(0.0);
    for ci in 0..c_in {
        let src = &input[ci * h * w..(ci + 1) * h * w];
        for py in 0..py_n {
            for px in 0..px_n {
                let pl = (ci * py_n + py) * px_n + px;
                let dplane = &mut dst[pl * plane..(pl + 1) * plane];
                // Valid x: 0 <= x*st + px - pad < w.
                let x_lo = pad.saturating_sub(px).div_ceil(st).min(wq);
                let x_hi = if w + pad > px { (w + pad - px).div_ceil(st).min(wq) } else { 0 }.max(x_lo);
                for y in 0..hq {
                    let drow = &mut dplane[y * wq..(y + 1) * wq];
                    let iy = (y * st + py) as isize - pad as isize;
                    if iy < 0 || iy >= h as isize {
                        drow.fill(0.0);
                        continue;
                    }
                    let srow = &src[iy as usize * w..(iy as usize + 1) * w];
                    drow[..x_lo].fill(0.0);
                    drow[x_hi..].fill(0.0);
                    if x_hi == x_lo {
                        continue;
                    }
                    let ix0 = x_lo * st + px - pad;
                    if st == 1 {
                        drow[x_lo..x_hi].copy_from_slice(&srow[ix0..ix0 + (x_hi - x_lo)]);
                    } else {
                        for (d, s) in drow[x_lo..x_hi].iter_mut().zip(srow[ix0..].iter().step_by(st)) {
                            *d = *s;
                        }
                    }
                }
            }
        }
    }
}

/// Drops the phase-grid columns past `ow`, adding the residual and applying ReLU.
struct Compact<'a> {
    src: &'a [f32],
    wq: usize,
    ow: usize,
    rows: usize,
    residual: Option<&'a [f32]>,
    relu: bool,
    out: &'a mut [f32],
}

impl SimdOp for Compact<'_> {
    type Output = ();

    #[inline(always)]
    fn eval<S: Simd>(self, s: S) {
        let l = S::LANES;
        let ow = self.ow;
        for row in 0..self.rows {
            let src = &self.src[row * self.wq..row * self.wq + ow];
            let dst = &mut self.out[row * ow..(row + 1) * ow];
            let res = self.residual.map(|r| &r[row * ow..(row + 1) * ow]);
            let mut j = 0;
            while j < ow {
                let n = (ow - j).min(l);
                // Safety: j + n <= ow and every slice above has `ow` elements.
                unsafe {
                    let mut v = s.load_partial(src.as_ptr().add(j), n);
                    if let Some(r) = res {
                        v = s.add(v, s.load_partial(r.as_ptr().add(j), n));
                    }
                    if self.relu {
                        v = math::relu(s, v);
                    }
                    s.store_partial(dst.as_mut_ptr().add(j), n, v);
                }
                j += n;
            }
        }
    }
}
