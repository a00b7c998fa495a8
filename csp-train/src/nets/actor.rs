//! The actors: CSP's symbolic network and PEARL's neural network, behind one enum.
//!
//! Both are tanh-Gaussian policies, `a = tanh(u)`, `u ~ N(mean(s), sigma)`, trained by the same
//! soft actor-critic ([`crate::sac::step`]); they differ in where the mean comes from:
//!
//! * [`Actor::Symbolic`]: the mean is the symbolic network `f(s)` whose weights and paths come
//!   from Phi(z), Psi(z) (or free parameters in single-task mode); sigma comes from a separate
//!   MLP `F(s, z)` with two hidden layers of 64 that is never exported (docs/method.md).
//! * [`Actor::Mlp`]: PEARL's actor, an MLP `(s, z) -> 300 -> 300 -> 300 -> (mean, log sigma)`
//!   (the baseline), with PEARL's small penalties on the mean and log sigma.
//!
//! Mask modes: training uses the binary-concrete relaxation with `samples`
//! masks per task, `m = sigmoid((logit p + logistic noise) / tau)`; target actions and data
//! collection use a Bernoulli(p) mask per task; deployment uses `p > 0.5`.

use crate::nets::host::{HostActor, HostMlp};
use crate::nets::nn::{Init, Mlp};
use crate::nets::noise::Noise;
use crate::nets::params::ParamStore;
use crate::nets::symbolic::mask::relaxed_masked_weights;
use crate::nets::symbolic::network::SymbolicNet;
use crate::nets::symbolic::ops::clamp;
use crate::nets::symbolic::params::{ActionParams, PathParams, SymbolicParams};
use crate::nets::symbolic::regularizers::{hinge_sum, mean_abs};
use anyhow::{Result, bail};
use candle_core::{DType, Tensor};
use csp_runtime::SymbolicArch;
use rand_chacha::ChaCha8Rng;

use crate::nets::host::{LOG_STD_MAX, LOG_STD_MIN};

/// How the symbolic network's paths are masked in one forward pass.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MaskMode {
    /// Binary-concrete masks, `samples` per task, at temperature `tau` (the actor loss).
    Relaxed { samples: usize, tau: f64 },
    /// One Bernoulli(p) mask per task (target actions, data collection).
    Sampled,
    /// `p > 0.5` (the deployed formula).
    Deterministic,
}

/// Weights of the actor's regularisers (docs/method.md, "One gradient step").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RegWeights {
    /// alpha_1, on the operator penalties.
    pub penalty: f64,
    /// alpha_2, on L_select.
    pub select: f64,
    /// Weight of the hinge keeping the selector's scores in `[-bound, bound]`.
    pub score_hinge: f64,
    pub score_bound: f64,
    /// Weight of the mean absolute generated weight.
    pub weight_l1: f64,
    /// PEARL's penalties on the neural actor's mean and log sigma.
    pub mlp_mean: f64,
    pub mlp_log_std: f64,
    /// Not a weight but part of the same loss: the `e` of [`tanh_gaussian`]'s squashing
    /// correction (0: exact).
    pub log_prob_jacobian_eps: f64,
}

/// Regularisation terms of one actor forward pass (all scalars).
#[derive(Debug)]
pub struct Regularizers {
    /// What is added to the actor loss: the weighted sum of the terms below.
    pub total: Tensor,
    /// L_penalty: operator penalties summed over operators and action dimensions, averaged
    /// over the states.
    pub penalty: Tensor,
    /// L_select (unweighted).
    pub select: Tensor,
    /// Expected L0 norm as a ratio of all weights: `mean_tasks sum(p) / (A * n_weights)`.
    pub expected_l0: Tensor,
}

/// One batch of actions from the policy.
#[derive(Debug)]
pub struct ActorOut {
    /// `[S * T * B, A]`, ordered (sample, task, state).
    pub actions: Tensor,
    /// `[S * T * B]`.
    pub log_pi: Tensor,
    /// Number of mask samples `S` (1 except in relaxed mode).
    pub samples: usize,
    /// Present when computed with `track`.
    pub reg: Option<Regularizers>,
}

