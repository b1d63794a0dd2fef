//! Evaluation metrics for tmnet-lite (TMNet, Pan et al., ICCV 2019).
//!
//! * [`chamfer`] — CD as the authors define it: mean squared NN distance in each direction, summed
//!   (`x1000` for display only). Exact, kd-tree based ([`KdTree`]), parallel over queries.
//! * [`emd`] — mean per-point L2 of a near-optimal one-to-one matching (auction with epsilon scaling,
//!   certified gap bound; `x100` for display).
//! * [`fscore`] — precision/recall/F at thresholds on distance or squared distance (the README's 0.002
//!   is on squared distance).
//! * [`icp`] — point-to-point rigid ICP (the paper aligns predictions to GT before CD/EMD).
//! * [`sample_mesh`] — seeded area-uniform surface samples.
//! * [`Evaluator`] — per-shape metrics with fixed seeds, aggregated per column (ablation) and category,
//!   Markdown/JSON reports ([`EvalReport`]).
//! * [`plot_tau_sweep`] — the paper's tau-sweep figure as a PNG.
//!
//! Points are plain `[f32; 3]` slices, so the crate does not depend on the inference core. See
//! `docs/evaluation.md` for the protocols and how they map to the paper and the README.

pub mod chamfer;
pub mod driver;
pub mod emd;
pub mod icp;
pub mod kdtree;
pub mod plot;
pub mod rng;
pub mod sample;

pub use chamfer::{
    chamfer, fscore, fscore_from_sq_dists, nn_indices, nn_sq_dists, nn_sq_dists_both, nn_sq_dists_f64, Chamfer, FScore,
};
pub use driver::{
    CategorySummary, ColumnSummary, DisplayScale, EvalConfig, EvalItem, EvalReport, Evaluator, GroundTruth,
    MetricSummary, Progress, ReportBuilder, ShapeResult,
};
pub use emd::{emd, emd_assignment, EmdError, EmdOptions, EmdResult};
pub use icp::{apply, icp, kabsch, IcpOptions, Rigid};
pub use kdtree::KdTree;
pub use plot::{aggregate_tau_sweep, parse_tau_column, plot_tau_sweep, render_tau_sweep, tau_points_from_shapes, PlotOptions, TauPoint};
pub use sample::{sample_mesh, subsample, try_sample_mesh, SampleError};
