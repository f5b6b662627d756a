//! The counting global allocator of the IPC zero-allocation tests (`tests/hot_path_alloc.rs`,
//! `tests/runner_alloc.rs`): `mod alloc_counter;` installs it for the test binary.
//!
//! Known upstream exception, counted apart so that anything else fails a test: iceoryx2 0.10
//! allocates one 48-byte `Rc` per *loaned sample* (`ChunkMutSharedState::new` in
//! `Publisher::loan*`, single-threaded service policy); receiving allocates nothing.
#![allow(dead_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// Size of the `Rc<ChunkMutInnerSharedState>` iceoryx2 0.10 allocates per loan.
pub const ICEORYX2_LOAN_RC_BYTES: usize = 48;

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCS: AtomicU64 = AtomicU64::new(0);
static BYTES: AtomicU64 = AtomicU64::new(0);
/// Allocations of exactly [`ICEORYX2_LOAN_RC_BYTES`] (the upstream per-loan `Rc`).
static LOAN_RCS: AtomicU64 = AtomicU64::new(0);

fn note(size: usize) {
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
