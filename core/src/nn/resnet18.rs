//! ResNet-18 (the authors' copy of the old torchvision model) with batch norm folded into each conv:
//! conv 7x7/2 + ReLU, max-pool 3/2, four stages of two basic blocks (64, 128, 256, 512 channels),
//! global average pool (= the authors' AvgPool2d(7) at 224x224), fc -> latent.

use alloc::format;
use alloc::vec;
use alloc::vec::Vec;

use super::{Store, Tensor};
use crate::error::{bail, Result};
use crate::format::Weights;
use crate::kernels::{self, ConvShape, Ctx, Scratch};

#[derive(Debug)]
struct Conv {
    w: Tensor,
    b: Tensor,
    c_in: usize,
    c_out: usize,
    k: usize,
    stride: usize,
    pad: usize,
}

impl Conv {
    fn load(w: &Weights<'_>, name: &str, c_in: usize, c_out: usize, k: usize, stride: usize, pad: usize) -> Result<Conv> {
        Ok(Conv {
            w: Tensor::load(w, &format!("{name}.weight"), &[c_out, c_in, k, k])?,
            b: Tensor::load(w, &format!("{name}.bias"), &[c_out])?,
            c_in,
            c_out,
            k,
            stride,
            pad,
        })
    }

    fn shape(&self, h: usize, w: usize) -> ConvShape {
        ConvShape { c_in: self.c_in, h, w, c_out: self.c_out, kh: self.k, kw: self.k, stride: self.stride, pad: self.pad }
    }

    /// Returns (output, out_h, out_w).
    fn run(&self, st: &Store<'_>, ctx: &Ctx, s: &mut Scratch, x: &[f32], h: usize, w: usize, residual: Option<&[f32]>, relu: bool) -> (Vec<f32>, usize, usize) {
        let shape = self.shape(h, w);
        let (oh, ow) = (shape.out_h(), shape.out_w());
        let mut out = vec![0f32; self.c_out * oh * ow];
        kernels::conv2d(ctx, s, x, shape, st.get(&self.w), st.get(&self.b), residual, relu, &mut out);
        (out, oh, ow)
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
    pub fn load(w: &Weights<'_>, input_size: usize, width: usize, latent: usize) -> Result<Self> {
        let conv1 = Conv::load(w, "encoder.conv1", 3, width, 7, 2, 3)?;
        let mut blocks = Vec::new();
        let mut c_in = width;
        for (li, c) in [width, 2 * width, 4 * width, 8 * width].into_iter().enumerate() {
            let layer = li + 1;
            for b in 0..2 {
                let stride = if b == 0 && layer > 1 { 2 } else { 1 };
                let cin = if b == 0 { c_in } else { c };
                let conv1 = Conv::load(w, &format!("encoder.layer{layer}.{b}.conv1"), cin, c, 3, stride, 1)?;
                let conv2 = Conv::load(w, &format!("encoder.layer{layer}.{b}.conv2"), c, c, 3, 1, 1)?;
                let down = if b == 0 && (stride != 1 || cin != c) {
                    Some(Conv::load(w, &format!("encoder.layer{layer}.0.downsample"), cin, c, 1, stride, 0)?)
                } else {
                    None
                };
                blocks.push(Block { conv1, conv2, down });
            }
            c_in = c;
        }
        if input_size < 32 {
            bail!(Config, "ResNet-18 needs an input of at least 32 pixels, got {}", input_size);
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

    /// Side of the square input.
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
        let n = self.input_size;
        if input.len() != 3 * n * n {
            bail!(InvalidImage, "encoder input has {} values, expected 3x{}x{} = {}", input.len(), n, n, 3 * n * n);
        }
        let (x, h, w) = self.conv1.run(st, ctx, s, input, n, n, None, true);
        let (ph, pw) = ((h + 2 - 3) / 2 + 1, (w + 2 - 3) / 2 + 1);
        let c0 = self.width;
        let mut cur = vec![0f32; c0 * ph * pw];
        kernels::max_pool2d(&x, c0, h, w, 3, 2, 1, &mut cur);
        let (mut h, mut w) = (ph, pw);
        for b in &self.blocks {
            let (y, oh, ow) = b.conv1.run(st, ctx, s, &cur, h, w, None, true);
            let identity = match &b.down {
                Some(d) => d.run(st, ctx, s, &cur, h, w, None, false).0,
                None => cur,
            };
            let (z, _, _) = b.conv2.run(st, ctx, s, &y, oh, ow, Some(&identity), true);
            cur = z;
            h = oh;
            w = ow;
        }
        let c4 = 8 * self.width;
        let mut pooled = vec![0f32; c4];
        kernels::global_avg_pool(&cur, c4, h, w, &mut pooled);
        let mut z = st.get(&self.fc_b).to_vec();
        kernels::gemv(ctx, self.latent, c4, st.get(&self.fc_w), c4, &pooled, &mut z, true);
        Ok(z)
    }
}
