//! Portable SIMD layer: the only module (with its children) that touches `core::arch`.
//!
//! * [`Isa`] names an instruction set; [`detect`] picks the best one the host can run (runtime
//!   detection under `std`, compile-time `cfg!(target_feature)` without it) and [`available`]
//!   lists every one the host can run, so tests and benches can force each in turn.
//! * [`Simd`] is an `unsafe trait` implemented by zero-sized *tokens* (one per ISA). A token can
//!   only be obtained from [`Simd::try_new`], which checks that the CPU supports the ISA, so holding
//!   one is the proof that its vector operations are sound to execute.
//! * Kernels are written once, generic over `S: Simd`, as a [`SimdOp`]. [`Simd::vectorize`] runs
//!   an op inside a function compiled with the ISA's target features, so every `#[inline(always)]`
//!   vector operation the op uses is inlined into straight-line SIMD code. [`dispatch`] picks the
//!   token for an [`Isa`] value at run time.
//! * [`math`] holds vector `exp`, `tanh` and `sigmoid` written against the trait.
//! * [`Widen`] widens f16, bf16 and scaled int8 weights to `f32` (exactly, the same bits on
//!   every ISA): `VCVTPH2PS` with AVX-512F or F16C, portable scalar code elsewhere.
//!
//! The opt-in bf16 head path has its own token, [`Avx512Bf16`] (x86-64 only), with the few pair
//! operations (`VCVTNE2PS2BF16`, `VDPBF16PS`) the bf16 GEMM of [`crate::kernels`] is built from;
//! [`bf16_available`] tells whether this host can run it. Where the CPU has AMX-BF16, the OS
//! saves the tile state and Linux grants the process the tile permission (`std` only),
//! [`AmxBf16`] wraps the tile instructions (`LDTILECFG`, `TILELOADD`, `TDPBF16PS`, ...) as
//! `asm!`, and [`amx_bf16_available`] tells whether the GEMM may use them.
//!
//! wasm `simd128` is compile-time only (a `+simd128` build or not; a `+simd128,+relaxed-simd`
//! build is still [`Isa::Simd128`], with `f32x4.relaxed_madd` as its `fma`); NEON is always
//! present on aarch64.

#[cfg(target_arch = "aarch64")]
mod aarch64;
mod generic;
pub mod math;
#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
mod wasm32;
mod widen;
#[cfg(target_arch = "x86_64")]
mod x86;

#[cfg(target_arch = "aarch64")]
pub use aarch64::Neon;
pub use generic::Generic;
pub use widen::{bf16_to_f32, f16_to_f32, widens_in_hardware, Widen};
#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
pub use wasm32::Simd128;
#[cfg(target_arch = "x86_64")]
pub use x86::{AmxBf16, Avx2, Avx512, Avx512Bf16, Bf16Op, TileConfig};
#[cfg(target_arch = "x86_64")]
#[cfg_attr(not(feature = "internals"), allow(unused_imports))]
pub use x86::Bf16Pairs;

use alloc::vec::Vec;

/// An instruction set the kernels have code for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Isa {
    /// Portable scalar/array code; always available.
    Generic,
    /// x86-64 AVX2 together with FMA.
    Avx2,
    /// x86-64 AVX-512F (the kernels also use AVX2+FMA, which every AVX-512F CPU has).
    Avx512,
    /// aarch64 Advanced SIMD.
    Neon,
    /// WebAssembly 128-bit SIMD (compile-time: `-C target-feature=+simd128`; adding
    /// `+relaxed-simd` makes `fma` the relaxed, possibly fused, multiply-add).
    Simd128,
}

/// Every ISA, best first (the order [`detect`] tries them in).
const ALL: [Isa; 5] = [Isa::Avx512, Isa::Avx2, Isa::Neon, Isa::Simd128, Isa::Generic];

impl Isa {
    /// Stable lower-case name: `generic`, `avx2`, `avx512`, `neon`, `simd128`.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Generic => "generic",
            Isa::Avx2 => "avx2",
            Isa::Avx512 => "avx512",
            Isa::Neon => "neon",
            Isa::Simd128 => "simd128",
        }
    }

    /// Parses a name written by [`Isa::name`] (ASCII case-insensitive, surrounding blanks ignored).
    pub fn from_name(s: &str) -> Option<Isa> {
        let s = s.trim();
        ALL.into_iter().find(|isa| isa.name().eq_ignore_ascii_case(s))
    }

    /// Whether this host can run code for the ISA.
    pub fn is_available(self) -> bool {
        match self {
            Isa::Generic => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => x86::has_avx2_fma(),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => x86::has_avx512f(),
            #[cfg(target_arch = "aarch64")]
            Isa::Neon => aarch64::has_neon(),
            #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
            Isa::Simd128 => true,
            #[allow(unreachable_patterns)]
            _ => false,
        }
    }

    /// The ISA an [`Engine`](crate::Engine) picks when [`EngineOptions::isa`](crate::EngineOptions::isa)
    /// is `None`: the best one this host can run, or the one `TMNET_ISA=<name>` names (`std`
    /// only; an unknown or unavailable name is ignored). Detected once and cached; without `std`
    /// the choice is made at compile time from `cfg!(target_feature)`.
    pub fn detect() -> Isa {
        detect()
    }

    /// The best ISA this host can run, ignoring `TMNET_ISA`.
    pub fn best() -> Isa {
        best()
    }

    /// Every ISA this host can run, best first; always ends with [`Isa::Generic`].
    pub fn available() -> Vec<Isa> {
        available()
    }

    fn to_u8(self) -> u8 {
        match self {
            Isa::Generic => 1,
            Isa::Avx2 => 2,
            Isa::Avx512 => 3,
            Isa::Neon => 4,
            Isa::Simd128 => 5,
        }
    }

    fn from_u8(v: u8) -> Option<Isa> {
        Some(match v {
            1 => Isa::Generic,
            2 => Isa::Avx2,
            3 => Isa::Avx512,
            4 => Isa::Neon,
            5 => Isa::Simd128,
            _ => return None,
        })
    }
}

