//! Exit codes (documented in `docs/cli.md`) and the error type that carries one.

use std::fmt;

/// The process exit status of `tmnet-lite`. Stable: scripts may match on these numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Code {
    /// Everything succeeded.
    Ok = 0,
    /// A run-time failure not covered below (reconstruction, surface reconstruction, internal).
    Failure = 1,
    /// Bad command line (unknown flag, bad value, conflicting options). Also clap's own code.
    Usage = 2,
    /// An input image (or mask) is missing, unreadable, corrupt, empty or in an unknown format.
    Input = 3,
    /// An input image is larger than the pixel limit (`--max-pixels`); checked from the header.
    Limit = 4,
    /// The model could not be found, read or loaded (missing file, bad weights, bad architecture).
    Model = 5,
    /// An output file could not be written (nothing is left behind).
    Output = 6,
    /// Out of memory: the engine could not allocate a buffer for this input and model (the core's
    /// `ErrorKind::OutOfMemory`; the message says what and how many bytes). A smaller input, fewer
    /// samples or more memory may succeed.
    Memory = 7,
}

impl Code {
    /// A short stable name, used in `--json` error objects.
    pub fn name(self) -> &'static str {
        match self {
            Code::Ok => "ok",
            Code::Failure => "failure",
            Code::Usage => "usage",
            Code::Input => "input",
            Code::Limit => "limit",
            Code::Model => "model",
            Code::Output => "output",
            Code::Memory => "memory",
        }
    }
}

/// An error with the exit code it maps to.
#[derive(Debug)]
pub struct CliError {
    /// Exit status.
    pub code: Code,
    /// What went wrong (with its context chain).
    pub error: anyhow::Error,
}

impl CliError {
    pub fn new(code: Code, error: impl Into<anyhow::Error>) -> Self {
        CliError { code, error: error.into() }
    }
    pub fn msg(code: Code, msg: impl fmt::Display) -> Self {
        CliError { code, error: anyhow::anyhow!("{msg}") }
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:#}", self.error)
    }
}

impl std::error::Error for CliError {}

pub type CliResult<T> = Result<T, CliError>;

/// Map a core error to an exit code by its kind.
pub fn core_code(e: &tmnet_lite::Error) -> Code {
    use tmnet_lite::ErrorKind as K;
    match e.kind() {
        K::Format | K::UnsupportedVersion | K::Checksum | K::MissingTensor | K::ShapeMismatch | K::Config => Code::Model,
        K::InvalidImage | K::InvalidMask => Code::Input,
        K::LimitExceeded => Code::Limit,
        K::InvalidOptions | K::InvalidPrompt => Code::Usage,
        K::OutOfMemory => Code::Memory,
        _ => Code::Failure,
    }
}

/// The exit code of a core error met while loading a model: [`Code::Model`] (the file is at fault),
/// except an allocation failure, which is [`Code::Memory`] like everywhere else.
pub fn model_code(e: &tmnet_lite::Error) -> Code {
    if e.kind() == tmnet_lite::ErrorKind::OutOfMemory {
        Code::Memory
    } else {
        Code::Model
    }
}

pub fn from_core(e: tmnet_lite::Error, ctx: impl fmt::Display) -> CliError {
    let code = core_code(&e);
    CliError { code, error: anyhow::Error::new(e).context(ctx.to_string()) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tmnet_lite::{Error, ErrorKind};

    #[test]
    fn an_allocation_failure_exits_with_the_memory_code() {
        let e = Error::new(ErrorKind::OutOfMemory, "out of memory: 1048576 bytes for the model input");
        assert_eq!(core_code(&e), Code::Memory);
        assert_eq!((Code::Memory as i32, Code::Memory.name()), (7, "memory"));
        // While loading a model too: the file is not at fault.
        assert_eq!(model_code(&e), Code::Memory);
        assert_eq!(model_code(&Error::new(ErrorKind::Checksum, "checksum mismatch")), Code::Model);
        let c = from_core(e, "chair.png");
        assert_eq!(c.code, Code::Memory);
        assert!(c.to_string().contains("out of memory: 1048576 bytes"), "{c}");
    }
}
