//! The trainer's network: ResNet-18 encoder -> latent, five per-point MLP heads.
//!
//! Same function as the core engine (checked by the equivalence test): the first layer of every
//! head acts on `[xyz; latent]` (xyz first); it is stored split into an xyz part and a latent part
//! so the latent part is computed once per image (`W1 [xyz; z] + b = Wx xyz + (Wz z + b)`).

use burn::module::{Module, Param};
use burn::nn::{BatchNorm, BatchNormConfig};
use burn::tensor::activation::relu;
use burn::tensor::module::{adaptive_avg_pool2d, conv2d, max_pool2d};
use burn::tensor::ops::{ConvOptions, MaxPoolOptions};
use burn::tensor::{Device, Tensor, TensorData};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// Architecture hyper-parameters (stored in the run's config, exported as metadata).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Arch {
    /// Square input side in pixels.
    pub input_size: usize,
    /// Latent size.
    pub latent: usize,
    /// Hidden widths of every head.
    pub head_widths: Vec<usize>,
    /// ResNet stage widths (authors: 64, 128, 256, 512).
    pub enc_widths: [usize; 4],
    /// The error estimators also see the log stretch of each sample's face (`ln(area / template
    /// area)`, [`crate::geom::sample_stretch`]): input `[xyz; stretch; z]` instead of `[xyz; z]`.
    #[serde(default)]
    pub est_stretch: bool,
    /// Octaves of Fourier features of each sample's position the error estimators also see
    /// (`tmnet_lite::topology::features`; 0: none).
    #[serde(default)]
    pub est_fourier: u8,
}

impl Arch {
    /// What the error estimators see per sample (the exported `estimator_input`).
    pub fn estimator_input(&self) -> tmnet_lite::config::EstimatorInput {
        tmnet_lite::config::EstimatorInput { stretch: self.est_stretch, fourier: self.est_fourier }
    }

    /// Per-point input width of head `h` (3; an estimator: `estimator_input().point_dim()`).
    pub fn point_dim(&self, h: HeadId) -> usize {
        if matches!(h, HeadId::Estimate1 | HeadId::Estimate2) {
            self.estimator_input().point_dim()
        } else {
            3
        }
    }
}

impl Default for Arch {
    fn default() -> Self {
        Arch { input_size: 128, latent: 512, head_widths: vec![512, 256, 128], enc_widths: [64, 128, 256, 512], est_stretch: false, est_fourier: 0 }
    }
}

/// The heads, indexed in [`TmNet::heads`] by `h as usize`: the core's own [`tmnet_lite::Head`]
/// (the `names::HEADS` order), so the trainer, the engine and the weights tool name a head one way.
pub use tmnet_lite::Head as HeadId;

/// Output width of each head.
pub use tmnet_lite::config::names::HEAD_OUT;

/// The heads in [`TmNet::heads`] order.
pub const HEAD_IDS: [HeadId; 5] = HeadId::ALL;

/// Deterministic parameter initialisation.
pub(crate) struct Init {
    rng: SmallRng,
}

impl Init {
    pub(crate) fn new(seed: u64) -> Self {
        Init { rng: SmallRng::seed_from_u64(seed) }
    }
    fn uniform<const D: usize>(&mut self, shape: [usize; D], bound: f32, dev: &Device) -> Param<Tensor<D>> {
        let n: usize = shape.iter().product();
        let v: Vec<f32> = (0..n).map(|_| (self.rng.random::<f32>() * 2.0 - 1.0) * bound).collect();
        Param::from_tensor(Tensor::from_data(TensorData::new(v, shape), dev))
    }
}

fn bn(n: usize, dev: &Device) -> BatchNorm {
    BatchNormConfig::new(n).with_epsilon(1e-5).with_momentum(0.1).init(dev)
}

/// A bias-free 2-d convolution (followed by batch norm in every use).
#[derive(Module, Debug)]
pub struct Conv {
    /// `[out, in, k, k]`.
    pub weight: Param<Tensor<4>>,
    /// Stride.
    pub stride: usize,
    /// Padding (both sides).
    pub pad: usize,
}

