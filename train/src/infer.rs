//! The full pipeline with the trainer's network in eval mode (validation and evaluation), and
//! the Chamfer metric.

use burn::tensor::{Device, Tensor};
use rand::rngs::SmallRng;
use rand::SeedableRng;

use crate::data::{mix, ShapeData};
use crate::geom;
use crate::loss::*;
use crate::model::{HeadId, TmNet};
use crate::steps::Geo;

/// Meshes of every stage for one image.
#[derive(Debug, Clone)]
pub struct Recon {
    /// Latent.
    pub z: Vec<f32>,
    /// Stage-1 vertices (faces: template).
    pub v1: Vec<[f32; 3]>,
    /// Stage-1 pruned faces.
    pub f1: Vec<[u32; 3]>,
    /// Stage-2 vertices.
    pub v2: Vec<[f32; 3]>,
    /// Stage-2 pruned faces.
    pub f2: Vec<[u32; 3]>,
    /// Refined vertices.
    pub v3: Vec<[f32; 3]>,
}

/// What a batch of reconstructions reads.
#[derive(Debug, Clone)]
pub enum Input {
    /// Preprocessed images `[B, 3, S, S]` (flat) and their side `S`.
    Images(Vec<f32>, usize),
    /// Point clouds of equal size (TMNet-AE, through the PointNet).
    Clouds(Vec<Vec<[f32; 3]>>),
}

impl Input {
    /// What the run's network reads for shapes `ids` of `shapes`: view 0 of each (image runs) or
    /// each shape's fixed input cloud (points runs, [`crate::steps::fixed_cloud`]).
    pub fn for_shapes(shapes: &crate::data::Shapes, ids: &[usize], cfg: &crate::config::RunConfig) -> anyhow::Result<Self> {
        Ok(match cfg.input {
            crate::config::InputKind::Image => {
                let s = cfg.arch.input_size;
                let mut imgs = Vec::new();
                for &i in ids {
                    imgs.extend(shapes.image(i, 0, s)?);
                }
                Input::Images(imgs, s)
            }
            crate::config::InputKind::Points => {
                let mut clouds = Vec::with_capacity(ids.len());
                for &i in ids {
                    let gt = shapes.get(i)?;
                    clouds.push(crate::steps::fixed_cloud(&gt, cfg.input_points, cfg.seed, i));
                }
                Input::Clouds(clouds)
            }
        })
    }
}

