//! burnpack (`.bpk`), the container burn 0.22 writes with `Module::save_file` (crate `burn-pack`
//! 0.22): a 10-byte header (`u32` magic `0x4255524E` "BURN" little-endian, so the file starts with
//! `NRUB`; `u16` version, 1; `u32` metadata length), a CBOR metadata blob
//! `{"tensors": {name: {"dtype", "shape", "data_offsets": [start, end], "param_id"?}},
//! "metadata"?: {str: str}, "scalars"?: {...}}`, zero padding to the next multiple of 256, then
//! the data section (offsets are relative to its start; every tensor begins on a 256-byte
//! boundary). Tensor data is little-endian, C order.
//!
//! Read without burn: a small CBOR decoder that accepts only definite-length items, bounds nesting
//! depth and item counts, and checks every length against the bytes that remain before
//! allocating.
#![forbid(unsafe_code)]

use crate::error::{ibail, ierr, Result};
use crate::tensor::{SourceFormat, StateDict, Tensor, TensorDType};

/// The magic number (`0x4255524E`, "BURN") as it appears at offset 0 (`NRUB`).
pub const MAGIC: [u8; 4] = 0x4255_524Eu32.to_le_bytes();
/// The format version this reader knows (burn-pack's `FORMAT_VERSION`).
pub const VERSION: u16 = 1;
/// Header bytes (magic, version, metadata length).
pub const HEADER_LEN: usize = 10;
/// Alignment of the data section and of each tensor.
pub const ALIGN: usize = 256;
/// Largest metadata blob accepted (burn-pack's limit).
pub const MAX_METADATA: usize = 100 << 20;
/// Most tensors accepted.
pub const MAX_TENSORS: usize = 1 << 16;
/// Deepest CBOR nesting accepted (burn-pack's limit).
pub const MAX_DEPTH: usize = 128;
/// Most CBOR items decoded from one metadata blob (about 10 per tensor are needed), so that the
/// decoded tree stays within a few tens of MB whatever the blob declares.
pub const MAX_ITEMS: usize = 1 << 20;

/// Whether `bytes` starts like a burnpack file.
pub fn looks_burnpack(bytes: &[u8]) -> bool {
    bytes.len() >= HEADER_LEN && bytes[..4] == MAGIC
}

/// A decoded CBOR item.
#[derive(Debug, Clone, PartialEq)]
pub enum Cbor {
    /// Major type 0.
    UInt(u64),
    /// Major type 1: the value is `-1 - n`.
    NInt(u64),
    /// Major type 2.
    Bytes(Vec<u8>),
    /// Major type 3.
    Text(String),
    /// Major type 4.
    Array(Vec<Cbor>),
    /// Major type 5, in file order.
    Map(Vec<(Cbor, Cbor)>),
    /// Major type 6 (the tag number and the tagged item).
    Tag(u64, Box<Cbor>),
    /// `true` / `false`.
    Bool(bool),
    /// `null` or `undefined`.
    Null,
    /// A half, single or double float.
    Float(f64),
}

impl Cbor {
    /// The text of a text item.
    pub fn as_text(&self) -> Option<&str> {
        match self {
            Cbor::Text(s) => Some(s),
            _ => None,
        }
    }
    /// The value of an unsigned integer.
    pub fn as_u64(&self) -> Option<u64> {
        match self {
            Cbor::UInt(v) => Some(*v),
            _ => None,
        }
    }
    /// Look up a text key in a map.
    pub fn get(&self, key: &str) -> Option<&Cbor> {
        match self {
            Cbor::Map(m) => m.iter().find(|(k, _)| k.as_text() == Some(key)).map(|(_, v)| v),
            _ => None,
        }
    }
}

struct Decoder<'a> {
    b: &'a [u8],
    pos: usize,
    /// Offset of `b[0]` in the file (for messages).
    base: usize,
    /// Items decoded so far.
    items: usize,
}

impl Decoder<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8]> {
        if n > self.b.len() - self.pos {
            ibail!(
                Truncated,
                "burnpack metadata: an item at offset {} needs {} bytes but only {} remain in the metadata",
                self.base + self.pos,
                n,
                self.b.len() - self.pos
            );
        }
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn arg(&mut self, info: u8, at: usize) -> Result<u64> {
        Ok(match info {
            0..=23 => info as u64,
            24 => self.take(1)?[0] as u64,
            25 => u16::from_be_bytes(self.take(2)?.try_into().unwrap_or([0; 2])) as u64,
            26 => u32::from_be_bytes(self.take(4)?.try_into().unwrap_or([0; 4])) as u64,
            27 => u64::from_be_bytes(self.take(8)?.try_into().unwrap_or([0; 8])),
            31 => ibail!(Unsupported, "burnpack metadata: indefinite-length CBOR item at offset {} (burn writes definite lengths)", self.base + at),
            _ => ibail!(Format, "burnpack metadata: reserved CBOR additional info {} at offset {}", info, self.base + at),
        })
    }

