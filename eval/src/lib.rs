//! Evaluation metrics for tmnet-lite (TMNet, Pan et al., ICCV 2019).
//!
//! * [`chamfer()`] — CD as the authors define it: mean squared NN distance in each direction, summed
//!   (`x1000` for display only). Exact, kd-tree based ([`KdTree`]), parallel over queries; the core's
//!   `tmnet_lite::geometry`, so the trainer and the tools measure with the same function.
//! * [`emd()`] — mean per-point L2 of a near-optimal one-to-one matching (auction with epsilon scaling,
//!   certified gap bound; `x100` for display).
//! * [`fscore()`] — precision/recall/F at thresholds on distance or squared distance (the README's 0.002
//!   is on squared distance).
//! * [`icp()`] — point-to-point rigid ICP (the paper aligns predictions to GT before CD/EMD).
//! * [`sample_mesh()`] — seeded area-uniform surface samples (the core's sampler, `docs/sampling.md`).
//! * [`Evaluator`] — per-shape metrics with fixed seeds, aggregated per column (ablation) and category,
//!   Markdown/JSON reports ([`EvalReport`]).
//! * [`plot_tau_sweep()`] — the paper's tau-sweep figure as a PNG.
//!
//! Points are plain `[f32; 3]` slices. Of the inference core the crate uses only its geometry (kd-tree,
//! Chamfer terms), its surface sampler and its random stream, none of its kernels. See
//! `docs/evaluation.md` for the protocols and how they map to the paper and the README.
//!
//! ```
//! use tmnet_lite_eval::{chamfer, emd, sample_mesh, EmdOptions};
//! // A unit right triangle and the same triangle shifted by 0.1 along x.
//! let pos = [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
//! let moved = pos.map(|p| [p[0] + 0.1, p[1], p[2]]);
//! let a = sample_mesh(&pos, &[[0, 1, 2]], 500, 1);
//! let b = sample_mesh(&moved, &[[0, 1, 2]], 500, 1);
//! let c = chamfer(&a, &b);
//! assert!(c.cd > 0.0 && (c.cd - (c.a_to_b + c.b_to_a)).abs() < 1e-15);
//! // Same seed, same barycentric draws: b is a translated by 0.1, so the exact EMD is 0.1
//! // (the default stop guarantees a relative gap <= 1e-3).
//! let e = emd(&a, &b, &EmdOptions::default()).unwrap();
//! assert!((e - 0.1).abs() <= 1.001e-4, "{e}");
//! ```

pub mod chamfer;
pub mod driver;
pub mod emd;
pub mod icp;
pub mod plot;
pub mod rng;
pub mod sample;

pub use chamfer::{
    chamfer, fscore, fscore_from_sq_dists, nn_indices, nn_sq_dists, nn_sq_dists_both, nn_sq_dists_f64, Chamfer, FScore,
};
pub use driver::{
    CategorySummary, ColumnSummary, DisplayScale, EvalConfig, EvalItem, EvalReport, Evaluator, GroundTruth,
    MetricSummary, Progress, ReportBuilder, ShapeResult, normalize_bbox,
};
pub use emd::{emd, emd_assignment, EmdError, EmdOptions, EmdResult};
pub use icp::{apply, icp, kabsch, IcpOptions, Rigid};
/// The core's kd-tree, at this crate's old path (`tmnet_lite_eval::kdtree::KdTree`).
pub use tmnet_lite::geometry::kdtree;
pub use tmnet_lite::geometry::KdTree;
pub use plot::{
    aggregate_tau_sweep, parse_tau_column, plot_tau_sweep, render_tau_sweep, tau_points_from_shapes, PlotOptions,
    TauPoint,
};
pub use sample::{sample_mesh, subsample, try_sample_mesh, SampleError};
