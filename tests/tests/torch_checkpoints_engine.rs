//! Checkpoints written by real `torch.save` (legacy format with `cuda:0` location tags, the legacy
//! subnet-2 layout where `estimate2` shares `estimate`'s storages, and the zip format), rebuilt
//! byte-identical from their committed skeletons, read by the weights-tool's pickle/zip readers,
//! converted, and run by the engine: outputs match PyTorch's (the golden fixtures).

use tmnet_lite::{Engine, EngineOptions, Head, Weights};
use tmnet_lite_tests::detweights::{svr_tmnet_state_dict, ArchCfg, DEFAULT_SEED};
use tmnet_lite_tests::golden::Bundle;
use tmnet_lite_tests::sparse::rebuild_fixture;
use tmnet_lite_weights::{convert, read_checkpoint, ConvertOptions};

fn rel_err(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-3);
    a.iter().zip(b).fold(0f32, |m, (x, y)| m.max((x - y).abs())) / scale
}

#[test]
fn torch_written_checkpoints_convert_and_match_pytorch() {
    let sd = svr_tmnet_state_dict(DEFAULT_SEED, &ArchCfg::FULL);
    let enc = Bundle::load("encoder_full");
    let heads = Bundle::load("heads_full");
    let (pts, z) = (heads.f32x3("points"), heads.f32("z"));
    for name in ["svr_tmnet_legacy_cuda", "svr_tmnet_zip", "svr_tmnet_legacy_alias"] {
        let file = rebuild_fixture(name, Some(&sd));
        let state = read_checkpoint(&file).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(state.tensors.len(), 237, "{name}");
        let (compact, _) = convert(&state, &ConvertOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        let e = Engine::new(Weights::from_bytes(&compact).unwrap(), EngineOptions::default()).unwrap();
        let got = e.encode_tensor(&enc.f32("input")).unwrap();
        assert!(rel_err(&got, &enc.f32("z")) <= 1e-4, "{name}: z");
        for (head, key) in [(Head::Deform1, "decoder.0"), (Head::Deform2, "decoder2.0"), (Head::Estimate1, "estimate"), (Head::Refine, "refine")] {
            let out = e.head(head, &z, &pts).unwrap();
            assert!(rel_err(&out, &heads.f32(&format!("{key}.out"))) <= 1e-4, "{name}: {key}");
        }
        let e2 = e.head(Head::Estimate2, &z, &pts).unwrap();
        if name == "svr_tmnet_legacy_alias" {
            // estimate2 is the same storage as estimate: identical outputs.
            assert_eq!(e2, e.head(Head::Estimate1, &z, &pts).unwrap(), "{name}");
        } else {
            assert!(rel_err(&e2, &heads.f32("estimate2.out")) <= 1e-4, "{name}: estimate2");
        }
    }
}
