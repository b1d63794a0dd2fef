//! Hand-written training steps on the core's GEMM kernels (issue #23): fixed-shape forward,
//! backward and Adam for the point-cloud autoencoder step (`ae` stage), an alternative to burn's
//! autodiff that the tests check against burn's gradients.
//!
//! Layout: every per-point activation is channel-major, `[C, R]` row-major with `R = B * N`
//! columns (column `b * N + i` is point `i` of item `b`, burn's row order), so a dense layer is
//! one GEMM `W^T X` with the bias as the GEMM epilogue's per-row bias, and batch norm reduces
//! over contiguous rows. Weights keep burn's `[in, out]` layout (the checkpoint's).
//!
//! * [`dense`]: `pre = W^T X + b` and its input, weight and bias gradients (the two transposed
//!   products `W dP` and `dP X^T` as GEMMs on explicitly transposed copies of the narrower
//!   operand).
//! * [`bn`]: batch norm over the columns, in training mode (batch statistics, running-statistic
//!   update as burn's `BatchNorm`) or inference mode (`RunConfig::frozen_bn`), forward and
//!   backward; ReLU backward as a mask.
//! * [`pointnet`]: the PointNet (3 -> 64 -> 128 -> 1024, max over points, dense -> latent),
//!   max-pool backward through the argmax of each channel and item.
//! * [`head`]: a per-point MLP head (deform1) with its first layer split into the per-point and
//!   the per-image (latent) parts, tanh output.
//! * [`ae`]: the whole `ae` step (Chamfer through the trainer's nearest-neighbour indices) and
//!   the bridge to the burn module (weights in, gradients and running statistics out).
//! * [`adam`]: burn's Adam (as the trainer configures it) on flat vectors.

pub mod adam;
pub mod ae;
pub mod bn;
pub mod dense;
pub mod head;
pub mod pointnet;

use rayon::prelude::*;
use tmnet_lite::kernels::{self, Ctx, Epilogue, Scratch};

/// Which implementation computes a training step's gradients (`--backend burn|fast`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Backend {
    /// burn's autodiff (the reference; every stage).
    #[default]
    Burn,
    /// The hand-written steps of this module where a stage has one (`ae`), burn elsewhere.
    Fast,
}

/// The GEMM context of a step: ISA, threads and the kernels' packing buffers.
#[derive(Debug)]
pub struct Kern {
    /// ISA and thread count of the core's kernels.
    pub ctx: Ctx,
    scratch: Scratch,
}

impl Kern {
    /// The best ISA on `threads` threads.
    pub fn new(threads: usize) -> Self {
        Kern { ctx: Ctx::with(tmnet_lite::Isa::detect(), threads.max(1)), scratch: Scratch::new() }
    }

    /// `C[m x n] = A[m x k] B[k x n] (+ bias[row])`, row-major with row strides `lda`, `ldb`,
    /// `ldc` (the core's [`kernels::gemm`]).
    #[allow(clippy::too_many_arguments)]
    pub fn mm(&mut self, m: usize, n: usize, k: usize, a: &[f32], lda: usize, b: &[f32], ldb: usize, c: &mut [f32], ldc: usize, bias: Option<&[f32]>) {
        kernels::gemm(&self.ctx, &mut self.scratch, m, n, k, a, lda, b, ldb, c, ldc, Epilogue { bias, residual: None, act: kernels::Act::None });
    }
}

impl Default for Kern {
    fn default() -> Self {
        Kern::new(rayon::current_num_threads())
    }
}

/// The transpose of the row-major `rows x cols` matrix `src` (`cols x rows`), in tiles of 32 x 32,
/// bands of output rows in parallel.
pub fn transpose(src: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    assert_eq!(src.len(), rows * cols, "transpose: {} elements for {rows} x {cols}", src.len());
    let mut dst = vec![0.0f32; rows * cols];
    if rows == 0 || cols == 0 {
        return dst;
    }
    const T: usize = 32;
    // Output row j (input column j) holds `rows` elements; bands of T output rows.
    dst.par_chunks_mut(T * rows).enumerate().for_each(|(band, out)| {
        let j0 = band * T;
        let j1 = (j0 + T).min(cols);
        for i0 in (0..rows).step_by(T) {
            let i1 = (i0 + T).min(rows);
            for i in i0..i1 {
                let row = &src[i * cols..(i + 1) * cols];
                for j in j0..j1 {
                    out[(j - j0) * rows + i] = row[j];
                }
            }
        }
    });
    dst
}

/// Sum of each of the `rows` rows of the row-major `[rows, cols]` matrix `x` (f64 accumulation).
pub fn row_sums(x: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    assert_eq!(x.len(), rows * cols);
    if cols == 0 {
        return vec![0.0; rows];
    }
    x.par_chunks(cols).map(|r| r.iter().map(|&v| v as f64).sum::<f64>() as f32).collect()
}

/// Points as a channel-major `[3, n]` matrix (row `c` holds coordinate `c` of every point).
pub fn points_cm(items: &[Vec<[f32; 3]>]) -> Vec<f32> {
    let flat: Vec<f32> = items.iter().flat_map(|p| p.iter().flatten().copied()).collect();
    let n = flat.len() / 3;
    transpose(&flat, n, 3)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transpose_matches_the_definition_on_tails() {
        for (r, c) in [(1, 1), (3, 70), (33, 31), (65, 3), (100, 129)] {
            let x: Vec<f32> = (0..r * c).map(|i| i as f32 * 0.5 - 3.0).collect();
            let t = transpose(&x, r, c);
            for i in 0..r {
                for j in 0..c {
                    assert_eq!(t[j * r + i], x[i * c + j], "{r}x{c} at ({i},{j})");
                }
            }
            assert_eq!(transpose(&t, c, r), x);
        }
    }

    #[test]
    fn kern_mm_matches_the_scalar_reference_with_strides() {
        let mut k = Kern::new(2);
        let (m, n, kk) = (7, 37, 19);
        let a: Vec<f32> = (0..m * (kk + 2)).map(|i| ((i * 7) % 13) as f32 * 0.1 - 0.6).collect();
        let b: Vec<f32> = (0..kk * (n + 5)).map(|i| ((i * 5) % 11) as f32 * 0.2 - 1.0).collect();
        let bias: Vec<f32> = (0..m).map(|i| i as f32).collect();
        let mut c = vec![0.0; m * (n + 1)];
        let mut r = c.clone();
        k.mm(m, n, kk, &a, kk + 2, &b, n + 5, &mut c, n + 1, Some(&bias));
        kernels::reference::gemm(m, n, kk, &a, kk + 2, &b, n + 5, &mut r, n + 1, Epilogue { bias: Some(&bias), residual: None, act: kernels::Act::None });
        for (x, y) in c.iter().zip(&r) {
            assert!((x - y).abs() <= 1e-4 * (1.0 + y.abs()), "{x} vs {y}");
        }
    }
}
