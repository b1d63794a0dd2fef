//! # tmnet-lite
//!
//! A hand-written inference core for TMNet (Pan et al., ICCV 2019, "Deep Mesh Reconstruction from
//! Single RGB Images via Topology Modification Networks"). One RGB(A) image goes in; a triangle mesh
//! comes out whose topology is not stuck at a sphere's: a ResNet-18 encodes the image, MLP heads
//! deform a template sphere, prune the faces whose estimated error is too large and refine the open
//! boundaries. Point-cloud models (TMNet-AE) take a point cloud instead of an image.
//!
//! The crate is `#![no_std]` + `alloc` when built without the default `std` feature, and has no
//! dependencies beyond `libm`, `half` and `bytemuck`.
//!
//! ## Example
//!
//! ```no_run
//! use tmnet_lite::{framing, Engine, EngineOptions, FramingOptions, ImageView, ReconstructOptions, Weights};
//! # fn main() -> Result<(), tmnet_lite::Error> {
//! # let (pixels, width, height) = (vec![0u8; 64 * 64 * 4], 64, 64);
//! # let read = |_: &str| -> Result<Vec<u8>, tmnet_lite::Error> { unimplemented!() };
//! let bytes = read("models/tmnet-lite-default.tmw")?; // std::fs::read, fetch, include_bytes!, ...
//! let engine = Engine::new(Weights::from_bytes(&bytes)?, EngineOptions::default())?;
//! // Frame the photo as every front end does: silhouette (given mask, alpha or border estimate),
//! // crop, centre, composite onto the model's background.
//! let image = ImageView::rgba(&pixels, width, height);
//! let framed = framing::frame(&image, None, &FramingOptions::for_model(engine.config()))?;
//! let rec = engine.reconstruct(&framed.view(), &ReconstructOptions::default())?;
//! let obj: Vec<u8> = tmnet_lite::mesh::obj::write(&rec.mesh);
//! println!("{} faces, ISA {}, {:.1} ms", rec.mesh.faces.len(), rec.isa.name(), rec.timings.total_ms);
//! # let _ = obj; Ok(()) }
//! ```
//!
//! ## The facade
//!
//! Everything a program needs is re-exported here, at the root:
//!
//! * **Loading**: [`Weights`] parses a `.tmw` weights file (`docs/weights-format.md`) without
//!   copying it, from `&[u8]` ([`Weights::from_bytes`]), `&'static [u8]`
//!   ([`Weights::from_static`], for `include_bytes!`) or an owned `Vec<u8>`
//!   ([`Weights::from_vec`]); [`ModelConfig`] is the architecture its metadata declares;
//!   [`WeightsWriter`], [`DType`] and [`TensorView`] write and read tensors (the weights tool).
//! * **The engine**: [`Engine::new`] prepares a model once ([`EngineOptions`]: the instruction set
//!   [`Isa`], threads, the [`Clock`] of the timings, the heads' [`Precision`];
//!   [`Engine::with_packing`] takes a [`Packing`]). An engine is `Send + Sync`: one serves many
//!   threads.
//! * **Input**: [`ImageView`] borrows RGBA8 or RGB8 pixels ([`PixelFormat`], a row stride, at
//!   most [`MAX_PIXELS`]); [`framing::frame`] (or [`framing::frame_prompt`] with a box for the
//!   GrabCut of [`segment`]) frames a photo into the view the model expects ([`FramingOptions`],
//!   [`Framed`], [`MaskView`], [`MaskSource`], [`FramingWarning`]).
//! * **Reconstruction**: [`Engine::reconstruct`] (an image), [`Engine::reconstruct_points`] (a
//!   point cloud) or [`Engine::reconstruct_latent`], with [`ReconstructOptions`] (stages, pruning,
//!   tau, sample counts, the seed, by default [`DEFAULT_SEED`]), give a [`Reconstruction`]: the
//!   [`Mesh`], each stage's [`StageMesh`] on request ([`StageKind`]), per-face stages and
//!   predicted errors, [`Timings`], [`Stats`] and the ISA used. One input and one seed give one
//!   mesh (the same bytes whatever the thread count). The lower-level steps are methods too: the
//!   encoders ([`Engine::encode_image`], [`Engine::encode_points`]), each [`Head`]
//!   ([`Engine::head`]), and a stage's pruning on your own per-sample errors
//!   ([`Engine::prune_on_errors`] with [`Sampling`], giving a [`PruneOutcome`]).
//! * **Output**: [`mesh::obj`] and [`mesh::ply`] write the mesh ([`Mesh::validate`],
//!   [`Mesh::euler_characteristic`] and friends describe it).
//! * **Errors**: every fallible call returns [`Result`], whose [`Error`] has a stable
//!   [`ErrorKind`] (a malformed file, a bad image, bad options, out of memory, ...) and a message
//!   naming what was wrong. An untrusted weights file or image gives such an error, never a panic
//!   (`docs/security.md`: what hostile input can and cannot do, and the limits).
//!
//! Every front end (the CLI, the wasm bindings, the C API) calls [`framing::frame`] (or
//! [`framing::frame_prompt`]) and then [`Engine::reconstruct`] on the framed pixels, so one photo
//! gives one mesh everywhere.
//!
//! ## Modules
//!
//! | module | what |
//! |---|---|
//! | [`config`] | [`ModelConfig`] and its parts (encoder and template kinds, the estimator input), the tensor names of a model file ([`config::names`]) |
//! | [`mod@format`] | the weights file: [`Weights`], [`WeightsWriter`], [`format::Metadata`], the header constants and [`format::limits`] |
//! | [`framing`] | a photo to the model's input: silhouette, crop, centre, composite |
//! | [`segment`] | box-prompted GrabCut segmentation (optionally with strokes), for [`framing::frame_prompt`] |
//! | [`mesh`] | [`Mesh`], the templates ([`mesh::template`]), the OBJ and PLY writers |
//! | [`topology`] | the seeded surface sampling of `docs/sampling.md` ([`topology::sampling`], [`topology::rng`]) and the open boundary of a face mask ([`topology::boundary`]) |
//! | [`geometry`] | the kd-tree and the Chamfer distance that the evaluation, the trainer and the data crate measure with |
//! | `testing` (feature `testing`) | synthetic model files for the workspace's tests, benches and fuzz targets |
//!
//! [`mod@format`], [`framing`], [`segment`], [`mesh`] and [`topology`] do not depend on the SIMD
//! layer.
//!
//! ## Features
//!
//! * `std` (default): run-time CPU feature detection (with the `TMNET_ISA=<name>` override, see
//!   [`Isa::detect`]; without `std` the ISA is chosen at compile time), multi-threaded kernels
//!   ([`EngineOptions::threads`]), scratch buffers kept between calls, and a `std::time` clock for
//!   the timings.
//! * `testing`: the `testing` module (synthetic model files; not part of the inference API).
//! * `internals`: unstable internals for the workspace's benches, fuzz targets and tests: no
//!   semver promise. It makes the plumbing public: `engine`, `pipeline` (the stages one at a time
//!   and the `Model` trait they run on), `preprocess` (the image tensor, the Pillow resize),
//!   `nn` (ResNet-18, PointNet, the MLP heads), `kernels` (GEMM, convolutions, pooling, their
//!   scalar references), `simd` (the ISA tokens), and `topology::{features, prune, refine,
//!   stretch}` and `mesh::edges`. Layers, lowest first: `simd` -> `kernels` -> `nn` -> `engine`;
//!   `pipeline` runs the stages over `topology` on any `pipeline::Model`, which the engine
//!   implements.
#![cfg_attr(not(feature = "std"), no_std)]
#![deny(missing_debug_implementations)]

