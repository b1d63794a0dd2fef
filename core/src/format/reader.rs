//! Bounds-checked reader for weights files.

use alloc::borrow::Cow;
use alloc::string::String;
use alloc::vec::Vec;

use super::{checksum64, limits, DType, ALIGN, HEADER_LEN, MAGIC, VERSION_MAJOR};
use crate::error::{bail, err, oom, try_collect, try_with_capacity, Result};

/// A metadata value.
#[derive(Debug, Clone, PartialEq)]
pub enum MetaValue {
    /// Tag 0.
    U32(u32),
    /// Tag 1.
    F32(f32),
    /// Tag 2: UTF-8.
    Str(String),
    /// Tag 3.
    U32s(Vec<u32>),
    /// Tag 4.
    F32s(Vec<f32>),
}

impl MetaValue {
    pub(crate) fn tag(&self) -> u8 {
        match self {
            MetaValue::U32(_) => 0,
            MetaValue::F32(_) => 1,
            MetaValue::Str(_) => 2,
            MetaValue::U32s(_) => 3,
            MetaValue::F32s(_) => 4,
        }
    }
}

/// Ordered key/value metadata (architecture, thresholds, provenance).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Metadata {
    entries: Vec<(String, MetaValue)>,
}

impl Metadata {
    /// Empty metadata.
    pub fn new() -> Self {
        Self::default()
    }
    /// Set `key` (replacing an earlier value).
    pub fn set(&mut self, key: &str, value: MetaValue) {
        if let Some(e) = self.entries.iter_mut().find(|(k, _)| k == key) {
            e.1 = value;
        } else {
            self.entries.push((key.into(), value));
        }
    }
    /// The value of `key`.
    pub fn get(&self, key: &str) -> Option<&MetaValue> {
        self.entries.iter().find(|(k, _)| k == key).map(|(_, v)| v)
    }
    /// All entries in file order.
    pub fn entries(&self) -> &[(String, MetaValue)] {
        &self.entries
    }
    /// `key` as a u32, if present with that type.
    pub fn u32(&self, key: &str) -> Option<u32> {
        match self.get(key)? {
            MetaValue::U32(v) => Some(*v),
            _ => None,
        }
    }
    /// `key` as an f32 (a stored u32 is converted).
    pub fn f32(&self, key: &str) -> Option<f32> {
        match self.get(key)? {
            MetaValue::F32(v) => Some(*v),
            MetaValue::U32(v) => Some(*v as f32),
            _ => None,
        }
    }
    /// `key` as a string.
    pub fn str(&self, key: &str) -> Option<&str> {
        match self.get(key)? {
            MetaValue::Str(v) => Some(v),
            _ => None,
        }
    }
    /// `key` as a u32 array.
    pub fn u32s(&self, key: &str) -> Option<&[u32]> {
        match self.get(key)? {
            MetaValue::U32s(v) => Some(v),
            _ => None,
        }
    }
    /// `key` as an f32 array.
    pub fn f32s(&self, key: &str) -> Option<&[f32]> {
        match self.get(key)? {
            MetaValue::F32s(v) => Some(v),
            _ => None,
        }
    }
}

/// One entry of the tensor table.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TensorInfo {
    /// Canonical tensor name (see `docs/weights-format.md`).
    pub name: String,
    /// Element type.
    pub dtype: DType,
    /// Dimensions, outermost first.
    pub shape: Vec<usize>,
    /// Absolute byte offset of the data (a multiple of 64).
    pub offset: usize,
    /// Length of the data in bytes (= product of shape * dtype size).
    pub len: usize,
}

impl TensorInfo {
    /// Number of elements.
    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }
}

#[derive(Debug)]
enum Bytes<'a> {
    Borrowed(&'a [u8]),
    Owned(Vec<u8>),
}

