//! # tmnet-lite-weights
//!
//! Reads PyTorch checkpoints (legacy `torch.save` streams as the TMNet authors' files are, zip
//! archives from PyTorch >= 1.6), safetensors and tmnet-lite compact files; recognizes the authors'
//! `SVR_TMNet` (full or partial), AtlasNet v1's sphere SVR model, torchvision's `resnet18` and the
//! authors' `Pretrain` point-cloud autoencoder; folds batch norm and writes the compact format
//! (`docs/weights-format.md`) in f32, f16, bf16 or per-channel int8; and exports a compact file back to
//! safetensors with the authors' names so it can be fine-tuned in PyTorch.
//!
//! Reading a pickle never imports or executes anything: only the globals a state_dict needs are
//! accepted (a fixed allowlist; anything else is an error naming it), every length is checked against the input before use, and
//! every allocation has a bound.
//!
//! ```no_run
//! # fn main() -> Result<(), tmnet_lite_weights::ImportError> {
//! let bytes = std::fs::read("network.pth").unwrap();
//! let sd = tmnet_lite_weights::read_checkpoint(&bytes)?;
//! let opts = tmnet_lite_weights::ConvertOptions { stages: Some(1), ..Default::default() };
//! let (compact, report) = tmnet_lite_weights::convert(&sd, &opts)?;
//! let weights = tmnet_lite::Weights::from_vec(compact).unwrap();
//! # let _ = (weights, report); Ok(()) }
//! ```

pub mod burnpack;
mod compare;
mod convert;
mod error;
mod export;
mod layout;
mod pickle;
pub mod safetensors;
mod tensor;
pub mod torch;
mod trainer;
pub mod zip;

pub use compare::{compare_models, figures_table, CompareInput, CompareOptions, ModelFigures};
pub use convert::{convert, fold_bn, identity_var, meta_keys, Bn, ConvertOptions, ConvertReport, Target, TensorReport, DEFAULT_EPS};
pub use error::{ImportError, ImportErrorKind, Problem, Result, Severity};
pub use export::{compact_to_state_dict, export_safetensors, export_state_dict};
pub use layout::{authors_head, detect_layout, head_source, source_keys, verify, Block, Dims, LayerMap, Layout, HEADS};
pub use trainer::{convert_trainer, verify_trainer, TrainerRun};
pub use tensor::{shape_string, SourceFormat, StateDict, Tensor, TensorDType};

use error::ibail;

/// Which container `bytes` is, from its first bytes.
pub fn detect_format(bytes: &[u8]) -> Option<SourceFormat> {
    if bytes.starts_with(&tmnet_lite::format::MAGIC) {
        Some(SourceFormat::Compact)
    } else if burnpack::looks_burnpack(bytes) {
        Some(SourceFormat::Burnpack)
    } else if bytes.starts_with(b"PK\x03\x04") {
        Some(SourceFormat::TorchZip)
    } else if torch::looks_legacy(bytes) {
        Some(SourceFormat::TorchLegacy)
    } else if safetensors::looks_safetensors(bytes) {
        Some(SourceFormat::Safetensors)
    } else {
        None
    }
}

/// Read any supported checkpoint: a legacy or zip `torch.save` file, safetensors, a compact file,
/// or a burnpack file (our trainer's `ckpt/model.bpk`, with burn's parameter names; convert it
/// with [`convert_trainer`]).
pub fn read_checkpoint(bytes: &[u8]) -> Result<StateDict> {
    match detect_format(bytes) {
        Some(SourceFormat::Compact) => {
            let w = tmnet_lite::Weights::from_bytes(bytes)?;
            compact_to_state_dict(&w)
        }
        Some(SourceFormat::TorchZip) => torch::read_zip(bytes),
        Some(SourceFormat::TorchLegacy) => torch::read_legacy(bytes),
        Some(SourceFormat::Safetensors) => safetensors::read(bytes),
        Some(SourceFormat::Burnpack) => burnpack::read(bytes),
        None => {
            let head: Vec<String> = bytes.iter().take(8).map(|b| format!("{b:02x}")).collect();
            if bytes.len() >= 2 && bytes[0] == 0x80 && bytes[1] <= 5 {
                ibail!(
                    UnknownFormat,
                    "the file is a bare pickle (first bytes {}) without torch's legacy magic number: not a torch.save file",
                    head.join(" ")
                );
            }
            if bytes.len() > 262 && &bytes[257..262] == b"ustar" {
                ibail!(Unsupported, "the file is a tar archive (torch.save before PyTorch 0.4?); re-save it with a newer PyTorch");
            }
            ibail!(
                UnknownFormat,
                "unrecognized format (first bytes {}): expected a torch.save file (legacy or zip), safetensors or a tmnet-lite compact file",
                if head.is_empty() { "none: the file is empty".to_string() } else { head.join(" ") }
            )
        }
    }
}

/// The fixed 64-byte header of a compact file, field by field (see `docs/weights-format.md`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CompactHeader {
    /// Major, minor version.
    pub version: (u16, u16),
    /// Header length (64).
    pub header_len: u32,
    /// Flags (0).
    pub flags: u32,
    /// Metadata section offset and length.
    pub meta: (u64, u64),
    /// Tensor table offset and length.
    pub table: (u64, u64),
    /// Tensor count.
    pub tensor_count: u32,
    /// Metadata entry count.
    pub meta_count: u32,
    /// Stored checksum.
    pub checksum: u64,
    /// Checksum recomputed over bytes 64.. .
    pub checksum_actual: u64,
}

/// Decode the header of a compact file (after the core reader has accepted it).
pub fn compact_header(bytes: &[u8]) -> Result<CompactHeader> {
    if bytes.len() < tmnet_lite::format::HEADER_LEN || !bytes.starts_with(&tmnet_lite::format::MAGIC) {
        ibail!(Format, "not a compact weights file");
    }
    let u16_at = |o: usize| u16::from_le_bytes([bytes[o], bytes[o + 1]]);
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap_or([0; 4]));
    let u64_at = |o: usize| u64::from_le_bytes(bytes[o..o + 8].try_into().unwrap_or([0; 8]));
    Ok(CompactHeader {
        version: (u16_at(4), u16_at(6)),
        header_len: u32_at(8),
        flags: u32_at(12),
        meta: (u64_at(16), u64_at(24)),
        table: (u64_at(32), u64_at(40)),
        tensor_count: u32_at(48),
        meta_count: u32_at(52),
        checksum: u64_at(56),
        checksum_actual: tmnet_lite::format::checksum64(&bytes[tmnet_lite::format::HEADER_LEN..]),
    })
}

/// The `source` prefix of a conversion of the checkpoint `bytes` named `file`: `FILE (sha256
/// <first 16 hex digits>)`. `tmnet-weights convert` passes it as [`ConvertOptions::source`], and
/// `tmnet-lite train export` passes it for the burnpack bytes of the model it exports, so the two
/// write the same metadata for the same checkpoint.
pub fn checkpoint_source(file: &str, bytes: &[u8]) -> String {
    format!("{file} (sha256 {})", &sha256_hex(bytes)[..16])
}

/// SHA-256 of a tensor's little-endian bytes, as lowercase hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    let d = sha2::Sha256::digest(bytes);
    d.iter().map(|b| format!("{b:02x}")).collect()
}
