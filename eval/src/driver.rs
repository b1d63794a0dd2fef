//! Evaluation driver: per-shape metrics with fixed seeds, aggregated per column (ablation) and category,
//! rendered as Markdown tables or JSON.
//!
//! Conventions: `a` = prediction (points sampled on the predicted mesh, optionally ICP-aligned), `b` =
//! ground-truth points. Seeds depend on `(config.seed, category, id)` but **not on the column**, so all
//! columns of one shape see the same random streams (paired comparison). Means: `class_mean` is the mean
//! of the per-category means (the paper's "mean" row), `instance_mean` the mean over all shapes. Shapes
//! that fail (empty mesh after pruning, missing ground truth) are counted in `failed` and left out of
//! the means.

use std::collections::HashMap;
use std::time::Instant;

use serde::{Deserialize, Serialize};
use tmnet_lite::geometry::bounding_box;

use crate::chamfer::{fscore_from_sq_dists, nn_sq_dists_both, Chamfer, FScore};
use crate::emd::{emd_assignment, EmdOptions};
use crate::icp::{apply, icp, IcpOptions, Rigid};
use crate::rng::{fnv1a, mix};
use crate::sample::{subsample, try_sample_mesh};

/// One predicted mesh to evaluate.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct EvalItem {
    /// Category name or synset (grouping key of the tables).
    pub category: String,
    /// Shape id (ground-truth key).
    pub id: String,
    /// Column (method / ablation), e.g. "baseline (deform only)", "+ topology modification".
    pub column: String,
    /// Vertex positions.
    pub positions: Vec<[f32; 3]>,
    /// Triangles (indices into `positions`); only these faces are sampled.
    pub faces: Vec<[u32; 3]>,
}

/// Ground-truth point clouds, keyed by `"category/id"` or by `id` (looked up in that order).
pub type GroundTruth = HashMap<String, Vec<[f32; 3]>>;

/// What to compute and how.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalConfig {
    /// Name printed in reports ("paper", "readme", or your own).
    pub protocol: String,
    /// Points sampled on each predicted mesh.
    pub num_points: usize,
    /// Subsample the ground truth to this many points (None: use all given points).
    pub gt_points: Option<usize>,
    /// Master seed.
    pub seed: u64,
    /// Compute the Chamfer distance.
    pub chamfer: bool,
    /// Compute the EMD (mean per-point L2 of the optimal matching).
    pub emd: bool,
    /// EMD on random subsets of this size of both sides (None: `min(|pred|, |gt|)`).
    pub emd_points: Option<usize>,
    /// Auction options.
    pub emd_options: EmdOptions,
    /// F-score thresholds (empty: no F-score).
    pub fscore_thresholds: Vec<f64>,
    /// Thresholds are on squared distance (the README's 0.002) rather than distance.
    pub fscore_squared: bool,
    /// Align the prediction to the ground truth with rigid ICP first (the paper's protocol).
    pub icp: Option<IcpOptions>,
    /// Normalise the prediction and the ground truth, each by its own axis-aligned bounding box,
    /// to centre 0 and diagonal 1 before ICP and every metric (the literature's F-score protocol,
    /// where thresholds are fractions of the diagonal).
    #[serde(default)]
    pub normalize: bool,
    /// Evaluate shapes in parallel (needs the `parallel` feature).
    pub parallel: bool,
    /// Keep per-shape results in the report.
    pub keep_per_shape: bool,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self::paper()
    }
}

impl EvalConfig {
    /// The paper's protocol (Sec. 4): 10 000 points sampled on the mesh, all ground-truth points (the
    /// paper's GT has 10 000), ICP alignment, CD and EMD; F-score at the README threshold as a bonus.
    pub fn paper() -> Self {
        Self {
            protocol: "paper".into(),
            num_points: 10_000,
            gt_points: None,
            seed: 0x7E57_5EED_0000_0001,
            chamfer: true,
            emd: true,
            emd_points: None,
            emd_options: EmdOptions::default(),
            fscore_thresholds: vec![0.002],
            fscore_squared: true,
            icp: Some(IcpOptions::default()),
            normalize: false,
            parallel: true,
            keep_per_shape: true,
        }
    }

