//! The symbolic network in candle, for many weight sets at once.
//!
//! The wiring is `csp_runtime::SymbolicArch`'s (dense connections; weights and biases in its
//! flat layout). What this module adds is *batching*: a forward pass evaluates `G` independent
//! networks (one per task x mask sample x action dimension), each on its own `B` inputs, with
//! one batched matrix product per layer:
//!
//! ```text
//! x_i : [G, width_i, B]   (feature-major: a layer's operator inputs are contiguous row blocks)
//! h   = W_i [G, slots, width_i] @ x_i + b_i [G, slots, 1]          -> [G, slots, B]
//! out = ops on row blocks of h, one call per run of equal operators  -> [G, n_ops, B]
//! x_{i+1} = cat(x_i, out) along dim 1
//! f   = w_out [G, 1, width_L] @ x_L + b_out                          -> [G, B]
//! ```
//!
//! No per-sample copy of the generated weights is ever made: a task's weights are shared by its
//! `B` states through the matrix product. To let one tensor call evaluate a whole run of equal
//! operators (`mul, mul, mul` or `sin, sin, sin`), the weight rows are reordered once per
//! forward pass (a single `index_select` on the flat vector): within a run, all first arguments
//! come first, then all second arguments, and so on, so each argument of the run is one
//! contiguous block of rows of `h`. The reordering is internal; inputs and outputs use the
//! runtime's layout.
//!
//! That is the *autograd path*, which runs on any device. On the CPU the same pass runs as one
//! fused operation with a hand-written backward ([`super::kernel`]), 4.4x cheaper on the
//! CPU setting's sizes (`cargo bench -p csp-train --bench fused`);
//! [`SymbolicNet::autograd_only`] keeps the autograd path (for comparisons and tests).

use super::kernel::{self, Plan};
use super::ops::{apply, penalty_sum};
use anyhow::{Result, bail};
use candle_core::{DType, Device, Tensor};
use csp_runtime::{Op, SymbolicArch};
use std::sync::Arc;

/// A run of consecutive equal operators in one layer.
#[derive(Clone, Debug)]
struct Run {
    op: Op,
    count: usize,
    /// First row of the run in the reordered layer.
    first_row: usize,
}

#[derive(Clone, Debug)]
struct LayerPlan {
    in_width: usize,
    slots: usize,
    weight_offset: usize,
    bias_offset: usize,
    runs: Vec<Run>,
}

/// The batched candle network for one [`SymbolicArch`].
#[derive(Clone, Debug)]
pub struct SymbolicNet {
    arch: SymbolicArch,
    layers: Vec<LayerPlan>,
    /// `reordered[k] = flat[weight_order[k]]`.
    weight_order: Vec<u32>,
    bias_order: Vec<u32>,
    /// The fused CPU operation's view of the architecture.
    plan: Arc<Plan>,
    /// Whether CPU forward passes use the fused operation (true unless [`Self::autograd_only`]).
    fused: bool,
}

/// The result of a forward pass.
#[derive(Debug)]
pub struct SymbolicOutput {
    /// Pre-tanh outputs `f(s)`, `[G, B]`.
    pub f: Tensor,
    /// The operators' penalties summed over every element (every group, state and operator
    /// instance); `None` when no penalty was asked for.
    pub penalty_sum: Option<Tensor>,
}

impl SymbolicNet {
    pub fn new(arch: &SymbolicArch) -> Self {
        let mut layers = Vec::new();
        let mut weight_order = Vec::with_capacity(arch.n_weights());
        let mut bias_order = Vec::with_capacity(arch.n_biases());
        for (ops, layout) in arch.layers().iter().zip(arch.layer_layouts()) {
            // Original first slot of every operator.
            let mut first_slot = Vec::with_capacity(ops.len());
            let mut s = 0;
            for op in ops {
                first_slot.push(s);
                s += op.arity();
            }
            let mut runs = Vec::new();
            let mut row_order = Vec::with_capacity(layout.slots); // reordered row -> original
            let mut k = 0;
            while k < ops.len() {
                let op = ops[k];
                let mut end = k;
                while end < ops.len() && ops[end] == op {
                    end += 1;
                }
                runs.push(Run {
                    op,
                    count: end - k,
                    first_row: row_order.len(),
                });
                for arg in 0..op.arity() {
                    for slot in &first_slot[k..end] {
                        row_order.push(slot + arg);
                    }
                }
                k = end;
            }
            for &orig in &row_order {
                for col in 0..layout.in_width {
                    weight_order.push((layout.weight_offset + orig * layout.in_width + col) as u32);
                }
                bias_order.push((layout.bias_offset + orig) as u32);
            }
            layers.push(LayerPlan {
                in_width: layout.in_width,
                slots: layout.slots,
                weight_offset: layout.weight_offset,
                bias_offset: layout.bias_offset,
                runs,
            });
        }
        let out = arch.output_weight_offset();
        weight_order.extend((out..arch.n_weights()).map(|i| i as u32));
        bias_order.push((arch.n_biases() - 1) as u32);
        Self {
            arch: arch.clone(),
            layers,
            weight_order,
            bias_order,
            plan: Arc::new(Plan::new(arch)),
            fused: true,
        }
    }

