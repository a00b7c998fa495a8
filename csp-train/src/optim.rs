//! Adam (as PyTorch's `torch.optim.Adam`, no weight decay) with its state exposed for
//! checkpoints, and gradient-norm clipping (as `clip_grad_norm_`).
//!
//! candle-nn's `AdamW` keeps its moments private, so a resumed run could not continue exactly;
//! this one stores `m` and `v` per parameter name and the step count, and restores them.

use crate::params::HostTensors;
use anyhow::{Result, bail};
use candle_core::{Tensor, Var, backprop::GradStore};

/// Adam over a fixed, named set of parameters.
#[derive(Debug)]
pub struct Adam {
    name: String,
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
    step: u64,
    params: Vec<(String, Var)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
}

impl Adam {
    /// PyTorch's defaults: betas (0.9, 0.999), eps 1e-8. `name` prefixes the state in checkpoints.
    pub fn new(name: &str, params: Vec<(String, Var)>, lr: f64) -> Result<Self> {
        let m = params
            .iter()
            .map(|(_, v)| v.as_tensor().zeros_like())
            .collect::<candle_core::Result<Vec<_>>>()?;
        let v = m.clone();
        Ok(Self {
            name: name.to_string(),
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            step: 0,
            params,
            m,
            v,
        })
    }

    pub fn params(&self) -> &[(String, Var)] {
        &self.params
    }

    pub fn steps_taken(&self) -> u64 {
        self.step
    }

    /// One update with `grads[i]` the gradient of `params()[i]`; `None` means zero gradient.
    pub fn step(&mut self, grads: &[Option<Tensor>]) -> Result<()> {
        if grads.len() != self.params.len() {
            bail!(
                "optimizer {}: {} gradients for {} parameters",
                self.name,
                grads.len(),
                self.params.len()
            );
        }
        self.step += 1;
        let t = self.step as i32;
        let bc1 = 1.0 - self.beta1.powi(t);
        let bc2 = 1.0 - self.beta2.powi(t);
        let step_size = self.lr / bc1;
        let sqrt_bc2 = bc2.sqrt();
        for (i, g) in grads.iter().enumerate() {
            let (m, v) = match g {
                Some(g) => (
                    ((&self.m[i] * self.beta1)? + (g * (1.0 - self.beta1))?)?,
                    ((&self.v[i] * self.beta2)? + (g.sqr()? * (1.0 - self.beta2))?)?,
                ),
                None => ((&self.m[i] * self.beta1)?, (&self.v[i] * self.beta2)?),
            };
            // Gradients from autograd may still reference the forward graph; the moments must
            // not, or every step's graph would stay alive through them.
            let (m, v) = (m.detach(), v.detach());
            let denom = ((v.sqrt()? / sqrt_bc2)? + self.eps)?;
            let var = &self.params[i].1;
            let update = ((&m / &denom)? * step_size)?;
            var.set(&(var.as_detached_tensor() - update)?.detach())?;
            self.m[i] = m;
            self.v[i] = v;
        }
        Ok(())
    }

    /// [`Adam::step`] with gradients looked up in an autograd [`GradStore`].
    pub fn step_store(&mut self, grads: &GradStore) -> Result<()> {
        let g: Vec<Option<Tensor>> = self
            .params
            .iter()
            .map(|(_, v)| grads.get(v.as_tensor()).cloned())
            .collect();
        self.step(&g)
    }

    /// The moments, named `<optimizer>.<param>.m` / `.v`, for a checkpoint.
    pub fn state(&self) -> Result<HostTensors> {
        let mut out = HostTensors::default();
        for (i, (name, _)) in self.params.iter().enumerate() {
            out.insert(&format!("{}.{name}.m", self.name), &self.m[i])?;
            out.insert(&format!("{}.{name}.v", self.name), &self.v[i])?;
        }
        Ok(out)
    }

