//! Helpers shared by the fuzz targets: a cursor over the fuzz input, a tiny complete model whose
//! values the input can choose, re-sealing of edited weights files, and the invariants every
//! accepted file, image and mesh must satisfy.

use tmnet_lite::testing::{write_model, Slot, SlotKind};
use tmnet_lite::{DType, Engine, EngineOptions, Mesh, ModelConfig, ReconstructOptions, Reconstruction, Weights};

/// Reads little-endian values from the fuzz input; zeros once it is exhausted.
#[derive(Debug)]
pub struct Input<'a> {
    data: &'a [u8],
}

impl<'a> Input<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Input { data }
    }
    pub fn bytes(&mut self, n: usize) -> &'a [u8] {
        let n = n.min(self.data.len());
        let (a, b) = self.data.split_at(n);
        self.data = b;
        a
    }
    pub fn rest(&mut self) -> &'a [u8] {
        let r = self.data;
        self.data = &[];
        r
    }
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    pub fn len(&self) -> usize {
        self.data.len()
    }
    pub fn u8(&mut self) -> u8 {
        self.bytes(1).first().copied().unwrap_or(0)
    }
    pub fn u16(&mut self) -> u16 {
        let mut b = [0u8; 2];
        let s = self.bytes(2);
        b[..s.len()].copy_from_slice(s);
        u16::from_le_bytes(b)
    }
    pub fn u32(&mut self) -> u32 {
        let mut b = [0u8; 4];
        let s = self.bytes(4);
        b[..s.len()].copy_from_slice(s);
        u32::from_le_bytes(b)
    }
    pub fn u64(&mut self) -> u64 {
        let mut b = [0u8; 8];
        let s = self.bytes(8);
        b[..s.len()].copy_from_slice(s);
        u64::from_le_bytes(b)
    }
    pub fn bool(&mut self) -> bool {
        self.u8() & 1 == 1
    }
    /// Any f32 bit pattern: NaN, infinities and subnormals included.
    pub fn f32_bits(&mut self) -> f32 {
        f32::from_bits(self.u32())
    }
    /// Mostly ordinary values in [-2, 2], sometimes (one byte in 8) a raw bit pattern.
    pub fn f32_mixed(&mut self) -> f32 {
        let tag = self.u8();
        if tag & 7 == 0 {
            self.f32_bits()
        } else {
            (self.u16() as f32 / 65535.0) * 4.0 - 2.0
        }
    }
}

pub use tmnet_lite::testing::reseal;

pub fn engine_opts() -> EngineOptions {
    EngineOptions { threads: 1, ..Default::default() }
}

/// The tiny model's architecture: `tmnet_lite::testing::tiny_config` (ResNet-18 of base width 1
/// at 32 px, latent 4, one hidden layer of 6 in every head, three stages, an embedded template)
/// with 200 samples.
pub fn tiny_config() -> ModelConfig {
    let mut cfg = tmnet_lite::testing::tiny_config(&Default::default());
    cfg.num_samples = 200;
    cfg
}

/// A complete model of a few KB. `value(name, i)` gives element `i` of tensor `name` (so a fuzz
/// input can make any head output NaN or infinite); the template is `template` (positions, faces),
/// stored as given (the engine validates it). Head weights are stored as `head_dtype` (int8 falls
/// back to f32 where the values cannot be quantized), everything else as f32.
pub fn tiny_model(value: &mut dyn FnMut(&str, usize) -> f32, template: (&[[f32; 3]], &[[u32; 3]]), head_dtype: DType) -> Vec<u8> {
    write_model(&tiny_config(), Some(template), &mut |s: &Slot| {
        let dtype = if matches!(s.kind, SlotKind::HeadWeight { .. }) { head_dtype } else { DType::F32 };
        Some(((0..s.numel()).map(|i| value(&s.name, i)).collect(), dtype))
    })
}

/// The seeded tiny model (weights from an LCG, icosphere level 1 as the template).
pub fn seeded_tiny_model(seed: u64, head_dtype: DType) -> Vec<u8> {
    let mut s = seed;
    let mut next = move |name: &str, _i: usize| {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let u = ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0;
        if name.ends_with(".bias") {
            u * 0.1
        } else {
            u
        }
    };
    let m = tmnet_lite::mesh::template::icosphere(1).unwrap();
    tiny_model(&mut next, (&m.positions, &m.faces), head_dtype)
}

/// Every index of `mesh` is in range (the property a corrupted model must never break).
pub fn assert_mesh_indices(mesh: &Mesh) {
    let n = mesh.positions.len();
    for f in &mesh.faces {
        assert!(f.iter().all(|&i| (i as usize) < n), "face {f:?} indexes past {n} vertices");
    }
}

/// The invariants of a finished reconstruction.
pub fn check_reconstruction(e: &Engine<'_>, r: &Reconstruction) {
    let (tv, tf) = e.template();
    assert_mesh_indices(&r.mesh);
    assert!(r.mesh.faces.len() <= tf.len());
    assert_eq!(r.template_positions.len(), tv.len());
    assert_eq!(r.face_stage.len(), tf.len());
    assert!(r.face_stage.iter().all(|&s| s <= 2));
    for s in &r.stages {
        assert_mesh_indices(&s.mesh);
    }
    let _ = tmnet_lite::mesh::obj::write(&r.mesh);
    let _ = tmnet_lite::mesh::ply::write_binary(&r.mesh);
}

/// Parse `bytes`; when the reader accepts them, check what a caller relies on, build an engine and
/// (when `run`) reconstruct from a latent with a small sample count.
pub fn exercise_weights(bytes: &[u8], run: Option<&ReconstructOptions>) -> bool {
    let Ok(w) = Weights::from_bytes(bytes) else {
        return false;
    };
    for t in w.tensors() {
        assert!(t.offset.checked_add(t.len).is_some_and(|e| e <= bytes.len()), "tensor '{}' outside the file", t.name);
        assert_eq!(t.offset % 64, 0);
        assert_eq!(Some(t.len), t.shape.iter().try_fold(t.dtype.size(), |a, &d| a.checked_mul(d)));
        let v = w.get(&t.name).expect("a listed tensor is found");
        assert_eq!(v.bytes.len(), t.len);
        let _ = w.f32(&t.name, &t.shape);
        let _ = v.to_u32();
    }
    let Ok(e) = Engine::new(w, engine_opts()) else {
        return true;
    };
    let (tv, tf) = e.template();
    assert!(tf.iter().flatten().all(|&i| (i as usize) < tv.len()), "template index out of range");
    if let Some(opts) = run {
        let z = vec![0.25f32; e.config().latent];
        if let Ok(r) = e.reconstruct_latent(&z, opts) {
            check_reconstruction(&e, &r);
        }
    }
    true
}
