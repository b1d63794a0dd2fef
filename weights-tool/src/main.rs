//! `tmnet-weights`: convert, inspect, verify and export TMNet checkpoints.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use serde_json::json;
use tmnet_lite::{DType, ModelConfig, Weights};
use tmnet_lite_weights as tw;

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
        /// Input checkpoint.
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
        /// Any supported file.
        input: PathBuf,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Export a compact file to safetensors with the authors' key names and identity batch norms.
    Export {
        /// Compact file (.tmw).
        input: PathBuf,
        /// Output .safetensors.
        #[arg(short, long)]
        output: PathBuf,
    },
}

fn read(p: &Path) -> Result<Vec<u8>> {
    std::fs::read(p).with_context(|| format!("cannot read {}", p.display()))
}

fn write(p: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(p, bytes).with_context(|| format!("cannot write {}", p.display()))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn run(cli: Cli) -> Result<ExitCode> {
    match cli.cmd {
        Cmd::Convert { input, output, dtype, stages, input_size, eps, name, target, force, json, quiet } => {
            let bytes = read(&input)?;
            let sd = tw::read_checkpoint(&bytes).with_context(|| format!("reading {}", input.display()))?;
            let file = input.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            let stem = input.file_stem().map(|s| s.to_string_lossy().into_owned());
            let opts = tw::ConvertOptions {
                dtype: dtype.map(|d| match d {
                    StoreAs::F32 => DType::F32,
                    StoreAs::F16 => DType::F16,
                    StoreAs::Bf16 => DType::BF16,
                    StoreAs::I8 => DType::I8,
                }),
                stages,
                input_size,
                eps,
                // Keep a recorded name (round trips); otherwise default to the file stem.
                name: name.or(if sd.meta(tw::meta_keys::METADATA).is_some() || sd.compact_metadata.is_some() { None } else { stem }),
                source: Some(format!("{file} (sha256 {})", &tw::sha256_hex(&bytes)[..16])),
                target: match target {
                    As::Auto => tw::Target::Auto,
                    As::Svr => tw::Target::Svr,
                    As::Ae => tw::Target::Ae,
                },
                force,
            };
            let (out, report) = match tw::convert(&sd, &opts) {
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
        Cmd::Inspect { input, sha256, json } => inspect(&input, sha256, json),
        Cmd::Verify { input, json } => {
            let bytes = read(&input)?;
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
            let problems = tw::verify(&sd);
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
        Cmd::Export { input, output } => {
            let bytes = read(&input)?;
            let w = Weights::from_bytes(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", input.display()))?;
            let st = tw::export_safetensors(&w)?;
            write(&output, &st)?;
            println!("wrote {} ({} bytes): authors' key names, identity batch norms (bit-exact on re-import)", output.display(), st.len());
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn inspect(input: &Path, sha: bool, as_json: bool) -> Result<ExitCode> {
    let bytes = read(input)?;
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