/// A parsed weights file over borrowed, `'static` or owned bytes. Tensor data is not copied.
#[derive(Debug)]
pub struct Weights<'a> {
    bytes: Bytes<'a>,
    version: (u16, u16),
    meta: Metadata,
    tensors: Vec<TensorInfo>,
    checksum: u64,
}

/// A borrowed view of one tensor's bytes.
#[derive(Debug, Clone, Copy)]
pub struct TensorView<'w> {
    /// The table entry.
    pub info: &'w TensorInfo,
    /// The raw little-endian bytes.
    pub bytes: &'w [u8],
}

impl<'w> TensorView<'w> {
    /// The data as `&[f32]` without a copy, when the dtype is f32 and the bytes are 4-aligned
    /// (always true for a 64-aligned file in an aligned buffer) on a little-endian host.
    pub fn as_f32(&self) -> Option<&'w [f32]> {
        if self.info.dtype != DType::F32 || cfg!(target_endian = "big") {
            return None;
        }
        bytemuck::try_cast_slice(self.bytes).ok()
    }

    /// The data as f32, borrowed when possible, converted from f16/bf16 otherwise. i8 tensors need
    /// their scales: use [`Weights::f32`].
    pub fn to_f32(&self) -> Result<Cow<'w, [f32]>> {
        if let Some(s) = self.as_f32() {
            return Ok(Cow::Borrowed(s));
        }
        let b = self.bytes;
        let name = &self.info.name;
        let v: Vec<f32> = match self.info.dtype {
            DType::F32 => try_collect(b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])), format_args!("tensor '{name}' converted to f32"))?,
            DType::F16 => {
                try_collect(b.chunks_exact(2).map(|c| half::f16::from_bits(u16::from_le_bytes([c[0], c[1]])).to_f32()), format_args!("tensor '{name}' converted to f32"))?
            }
            DType::BF16 => {
                try_collect(b.chunks_exact(2).map(|c| half::bf16::from_bits(u16::from_le_bytes([c[0], c[1]])).to_f32()), format_args!("tensor '{name}' converted to f32"))?
            }
            other => bail!(ShapeMismatch, "tensor '{}' has dtype {}, expected a float type", self.info.name, other.name()),
        };
        Ok(Cow::Owned(v))
    }

    /// The data as u32 values (dtype u32).
    pub fn to_u32(&self) -> Result<Vec<u32>> {
        if self.info.dtype != DType::U32 {
            bail!(ShapeMismatch, "tensor '{}' has dtype {}, expected u32", self.info.name, self.info.dtype.name());
        }
        try_collect(self.bytes.chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])), format_args!("tensor '{}'", self.info.name))
    }

    /// The data as i8 values (dtype i8).
    pub fn to_i8(&self) -> Result<Vec<i8>> {
        if self.info.dtype != DType::I8 {
            bail!(ShapeMismatch, "tensor '{}' has dtype {}, expected i8", self.info.name, self.info.dtype.name());
        }
        try_collect(self.bytes.iter().map(|&b| b as i8), format_args!("tensor '{}'", self.info.name))
    }
}

struct Cursor<'b> {
    buf: &'b [u8],
    pos: usize,
    /// What is being read, for error messages.
    what: &'static str,
}

