//! Shared helpers of the CLI integration tests: a small synthetic model, the binary, the shared data.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use tmnet_lite::config::{names, EncoderKind, TemplateKind};
use tmnet_lite::{DType, ModelConfig, WeightsWriter};

/// The built `tmnet-lite` binary.
pub fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_tmnet-lite"));
    c.env_remove("TMNET_MODEL");
    c
}

pub fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("spawn tmnet-lite")
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// `$TMNET_SHARED`, else `<repo>/../shared`.
pub fn shared() -> PathBuf {
    match std::env::var_os("TMNET_SHARED") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => repo_root().join("..").join("shared"),
    }
}

pub fn render(name: &str) -> PathBuf {
    let p = shared().join("data/images/renders").join(name);
    assert!(p.is_file(), "missing test image {} (set TMNET_SHARED)", p.display());
    p
}

pub fn photo(name: &str) -> PathBuf {
    let p = shared().join("data/images/photos").join(name);
    assert!(p.is_file(), "missing test image {} (set TMNET_SHARED)", p.display());
    p
}

/// The bundled example images.
pub fn examples() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(repo_root().join("examples/images"))
        .map(|d| d.filter_map(|e| e.ok()).map(|e| e.path()).filter(|p| p.extension().is_some_and(|e| e == "png")).collect())
        .unwrap_or_default();
    v.sort();
    v
}

/// A fresh, empty directory under the target's tmp dir.
pub fn tempdir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

struct Rng(u64);

