//! x86-64 tokens: AVX2+FMA (8 lanes), AVX-512F (16 lanes), and AVX512-BF16 for the opt-in bf16
//! GEMM ([`Avx512Bf16`], with its own [`Bf16Op`] entry point).

use core::arch::x86_64::*;

use super::{Isa, Simd, SimdOp};

/// Whether AVX2 and FMA are usable (run time with `std`, compile time without).
#[inline]
pub(super) fn has_avx2_fma() -> bool {
    #[cfg(feature = "std")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(feature = "std"))]
    {
        cfg!(all(target_feature = "avx2", target_feature = "fma"))
    }
}

/// Whether AVX-512F (and the AVX2+FMA it implies) is usable.
#[inline]
pub(super) fn has_avx512f() -> bool {
    #[cfg(feature = "std")]
    {
        std::is_x86_feature_detected!("avx512f") && has_avx2_fma()
    }
    #[cfg(not(feature = "std"))]
    {
        cfg!(all(target_feature = "avx512f", target_feature = "avx2", target_feature = "fma"))
    }
}

/// Whether AVX512-BF16 is usable together with the AVX-512F/BW/VL the bf16 kernels also use.
///
/// With `std` this is run-time detection (CPUID and the OS's XSAVE state, cached by std). Without
/// `std`, AVX-512F itself is a compile-time property (a build that enables it assumes the OS
/// keeps the zmm state), so only the extensions on top of it are read from CPUID, once.
#[inline]
pub(super) fn has_avx512_bf16() -> bool {
    #[cfg(feature = "std")]
    {
        has_avx512f()
            && std::is_x86_feature_detected!("avx512bw")
            && std::is_x86_feature_detected!("avx512vl")
            && std::is_x86_feature_detected!("avx512bf16")
    }
    #[cfg(not(feature = "std"))]
    {
        has_avx512f() && cpuid_bf16_cached()
    }
}

/// CPUID: AVX512BW (leaf 7.0 EBX bit 30), AVX512VL (leaf 7.0 EBX bit 31) and AVX512_BF16 (leaf
/// 7.1 EAX bit 5), each unless the build enables it already. Cached: CPUID is slow, and traps
/// to the hypervisor in a virtual machine.
#[cfg(not(feature = "std"))]
fn cpuid_bf16_cached() -> bool {
    use core::sync::atomic::{AtomicU8, Ordering};
    static CACHE: AtomicU8 = AtomicU8::new(0);
    if cfg!(all(target_feature = "avx512bw", target_feature = "avx512vl", target_feature = "avx512bf16")) {
        return true;
    }
    match CACHE.load(Ordering::Relaxed) {
        1 => return false,
        2 => return true,
        _ => {}
    }
    // `__cpuid` / `__cpuid_count` are safe functions in newer Rust and `unsafe` ones in older.
    #[allow(unused_unsafe)]
    // Safety: CPUID exists on every x86-64 CPU; it only reads identification registers, and leaf
    // 7 is queried only when the maximum basic leaf reaches it.
    let yes = unsafe {
        let max_leaf = __cpuid(0).eax;
        if max_leaf < 7 {
            false
        } else {
            let l7 = __cpuid_count(7, 0);
            let bw = l7.ebx & (1 << 30) != 0;
            let vl = l7.ebx & (1 << 31) != 0;
            // Leaf 7 EAX is the highest sub-leaf.
            let bf16 = l7.eax >= 1 && __cpuid_count(7, 1).eax & (1 << 5) != 0;
            bw && vl && bf16
        }
    };
    CACHE.store(if yes { 2 } else { 1 }, Ordering::Relaxed);
    yes
}

/// Token for [`Isa::Avx2`] (AVX2 + FMA, 8 lanes).
#[derive(Clone, Copy, Debug)]
pub struct Avx2(());

/// Token for [`Isa::Avx512`] (AVX-512F, 16 lanes).
#[derive(Clone, Copy, Debug)]
pub struct Avx512(());

/// `[-1; 8]` followed by `[0; 8]`: loading 8 `i32` from offset `8 - n` gives an `n`-lane mask.
static MASK_TABLE: [i32; 16] = [-1, -1, -1, -1, -1, -1, -1, -1, 0, 0, 0, 0, 0, 0, 0, 0];

#[inline(always)]
fn avx2_mask(n: usize) -> __m256i {
    let n = n.min(8);
    // Safety: `8 - n <= 8`, so the 8 i32 read lie inside the 16-entry table; the token that
    // calls this proves AVX is available.
    unsafe { _mm256_loadu_si256(MASK_TABLE.as_ptr().add(8 - n) as *const __m256i) }
}

