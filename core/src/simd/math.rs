//! Vector transcendental functions written once against [`Simd`].
//!
//! Accuracy (checked by the kernel tests against `libm` and an `f64` reference on every ISA):
//! `exp` within 2 ULP on `[-87.3, 88.0]`, `tanh` within 3 ULP everywhere, `sigmoid` within 4 ULP
//! wherever the result is a normal float (for `x < -87.3` it returns a value below `2e-38`
//! instead of the exact subnormal). NaN in gives NaN out.

use super::Simd;

/// `1.5 * 2^23`: adding it rounds a float in `(-2^22, 2^22)` to the nearest integer.
const ROUND_MAGIC: f32 = 12_582_912.0;
const LOG2E: f32 = core::f32::consts::LOG2_E;
/// `ln 2` split in a part with few mantissa bits and a correction (Cody–Waite).
const LN2_HI: f32 = 0.693_359_4;
const LN2_LO: f32 = -2.121_944_4e-4;
/// Inputs are clamped so that `2^n` stays a normal float (`n` in `-126..=127`).
const EXP_LO: f32 = -87.336_54;
const EXP_HI: f32 = 88.029_69;

/// `e^x` per lane (inputs clamped to `[-87.34, 88.03]`).
#[inline(always)]
pub fn exp<S: Simd>(s: S, x: S::F32) -> S::F32 {
    // NaN is kept: both clamps return their second operand when it is NaN.
    let x = s.min(s.splat(EXP_HI), s.max(s.splat(EXP_LO), x));
    let n = s.sub(s.fma(x, s.splat(LOG2E), s.splat(ROUND_MAGIC)), s.splat(ROUND_MAGIC));
    let r = s.fma(n, s.splat(-LN2_HI), x);
    let r = s.fma(n, s.splat(-LN2_LO), r);
    // Cephes expf polynomial on [-ln2/2, ln2/2].
    let mut p = s.splat(1.987_569_1e-4);
    p = s.fma(p, r, s.splat(1.398_199_9e-3));
    p = s.fma(p, r, s.splat(8.333_452e-3));
    p = s.fma(p, r, s.splat(4.166_579_6e-2));
    p = s.fma(p, r, s.splat(1.666_666_5e-1));
    p = s.fma(p, r, s.splat(0.5));
    let r2 = s.mul(r, r);
    let y = s.add(s.fma(p, r2, r), s.splat(1.0));
    s.mul(y, s.pow2i(n))
}

/// Below this magnitude `tanh` uses an odd polynomial (there `tanh(x) < 0.5`).
const TANH_SMALL: f32 = 0.549_3;

/// `tanh(x)` per lane.
#[inline(always)]
pub fn tanh<S: Simd>(s: S, x: S::F32) -> S::F32 {
    let a = s.abs(x);
    // |x| >= 0.5493: 1 - 2 / (e^{2|x|} + 1), no cancellation since the result is >= 0.5.
    let e = exp(s, s.add(a, a));
    let one = s.splat(1.0);
    let big = s.sub(one, s.div(s.splat(2.0), s.add(e, one)));
    let big = s.copysign(big, x);
    // |x| < 0.5493: x + x^3 P(x^2), P a minimax fit of (tanh(x) - x) / x^3 (< 1 ULP).
    let t = s.mul(x, x);
    let mut p = s.splat(2.382_986_5e-3);
    p = s.fma(p, t, s.splat(-8.403_625e-3));
    p = s.fma(p, t, s.splat(2.177_977_6e-2));
    p = s.fma(p, t, s.splat(-5.395_925e-2));
    p = s.fma(p, t, s.splat(1.333_329_1e-1));
    p = s.fma(p, t, s.splat(-0.333_333_3));
    let small = s.fma(s.mul(x, t), p, x);
    s.select_lt(a, s.splat(TANH_SMALL), small, big)
}

/// `1 / (1 + e^{-x})` per lane.
#[inline(always)]
pub fn sigmoid<S: Simd>(s: S, x: S::F32) -> S::F32 {
    let one = s.splat(1.0);
    let e = exp(s, s.sub(s.zero(), x));
    s.div(one, s.add(one, e))
}

/// `max(x, 0)` per lane; NaN gives 0 and `-0.0` gives `+0.0`, like the scalar reference.
#[inline(always)]
pub fn relu<S: Simd>(s: S, x: S::F32) -> S::F32 {
    s.max(x, s.zero())
}
