//! Estimator inputs beyond `xyz`: the rows of `topology::features` (stretch, Fourier features), the
//! metadata names, what the pipeline feeds the estimators, and files that do not fit.

mod common;

use common::{tiny_config, tiny_model, with_metadata, Tiny};
use tmnet_lite::config::{names, EstimatorInput};
use tmnet_lite::engine::Head;
use tmnet_lite::pipeline::ReconstructOptions;
use tmnet_lite::topology::features::estimator_rows;
use tmnet_lite::topology::{face_errors, sample_surface, stretch::face_stretches, SplitMix64};
use tmnet_lite::{Engine, EngineOptions, ErrorKind, Weights};

const FOURIER2: EstimatorInput = EstimatorInput { stretch: false, fourier: 2 };
const STRETCH_FOURIER3: EstimatorInput = EstimatorInput { stretch: true, fourier: 3 };

#[test]
fn rows_are_xyz_stretch_then_sines_and_cosines_per_octave() {
    let pts = [[0.1f32, -0.37, 0.52], [-0.49, 0.0, 0.25]];
    let st = [1.5f32, -0.25];
    assert_eq!(estimator_rows(EstimatorInput::XYZ, &pts, &st), pts.as_flattened());
    assert_eq!(estimator_rows(EstimatorInput::XYZ_STRETCH, &pts, &st), [0.1, -0.37, 0.52, 1.5, -0.49, 0.0, 0.25, -0.25]);
    let rows = estimator_rows(STRETCH_FOURIER3, &pts, &st);
    let d = STRETCH_FOURIER3.point_dim();
    assert_eq!(d, 3 + 1 + 18);
    assert_eq!(rows.len(), 2 * d);
    for (i, p) in pts.iter().enumerate() {
        let r = &rows[i * d..(i + 1) * d];
        assert_eq!(&r[..3], p);
        assert_eq!(r[3], st[i]);
        for k in 0..3 {
            let w = std::f64::consts::PI * (1u32 << k) as f64;
            for c in 0..3 {
                // An independent reference in f64 (the row is f32 sin/cos of an f32 argument).
                let (s, co) = ((p[c] as f64) * w).sin_cos();
                assert!((r[4 + 6 * k + c] as f64 - s).abs() < 2e-6, "point {i} octave {k} coord {c}: sin");
                assert!((r[4 + 6 * k + 3 + c] as f64 - co).abs() < 2e-6, "point {i} octave {k} coord {c}: cos");
            }
        }
    }
    // Without the stretch, the Fourier block follows xyz directly.
    let r = estimator_rows(FOURIER2, &pts[..1], &[]);
    assert_eq!(r.len(), 15);
    assert!((r[3] as f64 - (0.1f64 * std::f64::consts::PI).sin()).abs() < 2e-6);
}

#[test]
fn names_round_trip_and_malformed_ones_are_refused() {
    for (e, n) in [
        (EstimatorInput::XYZ, "xyz"),
        (EstimatorInput::XYZ_STRETCH, "xyz+stretch"),
        (FOURIER2, "xyz+fourier2"),
        (STRETCH_FOURIER3, "xyz+stretch+fourier3"),
        (EstimatorInput { stretch: false, fourier: 12 }, "xyz+fourier12"),
    ] {
        assert_eq!(e.name(), n);
        assert_eq!(EstimatorInput::parse(n), Some(e), "{n}");
    }
    for bad in ["", "xy", "xyz+", "xyz+normal", "xyz+fourier", "xyz+fourier0", "xyz+fourier13", "xyz+fourier06", "xyz+fourier+2", "xyz+fourier2+stretch", "xyz+stretch+stretch", "stretch+xyz"] {
        assert_eq!(EstimatorInput::parse(bad), None, "{bad:?}");
    }
    for d in 3..=80 {
        match EstimatorInput::from_point_dim(d) {
            Some(e) => assert_eq!(e.point_dim(), d),
            None => assert!(d > 3 + 1 + 6 * 12 || !matches!((d - 3) % 6, 0 | 1), "{d}"),
        }
    }
    assert_eq!(EstimatorInput::from_point_dim(4), Some(EstimatorInput::XYZ_STRETCH));
    assert_eq!(EstimatorInput::from_point_dim(22), Some(STRETCH_FOURIER3));
    assert_eq!(EstimatorInput::from_point_dim(2), None);
    let cfg = tiny_config(&Tiny { estimator_input: STRETCH_FOURIER3, ..Tiny::default() });
    let m = cfg.to_metadata();
    assert_eq!(m.str("estimator_input"), Some("xyz+stretch+fourier3"));
    assert_eq!(tmnet_lite::ModelConfig::from_metadata(&m).unwrap().estimator_input, STRETCH_FOURIER3);
    let mut m = cfg.to_metadata();
    m.set("estimator_input", tmnet_lite::format::MetaValue::Str("xyz+fourier99".into()));
    let e = tmnet_lite::ModelConfig::from_metadata(&m).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Config);
    assert!(e.to_string().contains("xyz+fourier99"), "{e}");
    let mut c = cfg.clone();
    c.estimator_input.fourier = 13;
    assert_eq!(c.validate().unwrap_err().kind(), ErrorKind::Config);
}

