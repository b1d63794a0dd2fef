//! Every allocation the weights reader and `Engine::new` make is bounded by the size of the file
//! (a dedicated test binary with a counting global allocator). The counters are per thread, so the
//! test harness's other threads do not disturb them.

mod common;

use std::time::Instant;

use common::{reseal, tiny_model, Tiny};
use proptest::prelude::*;
use tmnet_lite::format::MetaValue;
use tmnet_lite::{DType, Engine, ErrorKind, Weights, WeightsWriter};

#[path = "support/counting_alloc.rs"]
mod counting_alloc;

use counting_alloc::{measure, Counting, Usage};

#[global_allocator]
static ALLOC: Counting = Counting;

/// The reader's bounds (see docs/security.md): no single allocation above 16 bytes per file byte,
/// no more than 64 bytes per file byte in total, plus 8 KiB for error messages.
fn assert_reader_bounds(len: usize, u: Usage, what: &str) {
    assert!(u.peak_one <= 16 * len + 8192, "{what}: one allocation of {} bytes for a {len}-byte file", u.peak_one);
    assert!(u.total <= 64 * len + 8192, "{what}: {} bytes allocated in total for a {len}-byte file", u.total);
}

/// A file of about 1 KB whose one tensor declares `shape` (f32) with a consistent byte length, and
/// an offset inside the file; re-sealed so that only the size checks can refuse it.
fn lying_file(shape: &[u32]) -> Vec<u8> {
    let mut w = WeightsWriter::new();
    w.meta("arch", MetaValue::Str("tmnet-svr".into()));
    w.meta("pad", MetaValue::Str("x".repeat(700)));
    w.f32("t", &[4], &[1.0; 4], DType::F32).unwrap();
    let mut b = w.to_bytes();
    let table = u64::from_le_bytes(b[32..40].try_into().unwrap()) as usize;
    // Record: name len u16, "t", dtype u8, rank u8, dims u32 x rank, offset u64, len u64.
    assert_eq!(&b[table..table + 3], &[1, 0, b't']);
    let rank_at = table + 4;
    let old_rank = b[rank_at] as usize;
    let offset = b[rank_at + 1 + 4 * old_rank..rank_at + 1 + 4 * old_rank + 8].to_vec();
    let mut rec = vec![shape.len() as u8];
    let mut numel = 1u64;
    for &d in shape {
        rec.extend_from_slice(&d.to_le_bytes());
        numel = numel.saturating_mul(d as u64);
    }
    rec.extend_from_slice(&offset);
    rec.extend_from_slice(&numel.saturating_mul(4).to_le_bytes());
    let old_end = rank_at + 1 + 4 * old_rank + 16;
    b.splice(rank_at..old_end, rec.iter().copied());
    // The table grew by 4 * (rank - old_rank) bytes; fix its length and shift nothing else (the
    // data offset may now be wrong, which is another reason to refuse the file).
    let tl = u64::from_le_bytes(b[40..48].try_into().unwrap()) + 4 * (shape.len() as u64) - 4 * old_rank as u64;
    b[40..48].copy_from_slice(&tl.to_le_bytes());
    reseal(&mut b);
    b
}

#[test]
fn a_one_gib_tensor_in_a_one_kib_file_fails_at_once_without_allocating() {
    for shape in [&[1u32 << 28][..], &[1 << 14, 1 << 14], &[1 << 30], &[u32::MAX, u32::MAX], &[1 << 10, 1 << 10, 1 << 10, 1 << 10]] {
        let b = lying_file(shape);
        assert!(b.len() < 1100, "{} bytes", b.len());
        let t = Instant::now();
        let (r, u) = measure(|| Weights::from_bytes(&b).map(|_| ()));
        let dt = t.elapsed();
        let e = r.unwrap_err();
        assert!(matches!(e.kind(), ErrorKind::Format | ErrorKind::LimitExceeded), "{e}");
        assert!(u.total < 16 << 10, "shape {shape:?}: {} bytes allocated before failing ({e})", u.total);
        assert!(dt.as_millis() < 100, "shape {shape:?}: took {dt:?}");
        println!("shape {shape:?} in a {}-byte file: {e} ({} allocations, {} bytes, {dt:?})", b.len(), u.count, u.total);
    }
}

#[test]
fn the_real_files_parse_within_the_bounds() {
    for t in [Tiny::default(), Tiny { head_dtype: DType::F16, embedded_template: None, ..Tiny::default() }, Tiny { head_dtype: DType::I8, ..Tiny::default() }] {
        let b = tiny_model(&t);
        let (w, u) = measure(|| Weights::from_bytes(&b).unwrap());
        assert_reader_bounds(b.len(), u, "tiny model");
        // Engine::new copies only converted tensors (f16/bf16 -> f32: 2 bytes out per byte in; i8:
        // 4), plus the built-in template when the file has none (about 0.5 MB while it is built).
        let (e, u) = measure(|| Engine::new(w, common::engine_opts()));
        e.unwrap();
        assert!(u.total <= 8 * b.len() + (1 << 20), "Engine::new allocated {} bytes for a {}-byte file ({:?})", u.total, b.len(), t.head_dtype);
    }
}

fn edited(which: u8, edits: &[(usize, u8, u64)]) -> Vec<u8> {
    let mut b = tiny_model(&Tiny { head_dtype: [DType::F32, DType::F16, DType::I8][which as usize % 3], ..Tiny::default() });
    for &(at, kind, v) in edits {
        let len = b.len();
        let at = at % len;
        match kind % 3 {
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
    reseal(&mut b);
    b
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn edited_files_stay_within_the_bounds(
        which in 0..3u8,
        edits in prop::collection::vec((prop_oneof![0..64usize, 64..2048usize, any::<usize>()], any::<u8>(), prop_oneof![any::<u64>(), 0..100_000u64, Just(u32::MAX as u64)]), 1..5),
    ) {
        let b = edited(which, &edits);
        let (r, u) = measure(|| Weights::from_bytes(&b));
        assert_reader_bounds(b.len(), u, "edited file");
        if let Ok(w) = r {
            let (_e, u) = measure(|| Engine::new(w, common::engine_opts()));
            prop_assert!(u.total <= 8 * b.len() + (1 << 20), "Engine::new allocated {} bytes for a {}-byte file", u.total, b.len());
        }
    }

    /// Counts declared in the header and the tables, set to anything: the reader refuses them before
    /// allocating for them.
    #[test]
    fn declared_counts_never_drive_allocations(tensor_count in any::<u32>(), meta_count in any::<u32>()) {
        let mut b = tiny_model(&Tiny::default());
        b[48..52].copy_from_slice(&tensor_count.to_le_bytes());
        b[52..56].copy_from_slice(&meta_count.to_le_bytes());
        reseal(&mut b);
        let (_r, u) = measure(|| Weights::from_bytes(&b));
        assert_reader_bounds(b.len(), u, "counts");
    }
}
