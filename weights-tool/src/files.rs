//! File policy of the `tmnet-weights` binary (not part of the library): the per-kind size limits
//! (documented in `docs/security.md`) and the usage error for an output that is one of the inputs.
//! The reading ([`tmnet_lite_fsio::read_bounded`]: regular files only, the size checked before
//! reading, at most `limit + 1` bytes read), the same-file comparison and atomic writes are in
//! `tmnet-lite-fsio`.

use std::fmt;
use std::path::Path;

/// Largest checkpoint read (`convert`, `inspect`, `verify`, `compare` models, `export`): 4 GiB.
pub const CHECKPOINT_LIMIT: u64 = 4 << 30;
/// Largest run configuration (`config.json`) or trainer state (`state.json`) read: 16 MiB.
pub const JSON_LIMIT: u64 = 16 << 20;
/// Largest `compare --target` OBJ file read: 1 GiB.
pub const MESH_LIMIT: u64 = 1 << 30;
/// Largest `compare --npy` tensor read: 1 GiB.
pub const NPY_LIMIT: u64 = 1 << 30;
/// Largest `compare --image` file read: 256 MiB.
pub const IMAGE_LIMIT: u64 = 256 << 20;

/// A bad command line found after parsing (exit status 2, like clap's own usage errors).
#[derive(Debug)]
pub struct UsageError(pub String);

impl fmt::Display for UsageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for UsageError {}

/// A usage error when `output` is the same file ([`tmnet_lite_fsio::first_clash`]) as one of
/// `inputs` (`(what, path)`).
pub fn check_not_input(output: &Path, inputs: &[(&str, &Path)]) -> Result<(), UsageError> {
    match tmnet_lite_fsio::first_clash([output], inputs.iter().map(|(_, i)| i)) {
        Some((_, r)) => {
            let (what, i) = inputs[r];
            Err(UsageError(format!("-o {} would overwrite the {what} {} (the same file): choose another output path", output.display(), i.display())))
        }
        None => Ok(()),
    }
}
