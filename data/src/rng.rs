//! Deterministic random numbers: SplitMix64 (the same generator as `docs/sampling.md`) and a
//! stable 64-bit string hash used for seeds and splits.
//!
//! Nothing in this crate uses OS randomness or hash-map iteration order, so one seed gives one
//! dataset, byte for byte, on any machine and with any number of threads.

use tmnet_lite::topology::rng::SplitMix64;

/// A stream of the core's SplitMix64 (`tmnet_lite::topology::rng`), with the draws the data
/// builder needs.
#[derive(Clone, Debug)]
pub struct Rng {
    inner: SplitMix64,
}

impl Rng {
    /// A stream starting at `seed`.
    pub fn new(seed: u64) -> Self {
        Self { inner: SplitMix64::new(seed) }
    }

    /// A stream derived from a seed and a label (e.g. a shape id and a purpose), so that
    /// independent streams never overlap by accident.
    pub fn derive(seed: u64, label: &str) -> Self {
        Self::new(mix64(seed ^ hash64(label.as_bytes())))
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.inner.next_u64()
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        self.inner.next_f64()
    }

    /// Uniform in [0, 1) as f32 (computed from `next_f64`).
    pub fn f32(&mut self) -> f32 {
        let v = self.next_f64() as f32;
        if v >= 1.0 {
            0.999_999_94
        } else {
            v
        }
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.f32()
    }

    /// Uniform integer in [lo, hi] (inclusive).
    pub fn int(&mut self, lo: i64, hi: i64) -> i64 {
        debug_assert!(hi >= lo);
        let span = (hi - lo + 1) as u64;
        lo + (self.next_u64() % span) as i64
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f32) -> bool {
        self.f32() < p
    }

    /// Index drawn with the given (non-negative) weights.
    pub fn weighted(&mut self, weights: &[f32]) -> usize {
        let total: f32 = weights.iter().sum();
        let mut x = self.f32() * total;
        for (i, w) in weights.iter().enumerate() {
            if x < *w {
                return i;
            }
            x -= w;
        }
        weights.len() - 1
    }

    /// A uniformly chosen element.
    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.int(0, items.len() as i64 - 1) as usize]
    }
}

/// The SplitMix64 finaliser (the core's).
pub use tmnet_lite::topology::rng::mix64;

/// FNV-1a 64 followed by the SplitMix64 finaliser. Stable across versions and platforms.
pub fn hash64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xCBF2_9CE4_8422_2325;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    mix64(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix_reference_values() {
        // Reference: SplitMix64 with seed 0 (Vigna's splitmix64.c).
        let mut r = Rng::new(0);
        assert_eq!(r.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(r.next_u64(), 0x6E78_9E6A_A1B9_65F4);
    }

    #[test]
    fn hash_is_stable() {
        assert_eq!(hash64(b"chair"), hash64(b"chair"));
        assert_ne!(hash64(b"chair"), hash64(b"chairs"));
    }
}
