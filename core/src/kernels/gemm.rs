//! Blocked GEMM with packed B panels, in-place or pre-packed A and a fused epilogue.
//!
//! Loop nest (per thread, over its share of the output):
//!
//! ```text
//! for jc in N step NC            // B block columns (NC narrowed so rows x NC of C fit in L2)
//!   for pc in K step kc          // equal K blocks; C accumulates across blocks, epilogue last
//!     pack B[pc.., jc..] into panels of NR = NV * LANES columns (last one LANES-rounded),
//!       unless B was pre-packed (weights on the B side, transposed convolution)
//!     for ir in M step MR        // A micro-panel (MR rows x kc) stays in L1 ...
//!       for each B panel         // ... while it meets the B block (kc x NC, in L2);
//!                                // panel-outer instead when B is pre-packed weights
//!         micro-kernel: MR x NR accumulators, one broadcast of A and NV loads of B per k
//! ```
//!
//! Edge tiles run the instantiation for their exact row count (1..=MR) and panel width
//! (1..=NV vectors); columns past `n` in the last panel are zero in the packed panel, computed
//! and not stored (masked stores). Pre-packed operands are laid out K block by K block, so the
//! weights are read as one sequential stream.

use super::par::SendPtr;
use super::{check_len, Act, AlignedBuf, Ctx, Epilogue, Narrow, Scratch};
use crate::error::{expect_alloc, try_vec, Result};
use alloc::vec::Vec;

use crate::simd::{self, math, Isa, Simd, SimdOp, Widen};

/// Block sizes and micro-kernel shape of one ISA.
pub(crate) trait Kernel: Simd + Widen {
    /// Rows of the micro-kernel (at most 8).
    const MR: usize;
    /// Vectors per row of the micro-kernel (NR = NV * LANES; at most 3).
    const NV: usize;
    /// K block.
    const KC: usize;
    /// N block (a multiple of NR).
    const NC: usize;
    /// `{isa}-gemm-f32-{MR}x{NR}`.
    const NAME: &'static str;

    /// Runs one micro-tile of `t.rows` rows whose B panel is `nv` vectors wide.
    ///
    /// # Safety
    /// `t` must satisfy the contract documented on [`Tile`], with `1 <= t.rows <= MR` and
    /// `1 <= nv <= NV`, `t.cols <= nv * LANES`.
    unsafe fn tile(self, nv: usize, t: &Tile);
}

macro_rules! kernel {
    ($token:ty, $mr:literal, $nv:literal, $kc:literal, $nc_panels:literal, $name:literal) => {
        impl Kernel for $token {
            const MR: usize = $mr;
            const NV: usize = $nv;
            const KC: usize = $kc;
            const NC: usize = $nc_panels * $nv * <$token as Simd>::LANES;
            const NAME: &'static str = $name;

            #[inline]
            unsafe fn tile(self, nv: usize, t: &Tile) {
                // Safety: forwarded contract (see `run_tile`).
                unsafe { run_tile::<Self, $mr, $nv>(self, nv, t) }
            }
        }
    };
}

kernel!(simd::Generic, 4, 2, 256, 16, "generic-gemm-f32-4x8");
#[cfg(target_arch = "x86_64")]
kernel!(simd::Avx2, 6, 2, 256, 48, "avx2-gemm-f32-6x16");
#[cfg(target_arch = "x86_64")]
kernel!(simd::Avx512, 8, 3, 256, 20, "avx512-gemm-f32-8x48");
#[cfg(target_arch = "aarch64")]
kernel!(simd::Neon, 8, 3, 256, 32, "neon-gemm-f32-8x12");
#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
kernel!(simd::Simd128, 4, 2, 256, 32, "simd128-gemm-f32-4x8");

pub(crate) fn kernel_name(isa: Isa) -> &'static str {
    match isa {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => <simd::Avx512 as Kernel>::NAME,
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => <simd::Avx2 as Kernel>::NAME,
        #[cfg(target_arch = "aarch64")]
        Isa::Neon => <simd::Neon as Kernel>::NAME,
        #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
        Isa::Simd128 => <simd::Simd128 as Kernel>::NAME,
        _ => <simd::Generic as Kernel>::NAME,
    }
}

/// The K block actually used for a depth of `k` with a nominal block of `kc`: equal blocks
/// (a short last block would cost a full pass over C for little work). Packed operands are laid
/// out block by block with this size, so packing and the driver must agree on it.
pub(crate) fn k_block(kc: usize, k: usize) -> usize {
    k.div_ceil(k.div_ceil(kc).max(1)).max(1)
}

/// Calls `f` with the [`Kernel`] token for `isa` (generic when `isa` is unavailable).
macro_rules! with_kernel {
    ($isa:expr, |$s:ident| $body:expr) => {{
        #[allow(unreachable_patterns)]
        match $isa {
            #[cfg(target_arch = "x86_64")]
            $crate::simd::Isa::Avx512 if <$crate::simd::Avx512 as $crate::simd::Simd>::try_new().is_some() => {
                let $s = <$crate::simd::Avx512 as $crate::simd::Simd>::try_new().unwrap();
                $body
            }
            #[cfg(target_arch = "x86_64")]
            $crate::simd::Isa::Avx2 if <$crate::simd::Avx2 as $crate::simd::Simd>::try_new().is_some() => {
                let $s = <$crate::simd::Avx2 as $crate::simd::Simd>::try_new().unwrap();
                $body
            }
            #[cfg(target_arch = "aarch64")]
            $crate::simd::Isa::Neon if <$crate::simd::Neon as $crate::simd::Simd>::try_new().is_some() => {
                let $s = <$crate::simd::Neon as $crate::simd::Simd>::try_new().unwrap();
                $body
            }
            #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
            $crate::simd::Isa::Simd128 => {
                let $s = <$crate::simd::Simd128 as $crate::simd::Simd>::try_new().unwrap();
                $body
            }
            _ => {
                let $s = $crate::simd::Generic::new();
                $body
            }
        }
    }};
}
pub(crate) use with_kernel;

/// The epilogue as raw pointers (already offset to the tile's first row / element).
#[derive(Clone, Copy)]
pub(crate) struct EpiRaw {
    /// `bias[row]` for the tile's rows, or null.
    pub bias: *const f32,
    /// Residual at the tile's first element (row stride `ldr`), or null.
    pub res: *const f32,
    pub ldr: usize,
    pub act: Act,
}

