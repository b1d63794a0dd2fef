//! 2-D convolution (NCHW, batch 1) on top of the blocked GEMM.
//!
//! * 1x1, stride 1, no padding: `out = W * X` with X the `c_in x (h*w)` input as is.
//! * Otherwise the zero-padded input is first copied into `stride x stride` phase planes
//!   (`P[ci][py][px][y][x] = Xpad[ci][y*s + py][x*s + px]`, each `hq x wq`, stride-2 gathers
//!   vectorised). Tap `(ci, ky, kx)` of output pixel `(oy, ox)` is then
//!   `P[plane(ci, ky % s, kx % s)][oy + ky / s][ox + kx / s]`: each im2col row is `oh` runs of
//!   `ow` contiguous floats, so B panels are packed with vector copies, never materialising
//!   im2col ([`conv2d`], and [`ConvAlgo::Gemm`]).
//! * Prepared weights ([`ConvWeights`]) are packed once for the micro-kernel and pick one of
//!   three algorithms by shape: the packed GEMM above; for small outputs (`oh*ow <= 256`, i.e.
//!   ResNet layers 3-4) the transposed GEMM `C^T = im2col^T * W^T` ([`ConvAlgo::GemmT`]), which
//!   puts the output channels on the vector lanes and streams the weights once in memory order;
//!   and Winograd F(2x2, 3x3) for 3x3 stride-1 pad-1 ([`ConvAlgo::Winograd`], see
//!   `winograd.rs`), which needs 2.25x fewer multiplies.

use super::gemm::{
    gemm_raw, kernel_kc, kernel_mr, pack_b, packed_b_len, with_kernel, ASrc, BSrc, GemmArgs, PackedMatrix,
};
use super::winograd::{self, WinogradWeights};
use super::par::{self, SendPtr};
use super::{check_len, Act, ConvShape, Ctx, Narrow, Scratch};
use crate::error::{expect_alloc, try_reserve, try_vec, Result};
use alloc::vec::Vec;

use crate::simd::{Isa, Simd, SimdOp};

/// Convolution of `input` (`c_in x h x w`) with `weight` (`c_out x (c_in*kh*kw)`, PyTorch OIHW
/// flattened) plus `bias` (`c_out`, or empty for none), then `+ residual` (`c_out x oh x ow`)
/// and ReLU when asked. `out` is `c_out x oh x ow`.
///
/// Panics when a slice is shorter than the shape needs, `stride == 0`, or the kernel is larger
/// than the padded input, and when the scratch cannot grow ([`try_conv2d`] returns that as an
/// error). For weights used more than once, [`ConvWeights`] + [`conv2d_prepared`] is faster
/// (packed weights; Winograd for 3x3 stride 1).
#[allow(clippy::too_many_arguments)]
#[cfg_attr(not(feature = "internals"), allow(dead_code))]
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
    expect_alloc(try_conv2d(ctx, s, input, shape, weight, bias, residual, relu, out))
}

/// [`conv2d`], with an [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory) error (`out`
/// not fully written) when the scratch (phase copy, offsets, packing) cannot grow.
#[allow(clippy::too_many_arguments)]
pub fn try_conv2d(
    ctx: &Ctx,
    s: &mut Scratch,
    input: &[f32],
    shape: ConvShape,
    weight: &[f32],
    bias: &[f32],
    residual: Option<&[f32]>,
    relu: bool,
    out: &mut [f32],
) -> Result<()> {
    check_conv(shape, input, bias, residual, out);
    check_len("weight", weight.len(), shape.c_out * shape.c_in * shape.kh * shape.kw);
    let k = shape.c_in * shape.kh * shape.kw;
    let a = ASrc::Direct { ptr: weight.as_ptr(), lda: k };
    // Safety: `weight` holds c_out x k floats (checked above), rows k apart.
    unsafe { conv_gemm(ctx, ctx.isa, s, input, shape, a, bias, residual, relu, out) }
}

