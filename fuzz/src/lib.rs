//! Helpers shared by the fuzz targets: a cursor over the fuzz input, a tiny complete model whose
//! values the input can choose, re-sealing of edited weights files, and the invariants every
//! accepted file, image and mesh must satisfy.

use tmnet_lite::config::{names, TemplateKind};
use tmnet_lite::format::{checksum64, HEADER_LEN};
use tmnet_lite::{DType, Engine, EngineOptions, Mesh, ModelConfig, ReconstructOptions, Reconstruction, Weights, WeightsWriter};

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

/// Recompute the checksum of an edited file so that only the structural checks can reject it.
pub fn reseal(b: &mut [u8]) {
    if b.len() >= HEADER_LEN {
        let s = checksum64(&b[HEADER_LEN..]);
        b[56..64].copy_from_slice(&s.to_le_bytes());
    }
}

pub fn engine_opts() -> EngineOptions {
    EngineOptions { threads: 1, ..Default::default() }
}

/// The tiny model's architecture: ResNet-18 of base width 1 at 32 px, latent 4, one hidden layer of
/// 6 in every head, three stages, an embedded template.
pub fn tiny_config() -> ModelConfig {
    let mut cfg = ModelConfig::authors_svr();
    cfg.input_size = 32;
    cfg.latent = 4;
    cfg.encoder_width = 1;
    cfg.head_widths = vec![6];
    cfg.num_samples = 200;
    cfg.tau = [0.5, 0.3];
    cfg.template = TemplateKind::Embedded;
    cfg
}

/// A complete model of a few KB. `value(name, i)` gives element `i` of tensor `name` (so a fuzz
/// input can make any head output NaN or infinite); the template is `template` (positions, faces),
/// stored as given (the engine validates it).
pub fn tiny_model(value: &mut dyn FnMut(&str, usize) -> f32, template: (&[[f32; 3]], &[[u32; 3]]), head_dtype: DType) -> Vec<u8> {
    let cfg = tiny_config();
    let mut w = WeightsWriter::new();
    w.meta_all(&cfg.to_metadata());
    let mut put = |w: &mut WeightsWriter, name: &str, shape: &[usize], dtype: DType| {
        let n: usize = shape.iter().product();
        let v: Vec<f32> = (0..n).map(|i| value(name, i)).collect();
        if dtype == DType::I8 {
            // Non-finite values cannot be quantized: fall back to f32.
            if w.i8_per_channel(name, shape, &v).is_err() {
                w.f32(name, shape, &v, DType::F32).unwrap();
            }
        } else {
            w.f32(name, shape, &v, dtype).unwrap();
        }
    };
    let c = cfg.encoder_width;
    let mut conv = |w: &mut WeightsWriter, name: &str, o: usize, i: usize, k: usize| {
        put(w, &format!("{name}.weight"), &[o, i, k, k], DType::F32);
        put(w, &format!("{name}.bias"), &[o], DType::F32);
    };
    conv(&mut w, "encoder.conv1", c, 3, 7);
    let mut cin = c;
    for (l, width) in [c, 2 * c, 4 * c, 8 * c].into_iter().enumerate() {
        for b in 0..2 {
            let i = if b == 0 { cin } else { width };
            conv(&mut w, &format!("encoder.layer{}.{b}.conv1", l + 1), width, i, 3);
            conv(&mut w, &format!("encoder.layer{}.{b}.conv2", l + 1), width, width, 3);
            if b == 0 && l > 0 {
                conv(&mut w, &format!("encoder.layer{}.0.downsample", l + 1), width, i, 1);
            }
        }
        cin = width;
    }
    put(&mut w, "encoder.fc.weight", &[cfg.latent, 8 * c], DType::F32);
    put(&mut w, "encoder.fc.bias", &[cfg.latent], DType::F32);
    for (h, head) in names::HEADS.iter().enumerate() {
        let mut dims = vec![3 + cfg.latent];
        dims.extend(&cfg.head_widths);
        dims.push(names::HEAD_OUT[h]);
        for l in 0..dims.len() - 1 {
            put(&mut w, &names::head_weight(head, l + 1), &[dims[l + 1], dims[l]], head_dtype);
            put(&mut w, &names::head_bias(head, l + 1), &[dims[l + 1]], DType::F32);
        }
    }
    let (tv, tf) = template;
    let v: Vec<f32> = tv.iter().flatten().copied().collect();
    let f: Vec<u32> = tf.iter().flatten().copied().collect();
    w.f32("template.vertices", &[tv.len(), 3], &v, DType::F32).unwrap();
    w.u32("template.faces", &[tf.len(), 3], &f).unwrap();
    w.to_bytes()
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
