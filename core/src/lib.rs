//! # tmnet-lite
//!
//! A hand-written inference core for TMNet (Pan et al., ICCV 2019, "Deep Mesh Reconstruction from
//! Single RGB Images via Topology Modification Networks"). One RGB(A) image goes in; a triangle mesh
//! comes out whose topology is not stuck at a sphere's.
//!
//! The crate is `#![no_std]` + `alloc` when built without the default `std` feature.
//!
//! Modules, lowest first, and the modules of this crate each one uses (`grep 'crate::'` outside
//! comments and tests):
//!
//! | module | uses |
//! |---|---|
//! | [`error`] | nothing |
//! | [`simd`] | nothing: ISA detection and vector types |
//! | [`kernels`] | `simd` |
//! | [`format`] | `error` |
//! | [`config`] | `error`, `format` |
//! | [`preprocess`] | `config`, `error` |
//! | [`framing`] | `config`, `error`, `preprocess` |
//! | [`mesh`], [`topology`] | `config` (topology), `error`, and each other: a mesh's boundary loops are topology's, topology works on the mesh's edge keys |
//! | [`nn`] | `config`, `error`, `format`, `kernels`, `simd` |
//! | [`pipeline`] | `config`, `engine`, `error`, `kernels`, `mesh`, `simd`, `topology` |
//! | [`engine`] | `config`, `error`, `format`, `kernels`, `mesh`, `nn`, `pipeline`, `preprocess`, `simd` |
//!
//! [`format`], [`preprocess`], [`framing`], [`mesh`] and [`topology`] do not depend on the SIMD
//! layer. [`pipeline`] and [`engine`] depend on each other: `pipeline::run` takes the [`Engine`]
//! and calls its heads. Every front end (the CLI, the wasm bindings, the C API) calls
//! [`framing::frame`] and then [`Engine::reconstruct`] on the framed pixels, so one photo gives one
//! mesh everywhere.
#![cfg_attr(not(feature = "std"), no_std)]
#![deny(missing_debug_implementations)]

extern crate alloc;

pub mod config;
pub mod engine;
pub mod error;
pub mod format;
pub mod framing;
pub mod kernels;
pub mod mesh;
pub mod nn;
pub mod pipeline;
pub mod preprocess;
pub mod segment;
pub mod simd;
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
