//! One transition of a task, as contexts carry it (`ctx.json`, the encoder's input at
//! evaluation and export), and the check every reader of untrusted transitions runs.
//!
//! It lives below everything that passes transitions around (the context files, the
//! evaluation protocol, the inference model), so none of them has to reach up to another.

use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};

/// One transition: what the agent saw, did and got.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Transition {
    pub obs: Vec<f32>,
    pub action: Vec<f32>,
    pub reward: f32,
    pub next_obs: Vec<f32>,
    pub terminated: bool,
}

/// Checks sizes and finiteness of `transitions`; errors name `where_[i].field`.
pub fn check_transitions(
    transitions: &[Transition],
    obs_dim: usize,
    action_dim: usize,
    where_: &str,
) -> Result<()> {
    for (i, t) in transitions.iter().enumerate() {
        for (name, v, want) in [
            ("obs", &t.obs, obs_dim),
            ("action", &t.action, action_dim),
            ("next_obs", &t.next_obs, obs_dim),
        ] {
            if v.len() != want {
                bail!(
                    "{where_}[{i}].{name}: expected {want} values, got {}",
                    v.len()
                );
            }
            if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                bail!("{where_}[{i}].{name}[{k}]: not a finite number ({})", v[k]);
            }
        }
        if !t.reward.is_finite() {
            bail!("{where_}[{i}].reward: not a finite number ({})", t.reward);
        }
    }
    Ok(())
}
