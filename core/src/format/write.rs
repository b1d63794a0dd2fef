//! Writer for weights files; the same crate as the reader so every tool round-trips through one
//! implementation.

use alloc::string::String;
use alloc::vec::Vec;

use super::reader::{MetaValue, Metadata};
use super::{checksum64, limits, DType, ALIGN, HEADER_LEN, MAGIC, VERSION_MAJOR, VERSION_MINOR};
use crate::error::{bail, Result};

#[derive(Debug, Clone)]
struct Entry {
    name: String,
    dtype: DType,
    shape: Vec<usize>,
    data: Vec<u8>,
}

/// Builds a weights file in memory.
#[derive(Debug, Clone, Default)]
pub struct WeightsWriter {
    meta: Metadata,
    tensors: Vec<Entry>,
}

impl WeightsWriter {
    /// An empty file.
    pub fn new() -> Self {
        Self::default()
    }

    /// Set a metadata entry.
    pub fn meta(&mut self, key: &str, value: MetaValue) -> &mut Self {
        self.meta.set(key, value);
        self
    }

    /// Copy every metadata entry of `meta`.
    pub fn meta_all(&mut self, meta: &Metadata) -> &mut Self {
        for (k, v) in meta.entries() {
            self.meta.set(k, v.clone());
        }
        self
    }

    /// Add a tensor from raw little-endian bytes.
    pub fn raw(&mut self, name: &str, dtype: DType, shape: &[usize], data: Vec<u8>) -> Result<&mut Self> {
        let numel: usize = shape.iter().product();
        if data.len() != numel * dtype.size() {
            bail!(ShapeMismatch, "tensor '{}': {} bytes given for shape {:?} of {}", name, data.len(), shape, dtype.name());
        }
        if name.is_empty() || name.len() > limits::MAX_NAME || shape.len() > limits::MAX_RANK {
            bail!(Format, "tensor '{}': name length or rank out of range", name);
        }
        if self.tensors.iter().any(|t| t.name == name) {
            bail!(Format, "tensor '{}' added twice", name);
        }
        self.tensors.push(Entry { name: name.into(), dtype, shape: shape.into(), data });
        Ok(self)
    }

    /// Add an f32 tensor stored as `dtype` (f32, f16 or bf16).
    pub fn f32(&mut self, name: &str, shape: &[usize], values: &[f32], dtype: DType) -> Result<&mut Self> {
        let data: Vec<u8> = match dtype {
            DType::F32 => values.iter().flat_map(|v| v.to_le_bytes()).collect(),
            DType::F16 => values.iter().flat_map(|&v| half::f16::from_f32(v).to_bits().to_le_bytes()).collect(),
            DType::BF16 => values.iter().flat_map(|&v| half::bf16::from_f32(v).to_bits().to_le_bytes()).collect(),
            other => bail!(InvalidOptions, "tensor '{}': cannot store f32 values as {}", name, other.name()),
        };
        self.raw(name, dtype, shape, data)
    }

    /// Add an f32 tensor quantized to i8, symmetric per index of the first dimension, plus its
    /// scales `<name>.scale` (f32). Returns the largest absolute quantization error.
    pub fn i8_per_channel(&mut self, name: &str, shape: &[usize], values: &[f32]) -> Result<f32> {
        let rows = shape.first().copied().unwrap_or(1).max(1);
        let per = values.len() / rows;
        let mut q = Vec::with_capacity(values.len());
        let mut scales = Vec::with_capacity(rows);
        let mut max_err = 0f32;
        for r in 0..rows {
            let row = &values[r * per..(r + 1) * per];
            let amax = row.iter().fold(0f32, |m, v| m.max(v.abs()));
            let s = if amax > 0.0 { amax / 127.0 } else { 1.0 };
            scales.push(s);
            for &v in row {
                let qi = libm::roundf(v / s).clamp(-127.0, 127.0) as i8;
                max_err = max_err.max((qi as f32 * s - v).abs());
                q.push(qi as u8);
            }
        }
        self.raw(name, DType::I8, shape, q)?;
        let scale_name = alloc::format!("{name}.scale");
        self.f32(&scale_name, &[rows], &scales, DType::F32)?;
        Ok(max_err)
    }

