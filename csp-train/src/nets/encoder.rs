//! The PEARL context encoder (docs/method.md, "Context encoder").
//!
//! An MLP `ctx_dim -> 200 -> 200 -> 200 -> 2 * latent` maps each context transition
//! `(s, a, r, s')` (`s'` left out for families where the dynamics do not change) to a Gaussian
//! factor: mean and `softplus` variance. The posterior over z is the product of the factors,
//! `1/var = sum 1/var_i`, `mu = var * sum mu_i / var_i` (variances clamped at 1e-7). Training
//! samples `z = mu + sqrt(var) * eps` (reparameterised); the prior is `N(0, I)`.

use crate::nets::nn::{Init, Mlp, softplus};
use crate::nets::params::ParamStore;
use anyhow::{Result, bail};
use candle_core::Tensor;
use rand_chacha::ChaCha8Rng;

/// Variances of the Gaussian factors are clamped below at this value.
pub const MIN_FACTOR_VARIANCE: f64 = 1e-7;

/// Which parts of a transition the encoder reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ContextLayout {
    pub obs_dim: usize,
    pub action_dim: usize,
    pub use_next_obs: bool,
}

impl ContextLayout {
    /// Width of one context row: `obs, action, reward[, next_obs]`.
    pub fn width(&self) -> usize {
        self.obs_dim + self.action_dim + 1 + if self.use_next_obs { self.obs_dim } else { 0 }
    }

    /// Appends one transition's context row to `out`.
    pub fn push_row(
        &self,
        obs: &[f32],
        action: &[f32],
        reward: f32,
        next_obs: &[f32],
        out: &mut Vec<f32>,
    ) {
        out.extend_from_slice(obs);
        out.extend_from_slice(action);
        out.push(reward);
        if self.use_next_obs {
            out.extend_from_slice(next_obs);
        }
    }
}

/// The encoder network.
#[derive(Clone, Debug)]
pub struct Encoder {
    mlp: Mlp,
    latent_dim: usize,
    layout: ContextLayout,
}

/// A diagonal Gaussian posterior per task.
#[derive(Clone, Debug)]
pub struct Posterior {
    /// `[T, latent]`.
    pub mean: Tensor,
    /// `[T, latent]`.
    pub var: Tensor,
}

impl Encoder {
    /// rlkit's initialisation: hidden layers fan-in uniform with bias 0.1, output `±3e-3`.
    pub fn new(
        ps: &mut ParamStore,
        name: &str,
        layout: ContextLayout,
        hidden: &[usize],
        latent_dim: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<Self> {
        let mlp = Mlp::new(
            ps,
            name,
            layout.width(),
            hidden,
            2 * latent_dim,
            Init::FanInBias01,
            Init::Uniform(3e-3),
            rng,
        )?;
        Ok(Self {
            mlp,
            latent_dim,
            layout,
        })
    }

    pub fn latent_dim(&self) -> usize {
        self.latent_dim
    }

    pub fn layout(&self) -> ContextLayout {
        self.layout
    }

    /// The posterior of each task from its context `[T, C, width]`.
    pub fn posterior(&self, context: &Tensor, track: bool) -> Result<Posterior> {
        let (t, c, w) = context.dims3()?;
        if w != self.layout.width() {
            bail!(
                "encoder: context rows have {w} values, expected {}",
                self.layout.width()
            );
        }
        if c == 0 {
            bail!("encoder: empty context");
        }
        let l = self.latent_dim;
        let out = self
            .mlp
            .forward(&context.reshape((t * c, w))?, track)?
            .reshape((t, c, 2 * l))?;
        let mu = out.narrow(2, 0, l)?;
        let var = softplus(&out.narrow(2, l, l)?)?.maximum(MIN_FACTOR_VARIANCE)?;
        let inv = var.recip()?;
        let post_var = inv.sum(1)?.recip()?;
        let post_mean = (&post_var * (mu * inv)?.sum(1)?)?;
        Ok(Posterior {
            mean: post_mean,
            var: post_var,
        })
    }
}

impl Posterior {
    /// `z = mean + sqrt(var) * eps` with `eps: [T, latent]` standard normal.
    pub fn sample(&self, eps: &Tensor) -> Result<Tensor> {
        Ok((&self.mean + (self.var.sqrt()? * eps)?)?)
    }

    /// `KL(q(z|c) || N(0, I))` summed over tasks and latent dimensions (as PEARL).
    pub fn kl_sum(&self) -> Result<Tensor> {
        // 0.5 * (var + mu^2 - 1 - ln var)
        let t = ((&self.var + self.mean.sqr()?)? - self.var.log()?)?;
        Ok(((t - 1.0)?.sum_all()? * 0.5)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn product_of_gaussians_and_kl_match_closed_forms() {
        // Two factors N(1, 1) and N(3, 1) multiply to N(2, 0.5).
        let dev = Device::Cpu;
        let mean = Tensor::new(&[[[1.0f64], [3.0]]], &dev).unwrap();
        let var = Tensor::new(&[[[1.0f64], [1.0]]], &dev).unwrap();
        let inv = var.recip().unwrap();
        let pv = inv.sum(1).unwrap().recip().unwrap();
        let pm = (&pv * (mean * inv).unwrap().sum(1).unwrap()).unwrap();
        let p = Posterior { mean: pm, var: pv };
        assert_eq!(p.mean.to_vec2::<f64>().unwrap(), vec![vec![2.0]]);
        assert_eq!(p.var.to_vec2::<f64>().unwrap(), vec![vec![0.5]]);
        // KL(N(2, 0.5) || N(0,1)) = 0.5 * (0.5 + 4 - 1 - ln 0.5)
        let want = 0.5 * (0.5 + 4.0 - 1.0 - 0.5f64.ln());
        assert!((p.kl_sum().unwrap().to_scalar::<f64>().unwrap() - want).abs() < 1e-12);
    }
}
