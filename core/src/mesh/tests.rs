extern crate std;

use alloc::string::String;
use alloc::vec;
use alloc::vec::Vec;

use super::template::{self, icosphere, sphere2562, unit_square, Template};
use super::{obj, ply, Mesh};
use crate::ErrorKind;

/// Minimal SHA-256 (FIPS 180-4) for checking the embedded template against the spec's hashes.
fn sha256(data: &[u8]) -> [u8; 32] {
    const K: [u32; 64] = [
        0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4, 0xab1c5ed5, 0xd807aa98,
        0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe, 0x9bdc06a7, 0xc19bf174, 0xe49b69c1, 0xefbe4786,
        0x0fc19dc6, 0x240ca1cc, 0x2de92c6f, 0x4a7484aa, 0x5cb0a9dc, 0x76f988da, 0x983e5152, 0xa831c66d, 0xb00327c8,
        0xbf597fc7, 0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967, 0x27b70a85, 0x2e1b2138, 0x4d2c6dfc, 0x53380d13,
        0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85, 0xa2bfe8a1, 0xa81a664b, 0xc24b8b70, 0xc76c51a3, 0xd192e819,
        0xd6990624, 0xf40e3585, 0x106aa070, 0x19a4c116, 0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a,
        0x5b9cca4f, 0x682e6ff3, 0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7,
        0xc67178f2,
    ];
    let mut h: [u32; 8] = [
        0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a, 0x510e527f, 0x9b05688c, 0x1f83d9ab, 0x5be0cd19,
    ];
    let mut msg = data.to_vec();
    msg.push(0x80);
    while msg.len() % 64 != 56 {
        msg.push(0);
    }
    msg.extend_from_slice(&((data.len() as u64) * 8).to_be_bytes());
    for block in msg.chunks_exact(64) {
        let mut w = [0u32; 64];
        for i in 0..16 {
            w[i] = u32::from_be_bytes([block[4 * i], block[4 * i + 1], block[4 * i + 2], block[4 * i + 3]]);
        }
        for i in 16..64 {
            let s0 = w[i - 15].rotate_right(7) ^ w[i - 15].rotate_right(18) ^ (w[i - 15] >> 3);
            let s1 = w[i - 2].rotate_right(17) ^ w[i - 2].rotate_right(19) ^ (w[i - 2] >> 10);
            w[i] = w[i - 16].wrapping_add(s0).wrapping_add(w[i - 7]).wrapping_add(s1);
        }
        let mut v = h;
        for i in 0..64 {
            let s1 = v[4].rotate_right(6) ^ v[4].rotate_right(11) ^ v[4].rotate_right(25);
            let ch = (v[4] & v[5]) ^ (!v[4] & v[6]);
            let t1 = v[7]
                .wrapping_add(s1)
                .wrapping_add(ch)
                .wrapping_add(K[i])
                .wrapping_add(w[i]);
            let s0 = v[0].rotate_right(2) ^ v[0].rotate_right(13) ^ v[0].rotate_right(22);
            let maj = (v[0] & v[1]) ^ (v[0] & v[2]) ^ (v[1] & v[2]);
            let t2 = s0.wrapping_add(maj);
            v = [
                t1.wrapping_add(t2),
                v[0],
                v[1],
                v[2],
                v[3].wrapping_add(t1),
                v[4],
                v[5],
                v[6],
            ];
        }
        for i in 0..8 {
            h[i] = h[i].wrapping_add(v[i]);
        }
    }
    let mut out = [0u8; 32];
    for i in 0..8 {
        out[4 * i..4 * i + 4].copy_from_slice(&h[i].to_be_bytes());
    }
    out
}

fn hex(b: &[u8]) -> String {
    use core::fmt::Write;
    let mut s = String::new();
    for x in b {
        let _ = write!(s, "{x:02x}");
    }
    s
}

