//! The autoencoder step (`ae` stage) by hand: PointNet(GT cloud) -> latent -> deform1 on the
//! template points, tanh, Chamfer through the nearest-neighbour indices of
//! [`crate::steps::ae_targets`] (the burn step's own inputs and targets, so the loss is the same
//! function), backward through every layer; and the bridge to the burn module: weights read from
//! it, gradients handed back as burn [`GradientsParams`] (so burn's Adam, its state in the
//! checkpoint and exact resume stay as they are), running statistics written back into its batch
//! norms.

use burn::module::Param;
use burn::nn::BatchNorm;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};

use super::bn::Bn;
use super::dense::Dense;
use super::head::Head;
use super::pointnet::{Layer, PointNet};
use super::{points_cm, transpose, Kern};
use crate::config::RunConfig;
use crate::data::Batch;
use crate::loss::to_vec;
use crate::model::{HeadId, TmNet};
use crate::steps::Metrics;

/// The parameters the `ae` stage trains (PointNet and deform1), or their gradients.
#[derive(Debug, Clone, PartialEq)]
pub struct AeNet {
    /// The point-cloud encoder.
    pub pointnet: PointNet,
    /// deform1.
    pub head: Head,
}

fn v1(p: &Param<Tensor<1>>) -> Vec<f32> {
    to_vec(p.val())
}

fn dense(w: &Param<Tensor<2>>, b: &Param<Tensor<1>>) -> Dense {
    let [n_in, n_out] = w.val().dims();
    Dense { w: to_vec(w.val()), b: v1(b), n_in, n_out }
}

fn bn(b: &BatchNorm) -> Bn {
    Bn {
        gamma: v1(&b.gamma),
        beta: v1(&b.beta),
        running_mean: to_vec(b.running_mean.value_sync()),
        running_var: to_vec(b.running_var.value_sync()),
        momentum: b.momentum,
        eps: b.epsilon,
        train: b.training.is_enabled(),
    }
}

/// A burn parameter of either rank.
enum BurnParam<'a> {
    One(&'a Param<Tensor<1>>),
    Two(&'a Param<Tensor<2>>),
}

/// The trained burn parameters in [`AeNet::params`] order.
fn burn_params(model: &TmNet) -> Vec<BurnParam<'_>> {
    use BurnParam::*;
    let pn = model.pointnet.as_ref().expect("an `ae` run has a PointNet");
    let mut v = Vec::new();
    for l in pn.layers.iter().chain(std::iter::once(&pn.fc)) {
        v.extend([Two(&l.w), One(&l.b), One(&l.bn.gamma), One(&l.bn.beta)]);
    }
    let h = model.head(HeadId::Deform1);
    v.extend([Two(&h.w1x), One(&h.b1), Two(&h.w1z), One(&h.bn1.gamma), One(&h.bn1.beta)]);
    for l in &h.hidden {
        v.extend([Two(&l.w), One(&l.b), One(&l.bn.gamma), One(&l.bn.beta)]);
    }
    v.extend([Two(&h.wo), One(&h.bo)]);
    v
}

/// The burn batch norms in [`AeNet::batch_norms`] order.
fn burn_batch_norms(model: &TmNet) -> Vec<&BatchNorm> {
    let pn = model.pointnet.as_ref().expect("an `ae` run has a PointNet");
    let h = model.head(HeadId::Deform1);
    pn.layers.iter().chain(std::iter::once(&pn.fc)).map(|l| &l.bn).chain(std::iter::once(&h.bn1)).chain(h.hidden.iter().map(|l| &l.bn)).collect()
}

impl AeNet {
    /// The PointNet and deform1 of `model` (weights, statistics, each batch norm's mode).
    pub fn from_model(model: &TmNet) -> Self {
        let pn = model.pointnet.as_ref().expect("an `ae` run has a PointNet");
        let layer = |l: &crate::model::PointLayer| Layer { dense: dense(&l.w, &l.b), bn: bn(&l.bn) };
        let pointnet = PointNet { layers: pn.layers.iter().map(&layer).collect(), fc: layer(&pn.fc) };
        let h = model.head(HeadId::Deform1);
        let [latent, _] = h.w1z.val().dims();
        let head = Head {
            first: dense(&h.w1x, &h.b1),
            w1z: to_vec(h.w1z.val()),
            latent,
            bn1: bn(&h.bn1),
            hidden: h.hidden.iter().map(|l| Layer { dense: dense(&l.w, &l.b), bn: bn(&l.bn) }).collect(),
            out: dense(&h.wo, &h.bo),
        };
        AeNet { pointnet, head }
    }