    /// A count of items that each need at least `min` bytes: bounded by what remains.
    fn count(&mut self, n: u64, min: usize, at: usize) -> Result<usize> {
        let left = (self.b.len() - self.pos) as u64;
        if n.saturating_mul(min as u64) > left {
            ibail!(Truncated, "burnpack metadata: item at offset {} declares {} entries but only {} bytes remain", self.base + at, n, left);
        }
        Ok(n as usize)
    }

    fn item(&mut self, depth: usize) -> Result<Cbor> {
        if depth > MAX_DEPTH {
            ibail!(LimitExceeded, "burnpack metadata: CBOR nested deeper than {} at offset {}", MAX_DEPTH, self.base + self.pos);
        }
        self.items += 1;
        if self.items > MAX_ITEMS {
            ibail!(LimitExceeded, "burnpack metadata: more than {} CBOR items (at offset {})", MAX_ITEMS, self.base + self.pos);
        }
        let at = self.pos;
        let ib = self.take(1)?[0];
        let (major, info) = (ib >> 5, ib & 0x1f);
        if major == 7 {
            return Ok(match info {
                20 => Cbor::Bool(false),
                21 => Cbor::Bool(true),
                22 | 23 => Cbor::Null,
                25 => Cbor::Float(half::f16::from_bits(u16::from_be_bytes(self.take(2)?.try_into().unwrap_or([0; 2]))).to_f64()),
                26 => Cbor::Float(f32::from_be_bytes(self.take(4)?.try_into().unwrap_or([0; 4])) as f64),
                27 => Cbor::Float(f64::from_be_bytes(self.take(8)?.try_into().unwrap_or([0; 8]))),
                _ => ibail!(Unsupported, "burnpack metadata: CBOR simple value {} at offset {}", info, self.base + at),
            });
        }
        let n = self.arg(info, at)?;
        Ok(match major {
            0 => Cbor::UInt(n),
            1 => Cbor::NInt(n),
            2 => {
                let n = self.count(n, 1, at)?;
                Cbor::Bytes(self.take(n)?.to_vec())
            }
            3 => {
                let n = self.count(n, 1, at)?;
                let s = self.take(n)?;
                Cbor::Text(String::from_utf8(s.to_vec()).map_err(|_| ierr!(Format, "burnpack metadata: text at offset {} is not UTF-8", self.base + at))?)
            }
            4 => {
                let n = self.count(n, 1, at)?;
                let mut v = Vec::with_capacity(n.min(1024));
                for _ in 0..n {
                    v.push(self.item(depth + 1)?);
                }
                Cbor::Array(v)
            }
            5 => {
                let n = self.count(n, 2, at)?;
                let mut v = Vec::with_capacity(n.min(1024));
                for _ in 0..n {
                    let k = self.item(depth + 1)?;
                    let x = self.item(depth + 1)?;
                    v.push((k, x));
                }
                Cbor::Map(v)
            }
            6 => Cbor::Tag(n, Box::new(self.item(depth + 1)?)),
            _ => unreachable_major(major)?,
        })
    }
}

fn unreachable_major(m: u8) -> Result<Cbor> {
    ibail!(Format, "burnpack metadata: CBOR major type {}", m)
}

/// Decode one CBOR item that fills `bytes` exactly; `base` is its offset in the file.
pub fn decode_cbor(bytes: &[u8], base: usize) -> Result<Cbor> {
    let mut d = Decoder { b: bytes, pos: 0, base, items: 0 };
    let v = d.item(0)?;
    if d.pos != bytes.len() {
        ibail!(Format, "burnpack metadata: {} bytes after the CBOR item (offsets {}..{})", bytes.len() - d.pos, base + d.pos, base + bytes.len());
    }
    Ok(v)
}

/// burn's `DType` as serde writes it: a unit variant is its name (`"F32"`); `Bool(..)` and
/// `QFloat(..)` are one-entry maps.
fn dtype_of(name: &str, v: &Cbor) -> Result<TensorDType> {
    let s = match v {
        Cbor::Text(s) => s.as_str(),
        Cbor::Map(m) if m.len() == 1 => m[0].0.as_text().unwrap_or("?"),
        _ => ibail!(Format, "burnpack tensor '{}': dtype is not a name", name),
    };
    Ok(match s {
        "F64" => TensorDType::F64,
        "F32" | "Flex32" => TensorDType::F32,
        "F16" => TensorDType::F16,
        "BF16" => TensorDType::BF16,
        "I64" => TensorDType::I64,
        "I32" => TensorDType::I32,
        "I16" => TensorDType::I16,
        "I8" => TensorDType::I8,
        "U32" => TensorDType::U32,
        "U8" => TensorDType::U8,
        "Bool" => match v.get("Bool").and_then(Cbor::as_text) {
            Some("Native") | Some("U8") => TensorDType::Bool,
            Some("U32") => TensorDType::U32,
            _ => ibail!(Unsupported, "burnpack tensor '{}' has a bool dtype of unknown storage", name),
        },
        other => ibail!(Unsupported, "burnpack tensor '{}' has dtype {} (this reader takes F64, F32, F16, BF16, I64, I32, I16, I8, U32, U8, Bool)", name, other),
    })
}