impl core::fmt::Display for Isa {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// The best ISA available on this host.
///
/// With `std`, CPU features are detected at run time once and cached; the environment variable
/// `TMNET_ISA=<name>` overrides the choice when that ISA is available (an unknown or unavailable
/// name is ignored and the best ISA is used). Without `std` the choice is made at compile time
/// from `cfg!(target_feature)`.
pub fn detect() -> Isa {
    use core::sync::atomic::{AtomicU8, Ordering};
    static CACHE: AtomicU8 = AtomicU8::new(0);
    if let Some(isa) = Isa::from_u8(CACHE.load(Ordering::Relaxed)) {
        return isa;
    }
    let isa = detect_uncached();
    CACHE.store(isa.to_u8(), Ordering::Relaxed);
    isa
}

fn detect_uncached() -> Isa {
    #[cfg(feature = "std")]
    {
        if let Ok(name) = std::env::var("TMNET_ISA") {
            if let Some(isa) = Isa::from_name(&name) {
                if isa.is_available() {
                    return isa;
                }
            }
        }
    }
    best()
}

/// The best available ISA, ignoring `TMNET_ISA`.
pub fn best() -> Isa {
    ALL.into_iter().find(|isa| isa.is_available()).unwrap_or(Isa::Generic)
}

/// Every ISA this host can run, best first; always ends with [`Isa::Generic`].
pub fn available() -> Vec<Isa> {
    ALL.into_iter().filter(|isa| isa.is_available()).collect()
}

/// Whether this host can run the bf16 GEMM: x86-64 with AVX512-BF16 (and the AVX-512F/BW/VL it is
/// used with). Run-time detection with `std`; without it AVX-512F must be enabled at compile time
/// and the rest is read from CPUID. Always false on other architectures.
pub fn bf16_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        x86::has_avx512_bf16()
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether this process can run the AMX-BF16 bf16 GEMM: x86-64 with AMX-BF16 and AMX-TILE, the
/// OS saving the tile state (XCR0) and granting this process the tile permission (requested on
/// the first call, Linux with `std` only), plus [`bf16_available`]. Always false without `std`,
/// off Linux or on other architectures.
#[cfg_attr(not(feature = "internals"), allow(dead_code))]
pub fn amx_bf16_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        x86::has_amx_bf16()
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// A computation written once for every ISA.
///
/// `eval` should be `#[inline(always)]`, and so should everything it calls that does vector work,
/// so that it is compiled inside the target-feature function that [`Simd::vectorize`] provides.
pub trait SimdOp {
    /// What the computation returns.
    type Output;
    /// Runs the computation with the vector operations of `S`.
    fn eval<S: Simd>(self, s: S) -> Self::Output;
}

/// Runs `op` with the token for `isa`, or with [`Generic`] when `isa` is not available here.
#[inline]
pub fn dispatch<Op: SimdOp>(isa: Isa, op: Op) -> Op::Output {
    match isa {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => {
            if let Some(s) = Avx512::try_new() {
                return s.vectorize(op);
            }
        }
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => {
            if let Some(s) = Avx2::try_new() {
                return s.vectorize(op);
            }
        }
        #[cfg(target_arch = "aarch64")]
        Isa::Neon => {
            if let Some(s) = Neon::try_new() {
                return s.vectorize(op);
            }
        }
        #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
        Isa::Simd128 => {
            if let Some(s) = Simd128::try_new() {
                return s.vectorize(op);
            }
        }
        _ => {}
    }
    Generic::new().vectorize(op)
}

/// Vector operations on `f32` lanes for one ISA.
///
/// The operations take `self` (a zero-sized token) so that they can be safe functions: a token
/// exists only when the ISA is available. Lane-wise semantics are identical on every ISA except
/// where noted (`fma` is fused only where the hardware has FMA), so kernels give results that
/// differ between ISAs only by rounding.
///
/// # Safety
///
/// Implementors must guarantee that [`Simd::try_new`] returns `Some` only when the running CPU
/// supports every instruction the implementation executes, that no other way to construct the
/// token exists outside this module, and that `LANES` is the number of `f32` lanes in `F32`.
/// The pointer-taking methods must access exactly the memory their documentation states.
pub unsafe trait Simd: Copy + Send + Sync + core::fmt::Debug + 'static {
    /// The ISA this token stands for.
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    const ISA: Isa;
    /// Number of `f32` lanes in [`Simd::F32`].
    const LANES: usize;
    /// A vector of `LANES` `f32`s.
    type F32: Copy;

