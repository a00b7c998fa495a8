//! The twin Q networks and their target copies, with a hand-written backward pass.
//!
//! The critics are where a gradient step spends its time (four 300-300-300 MLPs over
//! thousands of samples), so they bypass candle's autograd, which always computes both
//! operands' gradients of a matrix product. Written out, each use pays only for what it needs:
//!
//! * critic loss: weight gradients of every layer plus the input gradient of the first layer
//!   (its `z` columns train the encoder);
//! * actor loss: only the input gradient with respect to the actions (the critic's weights are
//!   not being trained there), never the weight gradients;
//! * targets: the forward pass alone.
//!
//! The twin critics' work within a step is independent, so [`join`] runs each pair of
//! computations concurrently on the CPU: on these sizes one critic's matrix products and
//! elementwise ops cannot keep two cores busy, two critics side by side can.
//!
//! The backward pass is checked against independently computed numbers
//! (`tools/reference_numbers.py`) and against finite differences.

use crate::nets::nn::Init;
use crate::nets::params::ParamStore;
use anyhow::Result;
use candle_core::{Device, Tensor, Var};
use rand_chacha::ChaCha8Rng;

/// One Q network: ReLU MLP `in -> hidden... -> 1`, weights `[in, out]`.
#[derive(Clone, Debug)]
pub struct QNet {
    layers: Vec<(Var, Var)>,
}

/// What the backward pass needs from a forward pass: the input of every layer.
#[derive(Debug)]
pub struct Tape {
    inputs: Vec<Tensor>,
}

/// Gradients of one Q network's parameters, in layer order `(dW, db)`.
pub type ParamGrads = Vec<(Tensor, Tensor)>;

impl QNet {
    /// rlkit's initialisation: hidden layers fan-in uniform with bias 0.1, output `±3e-3`.
    pub fn new(
        ps: &mut ParamStore,
        name: &str,
        input: usize,
        hidden: &[usize],
        rng: &mut ChaCha8Rng,
    ) -> Result<Self> {
        let mut layers = Vec::new();
        let mut width = input;
        for (i, &h) in hidden.iter().chain(std::iter::once(&1)).enumerate() {
            let last = i == hidden.len();
            let init = if last {
                Init::Uniform(3e-3)
            } else {
                Init::FanInBias01
            };
            let l = crate::nets::nn::Linear::new(ps, &format!("{name}.l{i}"), width, h, init, rng)?;
            layers.push((l.weight().clone(), l.bias().clone()));
            width = h;
        }
        Ok(Self { layers })
    }

    /// The parameters in layer order, `[(w, b), ...]`.
    pub fn vars(&self) -> Vec<Var> {
        self.layers
            .iter()
            .flat_map(|(w, b)| [w.clone(), b.clone()])
            .collect()
    }

    fn layer(&self, i: usize) -> (Tensor, Tensor) {
        let (w, b) = &self.layers[i];
        (w.as_detached_tensor(), b.as_detached_tensor())
    }

