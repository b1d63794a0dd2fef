//! Training data: a [`Source`] of shapes (GT points + normals) and rendered views, a per-shape
//! cache (points, normals, k-d tree), and a background loader thread that turns a deterministic
//! batch plan into preprocessed image tensors.

use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::{Arc, Mutex};

use anyhow::{Context, Result};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};

use tmnet_lite::geometry::KdTree;

/// Ground truth of one shape.
#[derive(Debug)]
pub struct ShapeData {
    /// GT surface points (normalized: bbox centre at origin, bbox diagonal 1).
    pub points: Vec<[f32; 3]>,
    /// Unit normals of `points`.
    pub normals: Vec<[f32; 3]>,
    /// Tree over `points`.
    pub tree: KdTree,
}

impl ShapeData {
    /// Build (with its tree).
    pub fn new(points: Vec<[f32; 3]>, normals: Vec<[f32; 3]>) -> Self {
        let tree = KdTree::new(&points);
        ShapeData { points, normals, tree }
    }
}

/// An RGBA8 image.
#[derive(Debug, Clone)]
pub struct Rgba {
    /// Width.
    pub width: usize,
    /// Height.
    pub height: usize,
    /// Packed RGBA rows.
    pub data: Vec<u8>,
}

/// GT points and their normals (same length).
pub type PointsNormals = (Vec<[f32; 3]>, Vec<[f32; 3]>);

/// An axis-aligned box, `(min, max)`.
type Aabb = ([f32; 3], [f32; 3]);

/// Where shapes come from.
pub trait Source: Send + Sync {
    /// Number of shapes.
    fn len(&self) -> usize;
    /// Whether there are no shapes.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Number of views of shape `i`.
    fn views(&self, i: usize) -> usize;
    /// Category name of shape `i`.
    fn category(&self, i: usize) -> String;
    /// Identifier of shape `i` (for logs).
    fn id(&self, i: usize) -> String;
    /// GT points and normals.
    fn load_shape(&self, i: usize) -> Result<PointsNormals>;
    /// View `v` of shape `i`.
    fn load_view(&self, i: usize, v: usize) -> Result<Rgba>;
}

/// Per-shape cache of [`ShapeData`] in front of a [`Source`].
pub struct Shapes {
    /// The source.
    pub source: Arc<dyn Source>,
    cache: Mutex<Vec<Option<Arc<ShapeData>>>>,
}

impl std::fmt::Debug for Shapes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Shapes({})", self.source.len())
    }
}

impl Shapes {
    /// Wrap a source.
    pub fn new(source: Arc<dyn Source>) -> Arc<Self> {
        let n = source.len();
        Arc::new(Shapes { source, cache: Mutex::new(vec![None; n]) })
    }

    /// Shape `i` (cached).
    pub fn get(&self, i: usize) -> Result<Arc<ShapeData>> {
        if let Some(s) = &self.cache.lock().unwrap_or_else(|e| e.into_inner())[i] {
            return Ok(s.clone());
        }
        let (p, n) = self.source.load_shape(i).with_context(|| format!("loading shape {}", self.source.id(i)))?;
        let s = Arc::new(ShapeData::new(p, n));
        self.cache.lock().unwrap_or_else(|e| e.into_inner())[i] = Some(s.clone());
        Ok(s)
    }

    /// Preprocessed CHW tensor of view `v` of shape `i` (the core's preprocessing).
    pub fn image(&self, i: usize, v: usize, size: usize) -> Result<Vec<f32>> {
        let img = self.source.load_view(i, v)?;
        preprocess(&img, size)
    }
}

/// The core's preprocessing (premultiplied Pillow bilinear resize, alpha-0 onto black, /255):
/// training and inference see identical pixels.
pub fn preprocess(img: &Rgba, size: usize) -> Result<Vec<f32>> {
    let cfg = tmnet_lite::ModelConfig::authors_svr();
    let view = tmnet_lite::preprocess::ImageView::rgba(&img.data, img.width, img.height);
    tmnet_lite::preprocess::image_to_tensor(&view, size, &cfg).map_err(|e| anyhow::anyhow!("preprocess: {e}"))
}

// ---------------------------------------------------------------------------------------------
// Batch plan and loader
// ---------------------------------------------------------------------------------------------

/// Deterministic order of (shape, view) items: item `k` of a stage is shape `perm_e[k % n]` of
/// epoch `e = k / n` (a fresh permutation per epoch), with a view drawn from `hash(seed, k)`.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Seed (run seed mixed with the stage index).
    pub seed: u64,
    /// Number of shapes.
    pub n: usize,
    /// Views per shape (per shape, as the source reports).
    pub views: Arc<Vec<usize>>,
    /// Restrict the views used for training to `0..max_views` (0: all).
    pub max_views: usize,
}

