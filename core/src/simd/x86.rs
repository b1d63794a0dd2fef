//! x86-64 tokens: AVX2+FMA (8 lanes) and AVX-512F (16 lanes).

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
