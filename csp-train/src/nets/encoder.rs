//! The PEARL context encoder (docs/method.md, "Context encoder").
//!
//! An MLP `ctx_dim -> 200 -> 200 -> 200 -> 2 * latent` maps each context transition
//! `(s, a, r, s')` (`s'` left out for families where the dynamics do not change) to a Gaussian
//! factor: mean and `softplus` variance. The posterior over z is the product of the factors,
//! `1/var = sum 1/var_i`, `mu = var * sum mu_i / var_i` (variances clamped at 1e-7). Training
//! samples `z = mu + sqrt(var) * eps` (reparameterised); the prior is `N(0, I)`. With
//! `ContextAggregate::Mean` the factors are pooled instead: `mu` the mean of the `mu_i`, `var`
//! the softplus of the mean pre-softplus variance.
//!
//! With `delta` in the layout the row carries `s' - s` in place of `s'`, and the encoder
//! standardises those columns with a fixed shift and scale ([`Encoder::fit_delta_norm`], from
//! the initial collection; not trained, but saved with the model under `encoder_input.`),
//! clipped to `±DELTA_CLIP`.

use crate::config::ContextAggregate;
use crate::nets::nn::{Init, Mlp, softplus};
use crate::nets::params::ParamStore;
use crate::support::stats::median;
use anyhow::{Result, bail};
use candle_core::{Tensor, Var};
use rand_chacha::ChaCha8Rng;

/// Variances of the Gaussian factors are clamped below at this value.
pub const MIN_FACTOR_VARIANCE: f64 = 1e-7;

/// Which parts of a transition the encoder reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ContextLayout {
    pub obs_dim: usize,
    pub action_dim: usize,
    pub use_next_obs: bool,
    /// The row carries `s' - s` rather than `s'` (only with `use_next_obs`).
    pub delta: bool,
}

impl ContextLayout {
    /// Width of one context row: `obs, action, reward[, next_obs or its change]`.
    pub fn width(&self) -> usize {
        self.delta_start() + if self.use_next_obs { self.obs_dim } else { 0 }
    }

    /// The first column after `obs, action, reward`: where `next_obs` or its change begins.
    fn delta_start(&self) -> usize {
        self.obs_dim + self.action_dim + 1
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
        if self.use_next_obs && self.delta {
            out.extend(next_obs.iter().zip(obs).map(|(n, o)| n - o));
        } else if self.use_next_obs {
            out.extend_from_slice(next_obs);
        }
    }
}

/// The fixed standardisation of the change-of-state columns: `x' = clamp((x - shift) *
/// scale, lo, hi)` per column (identity on the others).
#[derive(Clone, Debug)]
struct InputNorm {
    shift: Var,
    scale: Var,
    /// `-DELTA_CLIP` on the change-of-state columns, `f32::MIN` on the others.
    lo: Tensor,
    /// `DELTA_CLIP` on the change-of-state columns, `f32::MAX` on the others.
    hi: Tensor,
}

/// Standardised changes of state are clipped to `±DELTA_CLIP`. A crash's or a landing's
/// change of velocity is many spreads of a free-flight step's; unclipped, such rows
/// blew the KL term and the actor's penalty up within a few iterations on one of two lunar
/// lander seeds tried, and that run's encoder never carried the gravity again.
pub const DELTA_CLIP: f32 = 5.0;

/// Parameter names of the change-of-state standardisation (`shift`, `scale`): outside
/// `encoder.`, so no optimizer sees them.
pub const INPUT_NORM_PREFIX: &str = "encoder_input.";

/// A change-of-state column whose spread over the initial collection is below this is left
/// unscaled (a dimension that never moves).
const MIN_DELTA_SPREAD: f64 = 1e-8;

/// The median and the median absolute deviation (times 1.4826, the standard deviation of a
/// normal sample) of `values`: a crash or a landing changes the velocity by many times a
/// free-flight step, and the standard deviation would follow those few impacts. Falls back to
/// the standard deviation where most values are equal (a leg contact flag), and to 1 where
/// all are.
fn robust_centre_and_spread(mut values: Vec<f64>) -> (f64, f64) {
    let centre = median(&mut values);
    let n = values.len() as f64;
    let mut dev: Vec<f64> = values.iter().map(|v| (v - centre).abs()).collect();
    let mad = 1.4826 * median(&mut dev);
    if mad > MIN_DELTA_SPREAD {
        return (centre, mad);
    }
    let mean = values.iter().sum::<f64>() / n;
    let sd = (values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n).sqrt();
    (centre, if sd > MIN_DELTA_SPREAD { sd } else { 1.0 })
}

