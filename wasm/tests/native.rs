//! Native half of the native-vs-wasm comparison: frames the test image with the core's framing (as
//! the bindings do by default) and reconstructs it with the test model on the host's best ISA, and
//! writes the mesh where `tests/bindings.rs` (run on wasm32 under Node) reads it.
//! Run it before the wasm tests (`scripts/test-wasm.sh` does).
#![cfg(not(target_arch = "wasm32"))]

mod common;

use common::MeshFile;
use tmnet_lite::framing::{self, FramingOptions};
use tmnet_lite::{Engine, EngineOptions, ImageView, Isa, ReconstructOptions, Weights};

fn reconstruct(isa: Option<Isa>) -> (MeshFile, tmnet_lite::Reconstruction) {
    let bytes = common::model_bytes();
    let w = Weights::from_bytes(&bytes).unwrap();
    let checksum = w.checksum();
    let engine = Engine::new(
        w,
        EngineOptions {
            isa,
            threads: 1,
            clock: None,
            ..Default::default()
        },
    )
    .unwrap();
    let img = common::test_image(common::IMAGE);
    let opts = ReconstructOptions {
        seed: common::SEED,
        ..Default::default()
    };
    let framed = framing::frame(
        &ImageView::rgba(&img, common::IMAGE, common::IMAGE),
        None,
        &FramingOptions::for_model(engine.config()),
    )
    .unwrap();
    let rec = engine.reconstruct(&framed.view(), &opts).unwrap();
    let f = MeshFile {
        model_checksum: checksum,
        positions: rec.mesh.positions.clone(),
        faces: rec.mesh.faces.clone(),
        face_stage: rec.face_stage.clone(),
    };
    (f, rec)
}

#[test]
fn native_mesh_for_the_wasm_comparison() {
    let (f, rec) = reconstruct(None);
    // The test model must exercise every stage: both prunes remove faces and stage 3 moves vertices.
    assert!(
        rec.stats.pruned1 > 50 && rec.stats.pruned2 > 50,
        "{:?}",
        rec.stats
    );
    assert!(rec.stats.refined_vertices > 10, "{:?}", rec.stats);
    assert!(f.faces.len() > 1000, "{} faces", f.faces.len());

    let path =
        std::env::var("TMNET_NATIVE_MESH").unwrap_or_else(|_| common::default_native_mesh_path());
    if let Some(dir) = std::path::Path::new(&path).parent() {
        std::fs::create_dir_all(dir).unwrap();
    }
    std::fs::write(&path, f.to_bytes()).unwrap();
    // Sidecars for `scripts/wasm-tool.mjs compare-native`, which checks the built web modules too.
    std::fs::write(format!("{path}.tmw"), common::model_bytes()).unwrap();
    std::fs::write(format!("{path}.rgba"), common::test_image(common::IMAGE)).unwrap();
    let meta = format!(
        "{{\"seed\": \"{}\", \"width\": {}, \"height\": {}, \"isa\": \"{}\"}}\n",
        common::SEED,
        common::IMAGE,
        common::IMAGE,
        rec.isa
    );
    std::fs::write(format!("{path}.json"), meta).unwrap();
    eprintln!(
        "native ({}): {} vertices, {} faces (pruned {} + {}, {} boundary vertices refined) -> {path}",
        rec.isa, f.positions.len(), f.faces.len(), rec.stats.pruned1, rec.stats.pruned2, rec.stats.refined_vertices
    );
    assert_eq!(MeshFile::from_bytes(&f.to_bytes()).unwrap(), f);
}

#[test]
fn every_native_isa_gives_the_same_mesh() {
    let (best, _) = reconstruct(None);
    for isa in tmnet_lite::Isa::available() {
        let (m, _) = reconstruct(Some(isa));
        let d = best.compare(&m).unwrap_or_else(|e| panic!("{isa}: {e}"));
        assert!(d <= 1e-4, "{isa}: max vertex difference {d}");
    }
}

#[test]
fn model_bytes_are_deterministic() {
    assert_eq!(common::model_bytes(), common::model_bytes());
    assert_eq!(
        common::test_image(common::IMAGE),
        common::test_image(common::IMAGE)
    );
}
