//! Convex parts and their assembly into procedural objects.
//!
//! Every procedural object is a union of closed **convex polytopes** ("parts"): boxes, prisms,
//! cylinders, cone frusta, lofts between homothetic polygons (wings, fuselage sections) and the
//! segments of torus arcs (handles, trigger guards, bent tubes). A part's surface is exactly
//! its triangles and its inside test is exactly the intersection of its face planes, so the
//! ground truth is consistent with the rendered mesh to float precision:
//!
//! * a GT sample is drawn area-uniformly over all parts' triangles and **rejected if it lies
//!   inside or on the boundary of any other part** (`max plane distance <= tol`), which removes
//!   every sample inside another part and every sample on faces where two parts touch (e.g.
//!   the shared caps of consecutive torus segments, the top of a leg glued under a seat);
//! * its normal is the outward normal of the triangle it was drawn on.

use crate::mesh::{Aabb, Normalization, TriMesh};
use crate::render::Material;
use crate::rng::Rng;
use crate::sample::{point_in_triangle, AreaTable, PointCloud};
use crate::topology::VoxelGrid;
use crate::{Error, Result};
use glam::{Mat3, Vec3, Vec4};
use std::f32::consts::TAU;

/// One closed convex polytope.
#[derive(Clone, Debug)]
pub struct ConvexPart {
    /// Vertices.
    pub verts: Vec<Vec3>,
    /// Outward-wound triangles.
    pub tris: Vec<[u32; 3]>,
    /// Index into the object's material list.
    pub material: u16,
    planes: Vec<Vec4>,
    bb: Aabb,
    centroid: Vec3,
}

impl ConvexPart {
    /// The closed prism/loft between two rings of corresponding vertices (each ring planar and
    /// convex, ring1 a homothety or mirror image of ring0 so that side quads are planar).
    pub fn from_rings(ring0: &[Vec3], ring1: &[Vec3], material: u16) -> ConvexPart {
        assert_eq!(ring0.len(), ring1.len());
        let n = ring0.len() as u32;
        assert!(n >= 3);
        let mut verts = ring0.to_vec();
        verts.extend_from_slice(ring1);
        let mut tris = Vec::with_capacity(4 * n as usize);
        for k in 1..n - 1 {
            tris.push([0, k, k + 1]);
            tris.push([n, n + k, n + k + 1]);
        }
        for i in 0..n {
            let j = (i + 1) % n;
            tris.push([i, j, n + j]);
            tris.push([i, n + j, n + i]);
        }
        let mut p = ConvexPart {
            verts,
            tris,
            material,
            planes: Vec::new(),
            bb: Aabb::empty(),
            centroid: Vec3::ZERO,
        };
        p.finalize();
        p
    }

    /// Orient triangles outwards, compute planes, bbox and centroid. Call after moving vertices.
    pub fn finalize(&mut self) {
        let c = self.verts.iter().copied().sum::<Vec3>() / self.verts.len() as f32;
        self.centroid = c;
        let mut bb = Aabb::empty();
        for v in &self.verts {
            bb.add(*v);
        }
        self.bb = bb;
        let mut tris = Vec::with_capacity(self.tris.len());
        let mut planes: Vec<Vec4> = Vec::new();
        let scale = bb.diagonal().max(1e-12);
        for t in &self.tris {
            let (a, b, cc) = (
                self.verts[t[0] as usize],
                self.verts[t[1] as usize],
                self.verts[t[2] as usize],
            );
            let cr = (b - a).cross(cc - a);
            if cr.length() <= 1e-12 * scale * scale {
                continue; // degenerate
            }
            let centre = (a + b + cc) / 3.0;
            let (t, n) = if cr.dot(centre - c) < 0.0 {
                ([t[0], t[2], t[1]], -cr)
            } else {
                (*t, cr)
            };
            tris.push(t);
            let n = n.normalize();
            let d = -n.dot(centre);
            if !planes
                .iter()
                .any(|q| q.truncate().dot(n) > 1.0 - 1e-7 && (q.w - d).abs() < 1e-7 * scale)
            {
                planes.push(n.extend(d));
            }
        }
        self.tris = tris;
        self.planes = planes;
    }

