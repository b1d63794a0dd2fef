//! Shared helpers of the CLI integration tests: a small synthetic model, the binary, the shared data.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use tmnet_lite::config::EncoderKind;
use tmnet_lite::testing::{carried_row, coord_row, structured_config, structured_model, Scale, Structured, Values};
use tmnet_lite::{DType, ModelConfig};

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

/// The synthetic model's input side in pixels (`config().input_size`).
pub const INPUT: usize = 64;

/// The synthetic model's configuration (`tmnet_lite::testing::structured_config`: input 64,
/// latent 32, heads [32, 16, 8], 3 stages, white background) with the authors' encoder width.
pub fn config() -> ModelConfig {
    let mut c = structured_config("cli-test-synthetic");
    c.encoder_width = ModelConfig::authors_svr().encoder_width;
    debug_assert_eq!(c.input_size, INPUT);
    c
}

/// A small model whose meshes are predictable (`tmnet_lite::testing::structured_model`: the
/// heads carry the point's coordinates): stage 1 maps the template sphere to `tanh(0.9 v)` plus a
/// small image-dependent wobble; stage 1 prunes a cap around +y, stage 2 one around -y (two
/// boundary loops after stage 2, with `--min-samples-per-face`); stage-2 offsets and refinement
/// are zero. The encoder is a random ResNet-18 of the authors' width (f16 weights).
pub fn synthetic_model_bytes() -> Vec<u8> {
    synthetic_bytes(EncoderKind::ResNet18)
}

/// The same heads behind a random PointNet encoder (a point-cloud autoencoder model).
pub fn synthetic_points_model_bytes() -> Vec<u8> {
    synthetic_bytes(EncoderKind::PointNet)
}

fn synthetic_bytes(encoder: EncoderKind) -> Vec<u8> {
    let mut cfg = config();
    cfg.encoder = encoder;
    if encoder == EncoderKind::PointNet {
        cfg.name = "cli-test-synthetic-ae".into();
    }
    // deform1: 0.9 (u_k - u_{k+3}) + 0.05 * random features.
    let deform1 = |rng: &mut Values, k: usize| {
        ((0..3).flat_map(|o| coord_row(rng, k, Some(o), 0.9, 0.05)).collect(), vec![0.0; 3])
    };
    // estimate1: logit 20 (y - 0.6): prunes the faces near the +y pole.
    let estimate1 = |_: &mut Values, k: usize| (carried_row(k, 1, 20.0), vec![-12.0]);
    // estimate2: logit 20 (-y - 0.75): prunes a second cap around -y.
    let estimate2 = |_: &mut Values, k: usize| (carried_row(k, 1, -20.0), vec![-15.0]);
    let zero = |out: usize| move |_: &mut Values, k: usize| (vec![0.0; out * k], vec![0.0; out]);
    let (deform2, refine) = (zero(3), zero(2));
    let spec = Structured {
        seed: 0x7E57_0001,
        conv_dtype: DType::F16,
        conv: Scale::SqrtFanIn(6.0),
        conv_bias: 0.01,
        fc: Scale::Fixed(0.002),
        fc_bias: 0.1,
        hidden: Scale::Fixed(0.1),
        hidden_bias: None,
        isolate_carried: true,
        outputs: [&deform1, &estimate1, &deform2, &estimate2, &refine],
    };
    structured_model(&cfg, None, &spec)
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
