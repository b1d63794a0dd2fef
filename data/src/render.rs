//! A small software rasterizer that produces R2N2-style inputs: square RGBA8, object centred,
//! transparent background with black RGB under alpha 0, straight (non-premultiplied) alpha,
//! perspective camera ([`Camera`]), Lambert + ambient (+ a weak Blinn highlight) shading with
//! smooth normals across soft edges, two-sided lighting (meshes need not be closed or
//! consistently wound), and antialiased edges by `s x s` supersampling (default 3x3).
//!
//! Everything is single-threaded and deterministic (no SIMD-width- or thread-dependent
//! arithmetic), so the same inputs give the same bytes.

use crate::camera::Camera;
use crate::mesh::TriMesh;
use crate::{Error, Result};
use glam::Vec3;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// An RGBA8 image, row-major, 4 bytes per pixel, straight alpha.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RgbaImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 4` bytes.
    pub data: Vec<u8>,
}

impl RgbaImage {
    /// A transparent black image.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            data: vec![0; (width * height * 4) as usize],
        }
    }

    /// Pixel (x, y).
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 4] {
        let o = ((y * self.width + x) * 4) as usize;
        [
            self.data[o],
            self.data[o + 1],
            self.data[o + 2],
            self.data[o + 3],
        ]
    }

    /// Encode as PNG (RGBA8; deterministic).
    pub fn to_png(&self) -> Result<Vec<u8>> {
        use image::ImageEncoder;
        let mut out = Vec::new();
        image::codecs::png::PngEncoder::new_with_quality(
            &mut out,
            image::codecs::png::CompressionType::Default,
            image::codecs::png::FilterType::Adaptive,
        )
        .write_image(
            &self.data,
            self.width,
            self.height,
            image::ExtendedColorType::Rgba8,
        )
        .map_err(|e| Error::new(format!("png encode: {e}")))?;
        Ok(out)
    }

    /// Decode a PNG (any colour type is converted to RGBA8).
    pub fn from_png(bytes: &[u8]) -> Result<Self> {
        let img = image::load_from_memory_with_format(bytes, image::ImageFormat::Png)
            .map_err(|e| Error::new(format!("png decode: {e}")))?
            .to_rgba8();
        Ok(Self {
            width: img.width(),
            height: img.height(),
            data: img.into_raw(),
        })
    }

    /// Write a PNG file.
    pub fn save_png(&self, path: &Path) -> Result<()> {
        std::fs::write(path, self.to_png()?)
            .map_err(|e| Error::new(format!("{}: {e}", path.display())))
    }

    /// Read a PNG file.
    pub fn load_png(path: &Path) -> Result<Self> {
        let bytes =
            std::fs::read(path).map_err(|e| Error::new(format!("{}: {e}", path.display())))?;
        Self::from_png(&bytes)
    }

    /// Silhouette statistics (pixels with alpha > 0).
    pub fn framing(&self) -> FramingStats {
        let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0u32, 0u32);
        let mut n = 0usize;
        for y in 0..self.height {
            for x in 0..self.width {
                if self.data[((y * self.width + x) * 4 + 3) as usize] > 0 {
                    n += 1;
                    x0 = x0.min(x);
                    y0 = y0.min(y);
                    x1 = x1.max(x);
                    y1 = y1.max(y);
                }
            }
        }
        if n == 0 {
            return FramingStats {
                extent: 0.0,
                fill: 0.0,
                center: [0.5, 0.5],
            };
        }
        let w = (x1 - x0 + 1) as f32 / self.width as f32;
        let h = (y1 - y0 + 1) as f32 / self.height as f32;
        FramingStats {
            extent: w.max(h),
            fill: n as f32 / (self.width * self.height) as f32,
            center: [
                (x0 + x1 + 1) as f32 * 0.5 / self.width as f32,
                (y0 + y1 + 1) as f32 * 0.5 / self.height as f32,
            ],
        }
    }
}

/// Framing of a silhouette.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FramingStats {
    /// Larger side of the silhouette's bounding box / image side.
    pub extent: f32,
    /// Fraction of pixels with alpha > 0.
    pub fill: f32,
    /// Bounding-box centre (fractions of width, height).
    pub center: [f32; 2],
}

/// Surface appearance.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// Albedo, 0..1 per channel (display values).
    pub color: [f32; 3],
    /// Strength of the white Blinn highlight (0 = matte).
    pub specular: f32,
    /// Blinn exponent.
    pub shininess: f32,
}