    /// This network evaluated with candle's tensor operations and autograd on every device
    /// (the reference the fused CPU operations are compared against); the actor's relaxed
    /// masks follow it.
    pub fn autograd_only(mut self) -> Self {
        self.fused = false;
        self
    }

    /// Whether fused CPU operations may be used (the network's, the actor's relaxed masks,
    /// [`super::mask`], and weight regularizers, [`super::regularizers`]); false after
    /// [`Self::autograd_only`].
    pub fn is_fused(&self) -> bool {
        self.fused
    }

    /// Whether a forward pass on `weights` runs the fused CPU operation.
    fn uses_fused(&self, weights: &Tensor) -> bool {
        self.fused
            && weights.device().is_cpu()
            && matches!(weights.dtype(), DType::F32 | DType::F64)
    }

    pub fn arch(&self) -> &SymbolicArch {
        &self.arch
    }

    /// Evaluates `G` networks: `weights: [G, n_weights]` (already masked), `biases:
    /// [G, n_biases]`, inputs `x0: [G, n_inputs, B]`. All three must have the same dtype.
    pub fn forward(
        &self,
        weights: &Tensor,
        biases: &Tensor,
        x0: &Tensor,
        with_penalty: bool,
    ) -> Result<SymbolicOutput> {
        self.forward_grouped(weights, biases, x0, 1, with_penalty)
    }

    /// [`Self::forward`] with inputs shared between groups: `x: [X, n_inputs, B]`, group `g`
    /// reading `x[(g / inner) % X]` (the actor's `S x T x A` groups on `T` tasks' states use
    /// `inner = A`), without copying them per group.
    pub fn forward_grouped(
        &self,
        weights: &Tensor,
        biases: &Tensor,
        x: &Tensor,
        inner: usize,
        with_penalty: bool,
    ) -> Result<SymbolicOutput> {
        let (g, _) = weights.dims2()?;
        let (sets, n, batch) = x.dims3()?;
        if inner == 0 || g % (inner * sets) != 0 {
            bail!(
                "symbolic network: {g} groups cannot read {sets} input sets {inner} groups at a time"
            );
        }
        if self.uses_fused(weights) {
            let out = kernel::forward(&self.plan, weights, biases, x, inner, with_penalty)?;
            let f = out.narrow(1, 0, batch)?;
            let penalty_sum = if with_penalty {
                Some(out.narrow(1, batch, 1)?.sum_all()?)
            } else {
                None
            };
            return Ok(SymbolicOutput { f, penalty_sum });
        }
        let x0 = if inner == 1 && sets == g {
            x.clone()
        } else {
            x.unsqueeze(0)?
                .unsqueeze(2)?
                .broadcast_as((g / (inner * sets), sets, inner, n, batch))?
                .reshape((g, n, batch))?
        };
        self.forward_autograd(weights, biases, &x0, with_penalty)
    }