    /// `Q(x)`, `[N, 1]`, without recording anything.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        Ok(self.forward_taped(x)?.0)
    }

    /// `Q(x)` and the tape for [`QNet::backward`].
    pub fn forward_taped(&self, x: &Tensor) -> Result<(Tensor, Tape)> {
        let mut inputs = Vec::with_capacity(self.layers.len());
        let mut h = x.detach();
        let last = self.layers.len() - 1;
        for i in 0..self.layers.len() {
            let (w, b) = self.layer(i);
            let y = h.matmul(&w)?;
            inputs.push(h);
            h = if i < last {
                crate::nets::fused::bias_relu(y, &b)?
            } else {
                y.broadcast_add(&b)?
            };
        }
        Ok((h, Tape { inputs }))
    }

    /// Back-propagates `d_out = dL/dQ` (`[N, 1]`). Returns the parameter gradients when
    /// `params` is set and `dL/dx` when `input` is set.
    pub fn backward(
        &self,
        tape: &Tape,
        d_out: &Tensor,
        params: bool,
        input: bool,
    ) -> Result<(Option<ParamGrads>, Option<Tensor>)> {
        let mut grads = Vec::with_capacity(self.layers.len());
        let mut g = d_out.clone();
        let mut d_input = None;
        for i in (0..self.layers.len()).rev() {
            let x = &tape.inputs[i];
            if params {
                let dw = x.t()?.matmul(&g)?;
                // Column sums as a [1, N] x [N, out] product: far faster than a strided
                // reduction over dim 0.
                let ones = Tensor::ones((1, g.dim(0)?), g.dtype(), g.device())?;
                let db = ones.matmul(&g)?.squeeze(0)?;
                grads.push((dw, db));
            }
            if i > 0 {
                // Through the ReLU that produced x: its output is positive exactly where it
                // passed the gradient.
                let (w, _) = self.layer(i);
                g = crate::nets::fused::relu_grad(g.matmul(&w.t()?)?, x)?;
            } else if input {
                let (w, _) = self.layer(0);
                d_input = Some(g.matmul(&w.t()?)?);
            }
        }
        grads.reverse();
        Ok((params.then_some(grads), d_input))
    }
}

impl QNet {
    /// `dL/dx` for the rows `rows` of a taped batch only (`d_out: [rows, 1]`): the actor loss
    /// reaches each state through one of the two critics (the smaller), so each critic's
    /// backward runs on its own rows, halving the work of a full masked backward.
    ///
    /// `rows` must be ascending and distinct; as many as the tape has are then all of them, in
    /// order, and the tape is used as it is, without a copy.
    pub fn input_grad_rows(&self, tape: &Tape, rows: &Tensor, d_out: &Tensor) -> Result<Tensor> {
        if rows.dim(0)? == tape.inputs[0].dim(0)? {
            return Ok(self
                .backward(tape, d_out, false, true)?
                .1
                .expect("asked for"));
        }
        let sub = Tape {
            inputs: tape
                .inputs
                .iter()
                .map(|x| x.index_select(rows, 0))
                .collect::<candle_core::Result<_>>()?,
        };
        Ok(self
            .backward(&sub, d_out, false, true)?
            .1
            .expect("asked for"))
    }
}

/// The twin critics and their targets.
#[derive(Clone, Debug)]
pub struct TwinCritic {
    pub q1: QNet,
    pub q2: QNet,
    pub q1_target: QNet,
    pub q2_target: QNet,
}

impl TwinCritic {
    /// Both critics under `critic.`, their targets under `target.` (initialised as copies).
    pub fn new(
        ps: &mut ParamStore,
        input: usize,
        hidden: &[usize],
        rng: &mut ChaCha8Rng,
    ) -> Result<Self> {
        let q1 = QNet::new(ps, "critic.q1", input, hidden, rng)?;
        let q2 = QNet::new(ps, "critic.q2", input, hidden, rng)?;
        let q1_target = QNet::new(ps, "target.q1", input, hidden, rng)?;
        let q2_target = QNet::new(ps, "target.q2", input, hidden, rng)?;
        let c = Self {
            q1,
            q2,
            q1_target,
            q2_target,
        };
        c.soft_update(1.0)?;
        Ok(c)
    }

    /// `target = (1 - tau) * target + tau * online`, parameter by parameter.
    pub fn soft_update(&self, tau: f64) -> Result<()> {
        for (online, target) in [(&self.q1, &self.q1_target), (&self.q2, &self.q2_target)] {
            for (o, t) in online.vars().iter().zip(target.vars()) {
                let new = if tau == 1.0 {
                    o.as_detached_tensor().copy()?
                } else {
                    ((t.as_detached_tensor() * (1.0 - tau))? + (o.as_detached_tensor() * tau)?)?
                };
                t.set(&new)?;
            }
        }
        Ok(())
    }