#[test]
fn the_pipeline_feeds_the_estimators_the_rows_of_features() {
    // Recompute stage 1's per-face errors from the public pieces (the same sample stream, the rows
    // of estimator_rows, Engine::head_rows) and compare them with the pipeline's, bit for bit.
    for input in [FOURIER2, STRETCH_FOURIER3] {
        let bytes = tiny_model(&Tiny { estimator_input: input, ..Tiny::default() });
        let engine = Engine::new(Weights::from_bytes(&bytes).unwrap(), EngineOptions { threads: 1, ..Default::default() }).unwrap();
        assert_eq!(engine.head_point_dim(Head::Estimate1), input.point_dim());
        assert_eq!(engine.head_point_dim(Head::Estimate2), input.point_dim());
        assert_eq!(engine.head_point_dim(Head::Deform1), 3);
        let z = [0.3, -0.2, 0.5, 0.1];
        let opts = ReconstructOptions { stages: Some(1), tau: Some([1e9, 1e9]), ..Default::default() };
        let r = engine.reconstruct_latent(&z, &opts).unwrap();
        let (t, faces) = engine.template();
        let alive = vec![true; faces.len()];
        let mut rng = SplitMix64::for_stage(opts.seed, 1);
        let s = sample_surface(&r.template_positions, faces, &alive, engine.config().num_samples, 0, &mut rng).unwrap();
        let per_face = face_stretches(&r.template_positions, t, faces);
        let st: Vec<f32> = s.face.iter().map(|&f| per_face[f as usize]).collect();
        let e = engine.head_rows(Head::Estimate1, &z, &estimator_rows(input, &s.points, &st)).unwrap();
        let fe = face_errors(faces.len(), &s.face, &e);
        assert_eq!(fe, r.face_errors[0], "{}", input.name());
        // The Fourier columns matter: xyz rows alone (zero-padded) give other estimates.
        let mut plain = estimator_rows(EstimatorInput::XYZ_STRETCH, &s.points, &st);
        if !input.stretch {
            plain = estimator_rows(EstimatorInput::XYZ, &s.points, &st);
        }
        let d0 = if input.stretch { 4 } else { 3 };
        let padded: Vec<f32> = plain.chunks(d0).flat_map(|c| c.iter().copied().chain(std::iter::repeat_n(0.0, input.point_dim() - d0))).collect();
        assert_ne!(engine.head_rows(Head::Estimate1, &z, &padded).unwrap(), e);
        // head() on a wide estimator is a typed error naming the input.
        let err = engine.head(Head::Estimate1, &z, &[[0.0, 0.0, 0.0]]).unwrap_err();
        assert_eq!(err.kind(), ErrorKind::InvalidOptions);
        assert!(err.to_string().contains(&input.name()), "{err}");
    }
}

#[test]
fn a_file_declaring_fourier_features_with_narrow_estimators_is_refused() {
    let bytes = with_metadata(&tiny_model(&Tiny::default()), &tiny_config(&Tiny { estimator_input: FOURIER2, ..Tiny::default() }).to_metadata());
    let e = Engine::new(Weights::from_bytes(&bytes).unwrap(), EngineOptions::default()).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::ShapeMismatch, "{e}");
    assert!(e.to_string().contains(&names::head_weight("estimate1", 1)), "{e}");
}

