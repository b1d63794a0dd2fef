//! `estimator_input = xyz+stretch` models: the face stretch, the 4-input estimator heads, what the
//! pipeline feeds them, and the errors for files and calls that do not fit.

mod common;

use common::{tiny_config, tiny_model, with_metadata, Tiny};
use tmnet_lite::config::{names, EstimatorInput};
use tmnet_lite::engine::Head;
use tmnet_lite::pipeline::ReconstructOptions;
use tmnet_lite::topology::stretch::{face_stretch, face_stretches, CLAMP};
use tmnet_lite::{Engine, EngineOptions, ErrorKind, Weights};

fn stretch_tiny() -> Tiny {
    Tiny { estimator_input: EstimatorInput::XYZ_STRETCH, ..Tiny::default() }
}

#[test]
fn face_stretch_is_the_log_area_ratio() {
    let t = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    assert_eq!(face_stretch(&t, &t, [0, 1, 2]), 0.0);
    // Doubling both edges quadruples the area, wherever the face moves to.
    let v = [[5.0, 1.0, -2.0], [5.0, 3.0, -2.0], [5.0, 1.0, 0.0]];
    assert!((face_stretch(&v, &t, [0, 1, 2]) - 4f32.ln()).abs() < 1e-6);
    assert!((face_stretch(&t, &v, [0, 1, 2]) + 4f32.ln()).abs() < 1e-6);
    // A collapsed face is clamped, not -inf or NaN.
    let flat = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
    assert_eq!(face_stretch(&flat, &t, [0, 1, 2]), -CLAMP);
    assert_eq!(face_stretch(&t, &flat, [0, 1, 2]), CLAMP);
    assert_eq!(face_stretches(&v, &t, &[[0, 1, 2], [0, 1, 2]]).len(), 2);
}

#[test]
fn config_round_trips_and_unknown_inputs_are_refused() {
    let cfg = tiny_config(&stretch_tiny());
    let back = tmnet_lite::ModelConfig::from_metadata(&cfg.to_metadata()).unwrap();
    assert_eq!(back.estimator_input, EstimatorInput::XYZ_STRETCH);
    // The authors' files do not carry the key: xyz.
    let plain = tiny_config(&Tiny::default());
    assert!(plain.to_metadata().str("estimator_input").is_none());
    let mut m = cfg.to_metadata();
    m.set("estimator_input", tmnet_lite::format::MetaValue::Str("xyz+normal".into()));
    let e = tmnet_lite::ModelConfig::from_metadata(&m).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Config);
    assert!(e.to_string().contains("estimator_input"), "{e}");
}

#[test]
fn the_pipeline_feeds_each_sample_its_faces_stretch() {
    // Estimators with zero xyz columns: every sample of a face gets the same estimate, a
    // function of the face's stretch alone, so each sampled face's error is e(stretch)^2.
    let bytes = tiny_model(&Tiny { zero_estimator_xyz: true, ..stretch_tiny() });
    let engine = Engine::new(Weights::from_bytes(&bytes).unwrap(), EngineOptions::default()).unwrap();
    assert_eq!(engine.head_point_dim(Head::Estimate1), 4);
    assert_eq!(engine.head_point_dim(Head::Deform1), 3);
    let z = [0.3, -0.2, 0.5, 0.1];
    let opts = ReconstructOptions { stages: Some(1), tau: Some([1e9, 1e9]), ..Default::default() };
    let r = engine.reconstruct_latent(&z, &opts).unwrap();
    let (t, faces) = engine.template();
    let st = face_stretches(&r.template_positions, t, faces);
    assert!(st.iter().any(|&s| s.abs() > 0.1), "the deformation should stretch some faces");
    let mut checked = 0;
    let mut distinct = Vec::new();
    for (f, &fe) in r.face_errors[0].iter().enumerate() {
        if fe == 0.0 {
            continue;
        }
        let e = engine.head_rows(Head::Estimate1, &z, &[0.0, 0.0, 0.0, st[f]]).unwrap()[0];
        assert!((fe - e * e).abs() <= 1e-6 * fe.max(1.0), "face {f}: error {fe}, e(stretch {})^2 = {}", st[f], e * e);
        checked += 1;
        distinct.push((fe * 1e6) as i64);
    }
    distinct.sort_unstable();
    distinct.dedup();
    assert!(checked > faces.len() / 2, "only {checked} faces sampled");
    assert!(distinct.len() > 5, "the estimates should vary with the stretch ({} distinct)", distinct.len());
}

#[test]
fn stretch_heads_take_rows_of_four_and_say_so() {
    let bytes = tiny_model(&stretch_tiny());
    let engine = Engine::new(Weights::from_bytes(&bytes).unwrap(), EngineOptions::default()).unwrap();
    let z = [0.1, 0.2, 0.3, 0.4];
    let e = engine.head(Head::Estimate1, &z, &[[0.0, 0.0, 0.0]]).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidOptions);
    assert!(e.to_string().contains("4 values per point"), "{e}");
    let e = engine.head_rows(Head::Estimate2, &z, &[0.0; 6]).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidOptions);
    assert_eq!(engine.head_rows(Head::Estimate2, &z, &[0.0; 8]).unwrap().len(), 2);
    // A 3-input head through head_rows is the same as through head.
    let p = [[0.1, -0.4, 0.7], [0.2, 0.3, -0.9]];
    assert_eq!(engine.head_rows(Head::Deform1, &z, p.as_flattened()).unwrap(), engine.head(Head::Deform1, &z, &p).unwrap());
    // A whole reconstruction prunes by the 4-input estimates: a threshold at the median sampled
    // face error removes about half the faces.
    let all = engine.reconstruct_latent(&z, &ReconstructOptions { tau: Some([1e9, 1e9]), ..Default::default() }).unwrap();
    let mut fe: Vec<f32> = all.face_errors[0].iter().copied().filter(|&e| e > 0.0).collect();
    fe.sort_by(f32::total_cmp);
    let tau = 10.0 * fe[fe.len() / 2];
    let r = engine.reconstruct_latent(&z, &ReconstructOptions { tau: Some([tau, 1e9]), ..Default::default() }).unwrap();
    assert!(r.stats.pruned1 > all.mesh.faces.len() / 4, "pruned {} of {}", r.stats.pruned1, all.mesh.faces.len());
    assert!(!r.mesh.faces.is_empty());
}

#[test]
fn a_file_whose_estimators_do_not_match_the_declared_input_is_refused() {
    // Declared xyz+stretch, but estimate1's first layer has 3 + latent columns.
    let bytes = with_metadata(&tiny_model(&Tiny::default()), &tiny_config(&stretch_tiny()).to_metadata());
    let e = Engine::new(Weights::from_bytes(&bytes).unwrap(), EngineOptions::default()).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::ShapeMismatch, "{e}");
    assert!(e.to_string().contains(&names::head_weight("estimate1", 1)), "{e}");
}
