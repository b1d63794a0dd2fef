//! Golden bundles: integrity, internal consistency, and bit-exact agreement of the Rust transcription
//! of docs/sampling.md with the Python reference pipeline.

use tmnet_lite_tests::checksums::sha256_hex;
use tmnet_lite_tests::golden::{Bundle, BUNDLES};
use tmnet_lite_tests::rng::{fnv1a64, SplitMix64, DEFAULT_SAMPLING_SEED};
use tmnet_lite_tests::sampling::sample_points;

#[test]
fn all_bundles_load_and_verify() {
    for b in BUNDLES {
        let bundle = Bundle::load(b);
        assert!(bundle.entries.len() >= 2, "{b}");
    }
}

#[test]
fn points37_follow_documented_rule() {
    let mut rng = SplitMix64::new(fnv1a64(b"tmnet-lite/golden/points37"));
    let want: Vec<f32> = (0..111)
        .map(|_| (1.25 * (rng.next_f64() * 2.0 - 1.0)) as f32)
        .collect();
    for b in ["heads_full", "heads_small"] {
        let g = Bundle::load(b);
        assert_eq!(g.shape("points"), &[37, 3]);
        assert_eq!(g.f32("points"), want, "{b}");
    }
}

#[test]
fn encoder_fixture_shapes() {
    let e = Bundle::load("encoder_full");
    assert_eq!(e.shape("input"), &[3, 224, 224]);
    assert_eq!(e.shape("z"), &[1024]);
    assert_eq!(e.shape("layer4"), &[512, 7, 7]);
    let s = Bundle::load("encoder_small");
    assert_eq!(s.shape("z"), &[64]);
    assert_eq!(s.shape("layer4"), &[128, 7, 7]);
    let a = Bundle::load("encoder_small_adaptive");
    assert_eq!(a.shape("layer4"), &[128, 4, 4]);
    // the pipeline bundles were computed from the same z
    assert_eq!(Bundle::load("pipeline_full").f32("z"), e.f32("z"));
    assert_eq!(Bundle::load("pipeline_small").f32("z"), s.f32("z"));
}

fn as_i64_bytes(v: &[u32]) -> Vec<u8> {
    v.iter().flat_map(|&x| i64::from(x).to_le_bytes()).collect()
}

fn f32_bytes(v: &[[f32; 3]]) -> Vec<u8> {
    v.iter().flatten().flat_map(|x| x.to_le_bytes()).collect()
}

#[test]
fn pipeline_consistency_and_rust_sampling_matches_python() {
    let t = Bundle::load("template");
    let f0 = t.idx3("F0");
    assert_eq!(f0.len(), 5120);
    for name in ["pipeline_full", "pipeline_small"] {
        let p = Bundle::load(name);
        let kept1: Vec<bool> = p.u8("kept1").iter().map(|&k| k == 1).collect();
        let kept2: Vec<bool> = p.u8("kept2").iter().map(|&k| k == 1).collect();
        let n1 = kept1.iter().filter(|&&k| k).count();
        let n2 = kept2.iter().filter(|&&k| k).count();
        assert_eq!(
            n1 as u64,
            p.meta_at(&["stage1", "kept_after_cleanup"])
                .as_u64()
                .unwrap()
        );
        assert_eq!(
            n2 as u64,
            p.meta_at(&["stage2", "kept_after_cleanup"])
                .as_u64()
                .unwrap()
        );
        assert!(
            kept1.iter().zip(&kept2).all(|(a, b)| *a || !*b),
            "{name}: prune 2 revived a face"
        );
        assert!(
            (0.05..=0.40).contains(&(1.0 - n1 as f64 / 5120.0)),
            "{name}"
        );
        assert!(
            (0.05..=0.40).contains(&(1.0 - n2 as f64 / n1 as f64)),
            "{name}"
        );
        // V3 differs from V2 exactly at the boundary vertices
        let (v2, v3) = (p.f32x3("V2"), p.f32x3("V3"));
        let bverts: Vec<i32> = p.i32("boundary_vertices");
        let moved: Vec<i32> = (0..v2.len() as i32)
            .filter(|&i| v2[i as usize] != v3[i as usize])
            .collect();
        assert_eq!(moved, bverts, "{name}");
        let pairs = p.idx3("pairs");
        assert_eq!(pairs.len(), p.shape("alpha_beta")[0]);
        assert!(pairs.iter().all(|[_, a, b]| a < b));

        // stage 1: all faces live on V1; stage 2: kept1 on V2
        let seed = DEFAULT_SAMPLING_SEED;
        for (stage, vname, live) in [(1u64, "V1", vec![true; 5120]), (2, "V2", kept1.clone())] {
            let v = p.f32x3(vname);
            let (pts, fid) = sample_points(&v, &f0, &live, 10000, seed, stage).unwrap();
            let k = stage.to_string();
            assert_eq!(
                &sha256_hex(&f32_bytes(&pts)),
                p.meta_at(&[&format!("samples{k}_sha256")])
                    .as_str()
                    .unwrap(),
                "{name}: stage {stage} sample points differ from the Python reference"
            );
            assert_eq!(
                &sha256_hex(&as_i64_bytes(&fid)),
                p.meta_at(&[&format!("fid{k}_sha256")]).as_str().unwrap(),
                "{name}: stage {stage} sample face ids differ"
            );
            assert_eq!(
                f32_bytes(&pts[..100]),
                p.bytes(&format!("samples{k}_first100"))
            );
            assert!(fid.iter().all(|&f| live[f as usize]));
        }
    }
}

#[test]
fn prune_cases_match_reference_counts() {
    let p = Bundle::load("prune_cases");
    let a: usize = p.u8("A_kept").iter().map(|&k| k as usize).sum();
    assert_eq!(a, 4074);
    assert_eq!(p.shape("A_boundary_vertices"), &[74]);
    assert_eq!(p.shape("A_pairs"), &[74, 3]);
    let kept_b = p.u8("B_kept");
    assert_eq!(kept_b.iter().map(|&k| k as usize).sum::<usize>(), 4103);
    assert_eq!(p.shape("B_boundary_vertices"), &[460]);
    assert_eq!(p.shape("B_pairs"), &[462, 3]);
}
