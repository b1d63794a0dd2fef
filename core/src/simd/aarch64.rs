//! aarch64 token: Advanced SIMD (NEON), 4 lanes.

use core::arch::aarch64::*;

use super::{Isa, Simd, SimdOp};

/// Whether NEON is usable (always true on the standard aarch64 targets).
#[inline]
pub(super) fn has_neon() -> bool {
    #[cfg(feature = "std")]
    {
        std::arch::is_aarch64_feature_detected!("neon")
    }
    #[cfg(not(feature = "std"))]
    {
        cfg!(target_feature = "neon")
    }
}

/// Token for [`Isa::Neon`] (4 lanes).
#[derive(Clone, Copy, Debug)]
pub struct Neon(());

// Safety: `try_new` returns a token only when NEON is available; every method uses only NEON
// instructions; the partial loads/stores go through a stack buffer and touch only `n` elements.
unsafe impl Simd for Neon {
    const ISA: Isa = Isa::Neon;
    const LANES: usize = 4;
    type F32 = float32x4_t;

    #[inline(always)]
    fn try_new() -> Option<Self> {
        has_neon().then_some(Neon(()))
    }

    #[inline(always)]
    fn vectorize<Op: SimdOp>(self, op: Op) -> Op::Output {
        #[target_feature(enable = "neon")]
        #[inline]
        unsafe fn imp<Op: SimdOp>(s: Neon, op: Op) -> Op::Output {
            op.eval(s)
        }
        // Safety: the token proves NEON is available.
        unsafe { imp(self, op) }
    }

    #[inline(always)]
    fn splat(self, x: f32) -> float32x4_t {
        // Safety: the token proves NEON is available.
        unsafe { vdupq_n_f32(x) }
    }
    #[inline(always)]
    unsafe fn load(self, p: *const f32) -> float32x4_t {
        // Safety: the caller guarantees 4 readable f32s; NEON available.
        unsafe { vld1q_f32(p) }
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f32, v: float32x4_t) {
        // Safety: the caller guarantees 4 writable f32s; NEON available.
        unsafe { vst1q_f32(p, v) }
    }
    #[inline(always)]
    unsafe fn load_partial(self, p: *const f32, n: usize) -> float32x4_t {
        let mut buf = [0.0f32; 4];
        let n = n.min(4);
        // Safety: the caller guarantees `n` readable f32s; `buf` holds 4; NEON available.
        unsafe {
            core::ptr::copy_nonoverlapping(p, buf.as_mut_ptr(), n);
            vld1q_f32(buf.as_ptr())
        }
    }
    #[inline(always)]
    unsafe fn store_partial(self, p: *mut f32, n: usize, v: float32x4_t) {
        let mut buf = [0.0f32; 4];
        let n = n.min(4);
        // Safety: the caller guarantees `n` writable f32s; `buf` holds 4; NEON available.
        unsafe {
            vst1q_f32(buf.as_mut_ptr(), v);
            core::ptr::copy_nonoverlapping(buf.as_ptr(), p, n);
        }
    }
    #[inline(always)]
    unsafe fn broadcast(self, p: *const f32) -> float32x4_t {
        // Safety: the caller guarantees one readable f32; NEON available.
        unsafe { vld1q_dup_f32(p) }
    }
    #[inline(always)]
    fn add(self, a: float32x4_t, b: float32x4_t) -> float32x4_t {
        // Safety: NEON available (token).
        unsafe { vaddq_f32(a, b) }
    }
    #[inline(always)]
    fn sub(self, a: float32x4_t, b: float32x4_t) -> float32x4_t {
        // Safety: NEON available (token).
        unsafe { vsubq_f32(a, b) }
    }
    #[inline(always)]
    fn mul(self, a: float32x4_t, b: float32x4_t) -> float32x4_t {
        // Safety: NEON available (token).
        unsafe { vmulq_f32(a, b) }
    }
    #[inline(always)]
    fn div(self, a: float32x4_t, b: float32x4_t) -> float32x4_t {
        // Safety: NEON available (token).
        unsafe { vdivq_f32(a, b) }
    }
    #[inline(always)]
    fn fma(self, a: float32x4_t, b: float32x4_t, c: float32x4_t) -> float32x4_t {
        // Safety: NEON available (token). vfmaq_f32(c, a, b) = c + a * b, fused.
        unsafe { vfmaq_f32(c, a, b) }
    }
    #[inline(always)]
    fn max(self, a: float32x4_t, b: float32x4_t) -> float32x4_t {
        // Safety: NEON available (token).
        unsafe { vbslq_f32(vcgtq_f32(a, b), a, b) }
    }
    #[inline(always)]
    fn min(self, a: float32x4_t, b: float32x4_t) -> float32x4_t {
        // Safety: NEON available (token).
        unsafe { vbslq_f32(vcltq_f32(a, b), a, b) }
    }
    #[inline(always)]
    fn abs(self, a: float32x4_t) -> float32x4_t {
        // Safety: NEON available (token).
        unsafe { vabsq_f32(a) }
    }
    #[inline(always)]
    fn copysign(self, mag: float32x4_t, sign: float32x4_t) -> float32x4_t {
        // Safety: NEON available (token).
        unsafe { vbslq_f32(vdupq_n_u32(0x8000_0000), sign, mag) }
    }
    #[inline(always)]
    fn select_lt(self, a: float32x4_t, b: float32x4_t, t: float32x4_t, f: float32x4_t) -> float32x4_t {
        // Safety: NEON available (token).
        unsafe { vbslq_f32(vcltq_f32(a, b), t, f) }
    }
    #[inline(always)]
    fn pow2i(self, n: float32x4_t) -> float32x4_t {
        // Safety: NEON available (token).
        unsafe {
            let i = vaddq_s32(vcvtq_s32_f32(n), vdupq_n_s32(127));
            vreinterpretq_f32_s32(vshlq_n_s32::<23>(i))
        }
    }
    #[inline(always)]
    fn reduce_add(self, a: float32x4_t) -> f32 {
        // Safety: NEON available (token).
        unsafe { vaddvq_f32(a) }
    }
    #[inline(always)]
    fn interleave(self, a: float32x4_t, b: float32x4_t) -> (float32x4_t, float32x4_t) {
        // Safety: NEON available (token).
        unsafe { (vzip1q_f32(a, b), vzip2q_f32(a, b)) }
    }
    #[inline(always)]
    fn deinterleave(self, a: float32x4_t, b: float32x4_t) -> (float32x4_t, float32x4_t) {
        // Safety: NEON available (token).
        unsafe { (vuzp1q_f32(a, b), vuzp2q_f32(a, b)) }
    }
}
