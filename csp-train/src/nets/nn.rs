//! Plain neural layers driven by candle's autograd: the context encoder, the standard-deviation
//! network, PEARL's neural actor and the parameter generator / path selector are built from
//! these. (The critics, where most of the time goes, have their own hand-written backward pass
//! in [`crate::nets::critic`].)
//!
//! Their biases are added by [`bias_add`], whose backward pass is candle's, faster.
//!
//! Each layer has a `forward(x, track)`: with `track = false` it reads detached copies of its
//! parameters, so no autograd graph is recorded (data collection, target actions).

use crate::nets::fused::{bias_add, bias_add_relu};
use crate::nets::params::ParamStore;
use anyhow::Result;
use candle_core::{Tensor, Var};
use rand_chacha::ChaCha8Rng;

/// The tensor behind a parameter, tracked by autograd or not.
pub fn param(v: &Var, track: bool) -> Tensor {
    if track {
        v.as_tensor().clone()
    } else {
        v.as_detached_tensor()
    }
}

/// How a layer's initial values are drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Init {
    /// PyTorch's `nn.Linear` default: weights and biases uniform in `±1/sqrt(fan_in)`.
    Torch,
    /// rlkit's hidden layers: weights uniform in `±1/sqrt(fan_in)`, biases 0.1.
    FanInBias01,
    /// rlkit's output layers: weights and biases uniform in `±bound`.
    Uniform(f64),
}

/// `y = x W + b` with `W: [in, out]`.
#[derive(Clone, Debug)]
pub struct Linear {
    w: Var,
    b: Var,
}

impl Linear {
    pub fn new(
        ps: &mut ParamStore,
        name: &str,
        fan_in: usize,
        fan_out: usize,
        init: Init,
        rng: &mut ChaCha8Rng,
    ) -> Result<Self> {
        let k = 1.0 / (fan_in as f64).sqrt();
        let (wb, bias) = match init {
            Init::Torch => (k, None),
            Init::FanInBias01 => (k, Some(0.1)),
            Init::Uniform(u) => (u, None),
        };
        let w = ps.uniform(&format!("{name}.w"), &[fan_in, fan_out], wb, rng)?;
        let b = match (init, bias) {
            (_, Some(c)) => ps.constant(&format!("{name}.b"), &[fan_out], c)?,
            (Init::Uniform(u), None) => ps.uniform(&format!("{name}.b"), &[fan_out], u, rng)?,
            _ => ps.uniform(&format!("{name}.b"), &[fan_out], k, rng)?,
        };
        Ok(Self { w, b })
    }

    pub fn forward(&self, x: &Tensor, track: bool) -> Result<Tensor> {
        bias_add(&x.matmul(&param(&self.w, track))?, &param(&self.b, track))
    }

    /// `relu(x W + b)`: a hidden layer, the bias and the ReLU in one operation.
    pub fn forward_relu(&self, x: &Tensor, track: bool) -> Result<Tensor> {
        bias_add_relu(&x.matmul(&param(&self.w, track))?, &param(&self.b, track))
    }

    pub fn weight(&self) -> &Var {
        &self.w
    }

    pub fn bias(&self) -> &Var {
        &self.b
    }
}

/// A ReLU multilayer perceptron `in -> hidden... -> out` (no activation on the output).
#[derive(Clone, Debug)]
pub struct Mlp {
    layers: Vec<Linear>,
}

impl Mlp {
    /// Hidden layers use `hidden_init`, the output layer `out_init`.
    #[expect(
        clippy::too_many_arguments,
        reason = "a layer stack's full description"
    )]
    pub fn new(
        ps: &mut ParamStore,
        name: &str,
        input: usize,
        hidden: &[usize],
        output: usize,
        hidden_init: Init,
        out_init: Init,
        rng: &mut ChaCha8Rng,
    ) -> Result<Self> {
        let mut layers = Vec::new();
        let mut width = input;
        for (i, &h) in hidden.iter().enumerate() {
            layers.push(Linear::new(
                ps,
                &format!("{name}.l{i}"),
                width,
                h,
                hidden_init,
                rng,
            )?);
            width = h;
        }
        layers.push(Linear::new(
            ps,
            &format!("{name}.l{}", hidden.len()),
            width,
            output,
            out_init,
            rng,
        )?);
        Ok(Self { layers })
    }

    pub fn forward(&self, x: &Tensor, track: bool) -> Result<Tensor> {
        let mut h = x.clone();
        let last = self.layers.len() - 1;
        for (i, l) in self.layers.iter().enumerate() {
            h = if i < last {
                l.forward_relu(&h, track)?
            } else {
                l.forward(&h, track)?
            };
        }
        Ok(h)
    }

    pub fn layers(&self) -> &[Linear] {
        &self.layers
    }
}

