//! Arbitrary meshes, masks and head outputs through the topology steps (stable-Rust property tests,
//! run in CI): sampling, per-face errors, pruning, cleanup, boundary extraction, refinement and
//! compaction never panic and never produce an out-of-range index, whatever the indices, the f32
//! bits (NaN, infinities) or the lengths. A corrupted model (NaN/inf head weights) reconstructs to a
//! valid mesh or a typed error, without hanging.

mod common;

use common::{engine_opts, tiny_model, Tiny};
use proptest::prelude::*;
use tmnet_lite::topology::{boundary, boundary_edges, boundary_pairs, boundary_refine_inputs, cleanup, face_errors, prune, refine, sample_surface, SplitMix64};
use tmnet_lite::{DType, Engine, ErrorKind, Mesh, ReconstructOptions, Weights};

/// Any f32, ordinary values most of the time.
fn any_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        6 => -2.0f32..2.0,
        1 => prop_oneof![Just(f32::NAN), Just(f32::INFINITY), Just(f32::NEG_INFINITY), Just(f32::MAX), Just(f32::MIN_POSITIVE), Just(-0.0f32)],
        1 => any::<u32>().prop_map(f32::from_bits),
    ]
}

/// A mesh with up to 40 vertices and 80 faces whose indices are mostly in range.
fn mesh() -> impl Strategy<Value = (Vec<[f32; 3]>, Vec<[u32; 3]>, Vec<bool>)> {
    (0..40usize).prop_flat_map(|nv| {
        let idx = prop_oneof![8 => 0..(nv as u32 + 2), 1 => any::<u32>()];
        let faces = prop::collection::vec([idx.clone(), idx.clone(), idx], 0..80);
        (prop::collection::vec([any_f32(), any_f32(), any_f32()], nv), faces).prop_flat_map(|(p, f)| {
            let n = f.len();
            (Just(p), Just(f), prop::collection::vec(prop::bool::weighted(0.85), n))
        })
    })
}

