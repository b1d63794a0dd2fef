//! The authors' point-cloud encoder (PointNetfeat without the STN, `model.py:41-74`, then
//! Linear + BN + ReLU; section 7 of the reference): per point 3 -> 64 (ReLU) -> 128 (ReLU) -> 1024
//! (no ReLU), max over points, then fc 1024 -> latent with ReLU. Batch norm is folded.

use alloc::vec;
use alloc::vec::Vec;

use super::{Store, Tensor};
use crate::error::{bail, Result};
use crate::format::Weights;
use crate::kernels::{self, Act, Ctx, Epilogue, Scratch};

/// Most points an input cloud may have.
pub const MAX_POINTS: usize = 1 << 20;

/// The point encoder.
#[derive(Debug)]
pub struct PointNet {
    convs: [(Tensor, Tensor); 3],
    fc: (Tensor, Tensor),
    latent: usize,
}

impl PointNet {
    /// Load `pointnet.*`.
    pub fn load(w: &Weights<'_>, latent: usize) -> Result<Self> {
        let c = |name: &str, o: usize, i: usize| -> Result<(Tensor, Tensor)> {
            Ok((Tensor::load(w, &alloc::format!("{name}.weight"), &[o, i])?, Tensor::load(w, &alloc::format!("{name}.bias"), &[o])?))
        };
        Ok(PointNet {
            convs: [c("pointnet.conv1", 64, 3)?, c("pointnet.conv2", 128, 64)?, c("pointnet.conv3", 1024, 128)?],
            fc: c("pointnet.fc", latent, 1024)?,
            latent,
        })
    }

    /// Bytes of converted tensors held (0 for an f32 file).
    pub fn prepared_bytes(&self) -> usize {
        self.convs.iter().chain(core::iter::once(&self.fc)).map(|(w, b)| w.owned_bytes() + b.owned_bytes()).sum()
    }

    /// Encode a point cloud to the latent vector.
    pub fn forward(&self, st: &Store<'_>, ctx: &Ctx, s: &mut Scratch, points: &[[f32; 3]]) -> Result<Vec<f32>> {
        let n = points.len();
        if n == 0 || n > MAX_POINTS {
            bail!(InvalidPoints, "point cloud has {} points, expected 1..={}", n, MAX_POINTS);
        }
        if points.iter().any(|p| p.iter().any(|v| !v.is_finite())) {
            bail!(InvalidPoints, "point cloud has a non-finite coordinate");
        }
        let mut x = vec![0f32; 3 * n];
        for (j, p) in points.iter().enumerate() {
            x[j] = p[0];
            x[n + j] = p[1];
            x[2 * n + j] = p[2];
        }
        let mut k = 3;
        for (i, (w, b)) in self.convs.iter().enumerate() {
            let m = w.shape()[0];
            let mut y = vec![0f32; m * n];
            let act = if i < 2 { Act::Relu } else { Act::None };
            kernels::gemm(ctx, s, m, n, k, st.get(w), k, &x, n, &mut y, n, Epilogue { bias: Some(st.get(b)), residual: None, act });
            x = y;
            k = m;
        }
        let feat: Vec<f32> = x.chunks_exact(n).map(|row| row.iter().copied().fold(f32::NEG_INFINITY, f32::max)).collect();
        let mut z = st.get(&self.fc.1).to_vec();
        kernels::gemv(ctx, self.latent, 1024, st.get(&self.fc.0), 1024, &feat, &mut z, true);
        for v in &mut z {
            *v = v.max(0.0);
        }
        Ok(z)
    }
}
