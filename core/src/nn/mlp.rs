//! The per-point MLP heads (the authors' PointGenCon as 1x1 Conv1d stacks, batch norm folded):
//! `[xyz ; latent] -> w1 -> ReLU -> w2 -> ReLU -> ... -> out -> tanh | sigmoid`.
//!
//! The latent part of the first layer is the same for every point of an image, so it is computed once
//! per image as an effective bias: `W1 [xyz ; z] + b1 = W1[:, :3] xyz + (W1[:, 3:] z + b1)`.

use alloc::vec;
use alloc::vec::Vec;

use super::{Store, Tensor};
use crate::config::names;
use crate::error::{bail, Result};
use crate::format::Weights;
use crate::kernels::{self, Act, Ctx, Epilogue, Scratch};

/// Points processed per GEMM batch: bounds the activation memory (about 2 x 1027 x 2048 f32 = 16 MB).
const CHUNK: usize = 2048;

/// One MLP head.
#[derive(Debug)]
pub struct Head {
    layers: Vec<(Tensor, Tensor)>,
    act: Act,
    latent: usize,
    out: usize,
}

impl Head {
    /// Load head `name` (one of [`names::HEADS`]) with hidden `widths`, output `out` and final `act`.
    pub fn load(w: &Weights<'_>, name: &str, latent: usize, widths: &[usize], out: usize, act: Act) -> Result<Head> {
        let mut dims = vec![3 + latent];
        dims.extend_from_slice(widths);
        dims.push(out);
        let mut layers = Vec::with_capacity(dims.len() - 1);
        for (i, pair) in dims.windows(2).enumerate() {
            let l = i + 1;
            layers.push((
                Tensor::load(w, &names::head_weight(name, l), &[pair[1], pair[0]])?,
                Tensor::load(w, &names::head_bias(name, l), &[pair[1]])?,
            ));
        }
        Ok(Head { layers, act, latent, out })
    }

    /// Output values per point.
    pub fn out_dim(&self) -> usize {
        self.out
    }

    /// Multiply-adds per point (excluding the once-per-image latent part).
    pub fn macs_per_point(&self) -> u64 {
        self.layers.iter().enumerate().map(|(i, (w, _))| {
            let (o, k) = (w.shape()[0], w.shape()[1]);
            (o * if i == 0 { 3 } else { k }) as u64
        }).sum()
    }

    /// The once-per-image part: `W1[:, 3:] z + b1`.
    pub fn latent_bias(&self, st: &Store<'_>, ctx: &Ctx, z: &[f32]) -> Result<Vec<f32>> {
        if z.len() != self.latent {
            bail!(InvalidOptions, "latent has {} values, the head expects {}", z.len(), self.latent);
        }
        let (w1, b1) = &self.layers[0];
        let (m, k_in) = (w1.shape()[0], w1.shape()[1]);
        let mut bias = st.get(b1).to_vec();
        kernels::gemv(ctx, m, self.latent, &st.get(w1)[3..], k_in, z, &mut bias, true);
        Ok(bias)
    }

    /// Evaluate the head at `points` with the precomputed [`Head::latent_bias`]; returns one row of
    /// `out_dim()` values per point.
    pub fn forward(&self, st: &Store<'_>, ctx: &Ctx, s: &mut Scratch, bias1: &[f32], points: &[[f32; 3]]) -> Vec<f32> {
        let n_all = points.len();
        let mut result = vec![0f32; n_all * self.out];
        let max_w = self.layers.iter().map(|(w, _)| w.shape()[0]).max().unwrap_or(1);
        let mut a = vec![0f32; max_w * CHUNK.min(n_all.max(1))];
        let mut b = vec![0f32; max_w * CHUNK.min(n_all.max(1))];
        let mut x = vec![0f32; 3 * CHUNK.min(n_all.max(1))];
        for start in (0..n_all).step_by(CHUNK) {
            let n = CHUNK.min(n_all - start);
            for (j, p) in points[start..start + n].iter().enumerate() {
                x[j] = p[0];
                x[n + j] = p[1];
                x[2 * n + j] = p[2];
            }
            let last = self.layers.len() - 1;
            for (i, (w, bt)) in self.layers.iter().enumerate() {
                let (m, k_full) = (w.shape()[0], w.shape()[1]);
                let act = if i == last { self.act } else { Act::Relu };
                let (src, k, bias) = if i == 0 { (&x[..3 * n], 3, bias1) } else { (&a[..k_full * n], k_full, st.get(bt)) };
                let epi = Epilogue { bias: Some(bias), residual: None, act };
                kernels::gemm(ctx, s, m, n, k, st.get(w), k_full, src, n, &mut b[..m * n], n, epi);
                core::mem::swap(&mut a, &mut b);
            }
            for o in 0..self.out {
                for j in 0..n {
                    result[(start + j) * self.out + o] = a[o * n + j];
                }
            }
        }
        result
    }
}
