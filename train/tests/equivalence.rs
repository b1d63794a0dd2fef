//! The trainer's network (eval mode) and the core engine compute the same function: export the
//! trainer's weights (f32, BN folded) and compare the latent and every head's outputs.

use burn::module::Module;
use burn::tensor::{Device, Tensor};
use tmnet_lite::engine::{Engine, EngineOptions, Head};
use tmnet_lite_train::loss::{t2, t_pts, to_vec};
use tmnet_lite_train::model::{Arch, HeadId, TmNet};

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

/// A fresh network (`seed`) after a few train-mode forwards on varied inputs, so every batch norm
/// has non-trivial running statistics (the export folds them); in eval mode.
fn warmed_model(arch: &Arch, seed: u64) -> TmNet {
    let dev = Device::flex().autodiff();
    let model = TmNet::new(arch, seed, &dev);
    let s = arch.input_size;
    let m = 89 + seed as usize;
    for k in 0..3 {
        let imgs: Vec<f32> = (0..4 * 3 * s * s).map(|i| ((i * 31 + k * 17) % m) as f32 / m as f32).collect();
        let x: Tensor<4> = t2(imgs, 4, 3 * s * s, &dev).reshape([4, 3, s, s]);
        let z = model.encoder.forward(x);
        for h in &model.heads {
            let pd = h.point_dim();
            let rows: Vec<f32> = (0..4 * 50).flat_map(|j| {
                let i = j % 50;
                let r = [((i + k) as f32 * 0.37).sin(), (i as f32 * 0.11).cos(), (i as f32 * 0.05) - 1.0, (j as f32 * 0.13).sin() * 2.0];
                (0..pd).map(move |c| if c < 4 { r[c] } else { ((c * 7 + j) as f32 * 0.29).sin() })
            }).collect();
            let p: Tensor<3> = t2(rows, 4 * 50, pd, &dev).reshape([4, 50, pd]);
            let _ = h.forward(p, h.latent_term(z.clone()));
        }
    }
    model.valid()
}

#[test]
fn trainer_forward_matches_core_engine() {
    let arch = Arch { input_size: 64, latent: 48, head_widths: vec![40, 24, 16], enc_widths: [64, 128, 256, 512], est_stretch: false, est_fourier: 0 };
    let model = warmed_model(&arch, 7);
    let s = arch.input_size;
    let plain = Device::flex();
    let bytes = tmnet_lite_train::export::export(&model, &arch, 3, [0.1, 0.05], tmnet_lite::DType::F32, &Default::default(), tmnet_lite_train::InputKind::Image).unwrap().0;
    let weights = tmnet_lite::Weights::from_bytes(&bytes).unwrap();
    let engine = Engine::new(weights, EngineOptions::default()).unwrap();

    let img: Vec<f32> = (0..3 * s * s).map(|i| ((i * 7919) % 251) as f32 / 251.0).collect();
    let x: Tensor<4> = t2(img.clone(), 1, 3 * s * s, &plain).reshape([1, 3, s, s]);
    let z = model.encoder.forward(x);
    let z_train = to_vec(z.clone());
    let z_core = engine.encode_tensor(&img).unwrap();
    let dz = max_abs_diff(&z_train, &z_core);
    let scale = z_train.iter().fold(0f32, |m, v| m.max(v.abs()));
    assert!(dz <= 1e-4 * scale.max(1.0), "latent differs by {dz} (max |z| {scale})");

    let pts: Vec<[f32; 3]> = (0..200).map(|i| [((i as f32) * 0.173).sin(), ((i as f32) * 0.291).cos(), ((i % 13) as f32) / 6.5 - 1.0]).collect();
    for (hid, core) in [
        (HeadId::Deform1, Head::Deform1),
        (HeadId::Estimate1, Head::Estimate1),
        (HeadId::Deform2, Head::Deform2),
        (HeadId::Estimate2, Head::Estimate2),
        (HeadId::Refine, Head::Refine),
    ] {
        let h = model.head(hid);
        let p: Tensor<3> = t_pts(&pts, &plain).reshape([1, pts.len(), 3]);
        let raw = h.forward(p, h.latent_term(z.clone()));
        let out = match hid {
            HeadId::Estimate1 | HeadId::Estimate2 => tmnet_lite_train::loss::Sigmoid::pipe_sigmoid(raw),
            _ => raw.tanh(),
        };
        let a = to_vec(out);
        let b = engine.head(core, &z_core, &pts).unwrap();
        let d = max_abs_diff(&a, &b);
        assert!(d <= 1e-4, "{hid:?}: trainer and core differ by {d}");
    }
}