/// One micro-tile of work.
///
/// Contract (checked by the driver, relied on by the kernel):
/// * `a + r * a_rs + p * a_ks` is readable for `r < rows`, `p < kc`; `1 <= rows`.
/// * `b` is a packed panel of `kc` rows of `nv * LANES` floats.
/// * `c + r * ldc + j` is readable and writable for `r < rows`, `j < cols`, and no other thread
///   accesses those elements during the call; `1 <= cols`.
/// * when `epi` is set, `epi.bias + r` is readable for `r < rows` (if not null) and
///   `epi.res + r * epi.ldr + j` for `r < rows`, `j < cols` (if not null).
pub(crate) struct Tile {
    pub kc: usize,
    pub a: *const f32,
    /// Distance between rows of A (`lda` in place, 1 when packed).
    pub a_rs: usize,
    /// Distance between consecutive k of A (1 in place, the panel height when packed).
    pub a_ks: usize,
    pub rows: usize,
    pub b: *const f32,
    pub c: *mut f32,
    pub ldc: usize,
    pub cols: usize,
    /// Add the existing C (K blocks after the first).
    pub load_c: bool,
    /// Apply bias / residual / activation (last K block).
    pub epi: Option<EpiRaw>,
}

/// Dispatches a tile to the instantiation for its row count and panel width (every
/// `rows <= MR`, `nv <= NV` has its own, so edge tiles do no wasted work).
///
/// # Safety
/// As [`Kernel::tile`].
#[inline(always)]
unsafe fn run_tile<S: Simd, const MR: usize, const NV: usize>(s: S, nv: usize, t: &Tile) {
    macro_rules! by_rows {
        ($nv:expr) => {
            match t.rows {
                1 => s.vectorize(TileOp::<1, { $nv }>(t)),
                2 if MR > 2 => s.vectorize(TileOp::<2, { $nv }>(t)),
                3 if MR > 3 => s.vectorize(TileOp::<3, { $nv }>(t)),
                4 if MR > 4 => s.vectorize(TileOp::<4, { $nv }>(t)),
                5 if MR > 5 => s.vectorize(TileOp::<5, { $nv }>(t)),
                6 if MR > 6 => s.vectorize(TileOp::<6, { $nv }>(t)),
                7 if MR > 7 => s.vectorize(TileOp::<7, { $nv }>(t)),
                _ => s.vectorize(TileOp::<MR, { $nv }>(t)),
            }
        };
    }
    match nv {
        1 => by_rows!(1),
        2 if NV > 2 => by_rows!(2),
        _ => by_rows!(NV),
    }
}

/// A tile bound to a micro-kernel shape. Only built by [`run_tile`], whose caller guarantees the
/// [`Tile`] contract with `t.rows == MR`.
struct TileOp<'a, const MR: usize, const NV: usize>(&'a Tile);

impl<const MR: usize, const NV: usize> SimdOp for TileOp<'_, MR, NV> {
    type Output = ();

    #[inline(always)]
    fn eval<S: Simd>(self, s: S) {
        // Safety: `TileOp` is only constructed in `run_tile`, whose caller guarantees the `Tile`
        // contract; `run_tile` picks MR == rows (MR <= rows for the last arm only when
        // rows == MR of the kernel).
        unsafe { micro_kernel::<S, MR, NV>(s, self.0) }
    }
}

/// How far ahead (in floats of the B stream; A scaled to the same number of k steps) the
/// micro-kernel prefetches.
const PREFETCH_FLOATS: usize = 1280;

/// Largest accumulator tile in floats (MR <= 8, NV <= 3, LANES <= 16).
pub(super) const ACC_MAX: usize = 8 * 3 * 16;

/// # Safety
/// The [`Tile`] contract with `t.rows == MR`, `t.cols <= NV * S::LANES`.
#[inline(always)]
unsafe fn micro_kernel<S: Simd, const MR: usize, const NV: usize>(s: S, t: &Tile) {
    let l = S::LANES;
    let mut acc = [[s.zero(); NV]; MR];
    let mut a_off = [0usize; MR];
    for (r, off) in a_off.iter_mut().enumerate() {
        *off = r * t.a_rs;
    }
    let mut a = t.a;
    let mut b = t.b;
    // Software prefetch a little over a page ahead in both operand streams: pre-packed weights
    // come from memory in one sequential stream, and the hardware prefetcher stops at page
    // boundaries. (A hint only; the addresses may run past the operands.)
    let (pf_a, pf_b) = (PREFETCH_FLOATS / MR.max(1) * t.a_ks, PREFETCH_FLOATS);
    for _ in 0..t.kc {
        s.prefetch(b.wrapping_add(pf_b));
        s.prefetch(a.wrapping_add(pf_a));
        // Safety: `b` walks the packed panel (kc rows of NV * LANES floats) and `a + off` the
        // rows of A (`p < kc`), both readable by the contract.
        unsafe {
            let mut bv = [s.zero(); NV];
            for (j, v) in bv.iter_mut().enumerate() {
                *v = s.load(b.add(j * l));
            }
            for r in 0..MR {
                let av = s.broadcast(a.add(a_off[r]));
                for j in 0..NV {
                    acc[r][j] = s.fma(av, bv[j], acc[r][j]);
                }
            }
            a = a.add(t.a_ks);
            b = b.add(NV * l);
        }
    }
    // Spill the accumulators (constant indices keep them in registers above) and store them
    // with one loop that is not unrolled per instantiation.
    let mut buf = core::mem::MaybeUninit::<[f32; ACC_MAX]>::uninit();
    let bp = buf.as_mut_ptr() as *mut f32;
    debug_assert!(MR * NV * l <= ACC_MAX);
    for (r, row) in acc.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            // Safety: (r * NV + j) * l + l <= MR * NV * l <= ACC_MAX.
            unsafe { s.store(bp.add((r * NV + j) * l), *v) };
        }
    }
    // Safety: the MR x (NV * l) values were written just above (the `Tile` contract holds).
    unsafe { store_acc::<S, MR, NV>(s, t, bp) }
}

/// Stores the spilled `MR x (NV * LANES)` accumulators at `bp` (row stride `NV * LANES`) to C,
/// with the epilogue: the store of every micro-kernel (f32 here, bf16 in `bf16.rs`).
///
/// # Safety
/// The [`Tile`] contract with `t.rows == MR`, `t.cols <= NV * S::LANES`; `bp` holds the
/// `MR x (NV * LANES)` accumulators.
#[inline(always)]
pub(super) unsafe fn store_acc<S: Simd, const MR: usize, const NV: usize>(s: S, t: &Tile, bp: *const f32) {
    let l = S::LANES;
    // Full tiles with no transcendental activation (the bulk of the work): a lean unrolled
    // store with the same operations, in the same order, as `store_tile`.
    let simple_act = t.epi.is_none_or(|e| matches!(e.act, Act::None | Act::Relu));
    if t.cols == NV * l && simple_act {
        for r in 0..MR {
            // Safety: full tile: rows r < MR = t.rows and columns < NV * l = t.cols are in C,
            // the residual and the bias (contract); `bp` holds MR x NV vectors (caller).
            unsafe {
                let crow = t.c.add(r * t.ldc);
                let bias = match t.epi {
                    Some(e) if !e.bias.is_null() => Some(s.splat(*e.bias.add(r))),
                    _ => None,
                };
                for j in 0..NV {
                    let p = crow.add(j * l);
                    let mut v = s.load(bp.add((r * NV + j) * l));
                    if t.load_c {
                        v = s.add(s.load(p), v);
                    }
                    if let Some(e) = t.epi {
                        if let Some(bv) = bias {
                            v = s.add(v, bv);
                        }
                        if !e.res.is_null() {
                            v = s.add(v, s.load(e.res.add(r * e.ldr + j * l)));
                        }
                        if e.act == Act::Relu {
                            v = math::relu(s, v);
                        }
                    }
                    s.store(p, v);
                }
            }
        }
        return;
    }
    // Safety: the caller's MR x (NV * l) values; stores stay inside rows < t.rows, columns <
    // t.cols (contract).
    unsafe { store_tile(s, t, bp, NV * l) }
}

