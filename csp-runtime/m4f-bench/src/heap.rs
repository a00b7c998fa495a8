//! The global allocator csp-runtime needs (`alloc`): the bare-metal crates' bump allocator
//! (`build-support/bump_heap.rs`) over a 256 KiB arena in `.bss` (RAM at 0x2000_0000). The
//! parse benchmark, which parses thousands of times, rewinds it after each parse.

#[path = "../../../build-support/bump_heap.rs"]
mod bump;

/// The allocator, for its mark, rewind and peak.
#[global_allocator]
pub static HEAP: bump::Bump<{ 256 * 1024 }> = bump::Bump::new();
