//! The files the CLI reads (model, images, masks, point clouds): the per-kind size limits (policy,
//! documented in `docs/security.md`) and how a read error maps to an exit code. The reading itself
//! ([`tmnet_lite_fsio::read_bounded`]: regular files only, the size checked before reading, at most
//! `limit + 1` bytes read), the output-is-an-input check and atomic writes are in `tmnet-lite-fsio`.

use tmnet_lite_fsio::ReadErrorKind;

use crate::exit::Code;

/// Largest model file read (`--model`, `$TMNET_MODEL`, the searched default): 1 GiB.
pub const MODEL_LIMIT: u64 = 1 << 30;
/// Largest image or mask file read: 256 MiB.
pub const IMAGE_LIMIT: u64 = 256 << 20;
/// Largest point-cloud file read (`--points`): 256 MiB. The file is held in memory while it is
/// parsed, so this bounds the peak (`docs/security.md`, "Peak memory by input kind"); 10^6 points
/// with normals and colours as text take about 80 MB.
pub const POINTS_LIMIT: u64 = 256 << 20;

/// The exit code of an input (image, mask, point cloud) that could not be read: 4 (limit) when it
/// is too large, else 3 (input).
pub fn input_code(e: &ReadErrorKind) -> Code {
    if e.is_too_large() {
        Code::Limit
    } else {
        Code::Input
    }
}
