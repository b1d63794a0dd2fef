//! safetensors: `u64 LE header length`, a JSON header `{name: {dtype, shape, data_offsets}, "__metadata__":
//! {str: str}}`, then the data section. Hand-written (the format is small); every offset is checked.
#![forbid(unsafe_code)]

use serde_json::{Map, Value as Json};

use crate::error::{ibail, ierr, Result};
use crate::tensor::{SourceFormat, StateDict, Tensor, TensorDType};

/// Largest header accepted (the reference implementation's limit).
pub const MAX_HEADER: u64 = 100 << 20;
/// Most tensors accepted.
pub const MAX_TENSORS: usize = 1 << 16;

/// Whether `bytes` looks like a safetensors file (header length fits, header starts with `{`).
pub fn looks_safetensors(bytes: &[u8]) -> bool {
    if bytes.len() < 10 {
        return false;
    }
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap_or([0; 8]));
    (2..=MAX_HEADER).contains(&n) && bytes[8] == b'{'
}

/// A data-section offset as a file offset, for messages: `hend + x`, or "beyond 2^64" when that
/// does not fit in a `u64`.
fn file_offset(hend: usize, x: u64) -> String {
    match (hend as u64).checked_add(x) {
        Some(o) => o.to_string(),
        None => "(beyond 2^64)".to_string(),
    }
}

/// Read a safetensors file.
pub fn read(bytes: &[u8]) -> Result<StateDict> {
    if bytes.len() < 8 {
        ibail!(Truncated, "safetensors file of {} bytes has no header length", bytes.len());
    }
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap_or([0; 8]));
    if n > MAX_HEADER {
        ibail!(LimitExceeded, "safetensors header length {} exceeds the limit of {} bytes", n, MAX_HEADER);
    }
    if n > (bytes.len() - 8) as u64 {
        ibail!(Truncated, "safetensors header declares {} bytes but the file has only {} after offset 8", n, bytes.len() - 8);
    }
    // n <= bytes.len() - 8, so this fits; checked all the same.
    let hend = usize::try_from(n).ok().and_then(|n| n.checked_add(8)).ok_or_else(|| ierr!(LimitExceeded, "safetensors header length {} does not fit in memory", n))?;
    let header: Json = serde_json::from_slice(&bytes[8..hend]).map_err(|e| ierr!(Format, "safetensors header (offsets 8..{}) is not valid JSON: {}", hend, e))?;
    let Json::Object(map) = header else {
        ibail!(Format, "safetensors header is not a JSON object")
    };
    if map.len() > MAX_TENSORS + 1 {
        ibail!(LimitExceeded, "safetensors header lists {} tensors (limit {})", map.len(), MAX_TENSORS);
    }
    let data = &bytes[hend..];
    let mut sd = StateDict::new(SourceFormat::Safetensors);
    let mut spans = Vec::new();
    for (name, v) in &map {
        if name == "__metadata__" {
            let Json::Object(m) = v else {
                ibail!(Format, "safetensors __metadata__ is not an object")
            };
            for (k, x) in m {
                match x {
                    Json::String(s) => sd.metadata.push((k.clone(), s.clone())),
                    _ => ibail!(Format, "safetensors __metadata__ entry '{}' is not a string", k),
                }
            }
            continue;
        }
        let obj = v.as_object().ok_or_else(|| ierr!(Format, "safetensors entry '{}' is not an object", name))?;
        let dt = obj.get("dtype").and_then(|d| d.as_str()).ok_or_else(|| ierr!(Format, "safetensors entry '{}' has no dtype", name))?;
        let dtype = TensorDType::from_safetensors(dt).ok_or_else(|| ierr!(Unsupported, "safetensors entry '{}' has unsupported dtype {}", name, dt))?;
        let shape_j = obj.get("shape").and_then(|s| s.as_array()).ok_or_else(|| ierr!(Format, "safetensors entry '{}' has no shape", name))?;
        if shape_j.len() > 16 {
            ibail!(LimitExceeded, "safetensors entry '{}' has rank {}", name, shape_j.len());
        }
        let mut shape = Vec::with_capacity(shape_j.len());
        let mut numel: u64 = 1;
        for d in shape_j {
            let d = d.as_u64().ok_or_else(|| ierr!(Format, "safetensors entry '{}' has a non-integer dimension", name))?;
            numel = numel.checked_mul(d).ok_or_else(|| ierr!(LimitExceeded, "safetensors entry '{}': shape overflows", name))?;
            shape.push(d as usize);
        }
        let offs = obj.get("data_offsets").and_then(|o| o.as_array()).ok_or_else(|| ierr!(Format, "safetensors entry '{}' has no data_offsets", name))?;
        let (b, e) = match offs.as_slice() {
            [b, e] => (
                b.as_u64().ok_or_else(|| ierr!(Format, "safetensors entry '{}': bad data_offsets", name))?,
                e.as_u64().ok_or_else(|| ierr!(Format, "safetensors entry '{}': bad data_offsets", name))?,
            ),
            _ => ibail!(Format, "safetensors entry '{}': data_offsets must be [begin, end]", name),
        };
        if b > e {
            ibail!(Format, "safetensors entry '{}': data_offsets [{}, {}) end before they begin", name, b, e);
        }
        if e > data.len() as u64 {
            ibail!(
                Truncated,
                "safetensors entry '{}': data_offsets [{}, {}) (file offsets {}..{}) lie outside the {}-byte data section",
                name,
                b,
                e,
                file_offset(hend, b),
                file_offset(hend, e),
                data.len()
            );
        }
        let need = numel.checked_mul(dtype.size() as u64);
        if need != e.checked_sub(b) {
            ibail!(Format, "safetensors entry '{}': {} data bytes for shape {:?} of {} (needs {:?})", name, e.saturating_sub(b), shape, dt, need);
        }
        spans.push((b, e, name.clone()));
        // JSON object keys are unique, so no duplicate check is needed.
        sd.tensors.push((name.clone(), Tensor { shape, dtype, data: data[b as usize..e as usize].to_vec() }));
    }
    spans.sort();
    for w in spans.windows(2) {
        if w[0].1 > w[1].0 {
            ibail!(Format, "safetensors entries '{}' and '{}' overlap", w[0].2, w[1].2);
        }
    }
    // Keep the file's data order (the JSON object is sorted by name).
    let order: std::collections::HashMap<&str, usize> = spans.iter().enumerate().map(|(i, s)| (s.2.as_str(), i)).collect();
    sd.tensors.sort_by_key(|(n, _)| order.get(n.as_str()).copied().unwrap_or(usize::MAX));
    crate::torch::strip_module_prefix(&mut sd);
    Ok(sd)
}

