//! The evaluation protocol (as PEARL; docs/method.md, "Evaluation").
//!
//! For each task: start with no context; run `n_prior` trajectories with z from the prior
//! (resampled per trajectory), accumulating every transition as context; infer the posterior
//! from the whole context and run one more trajectory with its mean. The score is the return
//! of that last trajectory. Every trajectory is the *deployed* policy: for CSP the formula with
//! the deterministic mask `p > 0.5` and the mean action (the std network is not used), for the
//! neural actor its mean action. In single-task mode there is no context: one trajectory.
//!
//! Evaluation draws from its own RNG (seeded from the run seed and the iteration), so it never
//! perturbs training and its numbers are reproducible.

use crate::nets::host::ActMode;
use crate::nets::policy::PolicyNets;
use crate::rollout::collect::{prior_z, rollout};
use crate::transition::Transition;
use anyhow::{Result, bail};
use csp_envs::{Task, TaskFamily};
use rand::RngCore;
use rand_chacha::ChaCha8Rng;

/// The outcome of the protocol on one task.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskEval {
    /// Return of the posterior trajectory: the score.
    pub final_return: f64,
    /// Returns of the prior trajectories.
    pub prior_returns: Vec<f64>,
    /// Paths kept by the deployed mask of the posterior policy (summed over actions).
    pub kept_paths: usize,
    /// The posterior mean the final trajectory used (empty in single-task mode).
    pub z: Vec<f32>,
}

/// Mean scores over a set of tasks.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EvalSummary {
    /// Mean over tasks and runs of the final return.
    pub mean_return: f64,
    /// Mean final return of each task (over runs).
    pub per_task: Vec<f64>,
    /// Mean number of kept paths.
    pub mean_kept_paths: f64,
}

/// Runs `n_prior` deployed trajectories with z from the prior and returns their transitions
/// (the context) and returns. Nothing in single-task mode.
pub fn prior_context(
    model: &PolicyNets,
    env: &mut dyn csp_envs::Env,
    n_prior: usize,
    rng: &mut ChaCha8Rng,
) -> Result<(Vec<Transition>, Vec<f64>)> {
    let mut context = Vec::new();
    let mut returns = Vec::new();
    if !model.is_contextual() {
        return Ok((context, returns));
    }
    for _ in 0..n_prior {
        let z = prior_z(model.latent_dim, rng);
        let policy = model
            .host_actor(Some(&z))?
            .policy(ActMode::Deterministic, rng);
        let seed = rng.next_u64();
        let ep = rollout(env, &policy, seed, rng, |s| {
            context.push(Transition {
                obs: s.obs.to_vec(),
                action: s.action.to_vec(),
                reward: s.reward,
                next_obs: s.next_obs.to_vec(),
                terminated: s.terminated,
            })
        });
        returns.push(ep.ret);
    }
    Ok((context, returns))
}

/// The z the protocol gives `task` (`env` set to it): the posterior mean after `n_prior` prior
/// trajectories, whose returns come with it; the task's own point with the oracle context;
/// `None` in single-task mode.
pub fn protocol_z(
    model: &PolicyNets,
    env: &mut dyn csp_envs::Env,
    task: &Task,
    n_prior: usize,
    rng: &mut ChaCha8Rng,
) -> Result<(Option<Vec<f32>>, Vec<f64>)> {
    if let Some(z) = model.oracle_z(task)? {
        return Ok((Some(z), Vec::new()));
    }
    let (context, prior_returns) = prior_context(model, env, n_prior, rng)?;
    if model.encoder.is_none() {
        return Ok((None, prior_returns));
    }
    if context.is_empty() {
        bail!("evaluation needs at least one prior trajectory (eval_prior_trajectories = 0)");
    }
    let (mean, _) = model.posterior(&model.transition_rows(&context))?;
    Ok((Some(mean), prior_returns))
}

/// One trajectory of the deployed policy for `z` on the task `env` is set to: its return and
/// the paths its mask keeps.
pub fn deployed_return(
    model: &PolicyNets,
    env: &mut dyn csp_envs::Env,
    z: Option<&[f32]>,
    rng: &mut ChaCha8Rng,
) -> Result<(f64, usize)> {
    let policy = model.host_actor(z)?.policy(ActMode::Deterministic, rng);
    let seed = rng.next_u64();
    let ep = rollout(env, &policy, seed, rng, |_| {});
    Ok((ep.ret, policy.kept_paths()))
}