impl Plan {
    /// The permutation of epoch `e`.
    pub fn perm(&self, e: usize) -> Vec<usize> {
        let mut p: Vec<usize> = (0..self.n).collect();
        let mut rng = rand::rngs::SmallRng::seed_from_u64(mix(self.seed ^ 0x5eed_0000_0000 ^ e as u64));
        p.shuffle(&mut rng);
        p
    }

    /// (shape, view) of item `k`, given the permutation of its epoch.
    pub fn item(&self, k: usize, perm: &[usize]) -> (usize, usize) {
        let s = perm[k % self.n];
        let mut nv = self.views[s].max(1);
        if self.max_views > 0 {
            nv = nv.min(self.max_views);
        }
        let mut rng = rand::rngs::SmallRng::seed_from_u64(mix(self.seed ^ (k as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)));
        (s, rng.random_range(0..nv))
    }
}

/// SplitMix64 finalizer.
pub fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// One training batch.
#[derive(Debug)]
pub struct Batch {
    /// Step index within the stage.
    pub step: usize,
    /// (shape, view) per item.
    pub items: Vec<(usize, usize)>,
    /// `[B, 3, S, S]` preprocessed images (empty when the loader was told to skip images).
    pub images: Vec<f32>,
    /// GT per item.
    pub shapes: Vec<Arc<ShapeData>>,
}

/// Spawn the background loader for steps `start..end` of a plan. Batches arrive in order.
pub fn spawn_loader(shapes: Arc<Shapes>, plan: Plan, batch: usize, size: usize, start: usize, end: usize, with_images: bool) -> Receiver<Result<Batch>> {
    let (tx, rx) = sync_channel(3);
    std::thread::Builder::new()
        .name("tmnet-loader".into())
        .spawn(move || {
            let mut cur_epoch = usize::MAX;
            let mut perm = Vec::new();
            for step in start..end {
                let res = (|| -> Result<Batch> {
                    let mut items = Vec::with_capacity(batch);
                    let mut images = Vec::with_capacity(if with_images { batch * 3 * size * size } else { 0 });
                    let mut gts = Vec::with_capacity(batch);
                    for j in 0..batch {
                        let k = step * batch + j;
                        let e = k / plan.n;
                        if e != cur_epoch {
                            perm = plan.perm(e);
                            cur_epoch = e;
                        }
                        let (s, v) = plan.item(k, &perm);
                        items.push((s, v));
                        if with_images {
                            images.extend_from_slice(&shapes.image(s, v, size)?);
                        }
                        gts.push(shapes.get(s)?);
                    }
                    Ok(Batch { step, items, images, shapes: gts })
                })();
                let failed = res.is_err();
                if tx.send(res).is_err() || failed {
                    return;
                }
            }
        })
        .expect("spawning the loader thread");
    rx
}

// ---------------------------------------------------------------------------------------------
// Sources
// ---------------------------------------------------------------------------------------------

/// A procedural stand-in dataset for tests and smoke runs: tables/boxes made of cuboids,
/// point-splat renders (137x137 RGBA, black background).
#[derive(Debug, Clone)]
pub struct SyntheticSource {
    /// Number of shapes.
    pub n: usize,
    /// Views per shape.
    pub n_views: usize,
    /// Seed.
    pub seed: u64,
    /// GT points per shape.
    pub points: usize,
}

impl SyntheticSource {
    fn boxes(&self, i: usize) -> (String, Vec<Aabb>) {
        let mut rng = rand::rngs::SmallRng::seed_from_u64(mix(self.seed ^ (i as u64 + 1)));
        if i.is_multiple_of(2) {
            let (w, d) = (rng.random_range(0.25..0.45f32), rng.random_range(0.2..0.4f32));
            let h = rng.random_range(0.25..0.4f32);
            let t = 0.04;
            let l = 0.04;
            let mut b = vec![([-w, h - t, -d], [w, h, d])];
            for (sx, sz) in [(-1.0f32, -1.0f32), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
                let (cx, cz) = (sx * (w - l), sz * (d - l));
                b.push(([cx - l, -h, cz - l], [cx + l, h - t, cz + l]));
            }
            ("table".into(), b)
        } else {
            let e = [rng.random_range(0.15..0.45f32), rng.random_range(0.15..0.45f32), rng.random_range(0.15..0.45f32)];
            ("box".into(), vec![([-e[0], -e[1], -e[2]], e)])
        }
    }
}