#[test]
fn trainer_pointnet_matches_core_engine() {
    // TMNet-AE: the PointNet (3-64-128-1024, max, fc + BN + ReLU) exported as `pointnet.*`.
    let arch = Arch { input_size: 64, latent: 48, head_widths: vec![40, 24, 16], enc_widths: [64, 128, 256, 512], est_stretch: false, est_fourier: 0 };
    let dev = Device::flex().autodiff();
    let mut model = TmNet::with_pointnet(&arch, 11, true, &dev);
    let cloud = |k: usize, n: usize| -> Vec<[f32; 3]> {
        (0..n).map(|i| [((i * 7 + k) as f32 * 0.137).sin() * 0.5, ((i * 3 + k) as f32 * 0.071).cos() * 0.4, ((i % 17) as f32) / 17.0 - 0.5]).collect()
    };
    for k in 0..3 {
        let c: Vec<[f32; 3]> = (0..4).flat_map(|b| cloud(k * 4 + b, 300)).collect();
        let p: Tensor<3> = t_pts(&c, &dev).reshape([4, 300, 3]);
        let _ = model.pointnet.as_ref().unwrap().forward(p);
    }
    model = model.valid();
    let plain = Device::flex();
    let bytes = tmnet_lite_train::export::export(&model, &arch, 1, [0.1, 0.05], tmnet_lite::DType::F32, &Default::default(), tmnet_lite_train::InputKind::Points).unwrap().0;
    let weights = tmnet_lite::Weights::from_bytes(&bytes).unwrap();
    let cfg = tmnet_lite::ModelConfig::from_metadata(weights.metadata()).unwrap();
    assert_eq!(cfg.encoder, tmnet_lite::config::EncoderKind::PointNet);
    let engine = Engine::new(weights, EngineOptions::default()).unwrap();
    let pts = cloud(99, 2500);
    let z_train = to_vec(model.pointnet.as_ref().unwrap().forward(t_pts(&pts, &plain).reshape([1, 2500, 3])));
    let z_core = engine.encode_points(&pts).unwrap();
    let scale = z_train.iter().fold(0f32, |m, v| m.max(v.abs()));
    assert!(z_train.iter().filter(|v| **v > 0.0).count() > 4, "degenerate latent");
    let dz = max_abs_diff(&z_train, &z_core);
    assert!(dz <= 1e-4 * scale.max(1.0), "PointNet latent differs by {dz} (max |z| {scale})");
    let v0: Vec<[f32; 3]> = engine.template().0.to_vec();
    let z = Tensor::<2>::from_data(burn::tensor::TensorData::new(z_train.clone(), [1, arch.latent]), &plain);
    let h = model.head(HeadId::Deform1);
    let a = to_vec(h.forward(t_pts(&v0, &plain).reshape([1, v0.len(), 3]), h.latent_term(z)).tanh());
    let b = engine.head(Head::Deform1, &z_core, &v0).unwrap();
    assert!(max_abs_diff(&a, &b) <= 1e-4, "deform1 differs by {}", max_abs_diff(&a, &b));
}

