//! Triangle meshes: OBJ reading/writing, the dataset's normalization convention, and small
//! clean-up helpers (unused vertices, duplicated faces, welding, per-corner smooth normals).

use crate::{Error, Result};
use glam::{Mat3, Vec3};
use std::collections::HashMap;
use std::path::Path;

/// An indexed triangle mesh (f32 positions, u32 indices, no attributes).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions.
    pub vertices: Vec<[f32; 3]>,
    /// Triangles as 0-based vertex indices.
    pub faces: Vec<[u32; 3]>,
}

/// Axis-aligned bounding box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Minimum corner.
    pub min: Vec3,
    /// Maximum corner.
    pub max: Vec3,
}

impl Aabb {
    /// The empty box (min = +inf, max = -inf).
    pub fn empty() -> Self {
        Self {
            min: Vec3::splat(f32::INFINITY),
            max: Vec3::splat(f32::NEG_INFINITY),
        }
    }
    /// Grow to contain `p`.
    pub fn add(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }
    /// Centre.
    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }
    /// Extent (max - min).
    pub fn size(&self) -> Vec3 {
        self.max - self.min
    }
    /// Length of the diagonal.
    pub fn diagonal(&self) -> f32 {
        self.size().length()
    }
}

/// The one normalization used everywhere in tmnet-lite (procedural shapes, real meshes, GT
/// points, evaluation):
///
/// 1. `rotation` maps the source's axes to ours: **+Y up, the object's front towards -Z**
///    (ShapeNet's convention: a chair's back is at +Z, an aeroplane's nose at -Z).
/// 2. the axis-aligned bounding box of the *referenced* vertices (after rotation) is centred at
///    the origin, and
/// 3. scaled uniformly so that its diagonal is 1.
///
/// Hence every coordinate lies in [-0.5, 0.5]. `p' = scale * (rotation * p - center)`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Normalization {
    /// Row-major 3x3 rotation applied first.
    pub rotation: [[f32; 3]; 3],
    /// Bounding-box centre after rotation (source units).
    pub center: [f32; 3],
    /// Uniform scale (1 / bbox diagonal after rotation).
    pub scale: f32,
}

impl Normalization {
    /// Identity rotation.
    pub const IDENTITY_ROTATION: [[f32; 3]; 3] =
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

    /// Apply to one point.
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        let r = self.rotation;
        let q = [
            r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2],
            r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2],
            r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2],
        ];
        [
            self.scale * (q[0] - self.center[0]),
            self.scale * (q[1] - self.center[1]),
            self.scale * (q[2] - self.center[2]),
        ]
    }

    /// Rotation as a glam matrix.
    pub fn rotation_mat(&self) -> Mat3 {
        let r = self.rotation;
        Mat3::from_cols(
            Vec3::new(r[0][0], r[1][0], r[2][0]),
            Vec3::new(r[0][1], r[1][1], r[2][1]),
            Vec3::new(r[0][2], r[1][2], r[2][2]),
        )
    }
}

impl TriMesh {
    /// Position of vertex `i` as a `Vec3`.
    #[inline]
    pub fn v(&self, i: u32) -> Vec3 {
        Vec3::from_array(self.vertices[i as usize])
    }

    /// The three corners of face `f`.
    #[inline]
    pub fn tri(&self, f: usize) -> [Vec3; 3] {
        let [a, b, c] = self.faces[f];
        [self.v(a), self.v(b), self.v(c)]
    }

    /// Bounding box of the vertices referenced by faces (unused vertices are ignored).
    pub fn bbox(&self) -> Aabb {
        let mut bb = Aabb::empty();
        for f in &self.faces {
            for &i in f {
                bb.add(self.v(i));
            }
        }
        bb
    }

    /// Total surface area.
    pub fn area(&self) -> f64 {
        (0..self.faces.len())
            .map(|f| tri_area(&self.tri(f)) as f64)
            .sum()
    }

    /// Append another mesh (indices are offset).
    pub fn append(&mut self, other: &TriMesh) {
        let off = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.faces.extend(
            other
                .faces
                .iter()
                .map(|f| [f[0] + off, f[1] + off, f[2] + off]),
        );
    }

