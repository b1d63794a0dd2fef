//! Template meshes the first deformation stage starts from.
//!
//! * [`sphere2562`]: the authors' template (`data/sphere2562.mat` of jnypan/TMNet), embedded, in the
//!   authors' vertex and face order (which the checkpoints' per-vertex MLPs do not depend on, but the
//!   face order fixes the sampling stream and the prune/cleanup results).
//! * [`icosphere`]: the same construction at any level; level 4 is bit-identical to [`sphere2562`].
//! * [`unit_square`]: an `n x n` vertex grid on the unit square (the paper's template ablation).
//! * [`custom`]: any validated positions + faces supplied at run time.
#![forbid(unsafe_code)]

use alloc::vec;
use alloc::vec::Vec;

use super::Mesh;
use crate::error::{bail, Result};

/// Vertices of the authors' template.
pub const SPHERE2562_VERTICES: usize = 2562;
/// Faces of the authors' template.
pub const SPHERE2562_FACES: usize = 5120;
/// Highest [`icosphere`] level (655,362 vertices, 1,310,720 faces).
pub const MAX_ICOSPHERE_LEVEL: u32 = 8;
/// The side of the unit-square template the trainer's initial-mesh ablation uses (`--template
/// square`: 2601 vertices, 5000 faces, close to [`SPHERE2562_VERTICES`]).
pub const ABLATION_SQUARE_SIDE: usize = 51;
/// Largest [`unit_square`] side (in vertices).
pub const MAX_GRID_SIDE: usize = 2048;
/// Most vertices a [`custom`] template may have.
pub const MAX_TEMPLATE_VERTICES: usize = 1 << 22;
/// Most faces a [`custom`] template may have.
pub const MAX_TEMPLATE_FACES: usize = 1 << 23;

/// 2562 x 3 `f32` LE, see `core/assets/README.md`.
static SPHERE2562_V: &[u8] = include_bytes!("../../assets/sphere2562_vertices.f32le");
/// 5120 x 3 `u16` LE, 0-based.
static SPHERE2562_F: &[u8] = include_bytes!("../../assets/sphere2562_faces.u16le");

/// The template to start from.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Template {
    /// The authors' 2562-vertex sphere ([`sphere2562`]).
    Sphere2562,
    /// [`icosphere`] at `level`.
    Icosphere {
        /// Subdivision level, 0..=[`MAX_ICOSPHERE_LEVEL`].
        level: u32,
    },
    /// [`unit_square`] with `n x n` vertices.
    UnitSquare {
        /// Vertices per side, 2..=[`MAX_GRID_SIDE`].
        n: usize,
    },
    /// A mesh supplied at run time (checked by [`custom`] when built).
    Custom(Mesh),
}

impl Template {
    /// Build (or check and copy) the template mesh.
    pub fn build(&self) -> Result<Mesh> {
        match self {
            Template::Sphere2562 => Ok(sphere2562()),
            Template::Icosphere { level } => icosphere(*level),
            Template::UnitSquare { n } => unit_square(*n),
            Template::Custom(m) => custom(m.positions.clone(), m.faces.clone()),
        }
    }
}

/// The authors' template: unit icosphere of level 4, 2562 vertices, 5120 faces, CCW / outward, in the
/// order of `data/sphere2562.mat` (and `sphere2562.obj`).
pub fn sphere2562() -> Mesh {
    Mesh {
        positions: sphere2562_positions(),
        faces: sphere2562_faces(),
    }
}

/// The vertex array of [`sphere2562`].
pub fn sphere2562_positions() -> Vec<[f32; 3]> {
    SPHERE2562_V
        .chunks_exact(12)
        .map(|c| {
            let f = |i: usize| f32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]);
            [f(0), f(4), f(8)]
        })
        .collect()
}

/// The face array of [`sphere2562`] (0-based).
pub fn sphere2562_faces() -> Vec<[u32; 3]> {
    SPHERE2562_F
        .chunks_exact(6)
        .map(|c| {
            let u = |i: usize| u16::from_le_bytes([c[i], c[i + 1]]) as u32;
            [u(0), u(2), u(4)]
        })
        .collect()
}

