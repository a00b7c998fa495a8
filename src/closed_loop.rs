//! Closed-loop episodes of an exported policy, evaluated by csp-runtime, in a csp-envs task.
//!
//! This is the deployed path end to end: the policy as a controller loads it (a
//! [`csp_runtime::Policy`], compiled to a [`Program`]), acting on the environment's `f64`
//! observations, one step at a time. The trainer's own evaluation (docs/method.md, "Evaluation") runs the
//! same formula as a network (`SymbolicArch::forward`); `tests/end_to_end.rs` checks that both
//! give the same actions on the same states.

use anyhow::{Result, bail};
use csp_envs::{Env, Task, TaskFamily};
use csp_runtime::{Policy, Program};

/// One episode's return and length.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Episode {
    pub ret: f64,
    pub steps: usize,
}

/// Runs one episode of `program` in `env` (its task already set) from the reset drawn from
/// `reset_seed`, calling `visit(obs, action)` before each step.
pub fn run_episode(
    program: &mut Program<f64>,
    env: &mut dyn Env,
    reset_seed: u64,
    mut visit: impl FnMut(&[f64], &[f64]),
) -> Episode {
    let spec = env.spec().clone();
    let mut obs = vec![0.0; spec.obs_dim];
    let mut action = vec![0.0; spec.action_dim];
    env.reset(reset_seed, &mut obs);
    let mut ep = Episode { ret: 0.0, steps: 0 };
    for _ in 0..spec.horizon {
        program.act(&obs, &mut action);
        visit(&obs, &action);
        let r = env.step(&action, &mut obs);
        ep.ret += r.reward;
        ep.steps += 1;
        if r.terminated || r.truncated {
            break;
        }
    }
    ep
}

/// Mean return of `policy` over `episodes` episodes of `task` (reset seeds `first_seed ..`).
pub fn mean_return(
    policy: &Policy,
    family: &dyn TaskFamily,
    task: &Task,
    episodes: usize,
    first_seed: u64,
) -> Result<f64> {
    if episodes == 0 {
        bail!("mean_return: no episodes asked for");
    }
    let mut env = family.make_env()?;
    let spec = env.spec().clone();
    if policy.obs_dim() != spec.obs_dim || policy.action_dim() != spec.action_dim {
        bail!(
            "the policy has {} observations and {} actions, family {} has {} and {}",
            policy.obs_dim(),
            policy.action_dim(),
            spec.name,
            spec.obs_dim,
            spec.action_dim
        );
    }
    env.set_task(task)?;
    let mut program = policy.compile::<f64>()?;
    let total: f64 = (0..episodes as u64)
        .map(|e| run_episode(&mut program, env.as_mut(), first_seed + e, |_, _| {}).ret)
        .sum();
    Ok(total / episodes as f64)
}

/// The task a policy was exported for, from its metadata (`task NAME: V` lines, the JSON
/// `task` field): what the examples' simulated plant runs.
pub fn task_of(meta: &csp_runtime::Metadata) -> Task {
    Task(
        meta.task
            .iter()
            .map(|(k, v)| (k.clone(), serde_json::Value::from(*v)))
            .collect(),
    )
}

/// Median and 99th percentile of per-call latencies (sorts `ns`; `(NaN, NaN)` when empty).
pub fn median_and_p99(ns: &mut [f64]) -> (f64, f64) {
    if ns.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    ns.sort_by(f64::total_cmp);
    let at = |p: f64| ns[((ns.len() - 1) as f64 * p).round() as usize];
    (at(0.5), at(0.99))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_a_known_list_and_the_task_of_a_policy() {
        let mut ns: Vec<f64> = (1..=100).rev().map(f64::from).collect();
        assert_eq!(median_and_p99(&mut ns), (51.0, 99.0));
        assert!(median_and_p99(&mut []).0.is_nan());
        let p = csp_runtime::Policy::parse("version: 1\nobs x0\ntask length: 0.5\na0 = tanh(x0)\n")
            .unwrap();
        assert_eq!(task_of(&p.meta).0["length"], serde_json::json!(0.5));
    }
}