#[test]
fn sha256_self_test() {
    assert_eq!(
        hex(&sha256(b"")),
        "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
    );
    assert_eq!(
        hex(&sha256(b"abc")),
        "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    );
}

#[test]
fn sphere2562_matches_spec_hashes() {
    let m = sphere2562();
    assert_eq!(m.positions.len(), template::SPHERE2562_VERTICES);
    assert_eq!(m.faces.len(), template::SPHERE2562_FACES);
    let vbytes: Vec<u8> = m
        .positions
        .iter()
        .flat_map(|p| p.iter().flat_map(|c| c.to_le_bytes()))
        .collect();
    let fbytes: Vec<u8> = m
        .faces
        .iter()
        .flat_map(|f| f.iter().flat_map(|&i| (i as i32).to_le_bytes()))
        .collect();
    let hv = hex(&sha256(&vbytes));
    let hf = hex(&sha256(&fbytes));
    // tmnet-official-code.md section 3: v as float32-LE `67e89391…dcc16`, f as int32-LE `2a7ded4a…926aa`.
    // (The spec's vertex suffix has two characters swapped: the hash of the authors' arrays, recomputed
    // from sphere2562.obj with numpy, ends in `cdc16`.)
    assert!(hv.starts_with("67e89391") && hv.ends_with("cdc16"), "{hv}");
    assert!(hf.starts_with("2a7ded4a") && hf.ends_with("926aa"), "{hf}");
    assert_eq!(hv, "67e89391e9859354cec41e3343cc951702c7117294dcea44f5836af6e99cdc16");
    assert_eq!(hf, "2a7ded4a2aebfad466807b9bb1f9761525928ed10ae4dcb12b7d38d9111926aa");
    m.validate().unwrap();
    // spec facts: first vertex (-1, φ, 0)/|.|, |v| = 1, 7680 manifold edges, χ = 2, closed
    let phi = (1.0 + 5f64.sqrt()) / 2.0;
    let l = (1.0 + phi * phi).sqrt();
    assert_eq!(m.positions[0], [(-1.0 / l) as f32, (phi / l) as f32, 0.0]);
    assert!(m
        .positions
        .iter()
        .all(|p| ((p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 1.0).abs() < 1e-6));
    assert_eq!(m.edge_count(), 7680);
    assert_eq!(m.euler_characteristic(), 2);
    assert_eq!(m.boundary_loop_count(), 0);
    assert_eq!(m.faces[0], [0, 642, 644]);
    assert!(m.faces.iter().flatten().all(|&i| i < 2562));
}

/// If the authors' OBJ export is available (TMNET_SPHERE_OBJ or the shared reference path), the
/// embedded arrays equal it exactly (f64 values rounded to f32, 1-based faces).
#[test]
fn sphere2562_equals_obj_if_present() {
    let path = std::env::var("TMNET_SPHERE_OBJ").unwrap_or_else(|_| "/work/shared/reference/sphere2562.obj".into());
    let Ok(text) = std::fs::read_to_string(&path) else {
        std::println!("sphere2562.obj not found at {path}: skipped (hash test covers it)");
        return;
    };
    let mut v = Vec::new();
    let mut f = Vec::new();
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f32> = it.map(|x| x.parse::<f64>().unwrap() as f32).collect();
                v.push([c[0], c[1], c[2]]);
            }
            Some("f") => {
                let c: Vec<u32> = it.map(|x| x.parse::<u32>().unwrap() - 1).collect();
                f.push([c[0], c[1], c[2]]);
            }
            _ => {}
        }
    }
    let m = sphere2562();
    assert_eq!(m.positions, v);
    assert_eq!(m.faces, f);
    std::println!("sphere2562 == {path} (2562 v, 5120 f)");
}