    /// Restores the moments saved by [`Adam::state`] and the step count.
    pub fn load_state(&mut self, t: &HostTensors, step: u64, origin: &str) -> Result<()> {
        let dev = self.m.first().map(|m| m.device().clone());
        for (i, (name, var)) in self.params.iter().enumerate() {
            for (slot, suffix) in [(&mut self.m[i], "m"), (&mut self.v[i], "v")] {
                let key = format!("{}.{name}.{suffix}", self.name);
                let Some((shape, data)) = t.get(&key) else {
                    bail!("{origin}: optimizer state `{key}` is missing");
                };
                if shape.as_slice() != var.dims() {
                    bail!(
                        "{origin}: optimizer state `{key}` has shape {shape:?}, expected {:?}",
                        var.dims()
                    );
                }
                *slot = Tensor::from_slice(data, shape.as_slice(), dev.as_ref().unwrap())?;
            }
        }
        self.step = step;
        Ok(())
    }
}

/// Scales `grads` so their joint L2 norm is at most `max_norm` (PyTorch's `clip_grad_norm_`:
/// factor `max_norm / (norm + 1e-6)` when below one). Returns the norm before clipping.
pub fn clip_grad_norm(grads: &mut [Option<Tensor>], max_norm: f64) -> Result<f64> {
    let mut total = 0.0f64;
    for g in grads.iter().flatten() {
        total += g
            .sqr()?
            .sum_all()?
            .to_dtype(candle_core::DType::F64)?
            .to_scalar::<f64>()?;
    }
    let norm = total.sqrt();
    let coef = max_norm / (norm + 1e-6);
    if coef < 1.0 {
        for g in grads.iter_mut().flatten() {
            *g = (&*g * coef)?;
        }
    }
    Ok(norm)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn adam_matches_pytorch_on_a_quadratic() {
        // Reference: torch.optim.Adam([p], lr=0.1) on loss = sum(p^2), p0 = [1, -2], 3 steps
        // (see tools/reference_numbers.py, section "adam").
        let dev = Device::Cpu;
        let p = Var::from_slice(&[1.0f32, -2.0], 2, &dev).unwrap();
        let mut opt = Adam::new("opt", vec![("p".into(), p.clone())], 0.1).unwrap();
        for _ in 0..3 {
            let g = (p.as_tensor() * 2.0).unwrap();
            opt.step(&[Some(g)]).unwrap();
        }
        let got = p.as_tensor().to_vec1::<f32>().unwrap();
        let want = [0.701_586_27f32, -1.700_623_4];
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-5, "{got:?} vs {want:?}");
        }
    }

    #[test]
    fn state_round_trips() {
        let dev = Device::Cpu;
        let p = Var::from_slice(&[1.0f32, -2.0], 2, &dev).unwrap();
        let mut opt = Adam::new("o", vec![("p".into(), p.clone())], 0.1).unwrap();
        opt.step(&[Some(p.as_tensor().clone())]).unwrap();
        let s = opt.state().unwrap();
        let q = Var::from_slice(&[1.0f32, -2.0], 2, &dev).unwrap();
        let mut opt2 = Adam::new("o", vec![("p".into(), q)], 0.1).unwrap();
        opt2.load_state(&s, 1, "test").unwrap();
        assert_eq!(opt2.state().unwrap(), s);
        assert_eq!(opt2.steps_taken(), 1);
    }

    #[test]
    fn clipping_scales_to_the_limit() {
        let dev = Device::Cpu;
        let mut g = vec![
            Some(Tensor::new(&[3.0f32], &dev).unwrap()),
            None,
            Some(Tensor::new(&[4.0f32], &dev).unwrap()),
        ];
        let n = clip_grad_norm(&mut g, 0.5).unwrap();
        assert!((n - 5.0).abs() < 1e-9);
        let a = g[0].as_ref().unwrap().to_vec1::<f32>().unwrap()[0];
        assert!((a - 0.3).abs() < 1e-6);
    }
}