/// Read a burnpack file. Tensors come in the file's (alphabetical) order; the user metadata goes
/// to [`StateDict::metadata`].
pub fn read(bytes: &[u8]) -> Result<StateDict> {
    if bytes.len() < HEADER_LEN {
        ibail!(Truncated, "burnpack file of {} bytes is shorter than its {}-byte header", bytes.len(), HEADER_LEN);
    }
    if bytes[..4] != MAGIC {
        ibail!(UnknownFormat, "not a burnpack file: magic {:02x?} at offset 0, expected {:02x?} (\"NRUB\")", &bytes[..4], MAGIC);
    }
    let version = u16::from_le_bytes([bytes[4], bytes[5]]);
    if version == 0 || version > VERSION {
        ibail!(Unsupported, "burnpack version {} at offset 4 (this reader knows version {})", version, VERSION);
    }
    let mlen = u32::from_le_bytes([bytes[6], bytes[7], bytes[8], bytes[9]]) as usize;
    if mlen > MAX_METADATA {
        ibail!(LimitExceeded, "burnpack metadata length {} at offset 6 exceeds the limit of {} bytes", mlen, MAX_METADATA);
    }
    if mlen > bytes.len() - HEADER_LEN {
        ibail!(Truncated, "burnpack metadata length {} at offset 6 runs past the end of the file ({} bytes)", mlen, bytes.len());
    }
    let meta = decode_cbor(&bytes[HEADER_LEN..HEADER_LEN + mlen], HEADER_LEN)?;
    let data_start = (HEADER_LEN + mlen).div_ceil(ALIGN) * ALIGN;
    let Some(Cbor::Map(tensors)) = meta.get("tensors") else {
        ibail!(Format, "burnpack metadata has no 'tensors' map");
    };
    if tensors.len() > MAX_TENSORS {
        ibail!(LimitExceeded, "burnpack file lists {} tensors (limit {})", tensors.len(), MAX_TENSORS);
    }
    let mut sd = StateDict::new(SourceFormat::Burnpack);
    if let Some(Cbor::Map(m)) = meta.get("metadata") {
        for (k, v) in m {
            if let (Some(k), Some(v)) = (k.as_text(), v.as_text()) {
                sd.metadata.push((k.to_string(), v.to_string()));
            }
        }
    }
    let avail = (bytes.len() - data_start.min(bytes.len())) as u64;
    let mut total: u64 = 0;
    for (k, d) in tensors {
        let name = k.as_text().ok_or_else(|| ierr!(Format, "burnpack metadata: a tensor name is not text"))?;
        let dtype = dtype_of(name, d.get("dtype").ok_or_else(|| ierr!(Format, "burnpack tensor '{}' has no dtype", name))?)?;
        let Some(Cbor::Array(shape_c)) = d.get("shape") else {
            ibail!(Format, "burnpack tensor '{}' has no shape", name);
        };
        if shape_c.len() > 16 {
            ibail!(LimitExceeded, "burnpack tensor '{}' has rank {}", name, shape_c.len());
        }
        let mut shape = Vec::with_capacity(shape_c.len());
        let mut numel: u64 = 1;
        for s in shape_c {
            let s = s.as_u64().ok_or_else(|| ierr!(Format, "burnpack tensor '{}': a dimension is not an unsigned integer", name))?;
            numel = numel.checked_mul(s).ok_or_else(|| ierr!(LimitExceeded, "burnpack tensor '{}': shape overflows", name))?;
            shape.push(usize::try_from(s).map_err(|_| ierr!(LimitExceeded, "burnpack tensor '{}': dimension {} too large", name, s))?);
        }
        let (b, e) = match d.get("data_offsets") {
            Some(Cbor::Array(o)) if o.len() == 2 => match (o[0].as_u64(), o[1].as_u64()) {
                (Some(b), Some(e)) => (b, e),
                _ => ibail!(Format, "burnpack tensor '{}': data_offsets are not unsigned integers", name),
            },
            _ => ibail!(Format, "burnpack tensor '{}': data_offsets must be [start, end]", name),
        };
        let need = numel.checked_mul(dtype.size() as u64).ok_or_else(|| ierr!(LimitExceeded, "burnpack tensor '{}': size overflows", name))?;
        if e < b || e - b != need {
            ibail!(Format, "burnpack tensor '{}': data_offsets [{}, {}) hold {} bytes but shape {:?} of {} needs {}", name, b, e, e.wrapping_sub(b), shape, dtype.name(), need);
        }
        if e > avail {
            ibail!(
                Truncated,
                "burnpack tensor '{}': data [{}, {}) ends past the file (data section at offset {}, {} bytes long)",
                name,
                b,
                e,
                data_start,
                avail
            );
        }
        // burn writes tensors one after the other: ranges that overlap (and would multiply what is
        // copied out of the file) are refused.
        total += need;
        if total > avail {
            ibail!(LimitExceeded, "burnpack tensors up to '{}' hold {} bytes, more than the {}-byte data section (overlapping ranges)", name, total, avail);
        }
        let (b, e) = (data_start + b as usize, data_start + e as usize);
        sd.push(name.to_string(), Tensor { shape, dtype, data: bytes[b..e].to_vec() })?;
    }
    Ok(sd)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// CBOR text of length < 24.
    fn text(s: &str) -> Vec<u8> {
        let mut v = vec![0x60 | s.len() as u8];
        v.extend_from_slice(s.as_bytes());
        v
    }

    fn tiny_pack(shape_bytes: &[u8], end: u8) -> Vec<u8> {
        // {"tensors": {"w": {"dtype": "F32", "shape": shape, "data_offsets": [0, end]}}}
        let mut m = vec![0xa1];
        m.extend(text("tensors"));
        m.push(0xa1);
        m.extend(text("w"));
        m.push(0xa3);
        m.extend(text("dtype"));
        m.extend(text("F32"));
        m.extend(text("shape"));
        m.extend_from_slice(shape_bytes);
        m.extend(text("data_offsets"));
        m.extend([0x82, 0x00, 0x18, end]);
        let mut f = MAGIC.to_vec();
        f.extend(1u16.to_le_bytes());
        f.extend((m.len() as u32).to_le_bytes());
        f.extend(m);
        f.resize(ALIGN, 0);
        for x in [1.0f32, 2.0] {
            f.extend(x.to_le_bytes());
        }
        f
    }

    #[test]
    fn reads_a_minimal_pack() {
        let f = tiny_pack(&[0x81, 0x02], 8);
        let sd = read(&f).unwrap();
        assert_eq!(sd.tensors.len(), 1);
        assert_eq!(sd.get("w").unwrap().to_f64().unwrap(), vec![1.0, 2.0]);
    }

    #[test]
    fn rejects_bad_inputs_with_specific_errors() {
        use crate::ImportErrorKind as K;
        let f = tiny_pack(&[0x81, 0x02], 8);
        // Wrong size for the shape.
        let e = read(&tiny_pack(&[0x81, 0x03], 8)).unwrap_err();
        assert_eq!(e.kind(), K::Format, "{e}");
        assert!(e.message().contains("'w'"), "{e}");
        // Truncated data.
        let e = read(&f[..f.len() - 1]).unwrap_err();
        assert_eq!(e.kind(), K::Truncated, "{e}");
        // Truncated metadata.
        let e = read(&f[..40]).unwrap_err();
        assert_eq!(e.kind(), K::Truncated, "{e}");
        // An array claiming 2^32 entries: refused before allocating.
        let e = read(&tiny_pack(&[0x9a, 0xff, 0xff, 0xff, 0xff], 8)).unwrap_err();
        assert_eq!(e.kind(), K::Truncated, "{e}");
        // Indefinite length.
        let e = read(&tiny_pack(&[0x9f, 0x02, 0xff], 8)).unwrap_err();
        assert_eq!(e.kind(), K::Unsupported, "{e}");
        // Wrong version.
        let mut g = f.clone();
        g[4] = 9;
        assert_eq!(read(&g).unwrap_err().kind(), K::Unsupported);
        // Deep nesting and item counts are bounded.
        let mut deep = vec![0x81u8; 10_000];
        deep.push(0x00);
        assert_eq!(decode_cbor(&deep, 0).unwrap_err().kind(), K::LimitExceeded);
        let mut many = vec![0x9a];
        many.extend(((MAX_ITEMS + 1) as u32).to_be_bytes());
        many.resize(many.len() + MAX_ITEMS + 1, 0x00);
        assert_eq!(decode_cbor(&many, 0).unwrap_err().kind(), K::LimitExceeded);
        // Every prefix fails cleanly.
        for n in 0..f.len() {
            assert!(read(&f[..n]).is_err());
        }
    }
}
