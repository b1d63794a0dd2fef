//! Winograd F(2x2, 3x3) for 3x3 stride-1 pad-1 convolutions (Lavin & Gray, 2016).
//!
//! Each 2x2 block of outputs ("tile") is `A^T [ (G g G^T) .* (B^T d B) ] A` for the 4x4 input
//! patch `d` around it, so the convolution becomes 16 independent GEMMs (one per position `xi`
//! of the 4x4 transformed tile) of `[c_out x c_in] * [c_in x tiles]`: 16 multiplies per tile
//! and channel pair instead of 36. The transforms use only additions and halvings, so the
//! result differs from direct convolution by a few rounding errors of the operand magnitudes.
//!
//! Layout: the padded input is split by column parity (`Q[ci][row][parity][i]` =
//! `Xpad[ci][row][2i + parity]`), so the 4x4 patches of `LANES` consecutive tiles are 16
//! contiguous vector loads. `V[xi][ci][tile]` and `M[xi][co][tile]` are dense row-major.

use alloc::vec::Vec;

use super::gemm::{gemm_part, kernel_kc, kernel_mr, pack_a, part_pack_len, with_kernel, ASrc, BSrc, GemmArgs};
use super::par::{self, SendPtr};
use super::{Act, AlignedBuf, ConvShape, Ctx, Scratch};
use crate::error::{try_vec, Result};
use crate::simd::{math, Isa, Simd, SimdOp};

/// `U[xi] = G g G^T` for every (co, ci), each of the 16 `c_out x c_in` matrices packed for the
/// micro-kernel of `isa`.
#[derive(Clone, Debug)]
pub(crate) struct WinogradWeights {
    pub isa: Isa,
    mr: usize,
    /// Floats per packed `xi` matrix.
    stride: usize,
    data: Vec<f32>,
}

impl WinogradWeights {
    /// `weight` is `c_out x c_in x 3 x 3` (checked by the caller).
    pub fn new(isa: Isa, c_out: usize, c_in: usize, weight: &[f32]) -> Result<Self> {
        let mr = kernel_mr(isa);
        let mut u = try_vec(16 * c_out * c_in, 0.0f32, "a convolution's Winograd-transformed weights")?;
        let plane = c_out * c_in;
        for co in 0..c_out {
            for ci in 0..c_in {
                let g = &weight[(co * c_in + ci) * 9..][..9];
                // G g (4x3), then (G g) G^T (4x4), in f64 and rounded once.
                let mut gg = [[0.0f64; 3]; 4];
                for c in 0..3 {
                    let (g0, g1, g2) = (g[c] as f64, g[3 + c] as f64, g[6 + c] as f64);
                    gg[0][c] = g0;
                    gg[1][c] = 0.5 * (g0 + g1 + g2);
                    gg[2][c] = 0.5 * (g0 - g1 + g2);
                    gg[3][c] = g2;
                }
                for (i, row) in gg.iter().enumerate() {
                    let (a0, a1, a2) = (row[0], row[1], row[2]);
                    let t = [a0, 0.5 * (a0 + a1 + a2), 0.5 * (a0 - a1 + a2), a2];
                    for (j, &v) in t.iter().enumerate() {
                        u[(i * 4 + j) * plane + co * c_in + ci] = v as f32;
                    }
                }
            }
        }
        let stride = c_out.div_ceil(mr) * mr * c_in;
        let mut data = try_vec(16 * stride, 0.0f32, "a convolution's packed Winograd weights")?;
        for xi in 0..16 {
            let dst = &mut data[xi * stride..(xi + 1) * stride];
            pack_a(mr, kernel_kc(isa, c_in), c_out, c_in, &u[xi * plane..(xi + 1) * plane], c_in, dst);
        }
        Ok(WinogradWeights { isa, mr, stride, data })
    }

    /// Bytes of transformed weights held.
    pub(crate) fn heap_bytes(&self) -> usize {
        self.data.capacity() * 4
    }
}

/// Tile geometry for one input size, and the band of tile rows one worker handles.
#[derive(Clone, Copy)]
struct Geom {
    c_in: usize,
    c_out: usize,
    h: usize,
    w: usize,
    /// Tile columns.
    tw: usize,
    /// Length of one parity row of `Q` (`tw + 1`).
    qw: usize,
    /// First tile row of the band and number of tile rows in it.
    ty0: usize,
    rows: usize,
}