    /// Signed "distance" to the polytope: the maximum over face planes of the signed plane
    /// distance. Negative strictly inside, 0 on the boundary, positive outside (and a lower
    /// bound of the true distance outside).
    #[inline]
    pub fn plane_distance(&self, p: Vec3) -> f32 {
        let mut m = f32::NEG_INFINITY;
        for q in &self.planes {
            let d = q.x * p.x + q.y * p.y + q.z * p.z + q.w;
            if d > m {
                m = d;
            }
        }
        m
    }

    /// True if `p` is inside the part or within `tol` of its boundary.
    #[inline]
    pub fn contains(&self, p: Vec3, tol: f32) -> bool {
        p.x >= self.bb.min.x - tol
            && p.y >= self.bb.min.y - tol
            && p.z >= self.bb.min.z - tol
            && p.x <= self.bb.max.x + tol
            && p.y <= self.bb.max.y + tol
            && p.z <= self.bb.max.z + tol
            && self.plane_distance(p) <= tol
    }

    /// Bounding box.
    pub fn bbox(&self) -> Aabb {
        self.bb
    }

    /// Vertex centroid (an interior point).
    pub fn centroid(&self) -> Vec3 {
        self.centroid
    }

    /// Face planes (n.xyz, d) with `n . p + d` the signed distance.
    pub fn planes(&self) -> &[Vec4] {
        &self.planes
    }

    /// Largest violation of convexity: max over vertices and planes of the plane distance
    /// (0 for an exactly convex polytope).
    pub fn convexity_error(&self) -> f32 {
        let mut e = 0f32;
        for v in &self.verts {
            e = e.max(self.plane_distance(*v));
        }
        e
    }
}

/// An orthonormal pair perpendicular to `axis`.
pub fn perpendicular_basis(axis: Vec3) -> (Vec3, Vec3) {
    let a = axis.normalize();
    let helper = if a.y.abs() < 0.9 { Vec3::Y } else { Vec3::X };
    let e1 = helper.cross(a).normalize();
    let e2 = a.cross(e1);
    (e1, e2)
}

/// Builder for a union of convex parts plus its materials.
#[derive(Clone, Debug, Default)]
pub struct Assembly {
    /// Parts.
    pub parts: Vec<ConvexPart>,
}

impl Assembly {
    /// New empty assembly.
    pub fn new() -> Self {
        Self::default()
    }

    /// Add a part.
    pub fn push(&mut self, p: ConvexPart) {
        self.parts.push(p);
    }

    /// Axis-aligned box from two corners.
    pub fn aabox(&mut self, min: Vec3, max: Vec3, mat: u16) {
        self.obox((min + max) * 0.5, (max - min) * 0.5, Mat3::IDENTITY, mat);
    }

    /// Axis-aligned box from centre and full size.
    pub fn cbox(&mut self, center: Vec3, size: Vec3, mat: u16) {
        self.obox(center, size * 0.5, Mat3::IDENTITY, mat);
    }

    /// Oriented box: centre, half extents, rotation (columns = box axes).
    pub fn obox(&mut self, c: Vec3, h: Vec3, r: Mat3, mat: u16) {
        let (ax, ay, az) = (r.x_axis * h.x, r.y_axis * h.y, r.z_axis * h.z);
        let ring0 = [
            c - ax - ay - az,
            c + ax - ay - az,
            c + ax + ay - az,
            c - ax + ay - az,
        ];
        let ring1 = ring0.map(|p| p + 2.0 * az);
        self.push(ConvexPart::from_rings(&ring0, &ring1, mat));
    }

    /// A box-section beam from `a` to `b` (centre line), cross-section `w` x `t`; the `w` side
    /// is perpendicular to the beam and as horizontal as possible.
    pub fn beam(&mut self, a: Vec3, b: Vec3, w: f32, t: f32, mat: u16) {
        let d = b - a;
        let len = d.length();
        let ax = d / len;
        let mut side = Vec3::Y.cross(ax);
        if side.length_squared() < 1e-8 {
            side = Vec3::X;
        }
        let side = side.normalize();
        let up = ax.cross(side);
        self.obox(
            (a + b) * 0.5,
            Vec3::new(len * 0.5, w * 0.5, t * 0.5),
            Mat3::from_cols(ax, side, up),
            mat,
        );
    }

