//! The core engine against PyTorch: the authors' SVR_TMNet with deterministic weights
//! (tests/gen/detweights.py, regenerated here bit-for-bit), converted by the weights-tool, run by the
//! engine on every instruction set this host has, compared with the fixtures `make_golden.py` and
//! `reference_pipeline.py` wrote.

use tmnet_lite::{Engine, EngineOptions, Head, Isa, ReconstructOptions, Weights};
use tmnet_lite_tests::detweights::{svr_tmnet_state_dict, ArchCfg, NamedTensor, TensorData, DEFAULT_SEED};
use tmnet_lite_tests::golden::Bundle;
use tmnet_lite_weights::{convert, ConvertOptions, SourceFormat, StateDict, Tensor};

fn state_dict(tensors: &[NamedTensor]) -> StateDict {
    let mut sd = StateDict::new(SourceFormat::Safetensors);
    for t in tensors {
        let tensor = match &t.data {
            TensorData::F32(v) => Tensor::from_f32(&t.shape, v),
            TensorData::I64(v) => Tensor::from_i64(&t.shape, v),
        };
        sd.push(t.name.clone(), tensor).unwrap();
    }
    sd
}

fn compact(cfg: &ArchCfg, input_size: usize) -> Vec<u8> {
    let sd = state_dict(&svr_tmnet_state_dict(DEFAULT_SEED, cfg));
    let opts = ConvertOptions { input_size: Some(input_size), ..Default::default() };
    let (bytes, report) = convert(&sd, &opts).expect("convert detweights");
    assert!(report.max_abs_err() < 1e-5, "f32 conversion error {}", report.max_abs_err());
    bytes
}

/// max |a - b| / max(1e-3, max |b|): the norm-relative error of a whole output.
fn rel_err(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-3);
    a.iter().zip(b).fold(0f32, |m, (x, y)| m.max((x - y).abs())) / scale
}

fn engines(bytes: &[u8]) -> Vec<(Isa, Engine<'_>)> {
    tmnet_lite::simd::available()
        .into_iter()
        .map(|isa| {
            let w = Weights::from_bytes(bytes).unwrap();
            (isa, Engine::new(w, EngineOptions { isa: Some(isa), threads: 2, clock: None, ..Default::default() }).unwrap())
        })
        .collect()
}

#[test]
fn encoder_matches_pytorch() {
    let full = Bundle::load("encoder_full");
    let input = full.f32("input");
    for (name, cfg, size, sub) in [
        ("encoder_full", ArchCfg::FULL, 224, false),
        ("encoder_small", ArchCfg::SMALL, 224, false),
        ("encoder_small_adaptive", ArchCfg::SMALL, 112, true),
    ] {
        let g = Bundle::load(name);
        let x: Vec<f32> = if sub {
            // input[:, ::2, ::2]
            (0..3).flat_map(|c| (0..112).flat_map(move |y| (0..112).map(move |x| (c, y, x)))).map(|(c, y, x)| input[c * 224 * 224 + 2 * y * 224 + 2 * x]).collect()
        } else {
            input.clone()
        };
        let bytes = compact(&cfg, size);
        for (isa, e) in engines(&bytes) {
            let z = e.encode_tensor(&x).unwrap();
            let err = rel_err(&z, &g.f32("z"));
            assert!(err <= 1e-4, "{name} on {}: z relative error {err}", isa.name());
        }
    }
}

#[test]
fn heads_match_pytorch() {
    for (name, cfg) in [("heads_full", ArchCfg::FULL), ("heads_small", ArchCfg::SMALL)] {
        let g = Bundle::load(name);
        let pts = g.f32x3("points");
        let z = g.f32("z");
        let bytes = compact(&cfg, 224);
        for (isa, e) in engines(&bytes) {
            for (head, key) in [(Head::Deform1, "decoder.0"), (Head::Deform2, "decoder2.0"), (Head::Estimate1, "estimate"), (Head::Estimate2, "estimate2"), (Head::Refine, "refine")] {
                let out = e.head(head, &z, &pts).unwrap();
                let err = rel_err(&out, &g.f32(&format!("{key}.out")));
                assert!(err <= 1e-4, "{name} {key} on {}: relative error {err}", isa.name());
            }
        }
    }
}

fn kept(alive: &[bool]) -> Vec<u8> {
    alive.iter().map(|&a| a as u8).collect()
}