#[test]
fn a_square_template_run_exports_its_template() {
    // The initial-mesh ablation: a model trained from the unit square carries the template in
    // the file, and the core deforms exactly that grid.
    let arch = Arch { input_size: 64, latent: 48, head_widths: vec![40, 24, 16], enc_widths: [64, 128, 256, 512], est_stretch: false, est_fourier: 0 };
    let dev = Device::flex().autodiff();
    let model = TmNet::with_pointnet(&arch, 5, true, &dev).valid();
    let kind = tmnet_lite_train::export::ExportKind { input: tmnet_lite_train::InputKind::Points, template: tmnet_lite_train::TemplateChoice::Square };
    let bytes = tmnet_lite_train::export::export(&model, &arch, 3, [0.1, 0.05], tmnet_lite::DType::F16, &Default::default(), kind).unwrap().0;
    let weights = tmnet_lite::Weights::from_bytes(&bytes).unwrap();
    let cfg = tmnet_lite::ModelConfig::from_metadata(weights.metadata()).unwrap();
    assert_eq!(cfg.template, tmnet_lite::config::TemplateKind::Embedded);
    let engine = Engine::new(weights, EngineOptions::default()).unwrap();
    let geo = tmnet_lite_train::steps::Geo::new(tmnet_lite_train::TemplateChoice::Square);
    let (v, f) = engine.template();
    assert_eq!((v.len(), f.len()), (2601, 5000));
    assert_eq!(v, &geo.v[..], "template vertices stored exactly (f32)");
    assert_eq!(f, &geo.f[..]);
    // Stage 1 without pruning: the core's mesh is the trainer's deform1 of the grid.
    let bytes = tmnet_lite_train::export::export(&model, &arch, 3, [0.1, 0.05], tmnet_lite::DType::F32, &Default::default(), kind).unwrap().0;
    let engine = Engine::new(tmnet_lite::Weights::from_bytes(&bytes).unwrap(), EngineOptions::default()).unwrap();
    let plain = Device::flex();
    let cloud: Vec<[f32; 3]> = (0..500).map(|i| [((i * 7) as f32 * 0.137).sin() * 0.5, (i as f32 * 0.071).cos() * 0.4, ((i % 17) as f32) / 17.0 - 0.5]).collect();
    let opts = tmnet_lite::pipeline::ReconstructOptions { prune: false, stages: Some(1), ..Default::default() };
    let r = engine.reconstruct_points(&cloud, &opts).unwrap();
    assert_eq!(r.mesh.faces.len(), 5000);
    let z = model.pointnet.as_ref().unwrap().forward(t_pts(&cloud, &plain).reshape([1, 500, 3]));
    let h = model.head(HeadId::Deform1);
    let a = to_vec(h.forward(t_pts(&geo.v, &plain).reshape([1, geo.v.len(), 3]), h.latent_term(z)).tanh());
    let b: Vec<f32> = r.mesh.positions.iter().flatten().copied().collect();
    let d = max_abs_diff(&a, &b);
    assert!(d <= 1e-4, "stage-1 vertices differ by {d}");
}

