//! JSON pieces shared by the commands.

use serde::Serialize;
use tmnet_lite::Timings;

use crate::exit::CliError;

/// Which model ran.
#[derive(Debug, Clone, Serialize)]
pub struct ModelJson {
    pub name: String,
    /// `--model` path, `$TMNET_MODEL` path, "bundled", or the path found by searching.
    pub source: String,
    pub path: Option<String>,
    pub checksum: String,
    pub version: String,
    pub input_size: usize,
    pub stages: usize,
}

/// Milliseconds: the engine's per-stage timings plus the CLI's own steps.
#[derive(Debug, Clone, Serialize)]
pub struct TimingsJson {
    /// Reading and parsing the model file and building the engine (once per run).
    pub model_load: f64,
    /// Reading and decoding the image file.
    pub decode: f64,
    /// Mask, crop, composite and resize (`--save-input` included).
    pub frame: f64,
    pub encoder: f64,
    pub deform1: f64,
    pub sample1: f64,
    pub estimate1: f64,
    pub prune1: f64,
    pub deform2: f64,
    pub sample2: f64,
    pub estimate2: f64,
    pub prune2: f64,
    pub refine: f64,
    /// The engine's total (encoder to refinement).
    pub reconstruct: f64,
    /// `--closed` surface reconstruction (0 without it).
    pub closed: f64,
    /// Encoding and writing the output file(s).
    pub write: f64,
    /// Everything for this input except the model load.
    pub total: f64,
}

impl TimingsJson {
    pub fn new(t: &Timings, model_load: f64, decode: f64, frame: f64, closed: f64, write: f64, total: f64) -> Self {
        TimingsJson {
            model_load,
            decode,
            frame,
            encoder: t.encoder_ms,
            deform1: t.deform1_ms,
            sample1: t.sample1_ms,
            estimate1: t.estimate1_ms,
            prune1: t.prune1_ms,
            deform2: t.deform2_ms,
            sample2: t.sample2_ms,
            estimate2: t.estimate2_ms,
            prune2: t.prune2_ms,
            refine: t.refine_ms,
            reconstruct: t.total_ms,
            closed,
            write,
            total,
        }
    }
}

/// `{"code": 3, "name": "input", "message": "..."}`.
#[derive(Debug, Serialize)]
pub struct ErrorJson {
    pub code: i32,
    pub name: &'static str,
    pub message: String,
}

impl From<&CliError> for ErrorJson {
    fn from(e: &CliError) -> Self {
        ErrorJson { code: e.code as i32, name: e.code.name(), message: format!("{:#}", e.error) }
    }
}
