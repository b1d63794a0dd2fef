//! The command line (clap derive). `docs/cli.md` documents every flag.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use crate::output::Format;

/// Single RGB image -> triangle mesh, with topology modification (TMNet, Pan et al., ICCV 2019).
#[derive(Debug, Parser)]
#[command(name = "tmnet-lite", version, about, long_about = None, propagate_version = true)]
#[command(after_help = "Exit codes: 0 ok, 1 failure, 2 usage, 3 bad input image, 4 image over the pixel limit, 5 model, 6 output not written.\nDocs: docs/cli.md")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Reconstruct a mesh from each image (OBJ, PLY or GLB by the output's extension).
    Reconstruct(ReconstructArgs),
    /// Show a model file: header, configuration, tensors and checksum.
    Inspect(InspectArgs),
    /// Time every stage (best of N runs), the ISA used and the encoder's GFLOP/s.
    Bench(BenchArgs),
    /// Reconstruct every test shape of a dataset and score it (Chamfer, EMD, F-score per category).
    #[cfg(feature = "eval")]
    Eval(crate::cmd::eval::EvalArgs),
    /// Build datasets with the data crate's builder.
    #[cfg(feature = "data")]
    Data(crate::cmd::data::DataArgs),
    /// Train a model (built with `--features train` only).
    #[cfg(feature = "train")]
    Train(tmnet_lite_train::TrainArgs),
}

/// Options shared by every command that runs the model.
#[derive(Debug, Clone, Args)]
pub struct EngineArgs {
    /// Model weights (.tmw). Default: $TMNET_MODEL, else the bundled default model, else
    /// models/tmnet-lite-default.tmw in the current directory or above the executable.
    #[arg(short, long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Kernel threads, 0..=64 (0 = all cores, at most 16).
    #[arg(long, value_name = "N", default_value_t = 0, value_parser = parse_threads)]
    pub threads: usize,
    /// Force an instruction set (generic, avx2, avx512, neon, simd128); default: the best available.
    #[arg(long, value_name = "ISA")]
    pub isa: Option<String>,
    /// Arithmetic of the per-point MLP heads: f32, or bf16 (opt-in reduced precision: AMX-BF16
    /// tiles, else AVX512-BF16; x86-64 only: a usage error on a CPU without AVX512-BF16).
    #[arg(long, value_name = "P", default_value = "f32", value_parser = ["f32", "bf16"])]
    pub precision: String,
}

/// Options of the reconstruction itself.
#[derive(Debug, Clone, Args)]
pub struct PipelineArgs {
    /// Skip face pruning and boundary refinement: the deform-only baseline.
    #[arg(long)]
    pub no_prune: bool,
    /// Stages to run: 1 (deform + prune), 2 (+ second deform + prune), 3 (+ boundary refinement).
    /// Default: every stage the model has.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u8).range(1..=3))]
    pub stages: Option<u8>,
    /// Seed of the surface sampling (decimal or 0x-hex); one image and one seed give one mesh.
    #[arg(long, value_name = "SEED", value_parser = parse_seed)]
    pub seed: Option<u64>,
    /// Pruning thresholds of stages 1 and 2 (default: the model's).
    #[arg(long, value_name = "T1,T2", value_delimiter = ',')]
    pub tau: Option<Vec<f32>>,
    /// Surface samples per error estimate (default: the model's, normally 10000).
    #[arg(long, value_name = "N")]
    pub samples: Option<usize>,
    /// Samples every live face gets before the area-weighted ones (0 = the authors' scheme, where
    /// small faces may get none).
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub min_samples_per_face: usize,
}