impl Geom {
    /// Tiles in the band.
    fn tiles(&self) -> usize {
        self.rows * self.tw
    }
    /// Rows of the band's `Q` per channel.
    fn qh(&self) -> usize {
        2 * self.rows + 2
    }

    /// Floats of the band's `Q`, `V` and `M`.
    fn q_len(&self) -> usize {
        self.c_in * self.qh() * 2 * self.qw
    }
    fn v_len(&self) -> usize {
        16 * self.c_in * self.tiles()
    }
    fn m_len(&self) -> usize {
        16 * self.c_out * self.tiles()
    }

    /// The GEMM of one `xi` (`M[xi] = U[xi] * V[xi]`) with the given base pointers.
    fn gemm_args(&self, ww: &WinogradWeights, a: *const f32, v: *const f32, m: *mut f32) -> GemmArgs {
        let t = self.tiles();
        GemmArgs {
            m: self.c_out,
            n: t,
            k: self.c_in,
            a: ASrc::Packed { ptr: a, mr: ww.mr },
            b: BSrc::Dense { ptr: v, ldb: t },
            c: m,
            ldc: t,
            bias: core::ptr::null(),
            res: core::ptr::null(),
            act: Act::None,
        }
    }
}

const WHAT: &str = "the Winograd convolution's transformed input and output";

/// Per-worker buffers: the band's `Q`, `V`, `M` and a GEMM packing buffer.
#[derive(Default, Debug)]
pub(crate) struct WinoBuf {
    pack: Vec<AlignedBuf>,
    q: AlignedBuf,
    v: AlignedBuf,
    m: AlignedBuf,
}

impl WinoBuf {
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub(crate) fn capacity_bytes(&self) -> usize {
        let f = |b: &AlignedBuf| b.data.capacity() * 4;
        self.pack.iter().map(f).sum::<usize>() + f(&self.q) + f(&self.v) + f(&self.m)
    }
}

/// Floats of `V` + `M` a band may use (about 2 MB, a typical L2).
const BAND_FLOATS: usize = 512 * 1024;

/// 3x3 stride-1 pad-1 convolution via F(2x2, 3x3). The caller checked every length and that
/// `shape` is 3x3/1/1 with the weights' channel counts.
///
/// The tile rows are cut into bands whose `V` and `M` fit in L2; each band is transformed,
/// multiplied and transformed back on its own. Each thread takes a contiguous, even share of
/// the tile rows and runs its bands with no synchronisation. Where the rows do not divide
/// evenly (small images: 7 tile rows on 2 threads), the bands run one after the other and
/// the threads share each by channels instead: the input transform by input channel, then the
/// GEMMs and the output transform by output-channel panel. Either way every output element is
/// computed the same way for any thread count.
#[allow(clippy::too_many_arguments)]
pub(crate) fn conv3x3(
    ctx: &Ctx,
    s: &mut Scratch,
    input: &[f32],
    shape: ConvShape,
    ww: &WinogradWeights,
    bias: &[f32],
    residual: Option<&[f32]>,
    relu: bool,
    out: &mut [f32],
) -> Result<()> {
    let (h, w) = (shape.h, shape.w);
    let (th, tw) = (h.div_ceil(2), w.div_ceil(2));
    let (c_in, c_out) = (shape.c_in, shape.c_out);
    let budget_rows = (BAND_FLOATS / (16 * (c_in + c_out) * tw).max(1)).max(1);
    let geom = |ty0: usize, rows: usize| Geom { c_in, c_out, h, w, tw, qw: tw + 1, ty0, rows };
    let threads = ctx.thread_count().min(th).max(1);
    if s.wino.len() < threads {
        s.wino.resize_with(threads, WinoBuf::default);
    }
    // Each thread takes a contiguous share of the tile rows, cut into bands of at most
    // `budget_rows`, when the shares are even (within 1/8); otherwise the bands run one after
    // the other, each shared by all threads by channels.
    if threads > 1 && th.div_ceil(threads) * threads * 8 > th * 9 {
        let nb = th.div_ceil(budget_rows);
        for b in 0..nb {
            let (r0, r1) = share(th, nb, b);
            split_by_channels(threads, s, input, geom(r0, r1 - r0), ww, bias, residual, relu, out)?;
        }
        return Ok(());
    }
    // Every worker's buffers, grown here for its largest band, so the bands allocate nothing.
    for (i, buf) in s.wino[..threads].iter_mut().enumerate() {
        let (r0, r1) = share(th, threads, i);
        let nb = (r1 - r0).div_ceil(budget_rows);
        let (mut q, mut v, mut m, mut pack) = (0, 0, 0, 0);
        for b in 0..nb {
            let (b0, b1) = share(r1 - r0, nb, b);
            let g = geom(r0 + b0, b1 - b0);
            let args = g.gemm_args(ww, ww.data.as_ptr(), core::ptr::null(), core::ptr::null_mut());
            (q, v, m) = (q.max(g.q_len()), v.max(g.v_len()), m.max(g.m_len()));
            pack = pack.max(part_pack_len(ww.isa, &args, (0, c_out), (0, g.tiles())));
        }
        buf.q.reserve(q, WHAT)?;
        buf.v.reserve(v, WHAT)?;
        buf.m.reserve(m, WHAT)?;
        if buf.pack.is_empty() {
            buf.pack.push(AlignedBuf::default());
        }
        buf.pack[0].reserve(pack, "the GEMM packing buffer")?;
    }
    let outp = SendPtr(out.as_mut_ptr());
    par::run_mut(&mut s.wino[..threads], |i, buf| {
        let o = outp.get();
        let (r0, r1) = share(th, threads, i);
        let nb = (r1 - r0).div_ceil(budget_rows);
        for b in 0..nb {
            let (b0, b1) = share(r1 - r0, nb, b);
            // Safety: the band writes output rows 2 ty0 .. 2 (ty0 + rows) (clipped to h) of
            // every channel, disjoint from every other band; `out` holds c_out x h x w (checked).
            unsafe { band_conv(ww, input, geom(r0 + b0, b1 - b0), bias, residual, relu, o, buf) };
        }
    });
    Ok(())
}

