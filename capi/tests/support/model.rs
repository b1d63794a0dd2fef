//! A small synthetic model with the canonical tensor names the engine loads: ResNet-18 at base width
//! 8 on 64x64 inputs, latent 32, MLP heads [32, 16, 8], three stages, the built-in sphere template.
//!
//! The weights are seeded random numbers except for a hand-set structure in the heads, so the meshes
//! are predictable: the first six hidden units of every head carry relu(+-x, +-y, +-z) of the input
//! point unchanged; stage 1 maps the sphere to `tanh(0.9 v)` plus a small image-dependent wobble and
//! prunes a cap around +y; stage 2 adds a small offset and prunes a cap around +x; stage 3 moves the
//! boundary slightly.

use tmnet_lite::testing::{carried_row, coord_row, structured_config, structured_model, Scale, Structured, Values};
use tmnet_lite::{DType, ModelConfig};

/// The configuration the file declares (`tmnet_lite::testing::structured_config`).
pub fn config() -> ModelConfig {
    structured_config("capi-test-synthetic")
}

/// The bytes of the model file (`tmnet_lite::testing::structured_model`: heads that carry the
/// point's coordinates, output layers below).
pub fn bytes() -> Vec<u8> {
    // deform1: tanh(0.9 (u_o - u_{o+3}) + 0.05 * random features) = about tanh(0.9 v).
    let deform1 = |rng: &mut Values, k: usize| {
        ((0..3).flat_map(|o| coord_row(rng, k, Some(o), 0.9, 0.05)).collect(), vec![0.0; 3])
    };
    // estimate1: sigmoid(20 (y - 0.6)) prunes the faces near the +y pole.
    let estimate1 = |_: &mut Values, k: usize| (carried_row(k, 1, 20.0), vec![-12.0]);
    // deform2: small image-dependent offsets.
    let deform2 = |rng: &mut Values, k: usize| {
        ((0..3).flat_map(|_| coord_row(rng, k, None, 0.0, 0.02)).collect(), vec![0.0; 3])
    };
    // estimate2: sigmoid(20 (x - 0.6)) prunes a second cap around +x.
    let estimate2 = |_: &mut Values, k: usize| (carried_row(k, 0, 20.0), vec![-12.0]);
    // refine: small (alpha, beta).
    let refine = |rng: &mut Values, k: usize| (rng.fill(2 * k, 0.02), vec![0.01, -0.01]);
    let spec = Structured {
        seed: 0xC0FF_EE00_0000_0001,
        conv_dtype: DType::F32,
        conv: Scale::SqrtFanIn(6.0),
        conv_bias: 0.01,
        fc: Scale::Fixed(0.05),
        fc_bias: 0.1,
        hidden: Scale::Fixed(0.1),
        hidden_bias: None,
        isolate_carried: true,
        outputs: [&deform1, &estimate1, &deform2, &estimate2, &refine],
    };
    structured_model(&config(), None, &spec)
}