#[test]
fn an_imported_model_file_computes_the_files_function() {
    // `start --init`: export (BN folded), import (identity BN carrying the folded bias), and the
    // eval-mode network gives the same latent and head outputs; exporting it again gives the
    // same tensors.
    let arch = Arch { input_size: 64, latent: 48, head_widths: vec![40, 24, 16], enc_widths: [64, 128, 256, 512], est_stretch: false, est_fourier: 0 };
    let dev = Device::flex().autodiff();
    let model = warmed_model(&arch, 11);
    let s = arch.input_size;
    let kind = tmnet_lite_train::InputKind::Image;
    let bytes = tmnet_lite_train::export::export(&model, &arch, 3, [0.1, 0.05], tmnet_lite::DType::F32, &Default::default(), kind).unwrap().0;
    let (imported, info) = tmnet_lite_train::import::import(&tmnet_lite::Weights::from_bytes(&bytes).unwrap(), 99, &dev).unwrap();
    assert_eq!(info.arch, arch);
    assert_eq!(info.stages, 3);
    let imported = imported.valid();
    let plain = Device::flex();
    let img: Vec<f32> = (0..3 * s * s).map(|i| ((i * 7919) % 251) as f32 / 251.0).collect();
    let x = || -> Tensor<4> { t2(img.clone(), 1, 3 * s * s, &plain).reshape([1, 3, s, s]) };
    let (za, zb) = (model.encoder.forward(x()), imported.encoder.forward(x()));
    let (va, vb) = (to_vec(za.clone()), to_vec(zb.clone()));
    let scale = va.iter().fold(0f32, |m, v| m.max(v.abs())).max(1.0);
    assert!(max_abs_diff(&va, &vb) <= 1e-5 * scale, "latent differs by {}", max_abs_diff(&va, &vb));
    let pts: Vec<[f32; 3]> = (0..100).map(|i| [((i as f32) * 0.2).sin(), ((i as f32) * 0.3).cos(), ((i % 11) as f32) / 5.5 - 1.0]).collect();
    for hid in [HeadId::Deform1, HeadId::Estimate1, HeadId::Deform2, HeadId::Estimate2, HeadId::Refine] {
        let run = |m: &TmNet, z: &Tensor<2>| {
            let h = m.head(hid);
            to_vec(h.forward(t_pts(&pts, &plain).reshape([1, pts.len(), 3]), h.latent_term(z.clone())))
        };
        let d = max_abs_diff(&run(&model, &za), &run(&imported, &zb));
        assert!(d <= 1e-4, "{hid:?}: imported head differs by {d}");
    }
    let again = tmnet_lite_train::export::export(&imported, &arch, 3, [0.1, 0.05], tmnet_lite::DType::F32, &Default::default(), kind).unwrap().0;
    let (w1, w2) = (tmnet_lite::Weights::from_bytes(&bytes).unwrap(), tmnet_lite::Weights::from_bytes(&again).unwrap());
    assert_eq!(w1.tensors().len(), w2.tensors().len());
    for t in w1.tensors() {
        let (a, b) = (w1.get(&t.name).unwrap().to_f32().unwrap(), w2.get(&t.name).unwrap().to_f32().unwrap());
        let scale = a.iter().fold(0f32, |m, v| m.max(v.abs())).max(1.0);
        assert!(max_abs_diff(&a, &b) <= 1e-6 * scale, "{}: re-export differs by {}", t.name, max_abs_diff(&a, &b));
    }
    // A truncated file is refused with a reason.
    let e = tmnet_lite_train::import::parse(&bytes[..bytes.len() / 2]).unwrap_err();
    assert!(!e.to_string().is_empty());
}