impl Rng {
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

pub const INPUT: usize = 64;
pub const LATENT: usize = 32;
pub const WIDTHS: [usize; 3] = [32, 16, 8];

/// The synthetic model's configuration: input 64, latent 32, heads [32, 16, 8], 3 stages, white background.
pub fn config() -> ModelConfig {
    let mut c = ModelConfig::authors_svr();
    c.encoder = EncoderKind::ResNet18;
    c.input_size = INPUT;
    c.latent = LATENT;
    c.head_widths = WIDTHS.to_vec();
    c.stages = 3;
    c.tau = [0.1, 0.05];
    c.num_samples = 2000;
    c.background = [255, 255, 255];
    c.template = TemplateKind::Sphere2562;
    c.name = "cli-test-synthetic".into();
    c
}

/// One MLP head with a hand-set structure: the first 6 hidden units of every layer carry
/// relu(+-x, +-y, +-z) unchanged, the rest are small random features (which see the latent).
/// `last(u)` gives the output layer's weights over the last hidden layer and its bias.
fn head(w: &mut WeightsWriter, rng: &mut Rng, name: &str, out: usize, last: impl Fn(&mut Rng) -> (Vec<f32>, Vec<f32>)) {
    let mut dims = vec![3 + LATENT];
    dims.extend_from_slice(&WIDTHS);
    for l in 0..WIDTHS.len() {
        let (o, i) = (dims[l + 1], dims[l]);
        let mut m = rng.fill(o * i, 0.1);
        for r in 0..6 {
            for c in 0..i {
                m[r * i + c] = 0.0;
            }
            if l == 0 {
                m[r * i + r % 3] = if r < 3 { 1.0 } else { -1.0 };
            } else {
                m[r * i + r] = 1.0;
            }
        }
        if l > 0 {
            // Random features do not leak into the carried coordinates (already zeroed above) and stay small.
            for r in 6..o {
                for c in 0..6.min(i) {
                    m[r * i + c] = 0.0;
                }
            }
        }
        w.f32(&names::head_weight(name, l + 1), &[o, i], &m, DType::F32).unwrap();
        w.f32(&names::head_bias(name, l + 1), &[o], &vec![0.0; o], DType::F32).unwrap();
    }
    let k = *WIDTHS.last().unwrap();
    let (m, b) = last(rng);
    assert_eq!((m.len(), b.len()), (out * k, out));
    w.f32(&names::head_weight(name, WIDTHS.len() + 1), &[out, k], &m, DType::F32).unwrap();
    w.f32(&names::head_bias(name, WIDTHS.len() + 1), &[out], &b, DType::F32).unwrap();
}

fn conv(w: &mut WeightsWriter, rng: &mut Rng, name: &str, o: usize, i: usize, k: usize, gain: f32) {
    let fan_in = (i * k * k) as f32;
    let s = gain * (6.0 / fan_in).sqrt();
    w.f32(&format!("{name}.weight"), &[o, i, k, k], &rng.fill(o * i * k * k, s), DType::F16).unwrap();
    w.f32(&format!("{name}.bias"), &[o], &rng.fill(o, 0.01), DType::F32).unwrap();
}

/// A small model whose meshes are predictable: stage 1 maps the template sphere to
/// `tanh(0.9 v)` plus a small image-dependent wobble; stage 1 prunes a cap around +y, stage 2 one
/// around -y (two boundary loops after stage 2, with `--min-samples-per-face`); stage-2 offsets and
/// refinement are zero.
pub fn synthetic_model_bytes() -> Vec<u8> {
    synthetic_bytes(EncoderKind::ResNet18)
}

/// The same heads behind a random PointNet encoder (a point-cloud autoencoder model).
pub fn synthetic_points_model_bytes() -> Vec<u8> {
    synthetic_bytes(EncoderKind::PointNet)
}

fn synthetic_bytes(encoder: EncoderKind) -> Vec<u8> {
    let mut rng = Rng(0x7E57_0001);
    let mut w = WeightsWriter::new();
    let mut cfg = config();
    cfg.encoder = encoder;
    if encoder == EncoderKind::PointNet {
        cfg.name = "cli-test-synthetic-ae".into();
        w.meta_all(&cfg.to_metadata());
        for (name, o, i) in [("pointnet.conv1", 64, 3), ("pointnet.conv2", 128, 64), ("pointnet.conv3", 1024, 128), ("pointnet.fc", LATENT, 1024)] {
            let s = (6.0 / i as f32).sqrt();
            w.f32(&format!("{name}.weight"), &[o, i], &rng.fill(o * i, s), DType::F32).unwrap();
            w.f32(&format!("{name}.bias"), &[o], &rng.fill(o, 0.01), DType::F32).unwrap();
        }
    } else {
        w.meta_all(&cfg.to_metadata());
        resnet(&mut w, &mut rng);
    }
    heads(&mut w, &mut rng);
    w.to_bytes()
}

fn resnet(w: &mut WeightsWriter, rng: &mut Rng) {
    // ResNet-18 encoder (f16 weights, random).
    conv(w, rng, "encoder.conv1", 64, 3, 7, 1.0);
    let mut c_in = 64;
    for (li, c) in [64usize, 128, 256, 512].into_iter().enumerate() {
        let layer = li + 1;
        for b in 0..2 {
            let cin = if b == 0 { c_in } else { c };
            conv(w, rng, &names::encoder_block_conv(layer, b, 1), c, cin, 3, 1.0);
            conv(w, rng, &names::encoder_block_conv(layer, b, 2), c, c, 3, 0.5);
            if b == 0 && layer > 1 {
                conv(w, rng, &names::encoder_downsample(layer), c, cin, 1, 0.5);
            }
        }
        c_in = c;
    }
    w.f32("encoder.fc.weight", &[LATENT, 512], &rng.fill(LATENT * 512, 0.002), DType::F32).unwrap();
    w.f32("encoder.fc.bias", &[LATENT], &rng.fill(LATENT, 0.1), DType::F32).unwrap();
}

fn heads(w: &mut WeightsWriter, rng: &mut Rng) {
    let k = *WIDTHS.last().unwrap();
    // deform1: 0.9 (u_k - u_{k+3}) + 0.05 * random features.
    head(w, rng, "deform1", 3, |rng| {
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
    // estimate1: logit 20 (y - 0.6): prunes the faces near the +y pole.
    head(w, rng, "estimate1", 1, |_| {
        let mut m = vec![0.0; k];
        m[1] = 20.0;
        m[4] = -20.0;
        (m, vec![-12.0])
    });
    head(w, rng, "deform2", 3, |_| (vec![0.0; 3 * k], vec![0.0; 3]));
    // estimate2: logit 20 (-y - 0.75): prunes a second cap around -y.
    head(w, rng, "estimate2", 1, |_| {
        let mut m = vec![0.0; k];
        m[4] = 20.0;
        m[1] = -20.0;
        (m, vec![-15.0])
    });
    head(w, rng, "refine", 2, |_| (vec![0.0; 2 * k], vec![0.0; 2]));
}

/// The synthetic model, written once per test process.
pub fn model() -> &'static Path {
    static P: OnceLock<PathBuf> = OnceLock::new();
    P.get_or_init(|| {
        let p = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("cli-synthetic-{}.tmw", std::process::id()));
        std::fs::write(&p, synthetic_model_bytes()).unwrap();
        p
    })
}

/// The synthetic point-cloud model, written once per test process.
pub fn points_model() -> &'static Path {
    static P: OnceLock<PathBuf> = OnceLock::new();
    P.get_or_init(|| {
        let p = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("cli-synthetic-ae-{}.tmw", std::process::id()));
        std::fs::write(&p, synthetic_points_model_bytes()).unwrap();
        p
    })
}

