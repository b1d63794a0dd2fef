//! Triangle meshes: the [`Mesh`] type, templates ([`template`]) and exporters ([`obj`], [`ply`]).
//!
//! A mesh is a list of `f32` vertex positions and a list of triangles (three 0-based `u32` vertex
//! indices each). The topology-modification stages do not delete faces from the array; they keep a
//! per-face `alive` mask next to the template's face array (see [`crate::topology`]), and
//! [`Mesh::compact`] / [`Mesh::from_alive`] turn that into an output mesh.
//!
//! Memory: [`Mesh::compact`] and the `try_` writers ([`obj::try_write`], [`ply::try_write_binary`],
//! [`ply::try_write_ascii`], and the `_with_face_scalar` writers) return an
//! [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory) error when their buffers cannot be
//! allocated; the plain writers panic with it. The statistics (`edge_count`, `boundary_loop_count`,
//! `euler_characteristic`, ...) and [`Mesh::from_alive`] are not on the inference path and
//! allocate infallibly.
#![forbid(unsafe_code)]

use alloc::vec;
use alloc::vec::Vec;

use crate::error::{bail, expect_alloc, try_collect, try_vec, try_with_capacity, Result};

internal_mod! {
    mod edges;
}
pub mod obj;
pub mod ply;
pub mod template;

#[cfg(test)]
mod tests;

/// A triangle mesh: vertex positions and 0-based triangles.
///
/// Nothing is enforced on construction; call [`Mesh::validate`] before trusting a mesh from outside.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    /// Vertex positions.
    pub positions: Vec<[f32; 3]>,
    /// Triangles, 0-based indices into `positions`.
    pub faces: Vec<[u32; 3]>,
}

/// A compacted mesh with the maps back to the arrays it came from (see [`Mesh::compact_with_maps`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Compacted {
    /// The compacted mesh.
    pub mesh: Mesh,
    /// For each face of `mesh`, the index of the face it came from (ascending).
    pub face_ids: Vec<u32>,
    /// For each vertex of `mesh`, the index of the vertex it came from (ascending).
    pub vertex_ids: Vec<u32>,
}

impl Mesh {
    /// A mesh from positions and faces (not validated).
    pub fn new(positions: Vec<[f32; 3]>, faces: Vec<[u32; 3]>) -> Self {
        Mesh { positions, faces }
    }

    /// Number of vertices (including unreferenced ones).
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Number of faces.
    pub fn face_count(&self) -> usize {
        self.faces.len()
    }

    /// Number of distinct vertices referenced by at least one face.
    pub fn referenced_vertex_count(&self) -> usize {
        let mut v: Vec<u32> = self.faces.iter().flat_map(|f| f.iter().copied()).collect();
        v.sort_unstable();
        v.dedup();
        v.len()
    }

    /// Number of distinct undirected edges `{a, b}` of the faces (each face contributes its three sides).
    pub fn edge_count(&self) -> usize {
        let mut e = expect_alloc(edges::edge_keys(&self.faces, None));
        e.sort_unstable();
        e.dedup();
        e.len()
    }

    /// Check that the mesh is usable: every index is in range, every coordinate is finite, and the
    /// counts fit `u32`. Errors are [`ErrorKind::DegenerateMesh`](crate::ErrorKind::DegenerateMesh).
    pub fn validate(&self) -> Result<()> {
        if self.positions.len() > u32::MAX as usize || self.faces.len() > u32::MAX as usize {
            bail!(
                DegenerateMesh,
                "mesh too large: {} vertices, {} faces",
                self.positions.len(),
                self.faces.len()
            );
        }
        for (i, p) in self.positions.iter().enumerate() {
            if !p.iter().all(|c| c.is_finite()) {
                bail!(DegenerateMesh, "vertex {i} has a non-finite coordinate ({:?})", p);
            }
        }
        let n = self.positions.len();
        for (i, f) in self.faces.iter().enumerate() {
            if f.iter().any(|&v| v as usize >= n) {
                bail!(
                    DegenerateMesh,
                    "face {i} {:?} has an index out of range (vertex count {n})",
                    f
                );
            }
        }
        Ok(())
    }

    /// The live faces of `faces` (in face order) over *all* `positions` (unreferenced vertices kept),
    /// as the authors' output files are written. Faces beyond `alive.len()` count as removed.
    pub fn from_alive(positions: &[[f32; 3]], faces: &[[u32; 3]], alive: &[bool]) -> Mesh {
        let faces = faces.iter().zip(alive).filter(|(_, &a)| a).map(|(f, _)| *f).collect();
        Mesh {
            positions: positions.to_vec(),
            faces,
        }
    }

