//! The crate's error type: an opaque [`Error`] with a stable, `#[non_exhaustive]` [`ErrorKind`] and a
//! human-readable message that names what was wrong (a tensor, an offset, an option).

use alloc::collections::VecDeque;
use alloc::string::String;
use alloc::vec::Vec;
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
    /// An allocation failed: the allocator refused it (a memory cap or `ulimit -v`, a small
    /// embedded heap, wasm memory that may not grow) or its size does not fit the address space.
    /// The message says what was being allocated and how many bytes, e.g. `out of memory:
    /// 67108864 bytes for the encoder's layer1.0.conv1 output`. Nothing is left half-done: the
    /// engine and its inputs stay usable, and a smaller input or model may succeed.
    OutOfMemory,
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
            ErrorKind::OutOfMemory => "out-of-memory",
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

// Fallible allocation (issue #27). Every buffer of the inference path whose size follows the
// input, the options or the model (anything that can reach 64 KiB for an accepted input) is
// reserved through these, once per buffer, so an allocator that refuses gives an
// `ErrorKind::OutOfMemory` error instead of `handle_alloc_error`'s abort. `what` names the buffer
// for the message; it is only formatted when the allocation fails.

/// The [`ErrorKind::OutOfMemory`] error for `bytes` bytes of `what`.
#[cold]
#[inline(never)]
pub(crate) fn oom(bytes: usize, what: &dyn fmt::Display) -> Error {
    Error::new(ErrorKind::OutOfMemory, alloc::format!("out of memory: {bytes} bytes for {what}"))
}

/// Bytes of `n` values of `T` (saturating: an overflowing request is reported as `usize::MAX`).
fn bytes_of<T>(n: usize) -> usize {
    n.saturating_mul(core::mem::size_of::<T>())
}

/// `v.try_reserve_exact(additional)`: room for exactly `additional` more values.
pub(crate) fn try_reserve_exact<T>(v: &mut Vec<T>, additional: usize, what: impl fmt::Display) -> Result<()> {
    v.try_reserve_exact(additional).map_err(|_| oom(bytes_of::<T>(v.len().saturating_add(additional)), &what))
}

/// `v.try_reserve(additional)`: room for `additional` more values with `Vec`'s amortized growth
/// (for buffers that grow and are reused: the kernels' scratch).
pub(crate) fn try_reserve<T>(v: &mut Vec<T>, additional: usize, what: impl fmt::Display) -> Result<()> {
    v.try_reserve(additional).map_err(|_| oom(bytes_of::<T>(v.len().saturating_add(additional)), &what))
}

/// An empty vector with room for exactly `n` values (`Vec::with_capacity`).
pub(crate) fn try_with_capacity<T>(n: usize, what: impl fmt::Display) -> Result<Vec<T>> {
    let mut v = Vec::new();
    try_reserve_exact(&mut v, n, what)?;
    Ok(v)
}

/// `n` copies of `value` (`vec![value; n]`).
pub(crate) fn try_vec<T: Clone>(n: usize, value: T, what: impl fmt::Display) -> Result<Vec<T>> {
    let mut v = try_with_capacity(n, what)?;
    v.resize(n, value);
    Ok(v)
}

/// A copy of `s` (`s.to_vec()`).
pub(crate) fn try_to_vec<T: Clone>(s: &[T], what: impl fmt::Display) -> Result<Vec<T>> {
    let mut v = try_with_capacity(s.len(), what)?;
    v.extend_from_slice(s);
    Ok(v)
}

/// `iter.collect()` for an iterator that knows its length: one exact reservation, then the values.
pub(crate) fn try_collect<I>(iter: I, what: impl fmt::Display) -> Result<Vec<I::Item>>
where
    I: IntoIterator,
    I::IntoIter: ExactSizeIterator,
{
    let iter = iter.into_iter();
    let mut v = try_with_capacity(iter.len(), what)?;
    v.extend(iter);
    Ok(v)
}

/// `v.push(x)` for vectors whose final length is not known in advance (search stacks, component
/// lists): when full, the vector grows by `Vec`'s amortized policy through a fallible reservation.
#[inline]
pub(crate) fn try_push<T>(v: &mut Vec<T>, x: T, what: impl fmt::Display) -> Result<()> {
    if v.len() == v.capacity() {
        try_reserve(v, 1, what)?;
    }
    v.push(x);
    Ok(())
}

/// An empty queue with room for exactly `n` values.
pub(crate) fn try_deque<T>(n: usize, what: impl fmt::Display) -> Result<VecDeque<T>> {
    let mut q = VecDeque::new();
    q.try_reserve_exact(n).map_err(|_| oom(bytes_of::<T>(n), &what))?;
    Ok(q)
}

/// The value of a fallible allocation for the public helpers that keep an infallible signature
/// (kernels, topology, mesh writers called directly): an allocation failure there panics with the
/// message instead of aborting. The engine's paths use the fallible versions and return the error.
#[track_caller]
pub(crate) fn expect_alloc<T>(r: Result<T>) -> T {
    match r {
        Ok(v) => v,
        Err(e) => panic!("tmnet-lite: {e}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn out_of_memory_has_its_stable_name_and_says_what_and_how_much() {
        // The wasm bindings report `as_str` as a TmnetError's `kind`; the C API maps the kind to
        // TMNET_RESULT_OUT_OF_MEMORY (113).
        assert_eq!(ErrorKind::OutOfMemory.as_str(), "out-of-memory");
        let e = oom(67108864, &"the encoder's layer1.0.conv1 output");
        assert_eq!(e.kind(), ErrorKind::OutOfMemory);
        assert_eq!(e.to_string(), "out-of-memory error: out of memory: 67108864 bytes for the encoder's layer1.0.conv1 output");
    }

    #[test]
    fn a_request_the_allocator_cannot_meet_is_an_error() {
        // More than isize::MAX bytes: `try_reserve` refuses before asking the allocator.
        let e = try_vec(usize::MAX / 2, 0u32, "a test buffer").unwrap_err();
        assert_eq!(e.kind(), ErrorKind::OutOfMemory);
        assert!(e.message().ends_with(" bytes for a test buffer"), "{e}");
        let mut v: Vec<u8> = Vec::new();
        assert!(try_push(&mut v, 1, "x").is_ok() && v == [1]);
        assert_eq!(try_collect([1u8, 2, 3].iter().copied(), "x").unwrap(), [1, 2, 3]);
        assert_eq!(try_deque::<u32>(usize::MAX / 2, "q").unwrap_err().kind(), ErrorKind::OutOfMemory);
    }
}
