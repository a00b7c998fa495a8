//! Data collection (PEARL's schedule; docs/method.md, "Data schedule"): rollouts of the host-side policy into
//! the per-task RL and encoder buffers.
//!
//! `collect` runs whole episodes until at least the requested number of transitions is stored
//! (as PEARL, the last episode is not cut). With z from the prior, z is resampled for every
//! episode; with z from the posterior, the posterior is re-inferred before every episode from
//! a context drawn from the task's encoder buffer (`ContextDraw`).

use crate::config::ContextDraw;
use crate::nets::encoder::ContextLayout;
use crate::nets::host::{ActMode, RolloutPolicy};
use crate::nets::policy::PolicyNets;
use crate::rollout::replay::{Batch, ReplayBuffer, Step};
use anyhow::Result;
use csp_envs::Env;
use rand::{Rng, RngCore};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Where an episode's z comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ZSource {
    Prior,
    Posterior,
}

/// The two buffers of every train task.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskBuffers {
    pub rl: Vec<ReplayBuffer>,
    pub enc: Vec<ReplayBuffer>,
}

impl TaskBuffers {
    pub fn new(tasks: usize, obs_dim: usize, action_dim: usize, capacity: usize) -> Self {
        Self {
            rl: (0..tasks)
                .map(|_| ReplayBuffer::new(obs_dim, action_dim, capacity))
                .collect(),
            enc: (0..tasks)
                .map(|_| ReplayBuffer::new(obs_dim, action_dim, capacity))
                .collect(),
        }
    }

    /// Synthetic replay data for benchmarks and tests: `per_task` transitions per task in both
    /// buffers, every number uniform in `[-1, 1]`, 5 % of them terminal.
    pub fn random(
        tasks: usize,
        obs_dim: usize,
        action_dim: usize,
        per_task: usize,
        rng: &mut impl Rng,
    ) -> Self {
        let mut b = Self::new(tasks, obs_dim, action_dim, per_task.max(1));
        let v = |n: usize, rng: &mut dyn RngCore| -> Vec<f32> {
            (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
        };
        for t in 0..tasks {
            for _ in 0..per_task {
                let (o, n, a) = (v(obs_dim, rng), v(obs_dim, rng), v(action_dim, rng));
                let s = Step {
                    obs: &o,
                    action: &a,
                    reward: rng.random_range(-1.0..1.0),
                    next_obs: &n,
                    terminated: rng.random_bool(0.05),
                    truncated: false,
                };
                b.rl[t].push(&s);
                b.enc[t].push(&s);
            }
        }
        b
    }
}

/// One finished episode.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Episode {
    pub ret: f64,
    pub steps: usize,
}

/// Runs one episode of `policy` from a reset with `reset_seed`, calling `sink` per transition.
pub fn rollout(
    env: &mut dyn Env,
    policy: &RolloutPolicy,
    reset_seed: u64,
    rng: &mut ChaCha8Rng,
    mut sink: impl FnMut(&Step),
) -> Episode {
    let spec = env.spec().clone();
    let (n, a) = (spec.obs_dim, spec.action_dim);
    let mut obs64 = vec![0.0; n];
    env.reset(reset_seed, &mut obs64);
    let mut obs: Vec<f32> = obs64.iter().map(|&v| v as f32).collect();
    let mut act64 = vec![0.0; a];
    let mut next64 = vec![0.0; n];
    let mut ep = Episode::default();
    for _ in 0..spec.horizon {
        policy.act(&obs, rng, &mut act64);
        let r = env.step(&act64, &mut next64);
        let next: Vec<f32> = next64.iter().map(|&v| v as f32).collect();
        let act: Vec<f32> = act64.iter().map(|&v| v as f32).collect();
        ep.ret += r.reward;
        ep.steps += 1;
        sink(&Step {
            obs: &obs,
            action: &act,
            reward: r.reward as f32,
            next_obs: &next,
            terminated: r.terminated,
            truncated: r.truncated,
        });
        obs = next;
        if r.terminated || r.truncated {
            break;
        }
    }
    ep
}

/// A z drawn from the prior `N(0, I)`.
pub fn prior_z(latent: usize, rng: &mut ChaCha8Rng) -> Vec<f32> {
    (0..latent)
        .map(|_| rng.sample::<f32, _>(StandardNormal))
        .collect()
}

/// A context drawn from `buf` as `draw` says, flattened (`draw.size x layout.width()`).
pub fn sample_context(
    buf: &ReplayBuffer,
    draw: ContextDraw,
    layout: ContextLayout,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<f32>> {
    let mut b = Batch::default();
    buf.sample_context_into(draw, rng, &mut b)?;
    Ok(context_rows(&b, layout))
}

/// The context rows of a batch.
pub fn context_rows(b: &Batch, layout: ContextLayout) -> Vec<f32> {
    let (n, a) = (layout.obs_dim, layout.action_dim);
    let mut out = Vec::with_capacity(b.rows * layout.width());
    for i in 0..b.rows {
        layout.push_row(
            &b.obs[i * n..(i + 1) * n],
            &b.actions[i * a..(i + 1) * a],
            b.rewards[i],
            &b.next_obs[i * n..(i + 1) * n],
            &mut out,
        );
    }
    out
}

/// Counters of one collection call.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Collected {
    pub steps: usize,
    pub episodes: usize,
    pub return_sum: f64,
}

/// Collects at least `steps` transitions of task `task` into its RL buffer (and its encoder
/// buffer when `to_encoder`), exploring with z from `source`, or with `oracle_z` when given
/// (the oracle context: the task's own parameters, whatever the phase).
#[expect(clippy::too_many_arguments, reason = "one collection phase's inputs")]
pub fn collect(
    model: &PolicyNets,
    env: &mut dyn Env,
    buffers: &mut TaskBuffers,
    task: usize,
    steps: usize,
    source: ZSource,
    to_encoder: bool,
    context: ContextDraw,
    oracle_z: Option<&[f32]>,
    rng: &mut ChaCha8Rng,
) -> Result<Collected> {
    let mut done = Collected::default();
    while done.steps < steps {
        let z = match (&model.encoder, source) {
            _ if oracle_z.is_some() => oracle_z.map(<[f32]>::to_vec),
            (None, _) => None,
            (Some(_), ZSource::Prior) => Some(prior_z(model.latent_dim, rng)),
            (Some(enc), ZSource::Posterior) => {
                if buffers.enc[task].is_empty() {
                    Some(prior_z(model.latent_dim, rng))
                } else {
                    let rows = sample_context(&buffers.enc[task], context, enc.layout(), rng)?;
                    let (mean, var) = model.posterior(&rows)?;
                    Some(
                        mean.iter()
                            .zip(&var)
                            .map(|(m, v)| m + v.sqrt() * rng.sample::<f32, _>(StandardNormal))
                            .collect(),
                    )
                }
            }
        };
        let policy = model
            .host_actor(z.as_deref())?
            .policy(ActMode::Explore, rng);
        let seed = rng.next_u64();
        let (rl, enc) = (&mut buffers.rl[task], &mut buffers.enc[task]);
        let ep = rollout(env, &policy, seed, rng, |s| {
            rl.push(s);
            if to_encoder {
                enc.push(s);
            }
        });
        done.steps += ep.steps;
        done.episodes += 1;
        done.return_sum += ep.ret;
    }
    Ok(done)
}
