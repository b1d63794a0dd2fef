//! The PyTorch importer: legacy `torch.save` streams, zip archives and bare pickles. The input is
//! read as a checkpoint of any format; it is also wrapped, as `data.pkl`, into a valid zip archive
//! with storages `0`..`3` (so mutations of the pickle are not stopped by the zip CRC). An accepted
//! state dict is verified and converted, and the compact file produced must load.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tmnet_lite_weights::{convert, read_checkpoint, torch, verify, zip, ConvertOptions, StateDict};

fn use_state_dict(sd: &StateDict) {
    for (_, t) in &sd.tensors {
        assert_eq!(Some(t.data.len()), t.numel().checked_mul(t.dtype.size()));
    }
    let _ = verify(sd);
    if let Ok((compact, _)) = convert(sd, &ConvertOptions::default()) {
        tmnet_lite::Weights::from_bytes(&compact).expect("a converted checkpoint must load");
    }
}

fuzz_target!(|data: &[u8]| {
    if let Ok(sd) = read_checkpoint(data) {
        use_state_dict(&sd);
    }
    if let Ok(z) = zip::ZipArchive::parse(data) {
        for e in &z.entries {
            if let Ok(d) = z.data(e) {
                assert_eq!(d.len(), e.len);
            }
        }
    }
    let _ = torch::read_legacy(data);
    // The input as the pickle of a zip archive (sizes of storages: 16, 256, 4096 and 0 bytes).
    let storage: Vec<u8> = (0..4096u32).map(|i| (i.wrapping_mul(2654435761) >> 24) as u8).collect();
    let z = zip::write_stored(&[
        ("archive/data.pkl", data),
        ("archive/byteorder", b"little"),
        ("archive/data/0", &storage[..16]),
        ("archive/data/1", &storage[..256]),
        ("archive/data/2", &storage),
        ("archive/data/3", &[]),
    ]);
    if let Ok(sd) = torch::read_zip(&z) {
        use_state_dict(&sd);
    }
});