// Safety: `try_new` returns a token only when AVX2 and FMA are detected; every method below uses
// only AVX/AVX2/FMA instructions; masked loads/stores touch only the first `n` lanes (AVX masked
// moves do not fault on masked-out elements).
unsafe impl Simd for Avx2 {
    const ISA: Isa = Isa::Avx2;
    const LANES: usize = 8;
    type F32 = __m256;

    #[inline(always)]
    fn try_new() -> Option<Self> {
        has_avx2_fma().then_some(Avx2(()))
    }

    #[inline(always)]
    fn vectorize<Op: SimdOp>(self, op: Op) -> Op::Output {
        #[target_feature(enable = "avx2,fma")]
        #[inline]
        unsafe fn imp<Op: SimdOp>(s: Avx2, op: Op) -> Op::Output {
            op.eval(s)
        }
        // Safety: the token proves AVX2 and FMA are available.
        unsafe { imp(self, op) }
    }

    #[inline(always)]
    fn splat(self, x: f32) -> __m256 {
        // Safety: the token proves AVX2+FMA are available.
        unsafe { _mm256_set1_ps(x) }
    }
    #[inline(always)]
    fn prefetch(self, p: *const f32) {
        // Safety: PREFETCHT0 is an SSE hint (every x86-64 CPU); it never faults or reads
        // memory observably, whatever the address.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(p as *const i8) }
    }
    #[inline(always)]
    unsafe fn load(self, p: *const f32) -> __m256 {
        // Safety: the caller guarantees 8 readable f32s; AVX available.
        unsafe { _mm256_loadu_ps(p) }
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f32, v: __m256) {
        // Safety: the caller guarantees 8 writable f32s; AVX available.
        unsafe { _mm256_storeu_ps(p, v) }
    }
    #[inline(always)]
    unsafe fn load_partial(self, p: *const f32, n: usize) -> __m256 {
        // Safety: masked-out lanes are not accessed; the caller guarantees `n` readable f32s.
        unsafe { _mm256_maskload_ps(p, avx2_mask(n)) }
    }
    #[inline(always)]
    unsafe fn store_partial(self, p: *mut f32, n: usize, v: __m256) {
        // Safety: masked-out lanes are not accessed; the caller guarantees `n` writable f32s.
        unsafe { _mm256_maskstore_ps(p, avx2_mask(n), v) }
    }
    #[inline(always)]
    unsafe fn broadcast(self, p: *const f32) -> __m256 {
        // Safety: the caller guarantees one readable f32; AVX available.
        unsafe { _mm256_broadcast_ss(&*p) }
    }
    #[inline(always)]
    fn add(self, a: __m256, b: __m256) -> __m256 {
        // Safety: AVX available (token).
        unsafe { _mm256_add_ps(a, b) }
    }
    #[inline(always)]
    fn sub(self, a: __m256, b: __m256) -> __m256 {
        // Safety: AVX available (token).
        unsafe { _mm256_sub_ps(a, b) }
    }
    #[inline(always)]
    fn mul(self, a: __m256, b: __m256) -> __m256 {
        // Safety: AVX available (token).
        unsafe { _mm256_mul_ps(a, b) }
    }
    #[inline(always)]
    fn div(self, a: __m256, b: __m256) -> __m256 {
        // Safety: AVX available (token).
        unsafe { _mm256_div_ps(a, b) }
    }
    #[inline(always)]
    fn fma(self, a: __m256, b: __m256, c: __m256) -> __m256 {
        // Safety: FMA available (token).
        unsafe { _mm256_fmadd_ps(a, b, c) }
    }
    #[inline(always)]
    fn max(self, a: __m256, b: __m256) -> __m256 {
        // Safety: AVX available (token). MAXPS returns the second operand unless a > b.
        unsafe { _mm256_max_ps(a, b) }
    }
    #[inline(always)]
    fn min(self, a: __m256, b: __m256) -> __m256 {
        // Safety: AVX available (token). MINPS returns the second operand unless a < b.
        unsafe { _mm256_min_ps(a, b) }
    }
    #[inline(always)]
    fn abs(self, a: __m256) -> __m256 {
        // Safety: AVX available (token).
        unsafe { _mm256_andnot_ps(_mm256_set1_ps(-0.0), a) }
    }
    #[inline(always)]
    fn copysign(self, mag: __m256, sign: __m256) -> __m256 {
        // Safety: AVX available (token).
        unsafe {
            let m = _mm256_set1_ps(-0.0);
            _mm256_or_ps(_mm256_andnot_ps(m, mag), _mm256_and_ps(m, sign))
        }
    }
    #[inline(always)]
    fn select_lt(self, a: __m256, b: __m256, t: __m256, f: __m256) -> __m256 {
        // Safety: AVX available (token).
        unsafe { _mm256_blendv_ps(f, t, _mm256_cmp_ps::<_CMP_LT_OQ>(a, b)) }
    }
    #[inline(always)]
    fn pow2i(self, n: __m256) -> __m256 {
        // Safety: AVX2 available (token).
        unsafe {
            let i = _mm256_add_epi32(_mm256_cvttps_epi32(n), _mm256_set1_epi32(127));
            _mm256_castsi256_ps(_mm256_slli_epi32::<23>(i))
        }
    }
    #[inline(always)]
    fn reduce_add(self, a: __m256) -> f32 {
        // Safety: AVX available (token).
        unsafe {
            let s = _mm_add_ps(_mm256_castps256_ps128(a), _mm256_extractf128_ps::<1>(a));
            let s = _mm_add_ps(s, _mm_movehl_ps(s, s));
            let s = _mm_add_ss(s, _mm_shuffle_ps::<0b01>(s, s));
            _mm_cvtss_f32(s)
        }
    }
    #[inline(always)]
    fn interleave(self, a: __m256, b: __m256) -> (__m256, __m256) {
        // Safety: AVX available (token).
        unsafe {
            let lo = _mm256_unpacklo_ps(a, b); // a0 b0 a1 b1 | a4 b4 a5 b5
            let hi = _mm256_unpackhi_ps(a, b); // a2 b2 a3 b3 | a6 b6 a7 b7
            (_mm256_permute2f128_ps::<0x20>(lo, hi), _mm256_permute2f128_ps::<0x31>(lo, hi))
        }
    }
    #[inline(always)]
    fn deinterleave(self, a: __m256, b: __m256) -> (__m256, __m256) {
        // Safety: AVX2 available (token).
        unsafe {
            let ev = _mm256_shuffle_ps::<0b10_00_10_00>(a, b); // a0 a2 b0 b2 | a4 a6 b4 b6
            let od = _mm256_shuffle_ps::<0b11_01_11_01>(a, b); // a1 a3 b1 b3 | a5 a7 b5 b7
            let fix = |v: __m256| _mm256_castpd_ps(_mm256_permute4x64_pd::<0b11_01_10_00>(_mm256_castps_pd(v)));
            (fix(ev), fix(od))
        }
    }
}

