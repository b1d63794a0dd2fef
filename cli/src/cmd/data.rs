//! `tmnet-lite data build ...`: the data crate's dataset builder (`tmnet_lite_data::dataset::build`).
//! The data crate's own binary `tmnet-lite-data` has more commands (report, contact sheets, render).

use std::path::PathBuf;

use clap::{Args, Subcommand};
use tmnet_lite_data::dataset::{self, BuildParams};

use crate::exit::{CliError, CliResult, Code};

#[derive(Debug, Args)]
pub struct DataArgs {
    #[command(subcommand)]
    pub command: DataCommand,
}

#[derive(Debug, Subcommand)]
pub enum DataCommand {
    /// Build a dataset: procedural shapes (and optional real meshes) rendered R2N2-style, with
    /// ground-truth points, in the versioned on-disk format `tmnet-lite eval` and the trainer read.
    Build(BuildArgs),
}

#[derive(Debug, Args)]
pub struct BuildArgs {
    /// Output folder (must be empty or absent unless --overwrite).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Master seed (same seed and options -> byte-identical dataset).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Procedural shapes per category.
    #[arg(long, default_value_t = 10)]
    pub procedural_per_category: usize,
    /// Views per shape.
    #[arg(long, default_value_t = 8)]
    pub views: usize,
    /// Image side in pixels.
    #[arg(long, default_value_t = 137)]
    pub size: u32,
    /// GT points per shape.
    #[arg(long)]
    pub points: Option<usize>,
    /// Comma-separated procedural categories (default: all).
    #[arg(long, value_delimiter = ',')]
    pub categories: Option<Vec<String>>,
    /// Folder with real meshes (e.g. ../shared/data/meshes).
    #[arg(long, value_name = "DIR")]
    pub real_meshes: Option<PathBuf>,
    /// Use at most N real meshes.
    #[arg(long, value_name = "N")]
    pub max_real: Option<usize>,
    /// Replace an existing dataset in --out.
    #[arg(long)]
    pub overwrite: bool,
    /// No progress bar.
    #[arg(short, long)]
    pub quiet: bool,
}

pub fn run(a: &DataArgs) -> CliResult<Code> {
    match &a.command {
        DataCommand::Build(b) => {
            let mut p = BuildParams { seed: b.seed, procedural_per_category: b.procedural_per_category, views: b.views, size: b.size, ..BuildParams::default() };
            if let Some(n) = b.points {
                p.points = n;
            }
            if let Some(c) = &b.categories {
                p.categories = c.clone();
                p.filter_real = true;
            }
            p.real_meshes = b.real_meshes.clone();
            p.max_real = b.max_real;
            let s = dataset::build(&p, &b.out, b.overwrite, !b.quiet).map_err(|e| CliError::msg(Code::Failure, e))?;
            outln!("{}: {} shapes, {} views in {:.1} s", b.out.display(), s.shapes, s.views, s.seconds);
            Ok(Code::Ok)
        }
    }
}