    /// The literature's protocol (Pixel2Mesh / Mesh R-CNN style): both shapes normalised to bounding
    /// box centre 0 and diagonal 1, 10 000 points sampled on the mesh, 10 000 ground-truth points,
    /// no ICP, CD and F-score at 1 % and 2 % of the diagonal (plain distance); no EMD.
    pub fn bbox() -> Self {
        Self {
            protocol: "bbox".into(),
            num_points: 10_000,
            gt_points: Some(10_000),
            emd: false,
            fscore_thresholds: vec![0.01, 0.02],
            fscore_squared: false,
            icp: None,
            normalize: true,
            ..Self::paper()
        }
    }

    /// [`EvalConfig::bbox`] with rigid ICP alignment after the normalisation.
    pub fn bbox_icp() -> Self {
        Self { protocol: "bbox-icp".into(), icp: Some(IcpOptions::default()), ..Self::bbox() }
    }

    /// The authors' README protocol: 2048 ground-truth points and 2048 points sampled on the mesh, no
    /// ICP, CD x1000, EMD x100, F-score at 0.002 on squared distance.
    pub fn readme() -> Self {
        Self { protocol: "readme".into(), num_points: 2048, gt_points: Some(2048), icp: None, ..Self::paper() }
    }
}

/// Move and scale `points` in place so that their axis-aligned bounding box has centre 0 and
/// diagonal 1 (unchanged when the box is a single point or the input is empty).
pub fn normalize_bbox(points: &mut [[f32; 3]]) {
    let (lo, hi) = bounding_box(points.iter());
    let c: [f64; 3] = core::array::from_fn(|k| 0.5 * (lo[k] as f64 + hi[k] as f64));
    let d = (0..3).map(|k| (hi[k] as f64 - lo[k] as f64).powi(2)).sum::<f64>().sqrt();
    if !d.is_finite() || d <= 0.0 {
        return;
    }
    for p in points.iter_mut() {
        for k in 0..3 {
            p[k] = ((p[k] as f64 - c[k]) / d) as f32;
        }
    }
}

/// Metrics of one shape in one column.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShapeResult {
    pub category: String,
    pub id: String,
    pub column: String,
    /// Points sampled on the prediction.
    pub pred_points: usize,
    /// Ground-truth points used.
    pub gt_points: usize,
    /// Chamfer (`a_to_b` = prediction -> GT).
    #[serde(with = "crate::chamfer::opt_serde", default)]
    pub chamfer: Option<Chamfer>,
    /// EMD (mean per-point L2).
    pub emd: Option<f64>,
    /// Certified bound on `emd - exact`.
    pub emd_gap_bound: Option<f64>,
    /// One entry per configured threshold.
    pub fscore: Vec<FScore>,
    /// The ICP motion applied to the prediction, when ICP ran.
    pub icp: Option<Rigid>,
    /// Why the shape could not be evaluated (then all metrics are absent).
    pub error: Option<String>,
    /// Wall time for this shape.
    pub seconds: f64,
}

impl ShapeResult {
    fn failed(category: &str, id: &str, column: &str, error: String) -> Self {
        Self {
            category: category.into(),
            id: id.into(),
            column: column.into(),
            pred_points: 0,
            gt_points: 0,
            chamfer: None,
            emd: None,
            emd_gap_bound: None,
            fscore: Vec::new(),
            icp: None,
            error: Some(error),
            seconds: 0.0,
        }
    }
}

/// Passed to the progress callback after each shape.
#[derive(Debug)]
pub struct Progress<'a> {
    /// Shapes finished so far (including this one).
    pub done: usize,
    /// Shapes in the run.
    pub total: usize,
    /// The result just computed.
    pub result: &'a ShapeResult,
}

/// Runs the configured metrics.
#[derive(Clone, Debug, Default)]
pub struct Evaluator {
    pub config: EvalConfig,
}

impl Evaluator {
    pub fn new(config: EvalConfig) -> Self {
        Self { config }
    }

    /// Seed of one shape (independent of the column).
    pub fn shape_seed(&self, category: &str, id: &str) -> u64 {
        mix(mix(self.config.seed, fnv1a(category)), fnv1a(id))
    }

