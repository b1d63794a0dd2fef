//! Numeric kernels for the encoder and the MLP heads, written once over [`crate::simd::Simd`]
//! and dispatched on [`Ctx::isa`].
//!
//! * [`gemm`] / [`gemm_packed`]: `C = A * B` with a fused epilogue (bias per row, residual,
//!   activation). Cache blocked: K in equal blocks of about `KC`, N in blocks of `NC` (narrowed so
//!   the C block stays in L2), B packed into [`Scratch`] per block, A read in place or pre-packed
//!   once ([`PackedMatrix`]). Register-blocked `MR x (NV * LANES)` micro-kernels per ISA (see
//!   [`kernel_name`]); every smaller row count and panel width has its own instantiation, and
//!   the last columns use masked loads/stores, so edges never read out of bounds and do no
//!   wasted work beyond lane rounding.
//! * `gemm_bf16` with `Bf16Matrix` (x86-64 with AVX512-BF16 only, opt-in): the same GEMM with
//!   A and B rounded to bf16 and f32 accumulation and epilogue (see `bf16.rs`); on AMX-BF16
//!   tiles where the process may use them (`Bf16Kernel`, see `amx.rs`).
//! * [`conv2d`] / [`conv2d_prepared`] with [`ConvWeights`]: implicit-im2col GEMM, transposed
//!   GEMM for small outputs, Winograd F(2x2,3x3) for 3x3 stride 1 (see `conv.rs`).
//! * [`gemm_narrow`] / [`conv2d_narrow`]: the same with the weights (A) left in the file's
//!   f16, bf16 or int8 storage ([`Narrow`]) and widened one micro-panel at a time into the
//!   packing buffer, bit for bit the f32 result on the widened weights.
//! * [`gemv`], [`max_pool2d`] / [`max_pool2d_ctx`], [`global_avg_pool`], [`act_inplace`].
//! * [`mod@reference`]: plain scalar twins used by the tests.
//!
//! Multi-threading (`std` only): [`Ctx::threads`] > 1 splits a GEMM's output along N or M
//! (whichever balances better), a Winograd convolution by bands of output rows (or, for a
//! small image, by channels), and the convolutions' staging copies, the transposed GEMM's
//! packing and epilogue, max pooling and [`gemv`] by channels or rows. The parts run on a small
//! persistent worker pool (`par.rs`: workers spin briefly between jobs instead of being spawned
//! per call). Every element is computed by the same sequence of operations whatever the thread
//! count, so results are bit-identical to a single thread.
//!
//! The functions panic (with a message naming the argument) when a slice is shorter than the
//! shapes require; that is a caller bug, never undefined behaviour.
//!
//! Memory: the GEMMs and convolutions grow the [`Scratch`] they are given (packing buffers, the
//! phase copy, Winograd buffers) and the prepared weights ([`PackedMatrix`], [`ConvWeights`])
//! allocate once. Each `try_` variant ([`try_gemm`], [`try_conv2d_prepared`],
//! [`PackedMatrix::try_new`], ...) reserves all of that fallibly, on the calling thread, before
//! any work starts, and returns [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory) when
//! the allocator refuses; the engine uses those. The plain variants panic with that error's
//! message instead (they used to abort). Nothing inside the loop nests allocates.

mod act;
#[cfg(target_arch = "x86_64")]
mod amx;
#[cfg(target_arch = "x86_64")]
mod bf16;
mod conv;
mod gemm;
mod gemv;
mod par;
mod pool;
pub mod reference;
#[cfg(test)]
mod tests;
mod winograd;

use alloc::vec::Vec;

use crate::simd::{self, Isa};

#[cfg(target_arch = "x86_64")]
pub use bf16::{try_gemm_bf16, Bf16Kernel, Bf16Matrix};
pub use conv::{try_conv2d, try_conv2d_narrow, try_conv2d_prepared, ConvAlgo, ConvWeights};
pub use gemm::{try_gemm, try_gemm_packed, PackedMatrix};
pub use gemv::gemv;
pub use pool::{global_avg_pool, max_pool2d_ctx};
// The panicking twins of the `try_` functions and the kernel names: for the tests, the benches
// and the fuzz targets (the engine uses the fallible versions).
#[cfg(target_arch = "x86_64")]
#[cfg_attr(not(feature = "internals"), allow(unused_imports))]
pub use amx::KERNEL_NAME as AMX_BF16_KERNEL_NAME;
#[cfg(target_arch = "x86_64")]
#[cfg_attr(not(feature = "internals"), allow(unused_imports))]
pub use bf16::{gemm_bf16, KERNEL_NAME as BF16_KERNEL_NAME};
#[cfg_attr(not(feature = "internals"), allow(unused_imports))]
pub use conv::{conv2d, conv2d_narrow, conv2d_prepared};
#[cfg_attr(not(feature = "internals"), allow(unused_imports))]
pub use gemm::{gemm, gemm_narrow, gemm_packed, try_gemm_narrow};
#[cfg_attr(not(feature = "internals"), allow(unused_imports))]
pub use pool::max_pool2d;