// Safety: `try_new` returns a token only when AVX-512F (and AVX2+FMA) are detected; every method
// below uses only those instructions; masked loads/stores touch only the first `n` lanes
// (AVX-512 masked moves suppress faults on masked-out elements).
unsafe impl Simd for Avx512 {
    const ISA: Isa = Isa::Avx512;
    const LANES: usize = 16;
    type F32 = __m512;

    #[inline(always)]
    fn try_new() -> Option<Self> {
        has_avx512f().then_some(Avx512(()))
    }

    #[inline(always)]
    fn vectorize<Op: SimdOp>(self, op: Op) -> Op::Output {
        #[target_feature(enable = "avx512f,avx2,fma")]
        #[inline]
        unsafe fn imp<Op: SimdOp>(s: Avx512, op: Op) -> Op::Output {
            op.eval(s)
        }
        // Safety: the token proves AVX-512F, AVX2 and FMA are available.
        unsafe { imp(self, op) }
    }

    #[inline(always)]
    fn splat(self, x: f32) -> __m512 {
        // Safety: the token proves AVX-512F is available.
        unsafe { _mm512_set1_ps(x) }
    }
    #[inline(always)]
    fn prefetch(self, p: *const f32) {
        // Safety: PREFETCHT0 is an SSE hint (every x86-64 CPU); it never faults or reads
        // memory observably, whatever the address.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(p as *const i8) }
    }
    #[inline(always)]
    unsafe fn load(self, p: *const f32) -> __m512 {
        // Safety: the caller guarantees 16 readable f32s; AVX-512F available.
        unsafe { _mm512_loadu_ps(p) }
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f32, v: __m512) {
        // Safety: the caller guarantees 16 writable f32s; AVX-512F available.
        unsafe { _mm512_storeu_ps(p, v) }
    }
    #[inline(always)]
    unsafe fn load_partial(self, p: *const f32, n: usize) -> __m512 {
        let k = ((1u32 << n.min(16)) - 1) as __mmask16;
        // Safety: masked-out lanes are not accessed; the caller guarantees `n` readable f32s.
        unsafe { _mm512_maskz_loadu_ps(k, p) }
    }
    #[inline(always)]
    unsafe fn store_partial(self, p: *mut f32, n: usize, v: __m512) {
        let k = ((1u32 << n.min(16)) - 1) as __mmask16;
        // Safety: masked-out lanes are not accessed; the caller guarantees `n` writable f32s.
        unsafe { _mm512_mask_storeu_ps(p, k, v) }
    }
    #[inline(always)]
    fn add(self, a: __m512, b: __m512) -> __m512 {
        // Safety: AVX-512F available (token).
        unsafe { _mm512_add_ps(a, b) }
    }
    #[inline(always)]
    fn sub(self, a: __m512, b: __m512) -> __m512 {
        // Safety: AVX-512F available (token).
        unsafe { _mm512_sub_ps(a, b) }
    }
    #[inline(always)]
    fn mul(self, a: __m512, b: __m512) -> __m512 {
        // Safety: AVX-512F available (token).
        unsafe { _mm512_mul_ps(a, b) }
    }
    #[inline(always)]
    fn div(self, a: __m512, b: __m512) -> __m512 {
        // Safety: AVX-512F available (token).
        unsafe { _mm512_div_ps(a, b) }
    }
    #[inline(always)]
    fn fma(self, a: __m512, b: __m512, c: __m512) -> __m512 {
        // Safety: AVX-512F available (token).
        unsafe { _mm512_fmadd_ps(a, b, c) }
    }
    #[inline(always)]
    fn max(self, a: __m512, b: __m512) -> __m512 {
        // Safety: AVX-512F available (token). VMAXPS returns the second operand unless a > b.
        unsafe { _mm512_max_ps(a, b) }
    }
    #[inline(always)]
    fn min(self, a: __m512, b: __m512) -> __m512 {
        // Safety: AVX-512F available (token). VMINPS returns the second operand unless a < b.
        unsafe { _mm512_min_ps(a, b) }
    }
    #[inline(always)]
    fn abs(self, a: __m512) -> __m512 {
        // Safety: AVX-512F available (token).
        unsafe { _mm512_abs_ps(a) }
    }
    #[inline(always)]
    fn copysign(self, mag: __m512, sign: __m512) -> __m512 {
        // Safety: AVX-512F available (token).
        unsafe {
            let m = _mm512_set1_epi32(i32::MIN);
            let mag = _mm512_andnot_si512(m, _mm512_castps_si512(mag));
            let sign = _mm512_and_si512(m, _mm512_castps_si512(sign));
            _mm512_castsi512_ps(_mm512_or_si512(mag, sign))
        }
    }
    #[inline(always)]
    fn select_lt(self, a: __m512, b: __m512, t: __m512, f: __m512) -> __m512 {
        // Safety: AVX-512F available (token).
        unsafe { _mm512_mask_blend_ps(_mm512_cmp_ps_mask::<_CMP_LT_OQ>(a, b), f, t) }
    }
    #[inline(always)]
    fn pow2i(self, n: __m512) -> __m512 {
        // Safety: AVX-512F available (token).
        unsafe {
            let i = _mm512_add_epi32(_mm512_cvttps_epi32(n), _mm512_set1_epi32(127));
            _mm512_castsi512_ps(_mm512_slli_epi32::<23>(i))
        }
    }
    #[inline(always)]
    fn reduce_add(self, a: __m512) -> f32 {
        // Safety: AVX-512F available (token).
        unsafe { _mm512_reduce_add_ps(a) }
    }
    #[inline(always)]
    fn interleave(self, a: __m512, b: __m512) -> (__m512, __m512) {
        // Safety: AVX-512F available (token).
        unsafe {
            let lo = _mm512_setr_epi32(0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23);
            let hi = _mm512_setr_epi32(8, 24, 9, 25, 10, 26, 11, 27, 12, 28, 13, 29, 14, 30, 15, 31);
            (_mm512_permutex2var_ps(a, lo, b), _mm512_permutex2var_ps(a, hi, b))
        }
    }
    #[inline(always)]
    fn deinterleave(self, a: __m512, b: __m512) -> (__m512, __m512) {
        // Safety: AVX-512F available (token).
        unsafe {
            let ev = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
            let od = _mm512_setr_epi32(1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31);
            (_mm512_permutex2var_ps(a, ev, b), _mm512_permutex2var_ps(a, od, b))
        }
    }
}

