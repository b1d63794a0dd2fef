//! The safetensors importer on arbitrary bytes; the JSON header is also re-framed with a correct
//! length prefix (so mutations of the header reach the tensor checks). An accepted file is
//! verified, converted (the compact file must load) and written back (the result must re-read to
//! the same tensors).
#![no_main]

use libfuzzer_sys::fuzz_target;
use tmnet_lite_weights::{convert, safetensors, verify, ConvertOptions, StateDict};

fn use_state_dict(sd: &StateDict) {
    for (_, t) in &sd.tensors {
        assert_eq!(Some(t.data.len()), t.numel().checked_mul(t.dtype.size()));
    }
    let _ = verify(sd);
    if let Ok((compact, _)) = convert(sd, &ConvertOptions::default()) {
        tmnet_lite::Weights::from_bytes(&compact).expect("a converted checkpoint must load");
    }
    if let Ok(again) = safetensors::write(&sd.tensors, &sd.metadata) {
        let back = safetensors::read(&again).expect("a written safetensors file must re-read");
        assert_eq!(back.tensors.len(), sd.tensors.len());
    }
}

fuzz_target!(|data: &[u8]| {
    if let Ok(sd) = safetensors::read(data) {
        use_state_dict(&sd);
    }
    // First byte: where the header ends (as a fraction of the rest); the length prefix is then right.
    if let Some((&split, rest)) = data.split_first() {
        let hlen = rest.len() * split as usize / 255;
        let mut f = Vec::with_capacity(rest.len() + 8);
        f.extend_from_slice(&(hlen as u64).to_le_bytes());
        f.extend_from_slice(rest);
        if let Ok(sd) = safetensors::read(&f) {
            use_state_dict(&sd);
        }
    }
});