/// The encoder network.
#[derive(Clone, Debug)]
pub struct Encoder {
    mlp: Mlp,
    latent_dim: usize,
    layout: ContextLayout,
    /// Present with `layout.delta`.
    input_norm: Option<InputNorm>,
    aggregate: ContextAggregate,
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
        let input_norm = if layout.delta && layout.use_next_obs {
            let w = layout.width();
            let device = ps.device().clone();
            let bound = |sign: f32| -> Result<Tensor> {
                let v: Vec<f32> = (0..w)
                    .map(|c| {
                        if c < layout.delta_start() {
                            sign * f32::MAX
                        } else {
                            sign * DELTA_CLIP
                        }
                    })
                    .collect();
                Ok(Tensor::from_vec(v, w, &device)?)
            };
            Some(InputNorm {
                shift: ps.constant(&format!("{INPUT_NORM_PREFIX}shift"), &[w], 0.0)?,
                scale: ps.constant(&format!("{INPUT_NORM_PREFIX}scale"), &[w], 1.0)?,
                lo: bound(-1.0)?,
                hi: bound(1.0)?,
            })
        } else {
            None
        };
        Ok(Self {
            mlp,
            latent_dim,
            layout,
            input_norm,
            aggregate: ContextAggregate::Product,
        })
    }

    /// Sets the change-of-state columns' shift and scale from `rows` (context rows,
    /// `layout.width()` values each; the trainer passes every transition of the initial
    /// collection): the median and `1 / spread` (the median absolute deviation). A no-op
    /// without `layout.delta`.
    pub fn fit_delta_norm(&self, rows: &[f32]) -> Result<()> {
        let Some(norm) = &self.input_norm else {
            return Ok(());
        };
        let w = self.layout.width();
        if rows.is_empty() || !rows.len().is_multiple_of(w) {
            bail!(
                "encoder: {} values are not a whole number of {w}-value context rows",
                rows.len()
            );
        }
        let mut shift = vec![0.0f32; w];
        let mut scale = vec![1.0f32; w];
        for col in self.layout.delta_start()..w {
            let values: Vec<f64> = rows
                .iter()
                .skip(col)
                .step_by(w)
                .map(|&v| v as f64)
                .collect();
            let (centre, spread) = robust_centre_and_spread(values);
            shift[col] = centre as f32;
            scale[col] = (1.0 / spread) as f32;
        }
        let dev = norm.shift.device();
        norm.shift.set(&Tensor::from_vec(shift, w, dev)?)?;
        norm.scale.set(&Tensor::from_vec(scale, w, dev)?)?;
        Ok(())
    }

    /// This encoder with `aggregate` combining its factors.
    pub fn with_aggregate(mut self, aggregate: ContextAggregate) -> Self {
        self.aggregate = aggregate;
        self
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
        let mut rows = context.reshape((t * c, w))?;
        if let Some(norm) = &self.input_norm {
            rows = rows
                .broadcast_sub(&norm.shift.as_tensor().detach())?
                .broadcast_mul(&norm.scale.as_tensor().detach())?
                .broadcast_maximum(&norm.lo)?
                .broadcast_minimum(&norm.hi)?;
        }
        let out = self.mlp.forward(&rows, track)?.reshape((t, c, 2 * l))?;
        let mu = out.narrow(2, 0, l)?;
        let pre_var = out.narrow(2, l, l)?;
        if self.aggregate == ContextAggregate::Mean {
            return Ok(Posterior {
                mean: mu.mean(1)?,
                var: softplus(&pre_var.mean(1)?)?.maximum(MIN_FACTOR_VARIANCE)?,
            });
        }
        let var = softplus(&pre_var)?.maximum(MIN_FACTOR_VARIANCE)?;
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
    use rand::SeedableRng;

    fn layout(delta: bool) -> ContextLayout {
        ContextLayout {
            obs_dim: 2,
            action_dim: 1,
            use_next_obs: true,
            delta,
        }
    }

    #[test]
    fn mean_pooling_averages_the_factors_and_ignores_their_confidence() {
        let dev = Device::Cpu;
        let mut ps = ParamStore::new(&dev);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let product = Encoder::new(&mut ps, "encoder", layout(false), &[8], 2, &mut rng).unwrap();
        let pooled = product.clone().with_aggregate(ContextAggregate::Mean);
        let rows: Vec<f32> = (0..18).map(|i| (i as f32 * 0.37).sin()).collect();
        let ctx = Tensor::from_slice(&rows, (1, 3, 6), &dev).unwrap();
        // The per-row factors: one-row contexts.
        let factor = |r: usize| {
            let one = Tensor::from_slice(&rows[6 * r..6 * r + 6], (1, 1, 6), &dev).unwrap();
            let p = pooled.posterior(&one, false).unwrap();
            let m = p.mean.to_vec2::<f32>().unwrap()[0].clone();
            let v = p.var.to_vec2::<f32>().unwrap()[0].clone();
            (m, v)
        };
        let f: Vec<_> = (0..3).map(factor).collect();
        let p = pooled.posterior(&ctx, false).unwrap();
        let mean = p.mean.to_vec2::<f32>().unwrap()[0].clone();
        for d in 0..2 {
            let want = (f[0].0[d] + f[1].0[d] + f[2].0[d]) / 3.0;
            assert!((mean[d] - want).abs() < 1e-6, "{mean:?} {want}");
        }
        // The product's variance shrinks below every factor's; the pool's does not.
        let pv = product
            .posterior(&ctx, false)
            .unwrap()
            .var
            .to_vec2::<f32>()
            .unwrap()[0]
            .clone();
        let qv = p.var.to_vec2::<f32>().unwrap()[0].clone();
        for d in 0..2 {
            let least = f.iter().map(|x| x.1[d]).fold(f32::MAX, f32::min);
            assert!(
                pv[d] < least && qv[d] >= least * 0.99,
                "{pv:?} {qv:?} {least}"
            );
        }
    }

    #[test]
    fn a_delta_row_carries_the_change_of_state() {
        let mut row = Vec::new();
        layout(true).push_row(&[1.0, -2.0], &[0.5], 3.0, &[1.25, -2.5], &mut row);
        assert_eq!(row, vec![1.0, -2.0, 0.5, 3.0, 0.25, -0.5]);
        let mut row = Vec::new();
        layout(false).push_row(&[1.0, -2.0], &[0.5], 3.0, &[1.25, -2.5], &mut row);
        assert_eq!(row, vec![1.0, -2.0, 0.5, 3.0, 1.25, -2.5]);
    }

    #[test]
    fn the_delta_columns_are_standardised_by_median_and_mad_and_nothing_else_is() {
        let dev = Device::Cpu;
        let encoder = |delta: bool| {
            let mut ps = ParamStore::new(&dev);
            let mut rng = ChaCha8Rng::seed_from_u64(3);
            let e = Encoder::new(&mut ps, "encoder", layout(delta), &[8], 2, &mut rng).unwrap();
            (ps, e)
        };
        // Five rows; the first delta column 0.1, 0.2, 0.3, 0.4, 10 (an impact): median 0.3,
        // MAD 0.1, and the impact's 65 spreads clipped. The second is constant: left unscaled
        // around its value.
        let rows: Vec<f32> = (0..5)
            .flat_map(|i| {
                let d = if i == 4 { 10.0 } else { 0.1 * (i + 1) as f32 };
                [i as f32, 1.0, -1.0, 2.0 * i as f32, d, 0.7]
            })
            .collect();
        let (ps, fitted) = encoder(true);
        fitted.fit_delta_norm(&rows).unwrap();
        let get = |n: &str| ps.get(n).unwrap().as_tensor().to_vec1::<f32>().unwrap();
        let shift = get("encoder_input.shift");
        let scale = get("encoder_input.scale");
        assert_eq!(&shift[..4], &[0.0; 4]);
        assert_eq!(&scale[..4], &[1.0; 4]);
        assert!((shift[4] - 0.3).abs() < 1e-6 && (scale[4] - 1.0 / 0.14826).abs() < 1e-3);
        assert_eq!((shift[5], scale[5]), (0.7, 1.0));
        // The same weights fed the standardised rows by hand give the same posterior.
        let (_ps, plain) = encoder(false);
        let by_hand: Vec<f32> = rows
            .chunks(6)
            .flat_map(|r| {
                let mut r = r.to_vec();
                r[4] = ((r[4] - shift[4]) * scale[4]).clamp(-DELTA_CLIP, DELTA_CLIP);
                r[5] -= shift[5];
                r
            })
            .collect();
        let post = |e: &Encoder, rows: &[f32]| {
            let ctx = Tensor::from_slice(rows, (1, 5, 6), &dev).unwrap();
            e.posterior(&ctx, false)
                .unwrap()
                .mean
                .to_vec2::<f32>()
                .unwrap()
        };
        assert_eq!(post(&fitted, &rows), post(&plain, &by_hand));
        assert_ne!(post(&plain, &rows), post(&plain, &by_hand));
        assert!(fitted.fit_delta_norm(&rows[..7]).is_err());
    }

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