/// Token for AVX512-BF16 (with AVX-512F/BW/VL): the proof that bf16 dot products can run.
///
/// Unlike the [`Simd`] tokens it does not stand for a whole [`Isa`]: it only offers the few pair
/// operations the bf16 GEMM needs, next to the [`Avx512`] token it implies ([`Avx512Bf16::f32`]).
#[derive(Clone, Copy, Debug)]
pub struct Avx512Bf16(());

/// 32 bf16 values in one zmm register as 16 pairs: 32-bit lane `i` holds element `2i` in its low
/// half and element `2i + 1` in its high half (the operand layout of `VDPBF16PS`).
#[derive(Clone, Copy, Debug)]
pub struct Bf16Pairs(__m512i);

/// A computation run with [`Avx512Bf16::vectorize`] (the bf16 twin of [`SimdOp`]).
pub trait Bf16Op {
    /// What the computation returns.
    type Output;
    /// Runs the computation with the bf16 and AVX-512 operations of `s`.
    fn eval(self, s: Avx512Bf16) -> Self::Output;
}

/// Reinterprets 32 packed bf16 as the intrinsics' bf16 vector type.
#[inline(always)]
fn as_bh(v: __m512i) -> __m512bh {
    // Safety: both are 64-byte plain SIMD vectors with no invalid bit patterns; this moves no
    // data and executes no instruction.
    unsafe { core::mem::transmute::<__m512i, __m512bh>(v) }
}