impl Conv {
    fn new(cin: usize, cout: usize, k: usize, stride: usize, pad: usize, init: &mut Init, dev: &Device) -> Self {
        // Kaiming-uniform (fan_in, gain sqrt 2).
        let bound = (6.0 / (cin * k * k) as f32).sqrt();
        Conv { weight: init.uniform([cout, cin, k, k], bound, dev), stride, pad }
    }
    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let opt = ConvOptions::new([self.stride; 2], [self.pad; 2], [1, 1], 1);
        conv2d(x, self.weight.val(), None, opt)
    }
}

/// ResNet basic block.
#[derive(Module, Debug)]
pub struct Block {
    /// 3x3 (stride s).
    pub conv1: Conv,
    /// BN after conv1.
    pub bn1: BatchNorm,
    /// 3x3.
    pub conv2: Conv,
    /// BN after conv2.
    pub bn2: BatchNorm,
    /// 1x1 stride-s projection (first block of layers 2-4).
    pub down: Option<Conv>,
    /// BN of the projection.
    pub down_bn: Option<BatchNorm>,
}

impl Block {
    fn new(cin: usize, cout: usize, stride: usize, init: &mut Init, dev: &Device) -> Self {
        let proj = stride != 1 || cin != cout;
        Block {
            conv1: Conv::new(cin, cout, 3, stride, 1, init, dev),
            bn1: bn(cout, dev),
            conv2: Conv::new(cout, cout, 3, 1, 1, init, dev),
            bn2: bn(cout, dev),
            down: proj.then(|| Conv::new(cin, cout, 1, stride, 0, init, dev)),
            down_bn: proj.then(|| bn(cout, dev)),
        }
    }
    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let y = relu(self.bn1.forward(self.conv1.forward(x.clone())));
        let y = self.bn2.forward(self.conv2.forward(y));
        let id = match (&self.down, &self.down_bn) {
            (Some(c), Some(b)) => b.forward(c.forward(x)),
            _ => x,
        };
        relu(y + id)
    }
}

/// ResNet-18 (global average pool, so any input size works) -> fc -> latent.
#[derive(Module, Debug)]
pub struct Encoder {
    /// 7x7/2 stem.
    pub conv1: Conv,
    /// Stem BN.
    pub bn1: BatchNorm,
    /// layer1..layer4, two blocks each.
    pub layers: Vec<Vec<Block>>,
    /// fc weight `[in, latent]`.
    pub fc_w: Param<Tensor<2>>,
    /// fc bias `[latent]`.
    pub fc_b: Param<Tensor<1>>,
}

impl Encoder {
    fn new(arch: &Arch, init: &mut Init, dev: &Device) -> Self {
        let w = arch.enc_widths;
        let mut layers = Vec::new();
        let mut cin = w[0];
        for (l, &c) in w.iter().enumerate() {
            let s = if l == 0 { 1 } else { 2 };
            layers.push(vec![Block::new(cin, c, s, init, dev), Block::new(c, c, 1, init, dev)]);
            cin = c;
        }
        let fb = 1.0 / (w[3] as f32).sqrt();
        Encoder {
            conv1: Conv::new(3, w[0], 7, 2, 3, init, dev),
            bn1: bn(w[0], dev),
            layers,
            fc_w: init.uniform([w[3], arch.latent], fb, dev),
            fc_b: init.uniform([arch.latent], fb, dev),
        }
    }

    /// `[B, 3, S, S]` -> `[B, latent]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<2> {
        let x = relu(self.bn1.forward(self.conv1.forward(x)));
        let mut x = max_pool2d(
            x,
            MaxPoolOptions { kernel_size: [3, 3], stride: [2, 2], padding: [(1, 1), (1, 1)], dilation: [1, 1], ceil_mode: false },
        );
        for layer in &self.layers {
            for b in layer {
                x = b.forward(x);
            }
        }
        let [bsz, c, _, _] = x.dims();
        let x: Tensor<2> = adaptive_avg_pool2d(x, [1, 1]).reshape([bsz, c]);
        x.matmul(self.fc_w.val()) + self.fc_b.val().unsqueeze::<2>()
    }
}

/// A hidden head layer: dense + BN + ReLU.
#[derive(Module, Debug)]
pub struct Hidden {
    /// `[in, out]`.
    pub w: Param<Tensor<2>>,
    /// `[out]`.
    pub b: Param<Tensor<1>>,
    /// BN over points.
    pub bn: BatchNorm,
}