/// Options of how images are read and framed.
#[derive(Debug, Clone, Args)]
pub struct ImageArgs {
    /// A mask image (white = object), one per input in order. Default: the image's alpha channel,
    /// else an estimate of the background from the border (with a warning).
    #[arg(long, value_name = "FILE", conflicts_with = "boxes")]
    pub mask: Vec<PathBuf>,
    /// A box around the object, in pixels of the image as stored (after EXIF orientation): left,
    /// top, width, height; one per input in order. The object is cut out of the photo inside it
    /// (GrabCut, docs/segmentation.md); everything outside it is background.
    #[arg(long = "box", value_name = "X,Y,W,H", value_parser = parse_box)]
    pub boxes: Vec<[f32; 4]>,
    /// Corrections for --box, one image per input: white marks object, black background, anything
    /// else (grey, transparent) nothing. Resized to the image like a mask.
    #[arg(long, value_name = "FILE", requires = "boxes")]
    pub strokes: Vec<PathBuf>,
    /// Larger side of the object's bounding box, as a fraction of the frame the model sees
    /// (the training renders: 0.6-0.8).
    #[arg(long, value_name = "FRACTION", default_value_t = 0.7, value_parser = parse_fill)]
    pub fill: f32,
    /// Do not crop or centre the object: use the whole image, padded to a square.
    #[arg(long)]
    pub no_crop: bool,
    /// Largest image accepted, in pixels (width x height, read from the header before decoding).
    /// At most the engine's own limit (2^26): a larger value is lowered to it, with a warning.
    #[arg(long, value_name = "N", default_value_t = tmnet_lite::MAX_PIXELS as u64)]
    pub max_pixels: u64,
}

impl ImageArgs {
    /// Where the silhouette of input `i` comes from: its `--mask`, else its `--box` (with its
    /// `--strokes`), else the image itself.
    pub fn silhouette(&self, i: usize) -> crate::imageio::Silhouette<'_> {
        use crate::imageio::Silhouette;
        match (self.mask.get(i), self.boxes.get(i)) {
            (Some(m), _) => Silhouette::Mask(m),
            (None, Some(&rect)) => Silhouette::Box { rect, strokes: self.strokes.get(i).map(PathBuf::as_path) },
            (None, None) => Silhouette::Auto,
        }
    }
}

#[derive(Debug, Args)]
pub struct ReconstructArgs {
    /// Input images (PNG, JPEG, WebP, GIF, BMP, TIFF, PNM, QOI, ICO, HDR, DDS, farbfeld: detected
    /// from the content; TGA, which has no signature, from the extension .tga).
    #[arg(required_unless_present = "points", value_name = "IMAGE")]
    pub images: Vec<PathBuf>,
    /// Point clouds instead of images, for a point-cloud autoencoder model (encoder `pointnet`):
    /// PLY (ASCII or binary), XYZ-like text (.xyz, .txt, .pts, .csv) or the vertices of an OBJ.
    /// The paper's autoencoder takes 2500 points in the training data's frame.
    #[arg(long, value_name = "CLOUD", num_args = 1.., conflicts_with_all = ["images", "mask", "boxes", "strokes", "save_input"])]
    pub points: Vec<PathBuf>,
    /// Largest point cloud accepted, in points (checked before the points are read).
    #[arg(long, value_name = "N", default_value_t = 1_000_000)]
    pub max_points: usize,
    /// Output mesh: a file (.obj, .ply, .glb) for one image; a directory (or a template with
    /// {stem} / {index}) for several.
    #[arg(short, long, value_name = "OUT")]
    pub output: PathBuf,
    /// Format of the files written into an output directory (default obj; a file's extension wins).
    #[arg(long, value_enum)]
    pub format: Option<Format>,
    /// Also write each stage's mesh beside the output (OUT.stage1.EXT, OUT.pruned1.EXT, ...).
    #[arg(long)]
    pub keep_intermediate: bool,
    /// Write a watertight mesh: Poisson surface reconstruction from oriented samples of the
    /// reconstructed surface (every edge shared by exactly two faces).
    #[arg(long)]
    pub closed: bool,
    /// Oriented samples for --closed.
    #[arg(long, value_name = "N", default_value_t = 100_000, value_parser = clap::value_parser!(u64).range(1000..=10_000_000))]
    pub closed_samples: u64,
    /// Grid for --closed: 2^D cells per side, 3..=8 (memory grows about 8x per step: depth 8
    /// peaks at 0.65 GB, 1.1 GB with 10^7 samples; see docs/security.md).
    #[arg(long, value_name = "D", default_value_t = 7, value_parser = clap::value_parser!(u8).range(3..=MAX_CLOSED_DEPTH))]
    pub closed_depth: u8,
    /// Save the framed image the model sees (PNG), for checking the crop and the mask.
    /// With several inputs use {stem} / {index}.
    #[arg(long, value_name = "FILE")]
    pub save_input: Option<PathBuf>,
    /// No progress bar, result lines or warnings (errors are still printed on stderr).
    #[arg(short, long)]
    pub quiet: bool,
    /// Print one JSON object per input on stdout (per-stage timings, ISA, counts, output path).
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub engine: EngineArgs,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    #[command(flatten)]
    pub image: ImageArgs,
}