impl<'b> Cursor<'b> {
    fn take(&mut self, n: usize) -> Result<&'b [u8]> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.buf.len()).ok_or_else(|| {
            err!(Format, "{} truncated: need {} bytes at offset {}, section has {}", self.what, n, self.pos, self.buf.len())
        })?;
        let s = &self.buf[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn u8(&mut self) -> Result<u8> {
        Ok(self.take(1)?[0])
    }
    fn u16(&mut self) -> Result<u16> {
        let b = self.take(2)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }
    fn u32(&mut self) -> Result<u32> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn u64(&mut self) -> Result<u64> {
        let b = self.take(8)?;
        Ok(u64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
    }
    fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }
    /// A count of entries each at least `min_size` bytes long, checked against what is left.
    fn count(&mut self, limit: usize, min_size: usize, what: &str) -> Result<usize> {
        let n = self.u32()? as usize;
        if n > limit {
            bail!(LimitExceeded, "{} count {} exceeds the limit of {}", what, n, limit);
        }
        if n.saturating_mul(min_size) > self.remaining() {
            bail!(Format, "{} count {} cannot fit in the {} bytes left", what, n, self.remaining());
        }
        Ok(n)
    }
    fn name(&mut self) -> Result<String> {
        let len = self.u16()? as usize;
        if len == 0 || len > limits::MAX_NAME {
            bail!(Format, "name length {} at offset {} is out of range 1..={}", len, self.pos - 2, limits::MAX_NAME);
        }
        let at = self.pos;
        let b = self.take(len)?;
        core::str::from_utf8(b).map(String::from).map_err(|_| err!(Format, "name at offset {} is not UTF-8", at))
    }
}

fn section<'b>(file: &'b [u8], off: u64, len: u64, what: &str) -> Result<&'b [u8]> {
    let end = off.checked_add(len).filter(|&e| e <= file.len() as u64);
    match end {
        Some(end) if off >= HEADER_LEN as u64 => Ok(&file[off as usize..end as usize]),
        _ => bail!(Format, "{} section [{}, +{}) lies outside the file ({} bytes)", what, off, len, file.len()),
    }
}

impl<'a> Weights<'a> {
    /// Parse a weights file borrowed from `bytes` (including `&'static` data from `include_bytes!`).
    pub fn from_bytes(bytes: &'a [u8]) -> Result<Self> {
        let (version, meta, tensors, checksum) = parse(bytes)?;
        Ok(Weights { bytes: Bytes::Borrowed(bytes), version, meta, tensors, checksum })
    }

    /// The whole file.
    pub fn as_bytes(&self) -> &[u8] {
        match &self.bytes {
            Bytes::Borrowed(b) => b,
            Bytes::Owned(v) => v,
        }
    }

    /// (major, minor) version of the file.
    pub fn version(&self) -> (u16, u16) {
        self.version
    }

    /// The stored checksum (verified at load).
    pub fn checksum(&self) -> u64 {
        self.checksum
    }

    /// Architecture and provenance metadata.
    pub fn metadata(&self) -> &Metadata {
        &self.meta
    }

    /// Every tensor in table order.
    pub fn tensors(&self) -> &[TensorInfo] {
        &self.tensors
    }

    /// The tensor called `name`.
    pub fn get(&self, name: &str) -> Option<TensorView<'_>> {
        let info = self.tensors.iter().find(|t| t.name == name)?;
        Some(TensorView { info, bytes: &self.as_bytes()[info.offset..info.offset + info.len] })
    }

    /// The tensor called `name`, which must exist and have `shape`.
    pub fn expect(&self, name: &str, shape: &[usize]) -> Result<TensorView<'_>> {
        let t = self.get(name).ok_or_else(|| err!(MissingTensor, "tensor '{}' is missing", name))?;
        if t.info.shape != shape {
            bail!(ShapeMismatch, "tensor '{}' has shape {:?}, expected {:?}", name, t.info.shape, shape);
        }
        Ok(t)
    }

    /// The tensor `name` as f32 values of `shape`: borrowed if stored as aligned f32, converted from
    /// f16/bf16, or dequantized from i8 with its per-output-channel scales `<name>.scale`.
    pub fn f32(&self, name: &str, shape: &[usize]) -> Result<Cow<'_, [f32]>> {
        let t = self.expect(name, shape)?;
        if t.info.dtype != DType::I8 {
            return t.to_f32();
        }
        let q = t.to_i8()?;
        let rows = shape.first().copied().unwrap_or(1);
        let scale_name = alloc::format!("{name}.scale");
        let s = self.expect(&scale_name, &[rows])?.to_f32()?;
        let per_row = q.len().checked_div(rows).unwrap_or(0);
        Ok(Cow::Owned(try_collect(q.iter().enumerate().map(|(i, &v)| v as f32 * s[i / per_row.max(1)]), format_args!("tensor '{name}' dequantized to f32"))?))
    }
}

