//! The seeded sampling against the numpy transcription of docs/sampling.md (the check is shared
//! with the wasm32 suite, `wasm/tests/core.rs`).

#[path = "support/sampling_reference.rs"]
mod sampling_reference;

#[test]
fn sampling_matches_numpy_reference() {
    sampling_reference::check_sampling_reference();
}