/// Run the pipeline up to `stages` (1..=3) on a batch of inputs.
///
/// With `oracle` (the batch's ground truths, in order) both prunes use each sample's true
/// distance to the GT points instead of the error estimators: the upper bound of what topology
/// modification can gain on the same deformations (`train eval --oracle`).
#[allow(clippy::too_many_arguments)]
pub fn reconstruct(model: &TmNet, input: &Input, geo: &Geo, stages: usize, tau: [f32; 2], samples: usize, seed: u64, dev: &Device, oracle: Option<&[std::sync::Arc<ShapeData>]>) -> Vec<Recon> {
    let n = geo.n();
    let (b, z) = match input {
        Input::Images(images, size) => {
            let plane = 3 * size * size;
            let b = images.len() / plane;
            let x: Tensor<4> = t2(images.to_vec(), b, plane, dev).reshape([b, 3, *size, *size]);
            (b, model.encoder.forward(x))
        }
        Input::Clouds(clouds) => {
            let pn = model.pointnet.as_ref().expect("point-cloud input needs a model with a PointNet");
            let m = clouds[0].len();
            let flat: Vec<f32> = clouds.iter().flat_map(|c| c.iter().flatten().copied()).collect();
            let x: Tensor<3> = t2(flat, clouds.len() * m, 3, dev).reshape([clouds.len(), m, 3]);
            (clouds.len(), pn.forward(x))
        }
    };
    let d1 = model.head(HeadId::Deform1);
    let mut rep = Vec::with_capacity(b * n * 3);
    for _ in 0..b {
        rep.extend(geo.v.iter().flatten());
    }
    let v0: Tensor<3> = t2(rep, b * n, 3, dev).reshape([b, n, 3]);
    let v1t = d1.forward(v0, d1.latent_term(z.clone())).tanh();
    let v1 = to_pts(v1t.clone());
    let zc = to_vec(z.clone());
    let l = zc.len() / b;
    let mut out: Vec<Recon> = (0..b)
        .map(|i| Recon {
            z: zc[i * l..(i + 1) * l].to_vec(),
            v1: v1[i * n..(i + 1) * n].to_vec(),
            f1: geo.f.clone(),
            v2: v1[i * n..(i + 1) * n].to_vec(),
            f2: geo.f.clone(),
            v3: v1[i * n..(i + 1) * n].to_vec(),
        })
        .collect();
    if stages < 2 {
        return out;
    }
    let est = |head: HeadId, vs: &[&[[f32; 3]]], smp: &[geom::Samples]| -> Vec<Vec<f32>> {
        let pts: Vec<Vec<[f32; 3]>> = smp.iter().map(|s| s.points.clone()).collect();
        match oracle {
            Some(gts) => oracle_estimates(&pts, gts),
            None => {
                let stretch: Vec<Vec<f32>> = if model.head(head).point_dim() == 4 {
                    smp.iter().enumerate().map(|(i, s)| geom::sample_stretch(vs[i], &geo.v, &s.corners)).collect()
                } else {
                    Vec::new()
                };
                crate::steps::estimate(model, head, z.clone(), &pts, &stretch, dev)
            }
        }
    };
    let mut rngs: Vec<SmallRng> = (0..b).map(|i| SmallRng::seed_from_u64(mix(seed ^ (i as u64) << 20))).collect();
    let smp: Vec<geom::Samples> = (0..b).map(|i| geom::sample_surface(&out[i].v1, &geo.f, samples, &mut rngs[i])).collect();
    let e1 = est(HeadId::Estimate1, &out.iter().map(|o| &o.v1[..]).collect::<Vec<_>>(), &smp);
    for i in 0..b {
        out[i].f1 = crate::steps::prune_with(&out[i].v1, &geo.f, &geo.f, &smp[i], &e1[i], tau[0]);
    }
    let d2 = model.head(HeadId::Deform2);
    let v1_3: Tensor<3> = v1t.clone().reshape([b, n, 3]);
    let v2 = to_pts(v1t + d2.forward(v1_3, d2.latent_term(z.clone())).tanh());
    for i in 0..b {
        out[i].v2 = v2[i * n..(i + 1) * n].to_vec();
        out[i].v3 = out[i].v2.clone();
        out[i].f2 = out[i].f1.clone();
    }
    let smp: Vec<geom::Samples> = (0..b).map(|i| geom::sample_surface(&out[i].v2, &out[i].f1, samples, &mut rngs[i])).collect();
    if smp.iter().any(|s| s.points.is_empty()) {
        return out;
    }
    let e2 = est(HeadId::Estimate2, &out.iter().map(|o| &o.v2[..]).collect::<Vec<_>>(), &smp);
    for i in 0..b {
        out[i].f2 = crate::steps::prune_with(&out[i].v2, &geo.f, &out[i].f1, &smp[i], &e2[i], tau[1]);
    }
    if stages < 3 {
        return out;
    }
    let r = model.head(HeadId::Refine);
    let lt = r.latent_term(z);
    for (i, item) in out.iter_mut().enumerate().take(b) {
        let pairs = geom::boundary_pairs(&item.f2);
        if pairs.is_empty() {
            continue;
        }
        let v = &item.v2;
        let k = pairs.len();
        let pv: Vec<[f32; 3]> = pairs.iter().map(|p| v[p[0] as usize]).collect();
        let rows = lt.clone().slice([i..i + 1, 0..lt.dims()[1]]).repeat_dim(0, k);
        let ab = to_vec(r.forward_rows(t_pts(&pv, dev), rows).tanh());
        let mut v3 = v.clone();
        for (j, p) in pairs.iter().enumerate() {
            let unit = |to: [f32; 3], from: [f32; 3]| {
                let d = [to[0] - from[0], to[1] - from[1], to[2] - from[2]];
                let l = ((d[0] + 1e-6).powi(2) + (d[1] + 1e-6).powi(2) + (d[2] + 1e-6).powi(2)).sqrt();
                [d[0] / l, d[1] / l, d[2] / l]
            };
            let pvv = v[p[0] as usize];
            let u1 = unit(v[p[1] as usize], pvv);
            let u2 = unit(v[p[2] as usize], pvv);
            let (a, bb) = (ab[2 * j], ab[2 * j + 1]);
            v3[p[0] as usize] = [pvv[0] + a * u1[0] + bb * u2[0], pvv[1] + a * u1[1] + bb * u2[1], pvv[2] + a * u1[2] + bb * u2[2]];
        }
        item.v3 = v3;
    }
    out
}

