//! One optimisation step per stage kind: forward, geometry outside the graph, loss.

use std::collections::HashMap;
use std::sync::Arc;

use burn::module::Module;
use burn::tensor::{Device, IndexingUpdateOp, Tensor};
use rand::rngs::SmallRng;
use rand::SeedableRng;
use rayon::prelude::*;
use tmnet_lite::geometry::KdTree;

use crate::config::RunConfig;
use crate::data::{mix, Batch, ShapeData};
use crate::geom::{self, EdgeInfo};
use crate::loss::*;
use crate::model::{HeadId, TmNet};

/// The template and its connectivity.
#[derive(Debug, Clone)]
pub struct Geo {
    /// Template vertices.
    pub v: Vec<[f32; 3]>,
    /// Template faces.
    pub f: Vec<[u32; 3]>,
    /// Template edges.
    pub edges: EdgeInfo,
}

impl Geo {
    /// The authors' sphere2562 (from the core, so training and inference share the template).
    pub fn sphere() -> Self {
        Self::new(crate::config::TemplateChoice::Sphere)
    }
    /// The run's template.
    pub fn new(t: crate::config::TemplateChoice) -> Self {
        let m = t.mesh();
        let edges = geom::edge_info(&m.faces);
        Geo { v: m.positions, f: m.faces, edges }
    }
    /// Vertex count.
    pub fn n(&self) -> usize {
        self.v.len()
    }
}

