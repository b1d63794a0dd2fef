//! Opt-in bf16 GEMM for x86-64 CPUs with AVX512-BF16: `C = act(A * B + bias + residual)` with A
//! and B rounded to bf16 (round to nearest even) and every product accumulated in f32.
//!
//! * A (the layer weights, `m x k`) is rounded and packed once ([`Bf16Matrix`]): k in pairs (an
//!   odd k gets a zero partner), panels of [`MR`] rows, each pair one `u32` (element `2p` low,
//!   `2p + 1` high), K blocks of [`k_block`]`(KCP, k / 2)` pairs one after the other, like the f32
//!   [`super::PackedMatrix`].
//! * B (the activations, points along n) is rounded per call into panels of [`NR`] columns: for
//!   each pair of k rows, 16 columns per zmm register, each 32-bit lane holding the two k of one
//!   column ([`Avx512Bf16::round_pairs`]).
//! * Micro-kernel: `MR x NV` zmm accumulators (8 rows x 48 columns, 24 registers); per pair of k,
//!   NV loads of B, one 32-bit broadcast of the A pair per row and `MR * NV` `VDPBF16PS`.
//!   The products of two bf16 are exact in f32, so only the accumulation rounds (in f32, as the
//!   f32 kernels do).
//! * The epilogue (previous C for K blocks after the first, bias, residual, activation) is the
//!   f32 kernels' own store (`store_acc`), on the accumulators in f32.
//!
//! Loop nest, threading (split along N or M at panel boundaries, so every element is computed
//! the same way on any thread count) and edge handling (an instantiation per row count and panel
//! width; lanes past `n` are zero in the packed panel, computed and not stored) follow `gemm.rs`.
//!
//! Throughput note: `VDPBF16PS` does 32 multiply-adds per instruction, twice an f32 FMA, but how
//! many issue per cycle depends on the core (two on AMD Zen 4 / Zen 5, which makes this about
//! twice the f32 kernel there; Intel Sapphire Rapids issues about one every two cycles, so this
//! kernel is *slower* than the f32 one there). `core/benches/kernels.rs` measures both.
//!
//! Where the process can use AMX-BF16 tiles ([`crate::simd::amx_bf16_available`]) the same
//! problem runs on them instead ([`Bf16Kernel::AmxBf16`], `amx.rs`): A is then packed in AMX
//! tiles at load, B per call in 16-column tiles of the same pair layout. [`Bf16Kernel::detect`]
//! picks the kernel a [`Bf16Matrix`] is packed for.

use alloc::vec::Vec;

use super::gemm::{check_operands, k_block, plan_split, run_parts, store_acc, EpiRaw, GemmProblem, Split, Tile, ACC_MAX, C_BLOCK_FLOATS};
use super::{check_len, Act, AlignedBuf, Ctx, Epilogue, Scratch};
use crate::error::{expect_alloc, try_vec, Result};
use super::amx;
use crate::simd::{AmxBf16, Avx512, Avx512Bf16, Bf16Op, Simd};

/// Rows of the micro-kernel (and of a packed A panel).
pub(crate) const MR: usize = 8;
/// Vectors (of 16 columns) per micro-kernel row.
const NV: usize = 3;
/// f32 lanes per vector.
const L: usize = 16;
/// Columns per B panel.
const NR: usize = NV * L;
/// Nominal K block in pairs (512 k: an 8-row A micro-panel of 8 KB stays in L1, a B block of
/// `KCP x NC` pairs in L2).
const KCP: usize = 256;
/// N block (a multiple of NR).
const NC: usize = 20 * NR;
/// How far ahead (in `u32` of each packed stream, 4 KB) the micro-kernel prefetches.
const PREFETCH_WORDS: usize = 1024;

/// Name of the AVX512-BF16 micro-kernel.
pub const KERNEL_NAME: &str = "avx512bf16-gemm-bf16-8x48";

/// Which bf16 GEMM kernel a [`Bf16Matrix`] is packed for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Bf16Kernel {
    /// `VDPBF16PS` on zmm registers, 8 x 48 ([`KERNEL_NAME`]).
    Avx512Bf16,
    /// `TDPBF16PS` on AMX tiles, 32 x 32 ([`super::AMX_BF16_KERNEL_NAME`]).
    AmxBf16,
}

