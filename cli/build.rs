//! With the `bundled-model` feature (default), embed `models/tmnet-lite-default.tmw` when it exists
//! at build time: emits `cfg(tmnet_bundled_model)` and `TMNET_BUNDLED_MODEL_PATH` for `include_bytes!`.
use std::path::PathBuf;

fn main() {
    println!("cargo::rustc-check-cfg=cfg(tmnet_bundled_model)");
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("CARGO_MANIFEST_DIR"));
    let models = manifest.join("..").join("models");
    let model = models.join("tmnet-lite-default.tmw");
    println!("cargo::rerun-if-changed={}", model.display());
    println!("cargo::rerun-if-changed={}", models.display());
    println!("cargo::rerun-if-env-changed=TMNET_NO_BUNDLED_MODEL");
    let wanted = std::env::var_os("CARGO_FEATURE_BUNDLED_MODEL").is_some() && std::env::var_os("TMNET_NO_BUNDLED_MODEL").is_none();
    if wanted && model.is_file() {
        let abs = model.canonicalize().unwrap_or(model);
        println!("cargo::rustc-cfg=tmnet_bundled_model");
        println!("cargo::rustc-env=TMNET_BUNDLED_MODEL_PATH={}", abs.display());
    }
}