#[test]
fn icosphere_level4_is_the_authors_sphere() {
    let ours = icosphere(4).unwrap();
    let theirs = sphere2562();
    // Up to vertex reordering: match vertices by exact coordinates, map our faces, compare.
    let key = |p: &[f32; 3]| (p[0].to_bits(), p[1].to_bits(), p[2].to_bits());
    let mut t: Vec<((u32, u32, u32), u32)> = theirs
        .positions
        .iter()
        .enumerate()
        .map(|(i, p)| (key(p), i as u32))
        .collect();
    t.sort_unstable();
    assert!(t.windows(2).all(|w| w[0].0 != w[1].0), "template vertices are distinct");
    let perm: Vec<u32> = ours
        .positions
        .iter()
        .map(|p| t[t.binary_search_by(|e| e.0.cmp(&key(p))).expect("same vertex set")].1)
        .collect();
    assert_eq!(ours.positions.len(), theirs.positions.len());
    let mapped: Vec<[u32; 3]> = ours.faces.iter().map(|f| f.map(|i| perm[i as usize])).collect();
    assert_eq!(
        mapped, theirs.faces,
        "same faces (same order, same corner order) under the permutation"
    );
    // ...and the permutation is in fact the identity: bit-identical arrays.
    assert!(perm.iter().enumerate().all(|(i, &p)| i as u32 == p));
    assert_eq!(ours, theirs);
}

#[test]
fn icosphere_levels() {
    for level in 0..=5u32 {
        let m = icosphere(level).unwrap();
        let nf = 20usize << (2 * level);
        assert_eq!(m.faces.len(), nf);
        assert_eq!(m.positions.len(), nf / 2 + 2);
        assert_eq!(m.edge_count(), nf * 3 / 2);
        assert_eq!(m.euler_characteristic(), 2);
        assert_eq!(m.boundary_loop_count(), 0);
        m.validate().unwrap();
        // outward: (b - a) x (c - a) . a > 0
        for f in &m.faces {
            let [a, b, c] = f.map(|i| m.positions[i as usize]);
            let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let n = [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ];
            assert!(n[0] * a[0] + n[1] * a[1] + n[2] * a[2] > 0.0);
        }
    }
    assert_eq!(
        icosphere(template::MAX_ICOSPHERE_LEVEL + 1).unwrap_err().kind(),
        ErrorKind::InvalidOptions
    );
}

#[test]
fn unit_square_grid() {
    let g = unit_square(4).unwrap();
    assert_eq!(g.positions.len(), 16);
    assert_eq!(g.faces.len(), 18);
    assert_eq!(g.positions[0], [0.0, 0.0, 0.0]);
    assert_eq!(g.positions[15], [1.0, 1.0, 0.0]);
    assert_eq!(g.positions[4], [1.0 / 3.0, 0.0, 0.0]);
    assert_eq!(g.euler_characteristic(), 1);
    assert_eq!(g.boundary_loop_count(), 1);
    g.validate().unwrap();
    for f in &g.faces {
        let [a, b, c] = f.map(|i| g.positions[i as usize]);
        let z = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        assert!(z > 0.0, "CCW, normal +z");
    }
    assert_eq!(unit_square(1).unwrap_err().kind(), ErrorKind::InvalidOptions);
    assert_eq!(
        unit_square(template::MAX_GRID_SIDE + 1).unwrap_err().kind(),
        ErrorKind::InvalidOptions
    );
}

#[test]
fn custom_template_checks() {
    let ok = template::custom(vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], vec![[0, 1, 2]]).unwrap();
    assert_eq!(ok.faces.len(), 1);
    let k = |r: crate::Result<Mesh>| r.unwrap_err().kind();
    assert_eq!(
        k(template::custom(vec![[0.0; 3]; 3], vec![[0, 1, 3]])),
        ErrorKind::DegenerateMesh
    );
    assert_eq!(
        k(template::custom(vec![[f32::NAN, 0.0, 0.0]; 3], vec![[0, 1, 2]])),
        ErrorKind::DegenerateMesh
    );
    assert_eq!(
        k(template::custom(vec![[0.0; 3]; 3], vec![])),
        ErrorKind::DegenerateMesh
    );
    assert_eq!(Template::Custom(ok.clone()).build().unwrap(), ok);
    assert_eq!(Template::Sphere2562.build().unwrap().faces.len(), 5120);
    assert_eq!(Template::Icosphere { level: 1 }.build().unwrap().positions.len(), 42);
    assert_eq!(Template::UnitSquare { n: 3 }.build().unwrap().faces.len(), 8);
}