/// `range(i)` of `n` units cut into `parts` nearly equal contiguous ranges.
fn share(n: usize, parts: usize, i: usize) -> (usize, usize) {
    (i * n / parts, (i + 1) * n / parts)
}

/// One band on `threads` threads: `Q` and the input transform split by input channel, then the
/// 16 GEMMs and the output transform by panels of output channels (rows of the packed
/// weights), each part with its own GEMM packing buffer. Every buffer is reserved before the
/// first part runs.
#[allow(clippy::too_many_arguments)]
fn split_by_channels(
    threads: usize,
    s: &mut Scratch,
    input: &[f32],
    g: Geom,
    ww: &WinogradWeights,
    bias: &[f32],
    residual: Option<&[f32]>,
    relu: bool,
    out: &mut [f32],
) -> Result<()> {
    let isa = ww.isa;
    let t = g.tiles();
    let (qh, qw) = (g.qh(), g.qw);
    let q_ch = qh * 2 * qw;
    let mr = ww.mr;
    let panels = g.c_out.div_ceil(mr);
    let pack_parts = threads.min(panels).max(1);
    if s.pack.len() < pack_parts {
        s.pack.resize_with(pack_parts, AlignedBuf::default);
    }
    let sizing = g.gemm_args(ww, ww.data.as_ptr(), core::ptr::null(), core::ptr::null_mut());
    for (i, pack) in s.pack[..pack_parts].iter_mut().enumerate() {
        let (p0, p1) = share(panels, pack_parts, i);
        pack.reserve(part_pack_len(isa, &sizing, (p0 * mr, (p1 * mr).min(g.c_out)), (0, t)), "the GEMM packing buffer")?;
    }
    let buf = &mut s.wino[0];
    buf.q.reserve(g.q_len(), WHAT)?;
    buf.v.reserve(g.v_len(), WHAT)?;
    buf.m.reserve(g.m_len(), WHAT)?;
    let q = SendPtr(buf.q.get(g.c_in * q_ch).as_mut_ptr());
    let v = SendPtr(buf.v.get(16 * g.c_in * t).as_mut_ptr());
    let m = SendPtr(buf.m.get(16 * g.c_out * t).as_mut_ptr());
    let parts = threads.min(g.c_in).max(1);
    par::run(parts, |i| {
        let (q, v) = (q.get(), v.get());
        let (ci0, ci1) = share(g.c_in, parts, i);
        // Safety: part i alone writes the Q rows of channels ci0..ci1 (q holds c_in x q_ch).
        let qi = unsafe { core::slice::from_raw_parts_mut(q.add(ci0 * q_ch), (ci1 - ci0) * q_ch) };
        let sub = Geom { c_in: ci1 - ci0, ..g };
        with_kernel!(isa, |tok| tok.vectorize(FillQ { input: &input[ci0 * g.h * g.w..ci1 * g.h * g.w], g: sub, q: qi }));
        // V holds 16 x c_in x t floats and this part writes only its channels' rows.
        with_kernel!(isa, |tok| tok.vectorize(InputTransform { q: qi, v, g, ci: (ci0, ci1) }));
    });
    let parts = pack_parts;
    let outp = SendPtr(out.as_mut_ptr());
    par::run_mut(&mut s.pack[..parts], |i, pack| {
        let (v, m, o) = (v.get(), m.get(), outp.get());
        let (p0, p1) = share(panels, parts, i);
        let rows = (p0 * mr, (p1 * mr).min(g.c_out));
        for xi in 0..16 {
            // Safety: xi < 16 and each buffer holds 16 such blocks (V written by the first job,
            // which has returned).
            let (a_xi, v_xi, m_xi) = unsafe { (ww.data.as_ptr().add(xi * ww.stride), v.add(xi * g.c_in * t), m.add(xi * g.c_out * t)) };
            let args = GemmArgs {
                m: g.c_out,
                n: t,
                k: g.c_in,
                a: ASrc::Packed { ptr: a_xi, mr },
                b: BSrc::Dense { ptr: v_xi, ldb: t },
                c: m_xi,
                ldc: t,
                bias: core::ptr::null(),
                res: core::ptr::null(),
                act: Act::None,
            };
            // Safety: A is a packed c_out x c_in matrix for `isa`'s kernel (mr matches), B the
            // c_in x t block of V, C the c_out x t block of M; this part writes only rows
            // `rows` of C (panel-aligned), disjoint from the other parts.
            unsafe { gemm_part(isa, pack, &args, rows, (0, t)) };
        }
        // M holds 16 x c_out x t floats, of which this part reads only the rows it wrote above.
        let op = OutputTransform { m, g, co: rows, bias, residual, relu, out: o };
        with_kernel!(isa, |tok| tok.vectorize(op));
    });
    Ok(())
}

