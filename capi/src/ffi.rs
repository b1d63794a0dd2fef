//! The helpers every entry point is built from: the panic boundary, the thread-local last error, and
//! checked conversions of C pointers (NULL and alignment are errors, never UB).

use std::cell::RefCell;
use std::ffi::CStr;
use std::os::raw::c_char;
use std::panic::{catch_unwind, AssertUnwindSafe};

use crate::result::tmnet_result;

/// Why a call failed: the code it returns and the detail for the last-error message.
#[derive(Debug)]
pub(crate) struct Failure {
    pub code: tmnet_result,
    pub message: String,
}

impl Failure {
    pub fn new(code: tmnet_result, message: impl Into<String>) -> Self {
        Failure {
            code,
            message: message.into(),
        }
    }
}

impl From<tmnet_lite::Error> for Failure {
    fn from(e: tmnet_lite::Error) -> Self {
        Failure::new(tmnet_result::from_kind(e.kind()), e.to_string())
    }
}

pub(crate) type FfiResult<T = ()> = Result<T, Failure>;

pub(crate) fn null(arg: &str) -> Failure {
    Failure::new(tmnet_result::NullArgument, format!("argument '{arg}' is NULL"))
}

pub(crate) fn invalid(message: impl Into<String>) -> Failure {
    Failure::new(tmnet_result::InvalidArgument, message)
}

thread_local! {
    /// The detailed message of the last call on this thread (empty after a success). Never holds a
    /// NUL byte, so it can be handed out as a C string.
    static LAST_ERROR: RefCell<String> = const { RefCell::new(String::new()) };
}

fn set_last_error(function: &str, message: &str) {
    let text: String = format!("{function}: {message}")
        .chars()
        .map(|c| if c == '\0' { '?' } else { c })
        .collect();
    // `try_with`: during thread teardown the slot may be gone; the message is then dropped.
    let _ = LAST_ERROR.try_with(|m| *m.borrow_mut() = text);
}

fn clear_last_error() {
    let _ = LAST_ERROR.try_with(|m| m.borrow_mut().clear());
}

pub(crate) fn last_error_len() -> usize {
    LAST_ERROR.try_with(|m| m.borrow().len()).unwrap_or(0)
}

pub(crate) fn with_last_error<R>(f: impl FnOnce(&str) -> R) -> R {
    let msg = LAST_ERROR.try_with(|m| m.borrow().clone()).unwrap_or_default();
    f(&msg)
}

fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "(no message)".to_string()
    }
}

/// The panic boundary of a `tmnet_result` entry point named `function`: runs `f`, records the
/// outcome as the thread's last error (empty on success) and returns its code. A panic becomes
/// `TMNET_RESULT_PANIC`.
pub(crate) fn guard(function: &str, f: impl FnOnce() -> FfiResult) -> tmnet_result {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => {
            clear_last_error();
            tmnet_result::Ok
        }
        Ok(Err(fail)) => {
            set_last_error(function, &fail.message);
            fail.code
        }
        Err(payload) => {
            set_last_error(function, &format!("panic: {}", panic_text(payload.as_ref())));
            tmnet_result::Panic
        }
    }
}

/// [`guard`] for the functions that report on the last error: the last error is left as it is.
pub(crate) fn guard_keep_error(f: impl FnOnce() -> FfiResult) -> tmnet_result {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => tmnet_result::Ok,
        Ok(Err(fail)) => fail.code,
        Err(_) => tmnet_result::Panic,
    }
}

/// The panic boundary of an entry point that returns a value rather than a code: `fallback` if `f`
/// panics. The last error is left as it is.
pub(crate) fn guard_value<T>(fallback: T, f: impl FnOnce() -> T) -> T {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or(fallback)
}

/// A required output pointer: not NULL and aligned for `T`. Nothing is written here; callers write
/// through it only once the whole call has succeeded.
pub(crate) fn out_ptr<T>(p: *mut T, arg: &str) -> FfiResult<*mut T> {
    if p.is_null() {
        return Err(null(arg));
    }
    if !p.is_aligned() {
        return Err(invalid(format!("argument '{arg}' is not aligned for its type")));
    }
    Ok(p)
}

/// A required input pointer as a reference.
///
/// # Safety
///
/// When not NULL, `p` must point to a valid `T` that lives and is not mutated for `'a`.
pub(crate) unsafe fn in_ref<'a, T>(p: *const T, arg: &str) -> FfiResult<&'a T> {
    if p.is_null() {
        return Err(null(arg));
    }
    if !p.is_aligned() {
        return Err(invalid(format!("argument '{arg}' is not aligned for its type")));
    }
    // Safety: not NULL, aligned, and valid for 'a by the caller's contract.
    Ok(unsafe { &*p })
}