    /// Evaluates one predicted mesh against its ground-truth points.
    pub fn evaluate_item(&self, item: &EvalItem, gt: &[[f32; 3]]) -> ShapeResult {
        let t0 = Instant::now();
        let seed = self.shape_seed(&item.category, &item.id);
        let mut r = match try_sample_mesh(&item.positions, &item.faces, self.config.num_points, mix(seed, 1)) {
            Ok(pred) => self.evaluate_points(&item.category, &item.id, &item.column, &pred, gt),
            Err(e) => ShapeResult::failed(&item.category, &item.id, &item.column, format!("sampling: {e}")),
        };
        r.seconds = t0.elapsed().as_secs_f64();
        r
    }

    /// Evaluates an already sampled prediction (e.g. a point-cloud method) against ground truth.
    pub fn evaluate_points(
        &self,
        category: &str,
        id: &str,
        column: &str,
        pred: &[[f32; 3]],
        gt: &[[f32; 3]],
    ) -> ShapeResult {
        let t0 = Instant::now();
        let c = &self.config;
        if pred.is_empty() {
            return ShapeResult::failed(category, id, column, "empty prediction".into());
        }
        if gt.is_empty() {
            return ShapeResult::failed(category, id, column, "empty ground truth".into());
        }
        let seed = self.shape_seed(category, id);
        let mut gt_pts: Vec<[f32; 3]> = match c.gt_points {
            Some(m) => subsample(gt, m, mix(seed, 2)),
            None => gt.to_vec(),
        };
        let normalized;
        let pred = if c.normalize {
            normalize_bbox(&mut gt_pts);
            let mut p = pred.to_vec();
            normalize_bbox(&mut p);
            normalized = p;
            &normalized[..]
        } else {
            pred
        };
        let (pred_pts, rigid) = match &c.icp {
            Some(o) => {
                let rig = icp(pred, &gt_pts, o);
                (apply(&rig, pred), Some(rig))
            }
            None => (pred.to_vec(), None),
        };
        let mut out = ShapeResult {
            category: category.into(),
            id: id.into(),
            column: column.into(),
            pred_points: pred_pts.len(),
            gt_points: gt_pts.len(),
            chamfer: None,
            emd: None,
            emd_gap_bound: None,
            fscore: Vec::new(),
            icp: rigid,
            error: None,
            seconds: 0.0,
        };
        if c.chamfer || !c.fscore_thresholds.is_empty() {
            let (ab, ba) = nn_sq_dists_both(&pred_pts, &gt_pts);
            if c.chamfer {
                out.chamfer = Some(Chamfer::from_sq_dists(&ab, &ba));
            }
            out.fscore = fscore_from_sq_dists(&ab, &ba, &c.fscore_thresholds, c.fscore_squared);
        }
        if c.emd {
            let m = c.emd_points.unwrap_or(usize::MAX).min(pred_pts.len()).min(gt_pts.len());
            let pa = subsample(&pred_pts, m, mix(seed, 3));
            let pb = subsample(&gt_pts, m, mix(seed, 4));
            match emd_assignment(&pa, &pb, &c.emd_options) {
                Ok(e) => {
                    out.emd = Some(e.mean);
                    out.emd_gap_bound = Some(e.gap_bound);
                }
                Err(e) => out.error = Some(format!("emd: {e}")),
            }
        }
        out.seconds = t0.elapsed().as_secs_f64();
        out
    }

    /// Evaluates all items (in parallel when configured) and aggregates them. `progress` is called once
    /// per finished shape, possibly from worker threads.
    pub fn evaluate(
        &self,
        items: &[EvalItem],
        gt: &GroundTruth,
        progress: &(dyn Fn(&Progress<'_>) + Sync),
    ) -> EvalReport {
        let t0 = Instant::now();
        let total = items.len();
        let done = std::sync::atomic::AtomicUsize::new(0);
        let run = |item: &EvalItem| {
            let key = format!("{}/{}", item.category, item.id);
            let r = match gt.get(&key).or_else(|| gt.get(&item.id)) {
                Some(g) => self.evaluate_item(item, g),
                None => ShapeResult::failed(&item.category, &item.id, &item.column, "no ground truth".into()),
            };
            let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress(&Progress { done: d, total, result: &r });
            r
        };
        #[cfg(feature = "parallel")]
        let results: Vec<ShapeResult> = if self.config.parallel {
            use rayon::prelude::*;
            items.par_iter().map(run).collect()
        } else {
            items.iter().map(run).collect()
        };
        #[cfg(not(feature = "parallel"))]
        let results: Vec<ShapeResult> = items.iter().map(run).collect();
        let mut b = ReportBuilder::new(self.config.clone());
        for r in results {
            b.push(r);
        }
        let mut rep = b.finish();
        rep.seconds = t0.elapsed().as_secs_f64();
        rep
    }
}

/// Means of the metrics over a group of shapes.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MetricSummary {
    /// Shapes with metrics.
    pub count: usize,
    /// Shapes that failed (not in the means).
    pub failed: usize,
    pub cd: Option<f64>,
    /// Prediction -> GT.
    pub a_to_b: Option<f64>,
    /// GT -> prediction.
    pub b_to_a: Option<f64>,
    pub emd: Option<f64>,
    /// Thresholds of the F-score columns.
    pub fscore_thresholds: Vec<f64>,
    /// Mean per-shape F-score for each threshold.
    pub fscore: Vec<f64>,
    pub precision: Vec<f64>,
    pub recall: Vec<f64>,
}

/// One category row of a column.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CategorySummary {
    pub category: String,
    #[serde(flatten)]
    pub summary: MetricSummary,
}

