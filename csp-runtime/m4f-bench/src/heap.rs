//! The global allocator csp-runtime needs (`alloc`): a bump allocator over a static arena.
//!
//! Parsing and compiling allocate; evaluation (`Program::act`) does not. A bump allocator is
//! the simplest that serves that, and it is cheap and deterministic, so allocation costs little
//! and the same in every run. It never reuses memory by itself; the parse benchmark, which
//! parses thousands of times, rewinds it with [`release_to`] after each parse instead.

use core::alloc::{GlobalAlloc, Layout};
use core::cell::UnsafeCell;
use core::sync::atomic::{AtomicUsize, Ordering};

/// Size of the arena (in `.bss`, so in RAM at 0x2000_0000).
pub const ARENA: usize = 256 * 1024;

/// A bump allocator over a static arena.
struct Bump {
    arena: UnsafeCell<[u8; ARENA]>,
    /// Offset of the first free byte.
    next: AtomicUsize,
    /// Largest `next` reached.
    peak: AtomicUsize,
}

// SAFETY: the arena is only handed out in disjoint pieces, claimed atomically through `next`.
unsafe impl Sync for Bump {}

// SAFETY: every returned block lies inside the arena, is aligned as asked, and is not handed
// out again while it is live (only `release_to`, under its contract, rewinds); `dealloc` does
// nothing, which is allowed.
unsafe impl GlobalAlloc for Bump {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let base = self.arena.get() as usize;
        let mut start = 0;
        let claimed = self
            .next
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |next| {
                start = (base + next).next_multiple_of(layout.align()) - base;
                let end = start.checked_add(layout.size())?;
                (end <= ARENA).then_some(end)
            });
        match claimed {
            Ok(_) => {
                self.peak
                    .fetch_max(start + layout.size(), Ordering::Relaxed);
                self.arena.get().cast::<u8>().wrapping_add(start)
            }
            Err(_) => core::ptr::null_mut(),
        }
    }

    unsafe fn dealloc(&self, _ptr: *mut u8, _layout: Layout) {}
}

#[global_allocator]
static ALLOCATOR: Bump = Bump {
    arena: UnsafeCell::new([0; ARENA]),
    next: AtomicUsize::new(0),
    peak: AtomicUsize::new(0),
};

/// A point in the arena to rewind to ([`mark`], [`release_to`]).
#[derive(Clone, Copy)]
pub struct Mark(usize);

/// The current top of the arena.
pub fn mark() -> Mark {
    Mark(ALLOCATOR.next.load(Ordering::Relaxed))
}

/// Frees everything allocated since `mark`.
///
/// # Safety
/// No allocation made after `mark` may be used again (read, written or dropped) after this
/// call: the memory is handed out anew.
pub unsafe fn release_to(mark: Mark) {
    ALLOCATOR.next.store(mark.0, Ordering::Relaxed);
}

/// The most arena bytes in use at any time so far.
pub fn peak() -> usize {
    ALLOCATOR.peak.load(Ordering::Relaxed)
}