/// Writes the accumulators in `acc` (row stride `ld`) to C, adding the previous C and/or
/// applying the epilogue.
///
/// # Safety
/// The [`Tile`] contract; `acc` holds `t.rows` rows of at least `t.cols` floats.
#[inline(always)]
pub(super) unsafe fn store_tile<S: Simd>(s: S, t: &Tile, acc: *const f32, ld: usize) {
    let l = S::LANES;
    for r in 0..t.rows {
        // Safety: r < rows, so row r of C / the residual / bias are in bounds (contract).
        unsafe {
            let crow = t.c.add(r * t.ldc);
            let arow = acc.add(r * ld);
            let bias = match t.epi {
                Some(e) if !e.bias.is_null() => Some(s.splat(*e.bias.add(r))),
                _ => None,
            };
            let mut col = 0;
            while col < t.cols {
                let n = (t.cols - col).min(l);
                let full = n == l;
                let load = |p: *const f32| if full { s.load(p) } else { s.load_partial(p, n) };
                let p = crow.add(col);
                let mut v = s.load(arow.add(col));
                if t.load_c {
                    v = s.add(load(p), v);
                }
                if let Some(e) = t.epi {
                    if let Some(bv) = bias {
                        v = s.add(v, bv);
                    }
                    if !e.res.is_null() {
                        v = s.add(v, load(e.res.add(r * e.ldr + col)));
                    }
                    v = apply_act(s, e.act, v);
                }
                if full {
                    s.store(p, v);
                } else {
                    s.store_partial(p, n, v);
                }
                col += n;
            }
        }
    }
}

#[inline(always)]
pub(crate) fn apply_act<S: Simd>(s: S, act: Act, v: S::F32) -> S::F32 {
    match act {
        Act::None => v,
        Act::Relu => math::relu(s, v),
        Act::Tanh => math::tanh(s, v),
        Act::Sigmoid => math::sigmoid(s, v),
    }
}

/// Where A comes from.
#[derive(Clone, Copy)]
pub(crate) enum ASrc {
    /// Row-major, rows `lda` apart.
    Direct { ptr: *const f32, lda: usize },
    /// Packed by [`pack_a`] (or an equivalent): K blocks of [`k_block`] rows one after the
    /// other; inside a block starting at `pc` of `kc` rows, panel `q` of `mr` rows (`mr <=` the
    /// kernel's MR) is `kc x mr` (k-major) at `pc * m_pad + q * kc * mr`, `m_pad` = `m` rounded
    /// up to `mr`; rows past `m` are zero.
    Packed { ptr: *const f32, mr: usize },
    /// Row-major in a narrow storage type ([`Narrow`]), rows `lda` elements apart: the driver
    /// widens the `rows x kc` block of each A micro-panel into the worker's packing buffer
    /// (row stride `kc`) when it reaches it, then runs it like [`ASrc::Direct`].
    Narrow { ptr: *const u8, lda: usize, kind: NarrowKind },
}

/// Element type of an [`ASrc::Narrow`].
#[derive(Clone, Copy)]
pub(crate) enum NarrowKind {
    /// IEEE binary16 bit patterns (`u16`).
    F16,
    /// bfloat16 bit patterns (`u16`).
    Bf16,
    /// `i8` with one f32 scale per row of A (`scale[row]`, indexed from row 0 of the problem).
    I8 { scale: *const f32 },
}

impl ASrc {
    /// A narrow matrix as an A operand with rows `lda` elements apart.
    pub(crate) fn narrow(a: Narrow<'_>, lda: usize) -> ASrc {
        let (ptr, kind) = match a {
            Narrow::F16(v) => (v.as_ptr() as *const u8, NarrowKind::F16),
            Narrow::Bf16(v) => (v.as_ptr() as *const u8, NarrowKind::Bf16),
            Narrow::I8 { values, scales } => (values.as_ptr() as *const u8, NarrowKind::I8 { scale: scales.as_ptr() }),
        };
        ASrc::Narrow { ptr, lda, kind }
    }
}

/// Widens rows `r0..r0 + rows`, columns `p0..p0 + kc` of a narrow A (`ptr`, rows `lda` apart)
/// into `dst` (row-major, row stride `kc`).
///
/// # Safety
/// `ptr` must hold those elements of `kind`'s type (and, for int8, `scale` the rows' scales);
/// `dst` must be writable for `rows * kc` floats and not overlap A.
#[inline(always)]
unsafe fn widen_a<S: Widen>(s: S, ptr: *const u8, lda: usize, kind: NarrowKind, (r0, rows): (usize, usize), (p0, kc): (usize, usize), dst: *mut f32) {
    for r in 0..rows {
        let at = (r0 + r) * lda + p0;
        // Safety: `dst` holds rows x kc floats (caller); row r's kc elements start at `at`
        // elements into A and are readable (caller), in the element size of `kind`.
        unsafe {
            let d = core::slice::from_raw_parts_mut(dst.add(r * kc), kc);
            match kind {
                NarrowKind::F16 => s.widen_f16(core::slice::from_raw_parts((ptr as *const u16).add(at), kc), d),
                NarrowKind::Bf16 => s.widen_bf16(core::slice::from_raw_parts((ptr as *const u16).add(at), kc), d),
                NarrowKind::I8 { scale } => s.widen_i8(core::slice::from_raw_parts((ptr as *const i8).add(at), kc), *scale.add(r0 + r), d),
            }
        }
    }
}