/// A required input buffer of `len` elements (`len` may be 0, the pointer must still not be NULL).
///
/// # Safety
///
/// When not NULL, `p` must be valid for reads of `len` elements that are not mutated for `'a`.
pub(crate) unsafe fn in_slice<'a, T>(p: *const T, len: usize, arg: &str) -> FfiResult<&'a [T]> {
    if p.is_null() {
        return Err(null(arg));
    }
    if !p.is_aligned() {
        return Err(invalid(format!("argument '{arg}' is not aligned for its type")));
    }
    if len.checked_mul(std::mem::size_of::<T>()).is_none_or(|b| b > isize::MAX as usize) {
        return Err(invalid(format!("argument '{arg}': length {len} is too large")));
    }
    // Safety: not NULL, aligned, the byte size fits isize, and valid for `len` reads by the
    // caller's contract.
    Ok(unsafe { std::slice::from_raw_parts(p, len) })
}

/// A required NUL-terminated string.
///
/// # Safety
///
/// When not NULL, `p` must point to a NUL-terminated string that lives and is not mutated for `'a`.
pub(crate) unsafe fn in_cstr<'a>(p: *const c_char, arg: &str) -> FfiResult<&'a CStr> {
    if p.is_null() {
        return Err(null(arg));
    }
    // Safety: not NULL and NUL-terminated by the caller's contract.
    Ok(unsafe { CStr::from_ptr(p) })
}

/// A required NUL-terminated path (any bytes on Unix; UTF-8 elsewhere).
///
/// # Safety
///
/// As [`in_cstr`].
pub(crate) unsafe fn in_path<'a>(p: *const c_char, arg: &str) -> FfiResult<&'a std::path::Path> {
    // Safety: forwarded contract.
    let s = unsafe { in_cstr(p, arg)? };
    if s.is_empty() {
        return Err(invalid(format!("argument '{arg}' is an empty path")));
    }
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        Ok(std::path::Path::new(std::ffi::OsStr::from_bytes(s.to_bytes())))
    }
    #[cfg(not(unix))]
    {
        s.to_str()
            .map(std::path::Path::new)
            .map_err(|_| invalid(format!("argument '{arg}' is not valid UTF-8")))
    }
}

/// Check the `struct_size` field of an options struct the caller filled in.
pub(crate) fn check_struct_size(found: usize, expected: usize, what: &str) -> FfiResult {
    if found != expected {
        return Err(invalid(format!(
            "{what}.struct_size is {found}, this library expects {expected}: initialise the struct with {what}_default() \
             (or the header and library versions differ)"
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_becomes_a_code_and_a_message() {
        let r = guard("tmnet_test", || panic!("boom {}", 42));
        assert_eq!(r, tmnet_result::Panic);
        with_last_error(|m| assert_eq!(m, "tmnet_test: panic: boom 42"));
        assert_eq!(guard("tmnet_test", || Ok(())), tmnet_result::Ok);
        assert_eq!(last_error_len(), 0);
        assert_eq!(guard_value(7, || -> i32 { panic!("x") }), 7);
        assert_eq!(guard_keep_error(|| panic!("y")), tmnet_result::Panic);
        assert_eq!(last_error_len(), 0, "guard_keep_error leaves the last error alone");
    }

    #[test]
    fn nul_bytes_never_reach_the_message() {
        let r = guard("f", || Err(Failure::new(tmnet_result::Format, "tensor 'a\0b'")));
        assert_eq!(r, tmnet_result::Format);
        with_last_error(|m| assert_eq!(m, "f: tensor 'a?b'"));
    }

    #[test]
    fn pointer_checks() {
        assert_eq!(
            out_ptr(std::ptr::null_mut::<u32>(), "x").unwrap_err().code,
            tmnet_result::NullArgument
        );
        let mut buf = [0u32; 2];
        let mis = (buf.as_mut_ptr() as *mut u8).wrapping_add(1) as *mut u32;
        assert_eq!(out_ptr(mis, "x").unwrap_err().code, tmnet_result::InvalidArgument);
        // Safety: NULL is checked before any use.
        let e = unsafe { in_slice(std::ptr::null::<u8>(), 0, "d") }.unwrap_err();
        assert_eq!(e.code, tmnet_result::NullArgument);
        // Safety: the huge length is rejected before a slice is made.
        let e = unsafe { in_slice(buf.as_ptr(), usize::MAX / 2, "d") }.unwrap_err();
        assert_eq!(e.code, tmnet_result::InvalidArgument);
    }
}
