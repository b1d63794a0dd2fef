//! Shared by the native and the wasm32 tests (and `examples/demo_assets.rs`): a small, seeded,
//! random-weights model whose meshes are still easy to look at, a procedural test image, and the
//! binary file the native test writes for the wasm test to compare against.
//!
//! Everything here is integer arithmetic or exactly rounded f32 operations, so native and wasm32
//! builds produce the same model bytes and the same image.
#![allow(dead_code)]

use tmnet_lite::testing::{coord_row, structured_config, structured_model, Scale, Structured, Values};
use tmnet_lite::{DType, ModelConfig};

/// SplitMix64 -> uniform f32 in [-1, 1) (the fixture's value stream).
pub type Rng = Values;

/// Model input side in pixels.
pub const INPUT: usize = 64;
/// Latent size.
pub const LATENT: usize = 32;
/// Seed the tests reconstruct with (not the default, to check the option is passed through).
pub const SEED: u64 = 0x1234_5678_9ABC_DEF0;
/// Side of the procedural test image.
pub const IMAGE: usize = 96;

/// The test model's architecture (`tmnet_lite::testing::structured_config`: input 64, latent 32,
/// encoder width 8, heads [32, 16, 8], 3 stages) with 10 000 samples.
pub fn config() -> ModelConfig {
    let mut c = structured_config("tmnet-lite-test-random");
    c.num_samples = 10_000;
    c
}

/// The `.tmw` bytes of the test model (deterministic: the same bytes on every platform).
///
/// Stage 1 squashes the template sphere to about `tanh(a v)` plus an image-dependent wobble and
/// prunes an irregular cap around +y; stage 2 adds small offsets and prunes a cap around +x;
/// stage 3 moves the boundary vertices a little.
pub fn model_bytes() -> Vec<u8> {
    let deform1 = |rng: &mut Values, k: usize| {
        let mut m = Vec::new();
        for (c, a) in [(0, 0.9), (1, 1.2), (2, 0.75)] {
            m.extend(coord_row(rng, k, Some(c), a, 0.15));
        }
        (m, vec![0.0; 3])
    };
    // sigmoid(18 (y - 0.45) + noise): pruned (e^2 > 0.1 / 10) where y > ~0.33.
    let estimate1 = |rng: &mut Values, k: usize| {
        (coord_row(rng, k, Some(1), 18.0, 1.5), vec![-8.1])
    };
    let deform2 = |rng: &mut Values, k: usize| {
        let mut m = Vec::new();
        for _ in 0..3 {
            m.extend(coord_row(rng, k, None, 0.0, 0.05));
        }
        (m, vec![0.0; 3])
    };
    // sigmoid(18 (x - 0.5) + noise): a second cap around +x.
    let estimate2 = |rng: &mut Values, k: usize| {
        (coord_row(rng, k, Some(0), 18.0, 1.5), vec![-9.0])
    };
    let refine = |rng: &mut Values, k: usize| {
        let mut m = coord_row(rng, k, None, 0.0, 0.2);
        m.extend(coord_row(rng, k, None, 0.0, 0.2));
        (m, vec![0.0; 2])
    };
    let spec = Structured {
        seed: 0x7E57_3A5A_0000_0001,
        conv_dtype: DType::F16,
        // Uniform He-style init: keeps activations O(1) through the 17 convolutions.
        conv: Scale::FanIn(1.7),
        conv_bias: 0.05,
        fc: Scale::FanIn(2.0),
        fc_bias: 0.2,
        hidden: Scale::FanIn(0.6),
        hidden_bias: Some(0.1),
        isolate_carried: false,
        outputs: [&deform1, &estimate1, &deform2, &estimate2, &refine],
    };
    structured_model(&config(), None, &spec)
}

/// A `size x size` straight-alpha RGBA test image: a lit blob with a handle-like ring on a
/// transparent background, anti-aliased (partially transparent) edges. Integer arithmetic only.
pub fn test_image(size: usize) -> Vec<u8> {
    let mut px = vec![0u8; size * size * 4];
    let s = size as i64;
    let ss = 4i64; // 4x4 supersamples per pixel for the alpha
    for y in 0..s {
        for x in 0..s {
            let mut cover = 0i64;
            for sy in 0..ss {
                for sx in 0..ss {
                    // Sub-pixel centre in units of 1/(2 ss) pixel, relative to the image centre.
                    let fx = (x * 2 * ss + 2 * sx + 1) - s * ss;
                    let fy = (y * 2 * ss + 2 * sy + 1) - s * ss;
                    let r = s * ss; // the image half-width in the same units
                                    // Body: ellipse with semi-axes 0.55 r (x) and 0.75 r (y), centre shifted left.
                    let bx = fx + r / 8;
                    let body =
                        bx * bx * 100 * 100 / (55 * 55) + fy * fy * 100 * 100 / (75 * 75) <= r * r;
                    // Ring on the right: 0.18 r < dist < 0.32 r from (0.5 r, 0).
                    let hx = fx - r / 2;
                    let d2 = hx * hx + fy * fy;
                    let ring = d2 >= r * r * 18 * 18 / 10_000 && d2 <= r * r * 32 * 32 / 10_000;
                    if body || ring {
                        cover += 1;
                    }
                }
            }
            let a = (cover * 255 + (ss * ss) / 2) / (ss * ss);
            let i = ((y * s + x) * 4) as usize;
            px[i] = (40 + 180 * x / s) as u8;
            px[i + 1] = (200 - 150 * y / s) as u8;
            px[i + 2] = (90 + ((x * y) % 97)) as u8;
            px[i + 3] = a as u8;
        }
    }
    px
}

