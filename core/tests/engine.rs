//! The engine end to end on a small random model: determinism, stage options, Send + Sync and
//! parallel use, typed errors for bad input, models without an estimator.

use tmnet_lite::config::names;
use tmnet_lite::testing::{write_model, Lcg, Slot, SlotKind};
use tmnet_lite::{DType, Engine, EngineOptions, ErrorKind, ImageView, ModelConfig, ReconstructOptions, Weights, WeightsWriter};

/// Thresholds at which the random test model prunes most of its stage-1 faces and only the
/// cleanup acts at stage 2 (about 100-150 faces stay); at (0.5, 0.3) or (0.5, 1.0) its flat stage-2
/// estimates remove every face, which is a `DegenerateMesh` error.
const TAU: [f32; 2] = [0.5, 3.0];

fn model(with_estimator1: bool, stages: usize) -> Vec<u8> {
    let mut cfg = ModelConfig::authors_svr();
    cfg.input_size = 64;
    cfg.latent = 16;
    cfg.encoder_width = 8;
    cfg.head_widths = vec![24, 12, 8];
    cfg.stages = stages;
    let mut rng = Lcg(7);
    write_model(&cfg, None, &mut |s: &Slot| {
        let scale = match s.kind {
            SlotKind::ConvWeight { fan_in, .. } => (2.0 / fan_in as f32).sqrt(),
            SlotKind::ConvBias => 0.05,
            SlotKind::FcWeight { .. } => 0.2,
            SlotKind::HeadWeight { head, .. } | SlotKind::HeadBias { head, .. } => {
                let stage = [1, 1, 2, 2, 3][head];
                if stage > stages || (names::HEADS[head] == "estimate1" && !with_estimator1) {
                    return None;
                }
                match s.kind {
                    SlotKind::HeadWeight { fan_in, .. } => 1.5 / (fan_in as f32).sqrt(),
                    _ => 0.1,
                }
            }
            _ => 0.1,
        };
        Some(((0..s.numel()).map(|_| rng.next() * scale).collect(), DType::F32))
    })
}

fn image() -> Vec<u8> {
    let mut px = vec![0u8; 137 * 137 * 4];
    for y in 30..110 {
        for x in 40..100 {
            let i = (y * 137 + x) * 4;
            px[i..i + 4].copy_from_slice(&[180, (x * 2) as u8, (y * 2) as u8, 255]);
        }
    }
    px
}

#[test]
fn reconstruct_is_deterministic_and_stage_options_work() {
    let bytes = model(true, 3);
    let e = Engine::new(Weights::from_bytes(&bytes).unwrap(), EngineOptions::default()).unwrap();
    let px = image();
    let img = ImageView::rgba(&px, 137, 137);
    let opts = ReconstructOptions { keep_stages: true, tau: Some(TAU), ..Default::default() };
    let a = e.reconstruct(&img, &opts).unwrap();
    let b = e.reconstruct(&img, &opts).unwrap();
    assert_eq!(a.mesh, b.mesh, "same input and seed must give the same mesh");
    assert_eq!(a.stages.len(), 5);
    assert_eq!(a.face_stage.len(), 5120);
    a.mesh.validate().unwrap();
    let other = e.reconstruct(&img, &ReconstructOptions { seed: 42, ..opts.clone() }).unwrap();
    assert_eq!(other.template_positions.len(), 2562);
    let base = e.reconstruct(&img, &ReconstructOptions { prune: false, ..opts.clone() }).unwrap();
    assert_eq!(base.mesh.faces.len(), 5120, "the deform-only baseline keeps every face");
    let s1 = e.reconstruct(&img, &ReconstructOptions { stages: Some(1), ..opts.clone() }).unwrap();
    assert_eq!(s1.stats.stages, 1);
    assert!(a.timings.total_ms >= a.timings.encoder_ms);
}

