//! Hostile weights files (stable-Rust property tests, run in CI): truncations, bit flips, splices and
//! field overwrites of valid files never panic, with the checksum as stored and re-sealed (so the
//! structural checks behind it are reached). Whatever the reader accepts passes every invariant of
//! `common::exercise` and is handed to `Engine::new`.

mod common;

use common::{exercise, reseal, tiny_model, Tiny};
use proptest::prelude::*;
use tmnet_lite::{DType, ErrorKind, Weights};

fn files() -> Vec<Vec<u8>> {
    vec![
        tiny_model(&Tiny::default()),
        tiny_model(&Tiny { head_dtype: DType::F16, embedded_template: None, ..Tiny::default() }),
        tiny_model(&Tiny { head_dtype: DType::I8, ..Tiny::default() }),
    ]
}

thread_local! {
    static FILES: Vec<Vec<u8>> = files();
}

fn file(i: usize) -> Vec<u8> {
    FILES.with(|f| f[i % f.len()].clone())
}

/// Values that make length and offset fields interesting.
fn interesting(len: usize) -> impl Strategy<Value = u64> {
    prop_oneof![
        Just(0u64),
        Just(1),
        Just(63),
        Just(64),
        Just(len as u64),
        Just(len as u64 - 1),
        Just(len as u64 + 1),
        Just(u32::MAX as u64),
        Just(1 << 28),
        Just(1 << 30),
        Just(u64::MAX),
        Just(u64::MAX - 63),
        any::<u64>(),
        0..len as u64 * 2,
    ]
}

#[derive(Debug, Clone)]
enum Edit {
    Flip { at: usize, bit: u8 },
    Truncate { at: usize },
    /// Overwrite `width` bytes (1, 2, 4 or 8) at `at` with `value` little-endian.
    Put { at: usize, width: usize, value: u64 },
    /// Remove `n` bytes at `at`.
    Delete { at: usize, n: usize },
    /// Copy `n` bytes from `from` over `at` (a splice within the file).
    Copy { from: usize, at: usize, n: usize },
    /// Insert `n` copies of `byte` at `at`.
    Insert { at: usize, n: usize, byte: u8 },
}

fn edit(len: usize) -> impl Strategy<Value = Edit> {
    // Positions biased to the header and the tables (the first ~1 KB), where structure lives.
    let pos = prop_oneof![0..64usize, 0..1024.min(len), 0..len];
    prop_oneof![
        (pos.clone(), 0..8u8).prop_map(|(at, bit)| Edit::Flip { at, bit }),
        (0..len).prop_map(|at| Edit::Truncate { at }),
        (pos.clone(), prop_oneof![Just(1usize), Just(2), Just(4), Just(8)], interesting(len)).prop_map(|(at, width, value)| Edit::Put { at, width, value }),
        (pos.clone(), 1..200usize).prop_map(|(at, n)| Edit::Delete { at, n }),
        (0..len, pos.clone(), 1..256usize).prop_map(|(from, at, n)| Edit::Copy { from, at, n }),
        (pos, 1..100usize, any::<u8>()).prop_map(|(at, n, byte)| Edit::Insert { at, n, byte }),
    ]
}

fn apply(b: &mut Vec<u8>, e: &Edit) {
    let len = b.len();
    if len == 0 {
        return;
    }
    match *e {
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
            let n = n.min(len - from).min(len - at);
            b.copy_within(from..from + n, at);
        }
        Edit::Insert { at, n, byte } => {
            let at = at % (len + 1);
            b.splice(at..at, std::iter::repeat_n(byte, n));
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn any_truncation_is_an_error(which in 0..3usize, cut in 0..1usize << 16) {
        let f = file(which);
        let cut = cut % f.len();
        prop_assert!(Weights::from_bytes(&f[..cut]).is_err());
        let mut sealed = f[..cut].to_vec();
        reseal(&mut sealed);
        // A re-sealed prefix may only parse if it still holds every table and tensor it declares.
        exercise(&sealed);
    }

    #[test]
    fn edits_never_panic(which in 0..3usize, edits in prop::collection::vec(edit(4096), 1..6)) {
        let mut b = file(which);
        for e in &edits {
            apply(&mut b, e);
        }
        // As stored: the checksum must catch any change (or a change that restored the bytes).
        if Weights::from_bytes(&b).is_ok() {
            prop_assert!(exercise(&b));
        }
        reseal(&mut b);
        exercise(&b);
    }

    #[test]
    fn splices_of_two_files_never_panic(a in 0..3usize, b in 0..3usize, cut_a in 0..1usize << 16, cut_b in 0..1usize << 16) {
        let (fa, fb) = (file(a), file(b));
        let (ca, cb) = (cut_a % fa.len(), cut_b % fb.len());
        let mut s = fa[..ca].to_vec();
        s.extend_from_slice(&fb[cb..]);
        exercise(&s);
        reseal(&mut s);
        exercise(&s);
    }

    #[test]
    fn random_bytes_behind_a_valid_header_never_panic(body in prop::collection::vec(any::<u8>(), 0..2048), counts in (0..64u32, 0..64u32)) {
        // A header that points into random bytes: magic, version 1.0, 64-byte header, sections covering
        // the body.
        let len = (64 + body.len()) as u64;
        let mut f = Vec::with_capacity(len as usize);
        f.extend_from_slice(b"TMNW");
        f.extend_from_slice(&1u16.to_le_bytes());
        f.extend_from_slice(&0u16.to_le_bytes());
        f.extend_from_slice(&64u32.to_le_bytes());
        f.extend_from_slice(&0u32.to_le_bytes());
        let half = 64 + body.len() as u64 / 2;
        for v in [64, half - 64, half, len - half] {
            f.extend_from_slice(&v.to_le_bytes());
        }
        f.extend_from_slice(&counts.1.to_le_bytes());
        f.extend_from_slice(&counts.0.to_le_bytes());
        f.extend_from_slice(&0u64.to_le_bytes());
        f.extend_from_slice(&body);
        reseal(&mut f);
        exercise(&f);
    }
}

#[test]
fn the_unedited_files_load() {
    for f in files() {
        assert!(exercise(&f));
        let e = tmnet_lite::Engine::new(Weights::from_bytes(&f).unwrap(), common::engine_opts());
        assert!(e.is_ok(), "{:?}", e.err());
    }
}

#[test]
fn header_fields_at_their_extremes_are_typed_errors() {
    let f = file(0);
    // Every 4- and 8-byte header field, set to each extreme and re-sealed.
    for (at, width) in [(8, 4), (12, 4), (16, 8), (24, 8), (32, 8), (40, 8), (48, 4), (52, 4)] {
        for v in [0u64, 1, 63, u32::MAX as u64, u64::MAX, f.len() as u64] {
            let mut b = f.clone();
            b[at..at + width].copy_from_slice(&v.to_le_bytes()[..width]);
            reseal(&mut b);
            if let Err(e) = Weights::from_bytes(&b) {
                assert!(
                    matches!(e.kind(), ErrorKind::Format | ErrorKind::LimitExceeded | ErrorKind::UnsupportedVersion),
                    "field at {at} = {v}: {e}"
                );
            } else {
                exercise(&b);
            }
        }
    }
}
