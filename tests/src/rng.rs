//! SplitMix64 exactly as docs/sampling.md, and FNV-1a 64 (used to derive per-tensor detweights streams).

/// SplitMix64 increment ("golden gamma").
pub const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;
/// Default sampling seed (`ReconstructOptions::seed`, docs/sampling.md).
pub const DEFAULT_SAMPLING_SEED: u64 = 0x5EED_7A4E_7000_0001;

/// SplitMix64 stream; `state` is the raw state (the first output mixes `state + GAMMA`).
#[derive(Clone, Debug)]
pub struct SplitMix64 {
    pub state: u64,
}

impl SplitMix64 {
    pub fn new(state: u64) -> Self {
        Self { state }
    }

    /// The stream for sampling stage `stage` (1 or 2): `state = seed ^ (GAMMA * stage)`.
    pub fn for_stage(seed: u64, stage: u64) -> Self {
        Self::new(stage_state(seed, stage))
    }

    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GAMMA);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// `(next_u64() >> 11) * 2^-53`, in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// `seed ^ (0x9E3779B97F4A7C15 * stage)` (wrapping).
pub fn stage_state(seed: u64, stage: u64) -> u64 {
    seed ^ GAMMA.wrapping_mul(stage)
}

/// FNV-1a 64-bit (offset 0xcbf29ce484222325, prime 0x100000001b3).
pub fn fnv1a64(data: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in data {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_values() {
        assert_eq!(SplitMix64::new(0).next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xAF63_DC4C_8601_EC8C);
        let mut r = SplitMix64::new(0);
        r.next_u64();
        assert_eq!(r.state, GAMMA);
    }
}