    /// Read a Wavefront OBJ: only `v` and `f` records are used. Face entries may be `a`, `a/b`,
    /// `a//c` or `a/b/c`; negative (relative) indices are resolved; polygons are
    /// fan-triangulated; triangles with a repeated index are dropped.
    pub fn load_obj(path: &Path) -> Result<TriMesh> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::new(format!("{}: {e}", path.display())))?;
        Self::parse_obj(&text).map_err(|e| Error::new(format!("{}: {}", path.display(), e.0)))
    }

    /// Parse OBJ text (see [`TriMesh::load_obj`]).
    pub fn parse_obj(text: &str) -> Result<TriMesh> {
        let mut mesh = TriMesh::default();
        let mut poly: Vec<u32> = Vec::with_capacity(8);
        for (lineno, line) in text.lines().enumerate() {
            let line = line.trim_start();
            let mut it = line.split_ascii_whitespace();
            match it.next() {
                Some("v") => {
                    let mut p = [0f32; 3];
                    for c in &mut p {
                        let tok = it.next().ok_or_else(|| {
                            Error::new(format!("line {}: short vertex", lineno + 1))
                        })?;
                        *c = tok.parse().map_err(|_| {
                            Error::new(format!("line {}: bad number {tok:?}", lineno + 1))
                        })?;
                    }
                    mesh.vertices.push(p);
                }
                Some("f") => {
                    poly.clear();
                    let n = mesh.vertices.len() as i64;
                    for tok in it {
                        let idx = tok.split('/').next().unwrap_or("");
                        let i: i64 = idx.parse().map_err(|_| {
                            Error::new(format!("line {}: bad face index {tok:?}", lineno + 1))
                        })?;
                        let abs = if i < 0 { n + i } else { i - 1 };
                        if abs < 0 || abs >= n {
                            return Err(Error::new(format!(
                                "line {}: face index {i} out of range (have {n} vertices)",
                                lineno + 1
                            )));
                        }
                        poly.push(abs as u32);
                    }
                    for k in 1..poly.len().saturating_sub(1) {
                        let f = [poly[0], poly[k], poly[k + 1]];
                        if f[0] != f[1] && f[1] != f[2] && f[0] != f[2] {
                            mesh.faces.push(f);
                        }
                    }
                }
                _ => {}
            }
        }
        Ok(mesh)
    }

    /// Write as OBJ (`v` with 6 decimals, 1-based `f`), deterministic text.
    pub fn to_obj_string(&self) -> String {
        use std::fmt::Write;
        let mut s = String::with_capacity(self.vertices.len() * 32 + self.faces.len() * 20);
        for v in &self.vertices {
            let _ = writeln!(s, "v {:.6} {:.6} {:.6}", v[0], v[1], v[2]);
        }
        for f in &self.faces {
            let _ = writeln!(s, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1);
        }
        s
    }

    /// Write as OBJ to a file.
    pub fn save_obj(&self, path: &Path) -> Result<()> {
        std::fs::write(path, self.to_obj_string())?;
        Ok(())
    }

    /// Remove vertices no face references (keeps order of the rest).
    pub fn remove_unused_vertices(&mut self) {
        let mut used = vec![false; self.vertices.len()];
        for f in &self.faces {
            for &i in f {
                used[i as usize] = true;
            }
        }
        let mut map = vec![u32::MAX; self.vertices.len()];
        let mut verts = Vec::new();
        for (i, v) in self.vertices.iter().enumerate() {
            if used[i] {
                map[i] = verts.len() as u32;
                verts.push(*v);
            }
        }
        for f in &mut self.faces {
            for i in f.iter_mut() {
                *i = map[*i as usize];
            }
        }
        self.vertices = verts;
    }

    /// Merge vertices with bit-identical positions (needed for smooth normals on meshes that
    /// store one vertex per face corner).
    pub fn weld_exact(&mut self) {
        let mut map: HashMap<[u32; 3], u32> = HashMap::with_capacity(self.vertices.len());
        let mut verts = Vec::with_capacity(self.vertices.len());
        let mut remap = Vec::with_capacity(self.vertices.len());
        for v in &self.vertices {
            let key = [v[0].to_bits(), v[1].to_bits(), v[2].to_bits()];
            let id = *map.entry(key).or_insert_with(|| {
                verts.push(*v);
                (verts.len() - 1) as u32
            });
            remap.push(id);
        }
        self.vertices = verts;
        let mut faces = Vec::with_capacity(self.faces.len());
        for f in &self.faces {
            let g = [
                remap[f[0] as usize],
                remap[f[1] as usize],
                remap[f[2] as usize],
            ];
            if g[0] != g[1] && g[1] != g[2] && g[0] != g[2] {
                faces.push(g);
            }
        }
        self.faces = faces;
    }

    /// Drop faces that repeat an earlier face with the same three corner positions (in any
    /// order or winding, compared after quantising to 1e-6 of the bbox diagonal) and faces of
    /// zero area. ShapeNet meshes often duplicate every triangle with flipped winding; area
    /// sampling would otherwise weight those regions twice. Returns the number of faces removed.
    pub fn dedupe_faces(&mut self) -> usize {
        let diag = self.bbox().diagonal().max(1e-12);
        let q = 1e6 / diag;
        let key_of = |p: [f32; 3]| -> [i64; 3] {
            [
                (p[0] * q).round() as i64,
                (p[1] * q).round() as i64,
                (p[2] * q).round() as i64,
            ]
        };
        let mut seen: HashMap<[[i64; 3]; 3], ()> = HashMap::with_capacity(self.faces.len());
        let before = self.faces.len();
        let verts = &self.vertices;
        self.faces.retain(|f| {
            let mut k = [
                key_of(verts[f[0] as usize]),
                key_of(verts[f[1] as usize]),
                key_of(verts[f[2] as usize]),
            ];
            if k[0] == k[1] || k[1] == k[2] || k[0] == k[2] {
                return false;
            }
            let a = Vec3::from_array(verts[f[0] as usize]);
            let b = Vec3::from_array(verts[f[1] as usize]);
            let c = Vec3::from_array(verts[f[2] as usize]);
            if (b - a).cross(c - a).length_squared() <= 0.0 {
                return false;
            }
            k.sort();
            seen.insert(k, ()).is_none()
        });
        before - self.faces.len()
    }

    /// Apply a normalization to all vertices.
    pub fn transform(&mut self, n: &Normalization) {
        for v in &mut self.vertices {
            *v = n.apply(*v);
        }
    }

    /// The normalization (see [`Normalization`]) of this mesh after `rotation`.
    pub fn normalization(&self, rotation: [[f32; 3]; 3]) -> Normalization {
        let tmp = Normalization {
            rotation,
            center: [0.0; 3],
            scale: 1.0,
        };
        let mut bb = Aabb::empty();
        for f in &self.faces {
            for &i in f {
                bb.add(Vec3::from_array(tmp.apply(self.vertices[i as usize])));
            }
        }
        let d = bb.diagonal();
        Normalization {
            rotation,
            center: bb.center().to_array(),
            scale: if d > 0.0 { 1.0 / d } else { 1.0 },
        }
    }

    /// Normalize in place (rotation, centre, diagonal 1) and return the transform used.
    pub fn normalize(&mut self, rotation: [[f32; 3]; 3]) -> Normalization {
        let n = self.normalization(rotation);
        self.transform(&n);
        n
    }

    /// Unit face normals (right-hand rule on the stored winding); zero for degenerate faces.
    pub fn face_normals(&self) -> Vec<Vec3> {
        (0..self.faces.len())
            .map(|f| {
                let [a, b, c] = self.tri(f);
                (b - a).cross(c - a).normalize_or_zero()
            })
            .collect()
    }

    /// Per-corner shading normals: each corner averages (area-weighted) the normals of the faces
    /// around its vertex whose orientation differs from this face's by less than
    /// `crease_deg` (faces with opposite winding are treated as the same surface seen from
    /// the other side, so sign is ignored). Sharp edges stay sharp; cylinders look round.
    pub fn corner_normals(&self, crease_deg: f32) -> Vec<[Vec3; 3]> {
        let n = self.faces.len();
        let mut fnormal = Vec::with_capacity(n);
        let mut farea = Vec::with_capacity(n);
        for f in 0..n {
            let [a, b, c] = self.tri(f);
            let cr = (b - a).cross(c - a);
            farea.push(cr.length());
            fnormal.push(cr.normalize_or_zero());
        }
        // vertex -> faces (CSR)
        let nv = self.vertices.len();
        let mut count = vec![0u32; nv + 1];
        for f in &self.faces {
            for &i in f {
                count[i as usize + 1] += 1;
            }
        }
        for i in 0..nv {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut adj = vec![0u32; count[nv] as usize];
        for (fi, f) in self.faces.iter().enumerate() {
            for &i in f {
                adj[fill[i as usize] as usize] = fi as u32;
                fill[i as usize] += 1;
            }
        }
        let cos_t = crease_deg.to_radians().cos();
        let mut out = Vec::with_capacity(n);
        for (fi, f) in self.faces.iter().enumerate() {
            let nf = fnormal[fi];
            let mut corners = [nf; 3];
            for (k, &vi) in f.iter().enumerate() {
                let mut acc = Vec3::ZERO;
                for &g in &adj[count[vi as usize] as usize..count[vi as usize + 1] as usize] {
                    let ng = fnormal[g as usize];
                    let d = nf.dot(ng);
                    if d >= cos_t {
                        acc += ng * farea[g as usize];
                    } else if -d >= cos_t && g as usize != fi {
                        acc -= ng * farea[g as usize];
                    }
                }
                let m = acc.normalize_or_zero();
                corners[k] = if m == Vec3::ZERO { nf } else { m };
            }
            out.push(corners);
        }
        out
    }
}

