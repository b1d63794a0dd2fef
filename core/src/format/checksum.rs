//! The file checksum: FNV-1a 64 over little-endian 64-bit words.
//!
//! The input is read as consecutive 8-byte little-endian words (the last one zero-padded) and each word
//! is folded with `h = (h ^ word) * 0x100000001b3` starting from `0xcbf29ce484222325`; finally the
//! length in bytes is folded the same way. Both steps are bijections of `h`, so any change to a single
//! word is always detected. It guards against corruption, not tampering.

const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const PRIME: u64 = 0x0000_0100_0000_01b3;

/// Checksum of `bytes` as defined in `docs/weights-format.md`.
pub fn checksum64(bytes: &[u8]) -> u64 {
    let mut h = OFFSET;
    let mut chunks = bytes.chunks_exact(8);
    for c in &mut chunks {
        let w = u64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]);
        h = (h ^ w).wrapping_mul(PRIME);
    }
    let rest = chunks.remainder();
    if !rest.is_empty() {
        let mut buf = [0u8; 8];
        buf[..rest.len()].copy_from_slice(rest);
        h = (h ^ u64::from_le_bytes(buf)).wrapping_mul(PRIME);
    }
    (h ^ bytes.len() as u64).wrapping_mul(PRIME)
}
