//! The handle registry: how a C pointer to an engine or a mesh is checked before it is used.
//!
//! A handle is `Arc::into_raw` of the object. Its address is recorded, with the object's kind, in a
//! process-wide table while the handle is live. Every entry point looks the pointer up in the table
//! *before* touching it, so a freed pointer (use after free, double free), a pointer this library
//! never returned, or a handle of the other kind is `TMNET_RESULT_INVALID_HANDLE` and is never
//! dereferenced. A magic tag inside the object could not give that: reading the tag of a freed
//! object is itself a use after free.
//!
//! A call takes its own reference (`Arc` clone) under the table's lock, so `_free` on one thread
//! while another thread is inside a call with the same handle is safe: the object is dropped when
//! the last call using it returns.
//!
//! The table stores each address XOR-ed with a constant, not the address itself, so that leak
//! checkers (valgrind, LeakSanitizer) do not count the table as a reference: a handle the program
//! forgets to free is reported as leaked, as it would be without the table.
//!
//! What is not guarded: after a handle is freed, the allocator may give its address to a new object
//! of the same kind; the stale pointer then names that new object. Pointers returned by accessors
//! (e.g. `tmnet_mesh_positions`) point into the object and dangle once it is freed.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

use crate::ffi::{null, Failure, FfiResult};
use crate::result::tmnet_result;

/// What a registered address is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    Engine,
    Mesh,
}

/// An object C code holds through a handle.
pub(crate) trait Handle: Send + Sync + 'static {
    const KIND: Kind;
    /// The C type name, for messages.
    const NAME: &'static str;
}

/// Keys are `address ^ HIDE` (see the module docs).
static LIVE: Mutex<BTreeMap<usize, Kind>> = Mutex::new(BTreeMap::new());
const HIDE: usize = 0xA5A5_A5A5_A5A5_A5A5_u64 as usize;

fn key<T>(p: *const T) -> usize {
    p as usize ^ HIDE
}

fn live() -> MutexGuard<'static, BTreeMap<usize, Kind>> {
    // Nothing panics while the lock is held; if something ever did, the table is still consistent
    // (each operation is one insert or remove).
    LIVE.lock().unwrap_or_else(PoisonError::into_inner)
}

fn not_live<T: Handle>(arg: &str, found: Option<Kind>) -> Failure {
    let why = match found {
        Some(k) => format!("is a handle of another kind ({k:?}), not a {}", T::NAME),
        None => format!("is not a live {} (already freed, or not returned by this library)", T::NAME),
    };
    Failure::new(tmnet_result::InvalidHandle, format!("argument '{arg}' {why}"))
}

/// Register `value` and return its handle.
pub(crate) fn publish<T: Handle>(value: T) -> *mut T {
    let p = Arc::into_raw(Arc::new(value)).cast_mut();
    live().insert(key(p), T::KIND);
    p
}

/// The object behind handle `p`, kept alive for as long as the returned `Arc` is.
pub(crate) fn acquire<T: Handle>(p: *const T, arg: &str) -> FfiResult<Arc<T>> {
    if p.is_null() {
        return Err(null(arg));
    }
    let table = live();
    match table.get(&key(p)).copied() {
        Some(k) if k == T::KIND => {
            // Safety: the address is registered with T's kind, so it came from `Arc::<T>::into_raw`
            // in `publish` and the table still owns that strong reference (only `release` gives it
            // up, after removing the entry under this same lock, which we hold).
            unsafe {
                Arc::increment_strong_count(p);
                Ok(Arc::from_raw(p))
            }
        }
        other => Err(not_live::<T>(arg, other)),
    }
}

/// Unregister handle `p` and drop the table's reference. NULL is a no-op.
pub(crate) fn release<T: Handle>(p: *mut T, arg: &str) -> FfiResult {
    if p.is_null() {
        return Ok(());
    }
    {
        let mut table = live();
        match table.get(&key(p)).copied() {
            Some(k) if k == T::KIND => {
                table.remove(&key(p));
            }
            other => return Err(not_live::<T>(arg, other)),
        }
    }
    // Safety: the entry we just removed stood for the strong reference `publish` leaked with
    // `into_raw`; removing it under the lock made us its only owner. Dropping outside the lock keeps
    // a slow drop from blocking other threads.
    drop(unsafe { Arc::from_raw(p.cast_const()) });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug)]
    struct A(u64);
    impl Handle for A {
        const KIND: Kind = Kind::Engine;
        const NAME: &'static str = "a";
    }
    #[derive(Debug)]
    struct B;
    impl Handle for B {
        const KIND: Kind = Kind::Mesh;
        const NAME: &'static str = "b";
    }

    #[test]
    fn freed_foreign_and_wrong_kind_handles_are_refused() {
        let a = publish(A(1));
        assert!(acquire(a.cast_const(), "a").is_ok());
        let as_b = a.cast::<B>();
        assert_eq!(acquire(as_b.cast_const(), "x").unwrap_err().code, tmnet_result::InvalidHandle);
        assert_eq!(release(as_b, "x").unwrap_err().code, tmnet_result::InvalidHandle);
        let held = acquire(a.cast_const(), "a").unwrap();
        release(a, "a").unwrap();
        // The call that took a reference keeps the object alive.
        assert_eq!(held.0, 1);
        drop(held);
        assert_eq!(release(a, "a").unwrap_err().code, tmnet_result::InvalidHandle);
        assert_eq!(acquire(a.cast_const(), "a").unwrap_err().code, tmnet_result::InvalidHandle);
        let stack = 0u64;
        let bogus = (&stack as *const u64).cast::<A>();
        assert_eq!(acquire(bogus, "a").unwrap_err().code, tmnet_result::InvalidHandle);
        assert!(release(std::ptr::null_mut::<A>(), "a").is_ok());
    }
}
