//! The per-point MLP heads (the authors' PointGenCon as 1x1 Conv1d stacks, batch norm folded):
//! `[xyz ; latent] -> w1 -> ReLU -> w2 -> ReLU -> ... -> out -> tanh | sigmoid`.
//!
//! The latent part of the first layer is the same for every point of an image, so it is computed once
//! per image as an effective bias: `W1 [xyz ; z] + b1 = W1[:, :3] xyz + (W1[:, 3:] z + b1)`. The
//! error estimators of `xyz+stretch` models take four values per point (`[xyz ; s ; z]`,
//! [`crate::topology::stretch`]): the per-point part is then `W1[:, :4]`.
//!
//! Points go through the whole stack [`CHUNK`] at a time, so the activations of one chunk (at most
//! `widest layer x CHUNK` floats twice, about 4 MB for the authors' 1027-wide heads) stay in the
//! L2/L3 caches while the packed weights stream past them. With more than one thread, whole chunks
//! are handed to the workers; each chunk is computed the same way on any worker, so the result is
//! bit-identical to one thread.
//!
//! With [`Precision::Bf16`] (x86-64 AVX512-BF16 only) every layer after the first runs the bf16
//! GEMM ([`kernels::gemm_bf16`]) on weights rounded and packed at load; the first layer's three
//! xyz columns (k = 3, where bf16 would save nothing) and the latent bias stay f32. The bf16
//! kernel is AMX-BF16 where the process may use the tiles, AVX512-BF16 otherwise
//! ([`kernels::Bf16Kernel::detect`], reported by [`Head::bf16_kernel_name`]).

use alloc::borrow::Cow;
use alloc::vec;
use alloc::vec::Vec;

use super::{Packing, Precision, Store, Tensor};
use crate::config::names;
use crate::error::{bail, expect_alloc, try_to_vec, try_vec, try_with_capacity, Result};
use crate::format::{DType, Weights};
use crate::kernels::{self, Act, Ctx, Epilogue, PackedMatrix, Scratch};
use crate::simd::Isa;

/// Points per pass through the stack (a multiple of every micro-kernel's panel width: 48, 16, 12, 8).
pub const CHUNK: usize = 480;

/// The per-point weights of one layer.
#[derive(Debug)]
enum LayerW {
    /// As stored: `rows x k` with row stride `lda`; `None` reads the xyz columns of an f32 W1.
    Plain { w: Option<Tensor>, k: usize, lda: usize },
    /// Packed once for the engine's ISA.
    Packed(PackedMatrix),
    /// Rounded to bf16 and packed once ([`Precision::Bf16`]).
    #[cfg(target_arch = "x86_64")]
    Bf16(kernels::Bf16Matrix),
}

#[derive(Debug)]
struct Layer {
    w: LayerW,
    rows: usize,
    /// Unused for the first layer (the per-image bias replaces it).
    b: Tensor,
}

/// W1 (`rows x (P + latent)`, P per-point columns), whose latent columns give the per-image bias.
#[derive(Debug)]
enum W1 {
    /// f32 values (borrowed from the file, or converted from int8).
    F32(Tensor),
    /// f16 / bf16 in the file, widened a block of rows at a time when the bias is computed, so
    /// the largest matrix of each head is never held as f32.
    Half { offset: usize, bf16: bool, rows: usize, cols: usize },
}

/// Rows of a half-precision W1 widened per [`kernels::gemv`] call.
const HALF_ROWS: usize = 64;

fn widen(bytes: &[u8], bf16: bool) -> f32 {
    let bits = u16::from_le_bytes([bytes[0], bytes[1]]);
    if bf16 {
        half::bf16::from_bits(bits).to_f32()
    } else {
        half::f16::from_bits(bits).to_f32()
    }
}

/// One MLP head.
#[derive(Debug)]
pub struct Head {
    w1: W1,
    layers: Vec<Layer>,
    act: Act,
    latent: usize,
    out: usize,
    /// Per-point inputs (3: xyz; 4: xyz and stretch).
    pdim: usize,
}