impl Avx512Bf16 {
    /// The token, if the running CPU (and OS) support AVX512-BF16, AVX512BW, AVX512VL and
    /// AVX-512F with AVX2+FMA.
    #[inline]
    pub fn try_new() -> Option<Self> {
        has_avx512_bf16().then_some(Avx512Bf16(()))
    }

    /// The AVX-512F token this one implies (for the f32 side: epilogue, loads, stores).
    #[inline(always)]
    pub fn f32(self) -> Avx512 {
        Avx512(())
    }

    /// Runs `op.eval(self)` inside a function compiled with AVX512-BF16, AVX512BW/VL, AVX-512F,
    /// AVX2 and FMA.
    #[inline(always)]
    pub fn vectorize<Op: Bf16Op>(self, op: Op) -> Op::Output {
        #[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512bf16,avx2,fma")]
        #[inline]
        unsafe fn imp<Op: Bf16Op>(s: Avx512Bf16, op: Op) -> Op::Output {
            op.eval(s)
        }
        // Safety: the token proves every enabled feature is available.
        unsafe { imp(self, op) }
    }

    /// All pairs zero.
    #[inline(always)]
    pub fn zero_pairs(self) -> Bf16Pairs {
        // Safety: AVX-512F available (token).
        Bf16Pairs(unsafe { _mm512_setzero_si512() })
    }

    /// Rounds `lo` and `hi` to bf16 (round to nearest even, `VCVTNE2PS2BF16`; NaN stays NaN)
    /// and interleaves them: pair `i` is `(lo[i], hi[i])`.
    #[inline(always)]
    pub fn round_pairs(self, lo: __m512, hi: __m512) -> Bf16Pairs {
        // Word `j` of the result takes word `IDX[j]` of `[bf16(lo) ; bf16(hi)]`.
        const IDX: [u16; 32] = {
            let mut t = [0u16; 32];
            let mut i = 0;
            while i < 16 {
                t[2 * i] = i as u16;
                t[2 * i + 1] = 16 + i as u16;
                i += 1;
            }
            t
        };
        // Safety: AVX512-BF16 and AVX512BW available (token); the index load reads the 64 bytes
        // of `IDX`.
        unsafe {
            let both = _mm512_cvtne2ps_pbh(hi, lo); // words 0..16 = bf16(lo), 16..32 = bf16(hi)
            let idx = _mm512_loadu_si512(IDX.as_ptr() as *const _);
            Bf16Pairs(_mm512_permutexvar_epi16(idx, core::mem::transmute::<__m512bh, __m512i>(both)))
        }
    }

    /// Loads 16 pairs (64 bytes, no alignment needed).
    ///
    /// # Safety
    /// `p` must be valid for reading 16 `u32`s.
    #[inline(always)]
    pub unsafe fn load_pairs(self, p: *const u32) -> Bf16Pairs {
        // Safety: the caller guarantees 64 readable bytes; AVX-512F available (token).
        Bf16Pairs(unsafe { _mm512_loadu_si512(p as *const _) })
    }