#[test]
fn pruning_on_given_errors_matches_the_estimators_and_checks_its_inputs() {
    use tmnet_lite::pipeline::{estimate_and_prune, prune_on_errors, Sampling};
    let bytes = tiny_model(&Tiny { estimator_input: FOURIER2, ..Tiny::default() });
    let engine = Engine::new(Weights::from_bytes(&bytes).unwrap(), EngineOptions { threads: 1, ..Default::default() }).unwrap();
    let z = [0.3, -0.2, 0.5, 0.1];
    let v1 = engine.reconstruct_latent(&z, &ReconstructOptions { stages: Some(1), prune: false, ..Default::default() }).unwrap().template_positions;
    let faces = engine.template().1;
    let sampling = Sampling { num_samples: engine.config().num_samples, min_samples_per_face: 0, seed: 11 };
    let mut scratch = tmnet_lite::kernels::Scratch::default();
    // A tau that keeps some faces and removes others.
    let mut probe = vec![true; faces.len()];
    let fe = estimate_and_prune(&engine, &z, &v1, &mut probe, 1, 1e9, &sampling, &mut scratch).unwrap().face_errors;
    let mut sorted: Vec<f32> = fe.iter().copied().filter(|&e| e > 0.0).collect();
    sorted.sort_by(f32::total_cmp);
    let tau = 10.0 * sorted[sorted.len() / 2];

    // The estimator's own errors, handed in, prune exactly as estimate_and_prune does.
    let mut a = vec![true; faces.len()];
    let oa = estimate_and_prune(&engine, &z, &v1, &mut a, 1, tau, &sampling, &mut scratch).unwrap();
    assert!(oa.pruned > 0 && a.iter().any(|&x| x), "tau {tau} should prune some faces, not all");
    let mut b = vec![true; faces.len()];
    let ob = prune_on_errors(&engine, &v1, &mut b, 1, tau, &sampling, |s| {
        engine.head_rows(Head::Estimate1, &z, &estimator_rows(FOURIER2, &s.points, &[]))
    })
    .unwrap();
    assert_eq!((a.clone(), oa.face_errors.clone(), oa.pruned), (b, ob.face_errors, ob.pruned));

    // Zero errors prune nothing; huge ones on every face (each sampled at least once) are a typed
    // DegenerateMesh, not an empty mesh.
    let mut c = vec![true; faces.len()];
    assert_eq!(prune_on_errors(&engine, &v1, &mut c, 2, tau, &sampling, |s| Ok(vec![0.0; s.len()])).unwrap().pruned, 0);
    let mut d = vec![true; faces.len()];
    let every_face = Sampling { min_samples_per_face: 1, ..sampling };
    let e = prune_on_errors(&engine, &v1, &mut d, 1, tau, &every_face, |s| Ok(vec![1e3; s.len()])).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::DegenerateMesh, "{e}");
    // One error per sample, stages 1 and 2 only, the template's sizes; the callback's error passes through.
    let mut f = vec![true; faces.len()];
    let e = prune_on_errors(&engine, &v1, &mut f, 1, tau, &sampling, |s| Ok(vec![0.0; s.len() - 1])).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidOptions, "{e}");
    assert!(e.to_string().contains("one per sample"), "{e}");
    let e = prune_on_errors(&engine, &v1, &mut f, 3, tau, &sampling, |s| Ok(vec![0.0; s.len()])).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidOptions, "{e}");
    let e = estimate_and_prune(&engine, &z, &v1, &mut f, 3, tau, &sampling, &mut scratch).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidOptions, "{e}");
    let e = prune_on_errors(&engine, &v1[1..], &mut f, 1, tau, &sampling, |s| Ok(vec![0.0; s.len()])).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidOptions, "{e}");
    let e = prune_on_errors(&engine, &v1, &mut f, 1, tau, &sampling, |_| engine.head(Head::Estimate1, &z, &[[0.0; 3]])).unwrap_err();
    assert!(e.to_string().contains(&FOURIER2.name()), "{e}");
}
