//! A dense layer on channel-major activations: `pre[out, R] = W^T X[in, R] + b`, with `W` in
//! burn's `[in, out]` layout, and its gradients.

use super::{row_sums, transpose, Kern};

/// Weights and bias of a dense layer (or their gradients).
#[derive(Debug, Clone, PartialEq)]
pub struct Dense {
    /// `[n_in, n_out]` row-major.
    pub w: Vec<f32>,
    /// `[n_out]`.
    pub b: Vec<f32>,
    /// Input width.
    pub n_in: usize,
    /// Output width.
    pub n_out: usize,
}

impl Dense {
    /// Zeros of the same shape.
    pub fn zeros_like(&self) -> Self {
        Dense { w: vec![0.0; self.w.len()], b: vec![0.0; self.b.len()], n_in: self.n_in, n_out: self.n_out }
    }

    /// `pre[n_out, r] = W^T x[n_in, r] + b`.
    pub fn forward(&self, k: &mut Kern, x: &[f32], r: usize) -> Vec<f32> {
        assert_eq!(x.len(), self.n_in * r, "dense input");
        let wt = transpose(&self.w, self.n_in, self.n_out);
        let mut pre = vec![0.0; self.n_out * r];
        k.mm(self.n_out, r, self.n_in, &wt, self.n_in, x, r, &mut pre, r, Some(&self.b));
        pre
    }

    /// Gradient of the input: `dx[n_in, r] = W dpre[n_out, r]`.
    pub fn backward_input(&self, k: &mut Kern, dpre: &[f32], r: usize) -> Vec<f32> {
        assert_eq!(dpre.len(), self.n_out * r, "dense output gradient");
        let mut dx = vec![0.0; self.n_in * r];
        k.mm(self.n_in, r, self.n_out, &self.w, self.n_out, dpre, r, &mut dx, r, None);
        dx
    }

    /// Gradients of the weights and bias given the layer's input `x[n_in, r]` and the gradient
    /// of its output `dpre[n_out, r]`: `dW = x dpre^T` (`[n_in, n_out]`), `db` the row sums of
    /// `dpre`. The narrower of the two operands is transposed explicitly for the GEMM.
    pub fn backward_params(&self, k: &mut Kern, x: &[f32], dpre: &[f32], r: usize) -> Dense {
        let (ni, no) = (self.n_in, self.n_out);
        assert_eq!(x.len(), ni * r, "dense input");
        assert_eq!(dpre.len(), no * r, "dense output gradient");
        let w = if ni <= no {
            // dW^T[no, ni] = dpre[no, r] x^T[r, ni].
            let xt = transpose(x, ni, r);
            let mut dwt = vec![0.0; no * ni];
            k.mm(no, ni, r, dpre, r, &xt, ni, &mut dwt, ni, None);
            transpose(&dwt, no, ni)
        } else {
            // dW[ni, no] = x[ni, r] dpre^T[r, no].
            let dpt = transpose(dpre, no, r);
            let mut dw = vec![0.0; ni * no];
            k.mm(ni, no, r, x, r, &dpt, no, &mut dw, no, None);
            dw
        };
        Dense { w, b: row_sums(dpre, no, r), n_in: ni, n_out: no }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vals(n: usize, seed: u32) -> Vec<f32> {
        (0..n).map(|i| (((i as u32).wrapping_mul(2654435761).wrapping_add(seed) >> 8) % 2000) as f32 / 1000.0 - 1.0).collect()
    }

    /// Loss `sum(pre * g)` for a fixed `g`: its gradients are `dpre = g`; compare the kernels'
    /// input, weight and bias gradients with the scalar definitions (f64), on shapes with tails
    /// and both transposition choices.
    #[test]
    fn dense_gradients_match_the_scalar_definition() {
        let mut k = Kern::new(2);
        for (ni, no, r) in [(3, 64, 37), (64, 3, 41), (17, 17, 5), (130, 70, 129), (5, 1, 3)] {
            let d = Dense { w: vals(ni * no, 1), b: vals(no, 2), n_in: ni, n_out: no };
            let x = vals(ni * r, 3);
            let g = vals(no * r, 4);
            let pre = d.forward(&mut k, &x, r);
            for o in 0..no {
                for c in 0..r {
                    let want: f64 = (0..ni).map(|i| d.w[i * no + o] as f64 * x[i * r + c] as f64).sum::<f64>() + d.b[o] as f64;
                    assert!((pre[o * r + c] as f64 - want).abs() < 1e-4, "forward {ni}x{no}x{r}");
                }
            }
            let dx = d.backward_input(&mut k, &g, r);
            let gp = d.backward_params(&mut k, &x, &g, r);
            for i in 0..ni {
                for c in 0..r {
                    let want: f64 = (0..no).map(|o| d.w[i * no + o] as f64 * g[o * r + c] as f64).sum();
                    assert!((dx[i * r + c] as f64 - want).abs() < 1e-4, "dx {ni}x{no}x{r}");
                }
                for o in 0..no {
                    let want: f64 = (0..r).map(|c| x[i * r + c] as f64 * g[o * r + c] as f64).sum();
                    assert!((gp.w[i * no + o] as f64 - want).abs() < 1e-4, "dw {ni}x{no}x{r}");
                }
            }
            for o in 0..no {
                let want: f64 = (0..r).map(|c| g[o * r + c] as f64).sum();
                assert!((gp.b[o] as f64 - want).abs() < 1e-4, "db {ni}x{no}x{r}");
            }
        }
    }
}