/// The 20 icosahedron faces in the authors' order (face 15 is written `(5, 4, 9)`).
const ICOSAHEDRON_FACES: [[u32; 3]; 20] = [
    [0, 11, 5],
    [0, 5, 1],
    [0, 1, 7],
    [0, 7, 10],
    [0, 10, 11],
    [1, 5, 9],
    [5, 11, 4],
    [11, 10, 2],
    [10, 7, 6],
    [7, 1, 8],
    [3, 9, 4],
    [3, 4, 2],
    [3, 2, 6],
    [3, 6, 8],
    [3, 8, 9],
    [5, 4, 9],
    [2, 4, 11],
    [6, 2, 10],
    [8, 6, 7],
    [9, 8, 1],
];

/// Unit icosphere with `10 * 4^level + 2` vertices and `20 * 4^level` faces, CCW / outward.
///
/// Construction (the authors' one, so that `icosphere(4) == sphere2562()` bit for bit): the 12
/// normalised icosahedron vertices `(-1,φ,0), (1,φ,0), (-1,-φ,0), (1,-φ,0), (0,-1,φ), (0,1,φ), (0,-1,-φ),
/// (0,1,-φ), (φ,0,-1), (φ,0,1), (-φ,0,-1), (-φ,0,1)` and 20 faces; each level replaces face `(a, b, c)`
/// by `(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)`, numbering each edge midpoint on its first use
/// in face order. Midpoints are flat (`(p + q) / 2`, f64); all vertices are projected onto the unit
/// sphere once at the end and rounded to `f32`.
///
/// `level > MAX_ICOSPHERE_LEVEL` is an [`ErrorKind::InvalidOptions`](crate::ErrorKind::InvalidOptions) error.
pub fn icosphere(level: u32) -> Result<Mesh> {
    if level > MAX_ICOSPHERE_LEVEL {
        bail!(
            InvalidOptions,
            "icosphere level {level} is above the maximum {MAX_ICOSPHERE_LEVEL}"
        );
    }
    let phi = (1.0 + libm::sqrt(5.0)) / 2.0;
    let raw: [[f64; 3]; 12] = [
        [-1.0, phi, 0.0],
        [1.0, phi, 0.0],
        [-1.0, -phi, 0.0],
        [1.0, -phi, 0.0],
        [0.0, -1.0, phi],
        [0.0, 1.0, phi],
        [0.0, -1.0, -phi],
        [0.0, 1.0, -phi],
        [phi, 0.0, -1.0],
        [phi, 0.0, 1.0],
        [-phi, 0.0, -1.0],
        [-phi, 0.0, 1.0],
    ];
    let final_v = 10usize * (1usize << (2 * level)) + 2;
    let mut verts: Vec<[f64; 3]> = Vec::with_capacity(final_v);
    verts.extend(raw.iter().map(normalize64));
    let mut faces: Vec<[u32; 3]> = ICOSAHEDRON_FACES.to_vec();
    for _ in 0..level {
        // Unique undirected edges of this level, sorted; mid[e] = midpoint index once assigned.
        let mut keys = super::edges::edge_keys(&faces, None)?;
        keys.sort_unstable();
        keys.dedup();
        let mut mid = vec![u32::MAX; keys.len()];
        let mut next = Vec::with_capacity(faces.len() * 4);
        for f in &faces {
            let mut m = [0u32; 3];
            for (k, (a, b)) in [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])].into_iter().enumerate() {
                // Every side of every face is in `keys`, so the search always succeeds.
                let e = keys.binary_search(&super::edges::edge_key(a, b)).unwrap_or(0);
                if mid[e] == u32::MAX {
                    let (p, q) = (verts[a as usize], verts[b as usize]);
                    verts.push([(p[0] + q[0]) / 2.0, (p[1] + q[1]) / 2.0, (p[2] + q[2]) / 2.0]);
                    mid[e] = (verts.len() - 1) as u32;
                }
                m[k] = mid[e];
            }
            let (ab, bc, ca) = (m[0], m[1], m[2]);
            next.push([f[0], ab, ca]);
            next.push([f[1], bc, ab]);
            next.push([f[2], ca, bc]);
            next.push([ab, bc, ca]);
        }
        faces = next;
    }
    let positions = verts
        .iter()
        .map(|p| {
            let q = normalize64(p);
            [q[0] as f32, q[1] as f32, q[2] as f32]
        })
        .collect();
    Ok(Mesh { positions, faces })
}