/// What the native test writes and the wasm test reads: the model's checksum, the final mesh and
/// the per-template-face stages.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshFile {
    pub model_checksum: u64,
    pub positions: Vec<[f32; 3]>,
    pub faces: Vec<[u32; 3]>,
    pub face_stage: Vec<u8>,
}

const MAGIC: &[u8; 8] = b"TMWNMSH1";

impl MeshFile {
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = MAGIC.to_vec();
        b.extend_from_slice(&self.model_checksum.to_le_bytes());
        for n in [
            self.positions.len(),
            self.faces.len(),
            self.face_stage.len(),
        ] {
            b.extend_from_slice(&(n as u32).to_le_bytes());
        }
        self.positions
            .iter()
            .flatten()
            .for_each(|v| b.extend_from_slice(&v.to_le_bytes()));
        self.faces
            .iter()
            .flatten()
            .for_each(|v| b.extend_from_slice(&v.to_le_bytes()));
        b.extend_from_slice(&self.face_stage);
        b
    }

    pub fn from_bytes(b: &[u8]) -> Result<MeshFile, String> {
        if b.len() < 28 || &b[..8] != MAGIC {
            return Err("not a native mesh file (bad magic or too short)".into());
        }
        let u32_at = |o: usize| u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
        let model_checksum = u64::from_le_bytes(b[8..16].try_into().unwrap());
        let (nv, nf, ns) = (
            u32_at(16) as usize,
            u32_at(20) as usize,
            u32_at(24) as usize,
        );
        let need = 28 + nv * 12 + nf * 12 + ns;
        if b.len() != need {
            return Err(format!(
                "native mesh file has {} bytes, its header says {}",
                b.len(),
                need
            ));
        }
        let mut o = 28;
        let mut positions = Vec::with_capacity(nv);
        for _ in 0..nv {
            let f = |o: usize| f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
            positions.push([f(o), f(o + 4), f(o + 8)]);
            o += 12;
        }
        let mut faces = Vec::with_capacity(nf);
        for _ in 0..nf {
            faces.push([u32_at(o), u32_at(o + 4), u32_at(o + 8)]);
            o += 12;
        }
        Ok(MeshFile {
            model_checksum,
            positions,
            faces,
            face_stage: b[o..o + ns].to_vec(),
        })
    }

    /// Largest absolute coordinate difference, or an error when the topology differs.
    pub fn compare(&self, other: &MeshFile) -> Result<f32, String> {
        if self.model_checksum != other.model_checksum {
            return Err(format!(
                "different models: checksum {:016x} vs {:016x}",
                self.model_checksum, other.model_checksum
            ));
        }
        if self.face_stage != other.face_stage {
            let n = self
                .face_stage
                .iter()
                .zip(&other.face_stage)
                .filter(|(a, b)| a != b)
                .count();
            return Err(format!(
                "face stages differ on {n} faces (lengths {} and {})",
                self.face_stage.len(),
                other.face_stage.len()
            ));
        }
        if self.faces != other.faces {
            return Err(format!(
                "faces differ ({} vs {} faces)",
                self.faces.len(),
                other.faces.len()
            ));
        }
        if self.positions.len() != other.positions.len() {
            return Err(format!(
                "vertex counts differ: {} vs {}",
                self.positions.len(),
                other.positions.len()
            ));
        }
        let mut d = 0f32;
        for (a, b) in self.positions.iter().zip(&other.positions) {
            for c in 0..3 {
                d = d.max((a[c] - b[c]).abs());
            }
        }
        Ok(d)
    }
}

/// Where the native test writes its mesh when `$TMNET_NATIVE_MESH` is not set: the target's tmp dir
/// (`CARGO_TARGET_TMPDIR`, set for integration tests only).
pub fn default_native_mesh_path() -> String {
    format!(
        "{}/tmnet-wasm-native-mesh.bin",
        option_env!("CARGO_TARGET_TMPDIR").unwrap_or("target/tmp")
    )
}