impl Head {
    /// Load head `name` (one of [`names::HEADS`]) with hidden `widths`, output `out` and final `act`,
    /// packing the per-point weights for `isa` unless `packing` is [`Packing::None`].
    #[allow(clippy::too_many_arguments)]
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn load(w: &Weights<'_>, isa: Isa, packing: Packing, name: &str, latent: usize, widths: &[usize], out: usize, act: Act) -> Result<Head> {
        Self::load_with(w, isa, packing, Precision::F32, name, 3, latent, widths, out, act)
    }

    /// [`Head::load`] with a choice of [`Precision`] and `pdim` per-point inputs (3, or an estimator's
    /// `EstimatorInput::point_dim()`): with
    /// [`Precision::Bf16`] the layers after the first are rounded to bf16 and packed (whatever
    /// `packing`); an `InvalidOptions` error when this host cannot run the bf16 kernel.
    #[allow(clippy::too_many_arguments)]
    pub fn load_with(
        w: &Weights<'_>,
        isa: Isa,
        packing: Packing,
        precision: Precision,
        name: &str,
        pdim: usize,
        latent: usize,
        widths: &[usize],
        out: usize,
        act: Act,
    ) -> Result<Head> {
        if precision == Precision::Bf16 && !crate::simd::bf16_available() {
            bail!(InvalidOptions, "precision bf16 needs an x86-64 CPU with AVX512-BF16 (and AVX-512F/BW/VL), which this machine lacks");
        }
        let max_pdim = crate::config::EstimatorInput { stretch: true, fourier: crate::config::EstimatorInput::MAX_FOURIER }.point_dim();
        if !(3..=max_pdim).contains(&pdim) {
            bail!(InvalidOptions, "a head takes 3..={} values per point, not {}", max_pdim, pdim);
        }
        let mut dims = vec![pdim + latent];
        dims.extend_from_slice(widths);
        dims.push(out);
        let pack = packing != Packing::None;
        let mut layers = Vec::with_capacity(dims.len() - 1);
        let mut w1 = None;
        for (i, pair) in dims.windows(2).enumerate() {
            let (rows, cols) = (pair[1], pair[0]);
            let wname = names::head_weight(name, i + 1);
            let b = Tensor::load(w, &names::head_bias(name, i + 1), &[rows])?;
            let k = if i == 0 { pdim } else { cols };
            let lw = if i == 0 {
                let view = w.expect(&wname, &[rows, cols])?;
                let (first, xyz): (W1, Option<Vec<f32>>) = match view.info.dtype {
                    DType::F16 | DType::BF16 => {
                        let bf16 = view.info.dtype == DType::BF16;
                        let mut xyz = try_with_capacity(rows * pdim, "a head's per-point first-layer weights")?;
                        xyz.extend((0..rows * pdim).map(|i| widen(&view.bytes[((i / pdim) * cols + i % pdim) * 2..], bf16)));
                        (W1::Half { offset: view.info.offset, bf16, rows, cols }, Some(xyz))
                    }
                    _ => {
                        let t = Tensor::load(w, &wname, &[rows, cols])?;
                        let xyz = if pack {
                            let st = Store::new(w);
                            let all = st.get(&t);
                            let mut xyz = try_with_capacity(rows * pdim, "a head's per-point first-layer weights")?;
                            xyz.extend((0..rows * pdim).map(|i| all[(i / pdim) * cols + i % pdim]));
                            Some(xyz)
                        } else {
                            None
                        };
                        (W1::F32(t), xyz)
                    }
                };
                w1 = Some(first);
                match xyz {
                    // Only the xyz (and stretch) columns are per point (a small copy).
                    Some(xyz) if pack => LayerW::Packed(PackedMatrix::try_new(isa, rows, pdim, &xyz, pdim)?),
                    Some(xyz) => LayerW::Plain { w: Some(Tensor::owned(xyz, &[rows, pdim])), k, lda: pdim },
                    None => LayerW::Plain { w: None, k, lda: cols },
                }
            } else if precision == Precision::Bf16 {
                let v: Cow<'_, [f32]> = w.f32(&wname, &[rows, cols])?;
                bf16_layer(rows, cols, &v)?
            } else if pack {
                let v: Cow<'_, [f32]> = w.f32(&wname, &[rows, cols])?;
                LayerW::Packed(PackedMatrix::try_new(isa, rows, cols, &v, cols)?)
            } else {
                LayerW::Plain { w: Some(Tensor::load(w, &wname, &[rows, cols])?), k, lda: cols }
            };
            layers.push(Layer { w: lw, rows, b });
        }
        let w1 = w1.expect("a head has at least one layer");
        Ok(Head { w1, layers, act, latent, out, pdim })
    }

