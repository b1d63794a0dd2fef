//! Test support for tmnet-lite, shared by the engine and weights-tool test suites.
//!
//! Everything here is reproducible without PyTorch; the fixtures it reads were written by the
//! Python scripts in `tests/gen/` (see `tests/gen/README.md`, which also specifies detweights).
//!
//! * [`rng`]: SplitMix64 (docs/sampling.md) and FNV-1a 64.
//! * [`detweights`]: deterministic SVR_TMNet state_dicts, bit-identical to `tests/gen/detweights.py`.
//! * [`sparse`]: rebuild byte-identical `torch.save` files from committed skeletons + detweights.
//! * [`golden`]: load the golden fixture bundles (`tests/fixtures/golden/*.json` + `.bin`).
//! * [`sampling`]: a direct Rust transcription of docs/sampling.md (cross-checks the Python reference).
//! * [`checksums`]: sha256 helpers and the per-tensor checksum TSV reader.

#![forbid(unsafe_code)]

pub mod checksums;
pub mod detweights;
pub mod golden;
pub mod rng;
pub mod sampling;
pub mod sparse;

use std::path::PathBuf;

/// `tests/fixtures` of this checkout.
pub fn fixtures_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures")
}

/// `tests/fixtures/golden` of this checkout.
pub fn golden_dir() -> PathBuf {
    fixtures_dir().join("golden")
}
