//! ResNet-18 (the authors' copy of the old torchvision model) with batch norm folded into each conv:
//! conv 7x7/2 + ReLU, max-pool 3/2, four stages of two basic blocks (64, 128, 256, 512 channels),
//! global average pool (= the authors' AvgPool2d(7) at 224x224), fc -> latent.

use alloc::format;
use alloc::vec;
use alloc::vec::Vec;

use super::{NarrowTensor, Packing, Store, Tensor};
use crate::error::{bail, try_to_vec, try_vec, Result};
use crate::format::{DType, Weights};
use crate::kernels::{self, ConvAlgo, ConvShape, ConvWeights, Ctx, Scratch};
use crate::simd::{self, Isa};

/// A convolution's weights: as stored, or prepared once for the engine's ISA.
#[derive(Debug)]
enum ConvParam {
    /// f32 (borrowed from the file; converted only when its bytes cannot be read in place).
    Plain(Tensor),
    /// f16, bf16 or int8 left in the file, widened per call one weight micro-panel at a time.
    Narrow(NarrowTensor),
    Prepared(ConvWeights),
}

/// Step names of [`ResNet18::forward_marked`] per block: conv1, downsample, conv2.
const STEP_NAMES: [[&str; 3]; 8] = [
    ["layer1.0.conv1", "layer1.0.downsample", "layer1.0.conv2"],
    ["layer1.1.conv1", "layer1.1.downsample", "layer1.1.conv2"],
    ["layer2.0.conv1", "layer2.0.downsample", "layer2.0.conv2"],
    ["layer2.1.conv1", "layer2.1.downsample", "layer2.1.conv2"],
    ["layer3.0.conv1", "layer3.0.downsample", "layer3.0.conv2"],
    ["layer3.1.conv1", "layer3.1.downsample", "layer3.1.conv2"],
    ["layer4.0.conv1", "layer4.0.downsample", "layer4.0.conv2"],
    ["layer4.1.conv1", "layer4.1.downsample", "layer4.1.conv2"],
];

/// Convolutions of at most this many parameters are always prepared under [`Packing::Auto`].
const SMALL_CONV: usize = 128 * 1024;

#[derive(Debug)]
struct Conv {
    w: ConvParam,
    b: Tensor,
    c_in: usize,
    c_out: usize,
    k: usize,
    stride: usize,
    pad: usize,
}

impl Conv {
    /// Loads `name` and, per `packing`, prepares it for inputs of `h x h` pixels.
    #[allow(clippy::too_many_arguments)]
    fn load(w: &Weights<'_>, isa: Isa, packing: Packing, h: usize, name: &str, c_in: usize, c_out: usize, k: usize, stride: usize, pad: usize) -> Result<Conv> {
        let wname = format!("{name}.weight");
        let wshape = [c_out, c_in, k, k];
        let shape = ConvShape { c_in, h, w: h, c_out, kh: k, kw: k, stride, pad };
        let numel = c_out * c_in * k * k;
        let narrow = matches!(w.expect(&wname, &wshape)?.info.dtype, DType::F16 | DType::BF16 | DType::I8);
        // A convolution that is not prepared runs on the file's bytes: f32 in place, f16 / bf16
        // / int8 widened per weight panel. Auto makes the same choice for every storage type
        // where the ISA widens with vector instructions; elsewhere the per-call widening would
        // slow the small-output layers, so narrow weights are converted and prepared once.
        let prepare = match packing {
            Packing::None => false,
            Packing::All => true,
            Packing::Auto => numel <= SMALL_CONV || ConvAlgo::auto(&shape) == ConvAlgo::Winograd || (narrow && !simd::widens_in_hardware(isa)),
        };
        let param = if prepare {
            // A narrow tensor is widened only for as long as it is being packed.
            ConvParam::Prepared(ConvWeights::try_new(isa, shape, &w.f32(&wname, &wshape)?).map_err(|e| e.context(name))?)
        } else if let Some(t) = NarrowTensor::load(w, &wname, &wshape)? {
            ConvParam::Narrow(t)
        } else {
            ConvParam::Plain(Tensor::load(w, &wname, &wshape)?)
        };
        Ok(Conv { w: param, b: Tensor::load(w, &format!("{name}.bias"), &[c_out])?, c_in, c_out, k, stride, pad })
    }

    fn shape(&self, h: usize, w: usize) -> ConvShape {
        ConvShape { c_in: self.c_in, h, w, c_out: self.c_out, kh: self.k, kw: self.k, stride: self.stride, pad: self.pad }
    }

    fn out_side(&self, h: usize) -> usize {
        self.shape(h, h).out_h()
    }