    /// Output values per point.
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn out_dim(&self) -> usize {
        self.out
    }

    /// Input values per point (3: xyz; 4: xyz and stretch).
    pub fn point_dim(&self) -> usize {
        self.pdim
    }

    /// The bf16 GEMM kernel of the layers after the first ([`kernels::Bf16Kernel::name`]), or
    /// `None` for an f32 head.
    pub fn bf16_kernel_name(&self) -> Option<&'static str> {
        self.layers.iter().find_map(|l| match &l.w {
            #[cfg(target_arch = "x86_64")]
            LayerW::Bf16(p) => Some(p.kernel().name()),
            _ => None,
        })
    }

    /// Multiply-adds per point (excluding the once-per-image latent part).
    pub fn macs_per_point(&self) -> u64 {
        let mut k = self.pdim;
        let mut total = 0u64;
        for l in &self.layers {
            total += (l.rows * k) as u64;
            k = l.rows;
        }
        total
    }

    /// Bytes held beside the weights file: packed per-point weights and converted tensors.
    pub fn prepared_bytes(&self) -> usize {
        let w1 = match &self.w1 {
            W1::F32(t) => t.owned_bytes(),
            W1::Half { .. } => 0,
        };
        w1 + self
            .layers
            .iter()
            .map(|l| {
                l.b.owned_bytes()
                    + match &l.w {
                        LayerW::Plain { w, .. } => w.as_ref().map_or(0, Tensor::owned_bytes),
                        LayerW::Packed(p) => p.heap_bytes(),
                        #[cfg(target_arch = "x86_64")]
                        LayerW::Bf16(p) => p.heap_bytes(),
                    }
            })
            .sum::<usize>()
    }

    /// The once-per-image part: `W1[:, P:] z + b1`.
    pub fn latent_bias(&self, st: &Store<'_>, ctx: &Ctx, z: &[f32]) -> Result<Vec<f32>> {
        if z.len() != self.latent {
            bail!(InvalidOptions, "latent has {} values, the head expects {}", z.len(), self.latent);
        }
        let mut bias = try_to_vec(st.get(&self.layers[0].b), "a head's per-image bias")?;
        match &self.w1 {
            W1::F32(t) => {
                let (m, k_in) = (t.shape()[0], t.shape()[1]);
                kernels::gemv(ctx, m, self.latent, &st.get(t)[self.pdim..], k_in, z, &mut bias, true);
            }
            &W1::Half { offset, bf16, rows, cols } => {
                // Each output is the same lane-blocked dot product as on a converted matrix.
                let mut block = try_vec(HALF_ROWS.min(rows) * self.latent, 0f32, "a block of a head's widened first-layer weights")?;
                for r0 in (0..rows).step_by(HALF_ROWS) {
                    let n = HALF_ROWS.min(rows - r0);
                    for r in 0..n {
                        let src = &st.file[offset + ((r0 + r) * cols + self.pdim) * 2..][..self.latent * 2];
                        for (d, b) in block[r * self.latent..(r + 1) * self.latent].iter_mut().zip(src.chunks_exact(2)) {
                            *d = widen(b, bf16);
                        }
                    }
                    kernels::gemv(ctx, n, self.latent, &block, self.latent, z, &mut bias[r0..r0 + n], true);
                }
            }
        }
        Ok(bias)
    }

    /// Evaluate a 3-input head at `points` with the precomputed [`Head::latent_bias`]; returns
    /// one row of `out_dim()` values per point. Panics when a buffer cannot be allocated
    /// ([`Head::try_forward_rows`] returns that as an error).
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn forward(&self, st: &Store<'_>, ctx: &Ctx, s: &mut Scratch, bias1: &[f32], points: &[[f32; 3]]) -> Vec<f32> {
        assert_eq!(self.pdim, 3, "this head takes {} values per point: use forward_rows", self.pdim);
        self.forward_rows(st, ctx, s, bias1, points.as_flattened())
    }

    /// Evaluate the head at `rows` (`point_dim()` values per point, row-major); returns one row of
    /// `out_dim()` values per point. Panics when a buffer cannot be allocated
    /// ([`Head::try_forward_rows`] returns that as an error).
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn forward_rows(&self, st: &Store<'_>, ctx: &Ctx, s: &mut Scratch, bias1: &[f32], rows: &[f32]) -> Vec<f32> {
        expect_alloc(self.try_forward_rows(st, ctx, s, bias1, rows))
    }

    /// [`Head::forward_rows`], with an [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory)
    /// error when the output, the activations of a chunk or the scratch cannot be allocated (on
    /// any worker thread).
    pub fn try_forward_rows(&self, st: &Store<'_>, ctx: &Ctx, s: &mut Scratch, bias1: &[f32], rows: &[f32]) -> Result<Vec<f32>> {
        let pd = self.pdim;
        assert!(rows.len().is_multiple_of(pd), "rows of {} values", pd);
        let n_points = rows.len() / pd;
        let mut result = try_vec(n_points * self.out, 0f32, "a head's outputs")?;
        let n_chunks = n_points.div_ceil(CHUNK);
        let threads = if cfg!(feature = "std") { ctx.threads.max(1).min(n_chunks) } else { 1 };
        if threads <= 1 {
            // One worker (the kernels may still split each GEMM over ctx.threads).
            let mut bufs = Buffers::new(self, n_points.min(CHUNK))?;
            for (pts, res) in rows.chunks(CHUNK * pd).zip(result.chunks_mut(CHUNK * self.out)) {
                self.chunk(st, ctx, s, &mut bufs, bias1, pts, res)?;
            }
            return Ok(result);
        }
        #[cfg(feature = "std")]
        {
            use std::sync::atomic::{AtomicBool, Ordering};
            // Chunks are taken from a shared queue (the machine may be busy with other work), each
            // run on one thread. A worker that cannot allocate stops the others and its error is
            // returned (the first in thread order).
            let one = Ctx { threads: 1, ..*ctx };
            let queue = std::sync::Mutex::new(rows.chunks(CHUNK * pd).zip(result.chunks_mut(CHUNK * self.out)));
            let failed = AtomicBool::new(false);
            let work = |s: &mut Scratch| -> Result<()> {
                let run = |s: &mut Scratch| -> Result<()> {
                    let mut bufs = Buffers::new(self, CHUNK)?;
                    while !failed.load(Ordering::Relaxed) {
                        let next = queue.lock().unwrap_or_else(|e| e.into_inner()).next();
                        match next {
                            Some((pts, res)) => self.chunk(st, &one, s, &mut bufs, bias1, pts, res)?,
                            None => break,
                        }
                    }
                    Ok(())
                };
                let r = run(s);
                if r.is_err() {
                    failed.store(true, Ordering::Relaxed);
                }
                r
            };
            std::thread::scope(|scope| -> Result<()> {
                let others: Vec<_> = (1..threads).map(|_| scope.spawn(|| work(&mut Scratch::new()))).collect();
                let mine = work(s);
                let theirs = others.into_iter().map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)));
                core::iter::once(mine).chain(theirs).collect::<Result<Vec<()>>>().map(drop)
            })?;
        }
        Ok(result)
    }

    /// One chunk of at most [`CHUNK`] points (`point_dim()` values each) through every layer;
    /// `res` gets its rows.
    #[allow(clippy::too_many_arguments)]
    fn chunk(&self, st: &Store<'_>, ctx: &Ctx, s: &mut Scratch, bufs: &mut Buffers, bias1: &[f32], pts: &[f32], res: &mut [f32]) -> Result<()> {
        let pd = self.pdim;
        let n = pts.len() / pd;
        let Buffers { x, a, b } = bufs;
        for (j, p) in pts.chunks_exact(pd).enumerate() {
            for (c, &v) in p.iter().enumerate() {
                x[c * n + j] = v;
            }
        }
        let last = self.layers.len() - 1;
        let mut k_prev = pd;
        for (i, l) in self.layers.iter().enumerate() {
            let m = l.rows;
            let act = if i == last { self.act } else { Act::Relu };
            let bias = if i == 0 { bias1 } else { st.get(&l.b) };
            let src: &[f32] = if i == 0 { &x[..pd * n] } else { &a[..k_prev * n] };
            let epi = Epilogue { bias: Some(bias), residual: None, act };
            let dst = &mut b[..m * n];
            match &l.w {
                LayerW::Packed(p) => kernels::try_gemm_packed(ctx, s, p, n, src, n, dst, n, epi)?,
                #[cfg(target_arch = "x86_64")]
                LayerW::Bf16(p) => kernels::try_gemm_bf16(ctx, s, p, n, src, n, dst, n, epi)?,
                LayerW::Plain { w, k, lda } => {
                    let a = match (w, &self.w1) {
                        (Some(t), _) => st.get(t),
                        (None, W1::F32(t)) => st.get(t),
                        (None, W1::Half { .. }) => unreachable!("a half-precision W1 always has its xyz columns converted"),
                    };
                    kernels::try_gemm(ctx, s, m, n, *k, a, *lda, src, n, dst, n, epi)?
                }
            }
            core::mem::swap(a, b);
            k_prev = m;
        }
        for o in 0..self.out {
            for j in 0..n {
                res[j * self.out + o] = a[o * n + j];
            }
        }
        Ok(())
    }
}

