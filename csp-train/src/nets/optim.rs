//! Adam (as PyTorch's `torch.optim.Adam`, no weight decay) with its state exposed for
//! checkpoints, and gradient-norm clipping (as `clip_grad_norm_`).
//!
//! candle-nn's `AdamW` keeps its moments private, so a resumed run could not continue exactly;
//! this one stores `m` and `v` per parameter name and the step count, and restores them.
//!
//! On the CPU an update is three in-place passes over each parameter's `f32` buffers
//! (`MomentUpdate`, `ParamUpdate`) instead of a dozen tensor operations that each allocate
//! a parameter-sized buffer: Half-Cheetah-vel's 1.2 million actor parameters took 10 ms per
//! step that way. The passes do candle's arithmetic element by element (candle's scalar
//! affine is `v * mul + add` in the tensor's type), so the result is the same to the bit
//! (tested against the tensor operations, which the other devices use).

use crate::nets::fused::{cpu_slice, slice_mut};
use crate::nets::params::HostTensors;
use anyhow::{Result, bail};
use candle_core::{
    CpuStorage, DType, InplaceOp2, InplaceOp3, Layout, Tensor, Var, backprop::GradStore,
};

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
    /// Whether CPU `f32` parameters take the in-place passes (always, outside tests).
    cpu_in_place: bool,
}

impl Adam {
    /// PyTorch's defaults: betas (0.9, 0.999), eps 1e-8. `name` prefixes the state in checkpoints.
    pub fn new(name: &str, params: Vec<(String, Var)>, lr: f64) -> Result<Self> {
        // Two allocations, not a clone: the CPU update writes the moments in place.
        let zeros = || {
            params
                .iter()
                .map(|(_, v)| v.as_tensor().zeros_like())
                .collect::<candle_core::Result<Vec<_>>>()
        };
        let (m, v) = (zeros()?, zeros()?);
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
            cpu_in_place: true,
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
            let var = &self.params[i].1;
            if self.cpu_in_place && in_place(var.as_tensor(), &self.m[i], &self.v[i], g.as_ref()) {
                let g = g.as_ref().map(Tensor::contiguous).transpose()?;
                let moment = |beta: f64, square: bool| MomentUpdate {
                    beta: beta as f32,
                    one_minus_beta: (1.0 - beta) as f32,
                    square,
                };
                match &g {
                    Some(g) => {
                        self.m[i].inplace_op2(g, &moment(self.beta1, false))?;
                        self.v[i].inplace_op2(g, &moment(self.beta2, true))?;
                    }
                    None => {
                        // `m * beta` alone, as `m * beta + 0 * (1 - beta)` would add a zero.
                        self.m[i] = (&self.m[i] * self.beta1)?;
                        self.v[i] = (&self.v[i] * self.beta2)?;
                    }
                }
                let update = ParamUpdate {
                    inv_sqrt_bc2: (1.0 / sqrt_bc2) as f32,
                    eps: self.eps as f32,
                    step_size: step_size as f32,
                };
                var.as_tensor()
                    .inplace_op3(&self.m[i], &self.v[i], &update)?;
                continue;
            }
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
            let update = ((&m / &denom)? * step_size)?;
            var.set(&(var.as_detached_tensor() - update)?.detach())?;
            self.m[i] = m;
            self.v[i] = v;
        }
        Ok(())
    }

    /// This optimizer updating through tensor operations on every device (the reference the
    /// CPU's in-place passes are tested against).
    #[cfg(test)]
    fn with_tensor_ops(mut self) -> Self {
        self.cpu_in_place = false;
        self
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

/// Whether the in-place CPU passes take this parameter: every tensor contiguous `f32` on the
/// CPU, of one shape.
fn in_place(p: &Tensor, m: &Tensor, v: &Tensor, g: Option<&Tensor>) -> bool {
    let ok = |t: &Tensor| {
        t.device().is_cpu() && t.dtype() == DType::F32 && t.is_contiguous() && t.dims() == p.dims()
    };
    ok(p)
        && ok(m)
        && ok(v)
        && g.is_none_or(|g| g.device().is_cpu() && g.dtype() == DType::F32 && g.dims() == p.dims())
}

/// `m = m * beta + g * (1 - beta)` (or with `g * g`), in place.
struct MomentUpdate {
    beta: f32,
    one_minus_beta: f32,
    square: bool,
}

fn f32_mut<'a>(s: &'a mut CpuStorage, l: &Layout) -> candle_core::Result<&'a mut [f32]> {
    match s {
        CpuStorage::F32(d) => slice_mut(d, l),
        _ => candle_core::bail!("adam: expected an f32 tensor"),
    }
}