/// All rows of one column (method / ablation).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ColumnSummary {
    pub column: String,
    pub categories: Vec<CategorySummary>,
    /// Mean of the category means (the paper's "mean" row).
    pub class_mean: MetricSummary,
    /// Mean over all shapes.
    pub instance_mean: MetricSummary,
}

/// Display multipliers (raw values are stored unscaled).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DisplayScale {
    pub cd: f64,
    pub emd: f64,
    pub fscore: f64,
}

impl Default for DisplayScale {
    fn default() -> Self {
        Self { cd: 1000.0, emd: 100.0, fscore: 100.0 }
    }
}

/// The aggregated evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    pub config: EvalConfig,
    pub display_scale: DisplayScale,
    /// Columns in first-seen order.
    pub columns: Vec<ColumnSummary>,
    /// Per-shape results (empty unless `config.keep_per_shape`).
    pub shapes: Vec<ShapeResult>,
    /// Wall time of [`Evaluator::evaluate`] (0 when built by hand).
    pub seconds: f64,
}

/// Streaming aggregation: push results one at a time (e.g. from a CLI loop that generates meshes
/// lazily), then [`ReportBuilder::finish`].
#[derive(Clone, Debug)]
pub struct ReportBuilder {
    config: EvalConfig,
    results: Vec<ShapeResult>,
}

impl ReportBuilder {
    pub fn new(config: EvalConfig) -> Self {
        Self { config, results: Vec::new() }
    }

    pub fn push(&mut self, r: ShapeResult) {
        self.results.push(r);
    }

    pub fn finish(self) -> EvalReport {
        let thresholds = self.config.fscore_thresholds.clone();
        let mut columns: Vec<String> = Vec::new();
        let mut cats: Vec<String> = Vec::new();
        for r in &self.results {
            if !columns.contains(&r.column) {
                columns.push(r.column.clone());
            }
            if !cats.contains(&r.category) {
                cats.push(r.category.clone());
            }
        }
        let cols = columns
            .iter()
            .map(|col| {
                let in_col: Vec<&ShapeResult> = self.results.iter().filter(|r| &r.column == col).collect();
                let categories: Vec<CategorySummary> = cats
                    .iter()
                    .filter_map(|cat| {
                        let rs: Vec<&ShapeResult> = in_col.iter().copied().filter(|r| &r.category == cat).collect();
                        (!rs.is_empty())
                            .then(|| CategorySummary { category: cat.clone(), summary: summarize(&rs, &thresholds) })
                    })
                    .collect();
                let class_mean = class_mean(&categories, &thresholds);
                let instance_mean = summarize(&in_col, &thresholds);
                ColumnSummary { column: col.clone(), categories, class_mean, instance_mean }
            })
            .collect();
        let shapes = if self.config.keep_per_shape { self.results } else { Vec::new() };
        EvalReport { config: self.config, display_scale: DisplayScale::default(), columns: cols, shapes, seconds: 0.0 }
    }
}

fn mean_of(it: impl Iterator<Item = f64>) -> Option<f64> {
    let (mut s, mut n) = (0.0, 0usize);
    for x in it {
        s += x;
        n += 1;
    }
    (n > 0).then(|| s / n as f64)
}