/// Activation applied by an [`Epilogue`] or by [`act_inplace`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Act {
    /// Identity.
    #[default]
    None,
    /// `max(x, 0)` (NaN gives 0).
    Relu,
    /// `tanh(x)`, within a few ULP of `libm::tanhf`.
    Tanh,
    /// `1 / (1 + e^{-x})`, within a few ULP of the exact value.
    Sigmoid,
}

/// What [`gemm`] does to each element of `C` as it is stored: `act(acc + bias[row] + residual)`.
#[derive(Clone, Copy, Debug, Default)]
pub struct Epilogue<'a> {
    /// One value per row of `C` (`len >= m`).
    pub bias: Option<&'a [f32]>,
    /// Added before the activation; same layout as `C` (row stride `ldc`).
    pub residual: Option<&'a [f32]>,
    /// Applied last.
    pub act: Act,
}

/// A row-major matrix (typically layer weights) in a narrow storage type, used in place by
/// [`gemm_narrow`] and [`conv2d_narrow`]. They widen it to f32 one micro-panel at a time, exactly
/// (every f16 and bf16 value is an f32 value; int8 gives `q as f32 * scale`, the loader's
/// dequantization), so it is never held as f32 as a whole.
#[derive(Clone, Copy, Debug)]
pub enum Narrow<'a> {
    /// IEEE binary16 bit patterns.
    F16(&'a [u16]),
    /// bfloat16 bit patterns.
    Bf16(&'a [u16]),
    /// Symmetric int8 with one scale per row: element `(r, p)` is `values[..] as f32 * scales[r]`.
    I8 {
        /// The quantized values.
        values: &'a [i8],
        /// One scale per row.
        scales: &'a [f32],
    },
}

impl Narrow<'_> {
    /// Number of stored elements.
    pub fn len(&self) -> usize {
        match self {
            Narrow::F16(v) | Narrow::Bf16(v) => v.len(),
            Narrow::I8 { values, .. } => values.len(),
        }
    }

    /// True when no element is stored.
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Every element widened to f32, with rows `lda` elements apart (for int8, element `i`
    /// takes the scale of row `i / lda`). The kernels never do this; it is for tests and
    /// references.
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn to_f32(self, lda: usize) -> Vec<f32> {
        match self {
            Narrow::F16(v) => v.iter().map(|&h| simd::f16_to_f32(h)).collect(),
            Narrow::Bf16(v) => v.iter().map(|&b| simd::bf16_to_f32(b)).collect(),
            Narrow::I8 { values, scales } => values.iter().enumerate().map(|(i, &q)| q as f32 * scales[i / lda.max(1)]).collect(),
        }
    }
}

/// Which ISA to run on and how many threads to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ctx {
    /// ISA for the micro-kernels; an ISA this host lacks falls back to [`Isa::Generic`].
    pub isa: Isa,
    /// Worker threads (only effective with `std`; 0 is treated as 1).
    pub threads: usize,
}

impl Ctx {
    /// The best ISA ([`simd::detect`]) on one thread.
    pub fn new() -> Self {
        Ctx { isa: simd::detect(), threads: 1 }
    }

    /// `isa` on `threads` threads.
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn with(isa: Isa, threads: usize) -> Self {
        Ctx { isa, threads }
    }

    /// The ISA the kernels will really use (`isa`, or generic when it is unavailable).
    pub fn effective_isa(&self) -> Isa {
        effective(self.isa)
    }

    fn thread_count(&self) -> usize {
        if cfg!(feature = "std") {
            self.threads.max(1)
        } else {
            1
        }
    }
}

impl Default for Ctx {
    fn default() -> Self {
        Ctx::new()
    }
}

fn effective(isa: Isa) -> Isa {
    if isa.is_available() {
        isa
    } else {
        Isa::Generic
    }
}

/// Name of the GEMM micro-kernel that runs for `isa` on this host, `{isa}-gemm-f32-{MR}x{NR}`
/// (an unavailable ISA reports the generic kernel it falls back to).
pub fn kernel_name(isa: Isa) -> &'static str {
    gemm::kernel_name(effective(isa))
}

