//! The authors' point-cloud encoder (PointNetfeat without the STN, `model.py:41-74`, then
//! Linear + BN + ReLU; section 7 of the reference): per point 3 -> 64 (ReLU) -> 128 (ReLU) -> 1024
//! (no ReLU), max over points, then fc 1024 -> latent with ReLU. Batch norm is folded.

use alloc::vec::Vec;

use super::{Store, Tensor};
use crate::error::{bail, try_to_vec, try_vec, Result};
use crate::format::Weights;
use crate::kernels::{self, Act, Ctx, Epilogue, Scratch};

/// Most points an input cloud may have.
pub const MAX_POINTS: usize = 1 << 20;

/// Points per pass through the per-point layers.
const CHUNK: usize = 4096;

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
        // Points go through the per-point layers in chunks of `CHUNK` with a running max, so the
        // working set is `CHUNK x 1024` floats (16 MiB) for any cloud size, not `n x 1024` (4 GiB at
        // `MAX_POINTS`). Every output column depends on its own point only, and max is exact, so
        // chunking changes nothing but the peak (`core/tests/engine.rs`,
        // `point_encoder_matches_reference_across_chunks`).
        let mut feat = try_vec(1024, f32::NEG_INFINITY, "the point encoder's features")?;
        let c = n.min(CHUNK);
        const WHAT: &str = "the point encoder's activations";
        let mut x = try_vec(3 * c, 0f32, WHAT)?;
        let mut h1 = try_vec(64 * c, 0f32, WHAT)?;
        let mut h2 = try_vec(128 * c, 0f32, WHAT)?;
        let mut h3 = try_vec(1024 * c, 0f32, WHAT)?;
        for part in points.chunks(CHUNK) {
            let nc = part.len();
            for (j, p) in part.iter().enumerate() {
                x[j] = p[0];
                x[nc + j] = p[1];
                x[2 * nc + j] = p[2];
            }
            let layers: [(&mut [f32], usize, usize, Act); 3] = [(&mut h1[..64 * nc], 64, 3, Act::Relu), (&mut h2[..128 * nc], 128, 64, Act::Relu), (&mut h3[..1024 * nc], 1024, 128, Act::None)];
            let mut input: &[f32] = &x[..3 * nc];
            for ((y, m, k, act), (w, b)) in layers.into_iter().zip(&self.convs) {
                kernels::try_gemm(ctx, s, m, nc, k, st.get(w), k, input, nc, y, nc, Epilogue { bias: Some(st.get(b)), residual: None, act })?;
                input = y;
            }
            for (f, row) in feat.iter_mut().zip(input.chunks_exact(nc)) {
                *f = row.iter().copied().fold(*f, f32::max);
            }
        }
        let mut z = try_to_vec(st.get(&self.fc.1), "the latent vector")?;
        kernels::gemv(ctx, self.latent, 1024, st.get(&self.fc.0), 1024, &feat, &mut z, true);
        for v in &mut z {
            *v = v.max(0.0);
        }
        Ok(z)
    }
}
