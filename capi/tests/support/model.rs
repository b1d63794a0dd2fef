//! A small synthetic model with the canonical tensor names the engine loads: ResNet-18 at base width
//! 8 on 64x64 inputs, latent 32, MLP heads [32, 16, 8], three stages, the built-in sphere template.
//!
//! The weights are seeded random numbers except for a hand-set structure in the heads, so the meshes
//! are predictable: the first six hidden units of every head carry relu(+-x, +-y, +-z) of the input
//! point unchanged; stage 1 maps the sphere to `tanh(0.9 v)` plus a small image-dependent wobble and
//! prunes a cap around +y; stage 2 adds a small offset and prunes a cap around +x; stage 3 moves the
//! boundary slightly.

use tmnet_lite::config::{names, EncoderKind, TemplateKind};
use tmnet_lite::{DType, ModelConfig, WeightsWriter};

pub const INPUT: usize = 64;
pub const LATENT: usize = 32;
pub const WIDTH: usize = 8;
pub const HEADS: [usize; 3] = [32, 16, 8];

struct Rng(u64);

impl Rng {
    /// SplitMix64 mapped to [-1, 1).
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
    fn fill(&mut self, n: usize, scale: f32) -> Vec<f32> {
        (0..n).map(|_| self.next() * scale).collect()
    }
}

/// The configuration the file declares.
pub fn config() -> ModelConfig {
    let mut c = ModelConfig::authors_svr();
    c.encoder = EncoderKind::ResNet18;
    c.input_size = INPUT;
    c.latent = LATENT;
    c.encoder_width = WIDTH;
    c.head_widths = HEADS.to_vec();
    c.stages = 3;
    c.tau = [0.1, 0.05];
    c.num_samples = 2000;
    c.background = [255, 255, 255];
    c.template = TemplateKind::Sphere2562;
    c.name = "capi-test-synthetic".into();
    c
}

fn conv(w: &mut WeightsWriter, rng: &mut Rng, name: &str, o: usize, i: usize, k: usize, gain: f32) {
    let s = gain * (6.0 / (i * k * k) as f32).sqrt();
    w.f32(&format!("{name}.weight"), &[o, i, k, k], &rng.fill(o * i * k * k, s), DType::F32)
        .unwrap();
    w.f32(&format!("{name}.bias"), &[o], &rng.fill(o, 0.01), DType::F32).unwrap();
}

/// One head: hidden layers that carry the coordinates (see the module docs) plus random features,
/// and an output layer `last(k)` = (weights [out, k], bias [out]) over the last hidden width `k`.
fn head(w: &mut WeightsWriter, rng: &mut Rng, name: &str, out: usize, last: impl Fn(&mut Rng, usize) -> (Vec<f32>, Vec<f32>)) {
    let mut dims = vec![3 + LATENT];
    dims.extend_from_slice(&HEADS);
    for l in 0..HEADS.len() {
        let (o, i) = (dims[l + 1], dims[l]);
        let mut m = rng.fill(o * i, 0.1);
        for r in 0..6 {
            m[r * i..(r + 1) * i].iter_mut().for_each(|v| *v = 0.0);
            if l == 0 {
                m[r * i + r % 3] = if r < 3 { 1.0 } else { -1.0 };
            } else {
                m[r * i + r] = 1.0;
                for rr in 6..o {
                    m[rr * i + r] = 0.0;
                }
            }
        }
        w.f32(&names::head_weight(name, l + 1), &[o, i], &m, DType::F32).unwrap();
        w.f32(&names::head_bias(name, l + 1), &[o], &vec![0.0; o], DType::F32).unwrap();
    }
    let k = *HEADS.last().unwrap();
    let (m, b) = last(rng, k);
    assert_eq!((m.len(), b.len()), (out * k, out));
    w.f32(&names::head_weight(name, HEADS.len() + 1), &[out, k], &m, DType::F32)
        .unwrap();
    w.f32(&names::head_bias(name, HEADS.len() + 1), &[out], &b, DType::F32).unwrap();
}

/// The bytes of the model file.
pub fn bytes() -> Vec<u8> {
    let mut rng = Rng(0xC0FF_EE00_0000_0001);
    let mut w = WeightsWriter::new();
    w.meta_all(&config().to_metadata());
    conv(&mut w, &mut rng, "encoder.conv1", WIDTH, 3, 7, 1.0);
    let mut c_in = WIDTH;
    for (li, c) in [WIDTH, 2 * WIDTH, 4 * WIDTH, 8 * WIDTH].into_iter().enumerate() {
        let layer = li + 1;
        for b in 0..2 {
            let cin = if b == 0 { c_in } else { c };
            conv(&mut w, &mut rng, &names::encoder_block_conv(layer, b, 1), c, cin, 3, 1.0);
            conv(&mut w, &mut rng, &names::encoder_block_conv(layer, b, 2), c, c, 3, 0.5);
            if b == 0 && layer > 1 {
                conv(&mut w, &mut rng, &names::encoder_downsample(layer), c, cin, 1, 0.5);
            }
        }
        c_in = c;
    }
    let c4 = 8 * WIDTH;
    w.f32("encoder.fc.weight", &[LATENT, c4], &rng.fill(LATENT * c4, 0.05), DType::F32)
        .unwrap();
    w.f32("encoder.fc.bias", &[LATENT], &rng.fill(LATENT, 0.1), DType::F32).unwrap();
    // deform1: tanh(0.9 (u_o - u_{o+3}) + 0.05 * random features) = about tanh(0.9 v).
    head(&mut w, &mut rng, "deform1", 3, |rng, k| {
        let mut m = vec![0.0; 3 * k];
        for o in 0..3 {
            m[o * k + o] = 0.9;
            m[o * k + o + 3] = -0.9;
            for c in 6..k {
                m[o * k + c] = 0.05 * rng.next();
            }
        }
        (m, vec![0.0; 3])
    });
    // estimate1: sigmoid(20 (y - 0.6)) prunes the faces near the +y pole.
    head(&mut w, &mut rng, "estimate1", 1, |_, k| {
        let mut m = vec![0.0; k];
        m[1] = 20.0;
        m[4] = -20.0;
        (m, vec![-12.0])
    });
    // deform2: small image-dependent offsets.
    head(&mut w, &mut rng, "deform2", 3, |rng, k| {
        let mut m = vec![0.0; 3 * k];
        for o in 0..3 {
            for c in 6..k {
                m[o * k + c] = 0.02 * rng.next();
            }
        }
        (m, vec![0.0; 3])
    });
    // estimate2: sigmoid(20 (x - 0.6)) prunes a second cap around +x.
    head(&mut w, &mut rng, "estimate2", 1, |_, k| {
        let mut m = vec![0.0; k];
        m[0] = 20.0;
        m[3] = -20.0;
        (m, vec![-12.0])
    });
    // refine: small (alpha, beta).
    head(&mut w, &mut rng, "refine", 2, |rng, k| (rng.fill(2 * k, 0.02), vec![0.01, -0.01]));
    w.to_bytes()
}