#[test]
fn engine_is_send_sync_and_parallel_equals_serial() {
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<Engine<'static>>();
    let bytes = model(true, 3);
    let e = Engine::new(Weights::from_bytes(&bytes).unwrap(), EngineOptions { threads: 1, ..Default::default() }).unwrap();
    let px = image();
    let serial: Vec<_> = (0..4u64)
        .map(|s| e.reconstruct(&ImageView::rgba(&px, 137, 137), &ReconstructOptions { seed: s, tau: Some(TAU), ..Default::default() }).unwrap().mesh)
        .collect();
    let parallel: Vec<_> = std::thread::scope(|sc| {
        let hs: Vec<_> = (0..4u64)
            .map(|s| {
                let (e, px) = (&e, &px);
                sc.spawn(move || e.reconstruct(&ImageView::rgba(px, 137, 137), &ReconstructOptions { seed: s, tau: Some(TAU), ..Default::default() }).unwrap().mesh)
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert_eq!(serial, parallel);
}

#[test]
fn bad_inputs_are_typed_errors() {
    let bytes = model(true, 2);
    let e = Engine::new(Weights::from_bytes(&bytes).unwrap(), EngineOptions::default()).unwrap();
    let px = image();
    let o = ReconstructOptions::default();
    assert_eq!(e.reconstruct(&ImageView::rgba(&px, 0, 137), &o).unwrap_err().kind(), ErrorKind::InvalidImage);
    assert_eq!(e.reconstruct(&ImageView::rgba(&px[..100], 137, 137), &o).unwrap_err().kind(), ErrorKind::InvalidImage);
    let e3 = e.reconstruct(&ImageView::rgba(&px, 137, 137), &ReconstructOptions { stages: Some(3), ..o.clone() }).unwrap_err();
    assert_eq!(e3.kind(), ErrorKind::InvalidOptions, "{e3}");
    let nan = e.reconstruct(&ImageView::rgba(&px, 137, 137), &ReconstructOptions { tau: Some([f32::NAN, 0.1]), ..o.clone() }).unwrap_err();
    assert_eq!(nan.kind(), ErrorKind::InvalidOptions);
    assert_eq!(e.reconstruct_latent(&[0.0; 3], &o).unwrap_err().kind(), ErrorKind::InvalidOptions);
    assert!(e.encode_points(&[[0.0; 3]]).is_err());
    // A file missing a tensor names it.
    let mut w = WeightsWriter::new();
    w.meta_all(Weights::from_bytes(&bytes).unwrap().metadata());
    let err = Engine::new(Weights::from_vec(w.to_bytes()).unwrap(), EngineOptions::default()).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::MissingTensor);
    assert!(err.message().contains("encoder.conv1.weight"), "{err}");
}

#[test]
fn a_stage1_model_without_estimator_deforms_without_pruning() {
    let bytes = model(false, 1);
    let e = Engine::new(Weights::from_bytes(&bytes).unwrap(), EngineOptions::default()).unwrap();
    let px = image();
    let r = e.reconstruct(&ImageView::rgba(&px, 137, 137), &ReconstructOptions::default()).unwrap();
    assert_eq!(r.mesh.faces.len(), 5120);
}

#[test]
fn every_isa_gives_the_same_mesh_within_tolerance() {
    let bytes = model(true, 3);
    let px = image();
    let opts = ReconstructOptions { tau: Some(TAU), ..Default::default() };
    let mut meshes = Vec::new();
    for isa in tmnet_lite::simd::available() {
        let e = Engine::new(Weights::from_bytes(&bytes).unwrap(), EngineOptions { isa: Some(isa), ..Default::default() }).unwrap();
        meshes.push((isa, e.reconstruct(&ImageView::rgba(&px, 137, 137), &opts).unwrap()));
    }
    let (_, r0) = &meshes[0];
    for (isa, r) in &meshes[1..] {
        let d = r.template_positions.iter().flatten().zip(r0.template_positions.iter().flatten()).fold(0f32, |m, (a, b)| m.max((a - b).abs()));
        assert!(d < 1e-4, "{}: positions differ by {d}", isa.name());
    }
}


/// A random point-cloud (TMNet-AE) model: PointNet 3-64-128-1024 -> fc -> latent, deform1 only.
/// Returns the file and the PointNet's tensors ([conv1, conv2, conv3, fc] as (weight, bias)).
fn ae_model(latent: usize) -> (Vec<u8>, Vec<(Vec<f32>, Vec<f32>)>) {
    let mut cfg = ModelConfig::authors_svr();
    cfg.encoder = tmnet_lite::config::EncoderKind::PointNet;
    cfg.latent = latent;
    cfg.head_widths = vec![24, 12, 8];
    cfg.stages = 1;
    let mut rng = Lcg(11);
    let mut layers: Vec<(Vec<f32>, Vec<f32>)> = Vec::new();
    let bytes = write_model(&cfg, None, &mut |s: &Slot| {
        let v: Vec<f32> = match s.kind {
            SlotKind::PointWeight { fan_in } => (0..s.numel()).map(|_| rng.next() * (2.0 / fan_in as f32).sqrt()).collect(),
            SlotKind::PointBias => (0..s.numel()).map(|_| rng.next() * 0.1).collect(),
            SlotKind::HeadWeight { head: 0, fan_in, .. } => (0..s.numel()).map(|_| rng.next() / (fan_in as f32).sqrt()).collect(),
            SlotKind::HeadBias { head: 0, .. } => vec![0.0; s.numel()],
            _ => return None,
        };
        match s.kind {
            SlotKind::PointWeight { .. } => layers.push((v.clone(), Vec::new())),
            SlotKind::PointBias => layers.last_mut().expect("a bias follows its weight").1 = v.clone(),
            _ => {}
        }
        Some((v, DType::F32))
    });
    (bytes, layers)
}

/// The PointNet encoder, plainly: per point 3 -> 64 -> 128 -> 1024 (ReLU, ReLU, none), max over
/// points, fc with ReLU; in f64.
fn pointnet_reference(layers: &[(Vec<f32>, Vec<f32>)], points: &[[f32; 3]]) -> Vec<f32> {
    let dense = |(w, b): &(Vec<f32>, Vec<f32>), x: &[f64], relu: bool| -> Vec<f64> {
        let i = x.len();
        b.iter().enumerate().map(|(o, &bo)| {
            let v = bo as f64 + (0..i).map(|k| w[o * i + k] as f64 * x[k]).sum::<f64>();
            if relu { v.max(0.0) } else { v }
        }).collect()
    };
    let mut feat = vec![f64::NEG_INFINITY; 1024];
    for p in points {
        let x: Vec<f64> = p.iter().map(|&v| v as f64).collect();
        let h = dense(&layers[2], &dense(&layers[1], &dense(&layers[0], &x, true), true), false);
        for (f, v) in feat.iter_mut().zip(h) {
            *f = f.max(v);
        }
    }
    dense(&layers[3], &feat, true).into_iter().map(|v| v as f32).collect()
}

/// `encode_points` against the plain reference for clouds below, at and across the encoder's
/// 4096-point chunks (a tail of 1 and of 4095), and any thread count gives the same latent bits.
#[test]
fn point_encoder_matches_reference_across_chunks() {
    let (bytes, layers) = ae_model(16);
    let e = Engine::new(Weights::from_bytes(&bytes).unwrap(), EngineOptions { threads: 1, ..EngineOptions::default() }).unwrap();
    let e2 = Engine::new(Weights::from_bytes(&bytes).unwrap(), EngineOptions { threads: 2, ..EngineOptions::default() }).unwrap();
    let mut rng = Lcg(5);
    for n in [1usize, 37, 4097, 8191] {
        // The most extreme point sits at the end, so a chunk that drops its tail changes the max.
        let mut pts: Vec<[f32; 3]> = (0..n).map(|_| [rng.next() * 0.5, rng.next() * 0.5, rng.next() * 0.5]).collect();
        pts[n - 1] = [0.9, -0.95, 0.97];
        let z = e.encode_points(&pts).unwrap();
        let r = pointnet_reference(&layers, &pts);
        for (a, b) in z.iter().zip(&r) {
            assert!((a - b).abs() <= 1e-4 * (1.0 + b.abs()), "n {n}: {a} vs {b}");
        }
        assert_eq!(z, e2.encode_points(&pts).unwrap(), "n {n}: 1 vs 2 threads");
    }
}
