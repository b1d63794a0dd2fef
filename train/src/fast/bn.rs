//! Batch norm over the columns of a channel-major `[C, R]` activation, as burn's `BatchNorm`
//! computes it: in training mode the batch mean and biased variance normalise
//! (`(x - mean) / sqrt(var + eps) * gamma + beta`) and the running statistics move by
//! `running = running * (1 - momentum) + stat * momentum`; in inference mode (a layer whose
//! training flag is off, e.g. `RunConfig::frozen_bn`) the running statistics normalise and stay.
//! ReLU and its backward (a mask on the layer's output) live here too.

use rayon::prelude::*;

/// A batch norm layer's parameters and statistics (in a gradient: `gamma` and `beta` only).
#[derive(Debug, Clone, PartialEq)]
pub struct Bn {
    /// Scale.
    pub gamma: Vec<f32>,
    /// Shift.
    pub beta: Vec<f32>,
    /// Running mean.
    pub running_mean: Vec<f32>,
    /// Running (biased) variance.
    pub running_var: Vec<f32>,
    /// Running-statistic momentum.
    pub momentum: f64,
    /// Added to the variance.
    pub eps: f64,
    /// Training mode (batch statistics) rather than inference mode.
    pub train: bool,
}

/// The statistics a forward pass normalised with (what the backward needs).
#[derive(Debug, Clone)]
pub struct BnCache {
    mean: Vec<f32>,
    inv_std: Vec<f32>,
    train: bool,
}

impl Bn {
    /// A gradient holder: zero `gamma` and `beta`, no statistics.
    pub fn zeros_like(&self) -> Self {
        Bn { gamma: vec![0.0; self.gamma.len()], beta: vec![0.0; self.beta.len()], running_mean: Vec::new(), running_var: Vec::new(), momentum: self.momentum, eps: self.eps, train: self.train }
    }

    /// Channels.
    pub fn channels(&self) -> usize {
        self.gamma.len()
    }

    /// `y = BN(x)` for `x[C, r]`; in training mode also updates the running statistics.
    pub fn forward(&mut self, x: &[f32], r: usize) -> (Vec<f32>, BnCache) {
        let cache = self.forward_stats(x, r);
        let mut y = vec![0.0f32; x.len()];
        y.par_chunks_mut(r).zip(x.par_chunks(r)).enumerate().for_each(|(ch, (yr, xr))| {
            for (o, &v) in yr.iter_mut().zip(xr) {
                *o = self.apply(&cache, ch, v);
            }
        });
        (y, cache)
    }

    /// The statistics [`Bn::forward`] normalises `x[C, r]` with (and, in training mode, the
    /// running-statistic update), without computing the output: for a layer whose output is
    /// only reduced ([`Bn::apply`] per element).
    pub fn forward_stats(&mut self, x: &[f32], r: usize) -> BnCache {
        let c = self.channels();
        assert_eq!(x.len(), c * r, "batch norm input");
        let (mean, var): (Vec<f32>, Vec<f32>) = if self.train {
            x.par_chunks(r)
                .map(|row| {
                    let m = row.iter().map(|&v| v as f64).sum::<f64>() / r as f64;
                    let m32 = m as f32;
                    let v = row.iter().map(|&v| ((v - m32) as f64).powi(2)).sum::<f64>() / r as f64;
                    (m32, v as f32)
                })
                .unzip()
        } else {
            (self.running_mean.clone(), self.running_var.clone())
        };
        let eps = self.eps as f32;
        let inv_std: Vec<f32> = var.iter().map(|&v| 1.0 / (v + eps).sqrt()).collect();
        if self.train {
            let (keep, take) = ((1.0 - self.momentum) as f32, self.momentum as f32);
            for ch in 0..c {
                self.running_mean[ch] = self.running_mean[ch] * keep + mean[ch] * take;
                self.running_var[ch] = self.running_var[ch] * keep + var[ch] * take;
            }
        }
        BnCache { mean, inv_std, train: self.train }
    }

    /// The output value of element `v` of channel `ch` under `cache` (the forward's formula).
    #[inline]
    pub fn apply(&self, cache: &BnCache, ch: usize, v: f32) -> f32 {
        (v - cache.mean[ch]) * cache.inv_std[ch] * self.gamma[ch] + self.beta[ch]
    }