    /// Cone frustum (n-gon) between centres `a` and `b` with radii `r0`, `r1`.
    pub fn frustum(&mut self, a: Vec3, b: Vec3, r0: f32, r1: f32, n: usize, mat: u16) {
        let (e1, e2) = perpendicular_basis(b - a);
        let ring = |c: Vec3, r: f32| -> Vec<Vec3> {
            (0..n)
                .map(|k| {
                    let t = TAU * (k as f32 + 0.5) / n as f32;
                    c + (e1 * t.cos() + e2 * t.sin()) * r
                })
                .collect()
        };
        self.push(ConvexPart::from_rings(
            &ring(a, r0),
            &ring(b, r1.max(1e-4)),
            mat,
        ));
    }

    /// Cylinder (n-gon prism).
    pub fn cylinder(&mut self, a: Vec3, b: Vec3, r: f32, n: usize, mat: u16) {
        self.frustum(a, b, r, r, n, mat);
    }

    /// Elliptic cylinder / frustum with axes along given directions (`ex` radius `rx`, `ey`
    /// radius `ry` at `a`; both scaled by `s` at `b`).
    #[allow(clippy::too_many_arguments)]
    pub fn elliptic_frustum(
        &mut self,
        a: Vec3,
        b: Vec3,
        ex: Vec3,
        ey: Vec3,
        rx: f32,
        ry: f32,
        s: f32,
        n: usize,
        mat: u16,
    ) {
        let ring = |c: Vec3, k: f32| -> Vec<Vec3> {
            (0..n)
                .map(|i| {
                    let t = TAU * (i as f32 + 0.5) / n as f32;
                    c + (ex * (t.cos() * rx) + ey * (t.sin() * ry)) * k
                })
                .collect()
        };
        self.push(ConvexPart::from_rings(
            &ring(a, 1.0),
            &ring(b, s.max(1e-3)),
            mat,
        ));
    }

    /// Extrude a convex 2D polygon (coordinates along `u`, `v` from `origin`) by `depth` along
    /// `u x v`, optionally scaling the far face by `s` about `origin` + depth and shifting it
    /// by `shift` (a loft between homothetic polygons: wings, fins, stocks).
    #[allow(clippy::too_many_arguments)]
    pub fn loft(
        &mut self,
        origin: Vec3,
        u: Vec3,
        v: Vec3,
        poly: &[[f32; 2]],
        depth: f32,
        s: f32,
        shift: Vec3,
        mat: u16,
    ) {
        let n = u.cross(v).normalize();
        let ring0: Vec<Vec3> = poly.iter().map(|p| origin + u * p[0] + v * p[1]).collect();
        let ring1: Vec<Vec3> = poly
            .iter()
            .map(|p| origin + n * depth + shift + (u * p[0] + v * p[1]) * s)
            .collect();
        self.push(ConvexPart::from_rings(&ring0, &ring1, mat));
    }

    /// A torus arc: centre line is the circle of radius `big_r` around `c` in the plane spanned
    /// by `u`, `v` (angles from `a0` to `a1`, radians, measured from `u` towards `v`); tube
    /// cross-section an `ntube`-gon ellipse with radius `r_rad` in the radial direction and
    /// `r_ax` along `u x v`. Built from `nseg` convex segments.
    #[allow(clippy::too_many_arguments)]
    pub fn torus_arc(
        &mut self,
        c: Vec3,
        u: Vec3,
        v: Vec3,
        big_r: f32,
        r_rad: f32,
        r_ax: f32,
        a0: f32,
        a1: f32,
        nseg: usize,
        ntube: usize,
        mat: u16,
    ) {
        let w = u.cross(v).normalize();
        let ring = |th: f32| -> Vec<Vec3> {
            let er = u * th.cos() + v * th.sin();
            let cc = c + er * big_r;
            (0..ntube)
                .map(|k| {
                    let p = TAU * (k as f32 + 0.5) / ntube as f32;
                    cc + er * (r_rad * p.cos()) + w * (r_ax * p.sin())
                })
                .collect()
        };
        let mut prev = ring(a0);
        for s in 1..=nseg {
            let th = a0 + (a1 - a0) * s as f32 / nseg as f32;
            let next = ring(th);
            self.push(ConvexPart::from_rings(&prev, &next, mat));
            prev = next;
        }
    }