/// CSP's actor.
#[derive(Clone, Debug)]
pub struct SymbolicActor {
    pub net: SymbolicNet,
    pub params: SymbolicParams,
    pub std_net: Mlp,
    pub action_dim: usize,
    pub latent_dim: usize,
}

/// PEARL's neural actor.
#[derive(Clone, Debug)]
pub struct MlpActor {
    pub mlp: Mlp,
    pub action_dim: usize,
    pub latent_dim: usize,
}

/// Either actor.
#[derive(Clone, Debug)]
pub enum Actor {
    Symbolic(SymbolicActor),
    Mlp(MlpActor),
}

impl SymbolicActor {
    /// Parameters under `actor.`; `latent_dim == 0` gives the single-task (free) version.
    pub fn new(
        ps: &mut ParamStore,
        arch: &SymbolicArch,
        action_dim: usize,
        latent_dim: usize,
        generator_hidden: &[usize],
        std_hidden: &[usize],
        rng: &mut ChaCha8Rng,
    ) -> Result<Self> {
        let (nw, nb) = (arch.n_weights(), arch.n_biases());
        let params = if latent_dim > 0 {
            SymbolicParams::contextual(
                ps,
                "actor.gen",
                action_dim,
                latent_dim,
                generator_hidden,
                nw,
                nb,
                rng,
            )?
        } else {
            SymbolicParams::free(ps, "actor.free", action_dim, nw, nb, rng)?
        };
        let std_net = Mlp::new(
            ps,
            "actor.std",
            arch.n_inputs() + latent_dim,
            std_hidden,
            action_dim,
            Init::Torch,
            Init::Torch,
            rng,
        )?;
        Ok(Self {
            net: SymbolicNet::new(arch),
            params,
            std_net,
            action_dim,
            latent_dim,
        })
    }
}

impl MlpActor {
    /// rlkit's `TanhGaussianPolicy` initialisation (output layers `±1e-3`).
    pub fn new(
        ps: &mut ParamStore,
        obs_dim: usize,
        action_dim: usize,
        latent_dim: usize,
        hidden: &[usize],
        rng: &mut ChaCha8Rng,
    ) -> Result<Self> {
        let mlp = Mlp::new(
            ps,
            "actor.mlp",
            obs_dim + latent_dim,
            hidden,
            2 * action_dim,
            Init::FanInBias01,
            Init::Uniform(1e-3),
            rng,
        )?;
        Ok(Self {
            mlp,
            action_dim,
            latent_dim,
        })
    }
}

/// `[T, B, n]` observations and `[T, L]` z -> `[T * B, n + L]` network inputs.
pub fn obs_with_z(obs: &Tensor, z: Option<&Tensor>) -> Result<Tensor> {
    let (t, b, n) = obs.dims3()?;
    let flat = obs.reshape((t * b, n))?;
    match z {
        None => Ok(flat),
        Some(z) => {
            let l = z.dim(1)?;
            let zr = z
                .unsqueeze(1)?
                .broadcast_as((t, b, l))?
                .reshape((t * b, l))?;
            Ok(Tensor::cat(&[&flat, &zr], 1)?)
        }
    }
}

/// Samples `a = tanh(mean + std * eps)` and its log-probability under the tanh-Gaussian.
///
/// `log pi = sum_A [ -eps^2/2 - log std - ln(2 pi)/2 - ln(1 - tanh(u)^2) ]`. With
/// `jacobian_eps == 0` the last term is exact, `ln(1 - tanh(u)^2) = 2 (ln 2 - u -
/// softplus(-2u))`, finite for any `u` but growing like `2|u|`; with `jacobian_eps = e > 0` it
/// is `ln(1 - tanh(u)^2 + e)` (rlkit's TanhNormal, the authors' code, uses e = 1e-6), at most
/// `-ln(e)` per dimension, so a huge pre-tanh mean cannot make log pi (and through the Bellman
/// target's entropy term, the Q values) huge.
pub fn tanh_gaussian(
    mean: &Tensor,
    log_std: &Tensor,
    eps: &Tensor,
    jacobian_eps: f64,
) -> Result<(Tensor, Tensor)> {
    let u = (mean + (log_std.exp()? * eps)?)?;
    let actions = u.tanh()?;
    let half_ln_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
    let log_jac = if jacobian_eps > 0.0 {
        (actions.sqr()?.affine(-1.0, 1.0 + jacobian_eps)?).log()?
    } else {
        ((crate::nets::nn::softplus(&u.affine(-2.0, 0.0)?)? + &u)?
            .affine(-2.0, 2.0 * std::f64::consts::LN_2))?
    };
    let per_dim = ((eps.sqr()?.affine(-0.5, -half_ln_2pi)? - log_std)? - log_jac)?;
    Ok((actions, per_dim.sum(1)?))
}

