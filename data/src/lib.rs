//! # tmnet-lite-data
//!
//! Training and evaluation data for tmnet-lite (TMNet, Pan et al. ICCV 2019) without
//! ShapeNet: procedural objects of the paper's categories (plane, bench, chair, table,
//! firearm) plus mug and lamp, the real meshes of `shared/data/meshes`, and a software
//! renderer that makes R2N2-style inputs (137x137 RGBA, black RGB under alpha 0).
//!
//! * [`mesh`]: [`TriMesh`], OBJ I/O, the one [`Normalization`] convention (+Y up, front -Z,
//!   bbox centre at the origin, bbox diagonal 1).
//! * [`sample`]: [`sample_surface`] (area-uniform) and [`PointCloud`].
//! * [`camera`] / [`mod@render`]: [`Camera`] (R2N2 model), [`render()`] and [`RenderMesh`].
//! * [`parts`] / [`procedural`]: unions of convex parts with exact outer-surface GT.
//! * [`real`]: discovery, category mapping and preparation of real meshes.
//! * [`topology`]: voxel genus estimates and normal orientation.
//! * [`dataset`]: the versioned on-disk format: [`dataset::build`] and [`Dataset`].
//! * [`report`], [`contact`]: per-category report and contact sheets.
//!
//! See `docs/dataset.md`.

pub mod camera;
pub mod contact;
pub mod dataset;
pub mod mesh;
pub mod parts;
pub mod procedural;
pub mod real;
pub mod render;
pub mod report;
pub mod rng;
pub mod sample;
pub mod topology;

pub use camera::Camera;
pub use dataset::{BuildParams, Dataset, Manifest, ShapeEntry, Split};
pub use mesh::{Normalization, TriMesh};
pub use render::{render, Material, RenderMesh, RenderOptions, RgbaImage};
pub use sample::{sample_surface, PointCloud};

/// Error type of this crate (a message).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Error(pub String);

impl Error {
    /// New error from a message.
    pub fn new(msg: impl Into<String>) -> Self {
        Error(msg.into())
    }
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Error {}

impl From<std::io::Error> for Error {
    fn from(e: std::io::Error) -> Self {
        Error(e.to_string())
    }
}

/// Result alias.
pub type Result<T> = std::result::Result<T, Error>;