    /// Returns (output, out_h, out_w); `step` names the convolution in an out-of-memory error.
    #[allow(clippy::too_many_arguments)]
    fn run(&self, st: &Store<'_>, ctx: &Ctx, s: &mut Scratch, x: &[f32], h: usize, w: usize, residual: Option<&[f32]>, relu: bool, step: &str) -> Result<(Vec<f32>, usize, usize)> {
        let shape = self.shape(h, w);
        let (oh, ow) = (shape.out_h(), shape.out_w());
        let mut out = try_vec(self.c_out * oh * ow, 0f32, format_args!("the encoder's {step} output"))?;
        match &self.w {
            ConvParam::Plain(t) => kernels::try_conv2d(ctx, s, x, shape, st.get(t), st.get(&self.b), residual, relu, &mut out),
            ConvParam::Narrow(t) => kernels::try_conv2d_narrow(ctx, s, x, shape, st.narrow(t), st.get(&self.b), residual, relu, &mut out),
            ConvParam::Prepared(p) => kernels::try_conv2d_prepared(ctx, s, x, shape, p, st.get(&self.b), residual, relu, &mut out),
        }
        .map_err(|e| e.context(format_args!("encoder {step}")))?;
        Ok((out, oh, ow))
    }

    /// Bytes of prepared (packed or transformed) weights held beside the file.
    fn prepared_bytes(&self) -> usize {
        match &self.w {
            ConvParam::Plain(t) => t.owned_bytes(),
            ConvParam::Narrow(t) => t.owned_bytes(),
            ConvParam::Prepared(p) => p.heap_bytes(),
        }
    }
}

#[derive(Debug)]
struct Block {
    conv1: Conv,
    conv2: Conv,
    down: Option<Conv>,
}

/// The image encoder.
#[derive(Debug)]
pub struct ResNet18 {
    conv1: Conv,
    blocks: Vec<Block>,
    fc_w: Tensor,
    fc_b: Tensor,
    latent: usize,
    width: usize,
    input_size: usize,
}

impl ResNet18 {
    /// Load `encoder.*` for an input of `input_size` pixels, base width `width` (64 in the authors'
    /// model) and a `latent`-d output.
    pub fn load(w: &Weights<'_>, isa: Isa, packing: Packing, input_size: usize, width: usize, latent: usize) -> Result<Self> {
        if input_size < 32 {
            bail!(Config, "ResNet-18 needs an input of at least 32 pixels, got {}", input_size);
        }
        let conv1 = Conv::load(w, isa, packing, input_size, "encoder.conv1", 3, width, 7, 2, 3)?;
        // Side after the stem and the 3x3/2 max-pool.
        let s1 = conv1.out_side(input_size);
        let mut h = (s1 + 2 - 3) / 2 + 1;
        let mut blocks = Vec::new();
        let mut c_in = width;
        for (li, c) in [width, 2 * width, 4 * width, 8 * width].into_iter().enumerate() {
            let layer = li + 1;
            for b in 0..2 {
                let stride = if b == 0 && layer > 1 { 2 } else { 1 };
                let cin = if b == 0 { c_in } else { c };
                let conv1 = Conv::load(w, isa, packing, h, &format!("encoder.layer{layer}.{b}.conv1"), cin, c, 3, stride, 1)?;
                let h_out = conv1.out_side(h);
                let conv2 = Conv::load(w, isa, packing, h_out, &format!("encoder.layer{layer}.{b}.conv2"), c, c, 3, 1, 1)?;
                let down = if b == 0 && (stride != 1 || cin != c) {
                    Some(Conv::load(w, isa, packing, h, &format!("encoder.layer{layer}.0.downsample"), cin, c, 1, stride, 0)?)
                } else {
                    None
                };
                blocks.push(Block { conv1, conv2, down });
                h = h_out;
            }
            c_in = c;
        }
        Ok(ResNet18 {
            conv1,
            blocks,
            fc_w: Tensor::load(w, "encoder.fc.weight", &[latent, 8 * width])?,
            fc_b: Tensor::load(w, "encoder.fc.bias", &[latent])?,
            latent,
            width,
            input_size,
        })
    }

    /// Bytes held beside the weights file: prepared convolutions and converted tensors.
    pub fn prepared_bytes(&self) -> usize {
        let convs = core::iter::once(&self.conv1).chain(self.blocks.iter().flat_map(|b| [Some(&b.conv1), Some(&b.conv2), b.down.as_ref()]).flatten());
        convs.map(|c| c.prepared_bytes() + c.b.owned_bytes()).sum::<usize>() + self.fc_w.owned_bytes() + self.fc_b.owned_bytes()
    }