    /// Stores 16 pairs (64 bytes, no alignment needed).
    ///
    /// # Safety
    /// `p` must be valid for writing 16 `u32`s.
    #[inline(always)]
    pub unsafe fn store_pairs(self, p: *mut u32, v: Bf16Pairs) {
        // Safety: the caller guarantees 64 writable bytes; AVX-512F available (token).
        unsafe { _mm512_storeu_si512(p as *mut _, v.0) }
    }

    /// One pair (a `u32` as written by [`Bf16Pairs`] packing) in every lane.
    ///
    /// # Safety
    /// `p` must be valid for reading one `u32`.
    #[inline(always)]
    pub unsafe fn broadcast_pair(self, p: *const u32) -> Bf16Pairs {
        // Safety: the caller guarantees `p` is readable; AVX-512F available (token).
        Bf16Pairs(unsafe { _mm512_set1_epi32(*p as i32) })
    }

    /// `acc[i] + a.hi[i] * b.hi[i] + a.lo[i] * b.lo[i]` per lane (`VDPBF16PS`: the products are
    /// exact in f32, each addition rounds to nearest even; denormal inputs and results are
    /// flushed to zero).
    #[inline(always)]
    pub fn dot_pairs(self, acc: __m512, a: Bf16Pairs, b: Bf16Pairs) -> __m512 {
        // Safety: AVX512-BF16 available (token).
        unsafe { _mm512_dpbf16_ps(acc, as_bh(a.0), as_bh(b.0)) }
    }
}

// ---------------------------------------------------------------------------------------------
// AMX-BF16 (Intel Advanced Matrix Extensions) for the bf16 GEMM.

/// Whether AMX-BF16 tiles can be used by this process: AVX512-BF16 (the B packing and the f32
/// epilogue use it), CPUID leaf 7.0 EDX bits 22 (AMX-BF16) and 24 (AMX-TILE), the OS enabling
/// XTILECFG / XTILEDATA in XCR0 (bits 17 and 18, read with `XGETBV` after checking OSXSAVE),
/// and Linux granting the tile-data permission to the process (`arch_prctl(ARCH_REQ_XCOMP_PERM,
/// XFEATURE_XTILEDATA)`, requested once). Cached in an atomic. Always false without `std` or off
/// Linux (no way to ask for the permission there).
#[inline]
pub(super) fn has_amx_bf16() -> bool {
    #[cfg(all(feature = "std", target_os = "linux"))]
    {
        amx_linux::available()
    }
    #[cfg(not(all(feature = "std", target_os = "linux")))]
    {
        false
    }
}

#[cfg(all(feature = "std", target_os = "linux"))]
mod amx_linux {
    use core::arch::asm;
    use core::arch::x86_64::{__cpuid, __cpuid_count, _xgetbv};
    use core::sync::atomic::{AtomicU8, Ordering};

    /// `arch_prctl` codes (linux/arch/x86/include/uapi/asm/prctl.h) and the tile-data state
    /// component.
    const SYS_ARCH_PRCTL: i64 = 158;
    const ARCH_GET_XCOMP_PERM: i64 = 0x1022;
    const ARCH_REQ_XCOMP_PERM: i64 = 0x1023;
    const XFEATURE_XTILEDATA: i64 = 18;

    pub(super) fn available() -> bool {
        static CACHE: AtomicU8 = AtomicU8::new(0);
        match CACHE.load(Ordering::Relaxed) {
            1 => return false,
            2 => return true,
            _ => {}
        }
        let yes = super::has_avx512_bf16() && cpu_and_os_have_amx() && request_permission();
        CACHE.store(if yes { 2 } else { 1 }, Ordering::Relaxed);
        yes
    }