fn diff_count(a: &[u8], b: &[u8]) -> usize {
    a.iter().zip(b).filter(|(x, y)| x != y).count()
}

/// Every stage on the reference's own inputs (so both sides draw the same samples): same faces kept
/// after each prune, same positions within 1e-4; then the final mesh equals the reference's.
#[test]
fn pipeline_matches_reference_generate_py() {
    use tmnet_lite::kernels::Scratch;
    use tmnet_lite::pipeline::{deform2, estimate_and_prune, refine_boundary, Sampling};
    for (name, cfg) in [("pipeline_full", ArchCfg::FULL), ("pipeline_small", ArchCfg::SMALL)] {
        let g = Bundle::load(name);
        let z = g.f32("z");
        let seed = u64::from_str_radix(g.meta_at(&["sampling_seed"]).as_str().unwrap().trim_start_matches("0x"), 16).unwrap();
        let n = g.meta_at(&["n_samples"]).as_u64().unwrap() as usize;
        let tau = [g.meta_at(&["tau1"]).as_f64().unwrap() as f32, g.meta_at(&["tau2"]).as_f64().unwrap() as f32];
        let (kept1, kept2) = (g.u8("kept1"), g.u8("kept2"));
        let (v1, v2, v3) = (g.f32x3("V1"), g.f32x3("V2"), g.f32x3("V3"));
        let flat = |v: &[[f32; 3]]| -> Vec<f32> { v.iter().flatten().copied().collect() };
        let sampling = Sampling { num_samples: n, min_samples_per_face: 0, seed };
        let bytes = compact(&cfg, 224);
        for (isa, e) in engines(&bytes) {
            let isa = isa.name();
            let mut s = Scratch::default();
            let (v0, faces) = e.template();
            let got_v1 = e.head(Head::Deform1, &z, v0).unwrap();
            assert!(rel_err(&got_v1, &flat(&v1)) <= 1e-4, "{name} V1 on {isa}");

            let mut alive = vec![true; faces.len()];
            estimate_and_prune(&e, &z, &v1, &mut alive, 1, tau[0], &sampling, &mut s).unwrap();
            assert_eq!(diff_count(&kept(&alive), &kept1), 0, "{name} on {isa}: stage-1 faces kept differ");

            let got_v2 = deform2(&e, &z, &v1, &mut s).unwrap();
            let d = flat(&got_v2).iter().zip(flat(&v2)).fold(0f32, |m, (a, b)| m.max((a - b).abs()));
            assert!(d <= 1e-4, "{name} on {isa}: V2 differs by {d}");

            let mut alive: Vec<bool> = kept1.iter().map(|&k| k == 1).collect();
            estimate_and_prune(&e, &z, &v2, &mut alive, 2, tau[1], &sampling, &mut s).unwrap();
            assert_eq!(diff_count(&kept(&alive), &kept2), 0, "{name} on {isa}: stage-2 faces kept differ");

            let mut pos = v2.clone();
            let moved = refine_boundary(&e, &z, &mut pos, &alive, &mut s).unwrap();
            assert!(moved > 0);
            let d = flat(&pos).iter().zip(flat(&v3)).fold(0f32, |m, (a, b)| m.max((a - b).abs()));
            assert!(d <= 1e-4, "{name} on {isa}: V3 differs by {d}");

            // The whole pipeline from z. Sampling reads the areas of our own V2, which differs from
            // torch's in the last bits; a sample lying within that distance of a cumulative-area
            // boundary can land on the neighbouring face, so allow a handful of faces to differ.
            let opts = ReconstructOptions { seed, num_samples: Some(n), tau: Some(tau), keep_stages: true, ..Default::default() };
            let r = e.reconstruct_latent(&z, &opts).unwrap();
            let k1: Vec<u8> = r.face_stage.iter().map(|&s| (s != 1) as u8).collect();
            let k2: Vec<u8> = r.face_stage.iter().map(|&s| (s == 0) as u8).collect();
            let (d1, d2) = (diff_count(&k1, &kept1), diff_count(&k2, &kept2));
            eprintln!("{name} on {isa}: end-to-end faces differing after prune 1: {d1}, after prune 2: {d2} (of {})", faces.len());
            assert!(d1 + d2 <= faces.len() / 200, "{name} on {isa}: end to end, {d1} + {d2} faces differ");
            assert_eq!(r.stages.len(), 5);
            assert_eq!(r.mesh.faces.len(), k2.iter().filter(|&&k| k == 1).count());
        }
    }
}
