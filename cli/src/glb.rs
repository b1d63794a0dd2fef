//! Binary glTF 2.0 (`.glb`) through the `gltf` crate: one mesh, one indexed triangle primitive with
//! POSITION and NORMAL (area-weighted vertex normals), one node, one scene.

use gltf::json::{self, validation::Checked::Valid, validation::USize64};
use tmnet_lite::mesh::Mesh;

/// Area-weighted vertex normals (unit length; +Z for vertices no face uses).
pub fn vertex_normals(mesh: &Mesh) -> Vec<[f32; 3]> {
    let mut n = vec![[0f64; 3]; mesh.positions.len()];
    for f in &mesh.faces {
        let [a, b, c] = f.map(|i| mesh.positions[i as usize].map(|v| v as f64));
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let cr = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
        for &i in f {
            for k in 0..3 {
                n[i as usize][k] += cr[k];
            }
        }
    }
    n.iter()
        .map(|v| {
            let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            if l > 1e-30 {
                [(v[0] / l) as f32, (v[1] / l) as f32, (v[2] / l) as f32]
            } else {
                [0.0, 0.0, 1.0]
            }
        })
        .collect()
}

/// The mesh as GLB bytes.
pub fn write(mesh: &Mesh) -> anyhow::Result<Vec<u8>> {
    mesh.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
    let nv = mesh.positions.len();
    let normals = vertex_normals(mesh);
    let mut bin: Vec<u8> = Vec::with_capacity(nv * 24 + mesh.faces.len() * 12);
    let mut min = [f32::INFINITY; 3];
    let mut max = [f32::NEG_INFINITY; 3];
    for p in &mesh.positions {
        for k in 0..3 {
            min[k] = min[k].min(p[k]);
            max[k] = max[k].max(p[k]);
            bin.extend_from_slice(&p[k].to_le_bytes());
        }
    }
    if nv == 0 {
        min = [0.0; 3];
        max = [0.0; 3];
    }
    let normals_off = bin.len();
    for n in &normals {
        for v in n {
            bin.extend_from_slice(&v.to_le_bytes());
        }
    }
    let index_off = bin.len();
    for f in &mesh.faces {
        for i in f {
            bin.extend_from_slice(&i.to_le_bytes());
        }
    }
    let index_len = bin.len() - index_off;
    while bin.len() & 3 != 0 {
        bin.push(0);
    }

    let mut root = json::Root { asset: json::Asset { generator: Some(format!("tmnet-lite {}", env!("CARGO_PKG_VERSION"))), ..Default::default() }, ..Default::default() };
    if mesh.faces.is_empty() {
        // glTF forbids empty accessors: an empty result is a scene with one node and no mesh.
        let node = root.push(json::Node { name: Some("tmnet-lite (empty)".into()), ..Default::default() });
        let scene = root.push(json::Scene { extensions: Default::default(), extras: Default::default(), name: None, nodes: vec![node] });
        root.scene = Some(scene);
        let glb = gltf::binary::Glb {
            header: gltf::binary::Header { magic: *b"glTF", version: 2, length: 0 },
            json: std::borrow::Cow::Owned(json::serialize::to_vec(&root)?),
            bin: None,
        };
        return Ok(glb.to_vec()?);
    }
    let buffer = root.push(json::Buffer { byte_length: USize64::from(bin.len()), name: None, uri: None, extensions: Default::default(), extras: Default::default() });
    let view = |root: &mut json::Root, off: usize, len: usize, stride: Option<usize>, target: json::buffer::Target| {
        root.push(json::buffer::View {
            buffer,
            byte_length: USize64::from(len),
            byte_offset: Some(USize64::from(off)),
            byte_stride: stride.map(json::buffer::Stride),
            name: None,
            target: Some(Valid(target)),
            extensions: Default::default(),
            extras: Default::default(),
        })
    };
    let accessor = |root: &mut json::Root, view, count: usize, ct, ty, min: Option<json::Value>, max: Option<json::Value>| {
        root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: Some(USize64(0)),
            count: USize64::from(count),
            component_type: Valid(json::accessor::GenericComponentType(ct)),
            extensions: Default::default(),
            extras: Default::default(),
            type_: Valid(ty),
            min,
            max,
            name: None,
            normalized: false,
            sparse: None,
        })
    };
    use json::accessor::{ComponentType, Type};
    use json::buffer::Target;
    let pos_view = view(&mut root, 0, nv * 12, Some(12), Target::ArrayBuffer);
    let nrm_view = view(&mut root, normals_off, nv * 12, Some(12), Target::ArrayBuffer);
    let idx_view = view(&mut root, index_off, index_len, None, Target::ElementArrayBuffer);
    let pos = accessor(&mut root, pos_view, nv, ComponentType::F32, Type::Vec3, Some(json::Value::from(min.to_vec())), Some(json::Value::from(max.to_vec())));
    let nrm = accessor(&mut root, nrm_view, nv, ComponentType::F32, Type::Vec3, None, None);
    let idx = accessor(&mut root, idx_view, mesh.faces.len() * 3, ComponentType::U32, Type::Scalar, None, None);
    let mut attributes = std::collections::BTreeMap::new();
    attributes.insert(Valid(json::mesh::Semantic::Positions), pos);
    attributes.insert(Valid(json::mesh::Semantic::Normals), nrm);
    let primitive = json::mesh::Primitive {
        attributes,
        extensions: Default::default(),
        extras: Default::default(),
        indices: Some(idx),
        material: None,
        mode: Valid(json::mesh::Mode::Triangles),
        targets: None,
    };
    let m = root.push(json::Mesh { extensions: Default::default(), extras: Default::default(), name: Some("tmnet-lite".into()), primitives: vec![primitive], weights: None });
    let node = root.push(json::Node { mesh: Some(m), ..Default::default() });
    let scene = root.push(json::Scene { extensions: Default::default(), extras: Default::default(), name: None, nodes: vec![node] });
    root.scene = Some(scene);
    let json_bytes = json::serialize::to_vec(&root)?;
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header { magic: *b"glTF", version: 2, length: 0 },
        json: std::borrow::Cow::Owned(json_bytes),
        bin: Some(std::borrow::Cow::Owned(bin)),
    };
    Ok(glb.to_vec()?)
}
