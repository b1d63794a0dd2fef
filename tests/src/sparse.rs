//! Byte-identical `torch.save` files without torch: a committed *skeleton* (every byte of the real file
//! that is not raw tensor-storage data, in file order) plus a *layout* (where each storage's bytes go and
//! which detweights tensor fills it) plus the sha256 of the real file. Written by
//! `tests/gen/torch_ckpt_fixtures.py`; fixtures in `tests/fixtures/torch_ckpt/`.

use crate::checksums::sha256_hex;
use crate::detweights::{svr_tmnet_state_dict, ArchCfg, NamedTensor};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// The committed checkpoint fixtures (file stems).
pub const TORCH_FIXTURES: [&str; 3] = [
    "svr_tmnet_legacy_cuda",
    "svr_tmnet_legacy_alias",
    "svr_tmnet_zip",
];

#[derive(Clone, Debug, Deserialize)]
pub struct Segment {
    /// Byte offset of the storage data in the real file.
    pub offset: u64,
    /// Length in bytes.
    pub length: u64,
    /// torch storage key (legacy: address string; zip: "0", "1", ...).
    pub storage_key: String,
    /// state_dict tensor whose C-order little-endian bytes fill the storage.
    pub tensor: String,
    /// "f32" | "i64".
    pub dtype: String,
    pub numel: u64,
    /// Location tag written by torch ("cuda:0" / "cpu").
    pub location: String,
    /// Other state_dict names that share this storage (estimate2.* in the alias variant).
    #[serde(default)]
    pub aliases: Vec<String>,
}

#[derive(Clone, Debug, Deserialize)]
pub struct LayoutDetweights {
    /// Hex string "0x...".
    pub seed: String,
    pub arch: String,
    pub enc_width: usize,
    pub latent: usize,
}

#[derive(Clone, Debug, Deserialize)]
pub struct Layout {
    pub format: String,
    pub file: String,
    pub file_bytes: u64,
    pub file_sha256: String,
    pub skeleton: String,
    pub skeleton_bytes: u64,
    pub skeleton_sha256: String,
    pub torch_version: String,
    /// "legacy" | "zip".
    pub container: String,
    pub detweights: LayoutDetweights,
    pub tensors: usize,
    pub storages: usize,
    pub aliased_tensors: usize,
    /// Sorted by offset, non-overlapping.
    pub segments: Vec<Segment>,
}

impl Layout {
    pub fn seed(&self) -> u64 {
        let s = self.detweights.seed.trim_start_matches("0x");
        u64::from_str_radix(s, 16).expect("layout seed")
    }

    pub fn arch(&self) -> ArchCfg {
        ArchCfg {
            enc_width: self.detweights.enc_width,
            latent: self.detweights.latent,
        }
    }
}

pub fn torch_ckpt_dir() -> PathBuf {
    crate::fixtures_dir().join("torch_ckpt")
}

pub fn load_layout(path: &Path) -> Layout {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let l: Layout =
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(l.format, "tmnet-lite-sparse-v1", "{}", path.display());
    l
}

/// Interleave `skeleton` with the storage bytes of `tensors` (looked up by name) at the layout's offsets.
/// Panics if a tensor is missing or its size/dtype disagrees with the layout, or the sizes do not add up.
pub fn reassemble(skeleton: &[u8], layout: &Layout, tensors: &[NamedTensor]) -> Vec<u8> {
    assert_eq!(
        skeleton.len() as u64,
        layout.skeleton_bytes,
        "skeleton size"
    );
    let by_name: std::collections::HashMap<&str, &NamedTensor> =
        tensors.iter().map(|t| (t.name.as_str(), t)).collect();
    let mut out = Vec::with_capacity(layout.file_bytes as usize);
    let mut sk = 0usize; // position in the skeleton
    for s in &layout.segments {
        let gap = (s.offset as usize)
            .checked_sub(out.len())
            .expect("segments overlap or unsorted");
        out.extend_from_slice(&skeleton[sk..sk + gap]);
        sk += gap;
        let t = by_name
            .get(s.tensor.as_str())
            .unwrap_or_else(|| panic!("no tensor {}", s.tensor));
        let want_dtype = match s.dtype.as_str() {
            "f32" => crate::detweights::DType::F32,
            "i64" => crate::detweights::DType::I64,
            d => panic!("dtype {d}"),
        };
        assert_eq!(t.dtype(), want_dtype, "{}", s.tensor);
        assert_eq!(t.numel() as u64, s.numel, "{}", s.tensor);
        let b = t.le_bytes();
        assert_eq!(b.len() as u64, s.length, "{}", s.tensor);
        out.extend_from_slice(&b);
    }
    out.extend_from_slice(&skeleton[sk..]);
    assert_eq!(out.len() as u64, layout.file_bytes, "reassembled size");
    out
}

/// Rebuild the committed fixture `name` (one of [`TORCH_FIXTURES`]) from detweights and check its
/// sha256 against the file torch wrote. `tensors`: a precomputed state_dict to reuse, or `None`.
pub fn rebuild_fixture(name: &str, tensors: Option<&[NamedTensor]>) -> Vec<u8> {
    let dir = torch_ckpt_dir();
    let layout = load_layout(&dir.join(format!("{name}.layout.json")));
    let skel_path = dir.join(&layout.skeleton);
    let skel = std::fs::read(&skel_path).unwrap_or_else(|e| panic!("{}: {e}", skel_path.display()));
    assert_eq!(
        sha256_hex(&skel),
        layout.skeleton_sha256,
        "{name}: skeleton sha256"
    );
    let owned;
    let tensors = match tensors {
        Some(t) => t,
        None => {
            owned = svr_tmnet_state_dict(layout.seed(), &layout.arch());
            &owned
        }
    };
    let bytes = reassemble(&skel, &layout, tensors);
    assert_eq!(
        sha256_hex(&bytes),
        layout.file_sha256,
        "{name}: reassembled file sha256"
    );
    bytes
}
