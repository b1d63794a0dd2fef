//! Per-category evaluation of a checkpoint: the deform-only baseline (stage-1 mesh on the full
//! template) vs the full pipeline of the stages trained, both with the trainer's network in eval
//! mode (the same function as the core engine).

use std::collections::BTreeMap;

use anyhow::Result;
use serde::Serialize;

use crate::data::Shapes;
use crate::steps::Geo;
use crate::train::{load_model, open_source, RunDir};
use crate::EvalArgs;

/// Mean Chamfer of one category.
#[derive(Debug, Clone, Default, Serialize)]
pub struct CategoryResult {
    /// Shapes evaluated.
    pub n: usize,
    /// Deform-only baseline (stage 1, no pruning).
    pub cd_deform: f64,
    /// Full pipeline.
    pub cd_full: f64,
    /// Relative reduction `1 - full / deform`.
    pub reduction: f64,
    /// Stage-1 vertex Chamfer (2562 vertices vs as many GT points; the subnet-1 training loss).
    pub cd_vertex: f64,
}

fn select(src: &dyn crate::data::Source, per_category: usize) -> Vec<usize> {
    let mut count: BTreeMap<String, usize> = BTreeMap::new();
    let mut sel = Vec::new();
    for i in 0..src.len() {
        let k = count.entry(src.category(i)).or_insert(0);
        if per_category == 0 || *k < per_category {
            *k += 1;
            sel.push(i);
        }
    }
    sel
}

fn finish(res: &mut BTreeMap<String, CategoryResult>) {
    for e in res.values_mut() {
        e.cd_deform /= e.n.max(1) as f64;
        e.cd_full /= e.n.max(1) as f64;
        e.reduction = 1.0 - e.cd_full / e.cd_deform;
        e.cd_vertex /= e.n.max(1) as f64;
    }
}

/// Evaluate an exported weights file with the core engine (what ships): deform-only
/// (`prune: false`) vs the full pipeline, view 0 of every selected shape.
pub fn evaluate_core(run: &RunDir, weights: &std::path::Path, split: &str, per_category: usize, points: usize, tau: Option<[f32; 2]>) -> Result<BTreeMap<String, CategoryResult>> {
    let cfg = run.read_config()?;
    let bytes = std::fs::read(weights)?;
    let w = tmnet_lite::Weights::from_bytes(&bytes).map_err(|e| anyhow::anyhow!("{e}"))?;
    let engine = tmnet_lite::engine::Engine::new(w, tmnet_lite::engine::EngineOptions::default()).map_err(|e| anyhow::anyhow!("{e}"))?;
    let src = open_source(&cfg, split)?;
    let shapes = Shapes::new(src.clone());
    let mut res: BTreeMap<String, CategoryResult> = BTreeMap::new();
    let points_in = cfg.input == crate::config::InputKind::Points;
    for i in select(src.as_ref(), per_category) {
        let base = tmnet_lite::pipeline::ReconstructOptions { prune: false, tau, ..Default::default() };
        let full = tmnet_lite::pipeline::ReconstructOptions { tau, ..Default::default() };
        let gt = shapes.get(i)?;
        let (a, b) = if points_in {
            let cloud = crate::steps::fixed_cloud(&gt, cfg.input_points, cfg.seed, i);
            (engine.reconstruct_points(&cloud, &base), engine.reconstruct_points(&cloud, &full))
        } else {
            let img = src.load_view(i, 0)?;
            let view = tmnet_lite::preprocess::ImageView::rgba(&img.data, img.width, img.height);
            (engine.reconstruct(&view, &base), engine.reconstruct(&view, &full))
        };
        let a = a.map_err(|e| anyhow::anyhow!("{e}"))?;
        let b = b.map_err(|e| anyhow::anyhow!("{e}"))?;
        let seed = 0xc0ffee ^ i as u64;
        let d = crate::infer::mesh_chamfer(&a.mesh.positions, &a.mesh.faces, &gt, points, seed) as f64;
        let f = crate::infer::mesh_chamfer(&b.mesh.positions, &b.mesh.faces, &gt, points, seed) as f64;
        for key in [src.category(i), "all".to_string()] {
            let e = res.entry(key).or_default();
            e.n += 1;
            e.cd_deform += d;
            e.cd_full += f;
        }
    }
    finish(&mut res);
    Ok(res)
}