fn normalize64(p: &[f64; 3]) -> [f64; 3] {
    let l = libm::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
    [p[0] / l, p[1] / l, p[2] / l]
}

/// A flat grid of `n x n` vertices on the unit square `[0, 1]^2` in the plane `z = 0`, with
/// `2 (n - 1)^2` CCW (normal `+z`) triangles.
///
/// Vertex `i * n + j` is at `(i / (n-1), j / (n-1), 0)`. Cell `(i, j)` (0 <= i, j < n-1) with corners
/// `v00 = i*n+j`, `v10 = v00+n`, `v11 = v10+1`, `v01 = v00+1` gives faces `[v00, v10, v11]` then
/// `[v00, v11, v01]`, cells in row-major order. Note: the corners `(1, 0)` and `(0, 1)` are each used by
/// one face only, so the authors' single-use cleanup (`topology::prune::cleanup`) removes those
/// two corner faces at the first prune.
///
/// `n < 2` or `n > MAX_GRID_SIDE` is an [`ErrorKind::InvalidOptions`](crate::ErrorKind::InvalidOptions) error.
pub fn unit_square(n: usize) -> Result<Mesh> {
    if !(2..=MAX_GRID_SIDE).contains(&n) {
        bail!(
            InvalidOptions,
            "unit-square grid side {n} must be in 2..={MAX_GRID_SIDE}"
        );
    }
    let d = (n - 1) as f32;
    let mut positions = Vec::with_capacity(n * n);
    for i in 0..n {
        for j in 0..n {
            positions.push([i as f32 / d, j as f32 / d, 0.0]);
        }
    }
    let mut faces = Vec::with_capacity(2 * (n - 1) * (n - 1));
    let n32 = n as u32;
    for i in 0..n32 - 1 {
        for j in 0..n32 - 1 {
            let v00 = i * n32 + j;
            let v10 = v00 + n32;
            let (v11, v01) = (v10 + 1, v00 + 1);
            faces.push([v00, v10, v11]);
            faces.push([v00, v11, v01]);
        }
    }
    Ok(Mesh { positions, faces })
}

/// A template supplied at run time: checks it ([`Mesh::validate`]: indices in range, coordinates
/// finite), that it has at least one face and at most [`MAX_TEMPLATE_VERTICES`] vertices and
/// [`MAX_TEMPLATE_FACES`] faces (else [`ErrorKind::LimitExceeded`](crate::ErrorKind::LimitExceeded)).
///
/// Degenerate triangles (repeated indices, zero area) are accepted: they only change sampling
/// weights; a mesh whose total area is zero fails later, at sampling.
pub fn custom(positions: Vec<[f32; 3]>, faces: Vec<[u32; 3]>) -> Result<Mesh> {
    if positions.len() > MAX_TEMPLATE_VERTICES || faces.len() > MAX_TEMPLATE_FACES {
        bail!(
            LimitExceeded,
            "template has {} vertices / {} faces (limits {MAX_TEMPLATE_VERTICES} / {MAX_TEMPLATE_FACES})",
            positions.len(),
            faces.len()
        );
    }
    if faces.is_empty() {
        bail!(DegenerateMesh, "template has no faces");
    }
    let m = Mesh { positions, faces };
    m.validate()?;
    Ok(m)
}