    /// A gradient holder of the same shape.
    pub fn zeros_like(&self) -> Self {
        AeNet { pointnet: self.pointnet.zeros_like(), head: self.head.zeros_like() }
    }

    /// Every trained tensor (flat, burn's layout): per PointNet layer (the three per-point ones,
    /// then the global one) `w, b, gamma, beta`; deform1's `w1x, b1, w1z, gamma1, beta1`, per
    /// hidden layer `w, b, gamma, beta`, then `wo, bo`.
    pub fn params(&self) -> Vec<&Vec<f32>> {
        let mut v = Vec::new();
        for l in self.pointnet.layers.iter().chain(std::iter::once(&self.pointnet.fc)) {
            v.extend([&l.dense.w, &l.dense.b, &l.bn.gamma, &l.bn.beta]);
        }
        let h = &self.head;
        v.extend([&h.first.w, &h.first.b, &h.w1z, &h.bn1.gamma, &h.bn1.beta]);
        for l in &h.hidden {
            v.extend([&l.dense.w, &l.dense.b, &l.bn.gamma, &l.bn.beta]);
        }
        v.extend([&h.out.w, &h.out.b]);
        v
    }

    /// [`AeNet::params`], mutable.
    pub fn params_mut(&mut self) -> Vec<&mut Vec<f32>> {
        let mut v = Vec::new();
        let (pn, h) = (&mut self.pointnet, &mut self.head);
        for l in pn.layers.iter_mut().chain(std::iter::once(&mut pn.fc)) {
            v.extend([&mut l.dense.w, &mut l.dense.b, &mut l.bn.gamma, &mut l.bn.beta]);
        }
        v.extend([&mut h.first.w, &mut h.first.b, &mut h.w1z, &mut h.bn1.gamma, &mut h.bn1.beta]);
        for l in &mut h.hidden {
            v.extend([&mut l.dense.w, &mut l.dense.b, &mut l.bn.gamma, &mut l.bn.beta]);
        }
        v.extend([&mut h.out.w, &mut h.out.b]);
        v
    }

    /// The gradients burn's autodiff gives `model`'s trained parameters for `loss`, in
    /// [`AeNet`] shape (zero where a parameter got none): the reference of the tests.
    pub fn burn_gradients(model: &TmNet, loss: Tensor<1>) -> AeNet {
        let g = loss.backward();
        let mut out = AeNet::from_model(model).zeros_like();
        for (p, dst) in burn_params(model).into_iter().zip(out.params_mut()) {
            let v = match p {
                BurnParam::One(p) => p.val().grad(&g).map(to_vec),
                BurnParam::Two(p) => p.val().grad(&g).map(to_vec),
            };
            if let Some(v) = v {
                *dst = v;
            }
        }
        out
    }

    /// Names of [`AeNet::params`] (burn's module paths), for messages.
    pub fn param_names(&self) -> Vec<String> {
        let mut v = Vec::new();
        let four = |p: &str, v: &mut Vec<String>| v.extend(["w", "b", "bn.gamma", "bn.beta"].map(|s| format!("{p}.{s}")));
        for i in 0..self.pointnet.layers.len() {
            four(&format!("pointnet.layers.{i}"), &mut v);
        }
        four("pointnet.fc", &mut v);
        v.extend(["w1x", "b1", "w1z", "bn1.gamma", "bn1.beta"].map(|s| format!("heads.0.{s}")));
        for i in 0..self.head.hidden.len() {
            four(&format!("heads.0.hidden.{i}"), &mut v);
        }
        v.extend(["heads.0.wo".into(), "heads.0.bo".into()]);
        v
    }

    /// Every batch norm: the PointNet's four, then deform1's `bn1` and hidden ones.
    pub fn batch_norms(&self) -> Vec<&Bn> {
        let h = &self.head;
        self.pointnet.layers.iter().chain(std::iter::once(&self.pointnet.fc)).map(|l| &l.bn).chain(std::iter::once(&h.bn1)).chain(h.hidden.iter().map(|l| &l.bn)).collect()
    }

    /// The gradients `self` holds as burn gradients of `model`'s parameters (those that require
    /// one), on `model`'s inner (non-autodiff) device as burn's own backward produces them.
    pub fn to_gradients(&self, model: &TmNet) -> GradientsParams {
        let mut out = GradientsParams::new();
        let plain = Device::flex();
        for (p, g) in burn_params(model).into_iter().zip(self.params()) {
            match p {
                BurnParam::One(p) => {
                    if p.val().is_require_grad() {
                        out.register(p.id, Tensor::<1>::from_data(TensorData::new(g.clone(), [g.len()]), &plain));
                    }
                }
                BurnParam::Two(p) => {
                    if p.val().is_require_grad() {
                        out.register(p.id, Tensor::<2>::from_data(TensorData::new(g.clone(), p.val().dims()), &plain));
                    }
                }
            }
        }
        out
    }

