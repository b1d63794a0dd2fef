//! The CLI half of the front-end parity check (issue #24): `tmnet-lite reconstruct` on a bundled
//! example image gives the OBJ bytes of the core called directly (the core's framing, then the
//! engine), with the default model on the generic kernels and one thread. `scripts/test-parity.sh`
//! compares the same image through the C API and the wasm build with the OBJ this test writes to
//! `$TMNET_PARITY_DIR/cli.obj` (when that variable is set).

mod common;

use std::path::{Path, PathBuf};

use tmnet_lite::framing::{self, FramingOptions};
use tmnet_lite::{Engine, EngineOptions, ImageView, Isa, ReconstructOptions, Weights};

/// The image every front end reconstructs.
const IMAGE: &str = "examples/images/chair.png";

fn default_model() -> PathBuf {
    common::repo_root().join("models/tmnet-lite-default.tmw")
}

#[test]
fn cli_obj_is_the_cores_framing_and_engine() {
    let model = default_model();
    if !model.is_file() {
        eprintln!("skipped: no {}", model.display());
        return;
    }
    let image = common::repo_root().join(IMAGE);
    let dir = common::tempdir("parity");
    let out = dir.join("cli.obj");
    let o = common::run(&[
        "reconstruct",
        image.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "--isa",
        "generic",
        "--threads",
        "1",
        "-o",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let cli = std::fs::read(&out).unwrap();

    // The core called directly: decode (the CLI's decoder is the image crate), frame, reconstruct.
    let rgba = image::open(&image).unwrap().into_rgba8();
    let (w, h) = rgba.dimensions();
    let engine = Engine::new(
        Weights::from_vec(std::fs::read(&model).unwrap()).unwrap(),
        EngineOptions { isa: Some(Isa::Generic), threads: 1, clock: None, ..Default::default() },
    )
    .unwrap();
    let framed = framing::frame(&ImageView::rgba(rgba.as_raw(), w as usize, h as usize), None, &FramingOptions::for_model(engine.config())).unwrap();
    assert_eq!(framed.mask_source, framing::MaskSource::Alpha);
    let rec = engine.reconstruct(&framed.view(), &ReconstructOptions::default()).unwrap();
    let core = tmnet_lite::mesh::obj::write(&rec.mesh);
    assert!(rec.mesh.face_count() > 100, "{} faces", rec.mesh.face_count());
    assert!(cli == core, "the CLI's OBJ ({} bytes) differs from the core's ({} bytes)", cli.len(), core.len());

    if let Some(d) = std::env::var_os("TMNET_PARITY_DIR").filter(|d| !d.is_empty()) {
        let d = Path::new(&d);
        std::fs::create_dir_all(d).unwrap();
        std::fs::write(d.join("cli.obj"), &cli).unwrap();
        eprintln!("wrote {} ({} faces, {} bytes)", d.join("cli.obj").display(), rec.mesh.face_count(), cli.len());
    }
    let _ = std::fs::remove_dir_all(&dir);
}
