//! The seeded random stream of `docs/sampling.md` (normative): SplitMix64.
#![forbid(unsafe_code)]

/// The default sampling seed (`ReconstructOptions::seed`).
pub const DEFAULT_SEED: u64 = 0x5EED_7A4E_7000_0001;

/// SplitMix64's increment (the golden-ratio "gamma").
pub const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// SplitMix64 (Steele, Lea, Flood 2014) exactly as `docs/sampling.md` specifies it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A stream whose state starts at `state` (no mixing).
    pub fn new(state: u64) -> Self {
        SplitMix64 { state }
    }

    /// The stream of topology stage `stage` (1 = first error estimate, 2 = second):
    /// `state = seed ^ (GAMMA * stage)` (wrapping multiply).
    pub fn for_stage(seed: u64, stage: u32) -> Self {
        SplitMix64 {
            state: stage_state(seed, stage),
        }
    }

    /// The current state.
    pub fn state(&self) -> u64 {
        self.state
    }

    /// Next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GAMMA);
        mix64(self.state)
    }

    /// `(next_u64() >> 11) * 2^-53`, uniform in `[0, 1)` (exact in f64).
    #[inline]
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }

    /// Uniform integer in `[0, n)` (`n > 0`) by a 128-bit multiply (Lemire, without the rejection
    /// step: the bias is below `n / 2^64`). Not used by the sampling of `docs/sampling.md`; for the
    /// other crates that share this generator (evaluation, data).
    #[inline]
    pub fn below(&mut self, n: u64) -> u64 {
        ((self.next_u64() as u128 * n as u128) >> 64) as u64
    }
}

/// SplitMix64's output function (the finaliser): a bijective 64-bit mix.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// `seed ^ (GAMMA * stage)` (wrapping), the initial state of stage `stage`.
pub fn stage_state(seed: u64, stage: u32) -> u64 {
    seed ^ GAMMA.wrapping_mul(stage as u64)
}
