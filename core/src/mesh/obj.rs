//! Wavefront OBJ export (text, 1-based indices).
#![forbid(unsafe_code)]

use alloc::vec::Vec;
use core::fmt::Write as _;

use super::Mesh;

/// The mesh as OBJ text: a comment line, one `v x y z` line per vertex, one `f i j k` line per face
/// (1-based). Coordinates are printed with the shortest representation that parses back to the same
/// `f32` (Rust's `{:?}` float formatting, e.g. `0.1`, `-1.0`, `1e-7`); non-finite values print as
/// `NaN` / `inf` / `-inf`. Indices are written as stored: call [`Mesh::validate`] first.
pub fn write(mesh: &Mesh) -> Vec<u8> {
    let mut s = alloc::string::String::with_capacity(mesh.positions.len() * 36 + mesh.faces.len() * 20 + 64);
    // Writing into a String cannot fail.
    let _ = writeln!(
        s,
        "# tmnet-lite: {} vertices, {} faces",
        mesh.positions.len(),
        mesh.faces.len()
    );
    for p in &mesh.positions {
        let _ = writeln!(s, "v {:?} {:?} {:?}", p[0], p[1], p[2]);
    }
    for f in &mesh.faces {
        let _ = writeln!(s, "f {} {} {}", f[0] as u64 + 1, f[1] as u64 + 1, f[2] as u64 + 1);
    }
    s.into_bytes()
}
