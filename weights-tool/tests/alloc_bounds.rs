//! The importer's allocations are bounded by the size of the input (a dedicated test binary with a
//! per-thread counting global allocator): declared lengths far beyond the file fail before anything
//! is allocated for them, and edited fixtures stay within a fixed multiple of their size.

mod common;


use common::{read_fixture, P};
use proptest::prelude::*;
use tmnet_lite_weights::{read_checkpoint, zip};

#[path = "../../core/tests/support/counting_alloc.rs"]
mod counting_alloc;

use counting_alloc::Counting;

#[global_allocator]
static ALLOC: Counting = Counting;

/// (total bytes requested, largest single request) while `f` runs on this thread.
fn measure<R>(f: impl FnOnce() -> R) -> (R, usize, usize) {
    let (r, u) = counting_alloc::measure(f);
    (r, u.total, u.peak_one)
}

/// The importer's documented bounds (docs/security.md): tensor data may be copied out (views of a
/// shared storage: at most 8x the file plus 64 MiB in total); the pickle machine's objects and stack
/// cost at most one entry per opcode byte (about 136 bytes each once the arena has doubled), so no
/// single allocation exceeds 256 bytes per input byte plus the data budget, and the total 512.
fn assert_bounded(len: usize, total: usize, peak: usize, what: &str) {
    let data_budget = 8 * len + (64 << 20);
    assert!(peak <= 256 * len + data_budget, "{what}: one allocation of {peak} bytes for a {len}-byte input");
    assert!(total <= 512 * len + 2 * data_budget, "{what}: {total} bytes allocated for a {len}-byte input");
}

fn legacy_header() -> Vec<u8> {
    let mut file = Vec::new();
    file.extend(P::default().proto().raw(&[0x8a, 10]).raw(&0x1950a86a20f9469cfc6cu128.to_le_bytes()[..10]).stop());
    file.extend(P::default().proto().raw(b"M").raw(&1001u16.to_le_bytes()).stop());
    file.extend(P::default().proto().op(b'}').stop());
    file
}

#[test]
fn declared_lengths_beyond_the_input_allocate_nothing_for_them() {
    let mut cases: Vec<(&str, Vec<u8>)> = Vec::new();
    // A pickle string, bytes and list claiming 4 GiB.
    for op in [b'X', b'B', 0x8e] {
        let mut f = legacy_header();
        f.extend_from_slice(&[0x80, 2, op]);
        f.extend_from_slice(if op == 0x8e { &[0xff; 8][..] } else { &[0xff; 4][..] });
        f.extend_from_slice(b"abc.");
        cases.push(("4 GiB pickle length", f));
    }
    // A zip central directory claiming 2^40 entries, and a member claiming 4 GiB.
    let mut z = zip::write_stored(&[("archive/data.pkl", b".")]);
    let n = z.len();
    let z64 = u64::from_le_bytes(z[n - 22 - 20 + 8..n - 22 - 20 + 16].try_into().unwrap()) as usize;
    z[z64 + 32..z64 + 40].copy_from_slice(&(1u64 << 40).to_le_bytes());
    cases.push(("zip entry count", z));
    // A safetensors entry of 2^40 bytes.
    let mut h = b"{\"w\":{\"dtype\":\"F32\",\"shape\":[274877906944],\"data_offsets\":[0,1099511627776]}}".to_vec();
    h.resize(h.len().div_ceil(8) * 8, b' ');
    let mut st = (h.len() as u64).to_le_bytes().to_vec();
    st.extend_from_slice(&h);
    cases.push(("safetensors 1 TiB tensor", st));
    // A zip tensor of 2^30 elements over a 16-byte storage, and a broadcast view of 2^30 elements.
    for (size, stride) in [(vec![1usize << 30], vec![1usize]), (vec![1 << 15, 1 << 15], vec![0, 0])] {
        let mut p = P::default();
        p.proto().global("collections", "OrderedDict").op(b')').op(b'R').mark();
        p.s("w").tensor("FloatStorage", "0", 4, 0, &size, &stride, false);
        p.op(b'u');
        let pkl = p.stop();
        cases.push(("huge view", zip::write_stored(&[("archive/data.pkl", &pkl), ("archive/data/0", &[0u8; 16])])));
    }
    for (what, f) in cases {
        let (r, total, peak) = measure(|| read_checkpoint(&f));
        let e = r.expect_err(what);
        assert!(total < 64 << 10, "{what}: {total} bytes allocated before failing ({e})");
        println!("{what} ({} bytes): {} bytes allocated, largest {peak}: {e}", f.len(), total);
    }
}

#[test]
fn every_object_a_pickle_makes_costs_input_bytes() {
    // 200 000 one-byte EMPTY_LIST opcodes (then an error): memory linear in the input.
    let mut f = legacy_header();
    f.extend_from_slice(&[0x80, 2]);
    f.extend(std::iter::repeat_n(b']', 200_000));
    f.push(b'.');
    let (r, total, peak) = measure(|| read_checkpoint(&f));
    assert!(r.is_err());
    println!("200 000 EMPTY_LIST: {total} bytes in total, largest {peak}, for {} bytes", f.len());
    assert_bounded(f.len(), total, peak, "EMPTY_LIST flood");
}

thread_local! {
    static FILES: Vec<Vec<u8>> = ["views_legacy.pth", "views_zip.pth", "svr_tiny_legacy.pth", "svr_tiny.safetensors"].iter().map(|n| read_fixture(n)).collect();
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn edited_fixtures_stay_within_the_bounds(
        which in 0..4usize,
        edits in prop::collection::vec((prop_oneof![0..512usize, any::<usize>()], any::<u64>(), 0..3u8), 1..6),
    ) {
        let mut b = FILES.with(|f| f[which].clone());
        for &(at, v, kind) in &edits {
            let len = b.len();
            let at = at % len;
            match kind {
                0 => b[at] ^= 1 << (v % 8),
                1 => {
                    let end = (at + 4).min(len);
                    b[at..end].copy_from_slice(&(v as u32).to_le_bytes()[..end - at]);
                }
                _ => {
                    let end = (at + 8).min(len);
                    b[at..end].copy_from_slice(&v.to_le_bytes()[..end - at]);
                }
            }
        }
        let (_r, total, peak) = measure(|| read_checkpoint(&b));
        assert_bounded(b.len(), total, peak, "edited fixture");
    }
}
