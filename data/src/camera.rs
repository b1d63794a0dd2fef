//! The R2N2 / Pixel2Mesh camera model.
//!
//! Camera centre `c = d (cos e cos a, sin e, cos e sin a)` for azimuth `a`, elevation `e` and
//! distance `d`, looking at the origin with +Y up (Pixel2Mesh `GenerateData/generate_data.py`
//! `camera_info`). Camera frame: `z_c = c/|c|` (pointing from the object to the camera),
//! `x_c = normalize(Y x z_c)`, `y_c = z_c x x_c`; the object is at negative camera z (OpenGL
//! convention). Projection: `u = (x/-z) / tan(fov/2)`, `v = (y/-z) / tan(fov/2)`, pixel
//! column `(u+1)/2 W`, row `(1-v)/2 H` (square images: the same FOV horizontally and vertically).
//!
//! Calibration against the 24 real R2N2 renders of one ShapeNet car shipped with Pixel2Mesh
//! (`shared/data/images/renders/p2mgen_car_*`, GT points and per-view metadata): with the
//! object normalized to bbox diagonal 1, distance = 1.75 x metadata distance and
//! tan(fov/2) = 112/250 (the focal length Pixel2Mesh uses, i.e. fov = 48.3 deg) the projected
//! GT points reproduce every silhouette's bounding box to 0.3 px on average. The metadata's
//! "fov 25" does not describe the geometry of those images (fov 25 deg fits 5x worse at any
//! distance); see docs/dataset.md.

use glam::{Mat4, Vec3, Vec4};
use serde::{Deserialize, Serialize};

/// Default full field of view, degrees: 2 atan(112/250) (see module docs).
pub const R2N2_FOV_DEG: f32 = 48.265_38;
/// R2N2 distance factor (Blender script's `MAX_CAMERA_DIST`).
pub const R2N2_DISTANCE_SCALE: f32 = 1.75;

/// One view's camera.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Azimuth, degrees.
    pub azimuth: f32,
    /// Elevation above the XZ plane, degrees.
    pub elevation: f32,
    /// Distance from the origin (object units; the object has bbox diagonal 1).
    pub distance: f32,
    /// Full field of view, degrees (horizontal = vertical).
    pub fov: f32,
    /// World -> camera rigid transform, row-major 4x4 (`p_cam = M p_world`).
    pub world_to_camera: [[f32; 4]; 4],
}

impl Camera {
    /// Build from the four parameters.
    pub fn new(azimuth: f32, elevation: f32, distance: f32, fov: f32) -> Camera {
        let (a, e) = (azimuth.to_radians(), elevation.to_radians());
        let c = Vec3::new(
            distance * e.cos() * a.cos(),
            distance * e.sin(),
            distance * e.cos() * a.sin(),
        );
        let z = c.normalize();
        let mut x = Vec3::Y.cross(z);
        if x.length_squared() < 1e-12 {
            x = Vec3::X;
        }
        let x = x.normalize();
        let y = z.cross(x);
        let m = [
            [x.x, x.y, x.z, -x.dot(c)],
            [y.x, y.y, y.z, -y.dot(c)],
            [z.x, z.y, z.z, -z.dot(c)],
            [0.0, 0.0, 0.0, 1.0],
        ];
        Camera {
            azimuth,
            elevation,
            distance,
            fov,
            world_to_camera: m,
        }
    }

    /// Camera centre in world coordinates.
    pub fn position(&self) -> Vec3 {
        let (a, e) = (self.azimuth.to_radians(), self.elevation.to_radians());
        Vec3::new(
            self.distance * e.cos() * a.cos(),
            self.distance * e.sin(),
            self.distance * e.cos() * a.sin(),
        )
    }

    /// World -> camera as a glam matrix.
    pub fn matrix(&self) -> Mat4 {
        let m = self.world_to_camera;
        Mat4::from_cols(
            Vec4::new(m[0][0], m[1][0], m[2][0], m[3][0]),
            Vec4::new(m[0][1], m[1][1], m[2][1], m[3][1]),
            Vec4::new(m[0][2], m[1][2], m[2][2], m[3][2]),
            Vec4::new(m[0][3], m[1][3], m[2][3], m[3][3]),
        )
    }

    /// Transform a world point into camera coordinates.
    pub fn to_camera(&self, p: Vec3) -> Vec3 {
        let m = &self.world_to_camera;
        Vec3::new(
            m[0][0] * p.x + m[0][1] * p.y + m[0][2] * p.z + m[0][3],
            m[1][0] * p.x + m[1][1] * p.y + m[1][2] * p.z + m[1][3],
            m[2][0] * p.x + m[2][1] * p.y + m[2][2] * p.z + m[2][3],
        )
    }

    /// Project a world point to continuous pixel coordinates (column, row) of a `size` x `size`
    /// image; pixel (i, j) covers [i, i+1) x [j, j+1). `None` behind the camera.
    pub fn project(&self, p: Vec3, size: u32) -> Option<(f32, f32)> {
        let q = self.to_camera(p);
        if q.z >= -1e-6 {
            return None;
        }
        let f = 1.0 / (self.fov.to_radians() * 0.5).tan();
        let u = q.x / -q.z * f;
        let v = q.y / -q.z * f;
        let s = size as f32;
        Some(((u + 1.0) * 0.5 * s, (1.0 - v) * 0.5 * s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn origin_projects_to_centre_and_up_is_up() {
        let c = Camera::new(37.0, 27.0, 1.4, R2N2_FOV_DEG);
        let (u, v) = c.project(Vec3::ZERO, 137).unwrap();
        assert!((u - 68.5).abs() < 1e-3 && (v - 68.5).abs() < 1e-3);
        let (_, v2) = c.project(Vec3::new(0.0, 0.2, 0.0), 137).unwrap();
        assert!(v2 < v);
        let q = c.to_camera(c.position());
        assert!(q.length() < 1e-5);
        let m = c.matrix();
        let p = Vec3::new(0.1, -0.2, 0.3);
        assert!((m.transform_point3(p) - c.to_camera(p)).length() < 1e-6);
    }
}