#[test]
fn a_stretch_model_matches_core_engine() {
    // `--est-stretch` / `--est-fourier L`: the estimators take the rows of
    // `topology::features::estimator_rows` (the trainer builds them with `steps::est_input`); the
    // file declares the input and the core's wide heads give the trainer's outputs.
    for (stretch, fourier) in [(true, 0u8), (false, 2), (true, 3)] {
        let arch = Arch { input_size: 64, latent: 48, head_widths: vec![40, 24, 16], enc_widths: [64, 128, 256, 512], est_stretch: stretch, est_fourier: fourier };
        let input = arch.estimator_input();
        let d = input.point_dim();
        let model = warmed_model(&arch, 13);
        let s = arch.input_size;
        let plain = Device::flex();
        let bytes = tmnet_lite_train::export::export(&model, &arch, 3, [0.1, 0.05], tmnet_lite::DType::F32, &Default::default(), tmnet_lite_train::InputKind::Image).unwrap().0;
        let weights = tmnet_lite::Weights::from_bytes(&bytes).unwrap();
        assert_eq!(tmnet_lite::ModelConfig::from_metadata(weights.metadata()).unwrap().estimator_input, input);
        let engine = Engine::new(weights, EngineOptions::default()).unwrap();
        let img: Vec<f32> = (0..3 * s * s).map(|i| ((i * 7919) % 251) as f32 / 251.0).collect();
        let z = model.encoder.forward(t2(img.clone(), 1, 3 * s * s, &plain).reshape([1, 3, s, s]));
        let z_core = engine.encode_tensor(&img).unwrap();
        let pts: Vec<[f32; 3]> = (0..203).map(|i| [((i as f32) * 0.173).sin() * 0.5, ((i as f32) * 0.291).cos() * 0.5, ((i % 13) as f32) / 13.0 - 0.5]).collect();
        let st: Vec<f32> = (0..203).map(|i| ((i as f32) * 0.07).cos() * 3.0).collect();
        let rows = tmnet_lite::topology::features::estimator_rows(input, &pts, &st);
        for (hid, core) in [(HeadId::Estimate1, Head::Estimate1), (HeadId::Estimate2, Head::Estimate2)] {
            let h = model.head(hid);
            assert_eq!((h.point_dim(), engine.head_point_dim(core)), (d, d));
            let p = tmnet_lite_train::steps::est_input(h, std::slice::from_ref(&pts), std::slice::from_ref(&st), &plain);
            assert_eq!(p.dims(), [1, 203, d]);
            let a = to_vec(tmnet_lite_train::loss::Sigmoid::pipe_sigmoid(h.forward(p, h.latent_term(z.clone()))));
            let b = engine.head_rows(core, &z_core, &rows).unwrap();
            let diff = max_abs_diff(&a, &b);
            assert!(diff <= 1e-4, "{} {hid:?}: trainer and core differ by {diff}", input.name());
            // The extra columns matter (their weights are not zero).
            let flat: Vec<f32> = rows.chunks(d).flat_map(|r| r[..3].iter().copied().chain(std::iter::repeat_n(0.0, d - 3))).collect();
            assert!(max_abs_diff(&b, &engine.head_rows(core, &z_core, &flat).unwrap()) > 1e-4, "{}", input.name());
        }
        assert_eq!(engine.head_point_dim(Head::Deform1), 3);
    }
}