/// Write a safetensors file: tensors in the given order, data contiguous, header padded with spaces
/// to a multiple of 8 bytes.
pub fn write(tensors: &[(String, Tensor)], metadata: &[(String, String)]) -> Result<Vec<u8>> {
    let mut map = Map::new();
    if !metadata.is_empty() {
        let mut m = Map::new();
        for (k, v) in metadata {
            m.insert(k.clone(), Json::String(v.clone()));
        }
        map.insert("__metadata__".into(), Json::Object(m));
    }
    let mut off = 0usize;
    for (name, t) in tensors {
        if Some(t.data.len()) != t.numel().checked_mul(t.dtype.size()) {
            ibail!(ShapeMismatch, "tensor '{}': {} bytes for shape {:?} of {}", name, t.data.len(), t.shape, t.dtype.name());
        }
        if map.contains_key(name) {
            ibail!(Format, "tensor '{}' given twice", name);
        }
        let mut e = Map::new();
        e.insert("dtype".into(), Json::String(t.dtype.safetensors_name().into()));
        e.insert("shape".into(), Json::Array(t.shape.iter().map(|&d| Json::from(d as u64)).collect()));
        let end = off.checked_add(t.data.len()).ok_or_else(|| ierr!(LimitExceeded, "tensor '{}': the data section would exceed the address space", name))?;
        e.insert("data_offsets".into(), Json::Array(vec![Json::from(off as u64), Json::from(end as u64)]));
        map.insert(name.clone(), Json::Object(e));
        off = end;
    }
    let mut header = serde_json::to_vec(&Json::Object(map)).map_err(|e| ierr!(Format, "cannot encode the safetensors header: {}", e))?;
    while header.len() % 8 != 0 {
        header.push(b' ');
    }
    let mut out = Vec::with_capacity(header.len().saturating_add(8).saturating_add(off));
    out.extend_from_slice(&(header.len() as u64).to_le_bytes());
    out.extend_from_slice(&header);
    for (_, t) in tensors {
        out.extend_from_slice(&t.data);
    }
    Ok(out)
}
