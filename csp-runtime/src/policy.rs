//! A deployable policy: one expression per action dimension, its output transform, and the
//! metadata that says what it was made for.
//!
//! The action for dimension `i` is `low_i + (tanh(f_i(obs)) + 1) / 2 * (high_i - low_i)`, where
//! `f_i` is `actions[i]`: exactly what the trained network's mean action is (clamped to the
//! bounds against rounding, see [`output_transform`]).
//!
//! A controller's path through the crate:
//!
//! ```
//! use csp_runtime::Policy;
//! let text = "version: 1\n\
//!             obs x0: pole_angle in [-0.42, 0.42]\n\
//!             obs x1: pole_velocity\n\
//!             a0 = tanh(2.5*x0 + 0.4*sin(x1))\n";
//! let policy = Policy::parse(text)?;
//! let mut program = policy.compile::<f32>()?;
//! let mut action = [0.0f32];
//! program.act_checked(&[0.1, -0.3], &mut action)?;
//! assert!((action[0] - libm::tanhf(0.25 + 0.4 * libm::sinf(-0.3))).abs() < 1e-6);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::error::{ParseError, PolicyError};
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

impl Metadata {
    /// Metadata for `obs_dim` unnamed (`x0`, `x1`, ...), unbounded observations and
    /// `action_dim` actions in `[-1, 1]`; no family, context or task parameters.
    pub fn unbounded(obs_dim: usize, action_dim: usize) -> Self {
        Self {
            family: None,
            obs_names: (0..obs_dim).map(|i| alloc::format!("x{i}")).collect(),
            obs_low: alloc::vec![f64::NEG_INFINITY; obs_dim],
            obs_high: alloc::vec![f64::INFINITY; obs_dim],
            action_low: alloc::vec![-1.0; action_dim],
            action_high: alloc::vec![1.0; action_dim],
            z: None,
            task: Vec::new(),
        }
    }
}

impl Policy {
    /// Parses the text format (see [`crate::text`]); the result is valid and canonical.
    pub fn parse(text: &str) -> Result<Policy, ParseError> {
        crate::text::parse_policy(text)
    }

    /// The text format of the policy. For a valid policy, `Policy::parse` of it gives back
    /// `self.canonical()` (so `self` itself when it is canonical).
    pub fn to_text(&self) -> String {
        let mut out = String::new();
        crate::text::write_policy(&mut out, self);
        out
    }

    /// Parses the JSON format (see [`crate::json`]); the result is valid, and exactly the tree
    /// written (not canonicalised).
    pub fn from_json(text: &str) -> Result<Policy, PolicyError> {
        crate::json::from_json(text.as_bytes())
    }

    /// [`Policy::from_json`] from bytes (invalid UTF-8 is a JSON syntax error).
    pub fn from_json_slice(bytes: &[u8]) -> Result<Policy, PolicyError> {
        crate::json::from_json(bytes)
    }

    /// The JSON format of the policy, pretty-printed. For a valid policy,
    /// `Policy::from_json` of it gives back `self` exactly.
    pub fn to_json(&self) -> String {
        crate::json::to_json(self)
    }

    /// The same policy with every formula in canonical form ([`Expr::canonical`]).
    pub fn canonical(&self) -> Policy {
        Policy {
            meta: self.meta.clone(),
            actions: self.actions.iter().map(Expr::canonical).collect(),
        }
    }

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

pub use csp_kernels::output_transform;

impl core::fmt::Display for Policy {
    /// The text format ([`Policy::to_text`]).
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(&self.to_text())
    }
}
