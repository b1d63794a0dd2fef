//! The library's error type: an opaque [`ImportError`] with a matchable [`ImportErrorKind`], a message
//! that names the key, entry or byte offset at fault, and (for verification failures) every
//! [`Problem`] found at once.

use std::fmt;

/// What went wrong, in a form a program can match on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ImportErrorKind {
    /// The input is not any format this tool reads (unknown magic / leading bytes).
    UnknownFormat,
    /// The input is malformed: bad structure, bad UTF-8, inconsistent sizes.
    Format,
    /// The input ends before a structure it declares (the message gives the offset).
    Truncated,
    /// A pickle references a global that a state_dict never needs (the message names it).
    ForbiddenGlobal,
    /// A valid input uses a feature this reader does not implement (compressed zip entries,
    /// big-endian data, unknown pickle opcodes...).
    Unsupported,
    /// A declared size or count exceeds a documented limit on untrusted input.
    LimitExceeded,
    /// The checkpoint's keys match no known layout.
    UnknownLayout,
    /// A key the layout needs is absent.
    MissingKey,
    /// A tensor has the wrong shape or dtype.
    ShapeMismatch,
    /// Verification found problems; see [`ImportError::problems`].
    Invalid,
    /// A head the requested model needs was never trained (e.g. a subnet-1 checkpoint asked for
    /// three stages).
    Untrained,
    /// An option is out of range or contradicts the input.
    InvalidOptions,
    /// The tmnet-lite core rejected something (the compact file, or the configuration).
    Core,
    /// An export could not be made bit-exact (an internal invariant; should never happen).
    NotExact,
}

impl ImportErrorKind {
    /// A short, stable, lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            ImportErrorKind::UnknownFormat => "unknown-format",
            ImportErrorKind::Format => "format",
            ImportErrorKind::Truncated => "truncated",
            ImportErrorKind::ForbiddenGlobal => "forbidden-global",
            ImportErrorKind::Unsupported => "unsupported",
            ImportErrorKind::LimitExceeded => "limit-exceeded",
            ImportErrorKind::UnknownLayout => "unknown-layout",
            ImportErrorKind::MissingKey => "missing-key",
            ImportErrorKind::ShapeMismatch => "shape-mismatch",
            ImportErrorKind::Invalid => "invalid",
            ImportErrorKind::Untrained => "untrained",
            ImportErrorKind::InvalidOptions => "invalid-options",
            ImportErrorKind::Core => "core",
            ImportErrorKind::NotExact => "not-exact",
        }
    }
}

/// How serious a [`Problem`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Severity {
    /// Informational (shared storages, ignored keys that are expected to be unused).
    Note,
    /// Suspicious but convertible (untrained heads, unexpected keys).
    Warning,
    /// Conversion cannot proceed.
    Error,
}

impl Severity {
    /// "note", "warning" or "error".
    pub fn as_str(self) -> &'static str {
        match self {
            Severity::Note => "note",
            Severity::Warning => "warning",
            Severity::Error => "error",
        }
    }
}

/// One finding of [`crate::verify`], named by the PyTorch key it concerns.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Problem {
    /// How serious it is.
    pub severity: Severity,
    /// The PyTorch (source) key, when the problem concerns one key.
    pub key: Option<String>,
    /// What is wrong.
    pub message: String,
}

impl Problem {
    pub(crate) fn error(key: Option<&str>, message: impl Into<String>) -> Self {
        Problem { severity: Severity::Error, key: key.map(String::from), message: message.into() }
    }
    pub(crate) fn warning(key: Option<&str>, message: impl Into<String>) -> Self {
        Problem { severity: Severity::Warning, key: key.map(String::from), message: message.into() }
    }
    pub(crate) fn note(key: Option<&str>, message: impl Into<String>) -> Self {
        Problem { severity: Severity::Note, key: key.map(String::from), message: message.into() }
    }
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.key {
            Some(k) => write!(f, "{}: {}: {}", self.severity.as_str(), k, self.message),
            None => write!(f, "{}: {}", self.severity.as_str(), self.message),
        }
    }
}

/// An error from reading, checking, converting or exporting a checkpoint.
#[derive(Clone, PartialEq, Eq)]
pub struct ImportError {
    kind: ImportErrorKind,
    message: String,
    problems: Vec<Problem>,
}

impl ImportError {
    /// A new error.
    pub fn new(kind: ImportErrorKind, message: impl Into<String>) -> Self {
        ImportError { kind, message: message.into(), problems: Vec::new() }
    }

    /// An [`ImportErrorKind::Invalid`] error carrying every problem found.
    pub fn invalid(problems: Vec<Problem>) -> Self {
        let errors = problems.iter().filter(|p| p.severity == Severity::Error).count();
        let mut message = format!("the checkpoint has {errors} problem(s):");
        for p in problems.iter().filter(|p| p.severity == Severity::Error) {
            message.push_str("\n  ");
            message.push_str(&p.to_string());
        }
        ImportError { kind: ImportErrorKind::Invalid, message, problems }
    }

    /// What kind of error this is.
    pub fn kind(&self) -> ImportErrorKind {
        self.kind
    }

    /// The message (names the key, entry or offset at fault).
    pub fn message(&self) -> &str {
        &self.message
    }

    /// For [`ImportErrorKind::Invalid`]: every problem found (errors and warnings).
    pub fn problems(&self) -> &[Problem] {
        &self.problems
    }

    /// Prefix the message with context ("in zip entry 'archive/data.pkl'").
    pub fn context(mut self, ctx: impl fmt::Display) -> Self {
        self.message = format!("{ctx}: {}", self.message);
        self
    }
}

impl fmt::Debug for ImportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "ImportError({}: {})", self.kind.as_str(), self.message)
    }
}

impl fmt::Display for ImportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for ImportError {}

impl From<tmnet_lite::Error> for ImportError {
    fn from(e: tmnet_lite::Error) -> Self {
        ImportError::new(ImportErrorKind::Core, format!("tmnet-lite: {e}"))
    }
}

/// `Result` with [`ImportError`].
pub type Result<T, E = ImportError> = std::result::Result<T, E>;

macro_rules! ierr {
    ($kind:ident, $($arg:tt)*) => {
        $crate::error::ImportError::new($crate::error::ImportErrorKind::$kind, format!($($arg)*))
    };
}
macro_rules! ibail {
    ($kind:ident, $($arg:tt)*) => {
        return Err($crate::error::ierr!($kind, $($arg)*))
    };
}
pub(crate) use {ibail, ierr};