/// `M` independent ReLU MLPs evaluated as batched matrix products: input `[M, N, in]`,
/// output `[M, N, out]`, weights `[M, in, out]`. Used for the per-action-dimension parameter
/// generator and path selector (as the authors' `EnsembleMLP`).
#[derive(Clone, Debug)]
pub struct EnsembleMlp {
    layers: Vec<(Var, Var)>,
}

impl EnsembleMlp {
    /// Every layer initialised like PyTorch's default (`±1/sqrt(fan_in)`); the output bias is
    /// set to `out_bias` when given (the path selector starts at 3.0).
    #[expect(
        clippy::too_many_arguments,
        reason = "a layer stack's full description"
    )]
    pub fn new(
        ps: &mut ParamStore,
        name: &str,
        members: usize,
        input: usize,
        hidden: &[usize],
        output: usize,
        out_bias: Option<f64>,
        rng: &mut ChaCha8Rng,
    ) -> Result<Self> {
        let mut layers = Vec::new();
        let mut width = input;
        let n = hidden.len();
        for (i, &h) in hidden.iter().chain(std::iter::once(&output)).enumerate() {
            let k = 1.0 / (width as f64).sqrt();
            let w = ps.uniform(&format!("{name}.l{i}.w"), &[members, width, h], k, rng)?;
            let b = match out_bias {
                Some(c) if i == n => ps.constant(&format!("{name}.l{i}.b"), &[members, 1, h], c)?,
                _ => ps.uniform(&format!("{name}.l{i}.b"), &[members, 1, h], k, rng)?,
            };
            layers.push((w, b));
            width = h;
        }
        Ok(Self { layers })
    }

    pub fn forward(&self, x: &Tensor, track: bool) -> Result<Tensor> {
        let mut h = x.clone();
        let last = self.layers.len() - 1;
        for (i, (w, b)) in self.layers.iter().enumerate() {
            let y = h.matmul(&param(w, track))?;
            h = if i < last {
                bias_add_relu(&y, &param(b, track))?
            } else {
                bias_add(&y, &param(b, track))?
            };
        }
        Ok(h)
    }
}

/// `softplus(x) = ln(1 + e^x)`, written to stay finite for large `|x|`.
pub fn softplus(x: &Tensor) -> Result<Tensor> {
    let tail = (x.abs()?.neg()?.exp()? + 1.0)?.log()?;
    Ok((x.relu()? + tail)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;
    use rand::SeedableRng;

    #[test]
    fn ensemble_members_are_independent_mlps() {
        let dev = Device::Cpu;
        let mut ps = ParamStore::new(&dev);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let e = EnsembleMlp::new(&mut ps, "e", 2, 3, &[4], 2, Some(3.0), &mut rng).unwrap();
        let x = Tensor::new(&[[[0.1f32, 0.2, 0.3]], [[0.1, 0.2, 0.3]]], &dev).unwrap();
        let y = e.forward(&x, false).unwrap().to_vec3::<f32>().unwrap();
        // Member by member with plain loops.
        for (m, ym) in y.iter().enumerate() {
            let member = |name: &str| {
                let t = ps.get(name).unwrap().as_tensor().get(m).unwrap();
                t.to_vec2::<f32>().unwrap()
            };
            let w0 = member("e.l0.w");
            let b0 = member("e.l0.b");
            let w1 = member("e.l1.w");
            let b1 = member("e.l1.b");
            assert_eq!(b1[0], vec![3.0, 3.0]);
            let xin = [0.1f32, 0.2, 0.3];
            let h: Vec<f32> = (0..4)
                .map(|j| (b0[0][j] + (0..3).map(|i| xin[i] * w0[i][j]).sum::<f32>()).max(0.0))
                .collect();
            for k in 0..2 {
                let o = b1[0][k] + (0..4).map(|j| h[j] * w1[j][k]).sum::<f32>();
                assert!((o - ym[0][k]).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn softplus_is_stable() {
        let dev = Device::Cpu;
        let x = Tensor::new(&[-100.0f32, -1.0, 0.0, 1.0, 100.0], &dev).unwrap();
        let y = softplus(&x).unwrap().to_vec1::<f32>().unwrap();
        let want = [
            0.0f32,
            0.313_261_7,
            std::f32::consts::LN_2,
            1.313_261_7,
            100.0,
        ];
        for (a, b) in y.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{y:?}");
        }
    }
}