/// Area of a triangle.
#[inline]
pub fn tri_area(t: &[Vec3; 3]) -> f32 {
    0.5 * (t[1] - t[0]).cross(t[2] - t[0]).length()
}

/// Exact Euclidean distance from `p` to triangle `t` (Ericson, Real-Time Collision Detection
/// 5.1.5), evaluated in f64 so that slivers do not lose precision.
pub fn point_triangle_distance(p: Vec3, t: &[Vec3; 3]) -> f32 {
    use glam::DVec3;
    let (p, a, b, c) = (
        p.as_dvec3(),
        t[0].as_dvec3(),
        t[1].as_dvec3(),
        t[2].as_dvec3(),
    );
    let closest = |p: DVec3| -> DVec3 {
        let ab = b - a;
        let ac = c - a;
        let ap = p - a;
        let d1 = ab.dot(ap);
        let d2 = ac.dot(ap);
        if d1 <= 0.0 && d2 <= 0.0 {
            return a;
        }
        let bp = p - b;
        let d3 = ab.dot(bp);
        let d4 = ac.dot(bp);
        if d3 >= 0.0 && d4 <= d3 {
            return b;
        }
        let vc = d1 * d4 - d3 * d2;
        if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
            return a + ab * (d1 / (d1 - d3));
        }
        let cp = p - c;
        let d5 = ab.dot(cp);
        let d6 = ac.dot(cp);
        if d6 >= 0.0 && d5 <= d6 {
            return c;
        }
        let vb = d5 * d2 - d1 * d6;
        if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
            return a + ac * (d2 / (d2 - d6));
        }
        let va = d3 * d6 - d5 * d4;
        if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
            return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
        }
        let denom = 1.0 / (va + vb + vc);
        a + ab * (vb * denom) + ac * (vc * denom)
    };
    (p - closest(p)).length() as f32
}

