//! The subcommands.

pub mod bench;
#[cfg(feature = "data")]
pub mod data;
#[cfg(feature = "eval")]
pub mod eval;
pub mod inspect;
pub mod reconstruct;
#[cfg(feature = "train")]
pub mod train;

use tmnet_lite::{Engine, EngineOptions, Isa, Precision, ReconstructOptions, DEFAULT_SEED};

use crate::args::{EngineArgs, PipelineArgs};
use crate::exit::{CliError, CliResult, Code};
use crate::model;
use crate::report::ModelJson;

/// Load the model (see [`model::load`]) and build the engine.
pub fn load_engine(a: &EngineArgs) -> CliResult<(Engine<'static>, ModelJson)> {
    let isa = match &a.isa {
        None => None,
        Some(name) => {
            let isa = Isa::from_name(name).ok_or_else(|| CliError::msg(Code::Usage, format!("--isa {name}: unknown instruction set (generic, avx2, avx512, neon, simd128)")))?;
            if !isa.is_available() {
                return Err(CliError::msg(Code::Usage, format!("--isa {name}: not available on this machine")));
            }
            Some(isa)
        }
    };
    let precision = if a.precision == "bf16" { tmnet_lite::Precision::Bf16 } else { tmnet_lite::Precision::F32 };
    if precision == tmnet_lite::Precision::Bf16 {
        check_bf16(isa)?;
    }
    let (weights, source) = model::load(a.model.as_deref())?;
    let (major, minor) = weights.version();
    let checksum = format!("{:016x}", weights.checksum());
    let engine = Engine::new(weights, EngineOptions { isa, threads: a.threads, clock: None, precision })
        .map_err(|e| CliError::msg(crate::exit::model_code(&e), format!("model {}: {e}", source.describe())))?;
    let cfg = engine.config();
    let path = match &source {
        model::Source::Flag { path } | model::Source::Env { path } | model::Source::Search { path } => Some(path.display().to_string()),
        model::Source::Bundled => None,
    };
    let m = ModelJson {
        name: cfg.name.clone(),
        source: match &source {
            model::Source::Flag { .. } => "flag",
            model::Source::Env { .. } => "env",
            model::Source::Bundled => "bundled",
            model::Source::Search { .. } => "search",
        }
        .to_string(),
        path,
        checksum,
        version: format!("{major}.{minor}"),
        input_size: cfg.input_size,
        stages: cfg.stages,
    };
    Ok((engine, m))
}

/// `--precision bf16` on a machine (or with an `--isa` / `TMNET_ISA`) that cannot run it: a usage
/// error (exit 2) naming what is missing, before the model is read. The engine would refuse it too
/// (`InvalidOptions`), but that error would be reported as the model's (exit 5).
fn check_bf16(isa: Option<Isa>) -> CliResult<()> {
    if !Precision::Bf16.is_available() {
        return Err(CliError::msg(
            Code::Usage,
            format!(
                "--precision bf16 needs an x86-64 CPU with AVX512-BF16 (and AVX-512F/BW/VL); this machine lacks {}: use --precision f32",
                missing_bf16_features()
            ),
        ));
    }
    let chosen = isa.unwrap_or_else(Isa::detect);
    if chosen != Isa::Avx512 {
        let how = if isa.is_some() { "--isa" } else { "TMNET_ISA" };
        return Err(CliError::msg(Code::Usage, format!("--precision bf16 runs only with the avx512 instruction set, but {how} chose '{}'", chosen.name())));
    }
    Ok(())
}

/// The instruction sets the bf16 heads need that this CPU does not report.
fn missing_bf16_features() -> String {
    #[cfg(target_arch = "x86_64")]
    {
        let have = [
            ("avx512bf16", std::arch::is_x86_feature_detected!("avx512bf16")),
            ("avx512f", std::arch::is_x86_feature_detected!("avx512f")),
            ("avx512bw", std::arch::is_x86_feature_detected!("avx512bw")),
            ("avx512vl", std::arch::is_x86_feature_detected!("avx512vl")),
            ("avx2", std::arch::is_x86_feature_detected!("avx2")),
            ("fma", std::arch::is_x86_feature_detected!("fma")),
        ];
        let missing: Vec<&str> = have.iter().filter(|(_, ok)| !ok).map(|(n, _)| *n).collect();
        if missing.is_empty() {
            "the instruction sets it needs".to_string()
        } else {
            missing.join(", ")
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        format!("x86-64 (this is {})", std::env::consts::ARCH)
    }
}

/// The engine options from the flags.
pub fn reconstruct_options(p: &PipelineArgs, keep_stages: bool) -> CliResult<ReconstructOptions> {
    let tau = match &p.tau {
        None => None,
        Some(v) if v.len() == 2 && v.iter().all(|t| t.is_finite() && *t >= 0.0) => Some([v[0], v[1]]),
        Some(v) => return Err(CliError::msg(Code::Usage, format!("--tau {v:?}: give two non-negative numbers, e.g. --tau 0.1,0.05"))),
    };
    Ok(ReconstructOptions {
        stages: p.stages.map(|s| s as usize),
        prune: !p.no_prune,
        tau,
        num_samples: p.samples,
        min_samples_per_face: p.min_samples_per_face,
        seed: p.seed.unwrap_or(DEFAULT_SEED),
        keep_stages,
    })
}