#[derive(Debug, Args)]
pub struct InspectArgs {
    /// Model file (default: the model `reconstruct` would use).
    #[arg(value_name = "MODEL")]
    pub model: Option<PathBuf>,
    /// List every tensor.
    #[arg(long)]
    pub tensors: bool,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Image to reconstruct (default: a synthetic test image).
    #[arg(long, value_name = "IMAGE")]
    pub image: Option<PathBuf>,
    /// Timed runs (the best time of each stage is reported).
    #[arg(long, short = 'n', value_name = "N", default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub runs: u32,
    /// Untimed warm-up runs.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub warmup: u32,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub engine: EngineArgs,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    #[command(flatten)]
    pub image_opts: ImageArgs,
}

/// Most kernel threads `--threads` accepts (the engine's own cap).
pub const MAX_THREADS: usize = 64;

/// Deepest `--closed-depth` accepted: the grid has `(2^D + 1)^3` nodes of 8 bytes (136 MB at
/// depth 8) and the solver holds four to five such grids at once, so depth 8 peaks at about
/// 0.65 GB (measured, docs/security.md) where depth 9 took 4.5 GB and depth 10 asks for 8.6 GB.
pub const MAX_CLOSED_DEPTH: i64 = 8;

fn parse_threads(s: &str) -> Result<usize, String> {
    let n: usize = s.parse().map_err(|e| format!("not a thread count: {e}"))?;
    if n > MAX_THREADS {
        return Err(format!("{n} is above the maximum of {MAX_THREADS} kernel threads (0 = all cores)"));
    }
    Ok(n)
}

fn parse_seed(s: &str) -> Result<u64, String> {
    let r = match s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")) {
        Some(h) => u64::from_str_radix(h, 16),
        None => s.parse(),
    };
    r.map_err(|e| format!("not a 64-bit unsigned integer: {e}"))
}

fn parse_box(s: &str) -> Result<[f32; 4], String> {
    let v: Vec<&str> = s.split(',').map(str::trim).collect();
    if v.len() != 4 {
        return Err(format!("expected four numbers X,Y,W,H (left, top, width, height in pixels), got {} value(s)", v.len()));
    }
    let mut b = [0f32; 4];
    for (k, (x, name)) in v.iter().zip(["X", "Y", "W", "H"]).enumerate() {
        let n: f32 = x.parse().map_err(|e| format!("{name} '{x}' is not a number: {e}"))?;
        if !n.is_finite() {
            return Err(format!("{name} '{x}' is not finite"));
        }
        b[k] = n;
    }
    if b[2] <= 0.0 || b[3] <= 0.0 {
        return Err(format!("the box is {} x {} pixels: width and height must be positive", b[2], b[3]));
    }
    Ok(b)
}

fn parse_fill(s: &str) -> Result<f32, String> {
    let v: f32 = s.parse().map_err(|e| format!("{e}"))?;
    if v > 0.05 && v <= 1.0 {
        Ok(v)
    } else {
        Err("must be in (0.05, 1]".into())
    }
}
