//! The networks: the ResNet-18 image encoder, the PointNet point encoder and the per-point MLP heads,
//! built from [`crate::kernels`]. Parameters are borrowed from the weights file when stored as aligned
//! f32 and converted once at load otherwise.

mod mlp;
mod pointnet;
mod resnet18;

pub use mlp::{Head, CHUNK};
pub use pointnet::PointNet;
pub use resnet18::ResNet18;

use alloc::borrow::Cow;
use alloc::vec::Vec;

use crate::error::Result;
use crate::format::Weights;

/// How much of the weights an engine prepares (packs or transforms) once at load, trading memory
/// held next to the weights file for speed. Tensors stored as f16, bf16 or int8 are converted to
/// f32 at load whatever the choice; packing them costs no more than that conversion.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub enum Packing {
    /// Prepare where it pays for its memory: the 3x3 stride-1 convolutions that take Winograd
    /// F(2x2,3x3), convolutions of at most 128 K parameters, every convolution whose tensor had
    /// to be converted anyway, and the per-point part of the MLP heads. The other f32
    /// convolutions (ResNet layers 3-4, strided) run in place on the file's bytes, where the
    /// plain implicit-im2col GEMM is about as fast as the prepared one.
    #[default]
    Auto,
    /// Prepare every convolution with its best algorithm ([`crate::kernels::ConvAlgo::auto`]).
    All,
    /// Prepare nothing: every layer runs on the weights as stored (least memory).
    None,
}

/// The arithmetic of the per-point MLP heads.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub enum Precision {
    /// f32 everywhere (the reference).
    #[default]
    F32,
    /// Opt-in reduced precision, x86-64 CPUs with AVX512-BF16 only: every per-point head layer
    /// but the first one's three xyz columns rounds its weights (once, at load) and its input
    /// activations (per call) to bf16 and accumulates the products in f32; bias, activation and
    /// everything else (encoder, the heads' once-per-image latent part) stay f32. The head
    /// weights are converted to packed bf16 at load whatever the [`Packing`] (half the bytes of
    /// packed f32).
    Bf16,
}

impl Precision {
    /// Stable lower-case name: `f32`, `bf16`.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::Bf16 => "bf16",
        }
    }

    /// Parses a name written by [`Precision::name`] (ASCII case-insensitive, blanks ignored).
    pub fn from_name(s: &str) -> Option<Precision> {
        let s = s.trim();
        [Precision::F32, Precision::Bf16].into_iter().find(|p| p.name().eq_ignore_ascii_case(s))
    }
}

/// Where a parameter's f32 values live.
#[derive(Debug)]
enum Param {
    /// `len` f32 values at byte `offset` of the weights file (zero-copy).
    File { offset: usize, len: usize },
    /// Converted at load (f16, bf16, i8, or a misaligned buffer).
    Owned(Vec<f32>),
}

/// A parameter tensor of a loaded model.
#[derive(Debug)]
pub struct Tensor {
    param: Param,
    shape: Vec<usize>,
}

impl Tensor {
    /// Load `name` with `shape` from `w`, borrowing when possible.
    pub fn load(w: &Weights<'_>, name: &str, shape: &[usize]) -> Result<Tensor> {
        let offset = w.expect(name, shape)?.info.offset;
        let param = match w.f32(name, shape)? {
            Cow::Borrowed(s) => Param::File { offset, len: s.len() },
            Cow::Owned(v) => Param::Owned(v),
        };
        Ok(Tensor { param, shape: shape.into() })
    }

    /// A tensor from values computed at load.
    pub fn owned(values: Vec<f32>, shape: &[usize]) -> Tensor {
        Tensor { param: Param::Owned(values), shape: shape.into() }
    }

    /// Dimensions.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// True when the values are borrowed from the weights file.
    pub fn is_borrowed(&self) -> bool {
        matches!(self.param, Param::File { .. })
    }

    /// Bytes of converted values held (0 when borrowed from the file).
    pub fn owned_bytes(&self) -> usize {
        match &self.param {
            Param::File { .. } => 0,
            Param::Owned(v) => v.capacity() * 4,
        }
    }
}

/// The bytes that borrowed parameters point into (the weights file the model was loaded from).
#[derive(Debug, Clone, Copy)]
pub struct Store<'b> {
    file: &'b [u8],
}

impl<'b> Store<'b> {
    /// A store over the weights file `w` (the one the model was loaded from).
    pub fn new(w: &'b Weights<'_>) -> Self {
        Store { file: w.as_bytes() }
    }

    /// The values of `t`.
    pub fn get<'s>(&'s self, t: &'s Tensor) -> &'s [f32] {
        match &t.param {
            // Alignment was checked when the tensor was loaded from this same buffer.
            Param::File { offset, len } => bytemuck::cast_slice(&self.file[*offset..*offset + len * 4]),
            Param::Owned(v) => v,
        }
    }
}
