//! Portable fallback: four `f32` lanes in an array, written so the optimiser can map it onto
//! whatever baseline vector unit the target has (SSE2 on x86-64, for example).

use super::{Isa, Simd, SimdOp};

/// Token for [`Isa::Generic`]; always available.
#[derive(Clone, Copy, Debug, Default)]
pub struct Generic(());

impl Generic {
    /// The generic token (needs no CPU support).
    pub const fn new() -> Self {
        Generic(())
    }
}

/// Four lanes.
pub type F32x4 = [f32; 4];

#[inline(always)]
fn map2(a: F32x4, b: F32x4, f: impl Fn(f32, f32) -> f32) -> F32x4 {
    [f(a[0], b[0]), f(a[1], b[1]), f(a[2], b[2]), f(a[3], b[3])]
}

// Safety: every operation is plain Rust on arrays, so it runs on any CPU; `LANES` matches the
// array length and the pointer methods touch exactly the documented elements.
unsafe impl Simd for Generic {
    const ISA: Isa = Isa::Generic;
    const LANES: usize = 4;
    type F32 = F32x4;

    #[inline(always)]
    fn try_new() -> Option<Self> {
        Some(Generic(()))
    }

    #[inline(always)]
    fn vectorize<Op: SimdOp>(self, op: Op) -> Op::Output {
        op.eval(self)
    }

    #[inline(always)]
    fn splat(self, x: f32) -> F32x4 {
        [x; 4]
    }
    #[inline(always)]
    unsafe fn load(self, p: *const f32) -> F32x4 {
        // Safety: the caller guarantees 4 readable f32s at `p`.
        unsafe { core::ptr::read_unaligned(p as *const F32x4) }
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f32, v: F32x4) {
        // Safety: the caller guarantees 4 writable f32s at `p`.
        unsafe { core::ptr::write_unaligned(p as *mut F32x4, v) }
    }
    #[inline(always)]
    unsafe fn load_partial(self, p: *const f32, n: usize) -> F32x4 {
        let mut v = [0.0; 4];
        for (i, x) in v.iter_mut().enumerate().take(n.min(4)) {
            // Safety: i < n and the caller guarantees n readable f32s.
            *x = unsafe { *p.add(i) };
        }
        v
    }
    #[inline(always)]
    unsafe fn store_partial(self, p: *mut f32, n: usize, v: F32x4) {
        for (i, x) in v.iter().enumerate().take(n.min(4)) {
            // Safety: i < n and the caller guarantees n writable f32s.
            unsafe { *p.add(i) = *x };
        }
    }
    #[inline(always)]
    fn add(self, a: F32x4, b: F32x4) -> F32x4 {
        map2(a, b, |x, y| x + y)
    }
    #[inline(always)]
    fn sub(self, a: F32x4, b: F32x4) -> F32x4 {
        map2(a, b, |x, y| x - y)
    }
    #[inline(always)]
    fn mul(self, a: F32x4, b: F32x4) -> F32x4 {
        map2(a, b, |x, y| x * y)
    }
    #[inline(always)]
    fn div(self, a: F32x4, b: F32x4) -> F32x4 {
        map2(a, b, |x, y| x / y)
    }
    #[inline(always)]
    fn fma(self, a: F32x4, b: F32x4, c: F32x4) -> F32x4 {
        self.add(self.mul(a, b), c)
    }
    #[inline(always)]
    fn max(self, a: F32x4, b: F32x4) -> F32x4 {
        map2(a, b, |x, y| if x > y { x } else { y })
    }
    #[inline(always)]
    fn min(self, a: F32x4, b: F32x4) -> F32x4 {
        map2(a, b, |x, y| if x < y { x } else { y })
    }
    #[inline(always)]
    fn abs(self, a: F32x4) -> F32x4 {
        a.map(|x| f32::from_bits(x.to_bits() & 0x7fff_ffff))
    }
    #[inline(always)]
    fn copysign(self, mag: F32x4, sign: F32x4) -> F32x4 {
        map2(mag, sign, |m, s| f32::from_bits((m.to_bits() & 0x7fff_ffff) | (s.to_bits() & 0x8000_0000)))
    }
    #[inline(always)]
    fn select_lt(self, a: F32x4, b: F32x4, t: F32x4, f: F32x4) -> F32x4 {
        [
            if a[0] < b[0] { t[0] } else { f[0] },
            if a[1] < b[1] { t[1] } else { f[1] },
            if a[2] < b[2] { t[2] } else { f[2] },
            if a[3] < b[3] { t[3] } else { f[3] },
        ]
    }
    #[inline(always)]
    fn pow2i(self, n: F32x4) -> F32x4 {
        n.map(|x| f32::from_bits(((x as i32).wrapping_add(127) as u32) << 23))
    }
    #[inline(always)]
    fn reduce_add(self, a: F32x4) -> f32 {
        (a[0] + a[2]) + (a[1] + a[3])
    }
    #[inline(always)]
    fn interleave(self, a: F32x4, b: F32x4) -> (F32x4, F32x4) {
        ([a[0], b[0], a[1], b[1]], [a[2], b[2], a[3], b[3]])
    }
    #[inline(always)]
    fn deinterleave(self, a: F32x4, b: F32x4) -> (F32x4, F32x4) {
        ([a[0], a[2], b[0], b[2]], [a[1], a[3], b[1], b[3]])
    }
}
