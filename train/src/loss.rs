//! Losses as in the authors' code (section 5 of the reference): nearest neighbours are found
//! outside the autograd graph (k-d trees on detached positions) and the matched points are
//! gathered inside it, which gives the same value and gradient as the dense Chamfer.

use burn::tensor::{Device, Int, Tensor, TensorData};

use crate::geom::EdgeInfo;

/// `[rows, cols]` float tensor from a flat vector.
pub fn t2(v: Vec<f32>, rows: usize, cols: usize, dev: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v, [rows, cols]), dev)
}

/// `[rows, 3]` float tensor from points.
pub fn t_pts(p: &[[f32; 3]], dev: &Device) -> Tensor<2> {
    t2(p.iter().flatten().copied().collect(), p.len(), 3, dev)
}

/// Index tensor.
pub fn t_idx(v: &[u32], dev: &Device) -> Tensor<1, Int> {
    Tensor::from_data(TensorData::new(v.iter().map(|&x| x as i64).collect::<Vec<i64>>(), [v.len()]), dev)
}

/// Flat f32 contents.
pub fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_into_vec::<f32>().expect("f32 tensor data")
}

/// Rows of `[M, 3]` as points.
pub fn to_pts(t: Tensor<2>) -> Vec<[f32; 3]> {
    to_vec(t).chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

/// Scalar value.
pub fn scalar(t: &Tensor<1>) -> f32 {
    to_vec(t.clone())[0]
}

/// One direction of the Chamfer distance: mean over rows of `|a_i - b[idx_i]|^2`.
/// `idx` indexes rows of `b` (found outside the graph).
pub fn nn_term(a: Tensor<2>, b: Tensor<2>, idx: &[u32], dev: &Device) -> Tensor<1> {
    let g = b.select(0, t_idx(idx, dev));
    (a - g).powi_scalar(2).sum_dim(1).mean()
}

/// Estimator regression: MSE between predictions `[M, 1]` and targets.
pub fn mse(pred: Tensor<2>, target: &[f32], dev: &Device) -> Tensor<1> {
    let t = t2(target.to_vec(), target.len(), 1, dev);
    (pred - t).powi_scalar(2).mean()
}

/// Class-balanced squared error of an error estimate against distances `target`: samples
/// farther than `sqrt(thr)` (those whose face pruning at threshold `thr` on e^2 would remove)
/// weigh `min(balance * n_near / n_far, 50)`, the rest 1; the weighted mean. With `balance` 0 it
/// is [`mse`]. Plain MSE is dominated by the many samples on the surface and pulls estimates of
/// the few far ones (the faces to prune) towards the mean.
pub fn balanced_mse(pred: Tensor<2>, target: &[f32], thr: f32, balance: f32, dev: &Device) -> Tensor<1> {
    let far = target.iter().filter(|&&d| d * d > thr).count();
    let near = target.len() - far;
    if balance <= 0.0 || far == 0 || near == 0 {
        return mse(pred, target, dev);
    }
    let wf = (balance * near as f32 / far as f32).min(50.0);
    let w: Vec<f32> = target.iter().map(|&d| if d * d > thr { wf } else { 1.0 }).collect();
    let total: f32 = w.iter().sum();
    let t = t2(target.to_vec(), target.len(), 1, dev);
    let wt = t2(w.iter().map(|x| x / total).collect(), target.len(), 1, dev);
    ((pred - t).powi_scalar(2) * wt).sum()
}

/// Decision term of an error estimate against distances `target` for the prune threshold `thr`
/// on e^2 (so on e: `t = sqrt(thr)`): a sample whose face pruning should remove (`d > t`) costs
/// `relu(1.1 t - e)^2`, one it should keep costs `relu(e - 0.9 t)^2`; class-balanced like
/// [`balanced_mse`] with balance 1 (each class weighs half). Zero when every estimate lies on
/// its side of the threshold with a 10 % margin, whatever its distance to the target.
pub fn threshold_hinge(pred: Tensor<2>, target: &[f32], thr: f32, dev: &Device) -> Tensor<1> {
    let t = thr.max(0.0).sqrt();
    let far: Vec<bool> = target.iter().map(|&d| d > t).collect();
    let n_far = far.iter().filter(|&&f| f).count();
    let n_near = far.len() - n_far;
    let w = |f: bool| if f { 0.5 / n_far.max(1) as f32 } else { 0.5 / n_near.max(1) as f32 };
    // relu(s * (pred - c))^2 with s = -1, c = 1.1 t for far samples and s = 1, c = 0.9 t for near.
    let sign: Vec<f32> = far.iter().map(|&f| if f { -1.0 } else { 1.0 }).collect();
    let centre: Vec<f32> = far.iter().map(|&f| if f { 1.1 * t } else { 0.9 * t }).collect();
    let weight: Vec<f32> = far.iter().map(|&f| w(f)).collect();
    let n = target.len();
    let v = (pred - t2(centre, n, 1, dev)) * t2(sign, n, 1, dev);
    (burn::tensor::activation::relu(v).powi_scalar(2) * t2(weight, n, 1, dev)).sum()
}

/// Edge vectors `v[a] - v[b]` for edge endpoint index lists (rows of `v`).
pub fn edge_vectors(v: Tensor<2>, ea: &[u32], eb: &[u32], dev: &Device) -> Tensor<2> {
    v.clone().select(0, t_idx(ea, dev)) - v.select(0, t_idx(eb, dev))
}

/// Mean squared edge length.
pub fn edge_loss(e: Tensor<2>) -> Tensor<1> {
    e.powi_scalar(2).sum_dim(1).mean()
}

/// Mean |cos(edge, GT normal)| with the GT normals of both endpoints (`na`, `nb`: `[E, 3]`,
/// constant).
pub fn normal_loss(e: Tensor<2>, na: Tensor<2>, nb: Tensor<2>) -> Tensor<1> {
    let len = e.clone().powi_scalar(2).sum_dim(1).add_scalar(1e-12).sqrt();
    let ca = (e.clone() * na).sum_dim(1).abs() / len.clone();
    let cb = (e * nb).sum_dim(1).abs() / len;
    (ca.mean() + cb.mean()).mul_scalar(0.5)
}

/// Neural-renderer-style smoothness: `sum_edges (cos theta + 1)^2` where theta is the angle
/// between the two incident faces measured with edge-perpendicular components. Rows of `v`;
/// `e` edges with both opposite vertices present.
pub fn smooth_loss(v: Tensor<2>, e0: &[u32], e1: &[u32], o0: &[u32], o1: &[u32], dev: &Device) -> Tensor<1> {
    let eps = 1e-6;
    let p0 = v.clone().select(0, t_idx(e0, dev));
    let p1 = v.clone().select(0, t_idx(e1, dev));
    let p2 = v.clone().select(0, t_idx(o0, dev));
    let p3 = v.select(0, t_idx(o1, dev));
    let a1 = p1 - p0.clone();
    let b1 = p2 - p0.clone();
    let b2 = p3 - p0;
    let a1l2 = a1.clone().powi_scalar(2).sum_dim(1);
    let perp = |b: Tensor<2>| {
        let ab = (a1.clone() * b.clone()).sum_dim(1);
        let c = a1.clone() * (ab / a1l2.clone().add_scalar(eps));
        let cb = b - c;
        let l = cb.clone().powi_scalar(2).sum_dim(1).add_scalar(eps).sqrt();
        (cb, l)
    };
    let (cb1, l1) = perp(b1);
    let (cb2, l2) = perp(b2);
    let cos = (cb1 * cb2).sum_dim(1) / (l1 * l2).add_scalar(eps);
    cos.add_scalar(1.0).powi_scalar(2).sum()
}

/// Batched edge index lists: edges of item `b` offset by `b * n`.
#[derive(Debug, Default, Clone)]
pub struct EdgeBatch {
    /// First endpoints.
    pub a: Vec<u32>,
    /// Second endpoints.
    pub b: Vec<u32>,
    /// Edges with two incident faces (for smoothness).
    pub s0: Vec<u32>,
    /// Second endpoints of those.
    pub s1: Vec<u32>,
    /// First opposite vertices.
    pub o0: Vec<u32>,
    /// Second opposite vertices.
    pub o1: Vec<u32>,
}

impl EdgeBatch {
    /// Append the edges of one item with vertex offset `off`.
    pub fn push(&mut self, e: &EdgeInfo, off: u32) {
        for (ed, op) in e.edges.iter().zip(&e.opposite) {
            self.a.push(ed[0] + off);
            self.b.push(ed[1] + off);
            if op[1] != u32::MAX {
                self.s0.push(ed[0] + off);
                self.s1.push(ed[1] + off);
                self.o0.push(op[0] + off);
                self.o1.push(op[1] + off);
            }
        }
    }
}

/// Unit vector with the authors' epsilon inside the norm: `x / |x + 1e-6|`.
pub fn unit_eps(x: Tensor<2>) -> Tensor<2> {
    let n = x.clone().add_scalar(1e-6).powi_scalar(2).sum_dim(1).sqrt();
    x / n
}

/// `sigmoid` as a method.
pub trait Sigmoid {
    /// Logistic function.
    fn pipe_sigmoid(self) -> Self;
}

impl<const D: usize> Sigmoid for Tensor<D> {
    fn pipe_sigmoid(self) -> Self {
        burn::tensor::activation::sigmoid(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tmnet_lite::geometry::KdTree;

    #[test]
    fn threshold_hinge_counts_only_estimates_on_the_wrong_side() {
        let dev = Device::flex();
        // thr 0.01 on e^2 -> t = 0.1; margins at 0.09 (keep) and 0.11 (prune).
        let target = [0.02, 0.05, 0.3, 0.4];
        let right = t2(vec![0.0, 0.08, 0.2, 0.12], 4, 1, &dev);
        assert!(to_vec(threshold_hinge(right, &target, 0.01, &dev))[0].abs() < 1e-12);
        // Near sample at 0.19 (0.1 over 0.09) and far sample at 0.01 (0.1 under 0.11), one of
        // each class: 0.5 * 0.01 / 2 + 0.5 * 0.01 / 2.
        let wrong = t2(vec![0.19, 0.0, 0.01, 0.3], 4, 1, &dev);
        let v = to_vec(threshold_hinge(wrong, &target, 0.01, &dev))[0];
        assert!((v - 0.005).abs() < 1e-6, "{v}");
    }

    /// The gathered Chamfer (neighbours found outside the graph) has the same value and gradient
    /// as the dense matmul form.
    #[test]
    fn gathered_chamfer_matches_dense_value_and_gradient() {
        let dev = Device::flex().autodiff();
        let a: Vec<[f32; 3]> = (0..37).map(|i| [(i as f32 * 0.37).sin(), (i as f32 * 0.21).cos(), (i as f32 * 0.05) - 0.9]).collect();
        let b: Vec<[f32; 3]> = (0..29).map(|i| [(i as f32 * 0.53).cos(), (i as f32 * 0.17).sin(), 0.8 - (i as f32 * 0.06)]).collect();
        // Gathered.
        let ta = t_pts(&a, &dev).require_grad();
        let tb = t_pts(&b, &dev);
        let (kb, ka) = (KdTree::new(&b), KdTree::new(&a));
        let ab: Vec<u32> = a.iter().map(|&p| kb.nearest(p).unwrap().0).collect();
        let ba: Vec<u32> = b.iter().map(|&p| ka.nearest(p).unwrap().0).collect();
        let g = nn_term(ta.clone(), tb.clone(), &ab, &dev) + nn_term(tb.clone(), ta.clone(), &ba, &dev);
        let gg = ta.grad(&g.backward()).unwrap();
        // Dense: full pairwise squared distances, min over each axis.
        let ta2 = t_pts(&a, &dev).require_grad();
        let d: Tensor<2> = {
            let aa = ta2.clone().powi_scalar(2).sum_dim(1); // [Na,1]
            let bb = tb.clone().powi_scalar(2).sum_dim(1).transpose(); // [1,Nb]
            aa + bb - ta2.clone().matmul(tb.clone().transpose()).mul_scalar(2.0)
        };
        let dense = d.clone().min_dim(1).mean() + d.min_dim(0).mean();
        let gd = ta2.grad(&dense.backward()).unwrap();
        let (vg, vd) = (scalar(&g), scalar(&dense));
        assert!((vg - vd).abs() < 1e-5, "value {vg} vs {vd}");
        let (g1, g2) = (to_vec(gg), to_vec(gd));
        let md = g1.iter().zip(&g2).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max);
        assert!(md < 1e-5, "gradient differs by {md}");
    }
}
