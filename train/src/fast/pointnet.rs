//! The PointNet encoder (`crate::model::PointNet`) by hand: per point 3 -> 64 -> 128 -> 1024
//! (dense + batch norm, ReLU after the first two), max over each item's points, then dense
//! 1024 -> latent + batch norm + ReLU. The max pool's backward sends each (channel, item)
//! gradient to the point that won the max (the first one on ties).

use rayon::prelude::*;

use super::bn::{relu, relu_backward, Bn, BnCache};
use super::dense::Dense;
use super::{transpose, Kern};

/// Dense layer followed by batch norm.
#[derive(Debug, Clone, PartialEq)]
pub struct Layer {
    /// The dense part.
    pub dense: Dense,
    /// Its batch norm.
    pub bn: Bn,
}

impl Layer {
    /// A gradient holder of the same shape.
    pub fn zeros_like(&self) -> Self {
        Layer { dense: self.dense.zeros_like(), bn: self.bn.zeros_like() }
    }
}

/// PointNet weights (or gradients).
#[derive(Debug, Clone, PartialEq)]
pub struct PointNet {
    /// The three per-point layers.
    pub layers: Vec<Layer>,
    /// The global layer (1024 -> latent).
    pub fc: Layer,
}

/// What the backward needs from a forward pass.
#[derive(Debug)]
pub struct PointNetCache {
    b: usize,
    n: usize,
    /// The input `[3, R]`.
    x0: Vec<f32>,
    /// Pre-batch-norm values of each per-point layer.
    pre: Vec<Vec<f32>>,
    /// Post-ReLU outputs of the first two per-point layers.
    act: Vec<Vec<f32>>,
    bn: Vec<BnCache>,
    /// Winning column of each (channel, item) of the max pool, `[C, B]`.
    argmax: Vec<u32>,
    /// The pooled features `[C, B]`.
    pooled: Vec<f32>,
    fc_pre: Vec<f32>,
    fc_bn: BnCache,
    /// The latent `[latent, B]` (post-ReLU).
    zt: Vec<f32>,
}

impl PointNet {
    /// A gradient holder of the same shape.
    pub fn zeros_like(&self) -> Self {
        PointNet { layers: self.layers.iter().map(Layer::zeros_like).collect(), fc: self.fc.zeros_like() }
    }

    /// Latent size.
    pub fn latent(&self) -> usize {
        self.fc.dense.n_out
    }

    /// Latents `[b, latent]` (row-major) of `b` clouds of `n` points given channel-major
    /// `x0[3, b * n]`; updates the running statistics of training-mode batch norms.
    pub fn forward(&mut self, k: &mut Kern, x0: Vec<f32>, b: usize, n: usize) -> (Vec<f32>, PointNetCache) {
        let r = b * n;
        assert_eq!(x0.len(), 3 * r, "PointNet input");
        let mut pre = Vec::with_capacity(3);
        let mut act: Vec<Vec<f32>> = Vec::with_capacity(2);
        let mut caches = Vec::with_capacity(3);
        let last = self.layers.len() - 1;
        for (i, l) in self.layers.iter_mut().enumerate() {
            let x = if i == 0 { &x0 } else { &act[i - 1] };
            let p = l.dense.forward(k, x, r);
            if i < last {
                let (mut y, c) = l.bn.forward(&p, r);
                relu(&mut y);
                act.push(y);
                caches.push(c);
            } else {
                caches.push(l.bn.forward_stats(&p, r));
            }
            pre.push(p);
        }
        // Max over each item's points of the last layer's batch-normed output, computed per
        // element from its pre-activation (the output itself is never stored).
        let (l3, c3) = (&self.layers[last], &caches[last]);
        let ch = l3.dense.n_out;
        let p3 = &pre[last];
        let (pooled, argmax): (Vec<f32>, Vec<u32>) = (0..ch * b)
            .into_par_iter()
            .map(|cb| {
                let (c, item) = (cb / b, cb % b);
                let row = &p3[c * r + item * n..c * r + (item + 1) * n];
                let (mut best, mut at) = (f32::NEG_INFINITY, 0usize);
                for (i, &v) in row.iter().enumerate() {
                    let y = l3.bn.apply(c3, c, v);
                    if y > best {
                        best = y;
                        at = i;
                    }
                }
                (best, (item * n + at) as u32)
            })
            .unzip();
        let fc_pre = self.fc.dense.forward(k, &pooled, b);
        let (mut zt, fc_bn) = self.fc.bn.forward(&fc_pre, b);
        relu(&mut zt);
        let z = transpose(&zt, self.latent(), b);
        (z, PointNetCache { b, n, x0, pre, act, bn: caches, argmax, pooled, fc_pre, fc_bn, zt })
    }

    /// Gradients of every parameter given the gradient of the latents `dz[b, latent]`.
    pub fn backward(&self, k: &mut Kern, cache: PointNetCache, dz: &[f32]) -> PointNet {
        let (b, n) = (cache.b, cache.n);
        let r = b * n;
        let lat = self.latent();
        let mut g = self.zeros_like();
        // Global layer.
        let mut d = transpose(dz, b, lat);
        relu_backward(&cache.zt, &mut d);
        g.fc.bn = self.fc.bn.backward(&cache.fc_bn, &cache.fc_pre, &mut d, b);
        g.fc.dense = self.fc.dense.backward_params(k, &cache.pooled, &d, b);
        let dpooled = self.fc.dense.backward_input(k, &d, b);
        // Max pool: scatter to the winning columns.
        let last = self.layers.len() - 1;
        let ch = self.layers[last].dense.n_out;
        let mut d = vec![0.0f32; ch * r];
        d.par_chunks_mut(r).enumerate().for_each(|(c, row)| {
            for item in 0..b {
                row[cache.argmax[c * b + item] as usize] += dpooled[c * b + item];
            }
        });
        // Per-point layers, last to first.
        for i in (0..=last).rev() {
            let l = &self.layers[i];
            if i < last {
                relu_backward(&cache.act[i], &mut d);
            }
            g.layers[i].bn = l.bn.backward(&cache.bn[i], &cache.pre[i], &mut d, r);
            let x = if i == 0 { &cache.x0 } else { &cache.act[i - 1] };
            g.layers[i].dense = l.dense.backward_params(k, x, &d, r);
            if i > 0 {
                d = l.dense.backward_input(k, &d, r);
            }
        }
        g
    }
}
