//! # tmnet-lite
//!
//! A hand-written inference core for TMNet (Pan et al., ICCV 2019, "Deep Mesh Reconstruction from
//! Single RGB Images via Topology Modification Networks"). One RGB(A) image goes in; a triangle mesh
//! comes out whose topology is not stuck at a sphere's.
//!
//! The crate is `#![no_std]` + `alloc` when built without the default `std` feature.
//!
//! Layers (low to high): [`simd`] -> [`kernels`] -> [`nn`] -> [`pipeline`]; [`format`], [`mesh`] and
//! [`topology`] do not depend on the SIMD layer.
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