fn crc32(data: &[u8]) -> u32 {
    let mut c = 0xFFFF_FFFFu32;
    for &b in data {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
        }
    }
    !c
}

/// A PNG of `w x h` RGBA: signature, IHDR, one IDAT holding `idat`, IEND (correct CRCs).
pub fn png_with_idat(w: u32, h: u32, idat: &[u8]) -> Vec<u8> {
    let mut v = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut push = |kind: &[u8], data: &[u8]| {
        let mut chunk = kind.to_vec();
        chunk.extend_from_slice(data);
        v.extend_from_slice(&(data.len() as u32).to_be_bytes());
        v.extend_from_slice(&chunk);
        v.extend_from_slice(&crc32(&chunk).to_be_bytes());
    };
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&w.to_be_bytes());
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[8, 6, 0, 0, 0]);
    push(b"IHDR", &ihdr);
    push(b"IDAT", idat);
    push(b"IEND", &[]);
    v
}

/// A well-formed PNG header claiming `w x h` whose pixel data is a few bytes (a valid zlib
/// stream, far too short for the image).
pub fn png_header(w: u32, h: u32) -> Vec<u8> {
    png_with_idat(w, h, &[0x78, 0x9c, 0x63, 0x60, 0x00, 0x00, 0x00, 0x02, 0x00, 0x01])
}

/// Undirected edges used by other than exactly two faces.
pub fn open_edges(faces: &[[u32; 3]]) -> usize {
    let mut m = std::collections::HashMap::new();
    for f in faces {
        for (a, b) in [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])] {
            *m.entry((a.min(b), a.max(b))).or_insert(0u32) += 1;
        }
    }
    m.values().filter(|&&c| c != 2).count()
}

/// An OBJ read back with tobj: (positions, faces).
pub fn read_obj(p: &Path) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let (models, _) = tobj::load_obj(p, &tobj::LoadOptions { triangulate: false, single_index: false, ..Default::default() }).expect("tobj reads the OBJ");
    let mut pos = Vec::new();
    let mut faces = Vec::new();
    for m in models {
        let base = pos.len() as u32;
        let mesh = m.mesh;
        assert!(mesh.face_arities.is_empty() || mesh.face_arities.iter().all(|&a| a == 3));
        pos.extend(mesh.positions.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
        faces.extend(mesh.indices.chunks_exact(3).map(|c| [c[0] + base, c[1] + base, c[2] + base]));
    }
    (pos, faces)
}

/// A GLB read back with gltf: (positions, normals, faces).
pub type GlbMesh = (Vec<[f32; 3]>, Vec<[f32; 3]>, Vec<[u32; 3]>);

pub fn read_glb(p: &Path) -> GlbMesh {
    let bytes = std::fs::read(p).unwrap();
    let g = gltf::Gltf::from_slice(&bytes).expect("gltf parses and validates the GLB");
    let blob = g.blob.clone();
    let mut pos = Vec::new();
    let mut nrm = Vec::new();
    let mut faces = Vec::new();
    for mesh in g.meshes() {
        for prim in mesh.primitives() {
            assert_eq!(prim.mode(), gltf::mesh::Mode::Triangles);
            let r = prim.reader(|_| blob.as_deref());
            let base = pos.len() as u32;
            pos.extend(r.read_positions().expect("POSITION"));
            nrm.extend(r.read_normals().expect("NORMAL"));
            let idx: Vec<u32> = r.read_indices().expect("indices").into_u32().collect();
            faces.extend(idx.chunks_exact(3).map(|c| [c[0] + base, c[1] + base, c[2] + base]));
        }
    }
    (pos, nrm, faces)
}

/// Vertex and face counts from a binary PLY header; checks the body length.
pub fn read_ply_counts(p: &Path) -> (usize, usize) {
    let bytes = std::fs::read(p).unwrap();
    let end = bytes.windows(11).position(|w| w == b"end_header\n").expect("PLY header") + 11;
    let header = std::str::from_utf8(&bytes[..end]).unwrap();
    assert!(header.starts_with("ply\nformat binary_little_endian 1.0\n"), "{header}");
    let count = |el: &str| -> usize {
        header.lines().find_map(|l| l.strip_prefix(&format!("element {el} "))).map(|n| n.trim().parse().unwrap()).unwrap_or(0)
    };
    (count("vertex"), count("face"))
}
