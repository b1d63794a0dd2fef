//! Wavefront OBJ export (text, 1-based indices).
#![forbid(unsafe_code)]

use alloc::string::String;
use alloc::vec::Vec;
use core::fmt::Write as _;

use super::Mesh;
use crate::error::{expect_alloc, oom, Result};

/// Longest line the text writers emit (OBJ, ASCII PLY): three `f32` in `{:?}` form are at most
/// 19 bytes each (a sign, 16 integer digits and `.0` below 1e16; `-1.2345678e-38` beyond), so a
/// `v` line is at most 62 bytes; an `f` line has three `u32 + 1` of at most 10 digits.
pub(crate) const MAX_LINE: usize = 64;

/// Room for one more line of at most `max` bytes in `s`, growing it (amortized, fallibly) if
/// needed: a text writer's buffer grows only through here.
pub(crate) fn room(s: &mut String, max: usize, what: &str) -> Result<()> {
    if s.capacity() - s.len() < max {
        s.try_reserve(max).map_err(|_| oom(s.len().saturating_add(max), &what))?;
    }
    Ok(())
}

/// The mesh as OBJ text: a comment line, one `v x y z` line per vertex, one `f i j k` line per face
/// (1-based). Coordinates are printed with the shortest representation that parses back to the same
/// `f32` (Rust's `{:?}` float formatting, e.g. `0.1`, `-1.0`, `1e-7`); non-finite values print as
/// `NaN` / `inf` / `-inf`. Indices are written as stored: call [`Mesh::validate`] first.
///
/// Panics when the text cannot be allocated ([`try_write`] returns that as an error).
pub fn write(mesh: &Mesh) -> Vec<u8> {
    expect_alloc(try_write(mesh))
}

/// [`write()`], with an [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory) error when the
/// text cannot be allocated.
pub fn try_write(mesh: &Mesh) -> Result<Vec<u8>> {
    const WHAT: &str = "the OBJ text";
    let mut s = String::new();
    let guess = (mesh.positions.len() * 36 + mesh.faces.len() * 20).saturating_add(64);
    s.try_reserve_exact(guess).map_err(|_| oom(guess, &WHAT))?;
    // Writing into a String cannot fail; `room` makes sure it does not allocate infallibly.
    let _ = writeln!(
        s,
        "# tmnet-lite: {} vertices, {} faces",
        mesh.positions.len(),
        mesh.faces.len()
    );
    for p in &mesh.positions {
        room(&mut s, MAX_LINE, WHAT)?;
        let _ = writeln!(s, "v {:?} {:?} {:?}", p[0], p[1], p[2]);
    }
    for f in &mesh.faces {
        room(&mut s, MAX_LINE, WHAT)?;
        let _ = writeln!(s, "f {} {} {}", f[0] as u64 + 1, f[1] as u64 + 1, f[2] as u64 + 1);
    }
    Ok(s.into_bytes())
}
