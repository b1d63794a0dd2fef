//! The networks: the ResNet-18 image encoder, the PointNet point encoder and the per-point MLP heads,
//! built from [`crate::kernels`]. Parameters are borrowed from the weights file when stored as aligned
//! f32 and converted once at load otherwise, except the encoder convolutions and the heads' first
//! layers stored as f16, bf16 or int8: those stay in the file and are widened per call.

mod mlp;
mod pointnet;
mod resnet18;

pub use mlp::Head;
#[cfg_attr(not(feature = "internals"), allow(unused_imports))]
pub use mlp::CHUNK;
pub use pointnet::PointNet;
pub use resnet18::ResNet18;

use alloc::borrow::Cow;
use alloc::vec::Vec;

use crate::error::Result;
use crate::format::{DType, Weights};
use crate::kernels::Narrow;

/// How much of the weights an engine prepares (packs or transforms) once at load, trading memory
/// held next to the weights file for speed. A ResNet convolution that is not prepared runs on the
/// file's bytes: f32 in place, f16, bf16 and int8 widened one weight micro-panel at a time
/// (`kernels::conv2d_narrow`). The other tensors stored as f16, bf16 or int8 (the heads'
/// layers after the first, biases, the fc layer) are converted to f32 at load.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub enum Packing {
    /// Prepare where it pays for its memory: the 3x3 stride-1 convolutions that take Winograd
    /// F(2x2,3x3), convolutions of at most 128 K parameters, and the per-point part of the MLP
    /// heads. The other convolutions (ResNet layers 3-4, strided) run on the file's bytes, where
    /// the plain implicit-im2col GEMM is about as fast as the prepared one. That holds for f16,
    /// bf16 and int8 storage too where the ISA widens with vector instructions
    /// (`simd::widens_in_hardware`: x86-64 AVX-512F, or AVX2 with F16C). With the
    /// portable widening (generic, NEON, wasm) Auto converts and prepares those convolutions
    /// once instead, as before, because widening per call slows the small-output layers.
    #[default]
    Auto,
    /// Prepare every convolution with its best algorithm (`kernels::ConvAlgo::auto`).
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

    /// Whether this host can run the heads at this precision: always for `F32`; for `Bf16`, an
    /// x86-64 CPU with AVX512-BF16 (and the AVX-512F/BW/VL it is used with). An engine with `Bf16`
    /// also needs the [`Isa::Avx512`](crate::Isa::Avx512) kernels (the detected or forced ISA).
    pub fn is_available(self) -> bool {
        match self {
            Precision::F32 => true,
            Precision::Bf16 => crate::simd::bf16_available(),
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
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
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

/// A parameter kept in the file's f16, bf16 or int8 bytes (zero-copy), for the kernels that
/// widen it per call ([`crate::kernels::conv2d_narrow`]).
#[derive(Debug)]
pub struct NarrowTensor {
    /// Byte offset of the data in the weights file.
    offset: usize,
    /// Elements.
    len: usize,
    dtype: DType,
    /// int8 only: one f32 scale per index of the first dimension (`<name>.scale`).
    scales: Option<Tensor>,
}

impl NarrowTensor {
    /// `name` with `shape` as stored, when it is f16, bf16 or int8 and its bytes can be read in
    /// place (16-bit values 2-byte aligned, little-endian host); `None` when it is stored
    /// otherwise (f32, or bytes that would need a copy).
    pub fn load(w: &Weights<'_>, name: &str, shape: &[usize]) -> Result<Option<NarrowTensor>> {
        let view = w.expect(name, shape)?;
        let (offset, len, dtype) = (view.info.offset, view.info.numel(), view.info.dtype);
        if cfg!(target_endian = "big") {
            return Ok(None);
        }
        let scales = match dtype {
            DType::F16 | DType::BF16 if bytemuck::try_cast_slice::<u8, u16>(view.bytes).is_ok() => None,
            DType::I8 => {
                let rows = shape.first().copied().unwrap_or(1);
                Some(Tensor::load(w, &alloc::format!("{name}.scale"), &[rows])?)
            }
            _ => return Ok(None),
        };
        Ok(Some(NarrowTensor { offset, len, dtype, scales }))
    }

    /// Bytes of converted values held (the int8 scales, when not stored as aligned f32).
    pub fn owned_bytes(&self) -> usize {
        self.scales.as_ref().map_or(0, Tensor::owned_bytes)
    }

    /// Storage type.
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn dtype(&self) -> DType {
        self.dtype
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

    /// The stored values of `t`, in place.
    pub fn narrow<'s>(&'s self, t: &'s NarrowTensor) -> Narrow<'s> {
        let (o, n) = (t.offset, t.len);
        match (t.dtype, &t.scales) {
            // Alignment was checked when the tensor was loaded from this same buffer.
            (DType::F16, _) => Narrow::F16(bytemuck::cast_slice(&self.file[o..o + 2 * n])),
            (DType::BF16, _) => Narrow::Bf16(bytemuck::cast_slice(&self.file[o..o + 2 * n])),
            (_, Some(scales)) => Narrow::I8 { values: bytemuck::cast_slice(&self.file[o..o + n]), scales: self.get(scales) },
            _ => unreachable!("a NarrowTensor is f16, bf16 or int8 with scales"),
        }
    }
}