impl InplaceOp2 for MomentUpdate {
    fn name(&self) -> &'static str {
        "adam-moment"
    }

    fn cpu_fwd(
        &self,
        m: &mut CpuStorage,
        ml: &Layout,
        g: &CpuStorage,
        gl: &Layout,
    ) -> candle_core::Result<()> {
        let (m, g) = (f32_mut(m, ml)?, cpu_slice::<f32>(g, gl)?);
        let (b, ob) = (self.beta, self.one_minus_beta);
        // candle: `m * beta` is affine(beta, 0), `g * (1 - beta)` affine(1 - beta, 0).
        if self.square {
            for (m, &g) in m.iter_mut().zip(g) {
                *m = (*m * b + 0.0) + ((g * g) * ob + 0.0);
            }
        } else {
            for (m, &g) in m.iter_mut().zip(g) {
                *m = (*m * b + 0.0) + (g * ob + 0.0);
            }
        }
        Ok(())
    }
}

/// `p = p - (m / (sqrt(v) / sqrt(bc2) + eps)) * step_size`, in place.
struct ParamUpdate {
    inv_sqrt_bc2: f32,
    eps: f32,
    step_size: f32,
}

impl InplaceOp3 for ParamUpdate {
    fn name(&self) -> &'static str {
        "adam-update"
    }

    fn cpu_fwd(
        &self,
        p: &mut CpuStorage,
        pl: &Layout,
        m: &CpuStorage,
        ml: &Layout,
        v: &CpuStorage,
        vl: &Layout,
    ) -> candle_core::Result<()> {
        let (p, m, v) = (
            f32_mut(p, pl)?,
            cpu_slice::<f32>(m, ml)?,
            cpu_slice::<f32>(v, vl)?,
        );
        for ((p, &m), &v) in p.iter_mut().zip(m).zip(v) {
            // candle: `/ sqrt_bc2` is affine(1 / sqrt_bc2, 0), `+ eps` affine(1, eps),
            // `* step_size` affine(step_size, 0).
            let denom = (v.sqrt() * self.inv_sqrt_bc2 + 0.0) * 1.0 + self.eps;
            *p -= (m / denom) * self.step_size + 0.0;
        }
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
    fn in_place_updates_equal_the_tensor_operations_bit_for_bit() {
        use rand::{Rng, SeedableRng};
        let dev = Device::Cpu;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut random = |n: usize, s: f32| -> Vec<f32> {
            (0..n).map(|_| s * rng.random_range(-1.0f32..1.0)).collect()
        };
        let p0 = random(257, 1.0);
        let grads: Vec<Vec<f32>> = (0..5).map(|k| random(257, 10f32.powi(k - 3))).collect();
        let run = |fast: bool| {
            let p = Var::from_slice(&p0, (257,), &dev).unwrap();
            let q = Var::from_slice(&p0[..7], (7,), &dev).unwrap();
            let opt = Adam::new("o", vec![("p".into(), p.clone()), ("q".into(), q)], 3e-4);
            let mut opt = if fast {
                opt.unwrap()
            } else {
                opt.unwrap().with_tensor_ops()
            };
            for (k, g) in grads.iter().enumerate() {
                let g = Tensor::from_slice(g, (257,), &dev).unwrap();
                // The second parameter gets no gradient every other step.
                let gq = (k % 2 == 0).then(|| g.narrow(0, 0, 7).unwrap());
                opt.step(&[Some(g), gq]).unwrap();
            }
            (
                p.as_tensor().to_vec1::<f32>().unwrap(),
                opt.state().unwrap(),
            )
        };
        let (fast, fast_state) = run(true);
        let (reference, reference_state) = run(false);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&fast), bits(&reference));
        assert_eq!(fast_state, reference_state);
        assert_ne!(fast, p0);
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