impl Bf16Kernel {
    /// Fastest first.
    pub const ALL: [Bf16Kernel; 2] = [Bf16Kernel::AmxBf16, Bf16Kernel::Avx512Bf16];

    /// The micro-kernel's name (`avx512bf16-gemm-bf16-8x48`, `amx-bf16-gemm-bf16-32x32`).
    pub fn name(self) -> &'static str {
        match self {
            Bf16Kernel::Avx512Bf16 => KERNEL_NAME,
            Bf16Kernel::AmxBf16 => amx::KERNEL_NAME,
        }
    }

    /// `avx512bf16` / `amx` (or the full [`Bf16Kernel::name`]), any case.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| {
            let short = match k {
                Bf16Kernel::Avx512Bf16 => "avx512bf16",
                Bf16Kernel::AmxBf16 => "amx",
            };
            s.eq_ignore_ascii_case(short) || s.eq_ignore_ascii_case(k.name())
        })
    }

    /// Whether this process can run it (the AMX one asks the OS for the tile permission on
    /// the first call).
    pub fn is_available(self) -> bool {
        match self {
            Bf16Kernel::Avx512Bf16 => crate::simd::bf16_available(),
            Bf16Kernel::AmxBf16 => crate::simd::amx_bf16_available(),
        }
    }

    /// The best available kernel, or `None` without AVX512-BF16. With `std` the environment
    /// variable `TMNET_BF16_KERNEL=avx512bf16|amx` overrides the choice when that kernel is
    /// available (otherwise it is ignored).
    pub fn detect() -> Option<Self> {
        #[cfg(feature = "std")]
        if let Some(k) = std::env::var("TMNET_BF16_KERNEL").ok().and_then(|s| Self::from_name(&s)) {
            if k.is_available() {
                return Some(k);
            }
        }
        Self::ALL.into_iter().find(|k| k.is_available())
    }
}

/// The token a packed matrix proves.
#[derive(Clone, Copy, Debug)]
enum Kern {
    Avx(Avx512Bf16),
    Amx(AmxBf16),
}

/// An `m x k` matrix (layer weights) rounded to bf16 and packed once for [`gemm_bf16`], in the
/// layout of one [`Bf16Kernel`]. Holding one proves that the host can run that kernel.
#[derive(Clone, Debug)]
pub struct Bf16Matrix {
    kern: Kern,
    m: usize,
    k: usize,
    data: Vec<u32>,
}

/// The pair `(x[2p], x[2p + 1])` of a row as one `u32` (a missing partner is zero), each value
/// rounded to bf16 to nearest even.
#[inline]
pub(super) fn pair(row: &[f32], p: usize) -> u32 {
    let lo = half::bf16::from_f32(row[2 * p]).to_bits() as u32;
    let hi = row.get(2 * p + 1).map_or(0, |&v| half::bf16::from_f32(v).to_bits() as u32);
    lo | (hi << 16)
}

impl Bf16Matrix {
    /// Rounds row-major `a` (`m x k`, row stride `lda`) to bf16 and packs it for the kernel of
    /// [`Bf16Kernel::detect`], or `None` when this host cannot run a bf16 kernel
    /// ([`crate::simd::bf16_available`]). Panics when `a` is too short or `lda < k`, and when the
    /// packed matrix cannot be allocated ([`Bf16Matrix::try_with_kernel`] returns that as an
    /// error).
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn new(m: usize, k: usize, a: &[f32], lda: usize) -> Option<Self> {
        Self::with_kernel(Bf16Kernel::detect()?, m, k, a, lda)
    }

    /// [`Bf16Matrix::new`] for a given kernel, or `None` when this process cannot run it.
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn with_kernel(kernel: Bf16Kernel, m: usize, k: usize, a: &[f32], lda: usize) -> Option<Self> {
        expect_alloc(Self::try_with_kernel(kernel, m, k, a, lda))
    }

