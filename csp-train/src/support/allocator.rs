//! The memory allocator of csp-train's training binary and its step bench: mimalloc, told to
//! keep the memory it is given back.
//!
//! candle allocates a fresh buffer for every tensor op, so a gradient step at paper sizes
//! frees and reallocates tens of megabytes in buffers of a few MB. glibc's malloc returns such
//! buffers to the kernel (mmap'd chunks, trimmed thread arenas), and every step then paid for
//! page faults and zeroing on memory it had just freed: with it, a cart-pole paper-size step
//! took 253 ms on one thread where mimalloc takes about 215 ms, and mimalloc's own purging of
//! freed pages (after a delay) still cost some 30,000 page faults per bench run, gone with
//! [`keep_freed_memory`]. Measured with `tools/torch_step/compare.py` (medians of rounds) and
//! `perf stat -e page-faults` on the step bench.
//!
//! A library cannot choose the allocator for the binaries that link it, so each binary
//! declares it (two lines) and calls [`keep_freed_memory`] first thing in `main`:
//!
//! ```ignore
//! #[global_allocator]
//! static ALLOCATOR: csp_train::support::allocator::Allocator = csp_train::support::allocator::Allocator;
//! ```

/// The allocator for `#[global_allocator]`.
pub use mimalloc::MiMalloc as Allocator;

/// Index of `mi_option_purge_delay` in mimalloc 3's `mi_option_e` (`mimalloc.h`), which the
/// Rust bindings do not name; the test below checks it against the option's documented
/// default of 1000 ms.
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

/// Never returns freed pages to the operating system (purge delay -1): a training process
/// reuses the same few hundred MB every step, so keeping them costs nothing and saves the
/// page faults. Call it before the first threads start.
pub fn keep_freed_memory() {
    // SAFETY: sets one of mimalloc's global integer options, which it reads atomically; any
    // value is valid for this option (-1: never purge).
    unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_purge_delay_index_names_the_purge_delay() {
        // SAFETY: reads one of mimalloc's integer options.
        let default = unsafe { libmimalloc_sys::mi_option_get(MI_OPTION_PURGE_DELAY) };
        assert_eq!(
            default, 1000,
            "mimalloc's option {MI_OPTION_PURGE_DELAY} is not the purge delay"
        );
    }
}
