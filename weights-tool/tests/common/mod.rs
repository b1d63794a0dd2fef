//! Shared test helpers: fixture paths, a tiny test-only pickle / torch-file writer, and reference
//! per-point layers.
#![allow(dead_code)]

use std::path::PathBuf;

use tmnet_lite::Weights;

pub fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

pub fn read_fixture(name: &str) -> Vec<u8> {
    std::fs::read(fixture(name)).unwrap_or_else(|e| panic!("fixture {name}: {e} (regenerate with tests/gen_fixtures.py)"))
}

pub fn expected() -> serde_json::Value {
    serde_json::from_slice(&read_fixture("expected.json")).unwrap()
}

/// The shared folder: $TMNET_SHARED, `<repo>/../shared`, or /work/shared.
pub fn shared_dir() -> Option<PathBuf> {
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let cands = [std::env::var_os("TMNET_SHARED").map(PathBuf::from), Some(repo.join("../shared")), Some(PathBuf::from("/work/shared"))];
    cands.into_iter().flatten().find(|p| p.join("data/checkpoints").is_dir())
}

/// A test-only pickle writer (protocol 2), enough to build state dicts by hand.
#[derive(Default)]
pub struct P(pub Vec<u8>);

impl P {
    pub fn proto(&mut self) -> &mut Self {
        self.0.extend_from_slice(&[0x80, 2]);
        self
    }
    pub fn global(&mut self, m: &str, n: &str) -> &mut Self {
        self.0.push(b'c');
        self.0.extend_from_slice(m.as_bytes());
        self.0.push(b'\n');
        self.0.extend_from_slice(n.as_bytes());
        self.0.push(b'\n');
        self
    }
    pub fn mark(&mut self) -> &mut Self {
        self.0.push(b'(');
        self
    }
    pub fn s(&mut self, s: &str) -> &mut Self {
        self.0.push(b'X');
        self.0.extend_from_slice(&(s.len() as u32).to_le_bytes());
        self.0.extend_from_slice(s.as_bytes());
        self
    }
    pub fn int(&mut self, v: i64) -> &mut Self {
        if (0..256).contains(&v) {
            self.0.extend_from_slice(&[b'K', v as u8]);
        } else {
            self.0.push(b'J');
            self.0.extend_from_slice(&(v as i32).to_le_bytes());
        }
        self
    }
    pub fn op(&mut self, b: u8) -> &mut Self {
        self.0.push(b);
        self
    }
    pub fn raw(&mut self, b: &[u8]) -> &mut Self {
        self.0.extend_from_slice(b);
        self
    }
    pub fn tuple_of_ints(&mut self, v: &[usize]) -> &mut Self {
        self.mark();
        for &x in v {
            self.int(x as i64);
        }
        self.op(b't')
    }
    #[allow(clippy::too_many_arguments)]
    /// `_rebuild_tensor_v2(persistent_id(('storage', torch.<ty>, key, 'cuda:0', numel)), offset, size, stride, False, OrderedDict())`.
    pub fn tensor(&mut self, ty: &str, key: &str, numel: usize, offset: usize, size: &[usize], stride: &[usize], legacy: bool) -> &mut Self {
        self.global("torch._utils", "_rebuild_tensor_v2").mark();
        self.mark().s("storage").global("torch", ty).s(key).s("cuda:0").int(numel as i64);
        if legacy {
            self.op(b'N');
        }
        self.op(b't').op(b'Q');
        self.int(offset as i64).tuple_of_ints(size).tuple_of_ints(stride).op(0x89);
        self.global("collections", "OrderedDict").op(b')').op(b'R');
        self.op(b't').op(b'R')
    }
    pub fn stop(&mut self) -> Vec<u8> {
        self.0.push(b'.');
        std::mem::take(&mut self.0)
    }
}

/// One hand-made tensor: (name, storage type, shape, little-endian bytes).
pub struct T<'a> {
    pub name: &'a str,
    pub ty: &'a str,
    pub shape: Vec<usize>,
    pub data: Vec<u8>,
}

fn strides(shape: &[usize]) -> Vec<usize> {
    let mut s = vec![1; shape.len()];
    for i in (0..shape.len().saturating_sub(1)).rev() {
        s[i] = s[i + 1] * shape[i + 1];
    }
    s
}