/// Where the rows of B come from.
#[derive(Clone, Copy)]
pub(crate) enum BSrc {
    /// Row `p` at `ptr + p * ldb`.
    Dense { ptr: *const f32, ldb: usize },
    /// Implicit im2col on a phase grid: element `(p, j)` at `base + offs[p] + (j / ow) * wq +
    /// j % ow` (`wq >= ow`).
    Im2col { base: *const f32, offs: *const usize, ow: usize, wq: usize },
    /// Already packed by [`pack_b`] for the kernel that runs (no packing per call): K blocks
    /// one after the other; inside a block starting at `pc` of `kc` rows, panel `q` is `kc x w_q`
    /// at `pc * n_pad + q * kc * NR` (`w_q` = NR but the last, rounded up to the lane count;
    /// `n_pad` = the sum of the widths).
    Prepacked { ptr: *const f32 },
}

impl BSrc {
    /// Start of row `p` (for `Im2col`: of its grid; add the grid position of a column).
    ///
    /// # Safety
    /// `p < k` for the `k` the source was validated for; not for `Prepacked`.
    #[inline(always)]
    unsafe fn row(self, p: usize) -> *const f32 {
        // Safety: forwarded: p is a valid row index, so the offset is in bounds.
        unsafe {
            match self {
                BSrc::Dense { ptr, ldb } => ptr.add(p * ldb),
                BSrc::Im2col { base, offs, .. } => base.add(*offs.add(p)),
                BSrc::Prepacked { .. } => unreachable!("prepacked B has no rows"),
            }
        }
    }
}

/// Packs `B[p0..p0+kc, j0..j0+nc]` into panels of `nr` columns (the last one rounded up to the
/// lane count, padding zero). Panel `q` starts at `dst + q * kc * nr`.
struct PackB {
    src: BSrc,
    p0: usize,
    kc: usize,
    j0: usize,
    nc: usize,
    nr: usize,
    dst: *mut f32,
}

impl SimdOp for PackB {
    type Output = ();

    #[inline(always)]
    fn eval<S: Simd>(self, s: S) {
        let l = S::LANES;
        let mut q = 0;
        while q * self.nr < self.nc {
            let w = (self.nc - q * self.nr).min(self.nr);
            let pw = w.div_ceil(l) * l;
            let full = w / l;
            let rem = w - full * l;
            let j0 = self.j0 + q * self.nr;
            if let BSrc::Im2col { ow, wq, .. } = self.src {
                if ow != wq {
                    // Safety: as below; every run stays inside one output row of the grid.
                    unsafe { self.pack_runs(s, q, j0, w, pw, ow, wq) };
                    q += 1;
                    continue;
                }
            }
            // Safety: the driver sized `dst` for the whole block and validated B for rows
            // p0..p0+kc and columns j0..j0+nc; reads stop at column j0 + nc (for a grid with
            // wq == ow the columns are contiguous).
            unsafe {
                let mut d = self.dst.add(q * self.kc * self.nr);
                for p in 0..self.kc {
                    let src = self.src.row(self.p0 + p).add(j0);
                    for v in 0..full {
                        s.store(d.add(v * l), s.load(src.add(v * l)));
                    }
                    if rem > 0 {
                        s.store(d.add(full * l), s.load_partial(src.add(full * l), rem));
                    }
                    d = d.add(pw);
                }
            }
            q += 1;
        }
    }
}

/// Width of `n` columns in packed panels (NR each, the last rounded up to the lanes).
fn padded_n(n: usize, nr: usize, l: usize) -> usize {
    (n / nr) * nr + (n % nr).div_ceil(l) * l
}

impl PackB {
    /// Packs panel `q` (columns `j0..j0 + w`, width `pw`) of an im2col source whose columns
    /// wrap every `ow` onto grid rows `wq` apart: one copy per (row, output-row run).
    ///
    /// # Safety
    /// As for [`PackB::eval`].
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    unsafe fn pack_runs<S: Simd>(&self, s: S, q: usize, j0: usize, w: usize, pw: usize, ow: usize, wq: usize) {
        let l = S::LANES;
        // (first column in the panel, grid offset, length); at most 48 / 1 + 1 runs.
        let mut runs = [(0usize, 0usize, 0usize); 64];
        let mut nruns = 0;
        let mut j = j0;
        while j < j0 + w {
            let (oy, ox) = (j / ow, j % ow);
            let len = (ow - ox).min(j0 + w - j);
            runs[nruns] = (j - j0, oy * wq + ox, len);
            nruns += 1;
            j += len;
        }
        // Safety: the caller's contract; runs cover columns j0..j0+w of the panel.
        unsafe {
            let mut d = self.dst.add(q * self.kc * self.nr);
            for p in 0..self.kc {
                let src = self.src.row(self.p0 + p);
                if pw > w {
                    s.store(d.add(pw - l), s.zero());
                }
                for &(c0, off, len) in &runs[..nruns] {
                    let mut c = 0;
                    while c < len {
                        let n = (len - c).min(l);
                        let v = s.load_partial(src.add(off + c), n);
                        s.store_partial(d.add(c0 + c), n, v);
                        c += n;
                    }
                }
                d = d.add(pw);
            }
        }
    }
}

/// Floats [`pack_b`] writes for a `k x n` B with the kernel of `isa`.
pub(crate) fn packed_b_len(isa: Isa, k: usize, n: usize) -> usize {
    let (l, nr, _) = with_kernel!(isa, |s| lanes_nr(s));
    k * padded_n(n, nr, l)
}

/// Packs all of B (`k x n`, element `(p, j)` = `get(p, j)`) for the kernel of `isa` in the
/// [`BSrc::Prepacked`] layout. `dst` holds [`packed_b_len`] floats.
pub(crate) fn pack_b(isa: Isa, k: usize, n: usize, get: impl Fn(usize, usize) -> f32, dst: &mut [f32]) {
    let (l, nr, kc_nom) = with_kernel!(isa, |s| lanes_nr(s));
    let npad = padded_n(n, nr, l);
    let kc = k_block(kc_nom, k);
    let mut pc = 0;
    while pc < k {
        let kcb = kc.min(k - pc);
        let mut q = 0;
        while q * nr < n {
            let w = (n - q * nr).min(nr);
            let pw = w.div_ceil(l) * l;
            let base = pc * npad + q * kcb * nr;
            let panel = &mut dst[base..base + kcb * pw];
            for p in 0..kcb {
                for c in 0..pw {
                    panel[p * pw + c] = if c < w { get(pc + p, q * nr + c) } else { 0.0 };
                }
            }
            q += 1;
        }
        pc += kcb;
    }
}

fn lanes_nr<S: Kernel>(_: S) -> (usize, usize, usize) {
    (S::LANES, S::NV * S::LANES, S::KC)
}

