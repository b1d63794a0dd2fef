use super::*;
use crate::ErrorKind;
use alloc::vec;
use alloc::vec::Vec;

fn sample() -> Vec<u8> {
    let mut w = WeightsWriter::new();
    w.meta("arch", MetaValue::Str("tmnet-svr".into()))
        .meta("input_size", MetaValue::U32(224))
        .meta("tau", MetaValue::F32s(vec![0.1, 0.05]))
        .meta("widths", MetaValue::U32s(vec![1027, 513, 256]))
        .meta("scale", MetaValue::F32(0.5));
    w.f32("a.weight", &[3, 5], &(0..15).map(|i| i as f32 * 0.25 - 1.0).collect::<Vec<_>>(), DType::F32).unwrap();
    w.f32("a.bias", &[3], &[1.0, -2.0, 0.5], DType::F16).unwrap();
    w.u32("faces", &[2, 3], &[0, 1, 2, 2, 1, 3]).unwrap();
    w.i8_per_channel("q", &[2, 4], &[0.5, -1.0, 0.25, 0.0, 2.0, 2.0, -2.0, 1.0]).unwrap();
    w.to_bytes()
}

#[test]
fn round_trip() {
    let bytes = sample();
    let w = Weights::from_bytes(&bytes).unwrap();
    assert_eq!(w.version(), (1, super::VERSION_MINOR));
    assert_eq!(w.metadata().str("arch"), Some("tmnet-svr"));
    assert_eq!(w.metadata().u32("input_size"), Some(224));
    assert_eq!(w.metadata().f32s("tau"), Some(&[0.1f32, 0.05][..]));
    assert_eq!(w.metadata().u32s("widths"), Some(&[1027u32, 513, 256][..]));
    let a = w.expect("a.weight", &[3, 5]).unwrap();
    assert!(a.as_f32().is_some(), "aligned f32 must be borrowed without a copy");
    assert_eq!(a.as_f32().unwrap()[14], 14.0 * 0.25 - 1.0);
    assert_eq!(&*w.f32("a.bias", &[3]).unwrap(), &[1.0, -2.0, 0.5]);
    assert_eq!(w.get("faces").unwrap().to_u32().unwrap(), vec![0, 1, 2, 2, 1, 3]);
    let q = w.f32("q", &[2, 4]).unwrap();
    assert!((q[1] + 1.0).abs() < 1e-2 && (q[4] - 2.0).abs() < 1e-6);
    for t in w.tensors() {
        assert_eq!(t.offset % ALIGN, 0);
    }
    // Writing what was read gives the same bytes.
    let mut again = WeightsWriter::new();
    again.meta_all(w.metadata());
    for t in w.tensors() {
        again.raw(&t.name, t.dtype, &t.shape, w.get(&t.name).unwrap().bytes.to_vec()).unwrap();
    }
    assert_eq!(again.to_bytes(), bytes);
}

#[test]
fn owned_and_errors() {
    let bytes = sample();
    assert!(Weights::from_vec(bytes.clone()).is_ok());
    let w = Weights::from_bytes(&bytes).unwrap();
    assert_eq!(w.expect("nope", &[1]).unwrap_err().kind(), ErrorKind::MissingTensor);
    assert_eq!(w.expect("a.weight", &[5, 3]).unwrap_err().kind(), ErrorKind::ShapeMismatch);

    let mut bad = bytes.clone();
    bad[0] = b'X';
    assert_eq!(Weights::from_bytes(&bad).unwrap_err().kind(), ErrorKind::Format);
    let mut bad = bytes.clone();
    bad[4] = 9;
    assert_eq!(Weights::from_bytes(&bad).unwrap_err().kind(), ErrorKind::UnsupportedVersion);
    let mut bad = bytes.clone();
    let last = bad.len() - 1;
    bad[last] ^= 1;
    assert_eq!(Weights::from_bytes(&bad).unwrap_err().kind(), ErrorKind::Checksum);
    for cut in [0, 10, 63, 64, 100, bytes.len() - 1] {
        assert!(Weights::from_bytes(&bytes[..cut]).is_err(), "truncated at {cut}");
    }
}

/// Re-seal a modified file so that only the structural checks can reject it.
fn reseal(mut b: Vec<u8>) -> Vec<u8> {
    let s = checksum64(&b[HEADER_LEN..]);
    b[56..64].copy_from_slice(&s.to_le_bytes());
    b
}

#[test]
fn huge_declared_sizes_fail_without_allocating() {
    let bytes = sample();
    // tensor count far beyond the table size
    let mut b = bytes.clone();
    b[48..52].copy_from_slice(&4000u32.to_le_bytes());
    let e = Weights::from_bytes(&reseal(b)).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Format, "{e}");
    let mut b = bytes.clone();
    b[48..52].copy_from_slice(&u32::MAX.to_le_bytes());
    assert_eq!(Weights::from_bytes(&reseal(b)).unwrap_err().kind(), ErrorKind::LimitExceeded);
    // a tensor declaring 1 G elements in a tiny file
    let w = Weights::from_bytes(&bytes).unwrap();
    let t = &w.tensors()[0];
    let table_off = u64::from_le_bytes(bytes[32..40].try_into().unwrap()) as usize;
    let dim0 = table_off + 2 + t.name.len() + 2;
    let mut b = bytes.clone();
    b[dim0..dim0 + 4].copy_from_slice(&(1u32 << 28).to_le_bytes());
    let e = Weights::from_bytes(&reseal(b)).unwrap_err();
    assert!(matches!(e.kind(), ErrorKind::Format | ErrorKind::LimitExceeded), "{e}");
}

#[test]
fn every_truncation_and_bit_flip_is_an_error_not_a_panic() {
    let bytes = sample();
    for cut in 0..bytes.len() {
        let _ = Weights::from_bytes(&bytes[..cut]);
    }
    for i in 0..bytes.len().min(4096) {
        for bit in [0, 3, 7] {
            let mut b = bytes.clone();
            b[i] ^= 1 << bit;
            let _ = Weights::from_bytes(&b);
            let _ = Weights::from_bytes(&reseal(b));
        }
    }
}