/// Evaluate `split`; returns per-category results (and an `all` entry).
pub fn evaluate(run: &RunDir, split: &str, per_category: usize, points: usize, tau: Option<[f32; 2]>, oracle: bool, stages: Option<usize>) -> Result<(BTreeMap<String, CategoryResult>, usize, usize)> {
    let mut cfg = run.read_config()?;
    if let Some(t) = tau {
        cfg.tau = t;
    }
    let dev = burn::tensor::Device::flex();
    let (model, state, _) = load_model(run, &cfg, &dev)?;
    let model = burn::module::Module::valid(&model);
    let src = open_source(&cfg, split)?;
    let shapes = Shapes::new(src.clone());
    let geo = Geo::new(cfg.template);
    let stages = stages.unwrap_or(state.stages_trained).clamp(1, 3);
    let sel = select(src.as_ref(), per_category);
    let mut res: BTreeMap<String, CategoryResult> = BTreeMap::new();
    for chunk in sel.chunks(8) {
        let input = crate::infer::Input::for_shapes(&shapes, chunk, &cfg)?;
        let gts = if oracle { Some(chunk.iter().map(|&i| shapes.get(i)).collect::<Result<Vec<_>>>()?) } else { None };
        let rec = crate::infer::reconstruct(&model, &input, &geo, stages, cfg.tau, cfg.prune_samples, cfg.seed ^ 0xe7a1, &dev, gts.as_deref());
        for (&i, r) in chunk.iter().zip(&rec) {
            let gt = shapes.get(i)?;
            let seed = 0xc0ffee ^ i as u64;
            let d = crate::infer::mesh_chamfer(&r.v1, &geo.f, &gt, points, seed) as f64;
            let (v, f) = match stages {
                1 => (&r.v1, &geo.f),
                2 => (&r.v2, &r.f1),
                _ => (&r.v3, &r.f2),
            };
            let full = crate::infer::mesh_chamfer(v, f, &gt, points, seed) as f64;
            let sub = crate::geom::subset(gt.points.len(), r.v1.len(), &mut <rand::rngs::SmallRng as rand::SeedableRng>::seed_from_u64(seed));
            let g: Vec<[f32; 3]> = sub.iter().map(|&k| gt.points[k as usize]).collect();
            let cv = tmnet_lite::geometry::chamfer(&r.v1, &g).cd;
            for key in [src.category(i), "all".to_string()] {
                let e = res.entry(key).or_default();
                e.n += 1;
                e.cd_deform += d;
                e.cd_full += full;
                e.cd_vertex += cv;
            }
        }
    }
    finish(&mut res);
    Ok((res, stages, state.global_step))
}

/// `train eval`.
pub fn run_eval(a: &EvalArgs) -> Result<()> {
    let run = RunDir(a.run_dir.clone());
    let tau = match a.tau.as_slice() {
        [] => None,
        [x, y] => Some([*x, *y]),
        _ => anyhow::bail!("--tau needs two values"),
    };
    let (res, stages, steps) = match &a.weights {
        Some(w) => {
            anyhow::ensure!(!a.oracle, "--oracle evaluates the checkpoint, not an exported weights file (drop --weights)");
            let r = evaluate_core(&run, w, &a.split, a.per_category, a.points, tau)?;
            println!("core engine on {}", w.display());
            (r, 0, 0)
        }
        None => evaluate(&run, &a.split, a.per_category, a.points, tau, a.oracle, a.stages)?,
    };
    if a.oracle {
        println!("oracle: pruning on each sample's true distance to the GT points (not the estimators)");
    }
    println!("split {} | checkpoint step {} | stages {} | Chamfer (squared, mean+mean, {} pts) x1000", a.split, steps, stages, a.points);
    println!("{:<12} {:>5} {:>12} {:>12} {:>10} {:>12}", "category", "n", "deform-only", "full", "reduction", "vertex-CD");
    for (k, e) in &res {
        println!("{:<12} {:>5} {:>12.4} {:>12.4} {:>9.1}% {:>12.4}", k, e.n, e.cd_deform * 1000.0, e.cd_full * 1000.0, e.reduction * 100.0, e.cd_vertex * 1000.0);
    }
    if let Some(p) = &a.json {
        #[derive(Serialize)]
        struct Out<'a> {
            split: &'a str,
            step: usize,
            stages: usize,
            points: usize,
            categories: &'a BTreeMap<String, CategoryResult>,
        }
        std::fs::write(p, serde_json::to_string_pretty(&Out { split: &a.split, step: steps, stages, points: a.points, categories: &res })?)?;
    }
    Ok(())
}