#[test]
fn a_file_widened_to_the_stretch_input_keeps_its_function() {
    // `start --init FILE --est-stretch`: the estimators get a zero stretch column, so the
    // imported network, exported again as xyz+stretch, reconstructs the file's mesh (with
    // pruning) in the core.
    let arch = Arch { input_size: 64, latent: 48, head_widths: vec![40, 24, 16], enc_widths: [64, 128, 256, 512], est_stretch: false, est_fourier: 0 };
    let dev = Device::flex().autodiff();
    let model = warmed_model(&arch, 17);
    let kind = tmnet_lite_train::InputKind::Image;
    let bytes = tmnet_lite_train::export::export(&model, &arch, 3, [0.1, 0.05], tmnet_lite::DType::F32, &Default::default(), kind).unwrap().0;
    for wide in [Arch { est_stretch: true, ..arch.clone() }, Arch { est_stretch: true, est_fourier: 2, ..arch.clone() }] {
    let w = tmnet_lite::Weights::from_bytes(&bytes).unwrap();
    let (imported, info) = tmnet_lite_train::import::import_fresh(&w, Some(&wide), &[], 3, &dev).unwrap();
    assert_eq!(info.arch, wide);
    let d = wide.estimator_input().point_dim();
    assert_eq!(imported.head(HeadId::Estimate1).point_dim(), d);
    // A different per-point layout than the file's, other than widening, is refused.
    let other = Arch { head_widths: vec![40, 24, 8], ..wide.clone() };
    assert!(tmnet_lite_train::import::import_fresh(&w, Some(&other), &[], 3, &dev).is_err());
    let again = tmnet_lite_train::export::export(&imported.valid(), &wide, 3, [0.1, 0.05], tmnet_lite::DType::F32, &Default::default(), kind).unwrap().0;
    let (a, b) = (Engine::new(w, EngineOptions::default()).unwrap(), Engine::new(tmnet_lite::Weights::from_bytes(&again).unwrap(), EngineOptions::default()).unwrap());
    assert_eq!(b.head_point_dim(Head::Estimate1), d);
    let s = arch.input_size;
    let img: Vec<f32> = (0..3 * s * s).map(|i| ((i * 7919) % 251) as f32 / 251.0).collect();
    let (za, zb) = (a.encode_tensor(&img).unwrap(), b.encode_tensor(&img).unwrap());
    // Thresholds at the median sampled error of stage 1, so pruning removes faces.
    let probe = a.reconstruct_latent(&za, &tmnet_lite::pipeline::ReconstructOptions { tau: Some([1e9, 1e9]), ..Default::default() }).unwrap();
    let mut fe: Vec<f32> = probe.face_errors[0].iter().copied().filter(|&e| e > 0.0).collect();
    fe.sort_by(f32::total_cmp);
    let tau = 10.0 * fe[fe.len() / 2];
    let opts = tmnet_lite::pipeline::ReconstructOptions { tau: Some([tau, tau]), ..Default::default() };
    let (ra, rb) = (a.reconstruct_latent(&za, &opts).unwrap(), b.reconstruct_latent(&zb, &opts).unwrap());
    assert!(ra.stats.pruned1 > 100, "pruned {}", ra.stats.pruned1);
    assert_eq!(ra.mesh.faces, rb.mesh.faces);
    assert!(max_abs_diff(ra.mesh.positions.as_flattened(), rb.mesh.positions.as_flattened()) <= 1e-4);
    }
    // Inputs can only be added after the file's: stretch, then octaves, then more octaves.
    use tmnet_lite::config::EstimatorInput as E;
    let e = |stretch, fourier| E { stretch, fourier };
    for (from, to, ok) in [(e(false, 0), e(true, 4), true), (e(true, 0), e(true, 2), true), (e(false, 2), e(false, 5), true), (e(false, 2), e(true, 2), false), (e(true, 0), e(false, 1), false), (e(false, 3), e(false, 2), false)] {
        assert_eq!(tmnet_lite_train::import::widens(from, to), ok, "{} -> {}", from.name(), to.name());
    }
}

/// A warmed model exported to a file (`bytes`), imported whole (`full`) and with `head` fresh
/// (`fresh`), and the seeded initialisation that head should keep (`seeded`).
struct Fresh {
    arch: Arch,
    bytes: Vec<u8>,
    full: TmNet,
    fresh: TmNet,
    seeded: TmNet,
}

fn fresh_from_file(seed: u64, head: &str) -> Fresh {
    let arch = Arch { input_size: 64, latent: 48, head_widths: vec![40, 24, 16], enc_widths: [64, 128, 256, 512], est_stretch: false, est_fourier: 0 };
    let dev = Device::flex().autodiff();
    let model = warmed_model(&arch, seed);
    let bytes = tmnet_lite_train::export::export(&model, &arch, 3, [0.1, 0.05], tmnet_lite::DType::F32, &Default::default(), tmnet_lite_train::InputKind::Image).unwrap().0;
    let w = tmnet_lite::Weights::from_bytes(&bytes).unwrap();
    let (full, _) = tmnet_lite_train::import::import(&w, 3, &dev).unwrap();
    let (fresh, _) = tmnet_lite_train::import::import_fresh(&w, None, &[head.to_string()], 3, &dev).unwrap();
    let seeded = TmNet::new(&arch, 3, &dev);
    Fresh { arch, bytes, full, fresh, seeded }
}