/// What a perfect error estimator would say: each sample's (unsquared) distance to the nearest
/// point of its item's ground truth, the quantity the estimators are trained to regress.
pub fn oracle_estimates(pts: &[Vec<[f32; 3]>], gts: &[std::sync::Arc<ShapeData>]) -> Vec<Vec<f32>> {
    pts.iter().zip(gts).map(|(p, gt)| p.iter().map(|&q| gt.tree.nearest(q).map_or(f32::INFINITY, |(_, d)| d.sqrt())).collect()).collect()
}

/// Chamfer (squared, mean + mean; the core's `tmnet_lite::geometry::chamfer`, the evaluation's CD)
/// between `n` area-uniform samples of (`v`, `f`) and `n` random GT points.
pub fn mesh_chamfer(v: &[[f32; 3]], f: &[[u32; 3]], gt: &ShapeData, n: usize, seed: u64) -> f32 {
    let mut rng = SmallRng::seed_from_u64(mix(seed));
    let s = geom::sample_surface(v, f, n, &mut rng);
    let sub = geom::subset(gt.points.len(), n, &mut rng);
    let g: Vec<[f32; 3]> = sub.iter().map(|&i| gt.points[i as usize]).collect();
    tmnet_lite::geometry::chamfer(&s.points, &g).cd as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// A strip of 2 x 20 unit squares in the plane z = 0 and a second strip lifted to z = 0.5,
    /// ground truth on the first strip only: pruning on the oracle's distances removes exactly the
    /// lifted faces at a threshold between the two distances and nothing at a larger one.
    #[test]
    fn oracle_pruning_removes_the_faces_off_the_ground_truth() {
        let (cols, rows) = (21usize, 3usize);
        let mut v = Vec::new();
        for lift in [0.0f32, 0.5] {
            for r in 0..rows {
                for c in 0..cols {
                    v.push([c as f32 * 0.05, r as f32 * 0.05, lift]);
                }
            }
        }
        let mut f = Vec::new();
        for layer in 0..2u32 {
            let o = layer * (rows * cols) as u32;
            for r in 0..rows as u32 - 1 {
                for c in 0..cols as u32 - 1 {
                    let i = o + r * cols as u32 + c;
                    f.push([i, i + 1, i + cols as u32]);
                    f.push([i + 1, i + cols as u32 + 1, i + cols as u32]);
                }
            }
        }
        let flat = f.len() / 2;
        // Dense GT points on the flat strip's rectangle.
        let mut gt = Vec::new();
        for r in 0..=40 {
            for c in 0..=200 {
                gt.push([c as f32 * 0.005, r as f32 * 0.0025, 0.0]);
            }
        }
        let normals = vec![[0.0, 0.0, 1.0]; gt.len()];
        let gts = vec![std::sync::Arc::new(ShapeData::new(gt, normals))];
        let mut rng = SmallRng::seed_from_u64(7);
        let smp = geom::sample_surface(&v, &f, 4000, &mut rng);
        let e = oracle_estimates(std::slice::from_ref(&smp.points), &gts);
        for (k, &d) in e[0].iter().enumerate() {
            let lifted = smp.face[k] as usize >= flat;
            assert!(if lifted { (d - 0.5).abs() < 1e-3 } else { d < 3e-3 }, "sample {k}: distance {d}, lifted {lifted}");
        }
        // A face goes when its largest squared estimate exceeds tau / 10: 0.25 > tau / 10 > 1e-5.
        // The authors' cleanup then also drops the flat strip's last face (its corner vertex 62 is in
        // no other face) but keeps the first, on vertex 0: removed rows count as [0, 0, 0] (the core's rule).
        let kept = crate::steps::prune_with(&v, &f, &f, &smp, &e[0], 0.1);
        assert_eq!(kept, geom::cleanup(&f, &f[..flat]), "the flat strip stays, the lifted one goes");
        assert_eq!(kept.len(), flat - 1);
        assert!(kept.contains(&f[0]) && !kept.contains(&f[flat - 1]));
        let kept = crate::steps::prune_with(&v, &f, &f, &smp, &e[0], 10.0);
        assert_eq!(kept, geom::cleanup(&f, &f), "nothing is pruned above the lifted strip's squared distance x 10");
    }
}