fn summarize(rs: &[&ShapeResult], thresholds: &[f64]) -> MetricSummary {
    let ok: Vec<&&ShapeResult> = rs.iter().filter(|r| r.error.is_none()).collect();
    let nt = thresholds.len();
    let fs =
        |k: usize, g: fn(&FScore) -> f64| mean_of(ok.iter().filter_map(|r| r.fscore.get(k).map(g))).unwrap_or(f64::NAN);
    MetricSummary {
        count: ok.len(),
        failed: rs.len() - ok.len(),
        cd: mean_of(ok.iter().filter_map(|r| r.chamfer.map(|c| c.cd))),
        a_to_b: mean_of(ok.iter().filter_map(|r| r.chamfer.map(|c| c.a_to_b))),
        b_to_a: mean_of(ok.iter().filter_map(|r| r.chamfer.map(|c| c.b_to_a))),
        emd: mean_of(ok.iter().filter_map(|r| r.emd)),
        fscore_thresholds: thresholds.to_vec(),
        fscore: (0..nt).map(|k| fs(k, |f| f.f)).collect(),
        precision: (0..nt).map(|k| fs(k, |f| f.precision)).collect(),
        recall: (0..nt).map(|k| fs(k, |f| f.recall)).collect(),
    }
}

fn class_mean(cats: &[CategorySummary], thresholds: &[f64]) -> MetricSummary {
    let with = |g: fn(&MetricSummary) -> Option<f64>| mean_of(cats.iter().filter_map(|c| g(&c.summary)));
    let vec_mean = |g: fn(&MetricSummary) -> &Vec<f64>| {
        (0..thresholds.len())
            .map(|k| {
                mean_of(cats.iter().filter(|c| c.summary.count > 0).filter_map(|c| g(&c.summary).get(k).copied()))
                    .unwrap_or(f64::NAN)
            })
            .collect()
    };
    MetricSummary {
        count: cats.iter().map(|c| c.summary.count).sum(),
        failed: cats.iter().map(|c| c.summary.failed).sum(),
        cd: with(|s| s.cd),
        a_to_b: with(|s| s.a_to_b),
        b_to_a: with(|s| s.b_to_a),
        emd: with(|s| s.emd),
        fscore_thresholds: thresholds.to_vec(),
        fscore: vec_mean(|s| &s.fscore),
        precision: vec_mean(|s| &s.precision),
        recall: vec_mean(|s| &s.recall),
    }
}