impl Actor {
    pub fn action_dim(&self) -> usize {
        match self {
            Actor::Symbolic(a) => a.action_dim,
            Actor::Mlp(a) => a.action_dim,
        }
    }

    /// Actions for states `obs: [T, B, n]` of `T` tasks with context `z: [T, L]` (already
    /// detached; `None` in single-task mode). `l0_target` is the current L_select budget
    /// (a ratio of all weights).
    #[expect(clippy::too_many_arguments, reason = "one forward pass's inputs")]
    pub fn sample(
        &self,
        obs: &Tensor,
        z: Option<&Tensor>,
        mode: MaskMode,
        noise: &mut Noise,
        track: bool,
        reg: &RegWeights,
        l0_target: f64,
    ) -> Result<ActorOut> {
        match self {
            Actor::Symbolic(a) => a.sample(obs, z, mode, noise, track, reg, l0_target),
            Actor::Mlp(a) => a.sample(obs, z, noise, track, reg),
        }
    }

    /// The actor's policy for one z, copied to the host for rollouts.
    pub fn host(&self, z: Option<&[f32]>, device: &candle_core::Device) -> Result<HostActor> {
        let zt = match z {
            Some(z) => Some(Tensor::from_slice(z, (1, z.len()), device)?),
            None => None,
        };
        match self {
            Actor::Symbolic(a) => {
                let pp = a.params.params(zt.as_ref(), 1, false)?;
                Ok(HostActor::Symbolic {
                    arch: a.net.arch().clone(),
                    actions: action_params(&pp)?,
                    std: HostMlp::from_mlp(&a.std_net)?,
                    z: z.map(<[f32]>::to_vec).unwrap_or_default(),
                })
            }
            Actor::Mlp(a) => Ok(HostActor::Mlp {
                mlp: HostMlp::from_mlp(&a.mlp)?,
                z: z.map(<[f32]>::to_vec).unwrap_or_default(),
                action_dim: a.action_dim,
            }),
        }
    }
}

/// Per-action-dimension weights, biases and probabilities of the first task of `pp`.
pub fn action_params(pp: &PathParams) -> Result<Vec<ActionParams>> {
    let w = pp.weights.get(0)?.to_dtype(DType::F32)?.to_vec2::<f32>()?;
    let b = pp.biases.get(0)?.to_dtype(DType::F32)?.to_vec2::<f32>()?;
    let p = pp.probs.get(0)?.to_dtype(DType::F32)?.to_vec2::<f32>()?;
    Ok(w.into_iter()
        .zip(b)
        .zip(p)
        .map(|((weights, biases), probs)| ActionParams {
            weights,
            biases,
            probs,
        })
        .collect())
}