/// Rotation about +Y by `deg` degrees, row-major.
pub fn rotation_y(deg: f32) -> [[f32; 3]; 3] {
    let (s, c) = deg.to_radians().sin_cos();
    // x' = c x + s z ; z' = -s x + c z
    [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn obj_parsing_handles_negative_indices_slashes_and_polygons() {
        let text = "# c\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nf 1/1/1 2/2/2 3/3/3 4/4/4\nf -4//1 -2//1 -1//1\nf 1 1 2\n";
        let m = TriMesh::parse_obj(text).unwrap();
        assert_eq!(m.vertices.len(), 4);
        assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3], [0, 2, 3]]);
        assert!(TriMesh::parse_obj("v 0 0 0\nf 1 2 3\n").is_err());
    }

    #[test]
    fn normalization_puts_bbox_in_unit_diagonal() {
        let mut m =
            TriMesh::parse_obj("v 1 2 3\nv 5 2 3\nv 1 6 9\nv 100 100 100\nf 1 2 3\n").unwrap();
        let n = m.normalize(Normalization::IDENTITY_ROTATION);
        assert!(n.scale > 0.0);
        let bb = m.bbox();
        assert!((bb.diagonal() - 1.0).abs() < 1e-6);
        assert!(bb.center().length() < 1e-6);
    }

    #[test]
    fn dedupe_removes_flipped_duplicates() {
        let mut m =
            TriMesh::parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 0\nf 1 2 3\nf 3 2 4\nf 1 2 1\n")
                .unwrap();
        assert_eq!(m.faces.len(), 2);
        assert_eq!(m.dedupe_faces(), 1);
        assert_eq!(m.faces.len(), 1);
    }

    #[test]
    fn point_triangle_distance_cases() {
        let t = [Vec3::ZERO, Vec3::X, Vec3::Y];
        assert!((point_triangle_distance(Vec3::new(0.2, 0.2, 0.5), &t) - 0.5).abs() < 1e-6);
        assert!((point_triangle_distance(Vec3::new(-1.0, 0.0, 0.0), &t) - 1.0).abs() < 1e-6);
        assert!(
            (point_triangle_distance(Vec3::new(1.0, 1.0, 0.0), &t) - 0.5f32.sqrt()).abs() < 1e-6
        );
    }
}