    /// `min(Q1', Q2')(x)` of the targets.
    pub fn target_min(&self, x: &Tensor) -> Result<Tensor> {
        let (a, b) = join(
            x.device(),
            || self.q1_target.forward(x),
            || self.q2_target.forward(x),
        )?;
        Ok(a.minimum(&b)?)
    }
}

/// Runs two independent computations, concurrently on rayon's pool when `dev` is the CPU (in
/// order elsewhere: a GPU has its own parallelism and one stream). The results do not depend
/// on the schedule: every operation computes the same numbers on whichever thread runs it
/// (gemm splits a product by its shape, not by who is free), so runs stay reproducible.
pub fn join<A: Send, B: Send>(
    dev: &Device,
    a: impl FnOnce() -> Result<A> + Send,
    b: impl FnOnce() -> Result<B> + Send,
) -> Result<(A, B)> {
    let (ra, rb) = if dev.is_cpu() {
        rayon::join(a, b)
    } else {
        (a(), b())
    };
    Ok((ra?, rb?))
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use rand::SeedableRng;

    fn net(dev: &Device) -> (ParamStore, QNet) {
        let mut ps = ParamStore::new(dev);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let q = QNet::new(&mut ps, "q", 3, &[5, 4], &mut rng).unwrap();
        (ps, q)
    }

    #[test]
    fn backward_equals_autograd() {
        let dev = Device::Cpu;
        let (_ps, q) = net(&dev);
        let x = Tensor::new(
            &[[0.3f32, -1.0, 2.0], [1.5, 0.2, -0.7], [-0.4, 0.9, 0.1]],
            &dev,
        )
        .unwrap();
        let xv = Var::from_tensor(&x).unwrap();
        // Autograd on the same network, loss = sum(c * Q).
        let c = Tensor::new(&[[1.0f32], [-2.0], [0.5]], &dev).unwrap();
        let mut h = xv.as_tensor().clone();
        for (i, (w, b)) in q.layers.iter().enumerate() {
            h = h
                .matmul(w.as_tensor())
                .unwrap()
                .broadcast_add(b.as_tensor())
                .unwrap();
            if i + 1 < q.layers.len() {
                h = h.relu().unwrap();
            }
        }
        let grads = (h * &c).unwrap().sum_all().unwrap().backward().unwrap();
        let (_, tape) = q.forward_taped(&x).unwrap();
        let (pg, dx) = q.backward(&tape, &c, true, true).unwrap();
        let close = |a: &Tensor, b: &Tensor| {
            let d = (a - b)
                .unwrap()
                .abs()
                .unwrap()
                .max_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap();
            assert!(d < 1e-5, "difference {d}");
        };
        close(&dx.unwrap(), grads.get(xv.as_tensor()).unwrap());
        for ((dw, db), (w, b)) in pg.unwrap().iter().zip(&q.layers) {
            close(dw, grads.get(w.as_tensor()).unwrap());
            close(db, grads.get(b.as_tensor()).unwrap());
        }
    }

    /// A 3 -> 5 -> 4 -> 1 network with the weights of `tools/reference_numbers.py`:
    /// `W[i][j] = 0.4 sin(1.7 i + 0.9 j + k + l)`, `b[j] = 0.1 cos(j + k + l)`.
    fn reference_net(dev: &Device, k: f64) -> QNet {
        let mut ps = ParamStore::new(dev);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let q = QNet::new(&mut ps, "q", 3, &[5, 4], &mut rng).unwrap();
        for (l, (w, b)) in q.layers.iter().enumerate() {
            let (r, c) = w.as_tensor().dims2().unwrap();
            let kl = k + l as f64;
            let wv: Vec<f32> = (0..r * c)
                .map(|e| (0.4 * (1.7 * (e / c) as f64 + 0.9 * (e % c) as f64 + kl).sin()) as f32)
                .collect();
            let bv: Vec<f32> = (0..c)
                .map(|j| (0.1 * (j as f64 + kl).cos()) as f32)
                .collect();
            w.set(&Tensor::from_vec(wv, (r, c), dev).unwrap()).unwrap();
            b.set(&Tensor::from_vec(bv, c, dev).unwrap()).unwrap();
        }
        q
    }

    fn reference_inputs(dev: &Device, n: usize, k: f64) -> Tensor {
        let v: Vec<f32> = (0..n * 3)
            .map(|e| {
                let (i, j) = ((e / 3) as f64, (e % 3) as f64);
                ((0.7 * i - 1.3 * j + k).cos() * (1.0 + 0.5 * j)) as f32
            })
            .collect();
        Tensor::from_vec(v, (n, 3), dev).unwrap()
    }

    fn assert_close(got: &Tensor, want: &[f64], what: &str) {
        let g = got
            .flatten_all()
            .unwrap()
            .to_dtype(DType::F64)
            .unwrap()
            .to_vec1::<f64>()
            .unwrap();
        assert_eq!(g.len(), want.len(), "{what}");
        for (a, b) in g.iter().zip(want) {
            assert!(
                (a - b).abs() < 2e-5 * b.abs().max(1.0),
                "{what}: {g:?} vs {want:?}"
            );
        }
    }

    /// The critic and actor losses' gradients against `tools/reference_numbers.py`
    /// (sections "critic" and "actor").
    #[test]
    fn losses_and_gradients_match_the_numpy_reference() {
        let dev = Device::Cpu;
        let c = TwinCritic {
            q1: reference_net(&dev, 0.0),
            q2: reference_net(&dev, 1.0),
            q1_target: reference_net(&dev, 2.0),
            q2_target: reference_net(&dev, 3.0),
        };
        let n = 6;
        let x = reference_inputs(&dev, n, 0.0);
        let xn = reference_inputs(&dev, n, 0.5);
        let r: Vec<f32> = (0..n).map(|i| (i as f64).sin() as f32).collect();
        let d: Vec<f32> = (0..n).map(|i| if i % 4 == 3 { 1.0 } else { 0.0 }).collect();
        let logpi: Vec<f32> = (0..n).map(|i| (0.3 * (i as f64).cos()) as f32).collect();
        let r = Tensor::from_vec(r, (n, 1), &dev).unwrap();
        let d = Tensor::from_vec(d, (n, 1), &dev).unwrap();
        let logpi = Tensor::from_vec(logpi, (n, 1), &dev).unwrap();
        let soft = (c.target_min(&xn).unwrap() - (logpi * 0.2).unwrap()).unwrap();
        let y = ((r * 5.0).unwrap()
            + ((d.affine(-1.0, 1.0).unwrap() * soft).unwrap() * 0.99).unwrap())
        .unwrap();
        assert_close(
            &y,
            &[
                -0.12243908,
                4.1165690849,
                4.477411889,
                0.7056000403,
                -3.9149071632,
                -4.7995160283,
            ],
            "y",
        );
        let (o1, t1) = c.q1.forward_taped(&x).unwrap();
        let (o2, t2) = c.q2.forward_taped(&x).unwrap();
        let e1 = (&o1 - &y).unwrap();
        let e2 = (&o2 - &y).unwrap();
        let loss = (e1.sqr().unwrap().mean_all().unwrap() + e2.sqr().unwrap().mean_all().unwrap())
            .unwrap();
        assert_close(&loss, &[25.266387831049506], "loss");
        let s = 2.0 / n as f64;
        let (g1, dx1) = c.q1.backward(&t1, &(e1 * s).unwrap(), true, true).unwrap();
        let (g2, dx2) = c.q2.backward(&t2, &(e2 * s).unwrap(), true, true).unwrap();
        let g1 = g1.unwrap();
        let g2 = g2.unwrap();
        assert_close(
            &g1[0].0.get(0).unwrap(),
            &[
                -0.1283110627,
                -0.0873945103,
                0.1386336412,
                -0.0008418754,
                -0.2350922067,
            ],
            "dW0",
        );
        assert_close(&g2[1].1, &[-0.0194467189, -1.1335105135, 0.0, 0.0], "db1");
        let dx = (dx1.unwrap() + dx2.unwrap()).unwrap();
        assert_close(
            &dx.narrow(1, 2, 1).unwrap(),
            &[
                0.0004508227,
                -0.0130315512,
                0.0645311375,
                -0.0070497977,
                0.0067256979,
                0.0093893013,
            ],
            "dx",
        );
        // Actor side: d/dx of -mean(min(Q1, Q2)), input gradients only.
        let pick = o1.le(&o2).unwrap().to_dtype(DType::F32).unwrap();
        let k = -1.0 / n as f64;
        let (_, da1) =
            c.q1.backward(&t1, &(&pick * k).unwrap(), false, true)
                .unwrap();
        let (_, da2) =
            c.q2.backward(
                &t2,
                &(pick.affine(-1.0, 1.0).unwrap() * k).unwrap(),
                false,
                true,
            )
            .unwrap();
        let da = (da1.unwrap() + da2.unwrap()).unwrap();
        assert_close(
            &da.narrow(1, 1, 1).unwrap(),
            &[
                -0.000937908,
                -0.000937908,
                -0.0005997791,
                0.0008331524,
                -0.0073700609,
                -0.0086824552,
            ],
            "da",
        );
        let min_q = o1.minimum(&o2).unwrap().mean_all().unwrap().neg().unwrap();
        assert_close(&min_q, &[0.09513359125594545], "-mean min Q");
    }

    /// The rows' input gradients equal those rows of the full backward pass, for a strict
    /// subset (gathered tape) and for every row (the tape as it is).
    #[test]
    fn input_grad_rows_equal_rows_of_the_full_backward() {
        let dev = Device::Cpu;
        let (_ps, q) = net(&dev);
        let x = Tensor::new(
            &[
                [0.3f32, -1.0, 2.0],
                [1.5, 0.2, -0.7],
                [-0.4, 0.9, 0.1],
                [0.8, -0.6, 1.1],
            ],
            &dev,
        )
        .unwrap();
        let (_, tape) = q.forward_taped(&x).unwrap();
        let d_out = Tensor::new(&[[0.5f32], [-2.0], [1.5], [0.25]], &dev).unwrap();
        let (_, full) = q.backward(&tape, &d_out, false, true).unwrap();
        let full = full.unwrap().to_vec2::<f32>().unwrap();
        for rows in [vec![1u32, 3], vec![0, 1, 2, 3]] {
            let idx = Tensor::new(rows.as_slice(), &dev).unwrap();
            let d = d_out.index_select(&idx, 0).unwrap();
            let got = q
                .input_grad_rows(&tape, &idx, &d)
                .unwrap()
                .to_vec2::<f32>()
                .unwrap();
            for (g, &r) in got.iter().zip(&rows) {
                assert_eq!(g, &full[r as usize], "row {r} of {rows:?}");
            }
        }
    }

    #[test]
    fn soft_update_moves_targets_by_tau() {
        let dev = Device::Cpu;
        let mut ps = ParamStore::new(&dev);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let c = TwinCritic::new(&mut ps, 3, &[4], &mut rng).unwrap();
        let w = c.q1.vars()[0].clone();
        let wt = c.q1_target.vars()[0].clone();
        assert_eq!(
            w.as_tensor().to_vec2::<f32>().unwrap(),
            wt.as_tensor().to_vec2::<f32>().unwrap()
        );
        w.set(&(w.as_detached_tensor() + 1.0).unwrap()).unwrap();
        c.soft_update(0.25).unwrap();
        let diff = (w.as_tensor() - wt.as_tensor())
            .unwrap()
            .to_dtype(DType::F64)
            .unwrap();
        let d = diff.mean_all().unwrap().to_scalar::<f64>().unwrap();
        assert!((d - 0.75).abs() < 1e-6, "{d}");
    }
}
