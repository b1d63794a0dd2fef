//! # tmnet-lite
//!
//! A hand-written inference core for TMNet (Pan et al., ICCV 2019, "Deep Mesh Reconstruction from
//! Single RGB Images via Topology Modification Networks"). One RGB(A) image goes in; a triangle mesh
//! comes out whose topology is not stuck at a sphere's.
//!
//! The crate is `#![no_std]` + `alloc` when built without the default `std` feature.
//!
//! Modules, lowest first, and the modules of this crate each one uses outside comments and tests
//! (`grep -v '^\s*//' | grep -o 'crate::[a-z_]*'`):
//!
//! | module | uses |
//! |---|---|
//! | [`error`] | nothing |
//! | [`simd`] | nothing: ISA detection and vector types |
//! | [`geometry`] | nothing: the kd-tree and the Chamfer distance every crate measures with |
//! | [`kernels`] | `error` (fallible scratch and prepared weights), `simd` |
//! | [`format`] | `error` |
//! | [`config`] | `error`, `format` |
//! | [`preprocess`] | `config`, `error` |
//! | [`mesh`] | `error`: the mesh, its edges and boundary loops, OBJ/PLY |
//! | [`topology`] | `config`, `error`, `mesh`: sampling, pruning, cleanup, boundary pairs, refinement |
//! | [`nn`] | `config`, `error`, `format`, `kernels`, `simd` |
//! | [`segment`] | `error`, `preprocess`, `framing` (its mask type), `topology` (the RNG, in tests) |
//! | [`framing`] | `config`, `error`, `preprocess`, `segment` (a box prompt's cut) |
//! | [`pipeline`] | `config`, `engine` (the `Head` names only), `error`, `kernels`, `mesh`, `simd`, `topology` |
//! | [`engine`] | `config`, `error`, `format`, `kernels`, `mesh`, `nn`, `pipeline`, `preprocess`, `simd` |
//! | `testing` (feature `testing`) | `config`, `format`, `mesh`, `topology`: synthetic model files for every crate's tests |
//!
//! [`format`], [`preprocess`], [`framing`], [`mesh`] and [`topology`] do not depend on the SIMD
//! layer. The stages (`pipeline::run`) take a [`pipeline::Model`] (the heads, the template, the clock),
//! which [`Engine`] implements, so the stages do not read the engine's fields. Every front end (the
//! CLI, the wasm bindings, the C API) calls [`framing::frame`] (or [`framing::frame_prompt`] with a
//! box) and then [`Engine::reconstruct`] on the framed pixels, so one photo gives one mesh everywhere.
#![cfg_attr(not(feature = "std"), no_std)]
#![deny(missing_debug_implementations)]

extern crate alloc;

pub mod config;
pub mod engine;
pub mod error;
pub mod format;
pub mod framing;
pub mod geometry;
pub mod kernels;
pub mod mesh;
pub mod nn;
pub mod pipeline;
pub mod preprocess;
pub mod segment;
pub mod simd;
#[cfg(any(test, feature = "testing"))]
pub mod testing;
pub mod topology;

pub use config::ModelConfig;
pub use engine::{Engine, EngineOptions, Head, Packing, Precision};
pub use mesh::Mesh;
pub use pipeline::{ReconstructOptions, Reconstruction, StageKind, StageMesh, Stats, Timings};
pub use simd::Isa;
pub use preprocess::{AlphaMode, ImageView, PixelFormat};
pub use error::{Error, ErrorKind, Result};
pub use format::{DType, TensorView, Weights, WeightsWriter};
pub use framing::{Framed, FramingOptions, FramingWarning, MaskSource, MaskView};