fn elsize(ty: &str) -> usize {
    match ty {
        "LongStorage" | "DoubleStorage" => 8,
        "HalfStorage" | "BFloat16Storage" => 2,
        "ByteStorage" | "BoolStorage" | "CharStorage" => 1,
        _ => 4,
    }
}

/// The state_dict pickle (an OrderedDict of tensors, storage key = index).
pub fn state_dict_pickle(ts: &[T], legacy: bool) -> Vec<u8> {
    let mut p = P::default();
    p.proto().global("collections", "OrderedDict").op(b')').op(b'R').mark();
    for (i, t) in ts.iter().enumerate() {
        let numel = t.data.len() / elsize(t.ty);
        p.s(t.name).tensor(t.ty, &i.to_string(), numel, 0, &t.shape, &strides(&t.shape), legacy);
    }
    p.op(b'u');
    // BUILD with {'_metadata': {}} as a module's state_dict has.
    p.op(b'}').s("_metadata").op(b'}').op(b's').op(b'b');
    p.stop()
}

/// A legacy torch.save file of `ts`.
pub fn legacy_file(ts: &[T]) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend(P::default().proto().raw(&[0x8a, 10]).raw(&0x1950a86a20f9469cfc6cu128.to_le_bytes()[..10]).stop());
    out.extend(P::default().proto().raw(b"M").raw(&1001u16.to_le_bytes()).stop());
    out.extend(P::default().proto().op(b'}').s("little_endian").op(0x88).op(b's').stop());
    out.extend(state_dict_pickle(ts, true));
    let mut keys = P::default();
    keys.proto().op(b']').mark();
    for i in 0..ts.len() {
        keys.s(&i.to_string());
    }
    keys.op(b'e');
    out.extend(keys.stop());
    for t in ts {
        out.extend_from_slice(&((t.data.len() / elsize(t.ty)) as i64).to_le_bytes());
        out.extend_from_slice(&t.data);
    }
    out
}

/// A zip torch.save file of `ts`.
pub fn zip_file(ts: &[T]) -> Vec<u8> {
    let pkl = state_dict_pickle(ts, false);
    let mut members: Vec<(String, Vec<u8>)> = vec![("archive/data.pkl".into(), pkl), ("archive/byteorder".into(), b"little".to_vec())];
    for (i, t) in ts.iter().enumerate() {
        members.push((format!("archive/data/{i}"), t.data.clone()));
    }
    members.push(("archive/version".into(), b"3\n".to_vec()));
    let refs: Vec<(&str, &[u8])> = members.iter().map(|(n, d)| (n.as_str(), d.as_slice())).collect();
    tmnet_lite_weights::zip::write_stored(&refs)
}

pub fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Per-point dense layer with the compact weights: y = W x + b.
pub fn dense(w: &Weights, name: &str, x: &[f32]) -> Vec<f32> {
    let info = w.tensors().iter().find(|t| t.name == format!("{name}.weight")).unwrap_or_else(|| panic!("{name}.weight missing")).clone();
    let (o, i) = (info.shape[0], info.shape[1..].iter().product::<usize>());
    assert_eq!(i, x.len(), "{name}: input width");
    let wt = w.f32(&format!("{name}.weight"), &info.shape).unwrap();
    let b = w.f32(&format!("{name}.bias"), &[o]).unwrap();
    (0..o).map(|r| (0..i).map(|c| wt[r * i + c] as f64 * x[c] as f64).sum::<f64>() as f32 + b[r]).collect()
}

pub fn relu(v: Vec<f32>) -> Vec<f32> {
    v.into_iter().map(|x| x.max(0.0)).collect()
}

/// A compact head (3 hidden layers + output) on one point, with its activation.
pub fn head(w: &Weights, canon: &str, x: &[f32]) -> Vec<f32> {
    let mut y = x.to_vec();
    for l in 1..=3 {
        y = relu(dense(w, &format!("{canon}.l{l}"), &y));
    }
    let y = dense(w, &format!("{canon}.l4"), &y);
    if canon.starts_with("estimate") {
        y.into_iter().map(|v| 1.0 / (1.0 + (-v).exp())).collect()
    } else {
        y.into_iter().map(|v| v.tanh()).collect()
    }
}

pub fn close(a: &[f32], b: &[f64], tol: f64, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: length");
    for (i, (&x, &y)) in a.iter().zip(b).enumerate() {
        assert!((x as f64 - y).abs() <= tol * (1.0 + y.abs()), "{what}[{i}]: got {x}, PyTorch {y}");
    }
}

pub fn json_f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}