/// [`conv2d`] with the weights (`c_out x (c_in*kh*kw)`, OIHW flattened) in a narrow storage type
/// ([`Narrow`]; int8 with one scale per output channel), used in place: the implicit-im2col GEMM
/// widens each weight micro-panel as it reaches it, so the weights are never held as f32. Bit
/// for bit [`conv2d`] on the widened weights.
///
/// Panics as [`conv2d`] does, and when an int8 tensor has fewer than `c_out` scales.
#[allow(clippy::too_many_arguments)]
#[cfg_attr(not(feature = "internals"), allow(dead_code))]
pub fn conv2d_narrow(
    ctx: &Ctx,
    s: &mut Scratch,
    input: &[f32],
    shape: ConvShape,
    weight: Narrow<'_>,
    bias: &[f32],
    residual: Option<&[f32]>,
    relu: bool,
    out: &mut [f32],
) {
    expect_alloc(try_conv2d_narrow(ctx, s, input, shape, weight, bias, residual, relu, out))
}

/// [`conv2d_narrow`], with an [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory) error
/// when the scratch cannot grow.
#[allow(clippy::too_many_arguments)]
pub fn try_conv2d_narrow(
    ctx: &Ctx,
    s: &mut Scratch,
    input: &[f32],
    shape: ConvShape,
    weight: Narrow<'_>,
    bias: &[f32],
    residual: Option<&[f32]>,
    relu: bool,
    out: &mut [f32],
) -> Result<()> {
    check_conv(shape, input, bias, residual, out);
    let k = shape.c_in * shape.kh * shape.kw;
    check_len("weight", weight.len(), shape.c_out * k);
    if let Narrow::I8 { scales, .. } = weight {
        check_len("scales", scales.len(), shape.c_out);
    }
    let a = ASrc::narrow(weight, k);
    // Safety: `weight` holds c_out x k elements, rows k apart (and c_out scales for int8),
    // checked above.
    unsafe { conv_gemm(ctx, ctx.isa, s, input, shape, a, bias, residual, relu, out) }
}

/// Algorithm of a [`ConvWeights`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ConvAlgo {
    /// Pick by shape (see [`ConvWeights::new`]).
    Auto,
    /// Packed weights times the implicit im2col matrix (vectors along the output pixels).
    Gemm,
    /// im2col^T times packed W^T (vectors along the output channels; for small outputs).
    GemmT,
    /// Winograd F(2x2, 3x3) (3x3 stride-1 pad-1 only).
    Winograd,
}

impl ConvAlgo {
    /// The algorithm [`ConvAlgo::Auto`] resolves to for `shape` (never `Auto`): Winograd for
    /// 3x3 stride-1 pad-1 with at least 32 2x2 output tiles, the transposed GEMM for outputs of
    /// at most 256 pixels and at least 32 channels, the packed GEMM otherwise.
    pub fn auto(shape: &ConvShape) -> ConvAlgo {
        let (oh, ow) = (shape.out_h(), shape.out_w());
        let tiles = oh.div_ceil(2) * ow.div_ceil(2);
        if Self::winograd_fits(shape) && tiles >= WINOGRAD_MIN_TILES {
            ConvAlgo::Winograd
        } else if oh * ow <= SMALL_OUTPUT && shape.c_out >= 32 {
            ConvAlgo::GemmT
        } else {
            ConvAlgo::Gemm
        }
    }

    fn winograd_fits(shape: &ConvShape) -> bool {
        shape.kh == 3 && shape.kw == 3 && shape.stride == 1 && shape.pad == 1
    }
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
    /// W^T packed as B for the transposed GEMM ([`conv_gemm_t`]).
    GemmT {
        isa: Isa,
        wt: Vec<f32>,
    },
}

/// Outputs at or below this many pixels use the transposed GEMM (spatial on the kernel rows).
const SMALL_OUTPUT: usize = 256;
/// Winograd needs at least this many 2x2 tiles to keep the (16/9 larger) weights busy.
const WINOGRAD_MIN_TILES: usize = 32;