impl SymbolicActor {
    #[expect(clippy::too_many_arguments, reason = "one forward pass's inputs")]
    fn sample(
        &self,
        obs: &Tensor,
        z: Option<&Tensor>,
        mode: MaskMode,
        noise: &mut Noise,
        track: bool,
        reg: &RegWeights,
        l0_target: f64,
    ) -> Result<ActorOut> {
        let (t, b, _) = obs.dims3()?;
        let a = self.action_dim;
        let arch = self.net.arch();
        let (nw, nb) = (arch.n_weights(), arch.n_biases());
        let pp = self.params.params(z, t, track)?;
        // The masked weights, `[S, T, A, nw]`.
        let hard = |masks: Tensor| masks.broadcast_mul(&pp.weights.unsqueeze(0)?);
        let (s, masked) = match mode {
            MaskMode::Relaxed { samples, tau } => {
                let l = noise.logistic(&[samples, t, a, nw])?;
                let fused = self.net.is_fused();
                let masked = relaxed_masked_weights(&pp.logits, &pp.weights, &l, tau, fused)?;
                (samples, masked)
            }
            MaskMode::Sampled => {
                let u = noise.uniform(&[1, t, a, nw])?;
                let masks = u
                    .lt(&pp.probs.detach().unsqueeze(0)?)?
                    .to_dtype(pp.weights.dtype())?;
                (1, hard(masks)?)
            }
            MaskMode::Deterministic => {
                let masks = pp
                    .probs
                    .detach()
                    .gt(f64::from(csp_runtime::arch::SELECT_THRESHOLD))?
                    .to_dtype(pp.weights.dtype())?
                    .unsqueeze(0)?;
                (1, hard(masks)?)
            }
        };
        let g = s * t * a;
        let weights = masked.reshape((g, nw))?;
        let biases = pp
            .biases
            .unsqueeze(0)?
            .broadcast_as((s, t, a, nb))?
            .reshape((g, nb))?;
        // [T, n, B]: group (sample, task, action) reads its task's states.
        let x = obs.transpose(1, 2)?.contiguous()?;
        let out = self.net.forward_grouped(&weights, &biases, &x, a, track)?;
        let mean = out
            .f
            .reshape((s, t, a, b))?
            .permute((0, 1, 3, 2))?
            .reshape((s * t * b, a))?;
        let log_std = clamp(
            &self.std_net.forward(&obs_with_z(obs, z)?, track)?,
            LOG_STD_MIN,
            LOG_STD_MAX,
        )?;
        let log_std = log_std
            .unsqueeze(0)?
            .broadcast_as((s, t * b, a))?
            .reshape((s * t * b, a))?;
        let eps = noise.normal(&[s * t * b, a])?;
        let (actions, log_pi) = tanh_gaussian(&mean, &log_std, &eps, reg.log_prob_jacobian_eps)?;
        let reg = if track {
            let penalty = (out.penalty_sum.expect("asked for") / (s * t * b) as f64)?;
            let total_w = (a * nw) as f64;
            let sum_p = pp.probs.sum((1, 2))?; // [T]
            let select = ((sum_p
                .affine(1.0, -l0_target * total_w)?
                .relu()?
                .mean_all()?)
                / a as f64)?;
            let expected_l0 = (sum_p.mean_all()? / total_w)?;
            let fused = self.net.is_fused();
            let l1 = mean_abs(&pp.weights, fused)?;
            let mut total = ((&penalty * reg.penalty)? + (&select * reg.select)?)?;
            total = (total + (l1 * reg.weight_l1)?)?;
            if let Some(scores) = &pp.scores {
                let hinge = hinge_sum(scores, reg.score_bound, fused)?;
                total = (total + (hinge * reg.score_hinge)?)?;
            }
            Some(Regularizers {
                total,
                penalty,
                select,
                expected_l0,
            })
        } else {
            None
        };
        Ok(ActorOut {
            actions,
            log_pi,
            samples: s,
            reg,
        })
    }
}