#[test]
fn compact_and_counts() {
    let g = unit_square(3).unwrap();
    let mut alive = vec![true; g.faces.len()];
    alive[0] = false;
    alive[1] = false; // cell (0,0) gone: vertex 0 unreferenced
    let c = Mesh::compact_with_maps(&g.positions, &g.faces, &alive).unwrap();
    assert_eq!(c.mesh.faces.len(), 6);
    assert_eq!(c.face_ids, vec![2, 3, 4, 5, 6, 7]);
    assert_eq!(c.vertex_ids, vec![1, 2, 3, 4, 5, 6, 7, 8]);
    assert_eq!(c.mesh.positions[0], g.positions[1]);
    for (nf, &of) in c.mesh.faces.iter().zip(&c.face_ids) {
        let orig = g.faces[of as usize];
        assert_eq!(nf.map(|i| c.vertex_ids[i as usize]), orig);
    }
    c.mesh.validate().unwrap();
    assert_eq!(c.mesh.euler_characteristic(), 1);
    let kept = Mesh::from_alive(&g.positions, &g.faces, &alive);
    assert_eq!(kept.positions.len(), 9);
    assert_eq!(kept.faces.len(), 6);
    assert_eq!(kept.referenced_vertex_count(), 8);
    // annulus: remove the centre vertex's faces of a 4x4 grid -> χ = 0, 2 boundary loops
    let g = unit_square(4).unwrap();
    let centre: Vec<bool> = g.faces.iter().map(|f| !(f.contains(&5) && f.contains(&10))).collect();
    let ring = Mesh::compact(&g.positions, &g.faces, &centre).unwrap();
    assert_eq!(ring.faces.len(), 16);
    assert_eq!(ring.euler_characteristic(), 0);
    assert_eq!(ring.boundary_loop_count(), 2);
    // errors
    assert_eq!(
        Mesh::compact(&g.positions, &g.faces, &[true]).unwrap_err().kind(),
        ErrorKind::InvalidOptions
    );
    let bad = [[0u32, 1, 99]];
    assert_eq!(
        Mesh::compact(&g.positions, &bad, &[true]).unwrap_err().kind(),
        ErrorKind::DegenerateMesh
    );
    assert!(Mesh::compact(&g.positions, &bad, &[false])
        .unwrap()
        .positions
        .is_empty());
    assert_eq!(
        Mesh::new(vec![[0.0; 3]], vec![[0, 0, 1]])
            .validate()
            .unwrap_err()
            .kind(),
        ErrorKind::DegenerateMesh
    );
    assert_eq!(
        Mesh::new(vec![[0.0, f32::INFINITY, 0.0]], vec![])
            .validate()
            .unwrap_err()
            .kind(),
        ErrorKind::DegenerateMesh
    );
}

fn tricky_mesh() -> Mesh {
    Mesh::new(
        vec![
            [0.1, -1.0, 1e-7],
            [f32::MAX, f32::MIN_POSITIVE, -0.0],
            [1.0 / 3.0, 123456.79, -2.5e-38],
            [f32::from_bits(1), 16777217.0, 0.3],
        ],
        vec![[0, 1, 2], [3, 2, 1]],
    )
}

#[test]
fn obj_round_trips() {
    let m = tricky_mesh();
    let text = String::from_utf8(obj::write(&m)).unwrap();
    assert!(text.starts_with("# tmnet-lite"));
    let mut v = Vec::new();
    let mut f = Vec::new();
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => v.push(it.map(|x| x.parse::<f32>().unwrap()).collect::<Vec<_>>()),
            Some("f") => f.push(it.map(|x| x.parse::<u32>().unwrap()).collect::<Vec<_>>()),
            _ => {}
        }
    }
    let v: Vec<[f32; 3]> = v.iter().map(|c| [c[0], c[1], c[2]]).collect();
    let bits = |p: &Vec<[f32; 3]>| p.iter().flat_map(|p| p.map(f32::to_bits)).collect::<Vec<_>>();
    assert_eq!(bits(&v), bits(&m.positions));
    assert_eq!(f, vec![vec![1, 2, 3], vec![4, 3, 2]]);
}