impl ConvWeights {
    /// Prepares `weight` (`c_out x c_in x kh x kw`, OIHW) for the kernels of `isa`. The
    /// algorithm is chosen for the input size `shape.h x shape.w` (Winograd F(2x2,3x3) for
    /// 3x3 stride-1 pad-1 with enough 2x2 tiles, a transposed GEMM for small outputs, the
    /// packed GEMM otherwise); any input size may follow. Panics when `weight` is too short, and
    /// when the prepared weights cannot be allocated ([`ConvWeights::try_new`] returns that as an
    /// error).
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn new(isa: Isa, shape: ConvShape, weight: &[f32]) -> Self {
        Self::with_algorithm(isa, shape, weight, ConvAlgo::Auto)
    }

    /// As [`ConvWeights::new`] with the algorithm forced (`Winograd` on a shape other than
    /// 3x3 stride-1 pad-1 falls back to `Gemm`).
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn with_algorithm(isa: Isa, shape: ConvShape, weight: &[f32], algo: ConvAlgo) -> Self {
        expect_alloc(Self::try_with_algorithm(isa, shape, weight, algo))
    }

    /// [`ConvWeights::new`], with an [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory)
    /// error when the prepared weights cannot be allocated.
    pub fn try_new(isa: Isa, shape: ConvShape, weight: &[f32]) -> Result<Self> {
        Self::try_with_algorithm(isa, shape, weight, ConvAlgo::Auto)
    }

    /// [`ConvWeights::with_algorithm`], with an
    /// [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory) error when the prepared weights
    /// cannot be allocated.
    pub fn try_with_algorithm(isa: Isa, shape: ConvShape, weight: &[f32], algo: ConvAlgo) -> Result<Self> {
        let ConvShape { c_in, c_out, kh, kw, stride, pad, .. } = shape;
        let k = c_in * kh * kw;
        check_len("weight", weight.len(), c_out * k);
        let isa = super::effective(isa);
        let algo = match algo {
            ConvAlgo::Auto => ConvAlgo::auto(&shape),
            ConvAlgo::Winograd if !ConvAlgo::winograd_fits(&shape) => ConvAlgo::Gemm,
            a => a,
        };
        let kind = match algo {
            ConvAlgo::Winograd => WeightsKind::Winograd(WinogradWeights::new(isa, c_out, c_in, weight)?),
            ConvAlgo::GemmT => {
                let mut wt = try_vec(packed_b_len(isa, k, c_out), 0.0, "a convolution's packed transposed weights")?;
                pack_b(isa, k, c_out, |p, co| weight[co * k + p], &mut wt);
                WeightsKind::GemmT { isa, wt }
            }
            _ => WeightsKind::Gemm(PackedMatrix::try_new(isa, c_out, k, weight, k)?),
        };
        Ok(ConvWeights { c_in, c_out, kh, kw, stride, pad, kind })
    }

