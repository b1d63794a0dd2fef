//! `tmnet-weights`: convert, inspect, verify and export TMNet checkpoints.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use serde_json::json;
use tmnet_lite::{DType, ModelConfig, Weights};
use tmnet_lite_fsio as fsio;
use tmnet_lite_weights as tw;

mod files;

#[derive(Parser)]
#[command(name = "tmnet-weights", version, about = "Convert, inspect, verify and export TMNet checkpoints (PyTorch .pth, safetensors, tmnet-lite .tmw)")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Clone, Copy, ValueEnum)]
enum StoreAs {
    F32,
    F16,
    Bf16,
    I8,
}

#[derive(Clone, Copy, ValueEnum)]
enum As {
    Auto,
    Svr,
    Ae,
}

#[derive(Subcommand)]
enum Cmd {
    /// Convert a checkpoint (.pth legacy or zip, .safetensors, .tmw) to the compact format.
    Convert {
        /// Input checkpoint (a trainer run directory means its ckpt/model.bpk).
        input: PathBuf,
        /// Output compact file (.tmw).
        #[arg(short, long)]
        output: PathBuf,
        /// Storage type: f32, f16, bf16, or i8 (per-output-channel symmetric weights, f32 biases).
        #[arg(long, value_enum)]
        dtype: Option<StoreAs>,
        /// Stages to build (1..=3); needed for checkpoints with untrained heads (e.g. subnet 1).
        #[arg(long)]
        stages: Option<usize>,
        /// Input image side recorded in the metadata (default 224).
        #[arg(long)]
        input_size: Option<usize>,
        /// Batch-norm epsilon used when folding.
        #[arg(long, default_value_t = tw::DEFAULT_EPS)]
        eps: f64,
        /// Model name (default: the input file's stem).
        #[arg(long)]
        name: Option<String>,
        /// Model to build from a Pretrain checkpoint: ae (point cloud in, default) or svr (its ResNet).
        #[arg(long = "as", value_enum, default_value = "auto")]
        target: As,
        /// Build even from heads that look untrained.
        #[arg(long)]
        force: bool,
        /// Print one JSON object instead of the table.
        #[arg(long)]
        json: bool,
        /// Print only the summary line.
        #[arg(short, long)]
        quiet: bool,
        /// A trainer checkpoint's run configuration (default: config.json beside ckpt/).
        #[arg(long)]
        config: Option<PathBuf>,
        /// With --dtype i8: store the first layer of every head ([xyz; latent] rows) as this type
        /// instead (f16 keeps the latent columns that one int8 scale per row can lose).
        #[arg(long, value_enum)]
        i8_head_l1: Option<StoreAs>,
    },
    /// Show a file: header, configuration, every tensor's dtype/shape/bytes, checksum.
    Inspect {
        /// Any supported file.
        input: PathBuf,
        /// Also print each tensor's SHA-256 (of its little-endian bytes).
        #[arg(long)]
        sha256: bool,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Check a checkpoint against its layout and list every problem at once (exit 1 on errors).
    Verify {
        /// Any supported file (or a trainer run directory).
        input: PathBuf,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
        /// A trainer checkpoint's run configuration (default: config.json beside ckpt/).
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Export a compact file to safetensors with the authors' key names and identity batch norms.
    Export {
        /// Compact file (.tmw).
        input: PathBuf,
        /// Output .safetensors.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Reconstruct one input with several models (the first is the reference) and compare:
    /// weights, latent, vertices, pruned faces, Chamfer distance between the meshes.
    Compare {
        /// Models: compact files or any convertible checkpoint (converted to f32); with --dtypes,
        /// one checkpoint converted to each storage type in memory.
        #[arg(required = true)]
        models: Vec<PathBuf>,
        /// Convert the single checkpoint given to each of these types (the first is the reference),
        /// e.g. f32,f16,bf16,i8.
        #[arg(long, value_enum, value_delimiter = ',')]
        dtypes: Vec<StoreAs>,
        /// Input image (PNG or JPEG).
        #[arg(long, conflicts_with = "npy")]
        image: Option<PathBuf>,
        /// Input tensor: a preprocessed [3, S, S] float32 .npy (e.g. the golden input).
        #[arg(long)]
        npy: Option<PathBuf>,
        /// A target to measure every mesh against too: an OBJ mesh (sampled) or point cloud (OBJ v lines).
        #[arg(long)]
        target: Option<PathBuf>,
        /// Sampling seed of the reconstruction, decimal or 0x-hex (default: the engine's).
        #[arg(long, value_parser = parse_u64)]
        seed: Option<u64>,
        /// Surface samples per error estimate (default: the model's).
        #[arg(long)]
        samples: Option<usize>,
        /// Stages to run (default: every stage the reference has).
        #[arg(long)]
        stages: Option<usize>,
        /// Pruning thresholds of stages 1 and 2 (default: the reference model's).
        #[arg(long, value_name = "T1,T2", value_delimiter = ',')]
        tau: Option<Vec<f32>>,
        /// Surface samples per mesh for the Chamfer distances.
        #[arg(long, default_value_t = 10_000)]
        points: usize,
        /// Engine threads.
        #[arg(long, default_value_t = 1)]
        threads: usize,
        /// With i8 among --dtypes: also compare an i8 conversion whose heads' first layers are
        /// stored as this type (see convert --i8-head-l1).
        #[arg(long, value_enum)]
        i8_head_l1: Option<StoreAs>,
        /// A trainer checkpoint's run configuration (default: config.json beside ckpt/).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
}

fn parse_u64(s: &str) -> std::result::Result<u64, String> {
    match s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")) {
        Some(h) => u64::from_str_radix(h, 16),
        None => s.parse(),
    }
    .map_err(|e| format!("'{s}': {e}"))
}

fn compact_dtype(d: StoreAs) -> DType {
    match d {
        StoreAs::F32 => DType::F32,
        StoreAs::F16 => DType::F16,
        StoreAs::Bf16 => DType::BF16,
        StoreAs::I8 => DType::I8,
    }
}

/// A model for `compare`: a compact file as it is (unless a dtype is asked), anything else
/// converted (f32 unless asked); returns the bytes and the conversion's largest error.
/// A model's bytes and, when converted, its largest per-tensor error and that tensor.
type ModelBytes = (Vec<u8>, Option<ConversionErr>);
/// The largest per-tensor error of a conversion and that tensor's name.
type ConversionErr = (f64, String);

fn model_bytes(input: &Path, dtype: Option<DType>, head_l1: Option<DType>, config: Option<&Path>) -> Result<ModelBytes> {
    let input = checkpoint_path(input);
    let bytes = read(&input, files::CHECKPOINT_LIMIT)?;
    if dtype.is_none() && tw::detect_format(&bytes) == Some(tw::SourceFormat::Compact) {
        return Ok((bytes, None));
    }
    let sd = tw::read_checkpoint(&bytes).with_context(|| format!("reading {}", input.display()))?;
    let opts = tw::ConvertOptions { dtype: Some(dtype.unwrap_or(DType::F32)), i8_head_l1: head_l1, ..Default::default() };
    let (out, report) = if sd.format == tw::SourceFormat::Burnpack {
        tw::convert_trainer(&sd, &trainer_run(&input, config)?, &opts)
    } else {
        tw::convert(&sd, &opts)
    }
    .with_context(|| format!("converting {}", input.display()))?;
    let worst = report.tensors.iter().fold((0f64, String::new()), |m, t| if t.max_abs_err > m.0 || m.1.is_empty() { (t.max_abs_err, t.name.clone()) } else { m });
    Ok((out, Some(worst)))
}

/// A `[3, S, S]` little-endian float32 C-order array from a .npy file.
fn read_npy(p: &Path) -> Result<Vec<f32>> {
    let b = read(p, files::NPY_LIMIT)?;
    anyhow::ensure!(b.len() >= 10 && &b[..6] == b"\x93NUMPY", "{}: not a .npy file", p.display());
    let (hlen, start) = match b[6] {
        1 => (u16::from_le_bytes([b[8], b[9]]) as usize, 10usize),
        2 | 3 if b.len() >= 12 => (u32::from_le_bytes([b[8], b[9], b[10], b[11]]) as usize, 12),
        v => anyhow::bail!("{}: .npy version {v} is not supported", p.display()),
    };
    let end = start.checked_add(hlen).filter(|&e| e <= b.len()).ok_or_else(|| anyhow::anyhow!("{}: truncated .npy header", p.display()))?;
    let h = String::from_utf8_lossy(&b[start..end]);
    anyhow::ensure!(h.contains("'<f4'") && h.contains("'fortran_order': False"), "{}: need a little-endian float32 C-order array, header {}", p.display(), h.trim());
    let data = &b[end..];
    anyhow::ensure!(data.len() % 4 == 0, "{}: data is not a whole number of float32", p.display());
    Ok(data.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
}

/// Points of an OBJ file: its surface sampled (`n` points, `seed`) when it has faces, else its vertices.
fn read_target(p: &Path, n: usize, seed: u64) -> Result<Vec<[f32; 3]>> {
    let text = read_text(p, files::MESH_LIMIT)?;
    let (mut v, mut f) = (Vec::new(), Vec::new());
    for (ln, line) in text.lines().enumerate() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f32> = it.take(3).map(|x| x.parse::<f32>()).collect::<std::result::Result<_, _>>().with_context(|| format!("{}:{}: bad vertex", p.display(), ln + 1))?;
                anyhow::ensure!(c.len() == 3, "{}:{}: a vertex needs 3 coordinates", p.display(), ln + 1);
                v.push([c[0], c[1], c[2]]);
            }
            Some("f") => {
                let idx: Vec<u32> = it
                    .map(|x| {
                        let i: i64 = x.split('/').next().unwrap_or("").parse().map_err(|_| anyhow::anyhow!("{}:{}: bad face index '{x}'", p.display(), ln + 1))?;
                        let i = if i < 0 { v.len() as i64 + i } else { i - 1 };
                        u32::try_from(i).map_err(|_| anyhow::anyhow!("{}:{}: face index out of range", p.display(), ln + 1))
                    })
                    .collect::<Result<_>>()?;
                for k in 1..idx.len().saturating_sub(1) {
                    f.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    anyhow::ensure!(!v.is_empty(), "{}: no vertices", p.display());
    if f.is_empty() {
        return Ok(v);
    }
    let pts = tmnet_lite_eval::sample_mesh(&v, &f, n, seed);
    anyhow::ensure!(!pts.is_empty(), "{}: the mesh has no surface to sample", p.display());
    Ok(pts)
}

/// A user-named file: a regular file of at most `limit` bytes ([`fsio::read_bounded`]).
fn read(p: &Path, limit: u64) -> Result<Vec<u8>> {
    Ok(fsio::read_bounded(p, limit)?)
}

/// [`read`] as UTF-8 text.
fn read_text(p: &Path, limit: u64) -> Result<String> {
    String::from_utf8(read(p, limit)?).map_err(|e| anyhow::anyhow!("cannot read {}: not UTF-8 text: {}", p.display(), e.utf8_error()))
}

/// Atomic: a temporary file in the same directory, synced, renamed over `p` ([`fsio::write_atomic`]).
fn write(p: &Path, bytes: &[u8]) -> Result<()> {
    Ok(fsio::write_atomic(p, bytes)?)
}

/// A trainer run directory stands for its latest checkpoint.
fn checkpoint_path(p: &Path) -> PathBuf {
    if p.is_dir() {
        for c in ["ckpt/model.bpk", "ckpt.old/model.bpk", "model.bpk"] {
            if p.join(c).is_file() {
                return p.join(c);
            }
        }
    }
    p.to_path_buf()
}

/// `config.json` beside a trainer checkpoint: in its folder or one up (`<run>/ckpt/model.bpk`).
fn find_config(bpk: &Path) -> Option<PathBuf> {
    let dir = bpk.parent()?;
    [dir.join("config.json"), dir.parent()?.join("config.json")].into_iter().find(|p| p.is_file())
}

fn trainer_run(bpk: &Path, config: Option<&Path>) -> Result<tw::TrainerRun> {
    let cfg = match config.map(Path::to_path_buf).or_else(|| find_config(bpk)) {
        Some(c) => c,
        None => anyhow::bail!(
            "{} is a tmnet-lite-train checkpoint: its architecture is in the run's config.json, which is not beside it; pass --config RUN/config.json",
            bpk.display()
        ),
    };
    let text = read_text(&cfg, files::JSON_LIMIT)?;
    // state.json is optional: absent means none; present but unreadable is an error.
    let state = match bpk.parent().map(|d| d.join("state.json")) {
        Some(p) => match fsio::read_bounded(&p, files::JSON_LIMIT) {
            Ok(b) => Some(String::from_utf8(b).map_err(|e| anyhow::anyhow!("cannot read {}: not UTF-8 text: {}", p.display(), e.utf8_error()))?),
            Err(fsio::ReadError { kind: fsio::ReadErrorKind::NotFound, .. }) => None,
            Err(e) => return Err(e.into()),
        },
        None => None,
    };
    tw::TrainerRun::from_json(&text, state.as_deref()).with_context(|| format!("reading {}", cfg.display()))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            // A usage error found after parsing exits like clap's (2); everything else 1.
            ExitCode::from(if e.downcast_ref::<files::UsageError>().is_some() { 2 } else { 1 })
        }
    }
}

fn run(cli: Cli) -> Result<ExitCode> {
    match cli.cmd {
        Cmd::Convert { input, output, dtype, stages, input_size, eps, name, target, force, json, quiet, config, i8_head_l1 } => {
            let input = checkpoint_path(&input);
            // Before any work: the output must not be the checkpoint or its configuration.
            let mut reads: Vec<(&str, &Path)> = vec![("input", &input)];
            if let Some(c) = config.as_deref() {
                reads.push(("--config file", c));
            }
            files::check_not_input(&output, &reads)?;
            let bytes = read(&input, files::CHECKPOINT_LIMIT)?;
            let sd = tw::read_checkpoint(&bytes).with_context(|| format!("reading {}", input.display()))?;
            let file = input.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            let stem = input.file_stem().map(|s| s.to_string_lossy().into_owned());
            let name_given = name.is_some();
            let opts = tw::ConvertOptions {
                dtype: dtype.map(compact_dtype),
                stages,
                input_size,
                eps,
                // Keep a recorded name (round trips); otherwise default to the file stem.
                name: name.or(if sd.meta(tw::meta_keys::METADATA).is_some() || sd.compact_metadata.is_some() { None } else { stem }),
                source: Some(tw::checkpoint_source(&file, &bytes)),
                target: match target {
                    As::Auto => tw::Target::Auto,
                    As::Svr => tw::Target::Svr,
                    As::Ae => tw::Target::Ae,
                },
                force,
                i8_head_l1: i8_head_l1.map(compact_dtype),
            };
            let converted = if sd.format == tw::SourceFormat::Burnpack {
                let run = trainer_run(&input, config.as_deref())?;
                // The trainer's model name unless one is given.
                tw::convert_trainer(&sd, &run, &tw::ConvertOptions { name: opts.name.clone().filter(|_| name_given), ..opts.clone() })
            } else {
                tw::convert(&sd, &opts)
            };
            let (out, report) = match converted {
                Ok(r) => r,
                Err(e) => {
                    eprintln!("error: converting {}: {e}", input.display());
                    return Ok(ExitCode::from(1));
                }
            };
            write(&output, &out)?;
            if json {
                let tensors: Vec<_> = report
                    .tensors
                    .iter()
                    .map(|t| json!({"name": t.name, "dtype": t.dtype.name(), "shape": t.shape, "bytes": t.bytes, "max_abs": t.max_abs, "max_abs_err": t.max_abs_err, "sources": t.sources}))
                    .collect();
                let j = json!({
                    "input": input.display().to_string(), "output": output.display().to_string(), "bytes": out.len(),
                    "layout": report.layout.name(), "stages": report.config.stages, "latent": report.config.latent,
                    "max_abs_err": report.max_abs_err(), "warnings": report.warnings, "notes": report.notes, "tensors": tensors,
                });
                println!("{}", serde_json::to_string_pretty(&j)?);
            } else {
                if !quiet {
                    println!("{:<36} {:>5} {:>16} {:>10} {:>11} {:>11}", "tensor", "dtype", "shape", "bytes", "max|x|", "max err");
                    for t in &report.tensors {
                        println!(
                            "{:<36} {:>5} {:>16} {:>10} {:>11.4e} {:>11.3e}",
                            t.name,
                            t.dtype.name(),
                            tw::shape_string(&t.shape),
                            t.bytes,
                            t.max_abs,
                            t.max_abs_err
                        );
                    }
                    for w in &report.warnings {
                        println!("warning: {w}");
                    }
                    for n in &report.notes {
                        println!("{n}");
                    }
                }
                println!(
                    "wrote {} ({} bytes): {} layout, {} stage(s), {} tensors, max abs error {:.3e}",
                    output.display(),
                    out.len(),
                    report.layout.name(),
                    report.config.stages,
                    report.tensors.len(),
                    report.max_abs_err()
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Inspect { input, sha256, json } => inspect(&checkpoint_path(&input), sha256, json),
        Cmd::Verify { input, json, config } => {
            let input = checkpoint_path(&input);
            let bytes = read(&input, files::CHECKPOINT_LIMIT)?;
            let sd = match tw::read_checkpoint(&bytes) {
                Ok(sd) => sd,
                Err(e) => {
                    if json {
                        println!("{}", json!({"input": input.display().to_string(), "ok": false, "problems": [{"severity": "error", "key": null, "message": e.to_string()}]}));
                    } else {
                        println!("error: {e}");
                        println!("{}: cannot be read", input.display());
                    }
                    return Ok(ExitCode::from(1));
                }
            };
            let problems = if sd.format == tw::SourceFormat::Burnpack && (config.is_some() || find_config(&input).is_some()) {
                let run = trainer_run(&input, config.as_deref())?;
                tw::verify_trainer(&sd, &run, None)
            } else {
                tw::verify(&sd)
            };
            let errors = problems.iter().filter(|p| p.severity == tw::Severity::Error).count();
            let warnings = problems.iter().filter(|p| p.severity == tw::Severity::Warning).count();
            let layout = tw::detect_layout(&sd);
            if json {
                let ps: Vec<_> = problems.iter().map(|p| json!({"severity": p.severity.as_str(), "key": p.key, "message": p.message})).collect();
                println!("{}", serde_json::to_string_pretty(&json!({"input": input.display().to_string(), "format": sd.format.as_str(), "layout": layout.name(), "ok": errors == 0, "problems": ps}))?);
            } else {
                for p in &problems {
                    println!("{p}");
                }
                println!(
                    "{}: {} {} layout, {} tensors: {} error(s), {} warning(s)",
                    input.display(),
                    sd.format.as_str(),
                    layout.name(),
                    sd.tensors.len(),
                    errors,
                    warnings
                );
            }
            Ok(if errors == 0 { ExitCode::SUCCESS } else { ExitCode::from(1) })
        }
        Cmd::Compare { models, dtypes, image, npy, target, seed, samples, stages, tau, points, threads, i8_head_l1, config, json } => {
            let mut set: Vec<(String, Vec<u8>, Option<ConversionErr>)> = Vec::new();
            if dtypes.is_empty() {
                for m in &models {
                    let (b, e) = model_bytes(m, None, None, config.as_deref())?;
                    set.push((m.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(), b, e));
                }
            } else {
                anyhow::ensure!(models.len() == 1, "--dtypes converts one checkpoint; {} were given", models.len());
                for d in &dtypes {
                    let dt = compact_dtype(*d);
                    let (b, e) = model_bytes(&models[0], Some(dt), None, config.as_deref())?;
                    set.push((dt.name().to_string(), b, e));
                    if let (DType::I8, Some(l1)) = (dt, i8_head_l1.map(compact_dtype)) {
                        let (b, e) = model_bytes(&models[0], Some(dt), Some(l1), config.as_deref())?;
                        set.push((format!("i8/l1:{}", l1.name()), b, e));
                    }
                }
            }
            let pixels;
            let tensor;
            let input = match (&image, &npy) {
                (Some(p), _) => {
                    let b = read(p, files::IMAGE_LIMIT)?;
                    let img = image::ImageReader::new(std::io::Cursor::new(&b))
                        .with_guessed_format()
                        .map_err(anyhow::Error::from)
                        .and_then(|r| Ok(r.decode()?))
                        .with_context(|| format!("cannot decode {}", p.display()))?
                        .into_rgba8();
                    let (w, h) = (img.width() as usize, img.height() as usize);
                    pixels = img.into_raw();
                    tw::CompareInput::Image(tmnet_lite::ImageView::rgba(&pixels, w, h))
                }
                (None, Some(p)) => {
                    tensor = read_npy(p)?;
                    tw::CompareInput::Tensor(&tensor)
                }
                (None, None) => anyhow::bail!("give the input: --image IMG or --npy TENSOR.npy"),
            };
            let mut opts = tw::CompareOptions { cd_points: points.max(1), threads, ..Default::default() };
            if let Some(s) = seed {
                opts.reconstruct.seed = s;
            }
            opts.reconstruct.num_samples = samples;
            opts.reconstruct.stages = stages;
            opts.reconstruct.tau = match tau.as_deref() {
                None => None,
                Some([a, b]) => Some([*a, *b]),
                Some(t) => anyhow::bail!("--tau takes two thresholds (T1,T2), got {}", t.len()),
            };
            let target_pts = match &target {
                Some(t) => Some(read_target(t, opts.cd_points, opts.cd_seed)?),
                None => None,
            };
            let refs: Vec<(String, &[u8])> = set.iter().map(|(l, b, _)| (l.clone(), b.as_slice())).collect();
            let figs = tw::compare_models(&refs, &input, target_pts.as_deref(), &opts)?;
            if json {
                let rows: Vec<_> = figs
                    .iter()
                    .zip(&set)
                    .map(|(f, (_, _, conv))| {
                        json!({"model": f.label, "bytes": f.bytes, "dtypes": f.dtypes,
                            "conversion_max_abs_err": conv.as_ref().map(|c| c.0), "conversion_worst_tensor": conv.as_ref().map(|c| c.1.clone()),
                            "max_weight_err_vs_reference": f.max_weight_err.0, "worst_tensor_vs_reference": f.max_weight_err.1,
                            "latent_max_abs_err": f.latent_err.0, "latent_max_abs": f.latent_err.1, "max_vertex_err": f.max_vertex_err,
                            "faces": f.faces, "faces_differing": f.faces_differing, "cd_to_reference": f.cd_to_reference.cd,
                            "cd_to_target": f.cd_to_target.map(|c| c.cd), "cd_to_target_change": f.target_change(&figs[0])})
                    })
                    .collect();
                println!("{}", serde_json::to_string_pretty(&json!({"reference": figs[0].label, "cd_points": opts.cd_points, "seed": opts.reconstruct.seed, "models": rows}))?);
            } else {
                for (l, _, conv) in &set {
                    if let Some((e, t)) = conv {
                        println!("{l}: conversion max abs error {e:.3e} ({t})");
                    }
                }
                print!("{}", tw::figures_table(&figs));
                println!("reference {}; same input, sampling seed {:#x}, {} surface samples per mesh", figs[0].label, opts.reconstruct.seed, opts.cd_points);
            }
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Export { input, output } => {
            files::check_not_input(&output, &[("input", &input)])?;
            let bytes = read(&input, files::CHECKPOINT_LIMIT)?;
            let w = Weights::from_bytes(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", input.display()))?;
            let st = tw::export_safetensors(&w)?;
            write(&output, &st)?;
            println!("wrote {} ({} bytes): authors' key names, identity batch norms (bit-exact on re-import)", output.display(), st.len());
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn inspect(input: &Path, sha: bool, as_json: bool) -> Result<ExitCode> {
    let bytes = read(input, files::CHECKPOINT_LIMIT)?;
    let sd = tw::read_checkpoint(&bytes).with_context(|| format!("reading {}", input.display()))?;
    let layout = tw::detect_layout(&sd);
    let total: usize = sd.tensors.iter().map(|(_, t)| t.data.len()).sum();
    let elements: usize = sd.tensors.iter().fold(0usize, |a, (_, t)| a.saturating_add(t.numel()));
    let mut header_j = serde_json::Value::Null;
    let mut config_j = serde_json::Value::Null;
    let mut lines = Vec::new();
    lines.push(format!("file: {} ({} bytes, sha256 {})", input.display(), bytes.len(), tw::sha256_hex(&bytes)));
    lines.push(format!("format: {}   layout: {}", sd.format.as_str(), layout.name()));
    if let tw::Layout::SvrTmnet { stages_present, untrained, absent } = &layout {
        lines.push(format!("stages trained: {stages_present}   untrained: {untrained:?}   absent: {absent:?}"));
    }
    let mut offsets = std::collections::HashMap::new();
    if sd.format == tw::SourceFormat::Compact {
        let h = tw::compact_header(&bytes)?;
        let w = Weights::from_bytes(&bytes)?;
        for t in w.tensors() {
            offsets.insert(t.name.clone(), t.offset);
        }
        lines.push(format!(
            "header: version {}.{}, header {} bytes, flags {:#x}, metadata [{}, +{}) {} entries, tensor table [{}, +{}) {} tensors",
            h.version.0, h.version.1, h.header_len, h.flags, h.meta.0, h.meta.1, h.meta_count, h.table.0, h.table.1, h.tensor_count
        ));
        lines.push(format!(
            "checksum: {:016x} ({})",
            h.checksum,
            if h.checksum == h.checksum_actual { "ok".to_string() } else { format!("MISMATCH: contents give {:016x}", h.checksum_actual) }
        ));
        header_j = json!({"version": [h.version.0, h.version.1], "header_len": h.header_len, "flags": h.flags, "metadata": [h.meta.0, h.meta.1],
            "table": [h.table.0, h.table.1], "tensor_count": h.tensor_count, "meta_count": h.meta_count,
            "checksum": format!("{:016x}", h.checksum), "checksum_ok": h.checksum == h.checksum_actual});
        let mut meta_j = serde_json::Map::new();
        for (k, v) in w.metadata().entries() {
            lines.push(format!("meta {k} = {v:?}"));
            meta_j.insert(k.clone(), json!(format!("{v:?}")));
        }
        match ModelConfig::from_metadata(w.metadata()) {
            Ok(c) => {
                lines.push(format!(
                    "config: encoder {:?}, input {}, latent {}, head widths {:?}, stages {}, tau {:?}, samples {}, template {:?}, name {:?}",
                    c.encoder, c.input_size, c.latent, c.head_widths, c.stages, c.tau, c.num_samples, c.template, c.name
                ));
                config_j = json!({"encoder": format!("{:?}", c.encoder), "input_size": c.input_size, "latent": c.latent, "head_widths": c.head_widths,
                    "stages": c.stages, "tau": c.tau, "num_samples": c.num_samples, "name": c.name, "metadata": meta_j});
            }
            Err(e) => lines.push(format!("config: INVALID: {e}")),
        }
    }
    for (k, v) in &sd.metadata {
        let v = if v.len() > 120 { format!("{}... ({} bytes)", &v[..v.char_indices().nth(117).map(|(i, _)| i).unwrap_or(v.len())], v.len()) } else { v.clone() };
        lines.push(format!("__metadata__ {k} = {v}"));
    }
    for n in &sd.notes {
        lines.push(format!("note: {n}"));
    }
    let mut tj = Vec::new();
    let compact = sd.format == tw::SourceFormat::Compact;
    let dname = |t: &tw::Tensor| if compact { t.dtype.to_compact().map(|d| d.name()).unwrap_or("?") } else { t.dtype.name() };
    let off_col = |name: &str| if compact { format!(" {:>10}", offsets.get(name).copied().unwrap_or(0)) } else { String::new() };
    lines.push(format!(
        "{:<48} {:>8} {:>16}{} {:>10}{}",
        "tensor",
        "dtype",
        "shape",
        if compact { format!(" {:>10}", "offset") } else { String::new() },
        "bytes",
        if sha { "  sha256" } else { "" }
    ));
    for (name, t) in &sd.tensors {
        let h = if sha { tw::sha256_hex(&t.data) } else { String::new() };
        lines.push(format!("{:<48} {:>8} {:>16}{} {:>10}{}{}", name, dname(t), t.shape_string(), off_col(name), t.data.len(), if sha { "  " } else { "" }, h));
        let mut o = json!({"name": name, "dtype": dname(t), "shape": t.shape, "bytes": t.data.len()});
        if let Some(off) = offsets.get(name) {
            o["offset"] = json!(off);
        }
        if sha {
            o["sha256"] = json!(h);
        }
        tj.push(o);
    }
    lines.push(format!("{} tensors, {} elements, {} bytes of data", sd.tensors.len(), elements, total));
    if as_json {
        let j = json!({"input": input.display().to_string(), "bytes": bytes.len(), "format": sd.format.as_str(), "layout": layout.name(),
            "header": header_j, "config": config_j, "metadata": sd.metadata, "notes": sd.notes, "tensors": tj});
        println!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        for l in lines {
            println!("{l}");
        }
    }
    Ok(ExitCode::SUCCESS)
}
