//! The core's point-cloud encoder against PyTorch: the authors' `Pretrain` autoencoder (PointNetfeat
//! 3-64-128-1024 + Linear + BN + ReLU, then decoder.0) with seeded weights and batch-norm statistics
//! (`tests/gen/make_golden_ae.py` -> `fixtures/golden/ae_small`), converted by the weights-tool from
//! its authors' key names, run by the engine on every instruction set this host has.

use tmnet_lite::config::EncoderKind;
use tmnet_lite::{Engine, EngineOptions, Head, ModelConfig, ReconstructOptions, Weights};
use tmnet_lite_tests::golden::Bundle;
use tmnet_lite_weights::{convert, detect_layout, ConvertOptions, Layout, SourceFormat, StateDict, Tensor};

fn state_dict(g: &Bundle) -> StateDict {
    let keys = g.meta_at(&["state_dict_keys"]).as_array().expect("state_dict_keys");
    let mut sd = StateDict::new(SourceFormat::Safetensors);
    for k in keys {
        let k = k.as_str().unwrap();
        let shape = g.shape(k).to_vec();
        let t = if g.entry(k).dtype == "i64" { Tensor::from_i64(&shape, &g.i64(k)) } else { Tensor::from_f32(&shape, &g.f32(k)) };
        sd.push(k.to_string(), t).unwrap();
    }
    sd
}

/// max |a - b| / max(1e-3, max |b|).
fn rel_err(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-3);
    a.iter().zip(b).fold(0f32, |m, (x, y)| m.max((x - y).abs())) / scale
}

fn compact() -> (Bundle, Vec<u8>) {
    let g = Bundle::load("ae_small");
    let sd = state_dict(&g);
    assert_eq!(detect_layout(&sd), Layout::PretrainAE);
    let (bytes, report) = convert(&sd, &ConvertOptions::default()).expect("convert the Pretrain autoencoder");
    assert!(report.max_abs_err() < 1e-5, "f32 conversion error {}", report.max_abs_err());
    (g, bytes)
}

#[test]
fn pointnet_and_deform1_match_pytorch_on_every_isa() {
    let (g, bytes) = compact();
    let cfg = ModelConfig::from_metadata(Weights::from_bytes(&bytes).unwrap().metadata()).unwrap();
    assert_eq!((cfg.encoder, cfg.latent, cfg.stages), (EncoderKind::PointNet, 32, 1));
    let pts = g.f32x3("points");
    assert_eq!(pts.len(), 2500);
    let z_ref = g.f32("z");
    assert!(z_ref.iter().filter(|v| **v > 0.0).count() >= 8, "the fixture's latent should not be mostly ReLU zeros");
    let v0 = Bundle::load("template").f32x3("V0");
    let v1_ref = g.f32("V1");
    for isa in tmnet_lite::simd::available() {
        let e = Engine::new(Weights::from_bytes(&bytes).unwrap(), EngineOptions { isa: Some(isa), threads: 2, clock: None, ..Default::default() }).unwrap();
        let z = e.encode_points(&pts).unwrap();
        let err = rel_err(&z, &z_ref);
        assert!(err <= 1e-4, "{}: z relative error {err}", isa.name());
        // Zeros of the ReLU are exact on both sides.
        for (k, (a, b)) in z.iter().zip(&z_ref).enumerate() {
            assert_eq!(*a == 0.0, *b == 0.0, "{}: z[{k}] = {a} vs {b}", isa.name());
        }
        let v1 = e.head(Head::Deform1, &z, &v0).unwrap();
        let err = rel_err(&v1, &v1_ref);
        assert!(err <= 1e-4, "{}: V1 relative error {err}", isa.name());
        eprintln!("{}: z rel err {:.2e}, V1 rel err {err:.2e}", isa.name(), rel_err(&z, &z_ref));
    }
}

#[test]
fn point_order_does_not_change_the_latent() {
    let (g, bytes) = compact();
    let e = Engine::new(Weights::from_bytes(&bytes).unwrap(), EngineOptions::default()).unwrap();
    let pts = g.f32x3("points");
    let z = e.encode_points(&pts).unwrap();
    let mut rev = pts.clone();
    rev.reverse();
    // Rotate by a prime so points change their position within SIMD tiles.
    rev.rotate_left(7);
    let z2 = e.encode_points(&rev).unwrap();
    assert!(rel_err(&z2, &z) <= 1e-6, "max over points must not depend on their order: {}", rel_err(&z2, &z));
    // Fewer points (a subset) still encode; a duplicated cloud gives the same max.
    let mut twice = pts.clone();
    twice.extend_from_slice(&pts);
    assert!(rel_err(&e.encode_points(&twice).unwrap(), &z) <= 1e-6);
    assert!(e.encode_points(&pts[..100]).is_ok());
}

#[test]
fn the_autoencoder_reconstructs_a_mesh_from_the_cloud() {
    let (g, bytes) = compact();
    let e = Engine::new(Weights::from_bytes(&bytes).unwrap(), EngineOptions::default()).unwrap();
    let r = e.reconstruct_points(&g.f32x3("points"), &ReconstructOptions::default()).unwrap();
    // A stage-1 model: the deformed template, every face kept.
    assert_eq!(r.mesh.faces.len(), 5120);
    assert_eq!(r.mesh.positions.len(), 2562);
    let v1_ref = g.f32("V1");
    let flat: Vec<f32> = r.mesh.positions.iter().flatten().copied().collect();
    assert!(rel_err(&flat, &v1_ref) <= 1e-4, "mesh vertices vs PyTorch V1: {}", rel_err(&flat, &v1_ref));
    // Bad clouds are typed errors.
    assert!(e.reconstruct_points(&[], &ReconstructOptions::default()).is_err());
    assert!(e.reconstruct_points(&[[f32::NAN, 0.0, 0.0]], &ReconstructOptions::default()).is_err());
}