/// A fresh error estimator's initial output (its sigmoid's bias): about the mean distance of the
/// stage-1 surface samples to the ground truth on the training data (0.050 for the shipped model).
pub const EST_INIT_MEAN: f32 = 0.05;

/// A per-point MLP head: `[xyz; z] -> widths... -> K` (estimators with `est_stretch`:
/// `[xyz; stretch; z]`).
#[derive(Module, Debug)]
pub struct Head {
    /// First layer, per-point part `[P, h1]` (P = 3: xyz; 4: xyz and stretch).
    pub w1x: Param<Tensor<2>>,
    /// First layer, latent part `[latent, h1]`.
    pub w1z: Param<Tensor<2>>,
    /// First layer bias.
    pub b1: Param<Tensor<1>>,
    /// BN after the first layer.
    pub bn1: BatchNorm,
    /// Further hidden layers.
    pub hidden: Vec<Hidden>,
    /// Output layer `[h_last, K]`.
    pub wo: Param<Tensor<2>>,
    /// Output bias.
    pub bo: Param<Tensor<1>>,
}

impl Head {
    fn new(latent: usize, pdim: usize, widths: &[usize], k: usize, init: &mut Init, dev: &Device) -> Self {
        let h1 = widths[0];
        let b0 = (6.0 / (pdim + latent) as f32).sqrt();
        let mut hidden = Vec::new();
        for i in 1..widths.len() {
            let b = (6.0 / widths[i - 1] as f32).sqrt();
            hidden.push(Hidden {
                w: init.uniform([widths[i - 1], widths[i]], b, dev),
                b: init.uniform([widths[i]], 1.0 / (widths[i - 1] as f32).sqrt(), dev),
                bn: bn(widths[i], dev),
            });
        }
        let last = *widths.last().unwrap_or(&h1);
        let bo = 1.0 / (last as f32).sqrt();
        Head {
            w1x: init.uniform([pdim, h1], b0, dev),
            w1z: init.uniform([latent, h1], b0, dev),
            b1: init.uniform([h1], 1.0 / ((pdim + latent) as f32).sqrt(), dev),
            bn1: bn(h1, dev),
            hidden,
            wo: init.uniform([last, k], bo, dev),
            bo: init.uniform([k], bo, dev),
        }
    }

    /// Per-image part of the first layer: `[B, latent] -> [B, h1]`.
    pub fn latent_term(&self, z: Tensor<2>) -> Tensor<2> {
        z.matmul(self.w1z.val()) + self.b1.val().unsqueeze::<2>()
    }

    /// Per-point input width (3, or 4 for an estimator that also sees the stretch).
    pub fn point_dim(&self) -> usize {
        self.w1x.val().dims()[0]
    }

    /// Pre-activation outputs for points `[B, N, P]` given `latent_term` `[B, h1]`:
    /// `[B * N, K]` (row `b * N + i`).
    pub fn forward(&self, pts: Tensor<3>, lt: Tensor<2>) -> Tensor<2> {
        let [b, n, p] = pts.dims();
        let h1 = lt.dims()[1];
        let x: Tensor<3> = pts.reshape([b * n, p]).matmul(self.w1x.val()).reshape([b, n, h1]);
        let x: Tensor<2> = (x + lt.unsqueeze_dim::<3>(1)).reshape([b * n, h1]);
        let mut x = relu(self.bn1.forward(x));
        for h in &self.hidden {
            x = relu(h.bn.forward(x.matmul(h.w.val()) + h.b.val().unsqueeze::<2>()));
        }
        x.matmul(self.wo.val()) + self.bo.val().unsqueeze::<2>()
    }

    /// Pre-activation outputs for variable point counts: `pts [M, P]`, `lt_rows [M, h1]` (the
    /// latent term already expanded per point).
    pub fn forward_rows(&self, pts: Tensor<2>, lt_rows: Tensor<2>) -> Tensor<2> {
        let mut x = relu(self.bn1.forward(pts.matmul(self.w1x.val()) + lt_rows));
        for h in &self.hidden {
            x = relu(h.bn.forward(x.matmul(h.w.val()) + h.b.val().unsqueeze::<2>()));
        }
        x.matmul(self.wo.val()) + self.bo.val().unsqueeze::<2>()
    }
}

