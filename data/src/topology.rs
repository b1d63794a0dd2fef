//! Voxel topology estimates: occupancy grids, binary closing, cavity filling, the Euler
//! characteristic of the union of closed voxel cubes (26-connected foreground), and a
//! "genus" = number of tunnels = components - Euler characteristic (after filling cavities).
//!
//! This follows the `genus64` column of `shared/data/manifest.tsv`: 64^3 occupancy of the
//! bounding cube, one 3x3x3 closing, cavities filled, tunnels = components - Euler number. It
//! counts handles and holes larger than about 1/64 of the largest bbox side (the gaps between
//! chair back slats, a mug handle). The same estimate also orients real-mesh normals
//! ([`orient_normals`]).

use crate::mesh::{Aabb, TriMesh};
use crate::sample::{sample_surface, PointCloud};
use glam::Vec3;

/// Resolution used for the dataset's genus estimates.
pub const GENUS_RES: usize = 64;
const PAD: usize = 2;

/// A cubic boolean grid with a padding of 2 empty voxels on every side.
#[derive(Clone, Debug)]
pub struct VoxelGrid {
    /// Cells per axis including padding.
    pub n: usize,
    /// World position of the corner of cell (0,0,0).
    pub origin: Vec3,
    /// Cell size.
    pub voxel: f32,
    data: Vec<bool>,
}

impl VoxelGrid {
    /// A `res`^3 grid (plus padding) over the cube of side = largest bbox side, centred on the
    /// bbox centre.
    pub fn for_bbox(bb: &Aabb, res: usize) -> VoxelGrid {
        let side = bb.size().max_element().max(1e-9);
        let voxel = side / res as f32;
        let n = res + 2 * PAD;
        let origin = bb.center() - Vec3::splat(side * 0.5) - Vec3::splat(PAD as f32 * voxel);
        VoxelGrid {
            n,
            origin,
            voxel,
            data: vec![false; n * n * n],
        }
    }

    #[inline]
    fn idx(&self, i: usize, j: usize, k: usize) -> usize {
        (k * self.n + j) * self.n + i
    }
    /// Cell value.
    #[inline]
    pub fn get(&self, i: usize, j: usize, k: usize) -> bool {
        self.data[self.idx(i, j, k)]
    }
    /// Set a cell.
    #[inline]
    pub fn set(&mut self, i: usize, j: usize, k: usize, v: bool) {
        let id = self.idx(i, j, k);
        self.data[id] = v;
    }
    /// Centre of a cell.
    pub fn center(&self, i: usize, j: usize, k: usize) -> Vec3 {
        self.origin + Vec3::new(i as f32 + 0.5, j as f32 + 0.5, k as f32 + 0.5) * self.voxel
    }
    /// Cell containing `p` (clamped to the grid).
    pub fn cell(&self, p: Vec3) -> [usize; 3] {
        let q = (p - self.origin) / self.voxel;
        let c = |x: f32| (x.floor().max(0.0) as usize).min(self.n - 1);
        [c(q.x), c(q.y), c(q.z)]
    }
    /// Inclusive cell ranges covering the box [lo, hi] (clamped).
    pub fn index_range(&self, lo: Vec3, hi: Vec3) -> ([usize; 3], [usize; 3]) {
        (self.cell(lo), self.cell(hi))
    }
    /// Number of set cells.
    pub fn count(&self) -> usize {
        self.data.iter().filter(|b| **b).count()
    }

    /// Mark the cells containing the points.
    pub fn mark_points(&mut self, pts: &[[f32; 3]]) {
        for p in pts {
            let [i, j, k] = self.cell(Vec3::from_array(*p));
            self.set(i, j, k, true);
        }
    }

    fn morph(&self, dilate: bool) -> VoxelGrid {
        // Separable 3x3x3 cube: three 1D passes.
        let n = self.n;
        let mut cur = self.data.clone();
        let mut nxt = vec![false; cur.len()];
        let strides = [1usize, n, n * n];
        for (axis, &st) in strides.iter().enumerate() {
            for k in 0..n {
                for j in 0..n {
                    for i in 0..n {
                        let id = (k * n + j) * n + i;
                        let c = [i, j, k][axis];
                        let mut v = cur[id];
                        if dilate {
                            if c > 0 {
                                v |= cur[id - st];
                            }
                            if c + 1 < n {
                                v |= cur[id + st];
                            }
                        } else {
                            // cells outside the grid count as empty
                            v &= c > 0 && cur[id - st];
                            v &= c + 1 < n && cur[id + st];
                            v &= cur[id];
                        }
                        nxt[id] = v;
                    }
                }
            }
            std::mem::swap(&mut cur, &mut nxt);
        }
        VoxelGrid {
            n,
            origin: self.origin,
            voxel: self.voxel,
            data: cur,
        }
    }

