//! Plain scalar twins of the kernels, for tests (here and in the layers above).
//!
//! Dot products accumulate in `f64` and are rounded once, so these are a better ground truth
//! than a naive `f32` loop; the epilogue is then applied in `f32` in the same order as the
//! kernels: `act((acc + bias) + residual)`.
//!
//! Only [`act`] serves the library itself; the rest is for the tests and, through the `internals`
//! feature, the workspace's tests and benches.
#![cfg_attr(not(feature = "internals"), allow(dead_code))]

use super::{Act, ConvShape, Epilogue};

/// Scalar activation (`tanh` from `libm`, `sigmoid` as `1 / (1 + e^{-x})` in `f64`).
pub fn act(x: f32, act: Act) -> f32 {
    match act {
        Act::None => x,
        Act::Relu => {
            if x > 0.0 {
                x
            } else {
                0.0
            }
        }
        Act::Tanh => libm::tanhf(x),
        Act::Sigmoid => (1.0 / (1.0 + libm::exp(-(x as f64)))) as f32,
    }
}

/// Scalar [`super::gemm`].
#[allow(clippy::too_many_arguments)]
pub fn gemm(
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    lda: usize,
    b: &[f32],
    ldb: usize,
    c: &mut [f32],
    ldc: usize,
    epi: Epilogue,
) {
    for i in 0..m {
        for j in 0..n {
            let mut s = 0.0f64;
            for p in 0..k {
                s += a[i * lda + p] as f64 * b[p * ldb + j] as f64;
            }
            let mut v = s as f32;
            if let Some(bias) = epi.bias {
                v += bias[i];
            }
            if let Some(r) = epi.residual {
                v += r[i * ldc + j];
            }
            c[i * ldc + j] = act(v, epi.act);
        }
    }
}

/// Scalar [`super::gemv`].
pub fn gemv(m: usize, k: usize, a: &[f32], lda: usize, x: &[f32], y: &mut [f32], accumulate: bool) {
    for i in 0..m {
        let mut s = 0.0f64;
        for p in 0..k {
            s += a[i * lda + p] as f64 * x[p] as f64;
        }
        y[i] = if accumulate { y[i] + s as f32 } else { s as f32 };
    }
}

/// Scalar [`super::conv2d`] (direct seven-loop convolution; empty `bias` = none).
#[allow(clippy::too_many_arguments)]
pub fn conv2d(
    input: &[f32],
    shape: ConvShape,
    weight: &[f32],
    bias: &[f32],
    residual: Option<&[f32]>,
    relu: bool,
    out: &mut [f32],
) {
    let ConvShape { c_in, h, w, c_out, kh, kw, stride, pad } = shape;
    let (oh, ow) = (shape.out_h(), shape.out_w());
    for co in 0..c_out {
        for oy in 0..oh {
            for ox in 0..ow {
                let mut s = 0.0f64;
                for ci in 0..c_in {
                    for ky in 0..kh {
                        let iy = (oy * stride + ky) as isize - pad as isize;
                        if iy < 0 || iy >= h as isize {
                            continue;
                        }
                        for kx in 0..kw {
                            let ix = (ox * stride + kx) as isize - pad as isize;
                            if ix < 0 || ix >= w as isize {
                                continue;
                            }
                            let wv = weight[((co * c_in + ci) * kh + ky) * kw + kx];
                            let xv = input[(ci * h + iy as usize) * w + ix as usize];
                            s += wv as f64 * xv as f64;
                        }
                    }
                }
                let o = (co * oh + oy) * ow + ox;
                let mut v = s as f32;
                if !bias.is_empty() {
                    v += bias[co];
                }
                if let Some(r) = residual {
                    v += r[o];
                }
                out[o] = if relu { act(v, Act::Relu) } else { v };
            }
        }
    }
}

/// Scalar [`super::max_pool2d`].
#[allow(clippy::too_many_arguments)]
pub fn max_pool2d(input: &[f32], c: usize, h: usize, w: usize, k: usize, stride: usize, pad: usize, out: &mut [f32]) {
    let oh = (h + 2 * pad - k) / stride + 1;
    let ow = (w + 2 * pad - k) / stride + 1;
    for ch in 0..c {
        for oy in 0..oh {
            for ox in 0..ow {
                let mut m = f32::NEG_INFINITY;
                for ky in 0..k {
                    for kx in 0..k {
                        let iy = (oy * stride + ky) as isize - pad as isize;
                        let ix = (ox * stride + kx) as isize - pad as isize;
                        if iy >= 0 && iy < h as isize && ix >= 0 && ix < w as isize {
                            let v = input[(ch * h + iy as usize) * w + ix as usize];
                            if v > m {
                                m = v;
                            }
                        }
                    }
                }
                out[(ch * oh + oy) * ow + ox] = m;
            }
        }
    }
}

/// Scalar [`super::global_avg_pool`] (sums in `f64`).
pub fn global_avg_pool(input: &[f32], c: usize, h: usize, w: usize, out: &mut [f32]) {
    let hw = h * w;
    for ch in 0..c {
        let s: f64 = input[ch * hw..(ch + 1) * hw].iter().map(|&v| v as f64).sum();
        out[ch] = if hw == 0 { 0.0 } else { (s / hw as f64) as f32 };
    }
}

/// Scalar [`super::act_inplace`].
pub fn act_inplace(x: &mut [f32], a: Act) {
    for v in x {
        *v = act(*v, a);
    }
}