    /// The token, if the running CPU supports the ISA.
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    fn try_new() -> Option<Self>;

    /// Runs `op.eval(self)` inside a function compiled with this ISA's target features.
    fn vectorize<Op: SimdOp>(self, op: Op) -> Op::Output;

    /// All lanes set to `x`.
    fn splat(self, x: f32) -> Self::F32;
    /// All lanes zero.
    #[inline(always)]
    fn zero(self) -> Self::F32 {
        self.splat(0.0)
    }
    /// Loads `LANES` values (no alignment needed).
    ///
    /// # Safety
    /// `p` must be valid for reading `LANES` `f32`s.
    unsafe fn load(self, p: *const f32) -> Self::F32;
    /// Stores `LANES` values (no alignment needed).
    ///
    /// # Safety
    /// `p` must be valid for writing `LANES` `f32`s.
    unsafe fn store(self, p: *mut f32, v: Self::F32);
    /// Loads the first `n` lanes from `p` and sets the others to zero; reads nothing past `p + n`.
    ///
    /// # Safety
    /// `n <= LANES` and `p` must be valid for reading `n` `f32`s.
    unsafe fn load_partial(self, p: *const f32, n: usize) -> Self::F32;
    /// Stores the first `n` lanes to `p`; writes nothing past `p + n`.
    ///
    /// # Safety
    /// `n <= LANES` and `p` must be valid for writing `n` `f32`s.
    unsafe fn store_partial(self, p: *mut f32, n: usize, v: Self::F32);
    /// Loads one value into every lane.
    ///
    /// # Safety
    /// `p` must be valid for reading one `f32`.
    #[inline(always)]
    unsafe fn broadcast(self, p: *const f32) -> Self::F32 {
        // Safety: the caller guarantees `p` is readable.
        self.splat(unsafe { *p })
    }

    /// `a + b`.
    fn add(self, a: Self::F32, b: Self::F32) -> Self::F32;
    /// `a - b`.
    fn sub(self, a: Self::F32, b: Self::F32) -> Self::F32;
    /// `a * b`.
    fn mul(self, a: Self::F32, b: Self::F32) -> Self::F32;
    /// `a / b` (correctly rounded).
    fn div(self, a: Self::F32, b: Self::F32) -> Self::F32;
    /// `a * b + c`, fused (one rounding) where the ISA has FMA, else a multiply then an add.
    fn fma(self, a: Self::F32, b: Self::F32, c: Self::F32) -> Self::F32;
    /// `if a > b { a } else { b }` per lane (so a NaN in `a` gives `b`, a NaN in `b` gives NaN).
    fn max(self, a: Self::F32, b: Self::F32) -> Self::F32;
    /// `if a < b { a } else { b }` per lane (so a NaN in `a` gives `b`, a NaN in `b` gives NaN).
    fn min(self, a: Self::F32, b: Self::F32) -> Self::F32;
    /// `|a|` (clears the sign bit).
    fn abs(self, a: Self::F32) -> Self::F32;
    /// The magnitude of `mag` with the sign bit of `sign`.
    fn copysign(self, mag: Self::F32, sign: Self::F32) -> Self::F32;
    /// `if a < b { t } else { f }` per lane.
    fn select_lt(self, a: Self::F32, b: Self::F32, t: Self::F32, f: Self::F32) -> Self::F32;
    /// `2^n` for lanes holding integral values in `-126..=127` (other inputs: unspecified value).
    fn pow2i(self, n: Self::F32) -> Self::F32;
    /// Sum of all lanes (order unspecified but fixed for the ISA).
    fn reduce_add(self, a: Self::F32) -> f32;
    /// Interleaves lanes: returns `[a0, b0, a1, b1, ...]` (the first `LANES` values) and the
    /// next `LANES` values `[a(L/2), b(L/2), ...]`.
    fn interleave(self, a: Self::F32, b: Self::F32) -> (Self::F32, Self::F32);
    /// Hints that the cache line holding `p` will be read soon. Never faults and never reads
    /// memory as far as the program can tell, so `p` may point anywhere (build it with
    /// `wrapping_add`). A no-op where the ISA has no prefetch instruction.
    #[inline(always)]
    fn prefetch(self, p: *const f32) {
        let _ = p;
    }
    /// Splits the `2 * LANES` values `a ++ b` into the even-indexed and the odd-indexed ones
    /// (the inverse of [`Simd::interleave`]).
    fn deinterleave(self, a: Self::F32, b: Self::F32) -> (Self::F32, Self::F32);
}
