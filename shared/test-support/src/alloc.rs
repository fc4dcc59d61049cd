//! A counting global allocator. A test binary installs it with
//! `#[global_allocator] static GLOBAL: CountingAlloc = CountingAlloc;` and wraps the code under
//! test in [`measure`].
//!
//! The counter is per thread (a const-initialised thread-local, which itself never allocates):
//! only the thread inside a measured section counts, so other tests of the same binary, running
//! in parallel, cannot add to it. Allocations, zeroed allocations and reallocations count;
//! deallocations do not.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The system allocator, counting the allocations of threads inside [`measure`].
pub struct CountingAlloc;

thread_local! {
    /// True while this thread is inside a measured section.
    static MEASURING: Cell<bool> = const { Cell::new(false) };
    /// Allocations made by this thread while measuring.
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

fn note_alloc() {
    let _ = MEASURING.try_with(|m| {
        if m.get() {
            let _ = ALLOCS.try_with(|a| a.set(a.get() + 1));
        }
    });
}

// SAFETY: every call is forwarded unchanged to the system allocator; the bookkeeping touches only
// const-initialised thread-locals, which never allocate.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_alloc();
        // SAFETY: the caller's contract is System's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note_alloc();
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_alloc();
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Runs `f` with this thread's counter on; returns its result and the allocations it made.
pub fn measure<R>(f: impl FnOnce() -> R) -> (R, u64) {
    ALLOCS.with(|a| a.set(0));
    MEASURING.with(|m| m.set(true));
    let r = f();
    MEASURING.with(|m| m.set(false));
    (r, ALLOCS.with(|a| a.get()))
}

/// Runs `f` with this thread's counter off, inside a measured section (set-up the test does
/// not hold against the code under test).
pub fn unmeasured<R>(f: impl FnOnce() -> R) -> R {
    let was = MEASURING.with(|m| m.replace(false));
    let r = f();
    MEASURING.with(|m| m.set(was));
    r
}
