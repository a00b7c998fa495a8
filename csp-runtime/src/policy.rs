//! A deployable policy: one expression per action dimension, its output transform, and the
//! metadata that says what it was made for.
//!
//! The action for dimension `i` is `low_i + (tanh(f_i(obs)) + 1) / 2 * (high_i - low_i)`, where
//! `f_i` is `actions[i]`: exactly what the trained network's mean action is.

use crate::expr::Expr;
use crate::ops::Real;
use alloc::string::String;
use alloc::vec::Vec;

/// Version of the policy formats (text and JSON). Bumped on any incompatible change.
pub const FORMAT_VERSION: u32 = 1;

/// What the policy was made for. Everything here is informational except the observation and
/// action sizes and bounds, which evaluation and export use.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Metadata {
    /// Task family (e.g. `cartpole-fl-ood`), if known.
    pub family: Option<String>,
    /// Display names of the observation variables (`x0` .. `x{n-1}` when unknown).
    pub obs_names: Vec<String>,
    /// Lower bounds of the observations (may be `-inf`).
    pub obs_low: Vec<f64>,
    /// Upper bounds of the observations (may be `+inf`).
    pub obs_high: Vec<f64>,
    /// Lower bound of each action dimension.
    pub action_low: Vec<f64>,
    /// Upper bound of each action dimension.
    pub action_high: Vec<f64>,
    /// The task context z the policy was generated from, if any.
    pub z: Option<Vec<f64>>,
    /// Task parameters, as (name, value) pairs, if known.
    pub task: Vec<(String, f64)>,
}

/// A closed-form policy.
#[derive(Clone, Debug, PartialEq)]
pub struct Policy {
    pub meta: Metadata,
    /// The pre-tanh expression of each action dimension.
    pub actions: Vec<Expr>,
}

impl Policy {
    /// Number of observation values the policy reads.
    pub fn obs_dim(&self) -> usize {
        self.meta.obs_names.len()
    }

    /// Number of action dimensions.
    pub fn action_dim(&self) -> usize {
        self.actions.len()
    }

    /// The action for `obs`, through the tree evaluator (reference semantics).
    pub fn act_reference<T: Real>(&self, obs: &[T], out: &mut [T]) {
        for (i, (e, slot)) in self.actions.iter().zip(out.iter_mut()).enumerate() {
            *slot = output_transform(
                e.eval(obs),
                self.meta.action_low[i],
                self.meta.action_high[i],
            );
        }
    }
}

/// Maps a pre-tanh value to the action interval: `low + (tanh(f) + 1) / 2 * (high - low)`.
#[inline(always)]
pub fn output_transform<T: Real>(f: T, low: f64, high: f64) -> T {
    let t = f.tanh();
    if low == -1.0 && high == 1.0 {
        return t;
    }
    let (lo, hi) = (T::from_f64(low), T::from_f64(high));
    lo + (t + T::ONE) * T::from_f64(0.5) * (hi - lo)
}