/// A per-point layer in bf16 (the host was checked by [`Head::load_with`]).
fn bf16_layer(rows: usize, cols: usize, v: &[f32]) -> Result<LayerW> {
    #[cfg(target_arch = "x86_64")]
    {
        let packed = match kernels::Bf16Kernel::detect() {
            Some(kernel) => kernels::Bf16Matrix::try_with_kernel(kernel, rows, cols, v, cols)?,
            None => None,
        };
        match packed {
            Some(m) => Ok(LayerW::Bf16(m)),
            None => bail!(InvalidOptions, "precision bf16 needs an x86-64 CPU with AVX512-BF16, which this machine lacks"),
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (rows, cols, v);
        bail!(InvalidOptions, "precision bf16 needs an x86-64 CPU with AVX512-BF16 (this build is not for x86-64)")
    }
}

/// One worker's activation buffers.
struct Buffers {
    x: Vec<f32>,
    a: Vec<f32>,
    b: Vec<f32>,
}

impl Buffers {
    fn new(h: &Head, n: usize) -> Result<Self> {
        let max_w = h.layers.iter().map(|l| l.rows).max().unwrap_or(1);
        let n = n.max(1);
        const WHAT: &str = "a head's activations";
        Ok(Buffers { x: try_vec(h.pdim * n, 0f32, WHAT)?, a: try_vec(max_w * n, 0f32, WHAT)?, b: try_vec(max_w * n, 0f32, WHAT)? })
    }
}