    /// CPUID AMX-BF16 + AMX-TILE, and XCR0 with XTILECFG (bit 17) and XTILEDATA (bit 18).
    fn cpu_and_os_have_amx() -> bool {
        // `__cpuid` / `__cpuid_count` are safe functions in newer Rust and `unsafe` ones in older.
        #[allow(unused_unsafe)]
        // Safety: CPUID exists on every x86-64 CPU and only reads identification registers; leaf
        // 7 is queried only when the maximum basic leaf reaches it.
        let (cpu, osxsave) = unsafe {
            let max_leaf = __cpuid(0).eax;
            let osxsave = __cpuid(1).ecx & (1 << 27) != 0;
            let cpu = max_leaf >= 7 && {
                let edx = __cpuid_count(7, 0).edx;
                edx & (1 << 22) != 0 && edx & (1 << 24) != 0
            };
            (cpu, osxsave)
        };
        if !cpu || !osxsave {
            return false;
        }
        #[target_feature(enable = "xsave")]
        unsafe fn xcr0() -> u64 {
            // Safety: the caller checked CPUID.1:ECX.OSXSAVE, so XGETBV is enabled.
            unsafe { _xgetbv(0) }
        }
        // Safety: OSXSAVE (checked above) implies XSAVE and an enabled XGETBV.
        let xcr0 = unsafe { xcr0() };
        xcr0 & (1 << 17) != 0 && xcr0 & (1 << 18) != 0
    }

    /// `arch_prctl(code, arg)` through the raw system call (no libc dependency).
    fn arch_prctl(code: i64, arg: i64) -> i64 {
        let ret: i64;
        // Safety: system call 158 (arch_prctl) with the GET/REQ_XCOMP_PERM codes only reads its
        // arguments (GET writes one u64 at `arg`, a valid pointer the caller passes); the kernel
        // clobbers rcx and r11, declared here; no stack is used.
        unsafe {
            asm!("syscall", inlateout("rax") SYS_ARCH_PRCTL => ret, in("rdi") code, in("rsi") arg,
                 lateout("rcx") _, lateout("r11") _, options(nostack));
        }
        ret
    }

    /// Asks for the tile-data permission (per process; threads created later inherit it), then
    /// reads the granted set back.
    fn request_permission() -> bool {
        if arch_prctl(ARCH_REQ_XCOMP_PERM, XFEATURE_XTILEDATA) != 0 {
            return false;
        }
        let mut granted: u64 = 0;
        let r = arch_prctl(ARCH_GET_XCOMP_PERM, &mut granted as *mut u64 as i64);
        r == 0 && granted & (1 << XFEATURE_XTILEDATA) != 0
    }
}

/// Token for AMX-BF16 (with the AVX512-BF16 it is used with): the proof that the CPU has tiles,
/// the OS saves them and this process may use them ([`crate::simd::amx_bf16_available`]).
///
/// The tile operations are `asm!` (the AMX intrinsics are unstable in Rust), one function per
/// instruction and tile register. The bf16 GEMM uses a fixed register plan: `tmm0..tmm3` are
/// the 2 x 2 accumulator tiles (C, 16 rows x 16 f32), `tmm4` / `tmm5` the two A tiles (16 rows x
/// 16 bf16 pairs), `tmm6` / `tmm7` the two B tiles (16 pair rows x 16 columns).
#[derive(Clone, Copy, Debug)]
pub struct AmxBf16(());

/// A 64-byte tile configuration for `LDTILECFG`.
#[derive(Clone, Debug)]
#[repr(C, align(64))]
pub struct TileConfig([u8; 64]);

impl TileConfig {
    /// Palette 1 with all eight tiles 16 rows x 64 bytes (the largest shape; every tile of the
    /// bf16 GEMM has it).
    pub fn full() -> Self {
        let mut c = [0u8; 64];
        c[0] = 1;
        for t in 0..8 {
            c[16 + 2 * t] = 64; // colsb (u16, little endian)
            c[48 + t] = 16; // rows
        }
        TileConfig(c)
    }
}

impl AmxBf16 {
    /// The token, if this process can use AMX-BF16 ([`crate::simd::amx_bf16_available`]; the first call asks the OS
    /// for the tile permission).
    #[inline]
    pub fn try_new() -> Option<Self> {
        has_amx_bf16().then_some(AmxBf16(()))
    }

    /// The AVX512-BF16 token this one implies.
    #[inline(always)]
    pub fn bf16(self) -> Avx512Bf16 {
        Avx512Bf16(())
    }

    /// `LDTILECFG`: configures the tiles of the calling thread.
    ///
    /// # Safety
    /// None beyond the token (permission granted); every other tile operation needs a loaded
    /// configuration on the same thread, and [`AmxBf16::release`] should follow.
    #[inline(always)]
    pub unsafe fn configure(self, cfg: &TileConfig) {
        // Safety: the token proves AMX-TILE and the permission; `cfg` is 64 readable, 64-byte
        // aligned bytes with a valid palette-1 configuration (`TileConfig::full`).
        unsafe { core::arch::asm!("ldtilecfg [{cfg}]", cfg = in(reg) cfg.0.as_ptr(), options(nostack, readonly, preserves_flags)) }
    }

