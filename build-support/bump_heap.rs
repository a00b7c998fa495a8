// Shared by the bare-metal crates (csp-runtime/nostd-check and csp-runtime/m4f-bench), through
// `#[path]`: the global allocator csp-runtime's `alloc` needs there, one audited copy.
//
// A bump allocator over a static arena of `N` bytes. Parsing and compiling allocate;
// evaluation (`Program::act`) does not. A bump allocator is the simplest that serves that,
// cheap and deterministic, so allocation costs little and the same in every run. It never
// reuses memory by itself; a caller that parses many times rewinds it ([`Bump::release_to`]).

use core::alloc::{GlobalAlloc, Layout};
use core::cell::UnsafeCell;
use core::sync::atomic::{AtomicUsize, Ordering};

/// A bump allocator over a static arena of `N` bytes.
pub struct Bump<const N: usize> {
    arena: UnsafeCell<[u8; N]>,
    /// Offset of the first free byte.
    next: AtomicUsize,
    /// Largest `next` reached.
    peak: AtomicUsize,
}

impl<const N: usize> Bump<N> {
    /// An empty arena (for a `static`, so it lands in `.bss`).
    pub const fn new() -> Self {
        Bump {
            arena: UnsafeCell::new([0; N]),
            next: AtomicUsize::new(0),
            peak: AtomicUsize::new(0),
        }
    }

    /// The arena's size in bytes.
    pub const fn capacity(&self) -> usize {
        N
    }

    /// The current top of the arena, to rewind to with [`Bump::release_to`].
    pub fn mark(&self) -> Mark {
        Mark(self.next.load(Ordering::Relaxed))
    }

    /// Frees everything allocated since `mark`.
    ///
    /// # Safety
    /// No allocation made after `mark` may be used again (read, written or dropped) after this
    /// call: the memory is handed out anew.
    pub unsafe fn release_to(&self, mark: Mark) {
        self.next.store(mark.0, Ordering::Relaxed);
    }

    /// The most arena bytes in use at any time so far.
    pub fn peak(&self) -> usize {
        self.peak.load(Ordering::Relaxed)
    }
}

/// A point in the arena to rewind to ([`Bump::mark`], [`Bump::release_to`]).
#[derive(Clone, Copy)]
pub struct Mark(usize);

// SAFETY: the arena is only handed out in disjoint pieces, claimed atomically through `next`.
unsafe impl<const N: usize> Sync for Bump<N> {}

// SAFETY: every returned block lies inside the arena, is aligned as asked, and is not handed
// out again while it is live (only `release_to`, under its contract, rewinds); `dealloc` does
// nothing, which is allowed.
unsafe impl<const N: usize> GlobalAlloc for Bump<N> {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let base = self.arena.get() as usize;
        let mut start = 0;
        let claimed = self
            .next
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |next| {
                start = (base + next).next_multiple_of(layout.align()) - base;
                let end = start.checked_add(layout.size())?;
                (end <= N).then_some(end)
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