    /// `"winograd-f2x2-3x3"`, `"gemm"` or `"gemm-t"` (transposed, for small outputs).
    pub fn algorithm(&self) -> &'static str {
        match self.kind {
            WeightsKind::Winograd(_) => "winograd-f2x2-3x3",
            WeightsKind::Gemm(_) => "gemm",
            WeightsKind::GemmT { .. } => "gemm-t",
        }
    }

    /// The ISA the weights were prepared for (the one [`conv2d_prepared`] runs).
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn isa(&self) -> Isa {
        match &self.kind {
            WeightsKind::Winograd(w) => w.isa,
            WeightsKind::Gemm(p) => p.isa(),
            WeightsKind::GemmT { isa, .. } => *isa,
        }
    }

    /// Bytes of prepared weights held.
    pub fn heap_bytes(&self) -> usize {
        match &self.kind {
            WeightsKind::Winograd(w) => w.heap_bytes(),
            WeightsKind::Gemm(p) => p.heap_bytes(),
            WeightsKind::GemmT { wt, .. } => wt.capacity() * 4,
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
/// short, and when the scratch cannot grow ([`try_conv2d_prepared`] returns that as an error).
#[allow(clippy::too_many_arguments)]
#[cfg_attr(not(feature = "internals"), allow(dead_code))]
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
    expect_alloc(try_conv2d_prepared(ctx, s, input, shape, weights, bias, residual, relu, out))
}

/// [`conv2d_prepared`], with an [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory) error
/// when the scratch (phase copy, Winograd buffers, packing) cannot grow.
#[allow(clippy::too_many_arguments)]
pub fn try_conv2d_prepared(
    ctx: &Ctx,
    s: &mut Scratch,
    input: &[f32],
    shape: ConvShape,
    weights: &ConvWeights,
    bias: &[f32],
    residual: Option<&[f32]>,
    relu: bool,
    out: &mut [f32],
) -> Result<()> {
    assert!(weights.fits(&shape), "tmnet-lite conv2d_prepared: shape {shape:?} does not match the prepared weights");
    check_conv(shape, input, bias, residual, out);
    if shape.out_h() == 0 || shape.out_w() == 0 || shape.c_out == 0 {
        return Ok(());
    }
    match &weights.kind {
        WeightsKind::Winograd(ww) => winograd::conv3x3(ctx, s, input, shape, ww, bias, residual, relu, out),
        // Safety: the packed matrix holds c_out x (c_in kh kw) for its own ISA's kernel.
        WeightsKind::Gemm(p) => unsafe { conv_gemm(ctx, p.isa(), s, input, shape, p.src(), bias, residual, relu, out) },
        WeightsKind::GemmT { isa, wt } => {
            let kmr = kernel_mr(*isa);
            let ow = shape.out_w();
            // Panels of one output row when the row nearly fills the kernel's height.
            let mr = if ow < kmr && 2 * ow > kmr { ow } else { kmr };
            // Safety: `wt` is W^T packed for `isa` (built in `new` from the checked weight);
            // mr <= the kernel MR.
            unsafe { conv_gemm_t(ctx, *isa, mr, s, input, shape, wt, bias, residual, relu, out) }
        }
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
) -> Result<()> {
    let ConvShape { c_in, h, w, c_out, kh, kw, stride, pad } = shape;
    let (oh, ow) = (shape.out_h(), shape.out_w());
    let k = c_in * kh * kw;
    if c_out == 0 || oh == 0 || ow == 0 {
        return Ok(());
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
        return unsafe { gemm_raw(isa, threads, &mut s.pack, &g) };
    }

    let PhaseGrid { wq, buf_len } = build_phases(isa, threads, s, input, shape)?;
    let phases = s.conv_in.get(buf_len);
    let g = GemmArgs {
        m: c_out,
        n: oh * ow,
        k,
        a,
        b: BSrc::Im2col { base: phases.as_ptr(), offs: s.offsets.as_ptr(), ow, wq },
        c: out.as_mut_ptr(),
        ldc: oh * ow,
        bias: bias_ptr,
        res: residual.map_or(core::ptr::null(), |r| r.as_ptr()),
        act,
    };
    // Safety: every B element read is at offs[p] + oy * wq + ox with oy < oh, ox < ow, inside
    // `buf_len` (by construction in `build_phases`), and `k` offsets were pushed; A holds the
    // c_out x k weights; `out` is exclusively borrowed; bias/residual lengths were checked.
    unsafe { gemm_raw(isa, threads, &mut s.pack, &g) }
}

/// Geometry of the phase copy made by [`build_phases`].
struct PhaseGrid {
    /// Columns per output row on the phase grid.
    wq: usize,
    /// Floats of `s.conv_in` in use (every B row offset + `oh * wq` fits).
    buf_len: usize,
}

/// Fills `s.conv_in` with the stride phases of the padded input (the planes split over up to
/// `threads` threads) and `s.offsets` with the phase-grid offset of each im2col row
/// `(ci, ky, kx)`. Fails (with nothing written) when either cannot grow.
fn build_phases(isa: Isa, threads: usize, s: &mut Scratch, input: &[f32], shape: ConvShape) -> Result<PhaseGrid> {
    let ConvShape { c_in, h, w, kh, kw, stride: st, pad, .. } = shape;
    let (hp, wp) = (h + 2 * pad, w + 2 * pad);
    let (hq, wq) = (hp.div_ceil(st), wp.div_ceil(st));
    let (py_n, px_n) = (st.min(kh), st.min(kw));
    let plane = hq * wq;
    let n_grid = shape.out_h() * wq;
    let offsets = &mut s.offsets;
    offsets.clear();
    try_reserve(offsets, c_in * kh * kw, "the convolution's im2col row offsets")?;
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
    s.conv_in.reserve(buf_len, "the convolution's phase copy of its input")?;
    let dst = s.conv_in.get(buf_len);
    let planes = c_in * py_n * px_n;
    let used = planes * plane;
    dst[used..].fill(0.0);
    let parts = threads.min(used.div_ceil(PHASE_FLOATS_PER_PART));
    par::run_split_mut(dst, planes, plane, parts, |(p0, p1), dst| {
        with_kernel!(isa, |tok| tok.vectorize(FillPhases { input, shape, py_n, px_n, hq, wq, planes: (p0, p1), dst }));
    });
    Ok(PhaseGrid { wq, buf_len })
}

/// Phase-copy floats below which another thread costs more than it saves.
const PHASE_FLOATS_PER_PART: usize = 32 * 1024;

/// Convolution as the transposed GEMM `C'[oh*ow x c_out] = im2col^T * W^T`, for small outputs
/// (the spatial size is then the short side, so it goes on the rows of the micro-kernel and
/// `c_out` on its vector lanes). `wt` is W^T packed by [`pack_b`] for `isa`; im2col^T is packed
/// per call into panels of `mr` spatial rows; `C'` is transposed into `out` with the epilogue.
///
/// # Safety
/// `wt` must be W^T (`(c_in kh kw) x c_out`) packed for `isa`; the other arguments must have
/// passed [`check_conv`]; `mr` must not exceed `isa`'s kernel MR.
#[allow(clippy::too_many_arguments)]
unsafe fn conv_gemm_t(
    ctx: &Ctx,
    isa: Isa,
    mr: usize,
    s: &mut Scratch,
    input: &[f32],
    shape: ConvShape,
    wt: &[f32],
    bias: &[f32],
    residual: Option<&[f32]>,
    relu: bool,
    out: &mut [f32],
) -> Result<()> {
    let ConvShape { c_in, c_out, kh, kw, .. } = shape;
    let (oh, ow) = (shape.out_h(), shape.out_w());
    let k = c_in * kh * kw;
    let n_sp = oh * ow;
    let threads = ctx.thread_count();
    let PhaseGrid { wq, buf_len } = build_phases(isa, threads, s, input, shape)?;
    let panels = n_sp.div_ceil(mr);
    s.conv_out.reserve(panels * mr * k + c_out * n_sp, "the transposed convolution's packed input and output")?;
    let packed = s.conv_out.get(panels * mr * k + c_out * n_sp);
    let (apack, cbuf) = packed.split_at_mut(panels * mr * k);
    let phases = &s.conv_in.get(buf_len)[..];
    let kc = kernel_kc(isa, k);
    let offs = &s.offsets[..];
    // Packing: whole panels per part (each panel's rows of every K block are its own).
    let parts = threads.min(panels).min((panels * mr * k).div_ceil(PHASE_FLOATS_PER_PART)).max(1);
    let ap = SendPtr(apack.as_mut_ptr());
    par::run(parts, |i| {
        let q = (i * panels / parts, (i + 1) * panels / parts);
        let op = PackIm2colT { phases, offs, k, kc, mr, n_sp, ow, wq, panels: q, dst: ap.get() };
        with_kernel!(isa, |tok| tok.vectorize(op));
    });
    let g = GemmArgs {
        m: n_sp,
        n: c_out,
        k,
        a: ASrc::Packed { ptr: apack.as_ptr(), mr },
        b: BSrc::Prepacked { ptr: wt.as_ptr() },
        c: cbuf.as_mut_ptr(),
        ldc: c_out,
        bias: core::ptr::null(),
        res: core::ptr::null(),
        act: Act::None,
    };
    // Safety: A is `panels` packed panels of k x mr (just written), B the caller's packed W^T
    // for `isa`, C the n_sp x c_out staging buffer (disjoint from A).
    unsafe { gemm_raw(isa, threads, &mut s.pack, &g)? };
    // Transpose with the epilogue: out[co][j] = act(C'[j][co] + bias[co] + residual[co][j]),
    // output channels split over the threads.
    let cbuf = &cbuf[..];
    let parts = threads.min((c_out * n_sp).div_ceil(PHASE_FLOATS_PER_PART));
    par::run_split_mut(out, c_out, n_sp, parts, |(c0, c1), rows| {
        for (co, orow) in (c0..c1).zip(rows.chunks_exact_mut(n_sp)) {
            let b = if bias.is_empty() { 0.0 } else { bias[co] };
            for (j, o) in orow.iter_mut().enumerate() {
                let mut v = cbuf[j * c_out + co] + b;
                if let Some(r) = residual {
                    v += r[co * n_sp + j];
                }
                *o = if relu { super::reference::act(v, Act::Relu) } else { v };
            }
        }
    });
    Ok(())
}

/// Packs im2col^T (`n_sp x k`) in the [`ASrc::Packed`] layout (panels of `mr` spatial rows, K
/// blocks of `kc`), zero rows past `n_sp`. Spatial row `j = oy * ow + ox` of tap `p` is
/// `phases[offs[p] + oy * wq + ox]`. Writes panels `panels.0..panels.1` only; only built where
/// `dst` holds the whole packed matrix and no one else accesses those panels.
struct PackIm2colT<'a> {
    phases: &'a [f32],
    offs: &'a [usize],
    k: usize,
    kc: usize,
    mr: usize,
    n_sp: usize,
    ow: usize,
    wq: usize,
    panels: (usize, usize),
    dst: *mut f32,
}

impl SimdOp for PackIm2colT<'_> {
    type Output = ();

    #[inline(always)]
    fn eval<S: Simd>(self, s: S) {
        let (k, mr, kc) = (self.k, self.mr, self.kc);
        let m_pad = self.n_sp.div_ceil(mr) * mr;
        // Offset of row p of panel q.
        let at = |q: usize, p: usize| {
            let pc = p / kc * kc;
            pc * m_pad + q * kc.min(k - pc) * mr + (p - pc) * mr
        };
        for q in self.panels.0..self.panels.1 {
            // Runs of consecutive rows that stay in one output row: (first row, grid offset, len).
            let mut runs = [(0usize, 0usize, 0usize); 16];
            let mut nruns = 0;
            let (j0, j1) = (q * mr, ((q + 1) * mr).min(self.n_sp));
            let mut j = j0;
            while j < j1 && nruns < runs.len() {
                let (oy, ox) = (j / self.ow, j % self.ow);
                let len = (self.ow - ox).min(j1 - j);
                runs[nruns] = (j - j0, oy * self.wq + ox, len);
                nruns += 1;
                j += len;
            }
            let tail = mr - (j1 - j0);
            for p in 0..k {
                let src = &self.phases[self.offs[p]..];
                // Safety: rows p of panel q are mr floats at at(q, p), inside the packed matrix
                // and written by this part alone (see the struct).
                let drow = unsafe { core::slice::from_raw_parts_mut(self.dst.add(at(q, p)), mr) };
                for &(r0, off, len) in &runs[..nruns] {
                    if len <= S::LANES {
                        // Safety: off + len is inside the phase plane (valid output positions
                        // only), r0 + len <= mr.
                        unsafe {
                            let v = s.load_partial(src[off..off + len].as_ptr(), len);
                            s.store_partial(drow[r0..r0 + len].as_mut_ptr(), len, v);
                        }
                    } else {
                        drow[r0..r0 + len].copy_from_slice(&src[off..off + len]);
                    }
                }
                if tail > 0 {
                    drow[mr - tail..].fill(0.0);
                }
            }
            if j < j1 {
                // More runs than fit in the table (mr > 16 rows of width 1): element-wise.
                for p in 0..k {
                    let src = &self.phases[self.offs[p]..];
                    for jj in j..j1 {
                        let (oy, ox) = (jj / self.ow, jj % self.ow);
                        // Safety: as for `drow` above (jj - j0 < mr).
                        unsafe { *self.dst.add(at(q, p) + jj - j0) = src[oy * self.wq + ox] };
                    }
                }
            }
        }
    }
}

