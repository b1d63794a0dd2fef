//! The compact weights reader (`Weights::from_bytes`) and `Engine::new` on arbitrary bytes, as
//! stored and with the checksum re-sealed (so mutations reach the structural checks); an accepted
//! file also reconstructs from a latent (few samples) and every mesh index must be in range.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tmnet_lite::ReconstructOptions;
use tmnet_lite_fuzz::{exercise_weights, reseal};

fuzz_target!(|data: &[u8]| {
    let opts = ReconstructOptions { num_samples: Some(64), ..Default::default() };
    exercise_weights(data, Some(&opts));
    if data.len() >= 64 {
        let mut b = data.to_vec();
        reseal(&mut b);
        exercise_weights(&b, Some(&opts));
    }
});