    /// [`Bf16Matrix::with_kernel`], with an
    /// [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory) error when the packed matrix
    /// cannot be allocated (`Ok(None)`: this process cannot run the kernel).
    pub fn try_with_kernel(kernel: Bf16Kernel, m: usize, k: usize, a: &[f32], lda: usize) -> Result<Option<Self>> {
        let kern = match kernel {
            Bf16Kernel::Avx512Bf16 => Avx512Bf16::try_new().map(Kern::Avx),
            Bf16Kernel::AmxBf16 => AmxBf16::try_new().map(Kern::Amx),
        };
        let Some(kern) = kern else { return Ok(None) };
        assert!(lda >= k, "tmnet-lite Bf16Matrix: lda ({lda}) < k ({k})");
        if m > 0 && k > 0 {
            check_len("a", a.len(), (m - 1) * lda + k);
        }
        if let Kern::Amx(_) = kern {
            return Ok(Some(Bf16Matrix { kern, m, k, data: amx::pack_a(m, k, a, lda)? }));
        }
        let kp = k.div_ceil(2);
        let m_pad = m.div_ceil(MR) * MR;
        let mut data = try_vec(m_pad * kp, 0u32, "a packed bf16 weight matrix")?;
        let kcp = k_block(KCP, kp);
        let mut pc = 0;
        while pc < kp {
            let kcb = kcp.min(kp - pc);
            for q in 0..m.div_ceil(MR) {
                let panel = &mut data[pc * m_pad + q * kcb * MR..][..kcb * MR];
                for r in 0..MR.min(m - q * MR) {
                    let row = &a[(q * MR + r) * lda..][..k];
                    for p in 0..kcb {
                        panel[p * MR + r] = pair(row, pc + p);
                    }
                }
            }
            pc += kcb;
        }
        Ok(Some(Bf16Matrix { kern, m, k, data }))
    }

    /// The kernel this matrix is packed for.
    pub fn kernel(&self) -> Bf16Kernel {
        match self.kern {
            Kern::Avx(_) => Bf16Kernel::Avx512Bf16,
            Kern::Amx(_) => Bf16Kernel::AmxBf16,
        }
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

    /// Bytes of packed data held (2 per element; AVX512-BF16: k rounded up to even, m to
    /// `MR`; AMX: k rounded up to 32, m to 16).
    pub fn heap_bytes(&self) -> usize {
        self.data.capacity() * 4
    }
}

/// A validated problem as raw parts.
#[derive(Clone, Copy)]
pub(super) struct Args {
    pub(super) m: usize,
    pub(super) n: usize,
    pub(super) k: usize,
    /// Pairs of k (`ceil(k / 2)`).
    pub(super) kp: usize,
    /// Packed A (see [`Bf16Matrix`]; AMX tiles for the AMX kernel).
    pub(super) a: *const u32,
    pub(super) b: *const f32,
    pub(super) ldb: usize,
    pub(super) c: *mut f32,
    pub(super) ldc: usize,
    pub(super) bias: *const f32,
    pub(super) res: *const f32,
    pub(super) act: Act,
}

/// One bf16 micro-tile: packed A and B panels for `kcp` pairs, and where (and how) to store.
struct BTile {
    kcp: usize,
    /// The A micro-panel: `kcp` steps of [`MR`] pairs (the tile reads the first `rows`).
    a: *const u32,
    /// The B panel: `kcp` steps of `nv * 16` pairs.
    b: *const u32,
    /// C, the epilogue and the tile's shape (its A / B fields are unused).
    out: Tile,
}

/// Rounds `B[2 p0.., j0..j0 + nc]` (`kcp` pairs of rows; row `k` and beyond read as zero) into
/// panels of [`NR`] columns, the last one rounded up to 16 (zero columns). Panel `q` starts at
/// `dst + q * kcp * NR`; pair step `p` of a panel of width `pw` at `+ p * pw`.
struct PackB {
    b: *const f32,
    ldb: usize,
    k: usize,
    p0: usize,
    kcp: usize,
    j0: usize,
    nc: usize,
    dst: *mut u32,
}

impl Bf16Op for PackB {
    type Output = ();