/// A per-point dense layer (1x1 conv) with batch norm.
#[derive(Module, Debug)]
pub struct PointLayer {
    /// `[in, out]`.
    pub w: Param<Tensor<2>>,
    /// `[out]`.
    pub b: Param<Tensor<1>>,
    /// BN over points.
    pub bn: BatchNorm,
}

impl PointLayer {
    fn new(i: usize, o: usize, init: &mut Init, dev: &Device) -> Self {
        PointLayer { w: init.uniform([i, o], (6.0 / i as f32).sqrt(), dev), b: init.uniform([o], 1.0 / (i as f32).sqrt(), dev), bn: bn(o, dev) }
    }
    fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        self.bn.forward(x.matmul(self.w.val()) + self.b.val().unsqueeze::<2>())
    }
}

/// PointNet encoder of the authors' autoencoder pretraining (`model.py:41-74,180-206`):
/// 3 -> 64 -> 128 -> 1024 per point (BN; ReLU after the first two), max over points, then
/// dense 1024 -> latent + BN + ReLU.
#[derive(Module, Debug)]
pub struct PointNet {
    /// Per-point layers.
    pub layers: Vec<PointLayer>,
    /// Global layer.
    pub fc: PointLayer,
}

impl PointNet {
    fn new(latent: usize, init: &mut Init, dev: &Device) -> Self {
        PointNet {
            layers: vec![PointLayer::new(3, 64, init, dev), PointLayer::new(64, 128, init, dev), PointLayer::new(128, 1024, init, dev)],
            fc: PointLayer::new(1024, latent, init, dev),
        }
    }

    /// `[B, N, 3]` -> `[B, latent]`.
    pub fn forward(&self, pts: Tensor<3>) -> Tensor<2> {
        let [b, n, _] = pts.dims();
        let mut x: Tensor<2> = pts.reshape([b * n, 3]);
        for (i, l) in self.layers.iter().enumerate() {
            x = l.forward(x);
            if i < 2 {
                x = relu(x);
            }
        }
        let c = x.dims()[1];
        let g: Tensor<2> = x.reshape([b, n, c]).max_dim(1).reshape([b, c]);
        relu(self.fc.forward(g))
    }
}

/// The whole network.
#[derive(Module, Debug)]
pub struct TmNet {
    /// Image encoder.
    pub encoder: Encoder,
    /// deform1, estimate1, deform2, estimate2, refine.
    pub heads: Vec<Head>,
    /// Point-cloud encoder (only in runs with an autoencoder pretraining stage; not exported).
    pub pointnet: Option<PointNet>,
}

impl TmNet {
    /// Fresh network with deterministic initialisation from `seed`.
    pub fn new(arch: &Arch, seed: u64, dev: &Device) -> Self {
        Self::with_pointnet(arch, seed, false, dev)
    }

    /// As [`TmNet::new`], optionally with the autoencoder's PointNet (initialised last, so the
    /// other parameters are the same either way).
    pub fn with_pointnet(arch: &Arch, seed: u64, pointnet: bool, dev: &Device) -> Self {
        let mut init = Init::new(seed);
        let encoder = Encoder::new(arch, &mut init, dev);
        let heads = HEAD_IDS
            .iter()
            .zip(HEAD_OUT)
            .map(|(&h, k)| {
                let mut head = Head::new(arch.latent, arch.point_dim(h), &arch.head_widths, k, &mut init, dev);
                if matches!(h, HeadId::Estimate1 | HeadId::Estimate2) {
                    // Start the sigmoid at a typical distance: from 0.5, the first Adam steps drive
                    // the estimates of every sample towards the (small) targets together and can
                    // saturate the sigmoid at 0, where no gradient comes back (measured: a fresh
                    // estimator at lr 1e-3 stuck at 1e-7 within 100 steps).
                    let logit = (EST_INIT_MEAN / (1.0 - EST_INIT_MEAN)).ln();
                    head.bo = Param::from_tensor(Tensor::from_data(TensorData::new(vec![logit; k], [k]), dev));
                }
                head
            })
            .collect();
        let pointnet = pointnet.then(|| PointNet::new(arch.latent, &mut init, dev));
        TmNet { encoder, heads, pointnet }
    }

    /// A head.
    pub fn head(&self, h: HeadId) -> &Head {
        &self.heads[h as usize]
    }
}
