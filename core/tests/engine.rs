//! The engine end to end on a small random model: determinism, stage options, Send + Sync and
//! parallel use, typed errors for bad input, models without an estimator.

use tmnet_lite::config::names;
use tmnet_lite::{DType, Engine, EngineOptions, ErrorKind, ImageView, ModelConfig, ReconstructOptions, Weights, WeightsWriter};

/// Thresholds at which the random test model prunes most of its stage-1 faces and only the
/// cleanup acts at stage 2 (about 100-150 faces stay); at (0.5, 0.3) or (0.5, 1.0) its flat stage-2
/// estimates remove every face, which is a `DegenerateMesh` error.
const TAU: [f32; 2] = [0.5, 3.0];

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
}

fn model(with_estimator1: bool, stages: usize) -> Vec<u8> {
    let mut cfg = ModelConfig::authors_svr();
    cfg.input_size = 64;
    cfg.latent = 16;
    cfg.encoder_width = 8;
    cfg.head_widths = vec![24, 12, 8];
    cfg.stages = stages;
    let mut w = WeightsWriter::new();
    w.meta_all(&cfg.to_metadata());
    let mut rng = Lcg(7);
    let mut t = |w: &mut WeightsWriter, name: &str, shape: &[usize], scale: f32| {
        let n: usize = shape.iter().product();
        let v: Vec<f32> = (0..n).map(|_| rng.next() * scale).collect();
        w.f32(name, shape, &v, DType::F32).unwrap();
    };
    let c = cfg.encoder_width;
    type Put<'a> = dyn FnMut(&mut WeightsWriter, &str, &[usize], f32) + 'a;
    let conv = |w: &mut WeightsWriter, t: &mut Put<'_>, name: &str, o: usize, i: usize, k: usize| {
        t(w, &format!("{name}.weight"), &[o, i, k, k], (2.0 / (i * k * k) as f32).sqrt());
        t(w, &format!("{name}.bias"), &[o], 0.05);
    };
    conv(&mut w, &mut t, "encoder.conv1", c, 3, 7);
    let mut cin = c;
    for (l, width) in [c, 2 * c, 4 * c, 8 * c].into_iter().enumerate() {
        for b in 0..2 {
            let i = if b == 0 { cin } else { width };
            conv(&mut w, &mut t, &format!("encoder.layer{}.{b}.conv1", l + 1), width, i, 3);
            conv(&mut w, &mut t, &format!("encoder.layer{}.{b}.conv2", l + 1), width, width, 3);
            if b == 0 && l > 0 {
                conv(&mut w, &mut t, &format!("encoder.layer{}.0.downsample", l + 1), width, i, 1);
            }
        }
        cin = width;
    }
    t(&mut w, "encoder.fc.weight", &[cfg.latent, 8 * c], 0.2);
    t(&mut w, "encoder.fc.bias", &[cfg.latent], 0.1);
    for (h, head) in names::HEADS.iter().enumerate() {
        let stage = [1, 1, 2, 2, 3][h];
        if stage > stages || (*head == "estimate1" && !with_estimator1) {
            continue;
        }
        let mut dims = vec![3 + cfg.latent];
        dims.extend(&cfg.head_widths);
        dims.push(names::HEAD_OUT[h]);
        for l in 0..dims.len() - 1 {
            t(&mut w, &names::head_weight(head, l + 1), &[dims[l + 1], dims[l]], 1.5 / (dims[l] as f32).sqrt());
            t(&mut w, &names::head_bias(head, l + 1), &[dims[l + 1]], 0.1);
        }
    }
    w.to_bytes()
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
    let mut w = WeightsWriter::new();
    w.meta_all(&cfg.to_metadata());
    let mut rng = Lcg(11);
    let mut layers = Vec::new();
    for (name, o, i) in [("pointnet.conv1", 64, 3), ("pointnet.conv2", 128, 64), ("pointnet.conv3", 1024, 128), ("pointnet.fc", latent, 1024)] {
        let wt: Vec<f32> = (0..o * i).map(|_| rng.next() * (2.0 / i as f32).sqrt()).collect();
        let b: Vec<f32> = (0..o).map(|_| rng.next() * 0.1).collect();
        w.f32(&format!("{name}.weight"), &[o, i], &wt, DType::F32).unwrap();
        w.f32(&format!("{name}.bias"), &[o], &b, DType::F32).unwrap();
        layers.push((wt, b));
    }
    let dims = [3 + latent, 24, 12, 8, 3];
    for l in 0..4 {
        let wt: Vec<f32> = (0..dims[l + 1] * dims[l]).map(|_| rng.next() / (dims[l] as f32).sqrt()).collect();
        w.f32(&names::head_weight("deform1", l + 1), &[dims[l + 1], dims[l]], &wt, DType::F32).unwrap();
        w.f32(&names::head_bias("deform1", l + 1), &[dims[l + 1]], &vec![0.0; dims[l + 1]], DType::F32).unwrap();
    }
    (w.to_bytes(), layers)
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