    #[inline(always)]
    fn eval(self, s: Avx512Bf16) {
        let f = s.f32();
        let mut q = 0;
        while q * NR < self.nc {
            let w = (self.nc - q * NR).min(NR);
            let nvec = w.div_ceil(L);
            let pw = nvec * L;
            // Safety: the driver validated B for rows 0..k and columns j0..j0 + nc, and sized
            // `dst` for kcp x (nc rounded to panels); rows past k are never read (zero instead)
            // and the last partial vector of a row is a masked load of its `cols` columns.
            unsafe {
                let mut d = self.dst.add(q * self.kcp * NR);
                for p in 0..self.kcp {
                    let r0 = 2 * (self.p0 + p);
                    let src0 = self.b.add(r0 * self.ldb + self.j0 + q * NR);
                    let has1 = r0 + 1 < self.k;
                    for v in 0..nvec {
                        let cols = (w - v * L).min(L);
                        let load = |p: *const f32| if cols == L { f.load(p) } else { f.load_partial(p, cols) };
                        let x0 = load(src0.add(v * L));
                        let x1 = if has1 { load(src0.add(self.ldb + v * L)) } else { f.zero() };
                        s.store_pairs(d.add(v * L), s.round_pairs(x0, x1));
                    }
                    d = d.add(pw);
                }
            }
            q += 1;
        }
    }
}

/// A tile bound to a micro-kernel shape (`R` rows, `V` vectors); built only by [`run_tile`].
struct TileOp<'a, const R: usize, const V: usize>(&'a BTile);

impl<const R: usize, const V: usize> Bf16Op for TileOp<'_, R, V> {
    type Output = ();

    #[inline(always)]
    fn eval(self, s: Avx512Bf16) {
        // Safety: `run_tile` picks R == rows and V == the panel width; its caller guarantees
        // the tile's contract.
        unsafe { micro_kernel::<R, V>(s, self.0) }
    }
}

/// Runs a tile with the instantiation for its row count (1..=MR) and panel width (1..=NV).
///
/// # Safety
/// `t.a` holds `t.kcp` steps of `MR` pairs (rows `< t.out.rows` read), `t.b` `t.kcp` steps of
/// `nv * 16` pairs; `t.out` satisfies the [`Tile`] contract with `t.out.cols <= nv * 16`,
/// `1 <= t.out.rows <= MR`, `1 <= nv <= NV`.
unsafe fn run_tile(s: Avx512Bf16, nv: usize, t: &BTile) {
    macro_rules! by_rows {
        ($v:expr) => {
            match t.out.rows {
                1 => s.vectorize(TileOp::<1, { $v }>(t)),
                2 => s.vectorize(TileOp::<2, { $v }>(t)),
                3 => s.vectorize(TileOp::<3, { $v }>(t)),
                4 => s.vectorize(TileOp::<4, { $v }>(t)),
                5 => s.vectorize(TileOp::<5, { $v }>(t)),
                6 => s.vectorize(TileOp::<6, { $v }>(t)),
                7 => s.vectorize(TileOp::<7, { $v }>(t)),
                _ => s.vectorize(TileOp::<MR, { $v }>(t)),
            }
        };
    }
    match nv {
        1 => by_rows!(1),
        2 => by_rows!(2),
        _ => by_rows!(NV),
    }
}

/// # Safety
/// As [`run_tile`] with `t.out.rows == R` and panel width `V`.
#[inline(always)]
unsafe fn micro_kernel<const R: usize, const V: usize>(s: Avx512Bf16, t: &BTile) {
    let f: Avx512 = s.f32();
    let mut acc = [[f.zero(); V]; R];
    let (mut a, mut b) = (t.a, t.b);
    for _ in 0..t.kcp {
        // Hints only (never fault): the next A panel and B a page ahead.
        f.prefetch(b.wrapping_add(PREFETCH_WORDS) as *const f32);
        f.prefetch(a.wrapping_add(PREFETCH_WORDS) as *const f32);
        // Safety: `b` walks kcp steps of V * 16 pairs and `a` kcp steps of MR pairs, of which
        // rows r < R are read (contract).
        unsafe {
            let mut bv = [s.zero_pairs(); V];
            for (j, v) in bv.iter_mut().enumerate() {
                *v = s.load_pairs(b.add(j * L));
            }
            for (r, row) in acc.iter_mut().enumerate() {
                let av = s.broadcast_pair(a.add(r));
                for (x, bj) in row.iter_mut().zip(&bv) {
                    *x = s.dot_pairs(*x, av, *bj);
                }
            }
            a = a.add(MR);
            b = b.add(V * L);
        }
    }
    let mut buf = core::mem::MaybeUninit::<[f32; ACC_MAX]>::uninit();
    let bp = buf.as_mut_ptr() as *mut f32;
    for (r, row) in acc.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            // Safety: (r * V + j) * 16 + 16 <= MR * NV * 16 = ACC_MAX.
            unsafe { f.store(bp.add((r * V + j) * L), *v) };
        }
    }
    // Safety: R x V vectors were written just above; `t.out` satisfies the `Tile` contract with
    // rows == R and cols <= V * 16 (caller).
    unsafe { store_acc::<Avx512, R, V>(f, &t.out, bp) }
}