#[test]
fn init_fresh_heads_are_not_taken_from_the_file() {
    // `start --init FILE --init-fresh estimate1`: that head keeps its seeded initialisation, the
    // others are the file's.
    let Fresh { full, fresh, seeded, .. } = fresh_from_file(19, "estimate1");
    let weights = |m: &TmNet, h: HeadId| to_vec(m.head(h).w1z.val());
    assert_eq!(weights(&fresh, HeadId::Estimate1), weights(&seeded, HeadId::Estimate1));
    assert_ne!(weights(&fresh, HeadId::Estimate1), weights(&full, HeadId::Estimate1));
    for h in [HeadId::Deform1, HeadId::Deform2, HeadId::Estimate2, HeadId::Refine] {
        assert_eq!(weights(&fresh, h), weights(&full, h), "{h:?}");
    }
}

#[test]
fn a_fresh_refinement_starts_as_the_identity() {
    // `--init-fresh refine`: seeded hidden layers, a zero output layer, so the imported model's
    // final mesh is its stage-2 mesh until training moves it; the other heads are the file's.
    let Fresh { arch, bytes, full, fresh, seeded } = fresh_from_file(23, "refine");
    let r = |m: &TmNet| (to_vec(m.head(HeadId::Refine).w1z.val()), to_vec(m.head(HeadId::Refine).wo.val()), to_vec(m.head(HeadId::Refine).bo.val()));
    let (w1z, wo, bo) = r(&fresh);
    assert_eq!(w1z, r(&seeded).0);
    assert!(wo.iter().chain(&bo).all(|&x| x == 0.0), "fresh refine output layer not zero");
    assert!(r(&full).1.iter().any(|&x| x != 0.0), "the file's refine output layer should not be zero");
    for h in [HeadId::Deform1, HeadId::Estimate1, HeadId::Deform2, HeadId::Estimate2] {
        assert_eq!(to_vec(fresh.head(h).w1z.val()), to_vec(full.head(h).w1z.val()), "{h:?}");
    }
    // Exported, the core moves no boundary vertex: the full mesh is the stage-2 mesh (where the
    // file's refinement moves some).
    let file_engine = tmnet_lite::Engine::new(tmnet_lite::Weights::from_bytes(&bytes).unwrap(), tmnet_lite::EngineOptions::default()).unwrap();
    let fresh_bytes = tmnet_lite_train::export::export(&fresh, &arch, 3, [0.1, 0.05], tmnet_lite::DType::F32, &Default::default(), tmnet_lite_train::InputKind::Image).unwrap().0;
    let engine = tmnet_lite::Engine::new(tmnet_lite::Weights::from_bytes(&fresh_bytes).unwrap(), tmnet_lite::EngineOptions::default()).unwrap();
    let z: Vec<f32> = (0..arch.latent).map(|i| ((i * 37 % 11) as f32 - 5.0) / 5.0).collect();
    // Thresholds that prune about half the faces, so there is an open boundary to refine.
    let probe = file_engine.reconstruct_latent(&z, &tmnet_lite::ReconstructOptions { stages: Some(1), tau: Some([1e9, 1e9]), ..Default::default() }).unwrap();
    let mut fe: Vec<f32> = probe.face_errors[0].iter().copied().filter(|&e| e > 0.0).collect();
    fe.sort_by(f32::total_cmp);
    let t = 10.0 * fe[fe.len() / 2];
    let opts = |stages| tmnet_lite::ReconstructOptions { stages: Some(stages), tau: Some([t, 1e9]), ..Default::default() };
    let two = engine.reconstruct_latent(&z, &opts(2)).unwrap();
    let three = engine.reconstruct_latent(&z, &opts(3)).unwrap();
    assert!(two.mesh.faces.len() < probe.mesh.faces.len(), "nothing pruned");
    assert!(two.mesh.faces == three.mesh.faces && two.mesh.positions == three.mesh.positions, "a fresh refinement moved vertices");
    let moved = file_engine.reconstruct_latent(&z, &opts(3)).unwrap().mesh.positions;
    assert!(moved != file_engine.reconstruct_latent(&z, &opts(2)).unwrap().mesh.positions, "the file's refinement moved nothing: the check above proves nothing");
}
