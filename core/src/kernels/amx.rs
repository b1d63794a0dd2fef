//! The bf16 GEMM on AMX-BF16 tiles (x86-64, Linux with `std`): `C = act(A * B + bias +
//! residual)` with A and B rounded to bf16 (nearest even) and the products summed in f32, as
//! the AVX512-BF16 kernel of `bf16.rs` does.
//!
//! * A (weights, `m x k`) is rounded and packed once ([`pack_a`]): tiles of 16 rows x 16 k-pairs
//!   (32 k, 1 KB, row `r` the 16 pairs `(a[r][2p], a[r][2p + 1])` of that row, 64 bytes), the
//!   K tiles of one 16-row band one after the other; m and k are zero-padded to 16 rows and 32.
//! * B (activations) is rounded per call (`pack_b`) into tiles of 16 pair rows x 16 columns:
//!   row `p` holds `(b[2p][j], b[2p + 1][j])` for 16 columns `j` (the pair-interleaved layout of
//!   the AVX512-BF16 kernel, [`crate::simd::Avx512Bf16::round_pairs`]); k past the end and
//!   columns past `n` are zero.
//! * Micro-kernel: 2 x 2 accumulator tiles (`tmm0..tmm3`, 32 rows x 32 columns of f32), two A
//!   tiles (`tmm4`, `tmm5`) and two B tiles (`tmm6`, `tmm7`); per K tile (32 k) four loads and
//!   four `TDPBF16PS`. The whole K is accumulated in the tiles (no K blocks), then the tiles are
//!   stored to a 32 x 32 scratch block and the f32 epilogue of the f32 kernels (`store_acc` /
//!   `store_tile`: bias per row, residual, activation) writes C. Edge blocks use 1 x 2, 2 x 1 or
//!   1 x 1 tiles and a partial store.
//! * The tiles are configured once per call and thread (`LDTILECFG`, palette 1, every tile 16 x
//!   64 bytes) and released at the end (`TILERELEASE`).
//!
//! Threads split C along N or M at 32-column / 32-row boundaries (`plan_split`, from
//! [`SPLIT_MIN_MACS`] up); every element goes through the same sequence of `TDPBF16PS` (one per
//! K tile, in order) whichever tile or thread computes it, so results are bit-identical on any
//! thread count; each thread loads its own tile configuration (the permission is per process).

use alloc::vec::Vec;

use super::bf16::{pair, Args};
use super::gemm::{store_acc, store_tile, EpiRaw, Tile};
use super::AlignedBuf;
use crate::simd::{AmxBf16, Avx512, Avx512Bf16, Bf16Op, Simd, TileConfig};

/// Rows of an A / C tile.
const TM: usize = 16;
/// k pairs of an A tile (rows of a B tile): 32 k.
const TP: usize = 16;
/// Columns of a B / C tile.
const TN: usize = 16;
/// `u32` words (pairs, or f32) per tile (1 KB).
const TILE_WORDS: usize = TM * TP;
/// Bytes per tile row.
const ROW_BYTES: usize = 64;
/// Rows / columns of the 2 x 2 block.
pub(crate) const BM: usize = 2 * TM;
pub(crate) const BN: usize = 2 * TN;
/// Packed B per N block, in words (512 KB: with the A band it stays in L2).
const B_BLOCK_WORDS: usize = 128 * 1024;

/// Smallest problem (`m * n * k`) split over threads: about 50 us of AMX work on one core,
/// where spawning a scoped worker (which then takes its first-use tile fault) stops costing more
/// than it saves. (The f32 and AVX512-BF16 kernels split from `2^20`.)
pub(crate) const SPLIT_MIN_MACS: usize = 1 << 24;

/// Name of the AMX micro-kernel.
pub const KERNEL_NAME: &str = "amx-bf16-gemm-bf16-32x32";

/// K tiles for `k` (32 k each).
#[inline]
fn k_tiles(k: usize) -> usize {
    k.div_ceil(2 * TP)
}

/// Rounds row-major `a` (`m x k`, row stride `lda`, already checked) to bf16 and packs it in
/// AMX tiles (see the module docs).
pub(super) fn pack_a(m: usize, k: usize, a: &[f32], lda: usize) -> crate::error::Result<Vec<u32>> {
    let kt = k_tiles(k);
    let mut data = crate::error::try_vec(m.div_ceil(TM) * kt * TILE_WORDS, 0u32, "a packed AMX weight matrix")?;
    for i in 0..m {
        let row = &a[i * lda..][..k];
        let band = (i / TM) * kt * TILE_WORDS + (i % TM) * TP;
        for p in 0..k.div_ceil(2) {
            data[band + (p / TP) * TILE_WORDS + p % TP] = pair(row, p);
        }
    }
    Ok(data)
}