impl Weights<'static> {
    /// Parse an owned buffer (e.g. the body of a `fetch` in the browser).
    pub fn from_vec(bytes: Vec<u8>) -> Result<Self> {
        let (version, meta, tensors, checksum) = parse(&bytes)?;
        Ok(Weights { bytes: Bytes::Owned(bytes), version, meta, tensors, checksum })
    }

    /// Parse `'static` bytes (e.g. `include_bytes!`).
    pub fn from_static(bytes: &'static [u8]) -> Result<Self> {
        Self::from_bytes(bytes)
    }
}

type Parsed = ((u16, u16), Metadata, Vec<TensorInfo>, u64);

fn parse(file: &[u8]) -> Result<Parsed> {
    if file.len() < HEADER_LEN {
        bail!(Format, "file is {} bytes, shorter than the {}-byte header", file.len(), HEADER_LEN);
    }
    let mut h = Cursor { buf: &file[..HEADER_LEN], pos: 0, what: "header" };
    let magic = h.take(4)?;
    if magic != MAGIC {
        bail!(Format, "bad magic {:02x?} at offset 0 (expected \"TMNW\"): not a tmnet-lite weights file", magic);
    }
    let major = h.u16()?;
    let minor = h.u16()?;
    if major == 0 || major > VERSION_MAJOR {
        bail!(UnsupportedVersion, "file version {}.{} is not supported (this reader knows 1..={})", major, minor, VERSION_MAJOR);
    }
    let header_len = h.u32()?;
    if header_len as usize != HEADER_LEN {
        bail!(Format, "header length {} at offset 8 (expected {})", header_len, HEADER_LEN);
    }
    let _flags = h.u32()?;
    let meta_off = h.u64()?;
    let meta_len = h.u64()?;
    let table_off = h.u64()?;
    let table_len = h.u64()?;
    let tensor_count = h.u32()? as usize;
    let meta_count = h.u32()? as usize;
    let stored = h.u64()?;
    let actual = checksum64(&file[HEADER_LEN..]);
    if stored != actual {
        bail!(Checksum, "checksum mismatch: header says {:016x}, contents give {:016x} (file corrupted or truncated)", stored, actual);
    }

    // Metadata.
    let msec = section(file, meta_off, meta_len, "metadata")?;
    let mut c = Cursor { buf: msec, pos: 0, what: "metadata" };
    if meta_count > limits::MAX_META {
        bail!(LimitExceeded, "metadata count {} exceeds the limit of {}", meta_count, limits::MAX_META);
    }
    if meta_count.saturating_mul(4) > msec.len() {
        bail!(Format, "metadata count {} cannot fit in {} bytes", meta_count, msec.len());
    }
    let mut meta = Metadata::new();
    for _ in 0..meta_count {
        let key = c.name()?;
        let tag = c.u8()?;
        let value = match tag {
            0 => MetaValue::U32(c.u32()?),
            1 => MetaValue::F32(f32::from_bits(c.u32()?)),
            2 => {
                let n = c.u32()? as usize;
                if n > limits::MAX_META_VALUE {
                    bail!(LimitExceeded, "metadata '{}' string of {} bytes exceeds the limit", key, n);
                }
                let b = c.take(n)?;
                let text = core::str::from_utf8(b).map_err(|_| err!(Format, "metadata '{}' is not UTF-8", key))?;
                let mut v = String::new();
                v.try_reserve_exact(text.len()).map_err(|_| oom(text.len(), &format_args!("metadata '{key}'")))?;
                v.push_str(text);
                MetaValue::Str(v)
            }
            3 | 4 => {
                let n = c.count(limits::MAX_META_VALUE / 4, 4, "metadata array")?;
                let b = c.take(n * 4)?;
                let it = b.chunks_exact(4).map(|x| u32::from_le_bytes([x[0], x[1], x[2], x[3]]));
                if tag == 3 {
                    MetaValue::U32s(try_collect(it, format_args!("metadata '{key}'"))?)
                } else {
                    MetaValue::F32s(try_collect(it.map(f32::from_bits), format_args!("metadata '{key}'"))?)
                }
            }
            t => bail!(Format, "metadata '{}' has unknown value type {}", key, t),
        };
        if meta.get(&key).is_some() {
            bail!(Format, "metadata key '{}' appears twice", key);
        }
        meta.set(&key, value);
    }

    // Tensor table.
    let tsec = section(file, table_off, table_len, "tensor table")?;
    let mut c = Cursor { buf: tsec, pos: 0, what: "tensor table" };
    if tensor_count > limits::MAX_TENSORS {
        bail!(LimitExceeded, "tensor count {} exceeds the limit of {}", tensor_count, limits::MAX_TENSORS);
    }
    // Each record is at least 2 + 1 + 1 + 1 + 8 + 8 bytes.
    if tensor_count.saturating_mul(21) > tsec.len() {
        bail!(Format, "tensor count {} cannot fit in the {}-byte table", tensor_count, tsec.len());
    }
    let mut tensors: Vec<TensorInfo> = try_with_capacity(tensor_count, "the tensor table")?;
    for i in 0..tensor_count {
        let name = c.name()?;
        let tag = c.u8()?;
        let dtype = DType::from_tag(tag).ok_or_else(|| err!(Format, "tensor '{}' has unknown dtype tag {}", name, tag))?;
        let rank = c.u8()? as usize;
        if rank > limits::MAX_RANK {
            bail!(Format, "tensor '{}' has rank {} (limit {})", name, rank, limits::MAX_RANK);
        }
        let mut shape = Vec::with_capacity(rank);
        let mut numel: u64 = 1;
        for _ in 0..rank {
            let d = c.u32()? as u64;
            numel = numel.saturating_mul(d);
            shape.push(d as usize);
        }
        if numel > limits::MAX_ELEMENTS {
            bail!(LimitExceeded, "tensor '{}' declares {} elements (limit {})", name, numel, limits::MAX_ELEMENTS);
        }
        let offset = c.u64()?;
        let len = c.u64()?;
        if len != numel * dtype.size() as u64 {
            bail!(Format, "tensor '{}' has {} data bytes but shape {:?} of {} needs {}", name, len, shape, dtype.name(), numel * dtype.size() as u64);
        }
        if offset % ALIGN as u64 != 0 {
            bail!(Format, "tensor '{}' data offset {} is not {}-byte aligned", name, offset, ALIGN);
        }
        match offset.checked_add(len) {
            Some(end) if offset >= HEADER_LEN as u64 && end <= file.len() as u64 => {}
            _ => bail!(Format, "tensor '{}' data [{}, +{}) lies outside the file ({} bytes)", name, offset, len, file.len()),
        }
        if tensors.iter().any(|t| t.name == name) {
            bail!(Format, "tensor '{}' appears twice (entry {})", name, i);
        }
        tensors.push(TensorInfo { name, dtype, shape, offset: offset as usize, len: len as usize });
    }
    // Data regions must not overlap each other.
    let mut spans: Vec<(usize, usize, usize)> = try_collect(tensors.iter().enumerate().map(|(i, t)| (t.offset, t.offset + t.len, i)), "the tensor spans")?;
    spans.sort_unstable();
    for w in spans.windows(2) {
        if w[0].1 > w[1].0 {
            bail!(Format, "tensors '{}' and '{}' overlap in the file", tensors[w[0].2].name, tensors[w[1].2].name);
        }
    }
    Ok(((major, minor), meta, tensors, stored))
}