    /// Backward: `g` holds the gradient of the output `[C, r]` and becomes that of the input
    /// `x`; returns the gradient holder with `dgamma`, `dbeta`. Training mode differentiates
    /// through the batch statistics: `dx = gamma inv_std (g - mean(g) - xhat mean(g xhat))`.
    pub fn backward(&self, cache: &BnCache, x: &[f32], g: &mut [f32], r: usize) -> Bn {
        let c = self.channels();
        assert_eq!(x.len(), c * r, "batch norm input");
        assert_eq!(g.len(), c * r, "batch norm output gradient");
        let sums: Vec<(f32, f32)> = g
            .par_chunks_mut(r)
            .zip(x.par_chunks(r))
            .enumerate()
            .map(|(ch, (gr, xr))| {
                let (m, s) = (cache.mean[ch], cache.inv_std[ch]);
                let (mut sg, mut sgx) = (0.0f64, 0.0f64);
                for (&d, &v) in gr.iter().zip(xr) {
                    sg += d as f64;
                    sgx += d as f64 * ((v - m) * s) as f64;
                }
                let scale = self.gamma[ch] * s;
                if cache.train {
                    let (mg, mgx) = ((sg / r as f64) as f32, (sgx / r as f64) as f32);
                    for (d, &v) in gr.iter_mut().zip(xr) {
                        *d = scale * (*d - mg - (v - m) * s * mgx);
                    }
                } else {
                    for d in gr.iter_mut() {
                        *d *= scale;
                    }
                }
                (sgx as f32, sg as f32)
            })
            .collect();
        let mut out = self.zeros_like();
        for (ch, (dg, db)) in sums.into_iter().enumerate() {
            out.gamma[ch] = dg;
            out.beta[ch] = db;
        }
        out
    }
}

/// `max(x, 0)` in place.
pub fn relu(x: &mut [f32]) {
    x.par_chunks_mut(4096).for_each(|c| {
        for v in c {
            *v = v.max(0.0);
        }
    });
}