    /// Binary closing with a 3x3x3 cube (dilation then erosion).
    pub fn closing(&self) -> VoxelGrid {
        self.morph(true).morph(false)
    }

    /// Cells reachable from the grid border through empty cells (6-connectivity).
    pub fn exterior(&self) -> Vec<bool> {
        let n = self.n;
        let mut ext = vec![false; self.data.len()];
        let mut stack = Vec::new();
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    if (i == 0 || j == 0 || k == 0 || i == n - 1 || j == n - 1 || k == n - 1)
                        && !self.get(i, j, k)
                    {
                        let id = self.idx(i, j, k);
                        ext[id] = true;
                        stack.push((i, j, k));
                    }
                }
            }
        }
        while let Some((i, j, k)) = stack.pop() {
            let visit = |a: usize,
                         b: usize,
                         c: usize,
                         ext: &mut Vec<bool>,
                         stack: &mut Vec<(usize, usize, usize)>| {
                let id = self.idx(a, b, c);
                if !ext[id] && !self.data[id] {
                    ext[id] = true;
                    stack.push((a, b, c));
                }
            };
            if i > 0 {
                visit(i - 1, j, k, &mut ext, &mut stack);
            }
            if i + 1 < n {
                visit(i + 1, j, k, &mut ext, &mut stack);
            }
            if j > 0 {
                visit(i, j - 1, k, &mut ext, &mut stack);
            }
            if j + 1 < n {
                visit(i, j + 1, k, &mut ext, &mut stack);
            }
            if k > 0 {
                visit(i, j, k - 1, &mut ext, &mut stack);
            }
            if k + 1 < n {
                visit(i, j, k + 1, &mut ext, &mut stack);
            }
        }
        ext
    }

    /// Fill every empty cell not connected to the border (cavities).
    pub fn fill_cavities(&mut self) {
        let ext = self.exterior();
        for (d, e) in self.data.iter_mut().zip(ext) {
            *d = !e;
        }
    }

    /// Euler characteristic of the union of the closed cubes of set cells (V - E + F - C).
    pub fn euler(&self) -> i64 {
        let n = self.n;
        let g = |i: isize, j: isize, k: isize| -> bool {
            if i < 0 || j < 0 || k < 0 || i >= n as isize || j >= n as isize || k >= n as isize {
                false
            } else {
                self.data[(k as usize * n + j as usize) * n + i as usize]
            }
        };
        let (mut v, mut e, mut f, mut c) = (0i64, 0i64, 0i64, 0i64);
        let m = n as isize;
        // lattice points (i,j,k) in 0..=n, cell (i,j,k) has corners i..i+1
        for k in 0..=m {
            for j in 0..=m {
                for i in 0..=m {
                    // vertex: any of the 8 cells around it
                    let mut any = false;
                    'o: for dk in -1..=0 {
                        for dj in -1..=0 {
                            for di in -1..=0 {
                                if g(i + di, j + dj, k + dk) {
                                    any = true;
                                    break 'o;
                                }
                            }
                        }
                    }
                    if !any {
                        continue; // no incident cell: no edges/faces from this corner either
                    }
                    v += 1;
                    // edges starting at this lattice point along +x, +y, +z
                    // x-edge (i..i+1, j, k): cells (i, j-1..j, k-1..k)
                    if g(i, j - 1, k - 1) || g(i, j, k - 1) || g(i, j - 1, k) || g(i, j, k) {
                        e += 1;
                    }
                    if g(i - 1, j, k - 1) || g(i, j, k - 1) || g(i - 1, j, k) || g(i, j, k) {
                        e += 1;
                    }
                    if g(i - 1, j - 1, k) || g(i, j - 1, k) || g(i - 1, j, k) || g(i, j, k) {
                        e += 1;
                    }
                    // faces with lowest corner here: xy-face (normal z): cells (i,j,k-1),(i,j,k)
                    if g(i, j, k - 1) || g(i, j, k) {
                        f += 1;
                    }
                    if g(i, j - 1, k) || g(i, j, k) {
                        f += 1;
                    }
                    if g(i - 1, j, k) || g(i, j, k) {
                        f += 1;
                    }
                    if g(i, j, k) {
                        c += 1;
                    }
                }
            }
        }
        v - e + f - c
    }

    /// Number of 26-connected components of set cells.
    pub fn components(&self) -> usize {
        let n = self.n as isize;
        let mut seen = vec![false; self.data.len()];
        let mut comps = 0;
        let mut stack = Vec::new();
        for start in 0..self.data.len() {
            if !self.data[start] || seen[start] {
                continue;
            }
            comps += 1;
            seen[start] = true;
            stack.push(start);
            while let Some(id) = stack.pop() {
                let i = (id % self.n) as isize;
                let j = ((id / self.n) % self.n) as isize;
                let k = (id / (self.n * self.n)) as isize;
                for dk in -1..=1 {
                    for dj in -1..=1 {
                        for di in -1..=1 {
                            let (a, b, c) = (i + di, j + dj, k + dk);
                            if a < 0 || b < 0 || c < 0 || a >= n || b >= n || c >= n {
                                continue;
                            }
                            let nid = ((c * n + b) * n + a) as usize;
                            if self.data[nid] && !seen[nid] {
                                seen[nid] = true;
                                stack.push(nid);
                            }
                        }
                    }
                }
            }
        }
        comps
    }

    /// Tunnels (first Betti number) after filling cavities: components - Euler characteristic.
    pub fn genus(&self) -> i64 {
        let mut g = self.clone();
        g.fill_cavities();
        g.components() as i64 - g.euler()
    }
}