impl MlpActor {
    fn sample(
        &self,
        obs: &Tensor,
        z: Option<&Tensor>,
        noise: &mut Noise,
        track: bool,
        reg: &RegWeights,
    ) -> Result<ActorOut> {
        if z.is_some() != (self.latent_dim > 0) {
            bail!(
                "neural actor: z given = {}, latent dim {}",
                z.is_some(),
                self.latent_dim
            );
        }
        let a = self.action_dim;
        let out = self.mlp.forward(&obs_with_z(obs, z)?, track)?;
        let mean = out.narrow(1, 0, a)?;
        let log_std = clamp(&out.narrow(1, a, a)?, LOG_STD_MIN, LOG_STD_MAX)?;
        let eps = noise.normal(&[mean.dim(0)?, a])?;
        let (actions, log_pi) = tanh_gaussian(&mean, &log_std, &eps, reg.log_prob_jacobian_eps)?;
        let reg = if track {
            let m = mean.sqr()?.mean_all()?;
            let s = log_std.sqr()?.mean_all()?;
            let zero = Tensor::zeros((), DType::F32, mean.device())?;
            Some(Regularizers {
                total: ((m * reg.mlp_mean)? + (s * reg.mlp_log_std)?)?,
                penalty: zero.clone(),
                select: zero.clone(),
                expected_l0: zero,
            })
        } else {
            None
        };
        Ok(ActorOut {
            actions,
            log_pi,
            samples: 1,
            reg,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    #[test]
    fn tanh_gaussian_log_prob_matches_the_density() {
        // Density of a = tanh(u), u ~ N(m, s): N(u; m, s) / (1 - a^2).
        let dev = Device::Cpu;
        let mean = Tensor::new(&[[0.3f32, -1.2]], &dev).unwrap();
        let log_std = Tensor::new(&[[-0.5f32, 0.4]], &dev).unwrap();
        let eps = Tensor::new(&[[0.7f32, -1.9]], &dev).unwrap();
        let (a, lp) = tanh_gaussian(&mean, &log_std, &eps, 0.0).unwrap();
        let a = a.to_vec2::<f32>().unwrap();
        let mut want = 0.0f64;
        for (k, (m, ls, e)) in [(0.3f64, -0.5f64, 0.7f64), (-1.2, 0.4, -1.9)]
            .into_iter()
            .enumerate()
        {
            let s = ls.exp();
            let u = m + s * e;
            assert!((u.tanh() as f32 - a[0][k]).abs() < 1e-6);
            let normal = (-(u - m).powi(2) / (2.0 * s * s)).exp()
                / (s * (2.0 * std::f64::consts::PI).sqrt());
            want += (normal / (1.0 - u.tanh().powi(2))).ln();
        }
        let got = lp.to_vec1::<f32>().unwrap()[0] as f64;
        assert!((got - want).abs() < 1e-4, "{got} vs {want}");
    }

    #[test]
    fn a_jacobian_eps_caps_log_prob_for_huge_means_only() {
        let dev = Device::Cpu;
        let lp = |m: f64, e: f64| {
            let (_, lp) = tanh_gaussian(
                &Tensor::new(&[[m]], &dev).unwrap(),
                &Tensor::new(&[[0.0f64]], &dev).unwrap(),
                &Tensor::new(&[[0.5f64]], &dev).unwrap(),
                e,
            )
            .unwrap();
            lp.to_vec1::<f64>().unwrap()[0]
        };
        // Moderate means: rlkit's 1e-6 changes log pi by less than 1e-4.
        for m in [-2.0, -0.3, 0.0, 0.9, 1.5] {
            assert!((lp(m, 1e-6) - lp(m, 0.0)).abs() < 1e-4, "mean {m}");
        }
        // A huge mean: exact log pi grows like 2|u|; the capped one stays below -ln(1e-6).
        assert!(lp(1e5, 0.0) > 1.9e5);
        let capped = lp(1e5, 1e-6);
        assert!(capped < -(1e-6f64).ln() && capped > 0.0, "{capped}");
    }

    #[test]
    fn log_prob_gradient_matches_finite_differences() {
        let dev = Device::Cpu;
        let m = Var::new(&[[0.8f64]], &dev).unwrap();
        let ls = Var::new(&[[-0.3f64]], &dev).unwrap();
        let eps = Tensor::new(&[[1.3f64]], &dev).unwrap();
        let (_, lp) = tanh_gaussian(m.as_tensor(), ls.as_tensor(), &eps, 0.0).unwrap();
        let g = lp.sum_all().unwrap().backward().unwrap();
        let f = |mv: f64, lv: f64| {
            let (_, lp) = tanh_gaussian(
                &Tensor::new(&[[mv]], &dev).unwrap(),
                &Tensor::new(&[[lv]], &dev).unwrap(),
                &eps,
                0.0,
            )
            .unwrap();
            lp.to_vec1::<f64>().unwrap()[0]
        };
        let h = 1e-6;
        let dm = (f(0.8 + h, -0.3) - f(0.8 - h, -0.3)) / (2.0 * h);
        let dl = (f(0.8, -0.3 + h) - f(0.8, -0.3 - h)) / (2.0 * h);
        let gm = g.get(m.as_tensor()).unwrap().to_vec2::<f64>().unwrap()[0][0];
        let gl = g.get(ls.as_tensor()).unwrap().to_vec2::<f64>().unwrap()[0][0];
        assert!(
            (gm - dm).abs() < 1e-6 && (gl - dl).abs() < 1e-6,
            "{gm} {dm} {gl} {dl}"
        );
    }
}