/// One band: fill `Q`, input transform, 16 GEMMs, output transform. `buf` was reserved for the
/// band by [`conv3x3`] (its buffers only grow here, infallibly, if that was not done).
///
/// # Safety
/// `out` must be valid for writing output rows `2 g.ty0 .. 2 (g.ty0 + g.rows)` (clipped to `h`)
/// of each of the `c_out` channels (`c_out x h x w` layout), and no other thread may access them.
#[allow(clippy::too_many_arguments)]
unsafe fn band_conv(
    ww: &WinogradWeights,
    input: &[f32],
    g: Geom,
    bias: &[f32],
    residual: Option<&[f32]>,
    relu: bool,
    out: *mut f32,
    buf: &mut WinoBuf,
) {
    let isa = ww.isa;
    let t = g.tiles();
    let q = buf.q.get(g.c_in * g.qh() * 2 * g.qw);
    with_kernel!(isa, |tok| tok.vectorize(FillQ { input, g, q }));
    let q = &buf.q.get(g.c_in * g.qh() * 2 * g.qw)[..];
    let v = buf.v.get(16 * g.c_in * t);
    let v = v.as_mut_ptr(); // 16 x c_in x t floats
    with_kernel!(isa, |tok| tok.vectorize(InputTransform { q, v, g, ci: (0, g.c_in) }));
    let m = buf.m.get(16 * g.c_out * t);
    let (v_ptr, m_ptr) = (v as *const f32, m.as_mut_ptr());
    if buf.pack.is_empty() {
        buf.pack.push(AlignedBuf::default());
    }
    for xi in 0..16 {
        // Safety: xi < 16 and each buffer holds 16 such blocks.
        let (a_xi, v_xi, m_xi) =
            unsafe { (ww.data.as_ptr().add(xi * ww.stride), v_ptr.add(xi * g.c_in * t), m_ptr.add(xi * g.c_out * t)) };
        let args = g.gemm_args(ww, a_xi, v_xi, m_xi);
        // Safety: A is a packed c_out x c_in matrix for `isa`'s kernel (mr matches), B is the
        // c_in x t block of V, C the c_out x t block of M (disjoint from V and A); the whole
        // problem on this thread (what `gemm_raw` on one thread does).
        unsafe { gemm_part(isa, &mut buf.pack[0], &args, (0, g.c_out), (0, t)) };
    }
    let m = buf.m.get(16 * g.c_out * t).as_ptr();
    let op = OutputTransform { m, g, co: (0, g.c_out), bias, residual, relu, out };
    with_kernel!(isa, |tok| tok.vectorize(op));
}