impl EvalReport {
    /// Pretty JSON (raw, unscaled values; NaN becomes `null`).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("report serializes")
    }

    /// Markdown: one table per metric, rows = categories + class mean + instance mean, columns = the
    /// report's columns; values scaled by [`DisplayScale`], 3 decimals.
    pub fn to_markdown(&self) -> String {
        use std::fmt::Write;
        let s = &self.display_scale;
        let c = &self.config;
        let mut out = String::new();
        let icp = match (c.icp.is_some(), c.normalize) {
            (true, true) => "both normalised to bounding-box centre 0 / diagonal 1, then ICP-aligned",
            (true, false) => "ICP-aligned",
            (false, true) => "both normalised to bounding-box centre 0 / diagonal 1, no ICP",
            (false, false) => "no ICP",
        };
        let gt = c.gt_points.map_or("all GT points".to_string(), |g| format!("{g} GT points"));
        let _ = writeln!(
            out,
            "Protocol `{}`: {} points sampled per predicted mesh, {}, {}, seed {:#x}.\n",
            c.protocol, c.num_points, gt, icp, c.seed
        );
        type Get = Box<dyn Fn(&MetricSummary) -> Option<f64>>;
        let mut tables: Vec<(String, Get, f64)> = Vec::new();
        if c.chamfer {
            tables.push((format!("CD (x{})", s.cd), Box::new(|m| m.cd), s.cd));
            tables.push((format!("Prediction -> GT (x{})", s.cd), Box::new(|m| m.a_to_b), s.cd));
            tables.push((format!("GT -> prediction (x{})", s.cd), Box::new(|m| m.b_to_a), s.cd));
        }
        if c.emd {
            tables.push((format!("EMD (x{})", s.emd), Box::new(|m| m.emd), s.emd));
        }
        for (k, t) in c.fscore_thresholds.iter().enumerate() {
            let unit = if c.fscore_squared { "squared distance" } else { "distance" };
            tables.push((
                format!("F-score @ {t} on {unit} (x{})", s.fscore),
                Box::new(move |m| m.fscore.get(k).copied().filter(|x| x.is_finite())),
                s.fscore,
            ));
        }
        let mut cats: Vec<String> = Vec::new();
        for col in &self.columns {
            for cs in &col.categories {
                if !cats.contains(&cs.category) {
                    cats.push(cs.category.clone());
                }
            }
        }
        let fmt = |v: Option<f64>, scale: f64| {
            v.filter(|x| x.is_finite()).map_or("–".to_string(), |x| format!("{:.3}", x * scale))
        };
        for (title, get, scale) in &tables {
            let _ = writeln!(out, "### {title}\n");
            let _ = write!(out, "| category |");
            for col in &self.columns {
                let _ = write!(out, " {} |", col.column);
            }
            let _ = write!(out, "\n|---|");
            for _ in &self.columns {
                let _ = write!(out, "---:|");
            }
            out.push('\n');
            for cat in &cats {
                let n = self
                    .columns
                    .iter()
                    .filter_map(|col| col.categories.iter().find(|x| &x.category == cat))
                    .map(|x| x.summary.count)
                    .max()
                    .unwrap_or(0);
                let _ = write!(out, "| {cat} (n={n}) |");
                for col in &self.columns {
                    let v = col.categories.iter().find(|x| &x.category == cat).and_then(|x| get(&x.summary));
                    let _ = write!(out, " {} |", fmt(v, *scale));
                }
                out.push('\n');
            }
            let _ = write!(out, "| **mean (class)** |");
            for col in &self.columns {
                let _ = write!(out, " **{}** |", fmt(get(&col.class_mean), *scale));
            }
            let _ = write!(out, "\n| mean (instance) |");
            for col in &self.columns {
                let _ = write!(out, " {} |", fmt(get(&col.instance_mean), *scale));
            }
            out.push_str("\n\n");
        }
        let failed: Vec<String> = self
            .columns
            .iter()
            .filter(|c| c.instance_mean.failed > 0)
            .map(|c| format!("{}: {}", c.column, c.instance_mean.failed))
            .collect();
        if !failed.is_empty() {
            let _ = writeln!(out, "Failed shapes (left out of the means): {}.\n", failed.join(", "));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube(scale: f32, dx: f32) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        let mut p = Vec::new();
        for i in 0..8u32 {
            p.push([(i & 1) as f32 * scale + dx, ((i >> 1) & 1) as f32 * scale, ((i >> 2) & 1) as f32 * scale]);
        }
        let f = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        (p, f)
    }

    #[test]
    fn report_columns_and_means() {
        let (gp, gf) = cube(1.0, 0.0);
        let mut gt = GroundTruth::new();
        gt.insert("a1".into(), crate::sample_mesh(&gp, &gf, 3000, 5));
        gt.insert("chair/c1".into(), crate::sample_mesh(&gp, &gf, 3000, 6));
        let mut items = Vec::new();
        for (col, s) in [("baseline", 0.8f32), ("+ topology modification", 1.0)] {
            for (cat, id) in [("plane", "a1"), ("chair", "c1")] {
                let (p, f) = cube(s, 0.0);
                items.push(EvalItem {
                    category: cat.into(),
                    id: id.into(),
                    column: col.into(),
                    positions: p,
                    faces: f,
                });
            }
        }
        items.push(EvalItem {
            category: "chair".into(),
            id: "c2".into(),
            column: "baseline".into(),
            ..Default::default()
        });
        let cfg = EvalConfig {
            num_points: 1000,
            icp: None,
            emd_points: Some(500),
            fscore_thresholds: vec![0.002, 0.01],
            ..EvalConfig::paper()
        };
        let calls = std::sync::atomic::AtomicUsize::new(0);
        let rep = Evaluator::new(cfg).evaluate(&items, &gt, &|p| {
            assert!(p.done <= p.total);
            calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        });
        assert_eq!(calls.into_inner(), 5);
        assert_eq!(rep.columns.len(), 2);
        let base = &rep.columns[0];
        let topo = &rep.columns[1];
        assert_eq!(base.column, "baseline");
        assert_eq!(base.instance_mean.failed, 1);
        assert!(base.class_mean.cd.unwrap() > 5.0 * topo.class_mean.cd.unwrap());
        assert!(base.class_mean.emd.unwrap() > topo.class_mean.emd.unwrap());
        // 1000 samples on a cube of area 6 are ~0.08 apart: most points are within 0.1 (squared 0.01).
        assert!(topo.class_mean.fscore[1] > 0.95, "{:?}", topo.class_mean.fscore);
        assert!(topo.class_mean.fscore[1] > base.class_mean.fscore[1]);
        // Deterministic.
        let again = Evaluator::new(rep.config.clone()).evaluate(&items, &gt, &|_| {});
        assert_eq!(again.columns, rep.columns);
        let md = rep.to_markdown();
        assert!(md.contains("| category | baseline | + topology modification |"), "{md}");
        assert!(md.contains("**mean (class)**"));
        assert!(md.contains("Failed shapes"));
        let json: serde_json::Value = serde_json::from_str(&rep.to_json()).unwrap();
        assert_eq!(json["columns"][1]["column"], "+ topology modification");
    }

    #[test]
    fn icp_undoes_a_shift() {
        let (gp, gf) = cube(1.0, 0.0);
        let gt = crate::sample_mesh(&gp, &gf, 4000, 1);
        let (p, f) = cube(1.0, 0.05);
        let item = EvalItem { category: "x".into(), id: "y".into(), column: "c".into(), positions: p, faces: f };
        let no_icp = Evaluator::new(EvalConfig { num_points: 4000, icp: None, emd: false, ..EvalConfig::paper() });
        let with_icp = Evaluator::new(EvalConfig { num_points: 4000, emd: false, ..EvalConfig::paper() });
        let a = no_icp.evaluate_item(&item, &gt).chamfer.unwrap().cd;
        let r = with_icp.evaluate_item(&item, &gt);
        assert!(r.chamfer.unwrap().cd < 0.5 * a, "{} vs {a}", r.chamfer.unwrap().cd);
        assert!((r.icp.unwrap().t[0] + 0.05).abs() < 0.01);
    }

    #[test]
    fn bbox_protocol_ignores_scale_and_offset_and_reports_diagonal_fscores() {
        let (gp, gf) = cube(1.0, 0.0);
        let gt = crate::sample_mesh(&gp, &gf, 10_000, 1);
        // The same cube, twice as large and moved: only the normalisation can make it match.
        let (p, f) = cube(1.0, 0.0);
        let p: Vec<[f32; 3]> = p.iter().map(|v| [2.0 * v[0] + 0.3, 2.0 * v[1] - 0.1, 2.0 * v[2]]).collect();
        let item = EvalItem { category: "x".into(), id: "y".into(), column: "c".into(), positions: p, faces: f };
        let bbox = Evaluator::new(EvalConfig::bbox());
        assert_eq!(bbox.config.fscore_thresholds, vec![0.01, 0.02]);
        assert!(!bbox.config.fscore_squared && bbox.config.icp.is_none() && !bbox.config.emd);
        let r = bbox.evaluate_item(&item, &gt);
        let raw = Evaluator::new(EvalConfig { normalize: false, ..EvalConfig::bbox() }).evaluate_item(&item, &gt);
        assert!(r.chamfer.unwrap().cd < 3e-4, "{:?}", r.chamfer);
        assert!(raw.chamfer.unwrap().cd > 100.0 * r.chamfer.unwrap().cd);
        // 10 000 points on a cube of diagonal 1 (area 2): spacing ~0.014, so most points are within 2 %.
        assert!(r.fscore[1].f > 0.95, "{:?}", r.fscore);
        assert!(r.fscore[0].f < r.fscore[1].f);
        assert!(raw.fscore[1].f < 0.2, "{:?}", raw.fscore);
    }

    #[test]
    fn normalize_bbox_centres_and_scales_to_unit_diagonal() {
        let mut p = vec![[1.0f32, 2.0, 3.0], [3.0, 6.0, 7.0], [2.0, 4.0, 5.0]];
        normalize_bbox(&mut p);
        let d = ((p[1][0] - p[0][0]).powi(2) + (p[1][1] - p[0][1]).powi(2) + (p[1][2] - p[0][2]).powi(2)).sqrt();
        assert!((d - 1.0).abs() < 1e-6);
        assert!(p[2].iter().all(|x| x.abs() < 1e-6));
        let mut single = vec![[5.0f32, 5.0, 5.0]];
        normalize_bbox(&mut single);
        assert_eq!(single, vec![[5.0, 5.0, 5.0]]);
        normalize_bbox(&mut []);
    }
}