/// Copies the zero-padded input into its stride phases `planes.0..planes.1` (plane
/// `(ci * py_n + py) * px_n + px`, `hq x wq` each, `dst` holding just those planes).
struct FillPhases<'a> {
    input: &'a [f32],
    shape: ConvShape,
    py_n: usize,
    px_n: usize,
    hq: usize,
    wq: usize,
    planes: (usize, usize),
    dst: &'a mut [f32],
}

impl SimdOp for FillPhases<'_> {
    type Output = ();

    #[inline(always)]
    fn eval<S: Simd>(self, s: S) {
        let FillPhases { input, shape, py_n, px_n, hq, wq, planes, dst } = self;
        fill_phases(s, input, shape, (py_n, px_n), (hq, wq), planes, dst);
    }
}

#[inline(always)]
fn fill_phases<S: Simd>(
    s: S,
    input: &[f32],
    shape: ConvShape,
    (py_n, px_n): (usize, usize),
    (hq, wq): (usize, usize),
    (pl0, pl1): (usize, usize),
    dst: &mut [f32],
) {
    let l = S::LANES;
    let ConvShape { h, w, stride: st, pad, .. } = shape;
    let plane = hq * wq;
    for pl in pl0..pl1 {
        let (ci, py, px) = (pl / (py_n * px_n), pl / px_n % py_n, pl % px_n);
        let src = &input[ci * h * w..(ci + 1) * h * w];
        let dplane = &mut dst[(pl - pl0) * plane..(pl - pl0 + 1) * plane];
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
            let cnt = x_hi - x_lo;
            if st == 1 {
                drow[x_lo..x_hi].copy_from_slice(&srow[ix0..ix0 + cnt]);
            } else if st == 2 {
                // dst[i] = src[2i]: two loads and a deinterleave per LANES outputs.
                let (sp, dp) = (&srow[ix0..ix0 + 2 * cnt - 1], &mut drow[x_lo..x_hi]);
                let mut i = 0;
                while i < cnt {
                    let n = (cnt - i).min(l);
                    let avail = 2 * n - 1;
                    let (na, nb) = (avail.min(l), avail.saturating_sub(l));
                    // Safety: 2i + avail <= 2 cnt - 1 = sp.len(), i + n <= cnt = dp.len().
                    unsafe {
                        let a = s.load_partial(sp.as_ptr().add(2 * i), na);
                        let b = if nb > 0 { s.load_partial(sp.as_ptr().add(2 * i + l), nb) } else { s.zero() };
                        let (ev, _) = s.deinterleave(a, b);
                        s.store_partial(dp.as_mut_ptr().add(i), n, ev);
                    }
                    i += n;
                }
            } else {
                for (d, v) in drow[x_lo..x_hi].iter_mut().zip(srow[ix0..].iter().step_by(st)) {
                    *d = *v;
                }
            }
        }
    }
}
