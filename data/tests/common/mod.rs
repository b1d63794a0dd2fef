#![allow(dead_code)]
use std::path::{Path, PathBuf};

/// `shared/data` beside the repository (or `$TMNET_SHARED_DATA`); `None` if absent.
pub fn shared_data() -> Option<PathBuf> {
    if let Ok(p) = std::env::var("TMNET_SHARED") {
        let p = PathBuf::from(p).join("data");
        if p.join("meshes").exists() {
            return Some(p);
        }
    }
    if let Ok(p) = std::env::var("TMNET_SHARED_DATA") {
        let p = PathBuf::from(p);
        return p.exists().then_some(p);
    }
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    if p.join("meshes").exists() {
        Some(p)
    } else {
        eprintln!("shared/data not found next to the repository; skipping");
        None
    }
}

/// A fresh temporary folder.
pub fn temp_dir(name: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!(
        "tmnet-lite-data-test-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&p);
    std::fs::create_dir_all(&p).unwrap();
    p
}

pub fn median(v: &mut [f32]) -> f32 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}