#[test]
fn ply_binary_layout() {
    let m = tricky_mesh();
    let b = ply::write_binary(&m);
    let hdr = "ply\nformat binary_little_endian 1.0\ncomment tmnet-lite\nelement vertex 4\nproperty float x\n\
               property float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n";
    assert!(b.starts_with(hdr.as_bytes()));
    let body = &b[hdr.len()..];
    assert_eq!(body.len(), 4 * 12 + 2 * 13);
    let f32_at = |o: usize| f32::from_le_bytes([body[o], body[o + 1], body[o + 2], body[o + 3]]);
    let i32_at = |o: usize| i32::from_le_bytes([body[o], body[o + 1], body[o + 2], body[o + 3]]);
    for (i, p) in m.positions.iter().enumerate() {
        for (k, c) in p.iter().enumerate() {
            assert_eq!(f32_at(12 * i + 4 * k).to_bits(), c.to_bits());
        }
    }
    let fo = 48;
    assert_eq!(body[fo], 3);
    assert_eq!([i32_at(fo + 1), i32_at(fo + 5), i32_at(fo + 9)], [0, 1, 2]);
    assert_eq!(body[fo + 13], 3);
    assert_eq!([i32_at(fo + 14), i32_at(fo + 18), i32_at(fo + 22)], [3, 2, 1]);
    // with a face scalar
    let b = ply::write_binary_with_face_scalar(&m, "quality", &[0.25, f32::NAN]).unwrap();
    let s = core::str::from_utf8(&b[..b.windows(11).position(|w| w == b"end_header\n").unwrap() + 11]).unwrap();
    assert!(s.contains("property list uchar int vertex_indices\nproperty float quality\nend_header\n"));
    let body = &b[s.len()..];
    assert_eq!(body.len(), 48 + 2 * 17);
    assert_eq!(f32::from_le_bytes([body[61], body[62], body[63], body[64]]), 0.25);
    let k = |r: crate::Result<Vec<u8>>| r.unwrap_err().kind();
    assert_eq!(
        k(ply::write_binary_with_face_scalar(&m, "quality", &[1.0])),
        ErrorKind::InvalidOptions
    );
    assert_eq!(
        k(ply::write_binary_with_face_scalar(&m, "bad name", &[1.0, 2.0])),
        ErrorKind::InvalidOptions
    );
    assert_eq!(
        k(ply::write_ascii_with_face_scalar(&m, "", &[1.0, 2.0])),
        ErrorKind::InvalidOptions
    );
    // empty mesh
    let e = ply::write_binary(&Mesh::default());
    assert!(e.ends_with(b"end_header\n"));
}

#[test]
fn ply_ascii_round_trips() {
    let m = tricky_mesh();
    let text = String::from_utf8(ply::write_ascii_with_face_scalar(&m, "error", &[0.5, 1e-9]).unwrap()).unwrap();
    let (hdr, body) = text.split_once("end_header\n").unwrap();
    assert!(hdr.starts_with("ply\nformat ascii 1.0\n"));
    assert!(hdr.contains("element vertex 4\n") && hdr.contains("element face 2\n"));
    assert!(hdr.contains("property float error\n"));
    let lines: Vec<&str> = body.lines().collect();
    assert_eq!(lines.len(), 6);
    for (i, p) in m.positions.iter().enumerate() {
        let c: Vec<f32> = lines[i].split(' ').map(|x| x.parse().unwrap()).collect();
        assert_eq!(
            c.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            p.map(f32::to_bits).to_vec()
        );
    }
    assert_eq!(lines[4], "3 0 1 2 0.5");
    assert_eq!(lines[5], "3 3 2 1 1e-9");
    let plain = String::from_utf8(ply::write_ascii(&m)).unwrap();
    assert!(plain.ends_with("3 0 1 2\n3 3 2 1\n"));
}

#[test]
fn sphere_exports_sizes() {
    let m = sphere2562();
    let b = ply::write_binary(&m);
    assert_eq!(
        b.len(),
        b.windows(11).position(|w| w == b"end_header\n").unwrap() + 11 + 2562 * 12 + 5120 * 13
    );
    let o = obj::write(&m);
    assert_eq!(o.iter().filter(|&&c| c == b'\n').count(), 1 + 2562 + 5120);
}
