//! Where the symbolic network's weights, biases and path probabilities come from.
//!
//! * Contextual (CSP; docs/method.md, "Generator, selector and masks"): the parameter generator Phi(z) — one ReLU MLP
//!   `latent -> 64 -> 64 -> n_weights` and one `-> n_biases` per action dimension — and the
//!   path selector Psi(z) — one MLP `latent -> 64 -> 64 -> n_weights` of scores per action
//!   dimension, output bias initialised to 3.0. The probability of a path is `sigmoid(score)`.
//! * Free (single-task mode): the weights, biases and scores are parameters
//!   themselves; scores start at 1, are clipped to `[0, 1]` after every step and are the
//!   probabilities directly.
//!
//! Both produce [`PathParams`] with a leading task axis, in `SymbolicArch`'s flat layout.

use crate::nets::nn::{EnsembleMlp, param};
use crate::nets::params::ParamStore;
use anyhow::{Result, bail};
use candle_core::{Tensor, Var};
use rand_chacha::ChaCha8Rng;

/// The bias the path selector's output layer starts with: `sigmoid(3) = 0.953`.
pub const SCORE_INIT_BIAS: f64 = 3.0;
/// Offset keeping `log p` and `log(1 - p)` finite for free probabilities of exactly 0 or 1
/// (as the authors' code).
const LOGIT_EPS: f64 = 1e-20;

/// The generated symbolic parameters of one action dimension of one task, on the host, in
/// `SymbolicArch`'s layout (what rollouts evaluate and `csp-export` prunes).
#[derive(Clone, Debug, PartialEq)]
pub struct ActionParams {
    pub weights: Vec<f32>,
    pub biases: Vec<f32>,
    /// Selection probability of every weight (`sigmoid(score)`; the free scores in
    /// single-task mode).
    pub probs: Vec<f32>,
}

/// The symbolic network's parameters for a batch of tasks, each `[T, action_dim, n]`.
#[derive(Debug, Clone)]
pub struct PathParams {
    pub weights: Tensor,
    pub biases: Tensor,
    /// `log p - log(1 - p)`: what the binary-concrete relaxation perturbs.
    pub logits: Tensor,
    /// Selection probabilities `p`.
    pub probs: Tensor,
    /// The raw scores of the contextual selector (for its range hinge); `None` in single-task
    /// mode.
    pub scores: Option<Tensor>,
}

/// The parameter generator and path selector (contextual) or the free parameters (single task).
#[derive(Debug, Clone)]
pub enum SymbolicParams {
    Contextual {
        weights: EnsembleMlp,
        biases: EnsembleMlp,
        scores: EnsembleMlp,
        action_dim: usize,
    },
    Free {
        weights: Var,
        biases: Var,
        scores: Var,
    },
}

impl SymbolicParams {
    #[expect(
        clippy::too_many_arguments,
        reason = "the generator's full description"
    )]
    pub fn contextual(
        ps: &mut ParamStore,
        name: &str,
        action_dim: usize,
        latent_dim: usize,
        hidden: &[usize],
        n_weights: usize,
        n_biases: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<Self> {
        let w = format!("{name}.weights");
        let b = format!("{name}.biases");
        let s = format!("{name}.scores");
        Ok(Self::Contextual {
            weights: EnsembleMlp::new(
                ps, &w, action_dim, latent_dim, hidden, n_weights, None, rng,
            )?,
            biases: EnsembleMlp::new(ps, &b, action_dim, latent_dim, hidden, n_biases, None, rng)?,
            scores: EnsembleMlp::new(
                ps,
                &s,
                action_dim,
                latent_dim,
                hidden,
                n_weights,
                Some(SCORE_INIT_BIAS),
                rng,
            )?,
            action_dim,
        })
    }

    /// Free parameters: weights and biases uniform in `±1/sqrt(10)` (as the authors' code),
    /// scores 1.
    pub fn free(
        ps: &mut ParamStore,
        name: &str,
        action_dim: usize,
        n_weights: usize,
        n_biases: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<Self> {
        let k = 1.0 / 10f64.sqrt();
        Ok(Self::Free {
            weights: ps.uniform(&format!("{name}.weights"), &[action_dim, n_weights], k, rng)?,
            biases: ps.uniform(&format!("{name}.biases"), &[action_dim, n_biases], k, rng)?,
            scores: ps.constant(&format!("{name}.scores"), &[action_dim, n_weights], 1.0)?,
        })
    }

    pub fn is_contextual(&self) -> bool {
        matches!(self, Self::Contextual { .. })
    }

    /// The parameters for `tasks` tasks: contextual ones from `z: [tasks, latent]`, free ones
    /// repeated (`z` must then be `None`).
    pub fn params(&self, z: Option<&Tensor>, tasks: usize, track: bool) -> Result<PathParams> {
        match (self, z) {
            (
                Self::Contextual {
                    weights,
                    biases,
                    scores,
                    action_dim,
                },
                Some(z),
            ) => {
                let (t, l) = z.dims2()?;
                if t != tasks {
                    bail!("generator: z has {t} rows for {tasks} tasks");
                }
                // [A, T, latent] -> each ensemble -> [A, T, out] -> [T, A, out]
                let zb = z
                    .unsqueeze(0)?
                    .broadcast_as((*action_dim, t, l))?
                    .contiguous()?;
                let per_task = |e: &EnsembleMlp| -> Result<Tensor> {
                    Ok(e.forward(&zb, track)?.transpose(0, 1)?.contiguous()?)
                };
                let s = per_task(scores)?;
                Ok(PathParams {
                    weights: per_task(weights)?,
                    biases: per_task(biases)?,
                    probs: candle_nn::ops::sigmoid(&s)?,
                    logits: s.clone(),
                    scores: Some(s),
                })
            }
            (
                Self::Free {
                    weights,
                    biases,
                    scores,
                },
                None,
            ) => {
                let rep = |v: &Var| -> Result<Tensor> {
                    let t = param(v, track);
                    let (a, n) = t.dims2()?;
                    Ok(t.unsqueeze(0)?.broadcast_as((tasks, a, n))?.contiguous()?)
                };
                let p = rep(scores)?.clamp(0.0, 1.0)?;
                let logits =
                    ((&p + LOGIT_EPS)?.log()? - (p.affine(-1.0, 1.0)? + LOGIT_EPS)?.log()?)?;
                Ok(PathParams {
                    weights: rep(weights)?,
                    biases: rep(biases)?,
                    logits,
                    probs: p,
                    scores: None,
                })
            }
            (Self::Contextual { .. }, None) => bail!("the contextual generator needs z"),
            (Self::Free { .. }, Some(_)) => bail!("single-task parameters take no z"),
        }
    }

    /// Single-task mode: clips the scores to `[0, 1]` (after every optimizer step).
    pub fn project(&self) -> Result<()> {
        if let Self::Free { scores, .. } = self {
            scores.set(&scores.as_detached_tensor().clamp(0.0, 1.0)?)?;
        }
        Ok(())
    }
}
