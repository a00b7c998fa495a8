//! The observation vectors every evaluator is run on, shared by the image (`policies.rs`) and
//! the build script, which computes the host's actions for the same vectors (`build.rs`).
//! Plain `f64` arithmetic, no dependencies: the M4F's software `f64` gives the same bits.

/// Observation vectors per policy.
pub const N_OBS: usize = 16;

/// Component `j` of observation vector `k` for an observation declared in `[low, high]`: an
/// unbounded side is taken 6 wide of the other, or `[-3, 3]` if both are unbounded; then
/// `lo + (hi - lo) * (((7 k + 3 j) mod 16) + 1/2) / 16`. The `f32` evaluators get it rounded
/// to `f32`.
pub fn observation_value(k: usize, j: usize, low: f64, high: f64) -> f64 {
    let (lo, hi) = match (low.is_finite(), high.is_finite()) {
        (true, true) => (low, high),
        (true, false) => (low, low + 6.0),
        (false, true) => (high - 6.0, high),
        (false, false) => (-3.0, 3.0),
    };
    let u = (((7 * k + 3 * j) % 16) as f64 + 0.5) / 16.0;
    lo + (hi - lo) * u
}