/// The N block of [`block`] for columns `n0..n1`, and the packed B it takes (words).
fn block_sizes(g: &Args, (n0, n1): (usize, usize)) -> (usize, usize) {
    let band = k_tiles(g.k) * TILE_WORDS;
    // N block: an even number of column tiles whose packed B fits B_BLOCK_WORDS.
    let tiles_fit = (B_BLOCK_WORDS / band.max(1)).max(2) & !1;
    let nc_max = (tiles_fit * TN).min((n1 - n0).div_ceil(BN) * BN);
    (nc_max, nc_max.div_ceil(TN) * band)
}

/// Words (floats) [`gemm_block`] takes from its packing buffer for columns `cols`.
pub(super) fn block_pack_len(g: &Args, cols: (usize, usize)) -> usize {
    block_sizes(g, cols).1
}

/// A 32 x 32 f32 block, 64-byte aligned (the accumulator tiles stored for the epilogue).
#[repr(C, align(64))]
struct CBlock([f32; BM * BN]);

/// The tile loop nest for rows `m0..m1` and columns `n0..n1` (multiples of [`BM`] / [`BN`] as
/// starts), run inside [`Avx512Bf16::vectorize`].
struct Block<'a> {
    t: AmxBf16,
    buf: &'a mut AlignedBuf,
    g: &'a Args,
    rows: (usize, usize),
    cols: (usize, usize),
}

impl Bf16Op for Block<'_> {
    type Output = ();

    #[inline(always)]
    fn eval(self, s: Avx512Bf16) {
        // Safety: `block`'s caller (`gemm_block`) guarantees the problem's memory and the
        // exclusive part of C.
        unsafe { block(self.t, s, self.buf, self.g, self.rows, self.cols) }
    }
}

/// [`Block`] on this thread: configures the tiles, runs, releases them.
///
/// # Safety
/// `g` describes valid memory for the whole problem with `g.a` packed by [`pack_a`], and no
/// other thread accesses the part of C in these rows and columns.
pub(super) unsafe fn gemm_block(t: AmxBf16, buf: &mut AlignedBuf, g: &Args, rows: (usize, usize), cols: (usize, usize)) {
    t.bf16().vectorize(Block { t, buf, g, rows, cols });
}

/// Rounds `B[0..k, j0..j0 + nc]` into `nc.div_ceil(16)` column tiles of `kt` K tiles each
/// (column tile `q`, K tile `b` at `dst + (q * kt + b) * TILE_WORDS`).
///
/// # Safety
/// B is valid for rows `0..g.k`, columns `j0..j0 + nc`; `dst` for `nc.div_ceil(16) * kt` tiles.
#[inline(always)]
unsafe fn pack_b(s: Avx512Bf16, g: &Args, j0: usize, nc: usize, kt: usize, dst: *mut u32) {
    let f = s.f32();
    let nq = nc.div_ceil(TN);
    for p in 0..kt * TP {
        let (r0, r1) = (2 * p, 2 * p + 1);
        for q in 0..nq {
            let w = (nc - q * TN).min(TN);
            // Safety: rows r0 / r1 are read only when < k, columns j0 + q * 16 .. + w <= j0 + nc
            // (a masked load for w < 16); the store is row p of tile (q, p / 16) inside `dst`.
            unsafe {
                let load = |r: usize| {
                    let src = g.b.add(r * g.ldb + j0 + q * TN);
                    if w == TN {
                        f.load(src)
                    } else {
                        f.load_partial(src, w)
                    }
                };
                let x0 = if r0 < g.k { load(r0) } else { f.zero() };
                let x1 = if r1 < g.k { load(r1) } else { f.zero() };
                s.store_pairs(dst.add(q * kt * TILE_WORDS + p * TN), s.round_pairs(x0, x1));
            }
        }
    }
}