impl Source for SyntheticSource {
    fn len(&self) -> usize {
        self.n
    }
    fn views(&self, _i: usize) -> usize {
        self.n_views
    }
    fn category(&self, i: usize) -> String {
        self.boxes(i).0
    }
    fn id(&self, i: usize) -> String {
        format!("synthetic-{i}")
    }
    fn load_shape(&self, i: usize) -> Result<PointsNormals> {
        let (_, boxes) = self.boxes(i);
        // Faces of all boxes with areas.
        #[allow(clippy::type_complexity)]
        let mut faces: Vec<([f32; 3], [f32; 3], [f32; 3], [f32; 3], f32)> = Vec::new(); // origin, u, v, normal, area
        for (lo, hi) in &boxes {
            let s = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
            for ax in 0..3 {
                let (a1, a2) = ((ax + 1) % 3, (ax + 2) % 3);
                for side in 0..2 {
                    let mut o = *lo;
                    o[ax] = if side == 0 { lo[ax] } else { hi[ax] };
                    let mut u = [0.0; 3];
                    u[a1] = s[a1];
                    let mut v = [0.0; 3];
                    v[a2] = s[a2];
                    let mut n = [0.0; 3];
                    n[ax] = if side == 0 { -1.0 } else { 1.0 };
                    faces.push((o, u, v, n, s[a1] * s[a2]));
                }
            }
        }
        let total: f32 = faces.iter().map(|f| f.4).sum();
        let mut rng = rand::rngs::SmallRng::seed_from_u64(mix(self.seed ^ 0xabc ^ i as u64));
        let mut pts = Vec::with_capacity(self.points);
        let mut nrm = Vec::with_capacity(self.points);
        for _ in 0..self.points {
            let mut pick = rng.random::<f32>() * total;
            let mut f = &faces[faces.len() - 1];
            for fc in &faces {
                if pick < fc.4 {
                    f = fc;
                    break;
                }
                pick -= fc.4;
            }
            let (a, b) = (rng.random::<f32>(), rng.random::<f32>());
            pts.push([f.0[0] + a * f.1[0] + b * f.2[0], f.0[1] + a * f.1[1] + b * f.2[1], f.0[2] + a * f.1[2] + b * f.2[2]]);
            nrm.push(f.3);
        }
        // Normalize: bbox centre at origin, diagonal 1.
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for p in &pts {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let c = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, (lo[2] + hi[2]) / 2.0];
        let diag = ((hi[0] - lo[0]).powi(2) + (hi[1] - lo[1]).powi(2) + (hi[2] - lo[2]).powi(2)).sqrt().max(1e-6);
        for p in &mut pts {
            for k in 0..3 {
                p[k] = (p[k] - c[k]) / diag;
            }
        }
        Ok((pts, nrm))
    }
    fn load_view(&self, i: usize, v: usize) -> Result<Rgba> {
        let (pts, nrm) = self.load_shape(i)?;
        let (w, h) = (137usize, 137usize);
        let az = (v as f32 / self.n_views.max(1) as f32) * std::f32::consts::TAU + 0.6;
        let el = 0.45f32;
        let (ca, sa, ce, se) = (az.cos(), az.sin(), el.cos(), el.sin());
        let mut data = vec![0u8; w * h * 4];
        let mut zbuf = vec![f32::INFINITY; w * h];
        let light = [0.4f32, 0.8, 0.45];
        for (p, n) in pts.iter().zip(&nrm) {
            // rotate about Y by az, then tilt by el.
            let x = ca * p[0] + sa * p[2];
            let z = -sa * p[0] + ca * p[2];
            let y = ce * p[1] - se * z;
            let z = se * p[1] + ce * z;
            let px = (w as f32 / 2.0 + x * 110.0) as i64;
            let py = (h as f32 / 2.0 - y * 110.0) as i64;
            let nx = ca * n[0] + sa * n[2];
            let nz0 = -sa * n[0] + ca * n[2];
            let ny = ce * n[1] - se * nz0;
            let nz = se * n[1] + ce * nz0;
            let shade = (0.25 + 0.75 * (nx * light[0] + ny * light[1] - nz * light[2]).abs()).min(1.0);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (qx, qy) = (px + dx, py + dy);
                    if qx < 0 || qy < 0 || qx >= w as i64 || qy >= h as i64 {
                        continue;
                    }
                    let o = qy as usize * w + qx as usize;
                    if z < zbuf[o] {
                        zbuf[o] = z;
                        let c = (shade * 230.0) as u8;
                        data[o * 4..o * 4 + 4].copy_from_slice(&[c, (c as f32 * 0.8) as u8, (c as f32 * 0.6) as u8, 255]);
                    }
                }
            }
        }
        Ok(Rgba { width: w, height: h, data })
    }
}