/// The protocol on `task` (`env` set to it).
pub fn evaluate_task(
    model: &PolicyNets,
    env: &mut dyn csp_envs::Env,
    task: &Task,
    n_prior: usize,
    rng: &mut ChaCha8Rng,
) -> Result<TaskEval> {
    let (z, prior_returns) = protocol_z(model, env, task, n_prior, rng)?;
    let (final_return, kept_paths) = deployed_return(model, env, z.as_deref(), rng)?;
    Ok(TaskEval {
        final_return,
        prior_returns,
        kept_paths,
        z: z.unwrap_or_default(),
    })
}

/// The evaluation protocol of one model on one family, as every study of it runs it: `runs`
/// runs per task (per cell, for the studies), each inferring z from `n_prior` trajectories
/// with z from the prior (the run's `eval_prior_trajectories`).
#[derive(Clone, Copy)]
pub struct Protocol<'a> {
    pub model: &'a PolicyNets,
    pub family: &'a dyn TaskFamily,
    pub runs: usize,
    pub n_prior: usize,
}

impl Protocol<'_> {
    /// The z the protocol infers on `task` (`env` set to it) from its prior trajectories, and
    /// their returns ([`protocol_z`]).
    pub fn z(
        &self,
        env: &mut dyn csp_envs::Env,
        task: &Task,
        rng: &mut ChaCha8Rng,
    ) -> Result<(Option<Vec<f32>>, Vec<f64>)> {
        protocol_z(self.model, env, task, self.n_prior, rng)
    }

    /// One run of the protocol on `task` (`env` set to it): [`evaluate_task`].
    pub fn run(
        &self,
        env: &mut dyn csp_envs::Env,
        task: &Task,
        rng: &mut ChaCha8Rng,
    ) -> Result<TaskEval> {
        evaluate_task(self.model, env, task, self.n_prior, rng)
    }
}

impl std::fmt::Debug for Protocol<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Protocol")
            .field("family", &self.family.name())
            .field("runs", &self.runs)
            .field("n_prior", &self.n_prior)
            .finish_non_exhaustive()
    }
}

/// The protocol on every task of `tasks`, `runs` times each.
pub fn evaluate_tasks(
    protocol: &Protocol,
    tasks: &[Task],
    rng: &mut ChaCha8Rng,
) -> Result<EvalSummary> {
    let runs = protocol.runs;
    let mut env = protocol.family.make_env()?;
    let mut per_task = Vec::with_capacity(tasks.len());
    let mut kept = 0.0;
    for task in tasks {
        env.set_task(task)?;
        let mut sum = 0.0;
        for _ in 0..runs {
            let e = protocol.run(env.as_mut(), task, rng)?;
            sum += e.final_return;
            kept += e.kept_paths as f64;
        }
        per_task.push(sum / runs as f64);
    }
    let n = tasks.len().max(1) as f64;
    Ok(EvalSummary {
        mean_return: per_task.iter().sum::<f64>() / n,
        per_task,
        mean_kept_paths: kept / (n * runs as f64),
    })
}

/// Mean return of a uniformly random policy (actions uniform in `[-1, 1]`), one episode per
/// task and run: the baseline a trained policy has to beat.
pub fn random_policy_return(
    family: &dyn TaskFamily,
    tasks: &[Task],
    runs: usize,
    rng: &mut ChaCha8Rng,
) -> Result<f64> {
    use rand::Rng;
    let mut env = family.make_env()?;
    let spec = env.spec().clone();
    let mut obs = vec![0.0; spec.obs_dim];
    let mut act = vec![0.0; spec.action_dim];
    let mut total = 0.0;
    for task in tasks {
        env.set_task(task)?;
        for _ in 0..runs {
            env.reset(rng.next_u64(), &mut obs);
            for _ in 0..spec.horizon {
                act.iter_mut()
                    .for_each(|a| *a = rng.random_range(-1.0..=1.0));
                let r = env.step(&act, &mut obs);
                total += r.reward;
                if r.terminated || r.truncated {
                    break;
                }
            }
        }
    }
    Ok(total / (tasks.len().max(1) * runs.max(1)) as f64)
}