    /// The autograd path of [`Self::forward`].
    fn forward_autograd(
        &self,
        weights: &Tensor,
        biases: &Tensor,
        x0: &Tensor,
        with_penalty: bool,
    ) -> Result<SymbolicOutput> {
        let (g, nw) = weights.dims2()?;
        let (g2, nb) = biases.dims2()?;
        let (g3, n_in, batch) = x0.dims3()?;
        if nw != self.arch.n_weights() || nb != self.arch.n_biases() {
            bail!(
                "symbolic network: got {nw} weights and {nb} biases, the architecture has {} and {}",
                self.arch.n_weights(),
                self.arch.n_biases()
            );
        }
        if g2 != g || g3 != g || n_in != self.arch.n_inputs() {
            bail!(
                "symbolic network: weights for {g} networks, biases for {g2}, inputs for {g3} networks of {n_in} values (expected {})",
                self.arch.n_inputs()
            );
        }
        let dev = weights.device();
        let w = weights.index_select(&index(&self.weight_order, dev)?, 1)?;
        let b = biases.index_select(&index(&self.bias_order, dev)?, 1)?;
        let mut x = x0.clone();
        let mut penalty: Option<Tensor> = None;
        for l in &self.layers {
            let wl = w
                .narrow(1, l.weight_offset, l.slots * l.in_width)?
                .reshape((g, l.slots, l.in_width))?;
            let bl = b
                .narrow(1, l.bias_offset, l.slots)?
                .reshape((g, l.slots, 1))?;
            let h = wl.matmul(&x)?.broadcast_add(&bl)?;
            let mut parts = Vec::with_capacity(l.runs.len() + 1);
            parts.push(x);
            for run in &l.runs {
                let args: Vec<Tensor> = (0..run.op.arity())
                    .map(|a| h.narrow(1, run.first_row + a * run.count, run.count))
                    .collect::<candle_core::Result<_>>()?;
                parts.push(apply(run.op, &args)?);
                if with_penalty && let Some(p) = penalty_sum(run.op, &args)? {
                    penalty = Some(match penalty {
                        None => p,
                        Some(acc) => (acc + p)?,
                    });
                }
            }
            x = Tensor::cat(&parts, 1)?;
        }
        let width = self.arch.final_width();
        let w_out = w
            .narrow(1, self.arch.output_weight_offset(), width)?
            .reshape((g, 1, width))?;
        let b_out = b.narrow(1, nb - 1, 1)?.reshape((g, 1, 1))?;
        let f = w_out
            .matmul(&x)?
            .broadcast_add(&b_out)?
            .reshape((g, batch))?;
        let penalty_sum = match (with_penalty, penalty) {
            (true, None) => Some(Tensor::zeros((), f.dtype(), dev)?),
            (_, p) => p,
        };
        Ok(SymbolicOutput { f, penalty_sum })
    }
}

