//! Area-uniform surface sampling.
//!
//! Not the core's sampler (`tmnet_lite::topology::sampling`, `docs/sampling.md`) on purpose: a point
//! here comes with its face's normal, the draws go one face and its `(r1, r2)` per point in turn (the
//! parts builder draws through the same `AreaTable` and `point_in_triangle`), the fold is in
//! `f32`, and every dataset written so far (its ground-truth points) is this stream, byte for byte.
//! The face pick is the core's ([`pick_index`]).

use tmnet_lite::topology::sampling::pick_index;

use crate::mesh::TriMesh;
use crate::rng::Rng;
use glam::Vec3;

/// A point cloud with one unit normal per point.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointCloud {
    /// Positions.
    pub points: Vec<[f32; 3]>,
    /// Unit normals (same length as `points`).
    pub normals: Vec<[f32; 3]>,
}

impl PointCloud {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }
    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Serialise as little-endian f32, 6 floats per point: x y z nx ny nz.
    pub fn to_le_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.points.len() * 24);
        for (p, n) in self.points.iter().zip(&self.normals) {
            for v in p.iter().chain(n.iter()) {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        out
    }

    /// Inverse of [`PointCloud::to_le_bytes`].
    pub fn from_le_bytes(bytes: &[u8]) -> Option<PointCloud> {
        if !bytes.len().is_multiple_of(24) {
            return None;
        }
        let n = bytes.len() / 24;
        let mut pc = PointCloud {
            points: Vec::with_capacity(n),
            normals: Vec::with_capacity(n),
        };
        let f = |k: usize| f32::from_le_bytes([bytes[k], bytes[k + 1], bytes[k + 2], bytes[k + 3]]);
        for i in 0..n {
            let o = i * 24;
            pc.points.push([f(o), f(o + 4), f(o + 8)]);
            pc.normals.push([f(o + 12), f(o + 16), f(o + 20)]);
        }
        Some(pc)
    }
}

/// Cumulative (f64) area table over triangles given by `area(i)`.
pub(crate) struct AreaTable {
    cum: Vec<f64>,
}

impl AreaTable {
    pub(crate) fn new(areas: impl Iterator<Item = f64>) -> Self {
        let mut cum = Vec::new();
        let mut acc = 0.0;
        for a in areas {
            acc += a.max(0.0);
            cum.push(acc);
        }
        Self { cum }
    }
    pub(crate) fn total(&self) -> f64 {
        self.cum.last().copied().unwrap_or(0.0)
    }
    /// First index with cum >= x (clipped): the core's face pick,
    /// `tmnet_lite::topology::sampling::pick_index`.
    pub(crate) fn find(&self, x: f64) -> usize {
        pick_index(&self.cum, x)
    }
    /// Draw a triangle index area-proportionally.
    pub(crate) fn draw(&self, rng: &mut Rng) -> usize {
        self.find(rng.next_f64() * self.total())
    }
}

/// A uniformly distributed point in triangle `t` (the reflection method of the authors'
/// `utils.py`: draw r1, r2; if r1 + r2 > 1 use 1-r1, 1-r2).
#[inline]
pub(crate) fn point_in_triangle(t: &[Vec3; 3], rng: &mut Rng) -> Vec3 {
    let mut r1 = rng.next_f64() as f32;
    let mut r2 = rng.next_f64() as f32;
    if r1 + r2 > 1.0 {
        r1 = 1.0 - r1;
        r2 = 1.0 - r2;
    }
    t[0] + (t[1] - t[0]) * r1 + (t[2] - t[0]) * r2
}

/// `n` points distributed area-uniformly over the triangles of `mesh`, with the unit normal of
/// the triangle each point lies on (right-hand rule on the stored winding). Deterministic in
/// `seed`. Faces of zero area are never chosen. Returns an empty cloud if the mesh has no area.
pub fn sample_surface(mesh: &TriMesh, n: usize, seed: u64) -> PointCloud {
    let table =
        AreaTable::new((0..mesh.faces.len()).map(|f| crate::mesh::tri_area(&mesh.tri(f)) as f64));
    let mut pc = PointCloud::default();
    if table.total().is_nan() || table.total() <= 0.0 {
        return pc;
    }
    let mut rng = Rng::new(seed);
    pc.points.reserve(n);
    pc.normals.reserve(n);
    for _ in 0..n {
        let f = table.draw(&mut rng);
        let t = mesh.tri(f);
        let p = point_in_triangle(&t, &mut rng);
        let nrm = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero();
        pc.points.push(p.to_array());
        pc.normals.push(nrm.to_array());
    }
    pc
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sampling_is_area_proportional_and_deterministic() {
        // Two triangles with areas 0.5 and 1.5.
        let m = TriMesh::parse_obj(
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 3 0 1\nv 0 1 1\nf 1 2 3\nf 4 5 6\n",
        )
        .unwrap();
        let pc = sample_surface(&m, 20000, 7);
        assert_eq!(pc, sample_surface(&m, 20000, 7));
        let upper = pc.points.iter().filter(|p| p[2] > 0.5).count() as f32 / 20000.0;
        assert!((upper - 0.75).abs() < 0.02, "{upper}");
        for n in &pc.normals {
            assert!((Vec3::from_array(*n).length() - 1.0).abs() < 1e-5);
        }
        let bytes = pc.to_le_bytes();
        assert_eq!(PointCloud::from_le_bytes(&bytes).unwrap(), pc);
    }
}
