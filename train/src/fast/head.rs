//! A per-point MLP head (`crate::model::Head`) by hand, with tanh on the output (deform1):
//! `[p; z] -> h1 -> ... -> K`, the first layer split into the per-point part `W1x p` and the
//! per-image part `W1z z + b1`, each layer dense + batch norm + ReLU, then the output layer.

use rayon::prelude::*;

use super::bn::{relu, relu_backward, Bn, BnCache};
use super::dense::Dense;
use super::pointnet::Layer;
use super::{transpose, Kern};

/// Head weights (or gradients).
#[derive(Debug, Clone, PartialEq)]
pub struct Head {
    /// Per-point part of the first layer (`w1x [P, h1]`) with the first layer's bias `b1`.
    pub first: Dense,
    /// Latent part of the first layer, `[latent, h1]`.
    pub w1z: Vec<f32>,
    /// Latent size.
    pub latent: usize,
    /// Batch norm after the first layer.
    pub bn1: Bn,
    /// Further hidden layers.
    pub hidden: Vec<Layer>,
    /// Output layer (`wo [h_last, K]`, `bo`).
    pub out: Dense,
}

/// What the backward needs from a forward pass.
#[derive(Debug)]
pub struct HeadCache {
    b: usize,
    n: usize,
    pts: Vec<f32>,
    z: Vec<f32>,
    /// Pre-batch-norm values of the first and each hidden layer.
    pre: Vec<Vec<f32>>,
    /// Post-ReLU outputs of the same layers.
    act: Vec<Vec<f32>>,
    bn: Vec<BnCache>,
    /// The tanh output `[K, R]`.
    out: Vec<f32>,
}

impl Head {
    /// A gradient holder of the same shape.
    pub fn zeros_like(&self) -> Self {
        Head {
            first: self.first.zeros_like(),
            w1z: vec![0.0; self.w1z.len()],
            latent: self.latent,
            bn1: self.bn1.zeros_like(),
            hidden: self.hidden.iter().map(Layer::zeros_like).collect(),
            out: self.out.zeros_like(),
        }
    }

    fn h1(&self) -> usize {
        self.first.n_out
    }

    /// `tanh` outputs `[K, b * n]` for channel-major points `pts[P, b * n]` (`n` per item) and
    /// latents `z[b, latent]`; updates the running statistics of training-mode batch norms.
    pub fn forward(&mut self, k: &mut Kern, pts: Vec<f32>, z: Vec<f32>, b: usize, n: usize) -> (Vec<f32>, HeadCache) {
        let r = b * n;
        let (p, h1, lat) = (self.first.n_in, self.h1(), self.latent);
        assert_eq!(pts.len(), p * r, "head points");
        assert_eq!(z.len(), b * lat, "head latents");
        // Per-image term lt[b, h1] = z W1z + b1, then per item the per-point GEMM with it as bias.
        let mut lt = vec![0.0f32; b * h1];
        k.mm(b, h1, lat, &z, lat, &self.w1z, h1, &mut lt, h1, None);
        for row in lt.chunks_mut(h1) {
            for (v, &bias) in row.iter_mut().zip(&self.first.b) {
                *v += bias;
            }
        }
        let wt = transpose(&self.first.w, p, h1);
        let mut pre1 = vec![0.0f32; h1 * r];
        for item in 0..b {
            let off = item * n;
            k.mm(h1, n, p, &wt, p, &pts[off..], r, &mut pre1[off..], r, Some(&lt[item * h1..(item + 1) * h1]));
        }
        let (mut a, c) = self.bn1.forward(&pre1, r);
        relu(&mut a);
        let mut pre = vec![pre1];
        let mut bn = vec![c];
        let mut act = vec![a];
        for l in &mut self.hidden {
            let x = act.last().expect("the first layer's output");
            let pl = l.dense.forward(k, x, r);
            let (mut a, c) = l.bn.forward(&pl, r);
            relu(&mut a);
            pre.push(pl);
            bn.push(c);
            act.push(a);
        }
        let mut out = self.out.forward(k, act.last().expect("a hidden output"), r);
        out.par_chunks_mut(4096).for_each(|c| {
            for v in c {
                *v = v.tanh();
            }
        });
        (out.clone(), HeadCache { b, n, pts, z, pre, act, bn, out })
    }

    /// Gradients of every parameter and of the latents (`[b, latent]`) given the gradient of
    /// the tanh outputs `dout[K, R]`.
    pub fn backward(&self, k: &mut Kern, cache: HeadCache, mut dout: Vec<f32>) -> (Head, Vec<f32>) {
        let (b, n) = (cache.b, cache.n);
        let r = b * n;
        let (h1, lat) = (self.h1(), self.latent);
        let mut g = self.zeros_like();
        dout.par_chunks_mut(4096).zip(cache.out.par_chunks(4096)).for_each(|(d, o)| {
            for (d, &o) in d.iter_mut().zip(o) {
                *d *= 1.0 - o * o;
            }
        });
        let top = cache.act.last().expect("a hidden output");
        g.out = self.out.backward_params(k, top, &dout, r);
        let mut d = self.out.backward_input(k, &dout, r);
        for i in (0..self.hidden.len()).rev() {
            let l = &self.hidden[i];
            relu_backward(&cache.act[i + 1], &mut d);
            g.hidden[i].bn = l.bn.backward(&cache.bn[i + 1], &cache.pre[i + 1], &mut d, r);
            g.hidden[i].dense = l.dense.backward_params(k, &cache.act[i], &d, r);
            d = l.dense.backward_input(k, &d, r);
        }
        relu_backward(&cache.act[0], &mut d);
        g.bn1 = self.bn1.backward(&cache.bn[0], &cache.pre[0], &mut d, r);
        // First layer: the per-point part as a dense layer (its bias gradient is db1), the
        // per-image part through each item's column sums.
        g.first = self.first.backward_params(k, &cache.pts, &d, r);
        let mut dlt = vec![0.0f32; b * h1];
        dlt.par_chunks_mut(h1).enumerate().for_each(|(item, row)| {
            for (c, v) in row.iter_mut().enumerate() {
                *v = d[c * r + item * n..c * r + (item + 1) * n].iter().map(|&x| x as f64).sum::<f64>() as f32;
            }
        });
        // dW1z[lat, h1] = z^T dlt; dz[b, lat] = dlt W1z^T.
        let zt = transpose(&cache.z, b, lat);
        k.mm(lat, h1, b, &zt, b, &dlt, h1, &mut g.w1z, h1, None);
        let w1zt = transpose(&self.w1z, lat, h1);
        let mut dz = vec![0.0f32; b * lat];
        k.mm(b, lat, h1, &dlt, h1, &w1zt, lat, &mut dz, lat, None);
        (g, dz)
    }
}