/// Named scalar metrics of a step.
pub type Metrics = Vec<(&'static str, f32)>;

/// The seed of item `item`'s random stream `salt` at `step`.
fn seed_for(seed: u64, step: usize, item: usize, salt: u64) -> u64 {
    mix(seed ^ mix(step as u64 ^ (item as u64) << 32) ^ salt)
}

fn rng_for(seed: u64, step: usize, item: usize, salt: u64) -> SmallRng {
    SmallRng::seed_from_u64(seed_for(seed, step, item, salt))
}

/// `[B, N, 3]` constant tensor of the same points for every item.
fn repeat_pts(p: &[[f32; 3]], b: usize, dev: &Device) -> Tensor<3> {
    let mut v = Vec::with_capacity(b * p.len() * 3);
    for _ in 0..b {
        v.extend(p.iter().flatten());
    }
    t2(v, b * p.len(), 3, dev).reshape([b, p.len(), 3])
}

/// `[B, N, 3]` from per-item point lists of equal length.
fn stack_pts(items: &[Vec<[f32; 3]>], dev: &Device) -> Tensor<3> {
    let n = items[0].len();
    let v: Vec<f32> = items.iter().flat_map(|p| p.iter().flatten().copied()).collect();
    t2(v, items.len() * n, 3, dev).reshape([items.len(), n, 3])
}

/// Estimator input `[B, N, P]`: the rows `tmnet_lite::topology::features::estimator_rows` builds for
/// head `h`'s input (`EstimatorInput::from_point_dim`; the core's own function, so training sees what inference computes): the samples' xyz,
/// their faces' log stretch (`stretch[b]`, one value per sample) when the input has it, then the
/// Fourier features.
pub fn est_input(h: &crate::model::Head, pts: &[Vec<[f32; 3]>], stretch: &[Vec<f32>], dev: &Device) -> Tensor<3> {
    let input = tmnet_lite::config::EstimatorInput::from_point_dim(h.point_dim()).expect("an estimator's input width");
    if input == tmnet_lite::config::EstimatorInput::XYZ {
        return stack_pts(pts, dev);
    }
    let n = pts[0].len();
    let d = input.point_dim();
    let mut v = Vec::with_capacity(pts.len() * n * d);
    for (b, p) in pts.iter().enumerate() {
        let s: &[f32] = stretch.get(b).map_or(&[], |s| s.as_slice());
        if input.stretch {
            assert_eq!(s.len(), p.len(), "one stretch value per sample");
        }
        v.extend(tmnet_lite::topology::features::estimator_rows(input, p, s));
    }
    t2(v, pts.len() * n, d, dev).reshape([pts.len(), n, d])
}

/// The estimators' stretch input for samples `s` of mesh `v` (empty when `arch` does not use it).
pub fn stretch_for(arch: &crate::model::Arch, v: &[[f32; 3]], template: &[[f32; 3]], s: &geom::Samples) -> Vec<f32> {
    if arch.est_stretch {
        geom::sample_stretch(v, template, &s.corners)
    } else {
        Vec::new()
    }
}

/// The input cloud of TMNet-AE for one item: `n` GT points drawn without replacement by `rng`.
pub fn input_cloud(gt: &ShapeData, n: usize, rng: &mut SmallRng) -> Vec<[f32; 3]> {
    geom::subset(gt.points.len(), n, rng).iter().map(|&i| gt.points[i as usize]).collect()
}

/// The fixed input cloud of shape `shape` (frozen stages, validation, evaluation): the same
/// points every time the shape is seen, so cached latents stay valid.
pub fn fixed_cloud(gt: &ShapeData, n: usize, seed: u64, shape: usize) -> Vec<[f32; 3]> {
    input_cloud(gt, n, &mut SmallRng::seed_from_u64(mix(seed ^ 0xc10d ^ (shape as u64) << 20)))
}

/// Latents of a batch: the ResNet on its images, or (TMNet-AE) the PointNet on per-item clouds
/// (fresh random subsets while the encoder trains, the shape's fixed cloud otherwise).
pub fn batch_latent(model: &TmNet, batch: &Batch, cfg: &RunConfig, dev: &Device, fresh: bool) -> Tensor<2> {
    let bsz = batch.items.len();
    match cfg.input {
        crate::config::InputKind::Image => {
            let s = cfg.arch.input_size;
            let x: Tensor<4> = t2(batch.images.clone(), bsz, 3 * s * s, dev).reshape([bsz, 3, s, s]);
            model.encoder.forward(x)
        }
        crate::config::InputKind::Points => {
            let pn = model.pointnet.as_ref().expect("a points run has a PointNet");
            let clouds: Vec<Vec<[f32; 3]>> = (0..bsz)
                .map(|b| {
                    if fresh {
                        input_cloud(&batch.shapes[b], cfg.input_points, &mut rng_for(cfg.seed, batch.step, b, 8))
                    } else {
                        fixed_cloud(&batch.shapes[b], cfg.input_points, cfg.seed, batch.items[b].0)
                    }
                })
                .collect();
            pn.forward(stack_pts(&clouds, dev))
        }
    }
}

/// Latent and stage-1 vertices of one (shape, view) under the frozen encoder/deform1.
#[derive(Debug, Clone)]
pub struct Frozen {
    /// Latent.
    pub z: Vec<f32>,
    /// Stage-1 vertices.
    pub v1: Vec<[f32; 3]>,
    /// Stage-2 vertices (once deform2 is frozen).
    pub v2: Option<Vec<[f32; 3]>>,
    /// Faces the frozen estimate1 keeps (the `estimate` stage: computed once per item, from
    /// samples seeded by the item, since the frozen estimator does not change in the stage).
    pub f1: std::sync::OnceLock<Vec<[u32; 3]>>,
}

/// Cache of [`Frozen`] per (shape, view).
pub type FrozenCache = HashMap<(usize, usize), Arc<Frozen>>;

/// Encoder + deform1 (+ deform2) in eval mode for the items of `batch` missing from `cache`.
/// With `cfg.input` points, the latent comes from the frozen PointNet on each shape's fixed cloud.
pub fn fill_frozen(cache: &mut FrozenCache, frozen: &TmNet, batch: &Batch, geo: &Geo, cfg: &RunConfig, need_v2: bool, dev: &Device) {
    let (size, points, n_points, seed) = (cfg.arch.input_size, cfg.input == crate::config::InputKind::Points, cfg.input_points, cfg.seed);
    let missing: Vec<usize> = (0..batch.items.len())
        .filter(|&j| cache.get(&batch.items[j]).is_none_or(|f| need_v2 && f.v2.is_none()))
        .collect();
    if missing.is_empty() {
        return;
    }
    let m = missing.len();
    let z = match &frozen.pointnet {
        Some(pn) if points => {
            let clouds: Vec<Vec<[f32; 3]>> = missing.iter().map(|&j| fixed_cloud(&batch.shapes[j], n_points, seed, batch.items[j].0)).collect();
            pn.forward(stack_pts(&clouds, dev))
        }
        _ => {
            let plane = 3 * size * size;
            let imgs: Vec<f32> = missing.iter().flat_map(|&j| batch.images[j * plane..(j + 1) * plane].iter().copied()).collect();
            let x: Tensor<4> = t2(imgs, m, plane, dev).reshape([m, 3, size, size]);
            frozen.encoder.forward(x)
        }
    };
    let d1 = frozen.head(HeadId::Deform1);
    let v1 = d1.forward(repeat_pts(&geo.v, m, dev), d1.latent_term(z.clone())).tanh();
    let v2 = need_v2.then(|| {
        let d2 = frozen.head(HeadId::Deform2);
        let v1_3: Tensor<3> = v1.clone().reshape([m, geo.n(), 3]);
        let off = d2.forward(v1_3, d2.latent_term(z.clone())).tanh();
        to_pts(v1.clone() + off)
    });
    let zc = to_vec(z);
    let v1c = to_pts(v1);
    let l = zc.len() / m;
    let n = geo.n();
    for (k, &j) in missing.iter().enumerate() {
        cache.insert(
            batch.items[j],
            Arc::new(Frozen {
                z: zc[k * l..(k + 1) * l].to_vec(),
                v1: v1c[k * n..(k + 1) * n].to_vec(),
                v2: v2.as_ref().map(|v| v[k * n..(k + 1) * n].to_vec()),
                f1: std::sync::OnceLock::new(),
            }),
        );
    }
}

/// Estimated errors (eval mode) for per-item sample sets of equal size: returns per-item vectors.
/// `stretch` holds each item's [`stretch_for`] values (ignored by heads without that input).
pub fn estimate(model: &TmNet, head: HeadId, z: Tensor<2>, samples: &[Vec<[f32; 3]>], stretch: &[Vec<f32>], dev: &Device) -> Vec<Vec<f32>> {
    let h = model.head(head);
    let n = samples[0].len();
    let e = to_vec(h.forward(est_input(h, samples, stretch, dev), h.latent_term(z)).pipe_sigmoid());
    e.chunks(n).map(|c| c.to_vec()).collect()
}

/// Prune the live faces `faces` of `template` as the core does ([`geom::prune`]) with per-sample
/// errors of samples drawn on (`v`, `faces`); keeps the input when pruning would leave fewer than
/// 16 faces.
pub fn prune_with(v: &[[f32; 3]], template: &[[u32; 3]], faces: &[[u32; 3]], samples: &geom::Samples, err: &[f32], tau: f32) -> Vec<[u32; 3]> {
    let kept = geom::prune(template, faces, &samples.face, err, tau);
    if kept.len() < 16 {
        let _ = v;
        faces.to_vec()
    } else {
        kept
    }
}

struct ChamferIdx {
    /// For each predicted point, the row of its nearest GT point (global).
    pred_to_gt: Vec<u32>,
    /// For each GT point, the row of its nearest predicted point (global).
    gt_to_pred: Vec<u32>,
}

/// GT subset of one item plus Chamfer indices against `pred` (item-local rows offset by
/// `pred_off` / `gt_off`).
fn chamfer_item(pred: &[[f32; 3]], gt: &ShapeData, m: usize, rng: &mut SmallRng, pred_off: u32, gt_off: u32) -> (Vec<[f32; 3]>, Vec<[f32; 3]>, ChamferIdx) {
    let sub = geom::subset(gt.points.len(), m, rng);
    let gp: Vec<[f32; 3]> = sub.iter().map(|&i| gt.points[i as usize]).collect();
    let gn: Vec<[f32; 3]> = sub.iter().map(|&i| gt.normals[i as usize]).collect();
    let tg = KdTree::new(&gp);
    let tp = KdTree::new(pred);
    let pred_to_gt = pred.iter().map(|&p| tg.nearest(p).map_or(0, |(i, _)| i) + gt_off).collect();
    let gt_to_pred = gp.iter().map(|&q| tp.nearest(q).map_or(0, |(i, _)| i) + pred_off).collect();
    (gp, gn, ChamferIdx { pred_to_gt, gt_to_pred })
}

/// Subnet 1 (and SVR pretraining with `with_est = false`): encoder + deform1 (+ estimate1).
pub fn subnet1(model: &TmNet, batch: &Batch, cfg: &RunConfig, geo: &Geo, dev: &Device, with_est: bool) -> (Tensor<1>, Metrics) {
    let w = &cfg.weights;
    let bsz = batch.items.len();
    let n = geo.n();
    let s = cfg.arch.input_size;
    let prof = std::env::var_os("TMNET_PROFILE").is_some();
    let t0 = std::time::Instant::now();
    let _ = s;
    let z = batch_latent(model, batch, cfg, dev, true);
    if prof {
        let _ = to_vec(z.clone().detach());
        eprintln!("  encoder fwd {:.3}s", t0.elapsed().as_secs_f64());
    }
    let d1 = model.head(HeadId::Deform1);
    let v1 = d1.forward(repeat_pts(&geo.v, bsz, dev), d1.latent_term(z.clone())).tanh();
    let v1c = to_pts(v1.clone().detach());
    if prof {
        eprintln!("  deform1 fwd {:.3}s", t0.elapsed().as_secs_f64());
    }
    let m = cfg.gt_points;
    let ns = cfg.samples;
    struct Item {
        gp: Vec<[f32; 3]>,
        vn: Vec<[f32; 3]>,
        idx: ChamferIdx,
        samples: Vec<[f32; 3]>,
        stretch: Vec<f32>,
        target: Vec<f32>,
    }
    let items: Vec<Item> = (0..bsz)
        .into_par_iter()
        .map(|b| {
            let mut rng = rng_for(cfg.seed, batch.step, b, 1);
            let pred = &v1c[b * n..(b + 1) * n];
            let gt = &batch.shapes[b];
            let (gp, gn, idx) = chamfer_item(pred, gt, m, &mut rng, (b * n) as u32, (b * m) as u32);
            let vn = idx.pred_to_gt.iter().map(|&j| gn[j as usize - b * m]).collect();
            let (samples, stretch, target) = if with_est {
                let smp = geom::sample_surface(pred, &geo.f, ns, &mut rng);
                let t = smp.points.iter().map(|&p| gt.tree.nearest(p).map_or(f32::INFINITY, |(_, d)| d.sqrt())).collect();
                let st = stretch_for(&cfg.arch, pred, &geo.v, &smp);
                (smp.points, st, t)
            } else {
                (Vec::new(), Vec::new(), Vec::new())
            };
            Item { gp, vn, idx, samples, stretch, target }
        })
        .collect();
    if prof {
        eprintln!("  geometry {:.3}s", t0.elapsed().as_secs_f64());
    }
    let gp: Vec<[f32; 3]> = items.iter().flat_map(|i| i.gp.iter().copied()).collect();
    let gt_t = t_pts(&gp, dev);
    let p2g: Vec<u32> = items.iter().flat_map(|i| i.idx.pred_to_gt.iter().copied()).collect();
    let g2p: Vec<u32> = items.iter().flat_map(|i| i.idx.gt_to_pred.iter().copied()).collect();
    let cd = nn_term(v1.clone(), gt_t.clone(), &p2g, dev) + nn_term(gt_t, v1.clone(), &g2p, dev);
    let mut eb = EdgeBatch::default();
    for b in 0..bsz {
        eb.push(&geo.edges, (b * n) as u32);
    }
    let e = edge_vectors(v1.clone(), &eb.a, &eb.b, dev);
    let vn: Vec<[f32; 3]> = items.iter().flat_map(|i| i.vn.iter().copied()).collect();
    let na: Vec<[f32; 3]> = eb.a.iter().map(|&i| vn[i as usize]).collect();
    let nb: Vec<[f32; 3]> = eb.b.iter().map(|&i| vn[i as usize]).collect();
    let l_edge = edge_loss(e.clone());
    let l_normal = normal_loss(e, t_pts(&na, dev), t_pts(&nb, dev));
    let l_smooth = smooth_loss(v1, &eb.s0, &eb.s1, &eb.o0, &eb.o1, dev).div_scalar(bsz as f32);
    let mut total = cd.clone() + l_edge.clone().mul_scalar(w.s1_edge) + l_smooth.clone().mul_scalar(w.s1_smooth) + l_normal.clone().mul_scalar(w.s1_normal);
    let mut metrics = vec![("cd", scalar(&cd)), ("edge", scalar(&l_edge)), ("normal", scalar(&l_normal)), ("smooth", scalar(&l_smooth))];
    if with_est {
        let smp: Vec<Vec<[f32; 3]>> = items.iter().map(|i| i.samples.clone()).collect();
        let st: Vec<Vec<f32>> = items.iter().map(|i| i.stretch.clone()).collect();
        let tgt: Vec<f32> = items.iter().flat_map(|i| i.target.iter().copied()).collect();
        let e1 = model.head(HeadId::Estimate1);
        let pred = e1.forward(est_input(e1, &smp, &st, dev), e1.latent_term(z)).pipe_sigmoid();
        let l_err = mse(pred, &tgt, dev);
        metrics.push(("err", scalar(&l_err)));
        total = total + l_err.mul_scalar(w.s1_err);
    }
    metrics.insert(0, ("loss", scalar(&total)));
    if prof {
        eprintln!("  losses {:.3}s", t0.elapsed().as_secs_f64());
    }
    (total, metrics)
}

/// Per-item stage-1 pruning (eval-mode estimator on `prune_samples` samples).
fn prune_stage1(frozen: &TmNet, fr: &[Arc<Frozen>], geo: &Geo, cfg: &RunConfig, step: usize, dev: &Device) -> Vec<Vec<[u32; 3]>> {
    let seeds: Vec<u64> = (0..fr.len()).map(|b| seed_for(cfg.seed, step, b, 2)).collect();
    prune_stage1_seeded(frozen, fr, geo, cfg, &seeds, dev)
}

/// [`prune_stage1`] with one sampling seed per item.
fn prune_stage1_seeded(frozen: &TmNet, fr: &[Arc<Frozen>], geo: &Geo, cfg: &RunConfig, seeds: &[u64], dev: &Device) -> Vec<Vec<[u32; 3]>> {
    let bsz = fr.len();
    let smp: Vec<geom::Samples> = (0..bsz)
        .into_par_iter()
        .map(|b| geom::sample_surface(&fr[b].v1, &geo.f, cfg.prune_samples, &mut SmallRng::seed_from_u64(seeds[b])))
        .collect();
    let z = t2(fr.iter().flat_map(|f| f.z.iter().copied()).collect(), bsz, fr[0].z.len(), dev);
    let pts: Vec<Vec<[f32; 3]>> = smp.iter().map(|s| s.points.clone()).collect();
    let st: Vec<Vec<f32>> = (0..bsz).map(|b| stretch_for(&cfg.arch, &fr[b].v1, &geo.v, &smp[b])).collect();
    let e = estimate(frozen, HeadId::Estimate1, z, &pts, &st, dev);
    (0..bsz).map(|b| prune_with(&fr[b].v1, &geo.f, &geo.f, &smp[b], &e[b], cfg.tau[0])).collect()
}

/// Per-item stage-2 pruning starting from `f1`.
fn prune_stage2(frozen: &TmNet, fr: &[Arc<Frozen>], f1: &[Vec<[u32; 3]>], geo: &Geo, cfg: &RunConfig, step: usize, dev: &Device) -> Vec<Vec<[u32; 3]>> {
    let bsz = fr.len();
    let smp: Vec<geom::Samples> = (0..bsz)
        .into_par_iter()
        .map(|b| geom::sample_surface(fr[b].v2.as_ref().expect("v2"), &f1[b], cfg.prune_samples, &mut rng_for(cfg.seed, step, b, 3)))
        .collect();
    let z = t2(fr.iter().flat_map(|f| f.z.iter().copied()).collect(), bsz, fr[0].z.len(), dev);
    let pts: Vec<Vec<[f32; 3]>> = smp.iter().map(|s| if s.points.is_empty() { vec![[0.0; 3]; cfg.prune_samples] } else { s.points.clone() }).collect();
    let st: Vec<Vec<f32>> = (0..bsz)
        .map(|b| if smp[b].points.is_empty() { vec![0.0; if cfg.arch.est_stretch { cfg.prune_samples } else { 0 }] } else { stretch_for(&cfg.arch, fr[b].v2.as_ref().expect("v2"), &geo.v, &smp[b]) })
        .collect();
    let e = estimate(frozen, HeadId::Estimate2, z, &pts, &st, dev);
    (0..bsz).map(|b| if smp[b].points.is_empty() { f1[b].clone() } else { prune_with(fr[b].v2.as_ref().unwrap(), &geo.f, &f1[b], &smp[b], &e[b], cfg.tau[1]) }).collect()
}

/// Differentiable samples `sum_k w_k v[c_k]` for fixed corners/weights (rows of `v`).
fn bary(v: Tensor<2>, corners: &[[u32; 3]], weights: &[[f32; 3]], dev: &Device) -> Tensor<2> {
    let m = corners.len();
    let mut out: Option<Tensor<2>> = None;
    for k in 0..3 {
        let idx: Vec<u32> = corners.iter().map(|c| c[k]).collect();
        let wk = t2(weights.iter().map(|w| w[k]).collect(), m, 1, dev);
        let term = v.clone().select(0, t_idx(&idx, dev)) * wk;
        out = Some(match out {
            None => term,
            Some(o) => o + term,
        });
    }
    out.expect("three corners")
}

/// Subnet 2: deform2 + estimate2 on the stage-1-pruned mesh. `frozen` is the eval-mode copy.
#[allow(clippy::too_many_arguments)]
pub fn subnet2(model: &TmNet, frozen: &TmNet, fr: &[Arc<Frozen>], batch: &Batch, cfg: &RunConfig, geo: &Geo, dev: &Device, plain: &Device) -> (Tensor<1>, Metrics) {
    let w = &cfg.weights;
    let bsz = fr.len();
    let n = geo.n();
    let f1 = prune_stage1(frozen, fr, geo, cfg, batch.step, plain);
    let l = fr[0].z.len();
    let z = t2(fr.iter().flat_map(|f| f.z.iter().copied()).collect(), bsz, l, dev);
    let v1s: Vec<Vec<[f32; 3]>> = fr.iter().map(|f| f.v1.clone()).collect();
    let v1 = stack_pts(&v1s, dev);
    let d2 = model.head(HeadId::Deform2);
    let v2 = v1.clone().reshape([bsz * n, 3]) + d2.forward(v1, d2.latent_term(z.clone())).tanh();
    let v2c = to_pts(v2.clone().detach());
    let m = cfg.gt_points;
    let ns = cfg.samples;
    struct Item {
        gp: Vec<[f32; 3]>,
        corners: Vec<[u32; 3]>,
        weights: Vec<[f32; 3]>,
        idx: ChamferIdx,
        samples: Vec<[f32; 3]>,
        stretch: Vec<f32>,
        target: Vec<f32>,
        edges: EdgeInfo,
        vn: Vec<[f32; 3]>,
    }
    let items: Vec<Item> = (0..bsz)
        .into_par_iter()
        .map(|b| {
            let mut rng = rng_for(cfg.seed, batch.step, b, 4);
            let pred = &v2c[b * n..(b + 1) * n];
            let gt = &batch.shapes[b];
            let smp = geom::sample_surface(pred, &f1[b], ns, &mut rng);
            let (gp, _gn, idx) = chamfer_item(&smp.points, gt, m, &mut rng, (b * ns) as u32, (b * m) as u32);
            let target = smp.points.iter().map(|&p| gt.tree.nearest(p).map_or(f32::INFINITY, |(_, d)| d.sqrt())).collect();
            let off = (b * n) as u32;
            let corners = smp.corners.iter().map(|c| [c[0] + off, c[1] + off, c[2] + off]).collect();
            let vn = pred.iter().map(|&p| gt.normals[gt.tree.nearest(p).map_or(0, |(i, _)| i) as usize]).collect();
            let stretch = stretch_for(&cfg.arch, pred, &geo.v, &smp);
            Item { gp, corners, weights: smp.weights, idx, samples: smp.points, stretch, target, edges: geom::edge_info(&f1[b]), vn }
        })
        .collect();
    let corners: Vec<[u32; 3]> = items.iter().flat_map(|i| i.corners.iter().copied()).collect();
    let weights: Vec<[f32; 3]> = items.iter().flat_map(|i| i.weights.iter().copied()).collect();
    let samp = bary(v2.clone(), &corners, &weights, dev);
    let gp: Vec<[f32; 3]> = items.iter().flat_map(|i| i.gp.iter().copied()).collect();
    let gt_t = t_pts(&gp, dev);
    let p2g: Vec<u32> = items.iter().flat_map(|i| i.idx.pred_to_gt.iter().copied()).collect();
    let g2p: Vec<u32> = items.iter().flat_map(|i| i.idx.gt_to_pred.iter().copied()).collect();
    let cd = nn_term(samp.clone(), gt_t.clone(), &p2g, dev) + nn_term(gt_t, samp, &g2p, dev);
    // Error estimation on detached samples.
    let smp: Vec<Vec<[f32; 3]>> = items.iter().map(|i| i.samples.clone()).collect();
    let st: Vec<Vec<f32>> = items.iter().map(|i| i.stretch.clone()).collect();
    let tgt: Vec<f32> = items.iter().flat_map(|i| i.target.iter().copied()).collect();
    let e2 = model.head(HeadId::Estimate2);
    let l_err = mse(e2.forward(est_input(e2, &smp, &st, dev), e2.latent_term(z)).pipe_sigmoid(), &tgt, dev);
    // Regularisers over the pruned faces' edges.
    let mut eb = EdgeBatch::default();
    for (b, it) in items.iter().enumerate() {
        eb.push(&it.edges, (b * n) as u32);
    }
    let vn: Vec<[f32; 3]> = items.iter().flat_map(|i| i.vn.iter().copied()).collect();
    let e = edge_vectors(v2.clone(), &eb.a, &eb.b, dev);
    let na: Vec<[f32; 3]> = eb.a.iter().map(|&i| vn[i as usize]).collect();
    let nb: Vec<[f32; 3]> = eb.b.iter().map(|&i| vn[i as usize]).collect();
    let l_edge = edge_loss(e.clone());
    let l_normal = normal_loss(e, t_pts(&na, dev), t_pts(&nb, dev));
    let l_smooth = smooth_loss(v2, &eb.s0, &eb.s1, &eb.o0, &eb.o1, dev).div_scalar(bsz as f32);
    let total = cd.clone()
        + l_err.clone().mul_scalar(w.s2_err)
        + l_normal.clone().mul_scalar(w.s2_normal)
        + l_edge.clone().mul_scalar(w.s2_edge)
        + l_smooth.clone().mul_scalar(w.s2_smooth);
    let faces_kept = f1.iter().map(|f| f.len()).sum::<usize>() as f32 / bsz as f32;
    let metrics = vec![
        ("loss", scalar(&total)),
        ("cd", scalar(&cd)),
        ("err", scalar(&l_err)),
        ("edge", scalar(&l_edge)),
        ("normal", scalar(&l_normal)),
        ("smooth", scalar(&l_smooth)),
        ("faces", faces_kept),
    ];
    (total, metrics)
}

/// The estimator stage: estimate1 regresses the unsquared distance of samples of the (frozen)
/// stage-1 mesh to the GT, estimate2 that of samples of the stage-2 mesh on the faces the frozen
/// estimate1 keeps (what each sees at inference).
#[allow(clippy::too_many_arguments)]
pub fn estimators(model: &TmNet, frozen: &TmNet, fr: &[Arc<Frozen>], batch: &Batch, cfg: &RunConfig, geo: &Geo, dev: &Device, plain: &Device) -> (Tensor<1>, Metrics) {
    let w = &cfg.weights;
    let bsz = fr.len();
    let missing: Vec<usize> = (0..bsz).filter(|&b| fr[b].f1.get().is_none()).collect();
    if !missing.is_empty() {
        let sub: Vec<Arc<Frozen>> = missing.iter().map(|&b| fr[b].clone()).collect();
        let seeds: Vec<u64> = missing.iter().map(|&b| mix(cfg.seed ^ 0xf1 ^ (batch.items[b].0 as u64) << 8 ^ batch.items[b].1 as u64)).collect();
        for (k, f) in prune_stage1_seeded(frozen, &sub, geo, cfg, &seeds, plain).into_iter().enumerate() {
            let _ = sub[k].f1.set(f);
        }
    }
    let f1: Vec<&Vec<[u32; 3]>> = fr.iter().map(|f| f.f1.get().expect("set above")).collect();
    let ns = cfg.samples;
    /// Sample points, their stretch input, their true distances.
    type Targets = (Vec<[f32; 3]>, Vec<f32>, Vec<f32>);
    let items: Vec<(Targets, Targets)> = (0..bsz)
        .into_par_iter()
        .map(|b| {
            let mut rng = rng_for(cfg.seed, batch.step, b, 9);
            let gt = &batch.shapes[b];
            let mut on = |v: &[[f32; 3]], f: &[[u32; 3]]| -> Targets {
                let s = geom::sample_surface(v, f, ns, &mut rng);
                let t = s.points.iter().map(|&p| gt.tree.nearest(p).map_or(f32::INFINITY, |(_, d)| d.sqrt())).collect();
                let st = stretch_for(&cfg.arch, v, &geo.v, &s);
                (s.points, st, t)
            };
            let a = if w.s1_err != 0.0 { on(&fr[b].v1, &geo.f) } else { Default::default() };
            let b2 = if w.s2_err != 0.0 { on(fr[b].v2.as_ref().expect("the estimate stage caches v2"), f1[b]) } else { Default::default() };
            (a, b2)
        })
        .collect();
    let z = t2(fr.iter().flat_map(|f| f.z.iter().copied()).collect(), bsz, fr[0].z.len(), dev);
    let term = |head: HeadId, pick: &dyn Fn(&(Targets, Targets)) -> &Targets, tau: f32| {
        let smp: Vec<Vec<[f32; 3]>> = items.iter().map(|i| pick(i).0.clone()).collect();
        let st: Vec<Vec<f32>> = items.iter().map(|i| pick(i).1.clone()).collect();
        let tgt: Vec<f32> = items.iter().flat_map(|i| pick(i).2.iter().copied()).collect();
        let e = model.head(head);
        let pred = e.forward(est_input(e, &smp, &st, dev), e.latent_term(z.clone())).pipe_sigmoid();
        let fit = balanced_mse(pred.clone(), &tgt, tau / 10.0, w.est_balance as f32, dev);
        if w.est_margin > 0.0 {
            fit + crate::loss::threshold_hinge(pred, &tgt, tau / 10.0, dev).mul_scalar(w.est_margin)
        } else {
            fit
        }
    };
    // A head whose weight is 0 is neither sampled nor evaluated (its loss is logged as 0).
    let zero = || Tensor::<1>::zeros([1], dev);
    let l1 = if w.s1_err != 0.0 { term(HeadId::Estimate1, &|i| &i.0, cfg.tau[0]) } else { zero() };
    let l2 = if w.s2_err != 0.0 { term(HeadId::Estimate2, &|i| &i.1, cfg.tau[1]) } else { zero() };
    let total = l1.clone().mul_scalar(w.s1_err) + l2.clone().mul_scalar(w.s2_err);
    let faces_kept = f1.iter().map(|f| f.len()).sum::<usize>() as f32 / bsz as f32;
    (total.clone(), vec![("loss", scalar(&total)), ("err", scalar(&l1)), ("err2", scalar(&l2)), ("faces", faces_kept)])
}

/// Subnet 3: boundary refinement on the stage-2-pruned mesh.
#[allow(clippy::too_many_arguments)]
pub fn subnet3(model: &TmNet, frozen: &TmNet, fr: &[Arc<Frozen>], batch: &Batch, cfg: &RunConfig, geo: &Geo, dev: &Device, plain: &Device) -> (Tensor<1>, Metrics) {
    let w = &cfg.weights;
    let bsz = fr.len();
    let n = geo.n();
    let f1 = prune_stage1(frozen, fr, geo, cfg, batch.step, plain);
    let f2 = prune_stage2(frozen, fr, &f1, geo, cfg, batch.step, plain);
    let l = fr[0].z.len();
    let z = t2(fr.iter().flat_map(|f| f.z.iter().copied()).collect(), bsz, l, dev);
    let v2c: Vec<[f32; 3]> = fr.iter().flat_map(|f| f.v2.as_ref().expect("v2").iter().copied()).collect();
    // Boundary triples (global rows), unit edge directions (constant), item of each triple.
    let mut trip: Vec<[u32; 3]> = Vec::new();
    let mut item_of: Vec<u32> = Vec::new();
    for (b, f) in f2.iter().enumerate() {
        for t in geom::boundary_pairs(f) {
            let o = (b * n) as u32;
            trip.push([t[0] + o, t[1] + o, t[2] + o]);
            item_of.push(b as u32);
        }
    }
    let v2 = t_pts(&v2c, dev);
    let (v3, l_b, l_d, nb) = if trip.is_empty() {
        (v2.clone(), None, None, 0)
    } else {
        let unit = |from: [f32; 3], to: [f32; 3]| {
            let d = [to[0] - from[0], to[1] - from[1], to[2] - from[2]];
            let l = ((d[0] + 1e-6).powi(2) + (d[1] + 1e-6).powi(2) + (d[2] + 1e-6).powi(2)).sqrt();
            [d[0] / l, d[1] / l, d[2] / l]
        };
        let u1: Vec<[f32; 3]> = trip.iter().map(|t| unit(v2c[t[0] as usize], v2c[t[1] as usize])).collect();
        let u2: Vec<[f32; 3]> = trip.iter().map(|t| unit(v2c[t[0] as usize], v2c[t[2] as usize])).collect();
        let vidx: Vec<u32> = trip.iter().map(|t| t[0]).collect();
        let r = model.head(HeadId::Refine);
        let lt_rows = r.latent_term(z).select(0, t_idx(&item_of, dev));
        let pv = t_pts(&vidx.iter().map(|&i| v2c[i as usize]).collect::<Vec<_>>(), dev);
        let ab = r.forward_rows(pv, lt_rows).tanh();
        let k = trip.len();
        let alpha = ab.clone().slice([0..k, 0..1]);
        let beta = ab.slice([0..k, 1..2]);
        let disp = alpha * t_pts(&u1, dev) + beta * t_pts(&u2, dev);
        let v3 = v2.clone().select_assign(0, t_idx(&vidx, dev), disp.clone(), IndexingUpdateOp::Add);
        let pa: Vec<u32> = trip.iter().map(|t| t[1]).collect();
        let pb: Vec<u32> = trip.iter().map(|t| t[2]).collect();
        let pvv = v3.clone().select(0, t_idx(&vidx, dev));
        let sa = unit_eps(pvv.clone() - v3.clone().select(0, t_idx(&pa, dev)));
        let sb = unit_eps(pvv - v3.clone().select(0, t_idx(&pb, dev)));
        let l_b = (sa + sb).abs().sum().div_scalar(k as f32);
        let l_d = disp.abs().mean();
        (v3, Some(l_b), Some(l_d), k)
    };
    let v3c = to_pts(v3.clone().detach());
    let m = cfg.gt_points;
    let ns = cfg.samples;
    #[allow(clippy::type_complexity)]
    let items: Vec<(Vec<[f32; 3]>, Vec<[u32; 3]>, Vec<[f32; 3]>, ChamferIdx)> = (0..bsz)
        .into_par_iter()
        .map(|b| {
            let mut rng = rng_for(cfg.seed, batch.step, b, 5);
            let pred = &v3c[b * n..(b + 1) * n];
            let smp = geom::sample_surface(pred, &f2[b], ns, &mut rng);
            let (gp, _, idx) = chamfer_item(&smp.points, &batch.shapes[b], m, &mut rng, (b * ns) as u32, (b * m) as u32);
            let off = (b * n) as u32;
            (gp, smp.corners.iter().map(|c| [c[0] + off, c[1] + off, c[2] + off]).collect(), smp.weights, idx)
        })
        .collect();
    let corners: Vec<[u32; 3]> = items.iter().flat_map(|i| i.1.iter().copied()).collect();
    let weights: Vec<[f32; 3]> = items.iter().flat_map(|i| i.2.iter().copied()).collect();
    let samp = bary(v3, &corners, &weights, dev);
    let gp: Vec<[f32; 3]> = items.iter().flat_map(|i| i.0.iter().copied()).collect();
    let gt_t = t_pts(&gp, dev);
    let p2g: Vec<u32> = items.iter().flat_map(|i| i.3.pred_to_gt.iter().copied()).collect();
    let g2p: Vec<u32> = items.iter().flat_map(|i| i.3.gt_to_pred.iter().copied()).collect();
    let cd = nn_term(samp.clone(), gt_t.clone(), &p2g, dev) + nn_term(gt_t, samp, &g2p, dev);
    let mut total = cd.clone();
    let mut metrics = vec![("cd", scalar(&cd)), ("pairs", nb as f32 / bsz as f32)];
    if let (Some(lb), Some(ld)) = (l_b, l_d) {
        metrics.push(("boundary", scalar(&lb)));
        metrics.push(("disp", scalar(&ld)));
        total = total + lb.mul_scalar(w.s3_boundary) + ld.mul_scalar(w.s3_disp);
    }
    metrics.insert(0, ("loss", scalar(&total)));
    (total, metrics)
}

/// The random inputs of one autoencoder step: per item, `cfg.gt_points` GT points (the
/// PointNet's input cloud) and as many random points on the template's surface (unit sphere, or
/// the unit square) that deform1 moves. Shared by both backends of the `ae` stage.
pub fn ae_inputs(batch: &Batch, cfg: &RunConfig) -> (Vec<Vec<[f32; 3]>>, Vec<Vec<[f32; 3]>>) {
    use rand::Rng;
    let bsz = batch.items.len();
    let m = cfg.gt_points;
    let mut inputs = Vec::with_capacity(bsz);
    let mut sphere = Vec::with_capacity(bsz);
    for b in 0..bsz {
        let mut rng = rng_for(cfg.seed, batch.step, b, 6);
        let sub = geom::subset(batch.shapes[b].points.len(), m, &mut rng);
        inputs.push(sub.iter().map(|&i| batch.shapes[b].points[i as usize]).collect::<Vec<_>>());
        let square = cfg.template == crate::config::TemplateChoice::Square;
        let pts: Vec<[f32; 3]> = (0..m)
            .map(|_| loop {
                if square {
                    break [rng.random::<f32>(), rng.random::<f32>(), 0.0];
                }
                let p = [rng.random::<f32>() * 2.0 - 1.0, rng.random::<f32>() * 2.0 - 1.0, rng.random::<f32>() * 2.0 - 1.0];
                let l = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                if l > 1e-3 && l <= 1.0 {
                    break [p[0] / l, p[1] / l, p[2] / l];
                }
            })
            .collect();
        sphere.push(pts);
    }
    (inputs, sphere)
}

/// The Chamfer targets of one autoencoder step given the predicted points `out` (`[B * m]`
/// rows, item-major): the GT subset of every item (`[B * m]` rows) and the nearest-neighbour
/// indices of each direction (global rows: `pred_to_gt` into the GT rows, `gt_to_pred` into the
/// predicted rows). The loss is `nn_term(out, gt, pred_to_gt) + nn_term(gt, out, gt_to_pred)`.
pub fn ae_targets(out: &[[f32; 3]], batch: &Batch, cfg: &RunConfig) -> (Vec<[f32; 3]>, Vec<u32>, Vec<u32>) {
    let bsz = batch.items.len();
    let m = cfg.gt_points;
    let idx: Vec<(Vec<[f32; 3]>, ChamferIdx)> = (0..bsz)
        .into_par_iter()
        .map(|b| {
            let mut rng = rng_for(cfg.seed, batch.step, b, 7);
            let (gp, _, idx) = chamfer_item(&out[b * m..(b + 1) * m], &batch.shapes[b], m, &mut rng, (b * m) as u32, (b * m) as u32);
            (gp, idx)
        })
        .collect();
    let gp: Vec<[f32; 3]> = idx.iter().flat_map(|i| i.0.iter().copied()).collect();
    let p2g: Vec<u32> = idx.iter().flat_map(|i| i.1.pred_to_gt.iter().copied()).collect();
    let g2p: Vec<u32> = idx.iter().flat_map(|i| i.1.gt_to_pred.iter().copied()).collect();
    (gp, p2g, g2p)
}

/// Autoencoder pretraining: PointNet(GT points) -> latent -> deform1 on random points of the
/// template's surface (unit sphere, or the unit square), Chamfer against the GT points (the authors' `pretrain.py`, first phase).
/// [`crate::fast::ae`] computes the same step by hand.
pub fn autoencoder(model: &TmNet, batch: &Batch, cfg: &RunConfig, dev: &Device) -> (Tensor<1>, Metrics) {
    let pn = model.pointnet.as_ref().expect("a run with an `ae` stage has a PointNet");
    let (inputs, sphere) = ae_inputs(batch, cfg);
    let z = pn.forward(stack_pts(&inputs, dev));
    let d1 = model.head(HeadId::Deform1);
    let out = d1.forward(stack_pts(&sphere, dev), d1.latent_term(z)).tanh();
    let outc = to_pts(out.clone().detach());
    let (gp, p2g, g2p) = ae_targets(&outc, batch, cfg);
    let gt_t = t_pts(&gp, dev);
    let cd = nn_term(out.clone(), gt_t.clone(), &p2g, dev) + nn_term(gt_t, out, &g2p, dev);
    let v = scalar(&cd);
    (cd, vec![("loss", v), ("cd", v)])
}

/// Which heads a stage trains (indices into `TmNet::heads`) and whether the encoder trains.
pub fn trainable(kind: crate::config::StageKind) -> (bool, Vec<usize>) {
    use crate::config::StageKind::*;
    match kind {
        // The autoencoder trains the PointNet (handled in `configure`) and deform1; SVR
        // pretraining trains the image encoder against the frozen deform1, as the authors do.
        Ae => (false, vec![0]),
        Pretrain => (true, vec![]),
        Subnet1 => (true, vec![0, 1]),
        Subnet2 => (false, vec![2, 3]),
        Subnet3 => (false, vec![4]),
        Finetune => (true, vec![0, 1, 2, 3, 4]),
        Estimate => (false, vec![1, 3]),
    }
}

/// Freeze everything a stage does not train (frozen parts also stop updating BN statistics).
/// In a points run (`points`), the PointNet takes the image encoder's place: it trains wherever the
/// encoder would, and the ResNet stays frozen.
///
/// With `frozen_bn` the trained parts keep their batch norms in inference mode too (gradients on,
/// training flags off): see `RunConfig::frozen_bn`.
pub fn configure(model: TmNet, kind: crate::config::StageKind, points: bool, frozen_bn: bool) -> TmNet {
    fn train<M: burn::module::Module>(m: M, frozen_bn: bool) -> M {
        if frozen_bn {
            m.freeze().set_require_grad(true)
        } else {
            m.unfreeze()
        }
    }
    let (enc, heads) = trainable(kind);
    let encoder = if enc && !points { train(model.encoder, frozen_bn) } else { model.encoder.freeze() };
    let heads = model.heads.into_iter().enumerate().map(|(i, h)| if heads.contains(&i) { train(h, frozen_bn) } else { h.freeze() }).collect();
    let pn_trains = kind == crate::config::StageKind::Ae || (points && enc);
    let pointnet = model.pointnet.map(|p| if pn_trains { train(p, frozen_bn) } else { p.freeze() });
    TmNet { encoder, heads, pointnet }
}