/// `Q[ci][r][parity][i] = Xpad[ci][2 ty0 + r][2i + parity]`, `Xpad` the input with a zero
/// border of one (and zeros past the bottom / right edge up to the tile grid).
struct FillQ<'a> {
    input: &'a [f32],
    g: Geom,
    q: &'a mut [f32],
}

impl SimdOp for FillQ<'_> {
    type Output = ();

    #[inline(always)]
    fn eval<S: Simd>(self, s: S) {
        let g = self.g;
        let l = S::LANES;
        let (h, w, qw, qh) = (g.h, g.w, g.qw, g.qh());
        for ci in 0..g.c_in {
            let plane = &self.input[ci * h * w..(ci + 1) * h * w];
            for r in 0..qh {
                let row = 2 * g.ty0 + r; // padded row
                let dst = &mut self.q[(ci * qh + r) * 2 * qw..(ci * qh + r + 1) * 2 * qw];
                let (even, odd) = dst.split_at_mut(qw);
                if row == 0 || row > h {
                    even.fill(0.0);
                    odd.fill(0.0);
                    continue;
                }
                let src = &plane[(row - 1) * w..row * w];
                // odd[i] = Xpad[2i + 1] = x[2i]; even[i + 1] = Xpad[2i + 2] = x[2i + 1].
                even[0] = 0.0;
                let mut i = 0;
                while i < qw {
                    let avail = w.saturating_sub(2 * i);
                    let (na, nb) = (avail.min(l), avail.saturating_sub(l).min(l));
                    // Safety: the loads read `na` / `nb` elements from 2i / 2i + LANES, all
                    // below w = src.len(); the stores write at most qw - i (odd) and
                    // qw - 1 - i (even from i + 1) elements.
                    unsafe {
                        let a = s.load_partial(src.as_ptr().add(2 * i.min(w / 2)), na);
                        let b = if nb > 0 { s.load_partial(src.as_ptr().add(2 * i + l), nb) } else { s.zero() };
                        let (ev, od) = s.deinterleave(a, b);
                        s.store_partial(odd.as_mut_ptr().add(i), (qw - i).min(l), ev);
                        if i + 1 < qw {
                            s.store_partial(even.as_mut_ptr().add(i + 1), (qw - 1 - i).min(l), od);
                        }
                    }
                    i += l;
                }
            }
        }
    }
}

/// Input channels `ci.0..ci.1` of the band, whose `Q` rows are `q`; only built where `v` holds
/// `16 x c_in x tiles` floats whose rows of those channels no one else accesses.
struct InputTransform<'a> {
    q: &'a [f32],
    v: *mut f32,
    g: Geom,
    ci: (usize, usize),
}

impl SimdOp for InputTransform<'_> {
    type Output = ();

    #[inline(always)]
    fn eval<S: Simd>(self, s: S) {
        let g = self.g;
        let l = S::LANES;
        let t_all = g.tiles();
        let xi_stride = g.c_in * t_all;
        let qh = g.qh();
        let (q, v) = (self.q, self.v);
        for ci in self.ci.0..self.ci.1 {
            for ty in 0..g.rows {
                let mut tx = 0;
                while tx < g.tw {
                    let n = (g.tw - tx).min(l);
                    // d[r][c] for the patch rows 2ty..2ty+4 (of the band) and columns 2tx+c.
                    let mut d = [[s.zero(); 4]; 4];
                    for (r, drow) in d.iter_mut().enumerate() {
                        let base = (((ci - self.ci.0) * qh + 2 * ty + r) * 2) * g.qw;
                        let even = &q[base..base + g.qw];
                        let odd = &q[base + g.qw..base + 2 * g.qw];
                        // Safety: tx + n <= tw and tx + 1 + n <= tw + 1 = qw, so every partial
                        // load stays inside its parity row.
                        unsafe {
                            drow[0] = s.load_partial(even.as_ptr().add(tx), n);
                            drow[1] = s.load_partial(odd.as_ptr().add(tx), n);
                            drow[2] = s.load_partial(even.as_ptr().add(tx + 1), n);
                            drow[3] = s.load_partial(odd.as_ptr().add(tx + 1), n);
                        }
                    }
                    // t = B^T d (over rows), then v = t B (over columns).
                    let mut tt = [[s.zero(); 4]; 4];
                    for c in 0..4 {
                        tt[0][c] = s.sub(d[0][c], d[2][c]);
                        tt[1][c] = s.add(d[1][c], d[2][c]);
                        tt[2][c] = s.sub(d[2][c], d[1][c]);
                        tt[3][c] = s.sub(d[1][c], d[3][c]);
                    }
                    let tile0 = ty * g.tw + tx;
                    for (i, r) in tt.iter().enumerate() {
                        let vals = [s.sub(r[0], r[2]), s.add(r[1], r[2]), s.sub(r[2], r[1]), s.sub(r[1], r[3])];
                        for (j, &val) in vals.iter().enumerate() {
                            let off = (i * 4 + j) * xi_stride + ci * t_all + tile0;
                            // Safety: off + n <= 16 * c_in * tiles = len of v (tile0 + n <=
                            // (ty + 1) * tw <= tiles).
                            unsafe { s.store_partial(v.add(off), n, val) };
                        }
                    }
                    tx += n;
                }
            }
        }
    }
}

