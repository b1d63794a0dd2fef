//! The seeded surface sampling against an independent numpy transcription of docs/sampling.md
//! (`core/src/topology/testdata/gen_sampling_ref.py` -> `sampling_ref.json`): the sample faces, the
//! points' bits, FNV-1a hashes of both and the stream's state after each case.
//!
//! One check, run natively by `core/tests/sampling_reference.rs` and on wasm32 by
//! `wasm/tests/core.rs` (both include this file with `#[path]`), so the bit-exactness claim of
//! docs/sampling.md is tested on every platform by the same code.

use tmnet_lite::mesh::template::sphere2562;
use tmnet_lite::topology::{sample_surface, SplitMix64};

fn fnv1a64_u32(words: impl Iterator<Item = u32>) -> u64 {
    let mut h = 0xCBF2_9CE4_8422_2325u64;
    for w in words {
        for b in w.to_le_bytes() {
            h = (h ^ b as u64).wrapping_mul(0x0100_0000_01B3);
        }
    }
    h
}

fn u32s(v: &serde_json::Value) -> Vec<u32> {
    v.as_array().unwrap().iter().map(|x| x.as_u64().unwrap() as u32).collect()
}

fn u64_str(v: &serde_json::Value) -> u64 {
    v.as_str().unwrap().parse().unwrap()
}

/// Panics with the case and the field that differ.
pub fn check_sampling_reference() {
    let json: serde_json::Value =
        serde_json::from_str(include_str!("../../src/topology/testdata/sampling_ref.json")).unwrap();
    // The generator's mesh: the template sphere scaled per axis, every seventh face dead.
    let m = sphere2562();
    let v: Vec<[f32; 3]> = m.positions.iter().map(|p| [p[0] * 1.5, p[1] * 0.7, p[2] * 1.1]).collect();
    let alive: Vec<bool> = (0..m.faces.len()).map(|f| f % 7 != 3).collect();
    let cases = json["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 3);
    for (c, case) in cases.iter().enumerate() {
        let seed = u64_str(&case["seed"]);
        let stage = case["stage"].as_u64().unwrap() as u32;
        let n = case["n"].as_u64().unwrap() as usize;
        let k = case["min_per_face"].as_u64().unwrap() as usize;
        let mut rng = SplitMix64::for_stage(seed, stage);
        let s = sample_surface(&v, &m.faces, &alive, n, k, &mut rng).unwrap();
        assert_eq!(s.len(), case["m"].as_u64().unwrap() as usize, "case {c}: sample count");
        let head = u32s(&case["face_head"]);
        assert_eq!(&s.face[..head.len()], &head[..], "case {c}: first sample faces");
        let bits = u32s(&case["points_bits_head"]);
        let got: Vec<u32> = s.points.iter().flat_map(|p| p.map(f32::to_bits)).take(bits.len()).collect();
        assert_eq!(got, bits, "case {c}: sampled points are bit-exact on every platform");
        assert_eq!(fnv1a64_u32(s.face.iter().copied()), u64_str(&case["fnv_face"]), "case {c}: faces hash");
        assert_eq!(
            fnv1a64_u32(s.points.iter().flat_map(|p| p.map(f32::to_bits))),
            u64_str(&case["fnv_points"]),
            "case {c}: points hash"
        );
        assert_eq!(rng.state(), u64_str(&case["state_after"]), "case {c}: stream state after");
        // Every sample on a live face, sorted by face.
        assert!(s.face.windows(2).all(|w| w[0] <= w[1]), "case {c}: faces sorted");
        assert!(s.face.iter().all(|&i| alive[i as usize]), "case {c}: only live faces");
    }
}
