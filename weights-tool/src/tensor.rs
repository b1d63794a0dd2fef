//! In-memory state dicts: named tensors exactly as stored (little-endian bytes, source dtype).

use tmnet_lite::format::Metadata;
use tmnet_lite::DType;

use crate::error::{ibail, Result};

/// Element type of a tensor as it was stored in the source file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum TensorDType {
    /// float64.
    F64,
    /// float32.
    F32,
    /// float16 (IEEE half).
    F16,
    /// bfloat16.
    BF16,
    /// int64 (e.g. `num_batches_tracked`).
    I64,
    /// int32.
    I32,
    /// int16.
    I16,
    /// int8 (also the compact format's quantized weights).
    I8,
    /// uint8.
    U8,
    /// uint32 (compact format indices).
    U32,
    /// bool (one byte each).
    Bool,
}

impl TensorDType {
    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            TensorDType::F64 | TensorDType::I64 => 8,
            TensorDType::F32 | TensorDType::I32 | TensorDType::U32 => 4,
            TensorDType::F16 | TensorDType::BF16 | TensorDType::I16 => 2,
            TensorDType::I8 | TensorDType::U8 | TensorDType::Bool => 1,
        }
    }

    /// PyTorch's name ("float32", "int64", ...).
    pub fn name(self) -> &'static str {
        match self {
            TensorDType::F64 => "float64",
            TensorDType::F32 => "float32",
            TensorDType::F16 => "float16",
            TensorDType::BF16 => "bfloat16",
            TensorDType::I64 => "int64",
            TensorDType::I32 => "int32",
            TensorDType::I16 => "int16",
            TensorDType::I8 => "int8",
            TensorDType::U8 => "uint8",
            TensorDType::U32 => "uint32",
            TensorDType::Bool => "bool",
        }
    }

    /// Whether the values are floating point.
    pub fn is_float(self) -> bool {
        matches!(self, TensorDType::F64 | TensorDType::F32 | TensorDType::F16 | TensorDType::BF16)
    }

    /// The safetensors dtype string.
    pub fn safetensors_name(self) -> &'static str {
        match self {
            TensorDType::F64 => "F64",
            TensorDType::F32 => "F32",
            TensorDType::F16 => "F16",
            TensorDType::BF16 => "BF16",
            TensorDType::I64 => "I64",
            TensorDType::I32 => "I32",
            TensorDType::I16 => "I16",
            TensorDType::I8 => "I8",
            TensorDType::U8 => "U8",
            TensorDType::U32 => "U32",
            TensorDType::Bool => "BOOL",
        }
    }

    /// Parse a safetensors dtype string.
    pub fn from_safetensors(s: &str) -> Option<Self> {
        Some(match s {
            "F64" => TensorDType::F64,
            "F32" => TensorDType::F32,
            "F16" => TensorDType::F16,
            "BF16" => TensorDType::BF16,
            "I64" => TensorDType::I64,
            "I32" => TensorDType::I32,
            "I16" => TensorDType::I16,
            "I8" => TensorDType::I8,
            "U8" => TensorDType::U8,
            "U32" => TensorDType::U32,
            "BOOL" => TensorDType::Bool,
            _ => return None,
        })
    }

    /// The dtype of a `torch.<Name>Storage` class.
    pub fn from_storage_type(name: &str) -> Option<Self> {
        Some(match name {
            "DoubleStorage" => TensorDType::F64,
            "FloatStorage" => TensorDType::F32,
            "HalfStorage" => TensorDType::F16,
            "BFloat16Storage" => TensorDType::BF16,
            "LongStorage" => TensorDType::I64,
            "IntStorage" => TensorDType::I32,
            "ShortStorage" => TensorDType::I16,
            "CharStorage" => TensorDType::I8,
            "ByteStorage" => TensorDType::U8,
            "BoolStorage" => TensorDType::Bool,
            _ => return None,
        })
    }

    /// The same type in the compact format, when it has one.
    pub fn to_compact(self) -> Option<DType> {
        Some(match self {
            TensorDType::F32 => DType::F32,
            TensorDType::F16 => DType::F16,
            TensorDType::BF16 => DType::BF16,
            TensorDType::I64 => DType::I64,
            TensorDType::I8 => DType::I8,
            TensorDType::U32 => DType::U32,
            _ => return None,
        })
    }

    /// The tensor dtype of a compact-format dtype.
    pub fn from_compact(d: DType) -> Self {
        match d {
            DType::F32 => TensorDType::F32,
            DType::F16 => TensorDType::F16,
            DType::BF16 => TensorDType::BF16,
            DType::I64 => TensorDType::I64,
            DType::I8 => TensorDType::I8,
            DType::U32 => TensorDType::U32,
        }
    }
}

/// One tensor: C-contiguous little-endian bytes, exactly the values of the source (no conversion).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Tensor {
    /// Dimensions, outermost first (empty for a scalar).
    pub shape: Vec<usize>,
    /// Element type as stored.
    pub dtype: TensorDType,
    /// `numel * dtype.size()` bytes, little-endian, C order.
    pub data: Vec<u8>,
}

impl Tensor {
    /// A float32 tensor from values.
    pub fn from_f32(shape: &[usize], values: &[f32]) -> Self {
        Tensor { shape: shape.to_vec(), dtype: TensorDType::F32, data: values.iter().flat_map(|v| v.to_le_bytes()).collect() }
    }