/// Applies `act` to every element of `x` in place (vectorised for `isa`).
#[cfg_attr(not(feature = "internals"), allow(dead_code))]
pub fn act_inplace(isa: Isa, x: &mut [f32], act: Act) {
    act::act_inplace(effective(isa), x, act)
}

/// Shape of a 2-D convolution on one `c_in x h x w` image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvShape {
    /// Input channels.
    pub c_in: usize,
    /// Input height.
    pub h: usize,
    /// Input width.
    pub w: usize,
    /// Output channels.
    pub c_out: usize,
    /// Kernel height.
    pub kh: usize,
    /// Kernel width.
    pub kw: usize,
    /// Stride (both directions).
    pub stride: usize,
    /// Zero padding (both directions, both sides).
    pub pad: usize,
}

impl ConvShape {
    /// Output height, `(h + 2 pad - kh) / stride + 1` (0 when the kernel does not fit).
    pub fn out_h(&self) -> usize {
        out_dim(self.h, self.kh, self.stride, self.pad)
    }

    /// Output width, `(w + 2 pad - kw) / stride + 1` (0 when the kernel does not fit).
    pub fn out_w(&self) -> usize {
        out_dim(self.w, self.kw, self.stride, self.pad)
    }

    /// Multiply-accumulates done by the convolution.
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn macs(&self) -> usize {
        self.c_out * self.out_h() * self.out_w() * self.c_in * self.kh * self.kw
    }
}

fn out_dim(size: usize, k: usize, stride: usize, pad: usize) -> usize {
    let padded = size + 2 * pad;
    if stride == 0 || k == 0 || padded < k {
        0
    } else {
        (padded - k) / stride + 1
    }
}

/// Reusable buffers for packing and convolution staging: grow as needed, never shrink.
#[derive(Default, Debug)]
pub struct Scratch {
    /// One packing buffer per worker thread.
    pack: Vec<AlignedBuf>,
    /// Stride-phase copy of the padded convolution input.
    conv_in: AlignedBuf,
    /// Convolution output on the phase grid, before compaction.
    conv_out: AlignedBuf,
    /// Row offsets of the implicit im2col matrix.
    offsets: Vec<usize>,
    /// Winograd buffers, one per worker thread.
    wino: Vec<winograd::WinoBuf>,
}

impl Scratch {
    /// An empty scratch (allocates on first use).
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn new() -> Self {
        Scratch::default()
    }

    /// Bytes currently held.
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn capacity_bytes(&self) -> usize {
        let f = |b: &AlignedBuf| b.data.capacity() * 4;
        self.pack.iter().map(f).sum::<usize>()
            + f(&self.conv_in)
            + f(&self.conv_out)
            + self.wino.iter().map(|w| w.capacity_bytes()).sum::<usize>()
            + self.offsets.capacity() * core::mem::size_of::<usize>()
    }
}

/// A growable `f32` buffer whose usable part starts on a 64-byte boundary.
#[derive(Default, Debug)]
struct AlignedBuf {
    data: Vec<f32>,
}

impl AlignedBuf {
    /// Floats kept beyond the usable part, so that it can start on a 64-byte boundary.
    const PAD: usize = 16;

    /// Grows the buffer (fallibly) so that [`AlignedBuf::get`] of up to `len` floats does not
    /// allocate. Every kernel reserves its buffers this way on the calling thread before it
    /// starts (and before it hands parts to the workers).
    fn reserve(&mut self, len: usize, what: &str) -> crate::error::Result<()> {
        if len == 0 {
            // Nothing will be taken (e.g. a GEMM whose B is prepacked).
            return Ok(());
        }
        let want = len.saturating_add(Self::PAD);
        if self.data.len() < want {
            let more = want - self.data.len();
            crate::error::try_reserve(&mut self.data, more, what)?;
            self.data.resize(want, 0.0);
        }
        Ok(())
    }

    /// A 64-byte-aligned slice of `len` floats (contents unspecified). Allocates only when the
    /// kernel did not [`AlignedBuf::reserve`] `len` first.
    fn get(&mut self, len: usize) -> &mut [f32] {
        const PAD: usize = AlignedBuf::PAD;
        if self.data.len() < len + PAD {
            self.data.resize(len + PAD, 0.0);
        }
        let addr = self.data.as_ptr() as usize;
        let skip = ((64 - addr % 64) % 64) / 4;
        &mut self.data[skip..skip + len]
    }
}

#[track_caller]
fn check_len(name: &str, len: usize, need: usize) {
    if len < need {
        panic!("tmnet-lite kernels: `{name}` has {len} elements, the shapes need {need}");
    }
}
