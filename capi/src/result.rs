//! Result codes, their static messages, and the calling thread's last-error message.

use std::os::raw::{c_char, c_int};

use crate::ffi::{self, Failure, FfiResult};

/// What a call returned. The numeric values are stable: a code keeps its value in every later
/// version, and new codes only get new values. 1..=99 are API-level conditions (arguments, handles,
/// buffers, I/O, panics); 100..=199 mirror the engine's error kinds.
///
/// Every failing call also sets the calling thread's detailed message, which says what exactly was
/// wrong (an argument, a tensor, an offset): see `tmnet_last_error_message`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum tmnet_result {
    /// Success.
    Ok = 0,
    /// A required pointer argument was NULL.
    NullArgument = 1,
    /// An argument is malformed: an options struct whose `struct_size` is not the size this library
    /// was built with (not initialised by its `_default` function), an unknown pixel or mesh format
    /// code, a misaligned pointer, a string that is not valid UTF-8 where UTF-8 is needed.
    InvalidArgument = 2,
    /// A handle that is not live: already freed, never returned by this library, or a handle of
    /// another kind (e.g. an engine passed where a mesh is expected). The pointer was not dereferenced.
    InvalidHandle = 3,
    /// A caller buffer is smaller than the output; nothing was written. The size functions say how
    /// large it must be.
    BufferTooSmall = 4,
    /// Reading or writing a file failed (the message has the path and the OS error).
    Io = 5,
    /// A panic inside the library was caught at the API boundary. The library stays usable, but this
    /// is a bug: please report the message.
    Panic = 6,
    /// The weights file is malformed: bad magic, truncated, out-of-range offsets, bad UTF-8.
    Format = 100,
    /// The weights file's major version is newer than this library reads.
    UnsupportedVersion = 101,
    /// The checksum stored in the weights file does not match its contents.
    Checksum = 102,
    /// A tensor the model needs is absent from the weights file.
    MissingTensor = 103,
    /// A tensor has the wrong shape or dtype for the architecture the file declares.
    ShapeMismatch = 104,
    /// The architecture metadata is missing, inconsistent or unsupported.
    Config = 105,
    /// The input image is unusable: zero size, a stride smaller than a row, a buffer shorter than
    /// `stride * (height - 1) + width * channels`.
    InvalidImage = 106,
    /// An option is out of range (stages, thresholds, sample count, instruction set...).
    InvalidOptions = 107,
    /// The input point cloud is unusable.
    InvalidPoints = 108,
    /// A mesh operation met a degenerate or corrupted mesh (non-finite vertices, bad indices).
    DegenerateMesh = 109,
    /// A limit on untrusted input was exceeded (image pixels, tensor count or size).
    LimitExceeded = 110,
    /// The framing's mask is unusable: a mask of the wrong length, or no object pixel in it (a
    /// given mask that is all background, a fully transparent image).
    InvalidMask = 111,
    /// The segmentation prompt is unusable: a box outside the image, of zero or negative size or
    /// with a non-finite coordinate; strokes of the wrong length or with a value other than 0, 1, 2.
    InvalidPrompt = 112,
    /// An allocation failed (a memory cap or `ulimit -v`, a small heap): the message says what was
    /// being allocated and how many bytes. The library and its handles stay usable; a smaller
    /// image, point cloud, sample count or model may succeed.
    OutOfMemory = 113,
    /// An engine error of a kind this version of the C API does not know yet.
    Other = 199,
}

impl tmnet_result {
    /// Every code, in numeric order. (A function, not an associated const, so that cbindgen does
    /// not export it.)
    pub fn all() -> [tmnet_result; 22] {
        [
            tmnet_result::Ok,
            tmnet_result::NullArgument,
            tmnet_result::InvalidArgument,
            tmnet_result::InvalidHandle,
            tmnet_result::BufferTooSmall,
            tmnet_result::Io,
            tmnet_result::Panic,
            tmnet_result::Format,
            tmnet_result::UnsupportedVersion,
            tmnet_result::Checksum,
            tmnet_result::MissingTensor,
            tmnet_result::ShapeMismatch,
            tmnet_result::Config,
            tmnet_result::InvalidImage,
            tmnet_result::InvalidOptions,
            tmnet_result::InvalidPoints,
            tmnet_result::DegenerateMesh,
            tmnet_result::LimitExceeded,
            tmnet_result::InvalidMask,
            tmnet_result::InvalidPrompt,
            tmnet_result::OutOfMemory,
            tmnet_result::Other,
        ]
    }