/// Genus estimate of a (possibly open, non-manifold) triangle mesh: `samples` area-uniform
/// surface points -> `res`^3 occupancy -> 3x3x3 closing -> cavities filled -> tunnels.
pub fn mesh_genus(mesh: &TriMesh, res: usize, samples: usize, seed: u64) -> (i64, VoxelGrid) {
    let pc = sample_surface(mesh, samples, seed);
    let mut g = VoxelGrid::for_bbox(&mesh.bbox(), res);
    g.mark_points(&pc.points);
    let g = g.closing();
    (g.genus(), g)
}

/// Counts from [`orient_normals`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct OrientStats {
    /// Normals that already pointed to the exterior.
    pub kept: usize,
    /// Normals flipped to point to the exterior.
    pub flipped: usize,
    /// Normals where neither side (or both sides) is exterior (thin sheets, inner cavities).
    pub ambiguous: usize,
}

/// Make normals point away from the solid: a normal is flipped when stepping along it leads
/// into the solid/surface band of the (closed) occupancy grid while stepping against it leads
/// to the exterior. Ambiguous cases (both sides exterior: thin sheets) are left unchanged.
pub fn orient_normals(pc: &mut PointCloud, grid: &VoxelGrid) -> OrientStats {
    let ext = grid.exterior();
    let is_ext = |p: Vec3| -> bool {
        let [i, j, k] = grid.cell(p);
        ext[(k * grid.n + j) * grid.n + i]
    };
    let mut st = OrientStats::default();
    for (p, n) in pc.points.iter().zip(pc.normals.iter_mut()) {
        let p = Vec3::from_array(*p);
        let nn = Vec3::from_array(*n);
        let mut decided = false;
        for step in [1.5f32, 2.5, 3.5] {
            let d = step * grid.voxel;
            let (a, b) = (is_ext(p + nn * d), is_ext(p - nn * d));
            if a && !b {
                st.kept += 1;
                decided = true;
                break;
            }
            if b && !a {
                *n = (-nn).to_array();
                st.flipped += 1;
                decided = true;
                break;
            }
            if a && b {
                break; // thin sheet: both sides are outside
            }
        }
        if !decided {
            st.ambiguous += 1;
        }
    }
    st
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::parts::{Assembly, PartsShape};
    use crate::render::Material;

    #[test]
    fn genus_of_simple_solids() {
        let mut a = Assembly::new();
        a.cbox(Vec3::ZERO, Vec3::new(1.0, 0.5, 0.5), 0);
        let s = PartsShape::new(a, vec![Material::default()]);
        let g = s.occupancy(32);
        assert_eq!(g.euler(), 1);
        assert_eq!(g.genus(), 0);

        // A square frame of four bars: one tunnel.
        let mut a = Assembly::new();
        a.aabox(Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 0.1, 0.1), 0);
        a.aabox(Vec3::new(0.0, 0.9, 0.0), Vec3::new(1.0, 1.0, 0.1), 0);
        a.aabox(Vec3::new(0.0, 0.0, 0.0), Vec3::new(0.1, 1.0, 0.1), 0);
        a.aabox(Vec3::new(0.9, 0.0, 0.0), Vec3::new(1.0, 1.0, 0.1), 0);
        let s = PartsShape::new(a, vec![Material::default()]);
        assert_eq!(s.occupancy(32).genus(), 1);

        // A hollow box (cavity) has genus 0 after filling.
        let mut g = VoxelGrid::for_bbox(
            &Aabb {
                min: Vec3::ZERO,
                max: Vec3::ONE,
            },
            8,
        );
        for k in 2..10 {
            for j in 2..10 {
                for i in 2..10 {
                    let border = i == 2 || j == 2 || k == 2 || i == 9 || j == 9 || k == 9;
                    g.set(i, j, k, border);
                }
            }
        }
        assert_eq!(g.euler(), 2);
        assert_eq!(g.genus(), 0);
    }
}
