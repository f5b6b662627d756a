//! The counting global allocator of the zero-allocation tests (`tests/hot_path_alloc.rs`,
//! `tests/runner_alloc.rs`, `tests/detect_alloc.rs`, `tests/calib_alloc.rs`, ...):
//! `mod alloc_counter;` installs it for the test binary; [`count`] counts every thread, [`count_this_thread`] the calling one.
//!
//! Known upstream exception, counted apart so that anything else fails a test: iceoryx2 0.10
//! allocates one 48-byte `Rc` per *loaned sample* (`ChunkMutSharedState::new` in
//! `Publisher::loan*`, single-threaded service policy); receiving allocates nothing.
#![allow(dead_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// Size of the `Rc<ChunkMutInnerSharedState>` iceoryx2 0.10 allocates per loan.
pub const ICEORYX2_LOAN_RC_BYTES: usize = 48;

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCS: AtomicU64 = AtomicU64::new(0);
static BYTES: AtomicU64 = AtomicU64::new(0);
/// Allocations of exactly [`ICEORYX2_LOAN_RC_BYTES`] (the upstream per-loan `Rc`).
static LOAN_RCS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    /// [`count_this_thread`] is on for this thread.
    static THIS_THREAD: Cell<bool> = const { Cell::new(false) };
    /// Its counts: allocations, bytes, iceoryx2 per-loan `Rc`s.
    static THIS_THREAD_COUNTS: Cell<[u64; 3]> = const { Cell::new([0; 3]) };
}

fn note(size: usize) {
    // `try_with`: the thread-locals may already be gone during thread teardown.
    if THIS_THREAD.try_with(Cell::get).unwrap_or(false) {
        let _ = THIS_THREAD_COUNTS.try_with(|c| {
            let [n, b, r] = c.get();
            c.set(if size == ICEORYX2_LOAN_RC_BYTES {
                [n, b, r + 1]
            } else {
                [n + 1, b + size as u64, r]
            });
        });
    }
    if COUNTING.load(Ordering::Relaxed) {
        if size == ICEORYX2_LOAN_RC_BYTES {
            LOAN_RCS.fetch_add(1, Ordering::Relaxed);
        } else {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
            BYTES.fetch_add(size as u64, Ordering::Relaxed);
        }
    }
}

// SAFETY: forwards every call unchanged to the system allocator; only counts.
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
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// What [`count`] saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Counted {
    /// Allocations other than iceoryx2's per-loan `Rc`.
    pub allocs: u64,
    /// Their bytes.
    pub bytes: u64,
    /// iceoryx2 per-loan `Rc`s.
    pub loan_rcs: u64,
}

/// Runs `f` with counting on (every thread's allocations count).
pub fn count(f: impl FnOnce()) -> Counted {
    ALLOCS.store(0, Ordering::SeqCst);
    BYTES.store(0, Ordering::SeqCst);
    LOAN_RCS.store(0, Ordering::SeqCst);
    COUNTING.store(true, Ordering::SeqCst);
    f();
    COUNTING.store(false, Ordering::SeqCst);
    Counted {
        allocs: ALLOCS.load(Ordering::SeqCst),
        bytes: BYTES.load(Ordering::SeqCst),
        loan_rcs: LOAN_RCS.load(Ordering::SeqCst),
    }
}

/// Runs `f` counting the allocations of this thread only: tests of a binary running in
/// parallel, and the harness printing another test's result, never count into it (code under
/// test that allocates on threads of its own is not seen: use [`count`] for that).
pub fn count_this_thread(f: impl FnOnce()) -> Counted {
    THIS_THREAD_COUNTS.with(|c| c.set([0; 3]));
    THIS_THREAD.with(|t| t.set(true));
    f();
    THIS_THREAD.with(|t| t.set(false));
    let [allocs, bytes, loan_rcs] = THIS_THREAD_COUNTS.with(Cell::get);
    Counted {
        allocs,
        bytes,
        loan_rcs,
    }
}