/// The slice checks every packed GEMM makes before it touches memory (`m, n > 0`): strides at
/// least `n`, and B, C, bias and residual long enough for their shapes. Panics with `what` in the
/// message otherwise.
pub(super) fn check_operands(what: &str, (m, n, k): (usize, usize, usize), b_len: usize, ldb: usize, c_len: usize, ldc: usize, epi: &Epilogue) {
    assert!(ldb >= n, "tmnet-lite {what}: ldb ({ldb}) < n ({n})");
    assert!(ldc >= n, "tmnet-lite {what}: ldc ({ldc}) < n ({n})");
    if k > 0 {
        check_len("b", b_len, (k - 1) * ldb + n);
    }
    check_len("c", c_len, (m - 1) * ldc + n);
    if let Some(bias) = epi.bias {
        check_len("bias", bias.len(), m);
    }
    if let Some(r) = epi.residual {
        check_len("residual", r.len(), (m - 1) * ldc + n);
    }
}

/// Everything the blocked driver needs, validated, as raw parts.
#[derive(Clone, Copy)]
pub(crate) struct GemmArgs {
    pub m: usize,
    pub n: usize,
    pub k: usize,
    pub a: ASrc,
    pub b: BSrc,
    pub c: *mut f32,
    pub ldc: usize,
    pub bias: *const f32,
    pub res: *const f32,
    pub act: Act,
}

impl GemmArgs {
    /// Rows per A panel.
    fn mr<S: Kernel>(&self) -> usize {
        match self.a {
            ASrc::Direct { .. } | ASrc::Narrow { .. } => S::MR,
            ASrc::Packed { mr, .. } => mr,
        }
    }
}

/// Floats of C one N block may cover when K takes several blocks (1 MB, half a typical L2).
pub(super) const C_BLOCK_FLOATS: usize = 256 * 1024;

/// The block sizes of [`gemm_block`] for one part, and the floats it takes from its packing buffer.
struct BlockPlan {
    kc_max: usize,
    nc_max: usize,
    /// The packed B block (0 when B is prepacked).
    b_len: usize,
    /// One widened A micro-panel (narrow A only).
    a_len: usize,
}

fn block_plan<S: Kernel>(g: &GemmArgs, (m0, m1): (usize, usize), (n0, n1): (usize, usize)) -> BlockPlan {
    let nr = S::NV * S::LANES;
    let mr = g.mr::<S>();
    let kc_max = k_block(S::KC, g.k);
    // Narrow the N block when there are many rows, so that the C block (rows x NC) stays in L2
    // between K blocks instead of going out to memory and back once per K block.
    let nc_fit = (C_BLOCK_FLOATS / (m1 - m0).max(1)) / nr * nr;
    let nc_max = S::NC.min(nc_fit.max(nr)).min((n1 - n0).div_ceil(nr) * nr);
    // The packed B block, then (narrow A only) one widened A micro-panel of mr x kc.
    let b_len = if matches!(g.b, BSrc::Prepacked { .. }) { 0 } else { kc_max * nc_max };
    let a_len = if matches!(g.a, ASrc::Narrow { .. }) { mr * kc_max } else { 0 };
    BlockPlan { kc_max, nc_max, b_len, a_len }
}

/// Floats [`gemm_part`] takes from its packing buffer for `rows x cols` of `g` on the kernel of
/// `isa` (what the caller reserves before handing the part to a worker).
pub(crate) fn part_pack_len(isa: Isa, g: &GemmArgs, rows: (usize, usize), cols: (usize, usize)) -> usize {
    fn len<S: Kernel>(_: S, g: &GemmArgs, rows: (usize, usize), cols: (usize, usize)) -> usize {
        let p = block_plan::<S>(g, rows, cols);
        p.b_len + p.a_len
    }
    if rows.1 <= rows.0 || cols.1 <= cols.0 {
        return 0;
    }
    with_kernel!(isa, |s| len(s, g, rows, cols))
}

/// Runs the blocked loop nest on rows `m0..m1` (`m0` a multiple of the panel height) and
/// columns `n0..n1` (`n0` a multiple of NR).
///
/// # Safety
/// `g` must describe valid memory for the full `m x n x k` problem, and no other thread may
/// access the rows/columns given here.
unsafe fn gemm_block<S: Kernel>(
    s: S,
    buf: &mut AlignedBuf,
    g: &GemmArgs,
    (m0, m1): (usize, usize),
    (n0, n1): (usize, usize),
) {
    let l = S::LANES;
    let nr = S::NV * l;
    let mr = g.mr::<S>();
    let BlockPlan { kc_max, nc_max, b_len, a_len } = block_plan::<S>(g, (m0, m1), (n0, n1));
    let prepacked = matches!(g.b, BSrc::Prepacked { .. });
    let m_pad = g.m.div_ceil(mr) * mr;
    let n_pad = padded_n(g.n, nr, l);
    // The packed B block, then (narrow A only) one widened A micro-panel of mr x kc (reserved by
    // `run_parts` or `gemm_part`'s caller, so `get` does not allocate).
    let (pack, wide) = if b_len + a_len == 0 {
        (core::ptr::null_mut(), core::ptr::null_mut())
    } else {
        let all = buf.get(b_len + a_len).as_mut_ptr();
        // Safety: `all` holds b_len + a_len floats.
        (if prepacked { core::ptr::null_mut() } else { all }, unsafe { all.add(b_len) })
    };
    let mut jc = n0;
    while jc < n1 {
        let nc = nc_max.min(n1 - jc);
        let mut pc = 0;
        loop {
            let kc = kc_max.min(g.k - pc);
            let first = pc == 0;
            let last = pc + kc >= g.k;
            if !prepacked {
                s.vectorize(PackB { src: g.b, p0: pc, kc, j0: jc, nc, nr, dst: pack });
            }
            // Weights in A (packed or not): each A panel stays in L1 while it meets every B
            // panel of the block (ir outer). Weights prepacked in B: each B panel stays in L1
            // while it meets every A panel (panel outer), so the weight stream is read once,
            // evenly, in memory order.
            let (n_ir, n_q) = ((m1 - m0).div_ceil(mr), nc.div_ceil(nr));
            let (outer, inner) = if prepacked { (n_q, n_ir) } else { (n_ir, n_q) };
            // The A micro-panel now widened in `wide` (narrow A), for this K block.
            let mut widened = usize::MAX;
            for o in 0..outer {
                for i in 0..inner {
                    let (iq, q) = if prepacked { (i, o) } else { (o, i) };
                    let ir = m0 + iq * mr;
                    let rows = mr.min(m1 - ir);
                    let j = q * nr;
                    let cols = nr.min(nc - j);
                    let nv = cols.div_ceil(l);
                    // Safety: all offsets stay inside the validated problem: rows ir..ir+rows
                    // < m1, columns jc+j..jc+j+cols <= n1, k-range pc..pc+kc <= k; packed
                    // operands hold every panel of every K block (see `ASrc` / `BSrc`); `wide`
                    // holds mr x kc_max floats of this worker's buffer (narrow A).
                    unsafe {
                        let (a, a_rs, a_ks) = match g.a {
                            ASrc::Direct { ptr, lda } => (ptr.add(ir * lda + pc), lda, 1),
                            ASrc::Packed { ptr, mr } => (ptr.add(pc * m_pad + ir / mr * kc * mr), 1, mr),
                            ASrc::Narrow { ptr, lda, kind } => {
                                // Widened once per micro-panel and K block (weights in A: ir is
                                // the outer loop, so every B panel of the block reuses it).
                                if widened != ir {
                                    widen_a(s, ptr, lda, kind, (ir, rows), (pc, kc), wide);
                                    widened = ir;
                                }
                                (wide as *const f32, kc, 1)
                            }
                        };
                        let b = match g.b {
                            BSrc::Prepacked { ptr } => ptr.add(pc * n_pad + (jc + j) / nr * kc * nr),
                            _ => pack.add(q * kc * nr),
                        };
                        let epi = last.then(|| EpiRaw {
                            bias: if g.bias.is_null() { g.bias } else { g.bias.add(ir) },
                            res: if g.res.is_null() { g.res } else { g.res.add(ir * g.ldc + jc + j) },
                            ldr: g.ldc,
                            act: g.act,
                        });
                        let t = Tile {
                            kc,
                            a,
                            a_rs,
                            a_ks,
                            rows,
                            b,
                            c: g.c.add(ir * g.ldc + jc + j),
                            ldc: g.ldc,
                            cols,
                            load_c: !first,
                            epi,
                        };
                        s.tile(nv, &t);
                    }
                }
            }
            pc += kc;
            if pc >= g.k {
                break;
            }
        }
        jc += nc;
    }
}