fn live_vertices(faces: &[[u32; 3]], alive: &[bool]) -> Vec<u32> {
    let mut v: Vec<u32> = faces.iter().zip(alive).filter(|(_, &a)| a).flat_map(|(f, _)| *f).collect();
    v.sort_unstable();
    v.dedup();
    v
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn sampling_only_picks_live_faces((pos, faces, alive) in mesh(), n in 0..400usize, per in 0..3usize, seed in any::<u64>()) {
        match sample_surface(&pos, &faces, &alive, n, per, &mut SplitMix64::new(seed)) {
            Ok(s) => {
                prop_assert_eq!(s.points.len(), s.face.len());
                prop_assert_eq!(s.len(), n + per * alive.iter().filter(|&&a| a).count());
                for &f in &s.face {
                    prop_assert!((f as usize) < faces.len() && alive[f as usize]);
                }
            }
            Err(e) => prop_assert!(matches!(e.kind(), ErrorKind::DegenerateMesh | ErrorKind::InvalidOptions), "{e}"),
        }
    }

    #[test]
    fn errors_prune_and_cleanup_stay_in_range(
        (_pos, faces, mut alive) in mesh(),
        sample_face in prop::collection::vec(any::<u32>(), 0..200),
        errs in prop::collection::vec(any_f32(), 0..200),
        tau in any_f32(),
    ) {
        let sample_face: Vec<u32> = sample_face.iter().map(|&f| if f % 8 == 0 { f } else { f % (faces.len() as u32 + 1) }).collect();
        let fe = face_errors(faces.len(), &sample_face, &errs);
        prop_assert_eq!(fe.len(), faces.len());
        prop_assert!(fe.iter().all(|v| !v.is_nan() && *v >= 0.0));
        let before = alive.clone();
        let removed = prune(&mut alive, &fe, tau);
        prop_assert_eq!(removed, before.iter().zip(&alive).filter(|(&b, &a)| b && !a).count());
        let mid = alive.clone();
        let report = cleanup(&faces, &mut alive);
        prop_assert_eq!(report.removed(), mid.iter().zip(&alive).filter(|(&b, &a)| b && !a).count());
        prop_assert!(alive.iter().zip(&before).all(|(&a, &b)| !a || b), "a removed face came back");
    }

    #[test]
    fn boundary_and_refinement_stay_on_the_mesh((mut pos, faces, alive) in mesh(), ab in prop::collection::vec([any_f32(), any_f32()], 0..300)) {
        let edges = boundary_edges(&faces, &alive);
        prop_assert!(edges.windows(2).all(|w| w[0] < w[1]) && edges.iter().all(|e| e[0] <= e[1]));
        let live = live_vertices(&faces, &alive);
        let pairs = boundary_pairs(&faces, &alive);
        for p in &pairs {
            prop_assert!(p.iter().all(|v| live.binary_search(v).is_ok()), "pair {:?} off the live faces", p);
        }
        let _ = boundary::boundary_loops(&faces, &alive);
        prop_assert_eq!(boundary::boundary_degrees(&faces, &alive, pos.len()).len(), pos.len());
        prop_assert_eq!(boundary_refine_inputs(&pos, &pairs).len(), pairs.len());
        let nv = pos.len();
        let applied = refine::apply(&mut pos, &pairs, &ab);
        prop_assert!(applied <= pairs.len().min(ab.len()));
        prop_assert_eq!(pos.len(), nv);
    }

    #[test]
    fn compaction_never_emits_an_out_of_range_index((pos, faces, alive) in mesh()) {
        let bad_live = faces.iter().zip(&alive).any(|(f, &a)| a && f.iter().any(|&v| v as usize >= pos.len()));
        match Mesh::compact_with_maps(&pos, &faces, &alive) {
            Ok(c) => {
                prop_assert!(!bad_live);
                let n = c.mesh.positions.len();
                prop_assert!(c.mesh.faces.iter().flatten().all(|&i| (i as usize) < n));
                prop_assert_eq!(c.mesh.faces.len(), alive.iter().filter(|&&a| a).count());
                prop_assert!(c.vertex_ids.iter().all(|&v| (v as usize) < pos.len()));
                let _ = tmnet_lite::mesh::obj::write(&c.mesh);
                let _ = tmnet_lite::mesh::ply::write_binary(&c.mesh);
            }
            Err(e) => {
                prop_assert!(bad_live, "{e}");
                prop_assert_eq!(e.kind(), ErrorKind::DegenerateMesh);
            }
        }
    }

    /// The chain of `pipeline::run` on the icosphere template with corrupted deformation, estimator
    /// and refinement outputs.
    #[test]
    fn the_stage_chain_with_corrupted_head_outputs(
        level in 1..3u32,
        perturb in prop::collection::vec((any::<u16>(), 0..3usize, any_f32()), 0..16),
        errs in prop::collection::vec(any_f32(), 0..64),
        ab in prop::collection::vec([any_f32(), any_f32()], 0..64),
        n in 1..500usize,
        seed in any::<u64>(),
        tau in 0.0f32..1.0,
    ) {
        let m = tmnet_lite::mesh::template::icosphere(level).unwrap();
        let (mut pos, faces) = (m.positions, m.faces);
        for (v, k, x) in perturb {
            let nv = pos.len();
            pos[v as usize % nv][k] = x;
        }
        let mut alive = vec![true; faces.len()];
        let mut rng = SplitMix64::new(seed);
        for _stage in 0..2 {
            let Ok(s) = sample_surface(&pos, &faces, &alive, n, 0, &mut rng) else { break };
            // The estimator's outputs, cycled over the samples (so any pattern of NaN/inf recurs).
            let e: Vec<f32> = if errs.is_empty() { vec![0.0; s.len()] } else { (0..s.len()).map(|i| errs[i % errs.len()]).collect() };
            let fe = face_errors(faces.len(), &s.face, &e);
            prune(&mut alive, &fe, tau);
            cleanup(&faces, &mut alive);
        }
        let pairs = boundary_pairs(&faces, &alive);
        let abv: Vec<[f32; 2]> = if ab.is_empty() { Vec::new() } else { (0..pairs.len()).map(|i| ab[i % ab.len()]).collect() };
        refine::apply(&mut pos, &pairs, &abv);
        let mesh = Mesh::compact(&pos, &faces, &alive).unwrap();
        let n = mesh.positions.len();
        prop_assert!(mesh.faces.iter().flatten().all(|&i| (i as usize) < n));
    }
}

fn corrupted_model(head_scale: f32, dtype: DType) -> Vec<u8> {
    tiny_model(&Tiny { head_scale, head_dtype: dtype, ..Tiny::default() })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, failure_persistence: None, ..ProptestConfig::default() })]

    /// Whole reconstructions from models whose head weights are huge, infinite or NaN.
    #[test]
    fn a_corrupted_model_gives_a_valid_mesh_or_a_typed_error(
        scale in prop_oneof![Just(f32::NAN), Just(f32::INFINITY), Just(1e30f32), Just(1e6f32), -50.0f32..50.0],
        dtype in prop_oneof![Just(DType::F32), Just(DType::F16), Just(DType::BF16)],
        latent in prop::collection::vec(any_f32(), 4),
        seed in any::<u64>(),
        stages in 1..4usize,
        n in 1..400usize,
    ) {
        let bytes = corrupted_model(scale, dtype);
        let e = Engine::new(Weights::from_bytes(&bytes).unwrap(), engine_opts()).unwrap();
        let opts = ReconstructOptions { stages: Some(stages), num_samples: Some(n), seed, keep_stages: true, ..Default::default() };
        match e.reconstruct_latent(&latent, &opts) {
            Ok(r) => {
                let nv = r.mesh.positions.len();
                prop_assert!(r.mesh.faces.iter().flatten().all(|&i| (i as usize) < nv));
                for s in &r.stages {
                    let nv = s.mesh.positions.len();
                    prop_assert!(s.mesh.faces.iter().flatten().all(|&i| (i as usize) < nv));
                }
                prop_assert!(r.face_stage.iter().all(|&s| s <= 2));
            }
            Err(err) => prop_assert!(matches!(err.kind(), ErrorKind::DegenerateMesh | ErrorKind::InvalidOptions), "{err}"),
        }
    }
}