/// Output channels `co.0..co.1` of the band. Only built by [`band_conv`], whose caller
/// guarantees `out` covers the band's output rows, and [`split_by_channels`] (its part's
/// channels of the whole image); `m` holds `16 x c_out x tiles` floats, of which the rows of
/// those channels are written and no one else accesses them.
struct OutputTransform<'a> {
    m: *const f32,
    g: Geom,
    co: (usize, usize),
    bias: &'a [f32],
    residual: Option<&'a [f32]>,
    relu: bool,
    out: *mut f32,
}

impl SimdOp for OutputTransform<'_> {
    type Output = ();

    #[inline(always)]
    fn eval<S: Simd>(self, s: S) {
        let g = self.g;
        let l = S::LANES;
        let t_all = g.tiles();
        let xi_stride = g.c_out * t_all;
        let (h, w) = (g.h, g.w);
        let m = self.m;
        let out = self.out;
        for co in self.co.0..self.co.1 {
            let b = if self.bias.is_empty() { 0.0 } else { self.bias[co] };
            let bv = s.splat(b);
            for ty in 0..g.rows {
                let mut tx = 0;
                while tx < g.tw {
                    let n = (g.tw - tx).min(l);
                    let tile0 = ty * g.tw + tx;
                    let mut mm = [[s.zero(); 4]; 4];
                    for (i, row) in mm.iter_mut().enumerate() {
                        for (j, x) in row.iter_mut().enumerate() {
                            let off = (i * 4 + j) * xi_stride + co * t_all + tile0;
                            // Safety: off + n <= len of m (same bound as the input transform).
                            *x = unsafe { s.load_partial(m.add(off), n) };
                        }
                    }
                    // s = A^T m (rows), y = s A (columns).
                    let mut sr = [[s.zero(); 4]; 2];
                    for c in 0..4 {
                        sr[0][c] = s.add(s.add(mm[0][c], mm[1][c]), mm[2][c]);
                        sr[1][c] = s.sub(s.sub(mm[1][c], mm[2][c]), mm[3][c]);
                    }
                    for (i, r) in sr.iter().enumerate() {
                        let y = 2 * (g.ty0 + ty) + i;
                        if y >= h {
                            break;
                        }
                        let y0 = s.add(s.add(s.add(r[0], r[1]), r[2]), bv);
                        let y1 = s.add(s.sub(s.sub(r[1], r[2]), r[3]), bv);
                        let (lo, hi) = s.interleave(y0, y1);
                        // Output columns 2tx .. 2tx + 2n, clipped to w.
                        let x0 = 2 * tx;
                        let cols = (2 * n).min(w - x0);
                        let n_lo = cols.min(l);
                        let n_hi = cols - n_lo;
                        let o = (co * h + y) * w + x0;
                        for (part, cnt, val) in [(0, n_lo, lo), (l, n_hi, hi)] {
                            if cnt == 0 {
                                continue;
                            }
                            let mut val = val;
                            // Safety: o + part + cnt <= (co * h + y) * w + w <= c_out * h * w,
                            // the checked length of out and of the residual; row y belongs to
                            // this band (the `band_conv` contract).
                            unsafe {
                                if let Some(res) = self.residual {
                                    val = s.add(val, s.load_partial(res.as_ptr().add(o + part), cnt));
                                }
                                if self.relu {
                                    val = math::relu(s, val);
                                }
                                s.store_partial(out.add(o + part), cnt, val);
                            }
                        }
                    }
                    tx += n;
                }
            }
        }
    }
}
