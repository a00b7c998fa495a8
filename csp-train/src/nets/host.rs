//! Policies copied to the host for rollouts.
//!
//! Environments step on the CPU one transition at a time; calling candle for each step would
//! cost tens of microseconds of dispatch per tiny operation. So before a batch of rollouts the
//! actor's parameters for the current z are copied out once ([`crate::nets::actor::Actor::host`]) and
//! each step runs in plain Rust: the symbolic network through `csp_runtime::SymbolicArch::forward`
//! (the runtime's own reference evaluator, so the evaluated policy *is* the formula's
//! semantics), the standard-deviation network and PEARL's actor as small dense loops.

use crate::nets::nn::Mlp;
use crate::nets::symbolic::params::ActionParams;
use anyhow::Result;
use csp_runtime::SymbolicArch;
use csp_runtime::arch::is_selected;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Bounds of the policy's log standard deviation, shared by the candle actors and their host
/// copies.
pub const LOG_STD_MIN: f64 = -20.0;
pub const LOG_STD_MAX: f64 = 2.0;

/// One dense layer on the host, `w` row-major `[in][out]`.
#[derive(Clone, Debug)]
struct HostLayer {
    w: Vec<f32>,
    b: Vec<f32>,
    input: usize,
    output: usize,
}

/// A ReLU MLP on the host.
#[derive(Clone, Debug)]
pub struct HostMlp {
    layers: Vec<HostLayer>,
}

impl HostMlp {
    pub fn from_mlp(mlp: &Mlp) -> Result<Self> {
        let layers = mlp
            .layers()
            .iter()
            .map(|l| -> Result<HostLayer> {
                let (input, output) = l.weight().as_tensor().dims2()?;
                Ok(HostLayer {
                    w: l.weight().as_tensor().flatten_all()?.to_vec1::<f32>()?,
                    b: l.bias().as_tensor().to_vec1::<f32>()?,
                    input,
                    output,
                })
            })
            .collect::<Result<_>>()?;
        Ok(Self { layers })
    }

    pub fn input_dim(&self) -> usize {
        self.layers[0].input
    }

    /// The network's output for `x`.
    pub fn forward(&self, x: &[f32]) -> Vec<f32> {
        let mut h = x.to_vec();
        let last = self.layers.len() - 1;
        for (i, l) in self.layers.iter().enumerate() {
            let mut y = l.b.clone();
            for (k, &xk) in h.iter().enumerate().take(l.input) {
                if xk == 0.0 {
                    continue;
                }
                let row = &l.w[k * l.output..(k + 1) * l.output];
                for (yj, wj) in y.iter_mut().zip(row) {
                    *yj += xk * wj;
                }
            }
            if i < last {
                y.iter_mut().for_each(|v| *v = v.max(0.0));
            }
            h = y;
        }
        h
    }
}

/// An actor's policy for one z, on the host.
#[derive(Clone, Debug)]
pub enum HostActor {
    Symbolic {
        arch: SymbolicArch,
        actions: Vec<ActionParams>,
        std: HostMlp,
        z: Vec<f32>,
    },
    Mlp {
        mlp: HostMlp,
        z: Vec<f32>,
        action_dim: usize,
    },
}

/// How a rollout acts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActMode {
    /// Training data: masks Bernoulli(p) (fixed for the episode), actions sampled.
    Explore,
    /// Evaluation: the deployed formula, mask `p > 0.5`, the mean action.
    Deterministic,
}

/// A [`HostActor`] with its masks fixed, ready to act.
#[derive(Clone, Debug)]
pub struct RolloutPolicy {
    actor: HostActor,
    mode: ActMode,
    /// Per action dimension: masked weights (f64) and biases.
    masked: Vec<(Vec<f64>, Vec<f64>)>,
    ones: Vec<f64>,
    kept: usize,
}

impl HostActor {
    /// Fixes the masks: Bernoulli(p) drawn from `rng` when exploring, `p > 0.5` otherwise.
    pub fn policy(&self, mode: ActMode, rng: &mut ChaCha8Rng) -> RolloutPolicy {
        let mut masked = Vec::new();
        let mut ones = Vec::new();
        let mut kept = 0;
        if let HostActor::Symbolic { arch, actions, .. } = self {
            for p in actions {
                let w = p
                    .weights
                    .iter()
                    .zip(&p.probs)
                    .map(|(&w, &pr)| {
                        let keep = match mode {
                            ActMode::Explore => (rng.random::<f32>()) < pr,
                            ActMode::Deterministic => is_selected(pr),
                        };
                        kept += keep as usize;
                        if keep { w as f64 } else { 0.0 }
                    })
                    .collect();
                masked.push((w, p.biases.iter().map(|&b| b as f64).collect()));
            }
            ones = vec![1.0; arch.n_weights()];
        }
        RolloutPolicy {
            actor: self.clone(),
            mode,
            masked,
            ones,
            kept,
        }
    }
}

impl RolloutPolicy {
    /// The action in `[-1, 1]^A` for observation `obs` (already rounded to f32 precision).
    pub fn act(&self, obs: &[f32], rng: &mut ChaCha8Rng, out: &mut [f64]) {
        match &self.actor {
            HostActor::Symbolic { arch, std, z, .. } => {
                let x: Vec<f64> = obs.iter().map(|&v| v as f64).collect();
                let mean: Vec<f64> = self
                    .masked
                    .iter()
                    .map(|(w, b)| arch.forward(w, &self.ones, b, &x))
                    .collect();
                match self.mode {
                    ActMode::Deterministic => {
                        for (o, m) in out.iter_mut().zip(&mean) {
                            *o = m.tanh();
                        }
                    }
                    ActMode::Explore => {
                        let mut input = obs.to_vec();
                        input.extend_from_slice(z);
                        let log_std = std.forward(&input);
                        for ((o, m), ls) in out.iter_mut().zip(&mean).zip(log_std) {
                            let s = (ls as f64).clamp(LOG_STD_MIN, LOG_STD_MAX).exp();
                            let e: f64 = rng.sample(StandardNormal);
                            *o = (m + s * e).tanh();
                        }
                    }
                }
            }
            HostActor::Mlp { mlp, z, action_dim } => {
                let mut input = obs.to_vec();
                input.extend_from_slice(z);
                let y = mlp.forward(&input);
                for (k, o) in out.iter_mut().enumerate().take(*action_dim) {
                    let m = y[k] as f64;
                    *o = match self.mode {
                        ActMode::Deterministic => m.tanh(),
                        ActMode::Explore => {
                            let s = (y[action_dim + k] as f64)
                                .clamp(LOG_STD_MIN, LOG_STD_MAX)
                                .exp();
                            let e: f64 = rng.sample(StandardNormal);
                            (m + s * e).tanh()
                        }
                    };
                }
            }
        }
    }

    /// Number of paths kept by the masks, summed over action dimensions (0 for the MLP).
    pub fn kept_paths(&self) -> usize {
        self.kept
    }
}