    /// An int64 tensor from values.
    pub fn from_i64(shape: &[usize], values: &[i64]) -> Self {
        Tensor { shape: shape.to_vec(), dtype: TensorDType::I64, data: values.iter().flat_map(|v| v.to_le_bytes()).collect() }
    }

    /// Number of elements.
    pub fn numel(&self) -> usize {
        // Saturating, as the compact reader counts: a shape with a zero dimension has no elements
        // however large the others are.
        self.shape.iter().fold(1usize, |a, &d| a.saturating_mul(d))
    }

    /// The values as f64 (exact for every float dtype); `None` for integer dtypes.
    pub fn to_f64(&self) -> Option<Vec<f64>> {
        let d = &self.data;
        Some(match self.dtype {
            TensorDType::F64 => d.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect(),
            TensorDType::F32 => d.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64).collect(),
            TensorDType::F16 => d.chunks_exact(2).map(|c| half::f16::from_bits(u16::from_le_bytes([c[0], c[1]])).to_f64()).collect(),
            TensorDType::BF16 => d.chunks_exact(2).map(|c| half::bf16::from_bits(u16::from_le_bytes([c[0], c[1]])).to_f64()).collect(),
            _ => return None,
        })
    }

    /// The values as i64 for integer dtypes (`None` for floats).
    pub fn to_i64(&self) -> Option<Vec<i64>> {
        let d = &self.data;
        Some(match self.dtype {
            TensorDType::I64 => d.chunks_exact(8).map(|c| i64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect(),
            TensorDType::I32 => d.chunks_exact(4).map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]) as i64).collect(),
            TensorDType::U32 => d.chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as i64).collect(),
            TensorDType::I16 => d.chunks_exact(2).map(|c| i16::from_le_bytes([c[0], c[1]]) as i64).collect(),
            TensorDType::I8 => d.iter().map(|&b| b as i8 as i64).collect(),
            TensorDType::U8 | TensorDType::Bool => d.iter().map(|&b| b as i64).collect(),
            _ => return None,
        })
    }

    /// Shape as "64x3x7x7" ("scalar" for rank 0), as KEYS.txt writes it.
    pub fn shape_string(&self) -> String {
        shape_string(&self.shape)
    }
}

/// "64x3x7x7", or "scalar" for an empty shape.
pub fn shape_string(shape: &[usize]) -> String {
    if shape.is_empty() {
        "scalar".into()
    } else {
        shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join("x")
    }
}

/// Which container a [`StateDict`] was read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum SourceFormat {
    /// `torch.save` legacy (non-zip) format, PyTorch <= 1.5 or `_use_new_zipfile_serialization=False`.
    TorchLegacy,
    /// `torch.save` zip format (PyTorch >= 1.6).
    TorchZip,
    /// safetensors.
    Safetensors,
    /// The tmnet-lite compact format (`.tmw`).
    Compact,
    /// burn's burnpack (`.bpk`), as our trainer's checkpoints are.
    Burnpack,
}

impl SourceFormat {
    /// A short name.
    pub fn as_str(self) -> &'static str {
        match self {
            SourceFormat::TorchLegacy => "torch-legacy",
            SourceFormat::TorchZip => "torch-zip",
            SourceFormat::Safetensors => "safetensors",
            SourceFormat::Compact => "tmnet-compact",
            SourceFormat::Burnpack => "burnpack",
        }
    }
}

/// Named tensors in file order, plus what the container said about them.
#[derive(Debug, Clone)]
pub struct StateDict {
    /// The tensors, in the order of the source (a PyTorch state_dict's order).
    pub tensors: Vec<(String, Tensor)>,
    /// The container format.
    pub format: SourceFormat,
    /// String metadata (safetensors `__metadata__`); empty otherwise.
    pub metadata: Vec<(String, String)>,
    /// The compact file's metadata, when read from a compact file.
    pub compact_metadata: Option<Metadata>,
    /// Facts about the source worth reporting: shared storages, ignored locations, stripped
    /// prefixes, non-tensor entries skipped.
    pub notes: Vec<String>,
}

impl StateDict {
    /// An empty state dict of `format`.
    pub fn new(format: SourceFormat) -> Self {
        StateDict { tensors: Vec::new(), format, metadata: Vec::new(), compact_metadata: None, notes: Vec::new() }
    }

    /// The tensor called `name`.
    pub fn get(&self, name: &str) -> Option<&Tensor> {
        self.tensors.iter().find(|(n, _)| n == name).map(|(_, t)| t)
    }

    /// Whether `name` is present.
    pub fn contains(&self, name: &str) -> bool {
        self.get(name).is_some()
    }

    /// Whether any key starts with `prefix`.
    pub fn has_prefix(&self, prefix: &str) -> bool {
        self.tensors.iter().any(|(n, _)| n.starts_with(prefix))
    }

    /// A string metadata value (safetensors `__metadata__`).
    pub fn meta(&self, key: &str) -> Option<&str> {
        self.metadata.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }

    /// Add a tensor (rejecting duplicates).
    pub fn push(&mut self, name: String, t: Tensor) -> Result<()> {
        if self.contains(&name) {
            ibail!(Format, "key '{}' appears twice", name);
        }
        self.tensors.push((name, t));
        Ok(())
    }
}