/// The blocked loop nest on rows `m0..m1` (`m0` a multiple of [`MR`]) and columns `n0..n1` (`n0`
/// a multiple of [`NR`]).
///
/// # Safety
/// `g` describes valid memory for the whole problem, and no other thread accesses the part of C
/// in these rows and columns.
unsafe fn gemm_block(s: Avx512Bf16, buf: &mut AlignedBuf, g: &Args, (m0, m1): (usize, usize), (n0, n1): (usize, usize)) {
    let (kcp_max, nc_max) = block_sizes(g, (m0, m1), (n0, n1));
    let m_pad = g.m.div_ceil(MR) * MR;
    // Pairs and floats have the same size and alignment: the f32 scratch holds the pairs.
    let pack = buf.get(kcp_max * nc_max).as_mut_ptr() as *mut u32;
    let mut jc = n0;
    while jc < n1 {
        let nc = nc_max.min(n1 - jc);
        let mut pc = 0;
        loop {
            let kcp = kcp_max.min(g.kp - pc);
            let (first, last) = (pc == 0, pc + kcp >= g.kp);
            s.vectorize(PackB { b: g.b, ldb: g.ldb, k: g.k, p0: pc, kcp, j0: jc, nc, dst: pack });
            for ir in (m0..m1).step_by(MR) {
                let rows = MR.min(m1 - ir);
                for q in 0..nc.div_ceil(NR) {
                    let j = q * NR;
                    let cols = NR.min(nc - j);
                    // Safety: rows ir..ir + rows < m1, columns jc + j..jc + j + cols <= n1, pairs
                    // pc..pc + kcp <= kp: every offset is inside the validated problem, the
                    // packed A (block pc, panel ir / MR) and the packed B block.
                    unsafe {
                        let epi = last.then(|| EpiRaw {
                            bias: if g.bias.is_null() { g.bias } else { g.bias.add(ir) },
                            res: if g.res.is_null() { g.res } else { g.res.add(ir * g.ldc + jc + j) },
                            ldr: g.ldc,
                            act: g.act,
                        });
                        let t = BTile {
                            kcp,
                            a: g.a.add(pc * m_pad + ir / MR * kcp * MR),
                            b: pack.add(q * kcp * NR),
                            out: Tile {
                                kc: 0,
                                a: core::ptr::null(),
                                a_rs: 0,
                                a_ks: 0,
                                rows,
                                b: core::ptr::null(),
                                c: g.c.add(ir * g.ldc + jc + j),
                                ldc: g.ldc,
                                cols,
                                load_c: !first,
                                epi,
                            },
                        };
                        run_tile(s, cols.div_ceil(L), &t);
                    }
                }
            }
            pc += kcp;
            if pc >= g.kp {
                break;
            }
        }
        jc += nc;
    }
}

/// The K block (pairs) and N block of [`gemm_block`] for one part.
fn block_sizes(g: &Args, (m0, m1): (usize, usize), (n0, n1): (usize, usize)) -> (usize, usize) {
    let kcp_max = k_block(KCP, g.kp);
    let nc_fit = (C_BLOCK_FLOATS / (m1 - m0).max(1)) / NR * NR;
    let nc_max = NC.min(nc_fit.max(NR)).min((n1 - n0).div_ceil(NR) * NR);
    (kcp_max, nc_max)
}

/// Floats (pairs) [`run_block`] takes from its packing buffer for a part.
fn block_pack_len(kern: Kern, g: &Args, rows: (usize, usize), cols: (usize, usize)) -> usize {
    match kern {
        Kern::Avx(_) => {
            let (kcp_max, nc_max) = block_sizes(g, rows, cols);
            kcp_max * nc_max
        }
        Kern::Amx(_) => amx::block_pack_len(g, cols),
    }
}

