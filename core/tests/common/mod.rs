//! Shared by the hostile-input suites (`proptest_*.rs`, `alloc_bounds.rs`, `concurrency.rs`): the
//! tiny but complete model of `tmnet_lite::testing` (every tensor a real reconstruction needs, a
//! few KB), re-sealing of edited files, and the checks every accepted file must pass.
#![allow(dead_code)]

use tmnet_lite::{DType, Engine, EngineOptions, Weights, WeightsWriter};

/// The fixtures every crate shares (`tmnet_lite::testing`).
#[allow(unused_imports)]
pub use tmnet_lite::testing::{reseal, synthetic_model, tiny_config, tiny_model, Lcg, Tiny};

/// The tensors of model file `bytes` (f32, template faces u32) under other metadata `meta`.
pub fn with_metadata(bytes: &[u8], meta: &tmnet_lite::format::Metadata) -> Vec<u8> {
    let w = tmnet_lite::Weights::from_bytes(bytes).unwrap();
    let mut out = WeightsWriter::new();
    out.meta_all(meta);
    for t in w.tensors() {
        let v = w.get(&t.name).unwrap();
        if t.name.starts_with("template.faces") {
            out.u32(&t.name, &t.shape, &v.to_u32().unwrap()).unwrap();
        } else {
            out.f32(&t.name, &t.shape, &v.to_f32().unwrap(), DType::F32).unwrap();
        }
    }
    out.to_bytes()
}

pub fn engine_opts() -> EngineOptions {
    EngineOptions { threads: 1, ..Default::default() }
}

/// Parse `bytes`; when the reader accepts them, check every invariant a caller relies on (every
/// tensor inside the file, aligned, of the declared length, every conversion total) and try to
/// build an engine. Returns whether the file was accepted.
pub fn exercise(bytes: &[u8]) -> bool {
    let Ok(w) = Weights::from_bytes(bytes) else {
        return false;
    };
    for t in w.tensors() {
        assert!(t.offset.checked_add(t.len).is_some_and(|e| e <= bytes.len()), "tensor '{}' outside the file", t.name);
        assert_eq!(t.offset % 64, 0);
        assert_eq!(t.len, t.numel() * t.dtype.size());
        let v = w.get(&t.name).expect("listed tensor is found");
        assert_eq!(v.bytes.len(), t.len);
        let _ = w.f32(&t.name, &t.shape);
        let _ = v.to_u32();
        let _ = v.to_i8();
    }
    if let Ok(e) = Engine::new(w, engine_opts()) {
        let (v, f) = e.template();
        assert!(f.iter().flatten().all(|&i| (i as usize) < v.len()), "template index out of range");
    }
    true
}
