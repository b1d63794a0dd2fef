//! Stanford PLY export, binary little-endian or ASCII.
//!
//! Header (the optional per-face scalar adds one `property float <name>` line to the face element):
//!
//! ```text
//! ply
//! format binary_little_endian 1.0        (or: format ascii 1.0)
//! comment tmnet-lite
//! element vertex <V>
//! property float x
//! property float y
//! property float z
//! element face <F>
//! property list uchar int vertex_indices
//! [property float <name>]
//! end_header
//! ```
//!
//! Binary body: per vertex 3 x `f32` LE; per face the byte `3`, 3 x `i32` LE [, 1 x `f32` LE].
//! ASCII body: `x y z` lines (shortest round-trip `f32` text), then `3 i j k [value]` lines.
//! Indices are written as stored (as `i32`): call [`Mesh::validate`] first.
#![forbid(unsafe_code)]

use alloc::string::String;
use alloc::vec::Vec;
use core::fmt::Write as _;

use super::obj::{room, MAX_LINE};
use super::Mesh;
use crate::error::{bail, expect_alloc, oom, try_with_capacity, Result};

/// Binary little-endian PLY with `float x, y, z` vertices and `list uchar int vertex_indices` faces.
/// Panics when the bytes cannot be allocated ([`try_write_binary`] returns that as an error).
pub fn write_binary(mesh: &Mesh) -> Vec<u8> {
    expect_alloc(binary(mesh, None))
}

/// ASCII PLY with the same elements and properties as [`write_binary`]. Panics when the text
/// cannot be allocated ([`try_write_ascii`] returns that as an error).
pub fn write_ascii(mesh: &Mesh) -> Vec<u8> {
    expect_alloc(ascii(mesh, None))
}

/// [`write_binary`], with an [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory) error
/// when the bytes cannot be allocated.
pub fn try_write_binary(mesh: &Mesh) -> Result<Vec<u8>> {
    binary(mesh, None)
}

/// [`write_ascii`], with an [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory) error when
/// the text cannot be allocated.
pub fn try_write_ascii(mesh: &Mesh) -> Result<Vec<u8>> {
    ascii(mesh, None)
}

/// [`write_binary`] plus one `float` property per face (e.g. the predicted error), named `name`.
///
/// `name` must be 1..=64 ASCII letters, digits or `_` and not `vertex_indices`; `values` must have one
/// entry per face. Both are [`ErrorKind::InvalidOptions`](crate::ErrorKind::InvalidOptions) errors;
/// bytes that cannot be allocated are an [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory)
/// error. (MeshLab shows a face property named `quality` as face quality.)
pub fn write_binary_with_face_scalar(mesh: &Mesh, name: &str, values: &[f32]) -> Result<Vec<u8>> {
    check_scalar(mesh, name, values)?;
    binary(mesh, Some((name, values)))
}

/// [`write_ascii`] plus one `float` property per face; see [`write_binary_with_face_scalar`].
pub fn write_ascii_with_face_scalar(mesh: &Mesh, name: &str, values: &[f32]) -> Result<Vec<u8>> {
    check_scalar(mesh, name, values)?;
    ascii(mesh, Some((name, values)))
}

fn check_scalar(mesh: &Mesh, name: &str, values: &[f32]) -> Result<()> {
    let ok_name = !name.is_empty()
        && name.len() <= 64
        && name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_')
        && name != "vertex_indices";
    if !ok_name {
        bail!(
            InvalidOptions,
            "PLY face property name {name:?} must be 1-64 of [A-Za-z0-9_] and not vertex_indices"
        );
    }
    if values.len() != mesh.faces.len() {
        bail!(
            InvalidOptions,
            "{} face values for {} faces",
            values.len(),
            mesh.faces.len()
        );
    }
    Ok(())
}

fn header(mesh: &Mesh, format: &str, scalar: Option<&str>) -> String {
    let mut h = String::with_capacity(256);
    let _ = write!(
        h,
        "ply\nformat {format} 1.0\ncomment tmnet-lite\nelement vertex {}\nproperty float x\nproperty float y\n\
         property float z\nelement face {}\nproperty list uchar int vertex_indices\n",
        mesh.positions.len(),
        mesh.faces.len()
    );
    if let Some(name) = scalar {
        let _ = writeln!(h, "property float {name}");
    }
    h.push_str("end_header\n");
    h
}

fn binary(mesh: &Mesh, scalar: Option<(&str, &[f32])>) -> Result<Vec<u8>> {
    let h = header(mesh, "binary_little_endian", scalar.map(|s| s.0));
    let per_face = 13 + if scalar.is_some() { 4 } else { 0 };
    let len = mesh.positions.len().saturating_mul(12).saturating_add(mesh.faces.len().saturating_mul(per_face)).saturating_add(h.len());
    let mut out = try_with_capacity(len, "the PLY bytes")?;
    out.extend_from_slice(h.as_bytes());
    for p in &mesh.positions {
        for c in p {
            out.extend_from_slice(&c.to_le_bytes());
        }
    }
    for (i, f) in mesh.faces.iter().enumerate() {
        out.push(3u8);
        for &v in f {
            out.extend_from_slice(&(v as i32).to_le_bytes());
        }
        if let Some((_, values)) = scalar {
            out.extend_from_slice(&values[i].to_le_bytes());
        }
    }
    Ok(out)
}

fn ascii(mesh: &Mesh, scalar: Option<(&str, &[f32])>) -> Result<Vec<u8>> {
    const WHAT: &str = "the PLY text";
    let mut s = header(mesh, "ascii", scalar.map(|s| s.0));
    let guess = (mesh.positions.len() * 36 + mesh.faces.len() * 24).max(MAX_LINE);
    s.try_reserve(guess).map_err(|_| oom(s.len().saturating_add(guess), &WHAT))?;
    for p in &mesh.positions {
        room(&mut s, MAX_LINE, WHAT)?;
        let _ = writeln!(s, "{:?} {:?} {:?}", p[0], p[1], p[2]);
    }
    for (i, f) in mesh.faces.iter().enumerate() {
        room(&mut s, MAX_LINE, WHAT)?;
        let _ = write!(s, "3 {} {} {}", f[0] as i32, f[1] as i32, f[2] as i32);
        if let Some((_, values)) = scalar {
            let _ = write!(s, " {:?}", values[i]);
        }
        s.push('\n');
    }
    Ok(s.into_bytes())
}
