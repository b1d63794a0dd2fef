//! The crate's error type: an opaque [`Error`] with a stable, `#[non_exhaustive]` [`ErrorKind`] and a
//! human-readable message that names what was wrong (a tensor, an offset, an option).

use alloc::string::String;
use core::fmt;

/// What went wrong, in a form a program can match on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// The weights file is malformed: bad magic, truncated, out-of-range offsets, bad UTF-8.
    Format,
    /// The weights file's major version is newer than this reader.
    UnsupportedVersion,
    /// The checksum stored in the weights file does not match its contents.
    Checksum,
    /// A tensor the model needs is absent from the weights file.
    MissingTensor,
    /// A tensor has the wrong shape or dtype for the declared architecture.
    ShapeMismatch,
    /// The architecture metadata is missing, inconsistent or unsupported.
    Config,
    /// The input image is unusable (zero size, buffer length does not match, too many pixels).
    InvalidImage,
    /// A mask given with an image is unusable (not one value per pixel, non-finite values, no object
    /// pixel), or an image's own alpha mask is empty.
    InvalidMask,
    /// An option is out of range (threshold, sample count, stage count...).
    InvalidOptions,
    /// The input point cloud is unusable (empty, non-finite coordinates, too many points).
    InvalidPoints,
    /// A mesh operation met a degenerate or corrupted mesh (zero total area, non-finite vertices).
    DegenerateMesh,
    /// A limit on untrusted input was exceeded (tensor count, tensor size, pixels).
    LimitExceeded,
    /// A segmentation prompt is unusable: the box lies outside the image, has zero area, a negative
    /// size or a non-finite coordinate, or the stroke buffer has the wrong length or an unknown value.
    InvalidPrompt,
}

impl ErrorKind {
    /// A short, stable, lower-case name (used by the C and wasm bindings).
    pub fn as_str(self) -> &'static str {
        match self {
            ErrorKind::Format => "format",
            ErrorKind::UnsupportedVersion => "unsupported-version",
            ErrorKind::Checksum => "checksum",
            ErrorKind::MissingTensor => "missing-tensor",
            ErrorKind::ShapeMismatch => "shape-mismatch",
            ErrorKind::Config => "config",
            ErrorKind::InvalidImage => "invalid-image",
            ErrorKind::InvalidMask => "invalid-mask",
            ErrorKind::InvalidOptions => "invalid-options",
            ErrorKind::InvalidPoints => "invalid-points",
            ErrorKind::DegenerateMesh => "degenerate-mesh",
            ErrorKind::LimitExceeded => "limit-exceeded",
            ErrorKind::InvalidPrompt => "invalid-prompt",
        }
    }
}

/// An error from the tmnet-lite core.
#[derive(Clone, PartialEq, Eq)]
pub struct Error {
    kind: ErrorKind,
    message: String,
}

/// `Result` with the crate's [`Error`].
pub type Result<T> = core::result::Result<T, Error>;

impl Error {
    /// A new error of `kind` with a message saying what was wrong.
    pub fn new(kind: ErrorKind, message: impl Into<String>) -> Self {
        Error { kind, message: message.into() }
    }

    /// The machine-readable kind.
    pub fn kind(&self) -> ErrorKind {
        self.kind
    }

    /// The human-readable message (without the kind prefix).
    pub fn message(&self) -> &str {
        &self.message
    }

    /// Prefix the message with more context, e.g. the tensor or stage that failed.
    pub fn context(mut self, ctx: impl fmt::Display) -> Self {
        self.message = alloc::format!("{ctx}: {}", self.message);
        self
    }
}

impl fmt::Debug for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Error({}: {})", self.kind.as_str(), self.message)
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} error: {}", self.kind.as_str(), self.message)
    }
}

impl core::error::Error for Error {}

/// Shorthand used throughout the crate: `bail!(Kind, "fmt", args)`.
macro_rules! bail {
    ($kind:ident, $($arg:tt)*) => {
        return Err($crate::error::Error::new($crate::error::ErrorKind::$kind, alloc::format!($($arg)*)))
    };
}
pub(crate) use bail;

/// Build an error without returning it.
macro_rules! err {
    ($kind:ident, $($arg:tt)*) => {
        $crate::error::Error::new($crate::error::ErrorKind::$kind, alloc::format!($($arg)*))
    };
}
pub(crate) use err;