extern crate alloc;

/// Declares modules that are `pub` with the `internals` feature and crate-private without it (the
/// workspace's benches, fuzz targets and tests reach the kernels through them; no semver promise).
macro_rules! internal_mod {
    ($($(#[$attr:meta])* mod $name:ident;)*) => {$(
        $(#[$attr])*
        #[cfg(feature = "internals")]
        pub mod $name;
        $(#[$attr])*
        #[cfg(not(feature = "internals"))]
        pub(crate) mod $name;
    )*};
}

pub mod config;
pub mod format;
pub mod framing;
pub mod geometry;
pub mod mesh;
pub mod segment;
#[cfg(any(test, feature = "testing"))]
pub mod testing;
pub mod topology;

mod error;
internal_mod! {
    mod engine;
    mod kernels;
    mod nn;
    mod pipeline;
    mod preprocess;
    mod simd;
}

pub use config::ModelConfig;
pub use engine::{Clock, Engine, EngineOptions, Head, Packing, Precision};
pub use error::{Error, ErrorKind, Result};
pub use format::{DType, TensorView, Weights, WeightsWriter};
pub use framing::{Framed, FramingOptions, FramingWarning, MaskSource, MaskView};
pub use mesh::Mesh;
pub use pipeline::{PruneOutcome, ReconstructOptions, Reconstruction, Sampling, StageKind, StageMesh, Stats, Timings, DEFAULT_SEED};
pub use preprocess::{ImageView, PixelFormat, MAX_PIXELS};
pub use simd::Isa;
