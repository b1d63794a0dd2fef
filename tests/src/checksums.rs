//! sha256 helpers and the `name<TAB>shape<TAB>dtype<TAB>sha256` TSV files written by the generators
//! (`tests/fixtures/detweights/*.tsv`, `tests/fixtures/mobilenetv2_checksums.tsv`).

use sha2::{Digest, Sha256};
use std::path::Path;

/// Lower-case hex sha256.
pub fn sha256_hex(bytes: &[u8]) -> String {
    let d = Sha256::digest(bytes);
    d.iter().map(|b| format!("{b:02x}")).collect()
}

/// `[2,3]` -> "2x3", `[]` -> "scalar" (the notation of KEYS.txt and the checksum TSVs).
pub fn shape_string(shape: &[usize]) -> String {
    if shape.is_empty() {
        "scalar".to_string()
    } else {
        shape
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .join("x")
    }
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChecksumRow {
    pub name: String,
    /// "AxBxC" or "scalar".
    pub shape: String,
    /// "float32" / "int64".
    pub dtype: String,
    /// sha256 of the tensor's C-order little-endian bytes.
    pub sha256: String,
}

/// Comment lines (`#`) of a TSV, without the leading "# ".
pub fn tsv_comments(path: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .filter_map(|l| l.strip_prefix('#'))
        .map(|l| l.trim().to_string())
        .collect()
}

/// Data rows of a checksum TSV (comment lines skipped). Panics on malformed rows.
pub fn read_checksum_tsv(path: &Path) -> Vec<ChecksumRow> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let c: Vec<&str> = l.split('\t').collect();
            assert_eq!(c.len(), 4, "{}: bad row {l:?}", path.display());
            ChecksumRow {
                name: c[0].into(),
                shape: c[1].into(),
                dtype: c[2].into(),
                sha256: c[3].into(),
            }
        })
        .collect()
}