    /// A hollow tube wall (open at both ends) around the axis `a`->`b`: `nseg` annular
    /// sectors with inner/outer radii at `a` and the same radii scaled by `s` at `b`.
    #[allow(clippy::too_many_arguments)]
    pub fn tube_wall(
        &mut self,
        a: Vec3,
        b: Vec3,
        r_in: f32,
        r_out: f32,
        s: f32,
        nseg: usize,
        mat: u16,
    ) {
        let (e1, e2) = perpendicular_basis(b - a);
        for k in 0..nseg {
            let t0 = TAU * k as f32 / nseg as f32;
            let t1 = TAU * (k + 1) as f32 / nseg as f32;
            let d0 = e1 * t0.cos() + e2 * t0.sin();
            let d1 = e1 * t1.cos() + e2 * t1.sin();
            let ring0 = [a + d0 * r_in, a + d1 * r_in, a + d1 * r_out, a + d0 * r_out];
            let ring1 = [
                b + d0 * r_in * s,
                b + d1 * r_in * s,
                b + d1 * r_out * s,
                b + d0 * r_out * s,
            ];
            self.push(ConvexPart::from_rings(&ring0, &ring1, mat));
        }
    }

    /// Bounding box over all parts.
    pub fn bbox(&self) -> Aabb {
        let mut bb = Aabb::empty();
        for p in &self.parts {
            bb.add(p.bb.min);
            bb.add(p.bb.max);
        }
        bb
    }
}

/// A procedural object: convex parts, materials, normalized to the dataset convention.
#[derive(Clone, Debug)]
pub struct PartsShape {
    /// Parts (normalized coordinates).
    pub parts: Vec<ConvexPart>,
    /// Materials referenced by `ConvexPart::material`.
    pub materials: Vec<Material>,
    /// Transform that was applied (from generator units).
    pub normalization: Normalization,
}

/// Tolerance (object units, bbox diagonal 1) for "on the boundary of another part".
pub const CONTACT_TOL: f32 = 1e-6;

impl PartsShape {
    /// Normalize an assembly (bbox centre at origin, diagonal 1; generators already build in
    /// the +Y-up, front-towards--Z convention so no rotation is applied).
    pub fn new(asm: Assembly, materials: Vec<Material>) -> PartsShape {
        let bb = asm.bbox();
        let scale = 1.0 / bb.diagonal();
        let c = bb.center();
        let mut parts = asm.parts;
        for p in &mut parts {
            for v in &mut p.verts {
                *v = (*v - c) * scale;
            }
            p.finalize();
        }
        PartsShape {
            parts,
            materials,
            normalization: Normalization {
                rotation: Normalization::IDENTITY_ROTATION,
                center: c.to_array(),
                scale,
            },
        }
    }

    /// The union of all parts' triangles as one mesh (parts are not merged), with the material
    /// and part index of every face.
    pub fn mesh(&self) -> (TriMesh, Vec<u16>, Vec<u32>) {
        let mut m = TriMesh::default();
        let mut mats = Vec::new();
        let mut owner = Vec::new();
        for (pi, p) in self.parts.iter().enumerate() {
            let off = m.vertices.len() as u32;
            m.vertices.extend(p.verts.iter().map(|v| v.to_array()));
            for t in &p.tris {
                m.faces.push([t[0] + off, t[1] + off, t[2] + off]);
                mats.push(p.material);
                owner.push(pi as u32);
            }
        }
        (m, mats, owner)
    }

    /// True if `p` is inside (or on the boundary of) any part other than `skip`.
    pub fn inside_other(&self, p: Vec3, skip: usize, tol: f32) -> bool {
        self.parts
            .iter()
            .enumerate()
            .any(|(j, q)| j != skip && q.contains(p, tol))
    }

    /// `n` area-uniform samples of the outer surface of the union, with outward normals, and
    /// the index of the part each sample lies on. Deterministic in `seed`.
    pub fn sample_outer(&self, n: usize, seed: u64) -> Result<(PointCloud, Vec<u32>)> {
        let mut tris: Vec<(u32, [Vec3; 3])> = Vec::new();
        for (pi, p) in self.parts.iter().enumerate() {
            for t in &p.tris {
                tris.push((
                    pi as u32,
                    [
                        p.verts[t[0] as usize],
                        p.verts[t[1] as usize],
                        p.verts[t[2] as usize],
                    ],
                ));
            }
        }
        let table = AreaTable::new(tris.iter().map(|(_, t)| crate::mesh::tri_area(t) as f64));
        let mut rng = Rng::new(seed);
        let mut pc = PointCloud {
            points: Vec::with_capacity(n),
            normals: Vec::with_capacity(n),
        };
        let mut owner = Vec::with_capacity(n);
        let max_draws = n.saturating_mul(200).max(1000);
        let mut draws = 0usize;
        while pc.points.len() < n {
            draws += 1;
            if draws > max_draws {
                return Err(Error::new(format!(
                    "outer-surface sampling accepted only {} of {} draws",
                    pc.points.len(),
                    draws
                )));
            }
            let k = table.draw(&mut rng);
            let (pi, t) = &tris[k];
            let p = point_in_triangle(t, &mut rng);
            if self.inside_other(p, *pi as usize, CONTACT_TOL) {
                continue;
            }
            let nrm = (t[1] - t[0]).cross(t[2] - t[0]).normalize();
            pc.points.push(p.to_array());
            pc.normals.push(nrm.to_array());
            owner.push(*pi);
        }
        Ok((pc, owner))
    }

