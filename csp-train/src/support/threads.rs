//! Thread settings for candle, shared by every binary that trains or runs models (csp-train,
//! csp-results, csp-quickstart).
//!
//! Matrix products use `RAYON_NUM_THREADS`: default all available cores, and set explicitly
//! because candle re-reads /proc/cpuinfo on every product while it is unset. Elementwise ops
//! run on one thread (`CANDLE_NUM_THREADS=1`): candle's spinning barrier pool is slower than
//! one thread on these tensor sizes, and much slower on a loaded machine. Values already in
//! the environment win, so a job matrix can pin `RAYON_NUM_THREADS=1`.

/// Sets `RAYON_NUM_THREADS` (to the number of available cores) and `CANDLE_NUM_THREADS` (to 1)
/// where the environment does not set them already.
///
/// # Safety
/// Call it first thing in `main`, before any other thread exists: it writes the process
/// environment, which another thread could be reading concurrently.
pub unsafe fn set_thread_defaults() {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    for (key, value) in [
        ("RAYON_NUM_THREADS", cores.to_string()),
        ("CANDLE_NUM_THREADS", "1".to_string()),
    ] {
        if std::env::var_os(key).is_none() {
            // SAFETY: the caller guarantees no other thread exists yet (see `# Safety`).
            unsafe { std::env::set_var(key, value) };
        }
    }
}