/// Accumulates one block of `RT x CT` tiles (rows / columns of 16) over `kt` K tiles and stores
/// the accumulators to `c` (row stride [`BN`] floats).
///
/// # Safety
/// Tiles configured on this thread ([`TileConfig::full`]); `a` points at `RT` consecutive
/// A bands of `kt` tiles each, `b` at `CT` consecutive B column tiles of `kt` tiles each; `c`
/// holds a [`CBlock`].
#[inline(always)]
unsafe fn tiles<const RT: usize, const CT: usize>(t: AmxBf16, kt: usize, a: *const u32, b: *const u32, c: *mut f32) {
    let band = kt * TILE_WORDS;
    // Safety: the caller's tile configuration; every load reads one 1 KB tile inside the A
    // band / B column tile (`x < kt`), every store writes 16 rows of 64 bytes into the 4 KB
    // block at row stride 128 bytes.
    unsafe {
        t.zero0();
        if CT == 2 {
            t.zero1();
        }
        if RT == 2 {
            t.zero2();
            if CT == 2 {
                t.zero3();
            }
        }
        for x in 0..kt {
            let off = x * TILE_WORDS;
            t.load4(a.add(off), ROW_BYTES);
            t.load6(b.add(off), ROW_BYTES);
            t.dp_0_4_6();
            if CT == 2 {
                t.load7(b.add(band + off), ROW_BYTES);
                t.dp_1_4_7();
            }
            if RT == 2 {
                t.load5(a.add(band + off), ROW_BYTES);
                t.dp_2_5_6();
                if CT == 2 {
                    t.dp_3_5_7();
                }
            }
        }
        let ld = BN * 4;
        t.store0(c, ld);
        if CT == 2 {
            t.store1(c.add(TN), ld);
        }
        if RT == 2 {
            t.store2(c.add(TM * BN), ld);
            if CT == 2 {
                t.store3(c.add(TM * BN + TN), ld);
            }
        }
    }
}

/// # Safety
/// As [`gemm_block`]; runs inside [`Avx512Bf16::vectorize`].
#[inline(always)]
unsafe fn block(t: AmxBf16, s: Avx512Bf16, buf: &mut AlignedBuf, g: &Args, (m0, m1): (usize, usize), (n0, n1): (usize, usize)) {
    let f: Avx512 = s.f32();
    let kt = k_tiles(g.k);
    let band = kt * TILE_WORDS;
    let (nc_max, pack_len) = block_sizes(g, (n0, n1));
    // Pairs and floats have the same size and alignment: the f32 scratch holds the pairs.
    let pack = buf.get(pack_len).as_mut_ptr() as *mut u32;
    let mut cb = CBlock([0.0; BM * BN]);
    let cp = cb.0.as_mut_ptr();
    let cfg = TileConfig::full();
    // Safety: the token proves AMX and the permission; the configuration is released below.
    unsafe { t.configure(&cfg) };
    let mut jc = n0;
    while jc < n1 {
        let nc = nc_max.min(n1 - jc);
        // Safety: columns jc..jc + nc <= n1 of the validated B; `pack` holds
        // nc_max.div_ceil(16) column tiles of kt K tiles.
        unsafe { pack_b(s, g, jc, nc, kt, pack) };
        for ir in (m0..m1).step_by(BM) {
            let rows = BM.min(m1 - ir);
            for j in (0..nc).step_by(BN) {
                let cols = BN.min(nc - j);
                // Safety: A band ir / 16 (and the next one when rows > 16) exist in the packed A
                // (m rounded up to 16); B column tile j / 16 (and the next when cols > 16) in
                // `pack`; the tiles are configured.
                unsafe {
                    let a = g.a.add(ir / TM * band);
                    let b = pack.add(j / TN * band);
                    match (rows > TM, cols > TN) {
                        (true, true) => tiles::<2, 2>(t, kt, a, b, cp),
                        (true, false) => tiles::<2, 1>(t, kt, a, b, cp),
                        (false, true) => tiles::<1, 2>(t, kt, a, b, cp),
                        (false, false) => tiles::<1, 1>(t, kt, a, b, cp),
                    }
                }
                for h in 0..rows.div_ceil(TM) {
                    let r0 = ir + h * TM;
                    let hr = TM.min(m1 - r0);
                    // Safety: rows r0..r0 + hr <= m1 and columns jc + j..jc + j + cols <= n1
                    // are inside the validated C, residual and bias; the block's rows h * 16..
                    // were stored above (row stride BN).
                    unsafe {
                        let out = Tile {
                            kc: 0,
                            a: core::ptr::null(),
                            a_rs: 0,
                            a_ks: 0,
                            rows: hr,
                            b: core::ptr::null(),
                            c: g.c.add(r0 * g.ldc + jc + j),
                            ldc: g.ldc,
                            cols,
                            load_c: false,
                            epi: Some(EpiRaw {
                                bias: if g.bias.is_null() { g.bias } else { g.bias.add(r0) },
                                res: if g.res.is_null() { g.res } else { g.res.add(r0 * g.ldc + jc + j) },
                                ldr: g.ldc,
                                act: g.act,
                            }),
                        };
                        let acc = cp.add(h * TM * BN);
                        if hr == TM && cols == BN {
                            store_acc::<Avx512, TM, 2>(f, &out, acc);
                        } else {
                            store_tile(f, &out, acc, BN);
                        }
                    }
                }
            }
        }
        jc += nc;
    }
    t.release();
}