/// ReLU backward given the ReLU's output `a`: zero the gradient `g` where `a <= 0`.
pub fn relu_backward(a: &[f32], g: &mut [f32]) {
    assert_eq!(a.len(), g.len());
    g.par_chunks_mut(4096).zip(a.par_chunks(4096)).for_each(|(gc, ac)| {
        for (d, &v) in gc.iter_mut().zip(ac) {
            if v <= 0.0 {
                *d = 0.0;
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vals(n: usize, seed: u64) -> Vec<f32> {
        let mut s = seed.wrapping_mul(0x9e3779b97f4a7c15) | 1;
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s % 20000) as f32 / 10000.0 - 1.0
            })
            .collect()
    }

    /// `sum(BN(x) * w)` in f64 (the definition), for finite differences.
    fn loss_ref(x: &[f64], gamma: &[f64], beta: &[f64], w: &[f64], r: usize, eps: f64, stats: Option<(&[f64], &[f64])>) -> f64 {
        let c = gamma.len();
        let mut l = 0.0;
        for ch in 0..c {
            let row = &x[ch * r..(ch + 1) * r];
            let (m, v) = match stats {
                Some((rm, rv)) => (rm[ch], rv[ch]),
                None => {
                    let m = row.iter().sum::<f64>() / r as f64;
                    (m, row.iter().map(|v| (v - m).powi(2)).sum::<f64>() / r as f64)
                }
            };
            for (i, &xv) in row.iter().enumerate() {
                l += ((xv - m) / (v + eps).sqrt() * gamma[ch] + beta[ch]) * w[ch * r + i];
            }
        }
        l
    }

    /// Input, gamma and beta gradients of both modes against central differences of the f64
    /// definition, on odd shapes; running statistics after one training step.
    #[test]
    fn batch_norm_gradients_match_finite_differences() {
        for (c, r) in [(1, 2), (3, 7), (5, 33), (2, 130)] {
            for train in [true, false] {
                let x = vals(c * r, 1 + c as u64);
                let w = vals(c * r, 9 + r as u64);
                let mut bn = Bn {
                    gamma: vals(c, 3).iter().map(|v| v + 1.5).collect(),
                    beta: vals(c, 4),
                    running_mean: vals(c, 5).iter().map(|v| v * 0.3).collect(),
                    running_var: vals(c, 6).iter().map(|v| v * 0.5 + 1.0).collect(),
                    momentum: 0.1,
                    eps: 1e-5,
                    train,
                };
                let before = bn.clone();
                let (y, cache) = bn.forward(&x, r);
                let mut g: Vec<f32> = w.clone();
                let grads = before.backward(&cache, &x, &mut g, r);
                let f = |x: &[f64], gamma: &[f64], beta: &[f64]| {
                    let rm: Vec<f64> = before.running_mean.iter().map(|&v| v as f64).collect();
                    let rv: Vec<f64> = before.running_var.iter().map(|&v| v as f64).collect();
                    let wd: Vec<f64> = w.iter().map(|&v| v as f64).collect();
                    loss_ref(x, gamma, beta, &wd, r, 1e-5, (!train).then_some((&rm[..], &rv[..])))
                };
                let x64: Vec<f64> = x.iter().map(|&v| v as f64).collect();
                let g64: Vec<f64> = before.gamma.iter().map(|&v| v as f64).collect();
                let b64: Vec<f64> = before.beta.iter().map(|&v| v as f64).collect();
                let h = 1e-6;
                let scale = 1.0 + g.iter().fold(0f32, |a, v| a.max(v.abs())) as f64;
                for i in 0..c * r {
                    let (mut xp, mut xm) = (x64.clone(), x64.clone());
                    xp[i] += h;
                    xm[i] -= h;
                    let fd = (f(&xp, &g64, &b64) - f(&xm, &g64, &b64)) / (2.0 * h);
                    assert!((g[i] as f64 - fd).abs() < 1e-3 * scale, "dx[{i}] {} vs {fd} (c {c} r {r} train {train})", g[i]);
                }
                for ch in 0..c {
                    let (mut gp, mut gm) = (g64.clone(), g64.clone());
                    gp[ch] += h;
                    gm[ch] -= h;
                    let fd = (f(&x64, &gp, &b64) - f(&x64, &gm, &b64)) / (2.0 * h);
                    assert!((grads.gamma[ch] as f64 - fd).abs() < 1e-3 * (1.0 + fd.abs()), "dgamma {} vs {fd}", grads.gamma[ch]);
                    let (mut bp, mut bm) = (b64.clone(), b64.clone());
                    bp[ch] += h;
                    bm[ch] -= h;
                    let fd = (f(&x64, &g64, &bp) - f(&x64, &g64, &bm)) / (2.0 * h);
                    assert!((grads.beta[ch] as f64 - fd).abs() < 1e-3 * (1.0 + fd.abs()), "dbeta {} vs {fd}", grads.beta[ch]);
                    // Output values and running statistics.
                    let row = &x64[ch * r..(ch + 1) * r];
                    let m = row.iter().sum::<f64>() / r as f64;
                    let v = row.iter().map(|v| (v - m).powi(2)).sum::<f64>() / r as f64;
                    let (um, uv) = if train { (m, v) } else { (before.running_mean[ch] as f64, before.running_var[ch] as f64) };
                    let want = (x64[ch * r] - um) / (uv + 1e-5).sqrt() * g64[ch] + b64[ch];
                    assert!((y[ch * r] as f64 - want).abs() < 1e-4, "output");
                    let (wm, wv) = if train {
                        (0.9 * before.running_mean[ch] as f64 + 0.1 * m, 0.9 * before.running_var[ch] as f64 + 0.1 * v)
                    } else {
                        (before.running_mean[ch] as f64, before.running_var[ch] as f64)
                    };
                    assert!((bn.running_mean[ch] as f64 - wm).abs() < 1e-5 && (bn.running_var[ch] as f64 - wv).abs() < 1e-5, "running statistics");
                }
            }
        }
    }

    #[test]
    fn relu_backward_masks_where_the_output_is_not_positive() {
        let mut a = vec![-1.0, 0.0, 2.0, 0.5];
        relu(&mut a);
        assert_eq!(a, [0.0, 0.0, 2.0, 0.5]);
        let mut g = vec![1.0, 2.0, 3.0, 4.0];
        relu_backward(&a, &mut g);
        assert_eq!(g, [0.0, 0.0, 3.0, 4.0]);
    }
}
