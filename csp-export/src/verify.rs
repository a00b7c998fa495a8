//! Verification: the exported formulas against the trained network, state by state.
//!
//! The reference is the model's deterministic forward pass (candle, f64, mask p > 0.5); the
//! candidate is the exported formula evaluated by csp-runtime. Both are compared on the
//! *pre-tanh* value `f_i(s)`: `tanh` squashes differences (an error of 1 at `f = 8` is 2e-7 in
//! the action), so agreement before it is the stronger statement, and it is what the formula
//! itself claims to be. The measure is `|exported - network| / max(1, |network|)`: absolute for
//! values up to 1, relative beyond (f64 rounding in long sums grows with the magnitude of the
//! terms, and `mul` of two clamped factors reaches 1e4).
//!
//! A NaN or infinity on either side that the other side does not share is a failure.

use csp_runtime::Expr;

/// Default largest accepted error (see the module documentation for the measure).
pub const DEFAULT_TOLERANCE: f64 = 1e-5;

/// The error measure between the exported value and the network's.
pub fn error(exported: f64, network: f64) -> f64 {
    if exported == network || (exported.is_nan() && network.is_nan()) {
        return 0.0;
    }
    if !(exported.is_finite() && network.is_finite()) {
        return f64::INFINITY;
    }
    (exported - network).abs() / network.abs().max(1.0)
}

/// The state and action where the formula and the network differ most.
#[derive(Clone, Debug, PartialEq)]
pub struct Worst {
    pub action: usize,
    pub state: Vec<f64>,
    pub exported: f64,
    pub network: f64,
    pub error: f64,
}

/// The outcome of comparing on a set of states.
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    pub states: usize,
    /// Largest error over all states and actions (0 with no states).
    pub max_error: f64,
    pub worst: Option<Worst>,
}

impl Comparison {
    pub fn passes(&self, tolerance: f64) -> bool {
        self.max_error <= tolerance
    }
}

/// Compares `exprs` (one per action) evaluated at `states` (row-major, `obs_dim` values each)
/// with `network` (row-major `[state][action]`).
///
/// # Panics
/// If `network` does not hold one value per state and action.
pub fn compare(exprs: &[Expr], states: &[f64], obs_dim: usize, network: &[f64]) -> Comparison {
    let n = states.len() / obs_dim.max(1);
    assert_eq!(
        network.len(),
        n * exprs.len(),
        "one network value per state and action"
    );
    let mut worst: Option<Worst> = None;
    for (k, s) in states.chunks_exact(obs_dim.max(1)).enumerate() {
        for (i, e) in exprs.iter().enumerate() {
            let ours: f64 = e.eval(s);
            let theirs = network[k * exprs.len() + i];
            let err = error(ours, theirs);
            if worst.as_ref().is_none_or(|w| err > w.error) {
                worst = Some(Worst {
                    action: i,
                    state: s.to_vec(),
                    exported: ours,
                    network: theirs,
                    error: err,
                });
            }
        }
    }
    Comparison {
        states: n,
        max_error: worst.as_ref().map_or(0.0, |w| w.error),
        worst,
    }
}

/// The largest difference between evaluating `exprs` in f32 and in f64 on `states`, with the
/// same measure: what a controller running the f32 functions gives up.
pub fn f32_deviation(exprs: &[Expr], states: &[f64], obs_dim: usize) -> f64 {
    let mut max: f64 = 0.0;
    let mut s32 = vec![0.0f32; obs_dim];
    for s in states.chunks_exact(obs_dim.max(1)) {
        for (d, v) in s32.iter_mut().zip(s) {
            *d = *v as f32;
        }
        for e in exprs {
            let wide: f64 = e.eval(s);
            let narrow: f32 = e.eval(&s32);
            max = max.max(error(f64::from(narrow), wide));
        }
    }
    max
}

/// Verification failed: what differed, where.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "verification failed on {source_name}: action {action} at state [{state}]: the exported \
     formula gives {exported}, the network {network} (error {error:.3e} > tolerance {tolerance:e})"
)]
pub struct VerifyError {
    pub source_name: String,
    pub action: usize,
    pub state: String,
    pub exported: f64,
    pub network: f64,
    pub error: f64,
    pub tolerance: f64,
}

impl VerifyError {
    pub fn new(source_name: &str, w: &Worst, tolerance: f64) -> Self {
        let state: Vec<String> = w.state.iter().map(|v| format!("{v}")).collect();
        Self {
            source_name: source_name.to_string(),
            action: w.action,
            state: state.join(", "),
            exported: w.exported,
            network: w.network,
            error: w.error,
            tolerance,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_error_is_absolute_below_one_and_relative_above() {
        assert_eq!(error(0.5, 0.5), 0.0);
        assert!((error(0.5 + 1e-6, 0.5) - 1e-6).abs() < 1e-15);
        assert!((error(1000.1, 1000.0) - 1e-4).abs() < 1e-12);
        assert_eq!(error(f64::NAN, 1.0), f64::INFINITY);
        assert_eq!(error(f64::NAN, f64::NAN), 0.0);
        assert_eq!(error(f64::INFINITY, 1e308), f64::INFINITY);
    }

    #[test]
    fn the_worst_state_is_reported() {
        let e = vec![Expr::Var(0)];
        let states = [0.0, 1.0, 2.0];
        let network = [0.0, 1.0, 2.5];
        let c = compare(&e, &states, 1, &network);
        assert_eq!(c.states, 3);
        let w = c.worst.clone().unwrap();
        assert_eq!(
            (w.action, w.state.clone(), w.exported, w.network),
            (0, vec![2.0], 2.0, 2.5)
        );
        assert!((c.max_error - 0.2).abs() < 1e-15);
        assert!(!c.passes(1e-5));
        let msg = VerifyError::new("rollout states", &w, 1e-5).to_string();
        assert_eq!(
            msg,
            "verification failed on rollout states: action 0 at state [2]: the exported formula \
             gives 2, the network 2.5 (error 2.000e-1 > tolerance 1e-5)"
        );
    }

    #[test]
    fn f32_evaluation_stays_close_on_small_formulas() {
        let e = vec![Expr::Linear {
            terms: vec![(0.1, Expr::Var(0))],
            bias: 0.2,
        }];
        let d = f32_deviation(&e, &[0.3, -1.0, 5.0], 1);
        assert!(d > 0.0 && d < 1e-6, "{d}");
    }
}