    /// Write the running statistics of every batch norm back into `model`.
    pub fn store_statistics(&self, model: &TmNet) {
        for (b, s) in burn_batch_norms(model).into_iter().zip(self.batch_norms()) {
            let dev = b.running_mean.value_sync().device();
            let c = s.running_mean.len();
            b.running_mean.update(Tensor::<1>::from_data(TensorData::new(s.running_mean.clone(), [c]), &dev));
            b.running_var.update(Tensor::<1>::from_data(TensorData::new(s.running_var.clone(), [c]), &dev));
        }
    }
}

/// The Chamfer loss `mean_i |o_i - gt[p2g_i]|^2 + mean_j |gt_j - o[g2p_j]|^2` (as
/// [`crate::loss::nn_term`] twice) and its gradient with respect to the rows `out`.
pub fn chamfer(out: &[[f32; 3]], gt: &[[f32; 3]], p2g: &[u32], g2p: &[u32]) -> (f32, Vec<[f32; 3]>) {
    let (r, rg) = (out.len(), gt.len());
    let mut d = vec![[0.0f32; 3]; r];
    let (mut l1, mut l2) = (0.0f64, 0.0f64);
    for (i, o) in out.iter().enumerate() {
        let q = gt[p2g[i] as usize];
        for c in 0..3 {
            let e = o[c] - q[c];
            l1 += (e * e) as f64;
            d[i][c] += 2.0 * e / r as f32;
        }
    }
    for (j, q) in gt.iter().enumerate() {
        let i = g2p[j] as usize;
        for c in 0..3 {
            let e = q[c] - out[i][c];
            l2 += (e * e) as f64;
            d[i][c] -= 2.0 * e / rg as f32;
        }
    }
    ((l1 / r as f64 + l2 / rg as f64) as f32, d)
}

/// One autoencoder step on `net`: latents of the clouds `inputs`, deform1 on the points
/// `template` (per item), Chamfer against the targets `targets(predicted points)` returns
/// (GT rows, `pred_to_gt`, `gt_to_pred` as [`crate::steps::ae_targets`]). Returns the loss and
/// the gradient of every parameter; training-mode batch norms update `net`'s running statistics.
pub fn step<F>(net: &mut AeNet, k: &mut Kern, inputs: &[Vec<[f32; 3]>], template: &[Vec<[f32; 3]>], targets: F) -> (f32, AeNet)
where
    F: FnOnce(&[[f32; 3]]) -> (Vec<[f32; 3]>, Vec<u32>, Vec<u32>),
{
    let b = inputs.len();
    let n = inputs[0].len();
    let m = template[0].len();
    let r = b * m;
    let (z, pc) = net.pointnet.forward(k, points_cm(inputs), b, n);
    let (out, hc) = net.head.forward(k, points_cm(template), z, b, m);
    let rows = transpose(&out, 3, r);
    let outc: Vec<[f32; 3]> = rows.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let (gt, p2g, g2p) = targets(&outc);
    let (loss, d) = chamfer(&outc, &gt, &p2g, &g2p);
    let dflat: Vec<f32> = d.iter().flatten().copied().collect();
    let dout = transpose(&dflat, r, 3);
    let (hg, dz) = net.head.backward(k, hc, dout);
    let pg = net.pointnet.backward(k, pc, &dz);
    (loss, AeNet { pointnet: pg, head: hg })
}

/// The trainer's `ae` step on the fast path: the same inputs and targets as
/// [`crate::steps::autoencoder`], the gradients as burn gradients of `model` (for the run's
/// optimizer), the running statistics written into `model`.
pub fn trainer_step(model: &TmNet, batch: &Batch, cfg: &RunConfig, k: &mut Kern) -> (Metrics, GradientsParams) {
    let mut net = AeNet::from_model(model);
    let (inputs, template) = crate::steps::ae_inputs(batch, cfg);
    let (loss, grads) = step(&mut net, k, &inputs, &template, |out| crate::steps::ae_targets(out, batch, cfg));
    net.store_statistics(model);
    (vec![("loss", loss), ("cd", loss)], grads.to_gradients(model))
}