    /// The algorithm of each convolution in forward order (`"plain"` for weights run as stored).
    pub fn conv_algorithms(&self) -> Vec<&'static str> {
        let convs = core::iter::once(&self.conv1).chain(self.blocks.iter().flat_map(|b| [Some(&b.conv1), Some(&b.conv2), b.down.as_ref()]).flatten());
        convs
            .map(|c| match &c.w {
                ConvParam::Plain(_) | ConvParam::Narrow(_) => "plain",
                ConvParam::Prepared(p) => p.algorithm(),
            })
            .collect()
    }

    /// `(step, algorithm)` of each convolution in the order [`ResNet18::forward_marked`] runs
    /// and names them (a block's downsample between its two convolutions).
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn step_algorithms(&self) -> Vec<(&'static str, &'static str)> {
        let algo = |c: &Conv| match &c.w {
            ConvParam::Plain(_) | ConvParam::Narrow(_) => "plain",
            ConvParam::Prepared(p) => p.algorithm(),
        };
        let mut steps = vec![("conv1", algo(&self.conv1))];
        for (bi, b) in self.blocks.iter().enumerate() {
            let names = STEP_NAMES[bi.min(STEP_NAMES.len() - 1)];
            steps.push((names[0], algo(&b.conv1)));
            if let Some(d) = &b.down {
                steps.push((names[1], algo(d)));
            }
            steps.push((names[2], algo(&b.conv2)));
        }
        steps
    }

    /// Side of the square input.
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn input_size(&self) -> usize {
        self.input_size
    }

    /// Multiply-adds of one forward pass (for GFLOP/s reports).
    pub fn macs(&self) -> u64 {
        let mut h = self.input_size;
        let mut total = 0u64;
        let mut conv = |c: &Conv, h: &mut usize| {
            let o = (*h + 2 * c.pad - c.k) / c.stride + 1;
            total += (c.c_out * c.c_in * c.k * c.k * o * o) as u64;
            *h = o;
        };
        conv(&self.conv1, &mut h);
        h = (h + 2 - 3) / 2 + 1;
        for b in &self.blocks {
            let h0 = h;
            conv(&b.conv1, &mut h);
            conv(&b.conv2, &mut h);
            if let Some(d) = &b.down {
                let mut hd = h0;
                conv(d, &mut hd);
            }
        }
        total + (self.latent * 8 * self.width) as u64
    }

    /// Encode a preprocessed CHW input (`3 x input_size x input_size`) to the latent vector.
    pub fn forward(&self, st: &Store<'_>, ctx: &Ctx, s: &mut Scratch, input: &[f32]) -> Result<Vec<f32>> {
        self.forward_marked(st, ctx, s, input, &mut |_| {})
    }

    /// [`ResNet18::forward`] calling `mark(name)` after each step (`"conv1"`, `"maxpool"`,
    /// `"layer{L}.{B}.conv1"`, `"layer{L}.{B}.downsample"`, `"layer{L}.{B}.conv2"`,
    /// `"avgpool+fc"`), for per-layer timings.
    pub fn forward_marked(&self, st: &Store<'_>, ctx: &Ctx, s: &mut Scratch, input: &[f32], mark: &mut dyn FnMut(&'static str)) -> Result<Vec<f32>> {
        let n = self.input_size;
        if input.len() != 3 * n * n {
            bail!(InvalidImage, "encoder input has {} values, expected 3x{}x{} = {}", input.len(), n, n, 3 * n * n);
        }
        let (x, h, w) = self.conv1.run(st, ctx, s, input, n, n, None, true, "conv1")?;
        mark("conv1");
        let (ph, pw) = ((h + 2 - 3) / 2 + 1, (w + 2 - 3) / 2 + 1);
        let c0 = self.width;
        let mut cur = try_vec(c0 * ph * pw, 0f32, "the encoder's max-pool output")?;
        kernels::max_pool2d_ctx(ctx, &x, c0, h, w, 3, 2, 1, &mut cur);
        mark("maxpool");
        let (mut h, mut w) = (ph, pw);
        for (bi, b) in self.blocks.iter().enumerate() {
            let names = STEP_NAMES[bi.min(STEP_NAMES.len() - 1)];
            let (y, oh, ow) = b.conv1.run(st, ctx, s, &cur, h, w, None, true, names[0])?;
            mark(names[0]);
            let identity = match &b.down {
                Some(d) => {
                    let r = d.run(st, ctx, s, &cur, h, w, None, false, names[1])?.0;
                    mark(names[1]);
                    r
                }
                None => cur,
            };
            let (z, _, _) = b.conv2.run(st, ctx, s, &y, oh, ow, Some(&identity), true, names[2])?;
            mark(names[2]);
            cur = z;
            h = oh;
            w = ow;
        }
        let c4 = 8 * self.width;
        let mut pooled = try_vec(c4, 0f32, "the encoder's pooled features")?;
        kernels::global_avg_pool(&cur, c4, h, w, &mut pooled);
        let mut z = try_to_vec(st.get(&self.fc_b), "the latent vector")?;
        kernels::gemv(ctx, self.latent, c4, st.get(&self.fc_w), c4, &pooled, &mut z, true);
        mark("avgpool+fc");
        Ok(z)
    }
}
