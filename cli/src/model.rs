//! Finding and loading the model.
//!
//! Order: `--model FILE`, else `$TMNET_MODEL`, else the model embedded at build time (feature
//! `bundled-model`, when `models/tmnet-lite-default.tmw` existed), else
//! `models/tmnet-lite-default.tmw` in the current directory or next to / above the executable.

use std::path::{Path, PathBuf};

use tmnet_lite::Weights;

use crate::exit::{model_code, CliError, CliResult, Code};

/// The default model's file name, relative to the repository root.
pub const DEFAULT_MODEL: &str = "models/tmnet-lite-default.tmw";

/// Where the model came from.
#[derive(Debug, Clone, serde::Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Source {
    /// `--model`.
    Flag { path: PathBuf },
    /// `$TMNET_MODEL`.
    Env { path: PathBuf },
    /// Embedded in the binary.
    Bundled,
    /// Found by searching for [`DEFAULT_MODEL`].
    Search { path: PathBuf },
}

impl Source {
    pub fn describe(&self) -> String {
        match self {
            Source::Flag { path } => path.display().to_string(),
            Source::Env { path } => format!("{} (from $TMNET_MODEL)", path.display()),
            Source::Bundled => "the bundled default model".to_string(),
            Source::Search { path } => path.display().to_string(),
        }
    }
}

#[cfg(tmnet_bundled_model)]
mod bundled {
    #[repr(C, align(64))]
    struct Aligned<T: ?Sized>(T);
    static MODEL: &Aligned<[u8]> = &Aligned(*include_bytes!(env!("TMNET_BUNDLED_MODEL_PATH")));
    pub fn bytes() -> Option<&'static [u8]> {
        Some(&MODEL.0)
    }
}

#[cfg(not(tmnet_bundled_model))]
mod bundled {
    pub fn bytes() -> Option<&'static [u8]> {
        None
    }
}

/// True when this binary carries the default model.
pub fn has_bundled() -> bool {
    bundled::bytes().is_some()
}

fn search_default() -> Vec<PathBuf> {
    let mut c = vec![PathBuf::from(DEFAULT_MODEL)];
    if let Ok(exe) = std::env::current_exe() {
        for dir in exe.ancestors().skip(1) {
            c.push(dir.join(DEFAULT_MODEL));
        }
    }
    c
}

fn read(path: &Path, source: Source) -> CliResult<(Weights<'static>, Source)> {
    let bytes = tmnet_lite_fsio::read_bounded(path, crate::files::MODEL_LIMIT)
        .map_err(|e| CliError::msg(Code::Model, format!("model {}: {}", source.describe(), e.kind)))?;
    let w = Weights::from_vec(bytes).map_err(|e| CliError::msg(model_code(&e), format!("model {}: {e}", source.describe())))?;
    Ok((w, source))
}

/// The file [`load`] would read for `flag` (none for the bundled model, or when nothing is found).
pub fn input_path(flag: Option<&Path>) -> Option<PathBuf> {
    if let Some(p) = flag {
        return Some(p.to_path_buf());
    }
    if let Some(p) = std::env::var_os("TMNET_MODEL").filter(|v| !v.is_empty()) {
        return Some(PathBuf::from(p));
    }
    if bundled::bytes().is_some() {
        return None;
    }
    search_default().into_iter().find(|p| p.is_file())
}

/// Resolve and parse the model.
pub fn load(flag: Option<&Path>) -> CliResult<(Weights<'static>, Source)> {
    if let Some(p) = flag {
        return read(p, Source::Flag { path: p.to_path_buf() });
    }
    if let Some(p) = std::env::var_os("TMNET_MODEL").filter(|v| !v.is_empty()) {
        let p = PathBuf::from(p);
        return read(&p.clone(), Source::Env { path: p });
    }
    if let Some(b) = bundled::bytes() {
        let w = Weights::from_static(b).map_err(|e| CliError::msg(model_code(&e), format!("the bundled model: {e}")))?;
        return Ok((w, Source::Bundled));
    }
    let tried = search_default();
    for p in &tried {
        if p.is_file() {
            return read(p, Source::Search { path: p.clone() });
        }
    }
    Err(CliError::msg(
        Code::Model,
        format!(
            "no model given and none found: pass --model FILE or set TMNET_MODEL (this binary was built without a bundled model; \
             looked for {DEFAULT_MODEL} in the current directory and above the executable)"
        ),
    ))
}