/// The loop nest of `kern` on a part of the problem.
///
/// # Safety
/// As [`gemm_block`] (with `g.a` packed for `kern`).
unsafe fn run_block(kern: Kern, buf: &mut AlignedBuf, g: &Args, rows: (usize, usize), cols: (usize, usize)) {
    // Safety: the caller's contract; the matrix was packed for this kernel.
    unsafe {
        match kern {
            Kern::Avx(s) => gemm_block(s, buf, g, rows, cols),
            Kern::Amx(t) => amx::gemm_block(t, buf, g, rows, cols),
        }
    }
}

/// Runs a validated problem on up to `threads` threads (split as the f32 GEMM splits, at the
/// kernel's block boundaries; each thread configures its own AMX tiles).
///
/// # Safety
/// `g` describes valid memory for the whole problem, `g.a` packed for `s`.
unsafe fn gemm_split(s: Kern, threads: usize, pack: &mut Vec<AlignedBuf>, g: &Args) -> Result<()> {
    let (mr, nr, threads) = match s {
        Kern::Avx(_) => (MR, NR, threads),
        // AMX does the work of a small problem in less time than a worker takes to start (and to
        // take its first-use tile fault): such problems stay on one thread.
        Kern::Amx(_) => (amx::BM, amx::BN, if g.m * g.n * g.k < amx::SPLIT_MIN_MACS { 1 } else { threads }),
    };
    let (ranges, by_n) = match plan_split(g.m, g.n, g.k, mr, nr, L, threads) {
        Split::N(r) => (r, true),
        Split::M(r) => (r, false),
    };
    // Safety: `run_block` writes only the rows/columns it is given and the parts are disjoint;
    // `g` describes the whole problem with A packed for `s` (forwarded contract).
    unsafe { run_parts(pack, g, &ranges, by_n, |g, rows, cols| block_pack_len(s, g, rows, cols), |buf, g, rows, cols| run_block(s, buf, g, rows, cols)) }
}

impl GemmProblem for Args {
    fn mn(&self) -> (usize, usize) {
        (self.m, self.n)
    }
}

/// [`super::gemm_packed`] in bf16: `C[m x n] = act(A * B + bias + residual)`, `m x k` taken from
/// `a`; B is rounded to bf16 (nearest even) as it is packed, products accumulate in f32 and the
/// epilogue runs in f32. `k == 0` gives `act(bias + residual)`.
///
/// Panics when a slice is too short for its shape and stride, and when the scratch cannot grow
/// ([`try_gemm_bf16`] returns that as an error).
#[allow(clippy::too_many_arguments)]
#[cfg_attr(not(feature = "internals"), allow(dead_code))]
pub fn gemm_bf16(ctx: &Ctx, s: &mut Scratch, a: &Bf16Matrix, n: usize, b: &[f32], ldb: usize, c: &mut [f32], ldc: usize, epi: Epilogue) {
    expect_alloc(try_gemm_bf16(ctx, s, a, n, b, ldb, c, ldc, epi))
}

/// [`gemm_bf16`], with an [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory) error (and
/// C untouched) when the scratch's packing buffers cannot grow.
#[allow(clippy::too_many_arguments)]
pub fn try_gemm_bf16(ctx: &Ctx, s: &mut Scratch, a: &Bf16Matrix, n: usize, b: &[f32], ldb: usize, c: &mut [f32], ldc: usize, epi: Epilogue) -> Result<()> {
    let (m, k) = (a.m, a.k);
    if m == 0 || n == 0 {
        return Ok(());
    }
    check_operands("gemm_bf16", (m, n, k), b.len(), ldb, c.len(), ldc, &epi);
    let g = Args {
        m,
        n,
        k,
        kp: k.div_ceil(2),
        a: a.data.as_ptr(),
        b: b.as_ptr(),
        ldb,
        c: c.as_mut_ptr(),
        ldc,
        bias: epi.bias.map_or(core::ptr::null(), |b| b.as_ptr()),
        res: epi.residual.map_or(core::ptr::null(), |r| r.as_ptr()),
        act: epi.act,
    };
    // Safety: `a` holds ceil(m / MR) panels of ceil(k / 2) pairs in the layout the driver reads;
    // the other slices were checked above; `c` is exclusively borrowed. The token in `a` proves
    // AVX512-BF16 (and AMX for an AMX-packed one).
    unsafe { gemm_split(a.kern, ctx.thread_count(), &mut s.pack, &g) }
}