    /// The code of an engine error kind.
    pub fn from_kind(kind: tmnet_lite::ErrorKind) -> Self {
        use tmnet_lite::ErrorKind as K;
        match kind {
            K::Format => tmnet_result::Format,
            K::UnsupportedVersion => tmnet_result::UnsupportedVersion,
            K::Checksum => tmnet_result::Checksum,
            K::MissingTensor => tmnet_result::MissingTensor,
            K::ShapeMismatch => tmnet_result::ShapeMismatch,
            K::Config => tmnet_result::Config,
            K::InvalidImage => tmnet_result::InvalidImage,
            K::InvalidOptions => tmnet_result::InvalidOptions,
            K::InvalidPoints => tmnet_result::InvalidPoints,
            K::DegenerateMesh => tmnet_result::DegenerateMesh,
            K::LimitExceeded => tmnet_result::LimitExceeded,
            K::InvalidMask => tmnet_result::InvalidMask,
            K::InvalidPrompt => tmnet_result::InvalidPrompt,
            K::OutOfMemory => tmnet_result::OutOfMemory,
            _ => tmnet_result::Other,
        }
    }

    /// The code with numeric value `code`, if there is one.
    pub fn from_code(code: c_int) -> Option<Self> {
        Self::all().into_iter().find(|r| *r as c_int == code)
    }

    /// The static message (NUL-terminated).
    pub fn message(self) -> &'static std::ffi::CStr {
        match self {
            tmnet_result::Ok => c"ok",
            tmnet_result::NullArgument => c"a required pointer argument is NULL",
            tmnet_result::InvalidArgument => c"an argument is malformed",
            tmnet_result::InvalidHandle => c"the handle is not live (freed, foreign, or of another kind)",
            tmnet_result::BufferTooSmall => c"the buffer is too small; nothing was written",
            tmnet_result::Io => c"file input/output failed",
            tmnet_result::Panic => c"internal error: a panic was caught at the API boundary",
            tmnet_result::Format => c"the weights file is malformed",
            tmnet_result::UnsupportedVersion => c"the weights file version is not supported",
            tmnet_result::Checksum => c"the weights file checksum does not match",
            tmnet_result::MissingTensor => c"a tensor is missing from the weights file",
            tmnet_result::ShapeMismatch => c"a tensor has the wrong shape or dtype",
            tmnet_result::Config => c"the model configuration is invalid",
            tmnet_result::InvalidImage => c"the input image is invalid",
            tmnet_result::InvalidOptions => c"an option is out of range",
            tmnet_result::InvalidPoints => c"the input point cloud is invalid",
            tmnet_result::DegenerateMesh => c"the mesh is degenerate",
            tmnet_result::LimitExceeded => c"a limit on untrusted input was exceeded",
            tmnet_result::InvalidMask => c"the framing mask is invalid or empty",
            tmnet_result::InvalidPrompt => c"the segmentation box or strokes are invalid",
            tmnet_result::OutOfMemory => c"out of memory: an allocation failed",
            tmnet_result::Other => c"engine error",
        }
    }
}

/// The static English message of result code `code` (a `tmnet_result` value): a NUL-terminated
/// string that is never NULL and never freed. An unknown code gives "unknown result code".
/// For the details of a failure, use `tmnet_last_error_message` instead.
///
/// Thread safety: may be called from any thread at any time.
#[no_mangle]
pub extern "C" fn tmnet_result_message(code: c_int) -> *const c_char {
    ffi::guard_value(c"unknown result code".as_ptr(), || match tmnet_result::from_code(code) {
        Some(r) => r.message().as_ptr(),
        None => c"unknown result code".as_ptr(),
    })
}