    /// Solid occupancy on a `res`^3 grid over the bounding cube: a voxel is set when its centre
    /// lies within half a voxel (plane distance) of some part, so parts thinner than a voxel
    /// are not lost.
    pub fn occupancy(&self, res: usize) -> VoxelGrid {
        let mut bb = Aabb::empty();
        for p in &self.parts {
            bb.add(p.bb.min);
            bb.add(p.bb.max);
        }
        let mut g = VoxelGrid::for_bbox(&bb, res);
        let h = g.voxel;
        for part in &self.parts {
            let (lo, hi) =
                g.index_range(part.bb.min - Vec3::splat(h), part.bb.max + Vec3::splat(h));
            for k in lo[2]..=hi[2] {
                for j in lo[1]..=hi[1] {
                    for i in lo[0]..=hi[0] {
                        if g.get(i, j, k) {
                            continue;
                        }
                        let c = g.center(i, j, k);
                        if part.plane_distance(c) <= 0.5 * h {
                            g.set(i, j, k, true);
                        }
                    }
                }
            }
        }
        g
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primitives_are_convex_and_outward() {
        let mut a = Assembly::new();
        a.cbox(Vec3::ZERO, Vec3::new(1.0, 0.2, 0.3), 0);
        a.frustum(Vec3::ZERO, Vec3::new(0.3, 1.0, 0.1), 0.2, 0.1, 16, 0);
        a.torus_arc(
            Vec3::ZERO,
            Vec3::X,
            Vec3::Y,
            0.5,
            0.08,
            0.05,
            -1.0,
            3.5,
            12,
            10,
            0,
        );
        a.tube_wall(Vec3::ZERO, Vec3::Y, 0.3, 0.34, 1.2, 20, 0);
        a.loft(
            Vec3::ZERO,
            Vec3::Z,
            Vec3::Y,
            &[[0.0, 0.0], [0.3, 0.03], [1.0, 0.0], [0.3, -0.02]],
            0.8,
            0.4,
            Vec3::new(0.0, 0.1, 0.3),
            0,
        );
        a.beam(Vec3::ZERO, Vec3::new(0.2, 0.5, 0.7), 0.05, 0.02, 0);
        for p in &a.parts {
            assert!(
                p.convexity_error() < 1e-5,
                "convexity {}",
                p.convexity_error()
            );
            assert!(p.plane_distance(p.centroid()) < 0.0);
            for t in &p.tris {
                let (x, y, z) = (
                    p.verts[t[0] as usize],
                    p.verts[t[1] as usize],
                    p.verts[t[2] as usize],
                );
                assert!((y - x).cross(z - x).dot((x + y + z) / 3.0 - p.centroid()) > 0.0);
            }
        }
    }

    #[test]
    fn outer_sampling_rejects_contact_and_interior() {
        // Two boxes: B sits on A and overlaps it a bit.
        let mut a = Assembly::new();
        a.aabox(Vec3::new(-0.5, 0.0, -0.5), Vec3::new(0.5, 0.2, 0.5), 0);
        a.aabox(Vec3::new(-0.1, 0.1, -0.1), Vec3::new(0.1, 1.0, 0.1), 0);
        let s = PartsShape::new(a, vec![Material::default()]);
        let (pc, owner) = s.sample_outer(5000, 3).unwrap();
        for (p, o) in pc.points.iter().zip(&owner) {
            let p = Vec3::from_array(*p);
            for (j, q) in s.parts.iter().enumerate() {
                if j != *o as usize {
                    assert!(q.plane_distance(p) > 0.0);
                }
            }
        }
    }
}
