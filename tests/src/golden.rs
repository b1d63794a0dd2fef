//! Golden fixture bundles: `tests/fixtures/golden/<name>.json` (index) + `<name>.bin` (blob), written by
//! `tests/gen/bundle.py`. Arrays are C-order little-endian; every array and the blob carry a sha256
//! that [`Bundle::load`] verifies.
//!
//! Bundles: `encoder_full`, `encoder_small`, `encoder_small_adaptive`, `heads_full`, `heads_small`
//! (tests/gen/make_golden.py), `pipeline_full`, `pipeline_small`, `prune_cases`, `template`
//! (tests/gen/reference_pipeline.py), `ae_small` (tests/gen/make_golden_ae.py). Contents: tests/gen/README.md.

use crate::checksums::sha256_hex;
use serde::Deserialize;
use std::path::Path;

/// Every committed bundle.
pub const BUNDLES: [&str; 10] = [
    "ae_small",
    "encoder_full",
    "encoder_small",
    "encoder_small_adaptive",
    "heads_full",
    "heads_small",
    "pipeline_full",
    "pipeline_small",
    "prune_cases",
    "template",
];

#[derive(Clone, Debug, Deserialize)]
pub struct Entry {
    pub name: String,
    /// "f32" | "i64" | "i32" | "u8".
    pub dtype: String,
    pub shape: Vec<usize>,
    pub offset: usize,
    pub nbytes: usize,
    pub sha256: String,
}

#[derive(Debug, Deserialize)]
struct Index {
    format: String,
    blob: String,
    blob_bytes: usize,
    blob_sha256: String,
    generator: String,
    meta: serde_json::Value,
    tensors: Vec<Entry>,
}

#[derive(Debug)]
pub struct Bundle {
    pub name: String,
    /// Script that wrote it.
    pub generator: String,
    /// Free-form metadata (counts, seeds, stats).
    pub meta: serde_json::Value,
    pub entries: Vec<Entry>,
    blob: Vec<u8>,
}

impl Bundle {
    /// Load `tests/fixtures/golden/<name>.json` and its blob; verify all sha256s.
    pub fn load(name: &str) -> Bundle {
        Self::load_path(&crate::golden_dir().join(format!("{name}.json")))
    }

    pub fn load_path(json: &Path) -> Bundle {
        let text =
            std::fs::read_to_string(json).unwrap_or_else(|e| panic!("{}: {e}", json.display()));
        let idx: Index =
            serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", json.display()));
        assert_eq!(idx.format, "tmnet-lite-bundle-v1");
        let bp = json.with_file_name(&idx.blob);
        let blob = std::fs::read(&bp).unwrap_or_else(|e| panic!("{}: {e}", bp.display()));
        assert_eq!(blob.len(), idx.blob_bytes, "{}: size", bp.display());
        assert_eq!(
            sha256_hex(&blob),
            idx.blob_sha256,
            "{}: sha256",
            bp.display()
        );
        for e in &idx.tensors {
            let esz = match e.dtype.as_str() {
                "f32" | "i32" => 4,
                "i64" => 8,
                "u8" => 1,
                d => panic!("{}: dtype {d}", e.name),
            };
            assert_eq!(
                e.nbytes,
                esz * e.shape.iter().product::<usize>(),
                "{}: nbytes",
                e.name
            );
            assert_eq!(
                sha256_hex(&blob[e.offset..e.offset + e.nbytes]),
                e.sha256,
                "{}: sha256",
                e.name
            );
        }
        let name = json
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        Bundle {
            name,
            generator: idx.generator,
            meta: idx.meta,
            entries: idx.tensors,
            blob,
        }
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.entries.iter().map(|e| e.name.as_str())
    }

    pub fn has(&self, name: &str) -> bool {
        self.entries.iter().any(|e| e.name == name)
    }

    pub fn entry(&self, name: &str) -> &Entry {
        self.entries
            .iter()
            .find(|e| e.name == name)
            .unwrap_or_else(|| panic!("bundle {}: no array {name}", self.name))
    }

    pub fn shape(&self, name: &str) -> &[usize] {
        &self.entry(name).shape
    }

    /// Raw little-endian bytes of one array.
    pub fn bytes(&self, name: &str) -> &[u8] {
        let e = self.entry(name);
        &self.blob[e.offset..e.offset + e.nbytes]
    }

    fn typed(&self, name: &str, dtype: &str) -> &[u8] {
        let e = self.entry(name);
        assert_eq!(
            e.dtype, dtype,
            "bundle {}: {name} is {}",
            self.name, e.dtype
        );
        self.bytes(name)
    }

    pub fn f32(&self, name: &str) -> Vec<f32> {
        self.typed(name, "f32")
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect()
    }

    pub fn i64(&self, name: &str) -> Vec<i64> {
        self.typed(name, "i64")
            .chunks_exact(8)
            .map(|c| i64::from_le_bytes(c.try_into().unwrap()))
            .collect()
    }

    pub fn i32(&self, name: &str) -> Vec<i32> {
        self.typed(name, "i32")
            .chunks_exact(4)
            .map(|c| i32::from_le_bytes(c.try_into().unwrap()))
            .collect()
    }

    pub fn u8(&self, name: &str) -> Vec<u8> {
        self.typed(name, "u8").to_vec()
    }

    /// f32 array of shape [N,3] as rows.
    pub fn f32x3(&self, name: &str) -> Vec<[f32; 3]> {
        let s = self.shape(name);
        assert!(s.len() == 2 && s[1] == 3, "{name}: shape {s:?}");
        self.f32(name)
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect()
    }

    /// Integer array of shape [N,3] (i32 or i64) as rows.
    pub fn idx3(&self, name: &str) -> Vec<[u32; 3]> {
        let s = self.shape(name);
        assert!(s.len() == 2 && s[1] == 3, "{name}: shape {s:?}");
        let v: Vec<i64> = match self.entry(name).dtype.as_str() {
            "i32" => self.i32(name).into_iter().map(i64::from).collect(),
            "i64" => self.i64(name),
            d => panic!("{name}: dtype {d}"),
        };
        v.chunks_exact(3)
            .map(|c| [c[0] as u32, c[1] as u32, c[2] as u32])
            .collect()
    }

    /// `meta[path...]` (panics if absent).
    pub fn meta_at(&self, path: &[&str]) -> &serde_json::Value {
        let mut v = &self.meta;
        for p in path {
            v = v
                .get(p)
                .unwrap_or_else(|| panic!("bundle {}: no meta {path:?}", self.name));
        }
        v
    }
}