    /// `TILERELEASE`: returns the tiles of the calling thread to the init state.
    #[inline(always)]
    pub fn release(self) {
        // Safety: the token proves AMX-TILE; TILERELEASE is valid with or without a configuration
        // and touches no memory.
        unsafe { core::arch::asm!("tilerelease", options(nostack, nomem, preserves_flags)) }
    }
}

/// `TILEZERO`, `TILELOADD` and `TILESTORED` for one tile register each.
macro_rules! amx_tile_io {
    ($($zero:ident, $load:ident, $store:ident => $t:literal;)*) => {
        // Every tile register's instructions, whether the GEMM's plan uses that register or not.
        #[cfg_attr(not(feature = "internals"), allow(dead_code))]
        impl AmxBf16 {
            $(
                #[doc = concat!("`TILEZERO tmm", $t, "`.")]
                ///
                /// # Safety
                /// A tile configuration is loaded on this thread ([`AmxBf16::configure`]).
                #[inline(always)]
                pub unsafe fn $zero(self) {
                    // Safety: configuration loaded (caller), AMX-TILE (token); no memory access.
                    unsafe { core::arch::asm!(concat!("tilezero tmm", $t), options(nostack, nomem, preserves_flags)) }
                }

                #[doc = concat!("`TILELOADD tmm", $t, "`: 16 rows of 64 bytes from `base`, `stride` bytes apart.")]
                ///
                /// # Safety
                /// A tile configuration is loaded on this thread; `base + r * stride` is valid
                /// for reading 64 bytes for every row `r < 16`.
                #[inline(always)]
                pub unsafe fn $load(self, base: *const u32, stride: usize) {
                    // Safety: configuration loaded and 16 rows x 64 bytes readable (caller).
                    unsafe {
                        core::arch::asm!(concat!("tileloadd tmm", $t, ", [{base} + {stride}*1]"),
                            base = in(reg) base, stride = in(reg) stride, options(nostack, readonly, preserves_flags))
                    }
                }

                #[doc = concat!("`TILESTORED tmm", $t, "`: 16 rows of 64 bytes to `base`, `stride` bytes apart.")]
                ///
                /// # Safety
                /// A tile configuration is loaded on this thread; `base + r * stride` is valid
                /// for writing 64 bytes for every row `r < 16`.
                #[inline(always)]
                pub unsafe fn $store(self, base: *mut f32, stride: usize) {
                    // Safety: configuration loaded and 16 rows x 64 bytes writable (caller).
                    unsafe {
                        core::arch::asm!(concat!("tilestored [{base} + {stride}*1], tmm", $t),
                            base = in(reg) base, stride = in(reg) stride, options(nostack, preserves_flags))
                    }
                }
            )*
        }
    };
}

amx_tile_io! {
    zero0, load0, store0 => "0";
    zero1, load1, store1 => "1";
    zero2, load2, store2 => "2";
    zero3, load3, store3 => "3";
    zero4, load4, store4 => "4";
    zero5, load5, store5 => "5";
    zero6, load6, store6 => "6";
    zero7, load7, store7 => "7";
}

/// `TDPBF16PS` for the accumulator / A / B register triples of the GEMM's plan.
macro_rules! amx_dp {
    ($($name:ident => $c:literal, $a:literal, $b:literal;)*) => {
        impl AmxBf16 {
            $(
                #[doc = concat!("`TDPBF16PS tmm", $c, ", tmm", $a, ", tmm", $b, "`: C (16 x 16 f32) += A (16 rows x 16 bf16 pairs) * B (16 pair rows x 16 columns); products exact, sums in f32 (round to nearest even, denormals flushed).")]
                ///
                /// # Safety
                /// A tile configuration is loaded on this thread.
                #[inline(always)]
                pub unsafe fn $name(self) {
                    // Safety: configuration loaded (caller), AMX-BF16 (token); registers only.
                    unsafe { core::arch::asm!(concat!("tdpbf16ps tmm", $c, ", tmm", $a, ", tmm", $b), options(nostack, nomem, preserves_flags)) }
                }
            )*
        }
    };
}

amx_dp! {
    dp_0_4_6 => "0", "4", "6";
    dp_1_4_7 => "1", "4", "7";
    dp_2_5_6 => "2", "5", "6";
    dp_3_5_7 => "3", "5", "7";
}
