//! A per-thread counting global allocator for the allocation-bound tests (core's reader and
//! engine, the weights-tool's importer): `measure(f)` reports what `f` requested on its thread,
//! so the harness's other threads do not disturb the counts. Include with
//! `#[path = ".../core/tests/support/counting_alloc.rs"] mod counting_alloc;` and install
//! `counting_alloc::Counting` as the test binary's `#[global_allocator]`.
#![allow(dead_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// Forwards to the system allocator, counting sizes on threads that [`measure`].
pub struct Counting;

thread_local! {
    static ON: Cell<bool> = const { Cell::new(false) };
    static TOTAL: Cell<usize> = const { Cell::new(0) };
    static PEAK_ONE: Cell<usize> = const { Cell::new(0) };
    static COUNT: Cell<usize> = const { Cell::new(0) };
}

fn note(size: usize) {
    // `try_with`: the allocator may run while a thread's locals are being torn down.
    let _ = ON.try_with(|on| {
        if on.get() {
            let _ = TOTAL.try_with(|t| t.set(t.get() + size));
            let _ = PEAK_ONE.try_with(|p| p.set(p.get().max(size)));
            let _ = COUNT.try_with(|c| c.set(c.get() + 1));
        }
    });
}

// SAFETY: forwards every call unchanged to the system allocator; only counts sizes.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[derive(Debug, Clone, Copy)]
pub struct Usage {
    /// Bytes requested in total.
    pub total: usize,
    /// The largest single request.
    pub peak_one: usize,
    /// Requests.
    pub count: usize,
}

/// Bytes requested (in total and in the largest single request) while `f` runs on this thread.
pub fn measure<R>(f: impl FnOnce() -> R) -> (R, Usage) {
    TOTAL.with(|t| t.set(0));
    PEAK_ONE.with(|p| p.set(0));
    COUNT.with(|c| c.set(0));
    ON.with(|o| o.set(true));
    let r = f();
    ON.with(|o| o.set(false));
    (r, Usage { total: TOTAL.with(|t| t.get()), peak_one: PEAK_ONE.with(|p| p.get()), count: COUNT.with(|c| c.get()) })
}