/// Length in bytes (without the terminating NUL) of the calling thread's last error message: the
/// detailed message of the most recent call on this thread that failed, or 0 if that call
/// succeeded. A buffer of `tmnet_last_error_length() + 1` bytes holds it.
///
/// Every function except `tmnet_last_error_length`, `tmnet_last_error_message`,
/// `tmnet_result_message` and `tmnet_version` replaces the message: with the details on failure,
/// with the empty message on success.
///
/// Thread safety: may be called from any thread; the message is per thread.
#[no_mangle]
pub extern "C" fn tmnet_last_error_length() -> usize {
    ffi::guard_value(0, ffi::last_error_len)
}

/// Copy the calling thread's last error message (see `tmnet_last_error_length`) into `buf` as a
/// NUL-terminated string and write its length without the NUL to `*out_written`. `buf` must hold
/// at least `tmnet_last_error_length() + 1` bytes (`len`), otherwise the result is
/// `TMNET_RESULT_BUFFER_TOO_SMALL` and nothing is written. This function never changes the last
/// error, not even when it fails.
///
/// The message starts with the name of the function that failed, e.g.
/// `tmnet_engine_new_from_memory: format error: tensor table truncated: need 4 bytes at offset 12`.
///
/// Thread safety: may be called from any thread; the message is per thread.
///
/// # Safety
///
/// `buf` must be NULL or valid for writes of `len` bytes; `out_written` must be NULL or valid for
/// one write.
#[no_mangle]
pub unsafe extern "C" fn tmnet_last_error_message(buf: *mut c_char, len: usize, out_written: *mut usize) -> tmnet_result {
    ffi::guard_keep_error(|| -> FfiResult {
        let dst = ffi::out_ptr(buf.cast::<u8>(), "buf")?;
        let written = ffi::out_ptr(out_written, "out_written")?;
        ffi::with_last_error(|msg| {
            if msg.len() >= len {
                return Err(Failure::new(
                    tmnet_result::BufferTooSmall,
                    format!("the buffer holds {len} bytes, the message needs {}", msg.len() + 1),
                ));
            }
            // Safety: the caller guarantees `buf` is valid for `len` bytes, and msg.len() + 1 <= len;
            // `msg` is the thread-local Rust string, which cannot overlap the caller's buffer.
            unsafe {
                std::ptr::copy_nonoverlapping(msg.as_ptr(), dst, msg.len());
                dst.add(msg.len()).write(0);
                written.write(msg.len());
            }
            Ok(())
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_engine_error_kind_has_its_own_code() {
        use tmnet_lite::ErrorKind as K;
        let kinds = [
            (K::Format, 100),
            (K::UnsupportedVersion, 101),
            (K::Checksum, 102),
            (K::MissingTensor, 103),
            (K::ShapeMismatch, 104),
            (K::Config, 105),
            (K::InvalidImage, 106),
            (K::InvalidOptions, 107),
            (K::InvalidPoints, 108),
            (K::DegenerateMesh, 109),
            (K::LimitExceeded, 110),
            (K::InvalidMask, 111),
            (K::InvalidPrompt, 112),
            (K::OutOfMemory, 113),
        ];
        for (kind, code) in kinds {
            let r = tmnet_result::from_kind(kind);
            assert_eq!(r as c_int, code, "{kind:?}");
            assert_eq!(tmnet_result::from_code(code), Some(r));
            assert_ne!(r, tmnet_result::Other, "{kind:?}");
        }
    }

    #[test]
    fn an_allocation_failure_maps_to_out_of_memory_with_its_message() {
        let e = tmnet_lite::Error::new(tmnet_lite::ErrorKind::OutOfMemory, "out of memory: 67108864 bytes for the encoder's conv1 output");
        let f = Failure::from(e);
        assert_eq!(f.code, tmnet_result::OutOfMemory);
        assert_eq!(f.code as c_int, 113);
        assert!(f.message.contains("out-of-memory error: out of memory: 67108864 bytes"), "{}", f.message);
        assert_eq!(tmnet_result::OutOfMemory.message().to_str().unwrap(), "out of memory: an allocation failed");
        // Safety: the function returns a static NUL-terminated string.
        let msg = unsafe { std::ffi::CStr::from_ptr(tmnet_result_message(113)) };
        assert_eq!(msg, tmnet_result::OutOfMemory.message());
    }
}