impl Default for Material {
    fn default() -> Self {
        Material {
            color: [0.75, 0.75, 0.75],
            specular: 0.1,
            shininess: 24.0,
        }
    }
}

/// Lights, given in camera space (directions point from the surface towards the light).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Lighting {
    /// Ambient term.
    pub ambient: f32,
    /// Key light intensity.
    pub key: f32,
    /// Key light direction (camera space).
    pub key_dir: [f32; 3],
    /// Fill light intensity.
    pub fill: f32,
    /// Fill light direction (camera space).
    pub fill_dir: [f32; 3],
}

impl Default for Lighting {
    fn default() -> Self {
        Lighting {
            ambient: 0.38,
            key: 0.72,
            key_dir: [-0.35, 0.55, 0.76],
            fill: 0.22,
            fill_dir: [0.6, -0.1, 0.8],
        }
    }
}

/// Render settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RenderOptions {
    /// Output side in pixels.
    pub size: u32,
    /// Supersampling factor per axis (3 -> 9 samples per pixel).
    pub supersample: u32,
    /// Lights.
    pub lighting: Lighting,
}

impl RenderOptions {
    /// Defaults for a given size.
    pub fn new(size: u32) -> Self {
        RenderOptions {
            size,
            supersample: 3,
            lighting: Lighting::default(),
        }
    }
}

/// A mesh prepared for rendering many views: welded vertices, per-corner smooth normals,
/// per-face materials.
#[derive(Clone, Debug)]
pub struct RenderMesh {
    vertices: Vec<Vec3>,
    faces: Vec<[u32; 3]>,
    corner_normals: Vec<[Vec3; 3]>,
    face_normals: Vec<Vec3>,
    face_material: Vec<u16>,
    materials: Vec<Material>,
}

/// Crease angle for smooth shading, degrees.
pub const CREASE_DEG: f32 = 35.0;

impl RenderMesh {
    /// Prepare `mesh` with one material per face (`face_material[i]` indexes `materials`).
    pub fn new(mesh: &TriMesh, face_material: &[u16], materials: &[Material]) -> RenderMesh {
        assert_eq!(face_material.len(), mesh.faces.len());
        assert!(!materials.is_empty());
        // Weld bit-identical positions so that smooth normals see the neighbourhood; faces
        // that become degenerate are dropped together with their material.
        let mut map: std::collections::HashMap<[u32; 3], u32> = std::collections::HashMap::new();
        let mut m = TriMesh::default();
        let mut remap = Vec::with_capacity(mesh.vertices.len());
        for v in &mesh.vertices {
            let key = [v[0].to_bits(), v[1].to_bits(), v[2].to_bits()];
            let next = m.vertices.len() as u32;
            let id = *map.entry(key).or_insert(next);
            if id == next {
                m.vertices.push(*v);
            }
            remap.push(id);
        }
        let mut mats = Vec::with_capacity(mesh.faces.len());
        for (f, mat) in mesh.faces.iter().zip(face_material) {
            let g = [
                remap[f[0] as usize],
                remap[f[1] as usize],
                remap[f[2] as usize],
            ];
            if g[0] != g[1] && g[1] != g[2] && g[0] != g[2] {
                m.faces.push(g);
                mats.push(*mat);
            }
        }
        let corner_normals = m.corner_normals(CREASE_DEG);
        let face_normals = m.face_normals();
        RenderMesh {
            vertices: m.vertices.iter().map(|v| Vec3::from_array(*v)).collect(),
            faces: m.faces,
            corner_normals,
            face_normals,
            face_material: mats,
            materials: materials.to_vec(),
        }
    }

    /// One material for the whole mesh.
    pub fn single(mesh: &TriMesh, material: &Material) -> RenderMesh {
        RenderMesh::new(mesh, &vec![0u16; mesh.faces.len()], &[*material])
    }

    /// Number of triangles.
    pub fn num_faces(&self) -> usize {
        self.faces.len()
    }

    /// Replace the materials (same count as before).
    pub fn set_materials(&mut self, materials: &[Material]) {
        assert_eq!(materials.len(), self.materials.len());
        self.materials = materials.to_vec();
    }
}

/// Render one view of `mesh` with a single material at `size` x `size` (3x3 supersampling,
/// default lights).
pub fn render(mesh: &TriMesh, camera: &Camera, material: &Material, size: u32) -> RgbaImage {
    render_mesh(
        &RenderMesh::single(mesh, material),
        camera,
        &RenderOptions::new(size),
    )
}

const NONE: u32 = u32::MAX;