/// How a problem is split over threads.
pub(super) enum Split {
    /// Column ranges (multiples of NR).
    N(alloc::vec::Vec<(usize, usize)>),
    /// Row ranges (multiples of MR).
    M(alloc::vec::Vec<(usize, usize)>),
}

/// Chunks `0..units` into `t` contiguous ranges of nearly equal size.
fn chunks(units: usize, t: usize) -> impl Iterator<Item = (usize, usize)> {
    (0..t).map(move |i| (i * units / t, (i + 1) * units / t)).filter(|(a, b)| b > a)
}

pub(super) fn plan_split(m: usize, n: usize, k: usize, mr: usize, nr: usize, lanes: usize, t: usize) -> Split {
    let one = || Split::N(alloc::vec![(0, n)]);
    // Below ~2 MFLOP the hand-off costs more than it saves.
    if t <= 1 || m * n * k < (1 << 20) {
        return one();
    }
    let np = n.div_ceil(nr);
    let mp = m.div_ceil(mr);
    // Work per column panel (the last one may be narrower).
    let panel_w = |q: usize| ((n - q * nr).min(nr)).div_ceil(lanes) * lanes;
    let n_cost = |ranges: &[(usize, usize)]| {
        ranges.iter().map(|&(a, b)| (a..b).map(panel_w).sum::<usize>()).max().unwrap_or(0) * m
    };
    let n_ranges: alloc::vec::Vec<_> = chunks(np, t).collect();
    let m_ranges: alloc::vec::Vec<_> = chunks(mp, t).collect();
    let nc = n_cost(&n_ranges);
    let m_cost = m_ranges.iter().map(|&(a, b)| (b - a) * mr).max().unwrap_or(0) * (0..np).map(panel_w).sum::<usize>();
    if nc <= m_cost && n_ranges.len() > 1 {
        Split::N(n_ranges.into_iter().map(|(a, b)| (a * nr, (b * nr).min(n))).collect())
    } else if m_ranges.len() > 1 {
        Split::M(m_ranges.into_iter().map(|(a, b)| (a * mr, (b * mr).min(m))).collect())
    } else {
        one()
    }
}

/// Runs a validated problem on `threads` threads. Fails only when a packing buffer cannot grow
/// (`OutOfMemory`, before any part runs).
///
/// # Safety
/// `g` must describe valid memory for the full problem.
pub(crate) unsafe fn gemm_raw(isa: Isa, threads: usize, pack: &mut Vec<AlignedBuf>, g: &GemmArgs) -> Result<()> {
    if g.m == 0 || g.n == 0 {
        return Ok(());
    }
    with_kernel!(isa, |s| {
        // Safety: forwarded contract.
        unsafe { gemm_split(s, threads, pack, g) }
    })
}

/// Rows `rows.0..rows.1` (`rows.0` a multiple of the A panel height) and columns
/// `cols.0..cols.1` (`cols.0` a multiple of NR) of a validated problem on this thread, packing
/// into `buf`: the share of one part when the caller splits the work itself. Every element is
/// computed as by [`gemm_raw`]. `buf` should hold [`part_pack_len`] floats (reserved by the
/// caller); otherwise it grows here, infallibly.
///
/// # Safety
/// `g` must describe valid memory for the full problem, and no other thread may access that
/// part of C during the call.
pub(crate) unsafe fn gemm_part(isa: Isa, buf: &mut AlignedBuf, g: &GemmArgs, rows: (usize, usize), cols: (usize, usize)) {
    if rows.1 <= rows.0 || cols.1 <= cols.0 {
        return;
    }
    with_kernel!(isa, |s| {
        // Safety: forwarded contract.
        unsafe { gemm_block(s, buf, g, rows, cols) }
    })
}

/// # Safety
/// `g` must describe valid memory for the full problem.
unsafe fn gemm_split<S: Kernel>(s: S, threads: usize, pack: &mut Vec<AlignedBuf>, g: &GemmArgs) -> Result<()> {
    let split = plan_split(g.m, g.n, g.k, g.mr::<S>(), S::NV * S::LANES, S::LANES, threads);
    let (ranges, by_n) = match split {
        Split::N(r) => (r, true),
        Split::M(r) => (r, false),
    };
    let need = |g: &GemmArgs, rows, cols| {
        let p = block_plan::<S>(g, rows, cols);
        p.b_len + p.a_len
    };
    // Safety: `gemm_block` writes only the rows/columns it is given and the parts are disjoint;
    // `g` describes the whole problem (forwarded contract).
    unsafe { run_parts(pack, g, &ranges, by_n, need, |buf, g, rows, cols| gemm_block(s, buf, g, rows, cols)) }
}