    /// Add a u32 tensor.
    pub fn u32(&mut self, name: &str, shape: &[usize], values: &[u32]) -> Result<&mut Self> {
        self.raw(name, DType::U32, shape, values.iter().flat_map(|v| v.to_le_bytes()).collect())
    }

    /// Serialize to the bytes of a v1 file.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut meta = Vec::new();
        for (k, v) in self.meta.entries() {
            meta.extend_from_slice(&(k.len() as u16).to_le_bytes());
            meta.extend_from_slice(k.as_bytes());
            meta.push(v.tag());
            match v {
                MetaValue::U32(x) => meta.extend_from_slice(&x.to_le_bytes()),
                MetaValue::F32(x) => meta.extend_from_slice(&x.to_bits().to_le_bytes()),
                MetaValue::Str(s) => {
                    meta.extend_from_slice(&(s.len() as u32).to_le_bytes());
                    meta.extend_from_slice(s.as_bytes());
                }
                MetaValue::U32s(a) => {
                    meta.extend_from_slice(&(a.len() as u32).to_le_bytes());
                    a.iter().for_each(|x| meta.extend_from_slice(&x.to_le_bytes()));
                }
                MetaValue::F32s(a) => {
                    meta.extend_from_slice(&(a.len() as u32).to_le_bytes());
                    a.iter().for_each(|x| meta.extend_from_slice(&x.to_bits().to_le_bytes()));
                }
            }
        }
        let align = |x: usize| x.div_ceil(ALIGN) * ALIGN;
        let meta_off = HEADER_LEN;
        let table_off = meta_off + meta.len();
        let table_len: usize = self.tensors.iter().map(|t| 2 + t.name.len() + 2 + 4 * t.shape.len() + 16).sum();
        let mut data_off = align(table_off + table_len);
        let mut offsets = Vec::with_capacity(self.tensors.len());
        for t in &self.tensors {
            offsets.push(data_off);
            data_off = align(data_off + t.data.len());
        }
        let total = offsets.last().map(|&o| o + self.tensors.last().map_or(0, |t| t.data.len())).unwrap_or(table_off + table_len);
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&VERSION_MAJOR.to_le_bytes());
        out.extend_from_slice(&VERSION_MINOR.to_le_bytes());
        out.extend_from_slice(&(HEADER_LEN as u32).to_le_bytes());
        out.extend_from_slice(&0u32.to_le_bytes());
        out.extend_from_slice(&(meta_off as u64).to_le_bytes());
        out.extend_from_slice(&(meta.len() as u64).to_le_bytes());
        out.extend_from_slice(&(table_off as u64).to_le_bytes());
        out.extend_from_slice(&(table_len as u64).to_le_bytes());
        out.extend_from_slice(&(self.tensors.len() as u32).to_le_bytes());
        out.extend_from_slice(&(self.meta.entries().len() as u32).to_le_bytes());
        out.extend_from_slice(&0u64.to_le_bytes()); // checksum, patched below
        debug_assert_eq!(out.len(), HEADER_LEN);
        out.extend_from_slice(&meta);
        for (t, &off) in self.tensors.iter().zip(&offsets) {
            out.extend_from_slice(&(t.name.len() as u16).to_le_bytes());
            out.extend_from_slice(t.name.as_bytes());
            out.push(t.dtype as u8);
            out.push(t.shape.len() as u8);
            t.shape.iter().for_each(|&d| out.extend_from_slice(&(d as u32).to_le_bytes()));
            out.extend_from_slice(&(off as u64).to_le_bytes());
            out.extend_from_slice(&(t.data.len() as u64).to_le_bytes());
        }
        for (t, &off) in self.tensors.iter().zip(&offsets) {
            out.resize(off, 0);
            out.extend_from_slice(&t.data);
        }
        let sum = checksum64(&out[HEADER_LEN..]);
        out[56..64].copy_from_slice(&sum.to_le_bytes());
        out
    }
}
