//! Hostile checkpoints (stable-Rust property tests, run in CI): edits of the torch (legacy, zip),
//! safetensors and pickle fixtures never panic. Mutated pickles are also re-wrapped into a valid
//! zip archive and safetensors headers re-framed, so the checks behind the CRC and the length prefix
//! are reached. Whatever is accepted is verified and converted, and the compact file must load.

mod common;

use common::read_fixture;
use proptest::prelude::*;
use tmnet_lite_weights::{convert, read_checkpoint, verify, zip, ConvertOptions, StateDict};

const FIXTURES: [&str; 5] = ["views_legacy.pth", "views_zip.pth", "svr_tiny_legacy.pth", "svr_tiny_zip.pth", "svr_tiny.safetensors"];

/// A zip fixture's `data.pkl` and its other members (name, bytes).
type ZipParts = (Vec<u8>, Vec<(String, Vec<u8>)>);

thread_local! {
    static FILES: Vec<Vec<u8>> = FIXTURES.iter().map(|n| read_fixture(n)).collect();
    /// The `data.pkl` of each zip fixture, and its storages.
    static ZIP_PARTS: Vec<ZipParts> = ["views_zip.pth", "svr_tiny_zip.pth"]
        .iter()
        .map(|n| {
            let b = read_fixture(n);
            let z = zip::ZipArchive::parse(&b).unwrap();
            let mut pkl = Vec::new();
            let mut rest = Vec::new();
            for e in &z.entries {
                let d = z.data(e).unwrap().to_vec();
                if e.name.ends_with("data.pkl") {
                    pkl = d;
                } else {
                    rest.push((e.name.clone(), d));
                }
            }
            (pkl, rest)
        })
        .collect();
}

fn use_state_dict(sd: &StateDict) {
    for (name, t) in &sd.tensors {
        assert_eq!(Some(t.data.len()), t.numel().checked_mul(t.dtype.size()), "tensor '{name}'");
    }
    let _ = verify(sd);
    if let Ok((compact, _)) = convert(sd, &ConvertOptions::default()) {
        tmnet_lite::Weights::from_bytes(&compact).expect("a converted checkpoint loads");
    }
}

fn check(bytes: &[u8]) {
    if let Ok(sd) = read_checkpoint(bytes) {
        use_state_dict(&sd);
    }
}

#[derive(Debug, Clone)]
enum Edit {
    Flip { at: usize, bit: u8 },
    Truncate { at: usize },
    Put { at: usize, width: usize, value: u64 },
    Delete { at: usize, n: usize },
    Copy { from: usize, at: usize, n: usize },
    Insert { at: usize, bytes: Vec<u8> },
}

fn edit() -> impl Strategy<Value = Edit> {
    let pos = prop_oneof![0..256usize, 0..4096usize, any::<usize>()];
    let value = prop_oneof![Just(0u64), Just(1), Just(0x7f), Just(0xff), Just(u32::MAX as u64), Just(1 << 31), Just(u64::MAX), any::<u64>()];
    // Pickle opcodes that create objects, copy them or declare lengths.
    let ops = prop::collection::vec(prop_oneof![Just(b'('), Just(b')'), Just(b']'), Just(b'}'), Just(b'h'), Just(b'q'), Just(b'e'), Just(b'a'), Just(b'u'), Just(b's'), Just(b't'), Just(b'R'), Just(b'b'), Just(b'X'), Just(b'B'), Just(0x8a), Just(0x8b), Just(0x94), Just(0x95), any::<u8>()], 1..24);
    prop_oneof![
        (pos.clone(), 0..8u8).prop_map(|(at, bit)| Edit::Flip { at, bit }),
        any::<usize>().prop_map(|at| Edit::Truncate { at }),
        (pos.clone(), prop_oneof![Just(1usize), Just(2), Just(4), Just(8)], value).prop_map(|(at, width, value)| Edit::Put { at, width, value }),
        (pos.clone(), 1..64usize).prop_map(|(at, n)| Edit::Delete { at, n }),
        (any::<usize>(), pos.clone(), 1..256usize).prop_map(|(from, at, n)| Edit::Copy { from, at, n }),
        (pos, ops).prop_map(|(at, bytes)| Edit::Insert { at, bytes }),
    ]
}

fn apply(b: &mut Vec<u8>, e: &Edit) {
    let len = b.len();
    if len == 0 {
        return;
    }
    match e {
        Edit::Flip { at, bit } => b[at % len] ^= 1 << bit,
        Edit::Truncate { at } => b.truncate(at % len),
        Edit::Put { at, width, value } => {
            let at = at % len;
            let end = (at + width).min(len);
            b[at..end].copy_from_slice(&value.to_le_bytes()[..end - at]);
        }
        Edit::Delete { at, n } => {
            let at = at % len;
            b.drain(at..(at + n).min(len));
        }
        Edit::Copy { from, at, n } => {
            let (from, at) = (from % len, at % len);
            let n = (*n).min(len - from).min(len - at);
            b.copy_within(from..from + n, at);
        }
        Edit::Insert { at, bytes } => {
            let at = at % (len + 1);
            b.splice(at..at, bytes.iter().copied());
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn edited_checkpoints_never_panic(which in 0..FIXTURES.len(), edits in prop::collection::vec(edit(), 1..5)) {
        let mut b = FILES.with(|f| f[which].clone());
        for e in &edits {
            apply(&mut b, e);
        }
        check(&b);
    }

    #[test]
    fn edited_pickles_inside_a_valid_zip_never_panic(which in 0..2usize, edits in prop::collection::vec(edit(), 1..5)) {
        let (mut pkl, storages) = ZIP_PARTS.with(|z| z[which].clone());
        for e in &edits {
            apply(&mut pkl, e);
        }
        let mut members: Vec<(&str, &[u8])> = vec![("archive/data.pkl", &pkl)];
        members.extend(storages.iter().filter(|(n, _)| !n.ends_with("data.pkl")).map(|(n, d)| (n.as_str(), d.as_slice())));
        check(&zip::write_stored(&members));
    }

    #[test]
    fn edited_safetensors_headers_never_panic(edits in prop::collection::vec(edit(), 1..5)) {
        let f = FILES.with(|f| f[4].clone());
        let n = u64::from_le_bytes(f[..8].try_into().unwrap()) as usize;
        let mut header = f[8..8 + n].to_vec();
        for e in &edits {
            apply(&mut header, e);
        }
        let mut out = (header.len() as u64).to_le_bytes().to_vec();
        out.extend_from_slice(&header);
        out.extend_from_slice(&f[8 + n..]);
        check(&out);
    }

    #[test]
    fn arbitrary_bytes_never_panic(prefix in prop_oneof![Just(&b""[..]), Just(&b"PK\x03\x04"[..]), Just(&b"\x80\x02\x8a\x0a\x6c\xfc\x9c\x46\xf9\x20\x6a\xa8\x50\x19"[..]), Just(&b"TMNW"[..])], body in prop::collection::vec(any::<u8>(), 0..512)) {
        let mut b = prefix.to_vec();
        b.extend_from_slice(&body);
        check(&b);
    }
}