/// Render a prepared mesh.
pub fn render_mesh(mesh: &RenderMesh, camera: &Camera, opt: &RenderOptions) -> RgbaImage {
    let ss = opt.supersample.max(1);
    let s = opt.size * ss;
    let sf = s as f32;
    let n_samples = (s * s) as usize;
    let f = 1.0 / (camera.fov.to_radians() * 0.5).tan();

    // Project vertices.
    let mut sx = Vec::with_capacity(mesh.vertices.len());
    let mut sy = Vec::with_capacity(mesh.vertices.len());
    let mut siz = Vec::with_capacity(mesh.vertices.len());
    for v in &mesh.vertices {
        let q = camera.to_camera(*v);
        if q.z > -1e-4 {
            sx.push(f32::NAN);
            sy.push(f32::NAN);
            siz.push(0.0);
            continue;
        }
        let iz = 1.0 / -q.z;
        sx.push((q.x * iz * f + 1.0) * 0.5 * sf);
        sy.push((1.0 - q.y * iz * f) * 0.5 * sf);
        siz.push(iz);
    }

    let mut depth = vec![0f32; n_samples];
    let mut tri = vec![NONE; n_samples];
    let mut bar = vec![[0f32; 2]; n_samples];

    for (t, fc) in mesh.faces.iter().enumerate() {
        let (i0, i1, i2) = (fc[0] as usize, fc[1] as usize, fc[2] as usize);
        let (x0, y0, x1, y1, x2, y2) = (sx[i0], sy[i0], sx[i1], sy[i1], sx[i2], sy[i2]);
        if !(x0.is_finite() && x1.is_finite() && x2.is_finite()) {
            continue;
        }
        let area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0);
        if area.abs() < 1e-12 {
            continue;
        }
        let minx = x0.min(x1).min(x2);
        let maxx = x0.max(x1).max(x2);
        let miny = y0.min(y1).min(y2);
        let maxy = y0.max(y1).max(y2);
        let ix0 = ((minx - 0.5).ceil().max(0.0)) as i64;
        let ix1 = ((maxx - 0.5).floor().min(sf - 1.0)) as i64;
        let iy0 = ((miny - 0.5).ceil().max(0.0)) as i64;
        let iy1 = ((maxy - 0.5).floor().min(sf - 1.0)) as i64;
        if ix0 > ix1 || iy0 > iy1 {
            continue;
        }
        let inv = 1.0 / area;
        let (iz0, iz1, iz2) = (siz[i0], siz[i1], siz[i2]);
        // Barycentric weights of v1 and v2 as affine functions of (x, y):
        // w1 = ((x - x0)(y2 - y0) - (x2 - x0)(y - y0)) / area
        // w2 = ((x1 - x0)(y - y0) - (x - x0)(y1 - y0)) / area
        let a1 = (y2 - y0) * inv;
        let b1 = -(x2 - x0) * inv;
        let a2 = -(y1 - y0) * inv;
        let b2 = (x1 - x0) * inv;
        let eps = -1e-7;
        for iy in iy0..=iy1 {
            let py = iy as f32 + 0.5 - y0;
            let row = (iy as usize) * s as usize;
            let px0 = ix0 as f32 + 0.5 - x0;
            let mut w1 = a1 * px0 + b1 * py;
            let mut w2 = a2 * px0 + b2 * py;
            for ix in ix0..=ix1 {
                let w0 = 1.0 - w1 - w2;
                if w0 >= eps && w1 >= eps && w2 >= eps {
                    let iz = w0 * iz0 + w1 * iz1 + w2 * iz2;
                    let k = row + ix as usize;
                    if iz > depth[k] {
                        depth[k] = iz;
                        tri[k] = t as u32;
                        bar[k] = [w1, w2];
                    }
                }
                w1 += a1;
                w2 += a2;
            }
        }
    }

    // Per-view, per-face terms.
    let cam_pos = camera.position();
    let m = camera.world_to_camera;
    // camera -> world rotation = transpose of the upper 3x3.
    let to_world = |d: [f32; 3]| -> Vec3 {
        let d = Vec3::from_array(d).normalize_or_zero();
        Vec3::new(
            m[0][0] * d.x + m[1][0] * d.y + m[2][0] * d.z,
            m[0][1] * d.x + m[1][1] * d.y + m[2][1] * d.z,
            m[0][2] * d.x + m[1][2] * d.y + m[2][2] * d.z,
        )
    };
    let lt = &opt.lighting;
    let key_w = to_world(lt.key_dir);
    let fill_w = to_world(lt.fill_dir);

    let mut img = RgbaImage::new(opt.size, opt.size);
    let nss = (ss * ss) as f32;
    for py in 0..opt.size {
        for px in 0..opt.size {
            let mut acc = Vec3::ZERO;
            let mut cnt = 0u32;
            for jy in 0..ss {
                let row = ((py * ss + jy) * s) as usize;
                for jx in 0..ss {
                    let k = row + (px * ss + jx) as usize;
                    let t = tri[k];
                    if t == NONE {
                        continue;
                    }
                    cnt += 1;
                    let t = t as usize;
                    let fc = mesh.faces[t];
                    let [w1, w2] = bar[k];
                    let w0 = 1.0 - w1 - w2;
                    // perspective-correct weights
                    let (q0, q1, q2) = (
                        w0 * siz[fc[0] as usize],
                        w1 * siz[fc[1] as usize],
                        w2 * siz[fc[2] as usize],
                    );
                    let qs = q0 + q1 + q2;
                    let cn = &mesh.corner_normals[t];
                    let mut n = (cn[0] * q0 + cn[1] * q1 + cn[2] * q2) / qs;
                    n = n.normalize_or_zero();
                    let p = (mesh.vertices[fc[0] as usize] * q0
                        + mesh.vertices[fc[1] as usize] * q1
                        + mesh.vertices[fc[2] as usize] * q2)
                        / qs;
                    let view = (cam_pos - p).normalize_or_zero();
                    if mesh.face_normals[t].dot(view) < 0.0 {
                        n = -n;
                    }
                    let mat = &mesh.materials[mesh.face_material[t] as usize];
                    let dk = n.dot(key_w).max(0.0);
                    let df = n.dot(fill_w).max(0.0);
                    let light = lt.ambient + lt.key * dk + lt.fill * df;
                    let mut c = Vec3::from_array(mat.color) * light;
                    if mat.specular > 0.0 {
                        let h = (key_w + view).normalize_or_zero();
                        let sp = n.dot(h).max(0.0).powf(mat.shininess);
                        c += Vec3::splat(mat.specular * lt.key * sp);
                    }
                    acc += c.clamp(Vec3::ZERO, Vec3::ONE);
                }
            }
            if cnt > 0 {
                let c = acc / cnt as f32;
                let o = ((py * opt.size + px) * 4) as usize;
                img.data[o] = (c.x * 255.0 + 0.5) as u8;
                img.data[o + 1] = (c.y * 255.0 + 0.5) as u8;
                img.data[o + 2] = (c.z * 255.0 + 0.5) as u8;
                img.data[o + 3] = ((cnt as f32 / nss) * 255.0 + 0.5) as u8;
            }
        }
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::R2N2_FOV_DEG;

    fn cube() -> TriMesh {
        let mut m = TriMesh::default();
        for i in 0..8u32 {
            m.vertices.push([
                if i & 1 != 0 { 0.25 } else { -0.25 },
                if i & 2 != 0 { 0.25 } else { -0.25 },
                if i & 4 != 0 { 0.25 } else { -0.25 },
            ]);
        }
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        for q in quads {
            m.faces.push([q[0], q[1], q[2]]);
            m.faces.push([q[0], q[2], q[3]]);
        }
        m
    }

    #[test]
    fn renders_centred_opaque_object_on_transparent_black() {
        let cam = Camera::new(30.0, 25.0, 1.4, R2N2_FOV_DEG);
        let img = render(&cube(), &cam, &Material::default(), 64);
        assert_eq!(img.data.len(), 64 * 64 * 4);
        let c = img.pixel(32, 32);
        assert_eq!(c[3], 255);
        assert!(c[0] > 40);
        let corner = img.pixel(0, 0);
        assert_eq!(corner, [0, 0, 0, 0]);
        let fr = img.framing();
        assert!(
            (fr.center[0] - 0.5).abs() < 0.05 && (fr.center[1] - 0.5).abs() < 0.06,
            "{fr:?}"
        );
        // antialiased edge: some partial alpha
        assert!(img.data.chunks(4).any(|p| p[3] > 0 && p[3] < 255));
        // under alpha 0 rgb is black
        assert!(img
            .data
            .chunks(4)
            .all(|p| p[3] > 0 || (p[0] | p[1] | p[2]) == 0));
        let png = img.to_png().unwrap();
        assert_eq!(RgbaImage::from_png(&png).unwrap(), img);
    }
}