    /// Drop removed faces (`alive[f] == false`) and unreferenced vertices, remapping indices.
    ///
    /// Face order is kept; kept vertices keep their relative order. `alive` must have one entry per
    /// face ([`ErrorKind::InvalidOptions`](crate::ErrorKind::InvalidOptions) otherwise); a live face with an
    /// out-of-range index is a [`ErrorKind::DegenerateMesh`](crate::ErrorKind::DegenerateMesh) error,
    /// arrays that cannot be allocated an [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory) one.
    pub fn compact(positions: &[[f32; 3]], faces: &[[u32; 3]], alive: &[bool]) -> Result<Mesh> {
        Ok(Self::compact_with_maps(positions, faces, alive)?.mesh)
    }

    /// [`Mesh::compact`], also returning the original face and vertex ids (e.g. to carry a per-face
    /// attribute along: `attr_out[i] = attr[face_ids[i]]`).
    pub fn compact_with_maps(positions: &[[f32; 3]], faces: &[[u32; 3]], alive: &[bool]) -> Result<Compacted> {
        check_alive(faces, alive)?;
        if positions.len() > u32::MAX as usize || faces.len() > u32::MAX as usize {
            bail!(
                DegenerateMesh,
                "mesh too large: {} vertices, {} faces",
                positions.len(),
                faces.len()
            );
        }
        let n = positions.len();
        const UNUSED: u32 = u32::MAX;
        const WHAT: &str = "the compacted mesh";
        let mut remap = try_vec(n, UNUSED, WHAT)?;
        let mut face_ids = try_with_capacity(alive.iter().filter(|&&a| a).count(), WHAT)?;
        for (i, (f, &a)) in faces.iter().zip(alive).enumerate() {
            if !a {
                continue;
            }
            for &v in f {
                match remap.get_mut(v as usize) {
                    Some(slot) => *slot = 0,
                    None => bail!(
                        DegenerateMesh,
                        "face {i} {:?} has an index out of range (vertex count {n})",
                        f
                    ),
                }
            }
            face_ids.push(i as u32);
        }
        let used = remap.iter().filter(|&&s| s != UNUSED).count();
        let mut vertex_ids = try_with_capacity(used, WHAT)?;
        let mut new_positions = try_with_capacity(used, WHAT)?;
        for (v, slot) in remap.iter_mut().enumerate() {
            if *slot != UNUSED {
                *slot = vertex_ids.len() as u32;
                vertex_ids.push(v as u32);
                new_positions.push(positions[v]);
            }
        }
        let new_faces = try_collect(
            face_ids.iter().map(|&i| {
                let f = faces[i as usize];
                [remap[f[0] as usize], remap[f[1] as usize], remap[f[2] as usize]]
            }),
            WHAT,
        )?;
        Ok(Compacted {
            mesh: Mesh {
                positions: new_positions,
                faces: new_faces,
            },
            face_ids,
            vertex_ids,
        })
    }

    /// Number of boundary components: connected components of the graph of boundary edges (edges used
    /// by exactly one face). Two boundary loops that touch at a (pinch) vertex count as one.
    pub fn boundary_loop_count(&self) -> usize {
        edges::boundary_loops(&self.faces, &vec![true; self.faces.len()])
    }

    /// Euler characteristic `V - E + F` with `V` the number of *referenced* vertices (unreferenced
    /// vertices, which the authors keep in the output, are not counted), `E` the distinct undirected
    /// edges and `F` the faces. A closed sphere gives 2, a disc 1, an annulus 0.
    pub fn euler_characteristic(&self) -> i64 {
        self.referenced_vertex_count() as i64 - self.edge_count() as i64 + self.faces.len() as i64
    }
}

/// An `alive` mask must have one entry per face
/// ([`ErrorKind::InvalidOptions`](crate::ErrorKind::InvalidOptions) otherwise): the check
/// [`Mesh::compact_with_maps`] and [`crate::topology::sample_surface`] share.
pub(crate) fn check_alive(faces: &[[u32; 3]], alive: &[bool]) -> Result<()> {
    if alive.len() != faces.len() {
        bail!(
            InvalidOptions,
            "alive mask has {} entries for {} faces",
            alive.len(),
            faces.len()
        );
    }
    Ok(())
}