fn index(order: &[u32], dev: &Device) -> Result<Tensor> {
    Ok(Tensor::from_slice(order, order.len(), dev)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Var};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_case(
        arch: &SymbolicArch,
        g: usize,
        batch: usize,
        rng: &mut ChaCha8Rng,
    ) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
        let nw = arch.n_weights();
        let w: Vec<f64> = (0..g * nw).map(|_| rng.random_range(-1.0..1.0)).collect();
        let m: Vec<f64> = (0..g * nw)
            .map(|_| {
                if rng.random_bool(0.7) {
                    rng.random_range(0.0..1.0)
                } else {
                    0.0
                }
            })
            .collect();
        let b: Vec<f64> = (0..g * arch.n_biases())
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let x: Vec<f64> = (0..g * batch * arch.n_inputs())
            .map(|_| rng.random_range(-2.0..2.0))
            .collect();
        (w, m, b, x)
    }

    fn check_arch(arch: SymbolicArch) {
        let dev = Device::Cpu;
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (g, batch, n) = (3, 5, arch.n_inputs());
        let (nw, nb) = (arch.n_weights(), arch.n_biases());
        let (w, m, b, x) = random_case(&arch, g, batch, &mut rng);
        let net = SymbolicNet::new(&arch);
        let masked: Vec<f64> = w.iter().zip(&m).map(|(a, b)| a * b).collect();
        let wt = Tensor::from_vec(masked, (g, nw), &dev).unwrap();
        let bt = Tensor::from_vec(b.clone(), (g, nb), &dev).unwrap();
        // x is stored [G, B, n] for the reference; the network wants [G, n, B].
        let xt = Tensor::from_vec(x.clone(), (g, batch, n), &dev)
            .unwrap()
            .transpose(1, 2)
            .unwrap()
            .contiguous()
            .unwrap();
        let out = net.forward(&wt, &bt, &xt, true).unwrap();
        let f = out.f.to_vec2::<f64>().unwrap();
        let mut pen_ref = 0.0;
        for gi in 0..g {
            for s in 0..batch {
                let input = &x[(gi * batch + s) * n..(gi * batch + s + 1) * n];
                let want = arch.forward(
                    &w[gi * nw..(gi + 1) * nw],
                    &m[gi * nw..(gi + 1) * nw],
                    &b[gi * nb..(gi + 1) * nb],
                    input,
                );
                assert!(
                    (f[gi][s] - want).abs() <= 1e-9 * want.abs().max(1.0),
                    "group {gi} state {s}: {} vs {want}",
                    f[gi][s]
                );
                pen_ref +=
                    reference_penalty(&arch, &w[gi * nw..], &m[gi * nw..], &b[gi * nb..], input);
            }
        }
        let pen = out.penalty_sum.unwrap().to_scalar::<f64>().unwrap();
        assert!(
            (pen - pen_ref).abs() <= 1e-9 * pen_ref.max(1.0),
            "{pen} vs {pen_ref}"
        );
        // f32 agrees with the runtime's f32 reference to rounding.
        let f32out = net
            .forward(
                &wt.to_dtype(DType::F32).unwrap(),
                &bt.to_dtype(DType::F32).unwrap(),
                &xt.to_dtype(DType::F32).unwrap(),
                false,
            )
            .unwrap()
            .f
            .to_vec2::<f32>()
            .unwrap();
        for gi in 0..g {
            for s in 0..batch {
                let rel = (f32out[gi][s] as f64 - f[gi][s]).abs() / f[gi][s].abs().max(1.0);
                assert!(rel < 1e-3, "f32 {} vs f64 {}", f32out[gi][s], f[gi][s]);
            }
        }
    }

    /// The operator penalties of one network on one input, walking the runtime's layout.
    fn reference_penalty(
        arch: &SymbolicArch,
        w: &[f64],
        m: &[f64],
        b: &[f64],
        input: &[f64],
    ) -> f64 {
        let mut x = input.to_vec();
        let mut total = 0.0;
        for (ops, l) in arch.layers().iter().zip(arch.layer_layouts()) {
            let h: Vec<f64> = (0..l.slots)
                .map(|r| {
                    let base = l.weight_offset + r * l.in_width;
                    b[l.bias_offset + r]
                        + (0..l.in_width)
                            .map(|c| w[base + c] * m[base + c] * x[c])
                            .sum::<f64>()
                })
                .collect();
            let mut slot = 0;
            let mut outs = Vec::new();
            for op in ops {
                let a = &h[slot..slot + op.arity()];
                total += op.penalty(a);
                outs.push(op.apply(a));
                slot += op.arity();
            }
            x.extend(outs);
        }
        total
    }

    #[test]
    fn architecture_a_matches_the_runtime_reference() {
        check_arch(SymbolicArch::architecture_a(4));
    }

    #[test]
    fn architecture_b_matches_the_runtime_reference() {
        check_arch(SymbolicArch::architecture_b(3));
    }

    #[test]
    fn large_inputs_reach_the_penalties() {
        // Scaled-up weights drive mul/exp/log/div inputs past their clamps.
        let arch = SymbolicArch::architecture_a(2);
        let dev = Device::Cpu;
        let net = SymbolicNet::new(&arch);
        let w = Tensor::full(30.0f64, (1, arch.n_weights()), &dev).unwrap();
        let b = Tensor::full(-3.0f64, (1, arch.n_biases()), &dev).unwrap();
        let x = Tensor::new(&[[[1.5f64], [-2.0]]], &dev).unwrap();
        let out = net.forward(&w, &b, &x, true).unwrap();
        let pen = out.penalty_sum.unwrap().to_scalar::<f64>().unwrap();
        let ones = vec![1.0; arch.n_weights()];
        let wv = vec![30.0; arch.n_weights()];
        let bv = vec![-3.0; arch.n_biases()];
        assert!(pen > 0.0);
        let want = reference_penalty(&arch, &wv, &ones, &bv, &[1.5, -2.0]);
        assert!((pen - want).abs() <= 1e-9 * want, "{pen} vs {want}");
    }

    #[test]
    fn gradients_reach_weights_and_biases() {
        let arch = SymbolicArch::architecture_a(3);
        let dev = Device::Cpu;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (w, _, b, x) = random_case(&arch, 2, 4, &mut rng);
        let wv = Var::from_vec(w.clone(), (2, arch.n_weights()), &dev).unwrap();
        let bv = Var::from_vec(b.clone(), (2, arch.n_biases()), &dev).unwrap();
        let xt = Tensor::from_vec(x, (2, 3, 4), &dev).unwrap();
        let net = SymbolicNet::new(&arch);
        let loss = net
            .forward(wv.as_tensor(), bv.as_tensor(), &xt, false)
            .unwrap()
            .f
            .sum_all()
            .unwrap();
        let grads = loss.backward().unwrap();
        let gw = grads.get(wv.as_tensor()).unwrap().to_vec2::<f64>().unwrap();
        // Central difference on one output-layer weight and one first-layer weight.
        for &k in &[arch.output_weight_offset(), 1usize] {
            let eval = |delta: f64| {
                let mut w2 = w.clone();
                w2[k] += delta;
                let wt = Tensor::from_vec(w2, (2, arch.n_weights()), &dev).unwrap();
                net.forward(&wt, bv.as_tensor(), &xt, false)
                    .unwrap()
                    .f
                    .sum_all()
                    .unwrap()
                    .to_scalar::<f64>()
                    .unwrap()
            };
            let fd = (eval(1e-6) - eval(-1e-6)) / 2e-6;
            assert!(
                (gw[0][k] - fd).abs() < 1e-5 * fd.abs().max(1.0),
                "w[{k}]: {} vs {fd}",
                gw[0][k]
            );
        }
        assert!(grads.get(bv.as_tensor()).is_some());
    }
}