/// Runs `block` on each part of C a split gives (`ranges` along N when `by_n`, else along M),
/// part 0 on this thread and the others on the worker pool (`par`; sequentially without
/// `std`), one packing buffer per part. Shared by the f32 and the bf16 / AMX GEMMs. Each part's
/// buffer is first grown (fallibly, on this thread) to the `need(g, rows, cols)` floats its
/// block takes, so nothing allocates once the parts run; `OutOfMemory` runs none of them.
///
/// # Safety
/// `block(buf, g, rows, cols)` must be sound to run concurrently on disjoint parts of `g`'s
/// problem: it writes only C's `rows x cols` and reads the inputs.
pub(super) unsafe fn run_parts<G: Copy + GemmProblem>(
    pack: &mut Vec<AlignedBuf>,
    g: &G,
    ranges: &[(usize, usize)],
    by_n: bool,
    need: impl Fn(&G, (usize, usize), (usize, usize)) -> usize,
    block: impl Fn(&mut AlignedBuf, &G, (usize, usize), (usize, usize)) + Copy + Send + Sync,
) -> Result<()> {
    if pack.len() < ranges.len() {
        pack.resize_with(ranges.len(), AlignedBuf::default);
    }
    let (m, n) = g.mn();
    let part = |i: usize| if by_n { ((0, m), ranges[i]) } else { (ranges[i], (0, n)) };
    for (i, buf) in pack[..ranges.len()].iter_mut().enumerate() {
        let (rows, cols) = part(i);
        buf.reserve(need(g, rows, cols), "the GEMM packing buffer")?;
    }
    if ranges.len() == 1 {
        let (rows, cols) = part(0);
        block(&mut pack[0], g, rows, cols);
        return Ok(());
    }
    let gp = SendPtr(*g);
    super::par::run_mut(&mut pack[..ranges.len()], move |i, buf| {
        let (rows, cols) = part(i);
        block(buf, &gp.get(), rows, cols)
    });
    Ok(())
}

/// A GEMM problem's output shape (for [`run_parts`]).
pub(super) trait GemmProblem {
    /// Rows and columns of C.
    fn mn(&self) -> (usize, usize);
}

impl GemmProblem for GemmArgs {
    fn mn(&self) -> (usize, usize) {
        (self.m, self.n)
    }
}

/// `C[m x n] = act(A[m x k] * B[k x n] + bias + residual)`, all row-major with the given row
/// strides. See [`Epilogue`] for the epilogue; `k == 0` gives `act(bias + residual)`.
///
/// Panics when a slice is too short for its shape and stride, or a stride is below its width,
/// and when the scratch cannot grow ([`try_gemm`] returns that as an error).
#[allow(clippy::too_many_arguments)]
#[cfg_attr(not(feature = "internals"), allow(dead_code))]
pub fn gemm(
    ctx: &Ctx,
    s: &mut Scratch,
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    lda: usize,
    b: &[f32],
    ldb: usize,
    c: &mut [f32],
    ldc: usize,
    epi: Epilogue,
) {
    expect_alloc(try_gemm(ctx, s, m, n, k, a, lda, b, ldb, c, ldc, epi))
}

/// [`gemm`], with an [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory) error (and C
/// untouched) when the scratch's packing buffers cannot grow.
#[allow(clippy::too_many_arguments)]
pub fn try_gemm(
    ctx: &Ctx,
    s: &mut Scratch,
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    lda: usize,
    b: &[f32],
    ldb: usize,
    c: &mut [f32],
    ldc: usize,
    epi: Epilogue,
) -> Result<()> {
    if m == 0 || n == 0 {
        return Ok(());
    }
    assert!(lda >= k, "tmnet-lite gemm: lda ({lda}) < k ({k})");
    assert!(ldb >= n, "tmnet-lite gemm: ldb ({ldb}) < n ({n})");
    assert!(ldc >= n, "tmnet-lite gemm: ldc ({ldc}) < n ({n})");
    if k > 0 {
        check_len("a", a.len(), (m - 1) * lda + k);
        check_len("b", b.len(), (k - 1) * ldb + n);
    }
    check_len("c", c.len(), (m - 1) * ldc + n);
    if let Some(bias) = epi.bias {
        check_len("bias", bias.len(), m);
    }
    if let Some(r) = epi.residual {
        check_len("residual", r.len(), (m - 1) * ldc + n);
    }
    let g = GemmArgs {
        m,
        n,
        k,
        a: ASrc::Direct { ptr: a.as_ptr(), lda },
        b: BSrc::Dense { ptr: b.as_ptr(), ldb },
        c: c.as_mut_ptr(),
        ldc,
        bias: epi.bias.map_or(core::ptr::null(), |b| b.as_ptr()),
        res: epi.residual.map_or(core::ptr::null(), |r| r.as_ptr()),
        act: epi.act,
    };
    // Safety: every slice was checked above to cover its shape and stride; `c` is borrowed
    // mutably, so nothing else accesses it.
    unsafe { gemm_raw(ctx.isa, ctx.thread_count(), &mut s.pack, &g) }
}

/// Rows per micro-panel of the kernel that runs for `isa` (the packing unit of A).
pub(crate) fn kernel_mr(isa: Isa) -> usize {
    fn mr<S: Kernel>(_: S) -> usize {
        S::MR
    }
    with_kernel!(isa, |s| mr(s))
}

/// K block of the kernel of `isa` for depth `k` (see [`k_block`]).
pub(crate) fn kernel_kc(isa: Isa, k: usize) -> usize {
    k_block(with_kernel!(isa, |s| lanes_nr(s)).2, k)
}

/// Packs row-major `a` (`m x k`, rows `lda` apart) into the [`ASrc::Packed`] layout with panels
/// of `mr` rows and K blocks of `kc` (from [`kernel_kc`]), zero-filling rows past `m`; `dst`
/// holds `ceil(m / mr) * mr * k` floats.
pub(crate) fn pack_a(mr: usize, kc: usize, m: usize, k: usize, a: &[f32], lda: usize, dst: &mut [f32]) {
    let m_pad = m.div_ceil(mr) * mr;
    let mut pc = 0;
    while pc < k {
        let kcb = kc.min(k - pc);
        for q in 0..m.div_ceil(mr) {
            let base = pc * m_pad + q * kcb * mr;
            let panel = &mut dst[base..base + kcb * mr];
            for r in 0..mr {
                let row = q * mr + r;
                if row < m {
                    let src = &a[row * lda + pc..row * lda + pc + kcb];
                    for (p, &v) in src.iter().enumerate() {
                        panel[p * mr + r] = v;
                    }
                } else {
                    for p in 0..kcb {
                        panel[p * mr + r] = 0.0;
                    }
                }
            }
        }
        pc += kcb;
    }
}

/// An `m x k` matrix (typically layer weights) packed once into the layout the micro-kernel of
/// one ISA reads, for repeated [`gemm_packed`] calls.
#[derive(Clone, Debug)]
pub struct PackedMatrix {
    isa: Isa,
    mr: usize,
    m: usize,
    k: usize,
    data: Vec<f32>,
}

