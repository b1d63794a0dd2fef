//! The compact, versioned weights file (`.tmw`, "TMNW" v1). The normative spec is
//! `docs/weights-format.md`; this module is its reader and [`write`] its writer.
//!
//! Every field is read with explicit little-endian reads and bounds-checked against the file length
//! before use; no allocation is sized by an untrusted count without first checking that the file is
//! long enough to hold that many entries.
#![forbid(unsafe_code)]

mod checksum;
mod reader;
mod write;

pub use checksum::checksum64;
pub use reader::{Metadata, MetaValue, TensorInfo, TensorView, Weights};
pub use write::WeightsWriter;

/// File magic: the first four bytes of every weights file.
pub const MAGIC: [u8; 4] = *b"TMNW";
/// The major version this crate writes and the newest it reads.
pub const VERSION_MAJOR: u16 = 1;
/// The minor version this crate writes (1: the `estimator_input` key). Readers accept any minor of a major they know.
pub const VERSION_MINOR: u16 = 1;
/// Size of the fixed header in bytes.
pub const HEADER_LEN: usize = 64;
/// Alignment of every tensor's data, in bytes (covers AVX-512 loads).
pub const ALIGN: usize = 64;

/// Limits on untrusted input (documented in `docs/security.md`).
pub mod limits {
    /// Most tensors a file may declare.
    pub const MAX_TENSORS: usize = 4096;
    /// Most metadata entries a file may declare.
    pub const MAX_META: usize = 1024;
    /// Longest tensor name or metadata key, in bytes.
    pub const MAX_NAME: usize = 256;
    /// Highest tensor rank.
    pub const MAX_RANK: usize = 8;
    /// Largest single tensor, in elements (1 Gi elements).
    pub const MAX_ELEMENTS: u64 = 1 << 30;
    /// Largest metadata string or array, in bytes.
    pub const MAX_META_VALUE: usize = 1 << 20;
}

/// Element type of a stored tensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum DType {
    /// IEEE binary32.
    F32 = 0,
    /// IEEE binary16.
    F16 = 1,
    /// Signed 8-bit, symmetric per output channel: the f32 scales are the tensor `<name>.scale`
    /// with one entry per index of the first dimension; value = q * scale.
    I8 = 2,
    /// Unsigned 32-bit integers (template faces, indices).
    U32 = 3,
    /// Signed 64-bit integers (kept from PyTorch buffers).
    I64 = 4,
    /// bfloat16.
    BF16 = 5,
}

impl DType {
    /// Decode the on-disk tag.
    pub fn from_tag(tag: u8) -> Option<DType> {
        Some(match tag {
            0 => DType::F32,
            1 => DType::F16,
            2 => DType::I8,
            3 => DType::U32,
            4 => DType::I64,
            5 => DType::BF16,
            _ => return None,
        })
    }

    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            DType::F32 | DType::U32 => 4,
            DType::F16 | DType::BF16 => 2,
            DType::I8 => 1,
            DType::I64 => 8,
        }
    }

    /// Lower-case name ("f32", "f16", ...).
    pub fn name(self) -> &'static str {
        match self {
            DType::F32 => "f32",
            DType::F16 => "f16",
            DType::I8 => "i8",
            DType::U32 => "u32",
            DType::I64 => "i64",
            DType::BF16 => "bf16",
        }
    }
}

#[cfg(test)]
mod tests;