impl PackedMatrix {
    /// Packs row-major `a` (`m x k`, row stride `lda`) for the kernel of `isa` (an unavailable
    /// ISA packs for the generic kernel). Panics when `a` is too short or `lda < k`, and when the
    /// packed matrix cannot be allocated ([`PackedMatrix::try_new`] returns that as an error).
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn new(isa: Isa, m: usize, k: usize, a: &[f32], lda: usize) -> Self {
        expect_alloc(Self::try_new(isa, m, k, a, lda))
    }

    /// [`PackedMatrix::new`], with an [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory)
    /// error when the packed matrix cannot be allocated.
    pub fn try_new(isa: Isa, m: usize, k: usize, a: &[f32], lda: usize) -> Result<Self> {
        let isa = super::effective(isa);
        assert!(lda >= k, "tmnet-lite PackedMatrix: lda ({lda}) < k ({k})");
        if m > 0 && k > 0 {
            check_len("a", a.len(), (m - 1) * lda + k);
        }
        let mr = kernel_mr(isa);
        let mut data = try_vec(m.div_ceil(mr) * mr * k, 0.0, "a packed weight matrix")?;
        pack_a(mr, kernel_kc(isa, k), m, k, a, lda, &mut data);
        Ok(PackedMatrix { isa, mr, m, k, data })
    }

    /// Rows (`m`).
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn rows(&self) -> usize {
        self.m
    }

    /// Columns (`k`).
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn cols(&self) -> usize {
        self.k
    }

    /// The ISA whose kernel the layout was made for (the one [`gemm_packed`] runs).
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// Bytes of packed data held.
    pub fn heap_bytes(&self) -> usize {
        self.data.capacity() * 4
    }

    pub(crate) fn src(&self) -> ASrc {
        ASrc::Packed { ptr: self.data.as_ptr(), mr: self.mr }
    }
}

/// [`gemm`] with a pre-packed A: `C[m x n] = act(A * B + bias + residual)`, `m x k` taken from
/// `a`. Runs on the ISA `a` was packed for (so `ctx.isa` only matters when it is the same).
///
/// Panics when a slice is too short for its shape and stride, and when the scratch cannot grow
/// ([`try_gemm_packed`] returns that as an error).
#[allow(clippy::too_many_arguments)]
#[cfg_attr(not(feature = "internals"), allow(dead_code))]
pub fn gemm_packed(
    ctx: &Ctx,
    s: &mut Scratch,
    a: &PackedMatrix,
    n: usize,
    b: &[f32],
    ldb: usize,
    c: &mut [f32],
    ldc: usize,
    epi: Epilogue,
) {
    expect_alloc(try_gemm_packed(ctx, s, a, n, b, ldb, c, ldc, epi))
}

/// [`gemm_packed`], with an [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory) error
/// (and C untouched) when the scratch's packing buffers cannot grow.
#[allow(clippy::too_many_arguments)]
pub fn try_gemm_packed(
    ctx: &Ctx,
    s: &mut Scratch,
    a: &PackedMatrix,
    n: usize,
    b: &[f32],
    ldb: usize,
    c: &mut [f32],
    ldc: usize,
    epi: Epilogue,
) -> Result<()> {
    let (m, k) = (a.m, a.k);
    if m == 0 || n == 0 {
        return Ok(());
    }
    check_operands("gemm_packed", (m, n, k), b.len(), ldb, c.len(), ldc, &epi);
    let g = GemmArgs {
        m,
        n,
        k,
        a: a.src(),
        b: BSrc::Dense { ptr: b.as_ptr(), ldb },
        c: c.as_mut_ptr(),
        ldc,
        bias: epi.bias.map_or(core::ptr::null(), |b| b.as_ptr()),
        res: epi.residual.map_or(core::ptr::null(), |r| r.as_ptr()),
        act: epi.act,
    };
    // Safety: `a` holds ceil(m / mr) panels of k x mr for its own kernel, which is the one run;
    // the other slices were checked above; `c` is exclusively borrowed.
    unsafe { gemm_raw(a.isa, ctx.thread_count(), &mut s.pack, &g) }
}

/// [`gemm`] with A (`m x k`, rows `lda` elements apart) in a narrow storage type ([`Narrow`]):
/// each `MR x kc` micro-panel of A is widened into the worker's packing buffer when the blocked
/// loop reaches it, so A is never held as f32 as a whole. The widening is exact and the loop
/// nest the same, so the result is bit for bit that of [`gemm`] on the widened matrix.
///
/// Panics when a slice is too short for its shape and stride (for int8, fewer than `m` scales),
/// or a stride is below its width, and when the scratch cannot grow ([`try_gemm_narrow`]
/// returns that as an error).
#[allow(clippy::too_many_arguments)]
#[cfg_attr(not(feature = "internals"), allow(dead_code))]
pub fn gemm_narrow(
    ctx: &Ctx,
    s: &mut Scratch,
    m: usize,
    n: usize,
    k: usize,
    a: Narrow<'_>,
    lda: usize,
    b: &[f32],
    ldb: usize,
    c: &mut [f32],
    ldc: usize,
    epi: Epilogue,
) {
    expect_alloc(try_gemm_narrow(ctx, s, m, n, k, a, lda, b, ldb, c, ldc, epi))
}

/// [`gemm_narrow`], with an [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory) error
/// (and C untouched) when the scratch's packing buffers cannot grow.
#[allow(clippy::too_many_arguments)]
#[cfg_attr(not(feature = "internals"), allow(dead_code))]
pub fn try_gemm_narrow(
    ctx: &Ctx,
    s: &mut Scratch,
    m: usize,
    n: usize,
    k: usize,
    a: Narrow<'_>,
    lda: usize,
    b: &[f32],
    ldb: usize,
    c: &mut [f32],
    ldc: usize,
    epi: Epilogue,
) -> Result<()> {
    if m == 0 || n == 0 {
        return Ok(());
    }
    assert!(lda >= k, "tmnet-lite gemm_narrow: lda ({lda}) < k ({k})");
    if k > 0 {
        check_len("a", a.len(), (m - 1) * lda + k);
    }
    if let Narrow::I8 { scales, .. } = a {
        check_len("scales", scales.len(), m);
    }
    check_operands("gemm_narrow", (m, n, k), b.len(), ldb, c.len(), ldc, &epi);
    let g = GemmArgs {
        m,
        n,
        k,
        a: ASrc::narrow(a, lda),
        b: BSrc::Dense { ptr: b.as_ptr(), ldb },
        c: c.as_mut_ptr(),
        ldc,
        bias: epi.bias.map_or(core::ptr::null(), |b| b.as_ptr()),
        res: epi.residual.map_or(core::ptr::null(), |r| r.as_ptr()),
        act: epi.act,
    };
    // Safety: A covers m rows of k elements `lda` apart (and m scales for int8), the other
    // slices were checked above; `c` is exclusively borrowed.
    unsafe { gemm_raw(ctx.isa, ctx.thread_count(), &mut s.pack, &g) }
}
