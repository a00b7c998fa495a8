//! The one description of the symbolic network's wiring.
//!
//! csp-train builds its candle network from a [`SymbolicArch`], and csp-export prunes the
//! trained network into formulas by walking the same description, so the two can never disagree
//! on which weight connects which node.
//!
//! Wiring (dense connections): layer `i` reads `x_i`, the concatenation of the
//! raw inputs and every earlier operator output, computes `h = (W_i * M_i) x_i + b_i` with one
//! row per operator input slot, lets each operator read its consecutive slots of `h`, and
//! appends the operator outputs: `x_{i+1} = concat(x_i, outputs)`. The output node is
//! `f = (w_out * m_out) . x_L + b_out`.
//!
//! Parameter layout (the order of Phi(z)'s outputs, of the mask scores, and of checkpoints):
//! weights are stored layer by layer, each layer row-major as `[slots][in_width]`, followed by
//! the output row `[final_width]`; biases are stored layer by layer `[slots]`, followed by the
//! single output bias.

use crate::ops::{Op, Real};
use alloc::vec;
use alloc::vec::Vec;

/// Operator layers of architecture A (every family but Cheetah-vel-ood).
pub const ARCH_A_LAYERS: &[&[Op]] = &[
    &[Op::Mul, Op::Mul, Op::Mul],
    &[Op::Mul, Op::Mul, Op::Mul],
    &[Op::Div, Op::Div, Op::Div],
    &[
        Op::Log,
        Op::Exp,
        Op::Sin,
        Op::Sin,
        Op::Sin,
        Op::Cos,
        Op::Cos,
        Op::Cos,
    ],
    &[Op::Mul, Op::Div, Op::Log, Op::Exp],
    &[Op::Mul, Op::Div, Op::Log, Op::Exp],
];

/// The deployed network keeps a path (one weight) iff its selection probability is above this:
/// the deterministic mask (training draws Bernoulli(p) masks instead). One constant, because
/// training's evaluation, the candle reference pass and export's pruning must agree on it for
/// the exported formula to be the network that was evaluated.
pub const SELECT_THRESHOLD: f32 = 0.5;

/// Whether a path with selection probability `p` is in the deterministic mask
/// (`p > SELECT_THRESHOLD`, strictly).
pub fn is_selected(p: f32) -> bool {
    p > SELECT_THRESHOLD
}

/// The shape of one action dimension's symbolic network.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SymbolicArch {
    n_inputs: usize,
    layers: Vec<Vec<Op>>,
}

/// Where one layer's parameters sit in the flat weight and bias vectors.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LayerLayout {
    /// Width of the layer's input `x_i` (raw inputs plus all earlier operator outputs).
    pub in_width: usize,
    /// Number of input slots (rows of `W_i`): the sum of the operators' arities.
    pub slots: usize,
    /// Offset of `W_i` in the flat weight vector.
    pub weight_offset: usize,
    /// Offset of `b_i` in the flat bias vector.
    pub bias_offset: usize,
    /// Index in `x` of the layer's first operator output.
    pub out_offset: usize,
}

impl SymbolicArch {
    /// A network over `n_inputs` observation values with the given operator layers.
    pub fn new(n_inputs: usize, layers: Vec<Vec<Op>>) -> Self {
        Self { n_inputs, layers }
    }

    /// Architecture A of the paper.
    pub fn architecture_a(n_inputs: usize) -> Self {
        Self::new(n_inputs, ARCH_A_LAYERS.iter().map(|l| l.to_vec()).collect())
    }

    /// Architecture B (Cheetah-vel-ood): A without its last layer, one `cond` added per layer.
    pub fn architecture_b(n_inputs: usize) -> Self {
        let layers = ARCH_A_LAYERS[..ARCH_A_LAYERS.len() - 1]
            .iter()
            .map(|l| {
                let mut l = l.to_vec();
                l.push(Op::Cond);
                l
            })
            .collect();
        Self::new(n_inputs, layers)
    }

    pub fn n_inputs(&self) -> usize {
        self.n_inputs
    }

    pub fn layers(&self) -> &[Vec<Op>] {
        &self.layers
    }

    /// The layout of every layer, in order.
    pub fn layer_layouts(&self) -> Vec<LayerLayout> {
        let mut out = Vec::with_capacity(self.layers.len());
        let (mut width, mut w_off, mut b_off) = (self.n_inputs, 0, 0);
        for ops in &self.layers {
            let slots: usize = ops.iter().map(|op| op.arity()).sum();
            out.push(LayerLayout {
                in_width: width,
                slots,
                weight_offset: w_off,
                bias_offset: b_off,
                out_offset: width,
            });
            w_off += slots * width;
            b_off += slots;
            width += ops.len();
        }
        out
    }

    /// Width of `x_L`, the vector the output node reads.
    pub fn final_width(&self) -> usize {
        self.n_inputs + self.layers.iter().map(Vec::len).sum::<usize>()
    }

    /// Offset of the output row in the flat weight vector.
    pub fn output_weight_offset(&self) -> usize {
        self.layer_layouts()
            .last()
            .map_or(0, |l| l.weight_offset + l.slots * l.in_width)
    }

    /// Number of weights (maskable paths) of one action dimension's network.
    pub fn n_weights(&self) -> usize {
        self.output_weight_offset() + self.final_width()
    }

    /// Number of biases of one action dimension's network.
    pub fn n_biases(&self) -> usize {
        self.layers
            .iter()
            .flat_map(|l| l.iter())
            .map(|op| op.arity())
            .sum::<usize>()
            + 1
    }

    /// Number of operator instances (nodes with an operator) in one network.
    pub fn n_operators(&self) -> usize {
        self.layers.iter().map(Vec::len).sum()
    }

    /// Reference forward pass of one action dimension's network, in the network's own form
    /// (before any pruning): returns `f(s)`, the pre-tanh output. `mask` multiplies each weight
    /// (use 1.0 for all to disable masking). Used to test the candle network and the exporter.
    ///
    /// # Panics
    /// If a slice is shorter than this architecture needs.
    pub fn forward<T: Real>(&self, weights: &[T], mask: &[T], biases: &[T], input: &[T]) -> T {
        assert!(weights.len() >= self.n_weights() && mask.len() >= self.n_weights());
        assert!(biases.len() >= self.n_biases() && input.len() >= self.n_inputs);
        let mut x: Vec<T> = vec![T::ZERO; self.final_width()];
        x[..self.n_inputs].copy_from_slice(&input[..self.n_inputs]);
        let mut h: Vec<T> = Vec::new();
        for (ops, layout) in self.layers.iter().zip(self.layer_layouts()) {
            h.clear();
            for row in 0..layout.slots {
                let base = layout.weight_offset + row * layout.in_width;
                let mut acc = biases[layout.bias_offset + row];
                for col in 0..layout.in_width {
                    acc = acc + weights[base + col] * mask[base + col] * x[col];
                }
                h.push(acc);
            }
            let mut slot = 0;
            for (k, op) in ops.iter().enumerate() {
                x[layout.out_offset + k] = op.apply(&h[slot..slot + op.arity()]);
                slot += op.arity();
            }
        }
        let base = self.output_weight_offset();
        let mut f = biases[self.n_biases() - 1];
        for (col, &xc) in x.iter().enumerate() {
            f = f + weights[base + col] * mask[base + col] * xc;
        }
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn architecture_a_has_the_sizes_of_the_spec() {
        // The paper's count: n = 11, architecture A -> 808 weights and 39 biases per action.
        let arch = SymbolicArch::architecture_a(11);
        assert_eq!(arch.n_weights(), 808);
        assert_eq!(arch.n_biases(), 39);
        assert_eq!(arch.final_width(), 11 + 3 + 3 + 3 + 8 + 4 + 4);
    }

    #[test]
    fn architecture_b_drops_the_last_layer_and_adds_cond() {
        let arch = SymbolicArch::architecture_b(20);
        assert_eq!(arch.layers().len(), 5);
        assert!(arch.layers().iter().all(|l| *l.last().unwrap() == Op::Cond));
    }

    #[test]
    fn forward_with_only_an_output_path_is_linear() {
        let arch = SymbolicArch::architecture_a(2);
        let n = arch.n_weights();
        let mut w = vec![0.0; n];
        let mut b = vec![0.0; arch.n_biases()];
        let out = arch.output_weight_offset();
        w[out] = 2.0; // 2 * x0
        w[out + 1] = -1.0; // - x1
        *b.last_mut().unwrap() = 0.5;
        let ones = vec![1.0; n];
        assert_eq!(arch.forward(&w, &ones, &b, &[3.0, 4.0]), 2.5);
        // Masking the x0 path removes it.
        let mut mask = ones.clone();
        mask[out] = 0.0;
        assert_eq!(arch.forward(&w, &mask, &b, &[3.0, 4.0]), -3.5);
    }

    #[test]
    fn forward_routes_operator_outputs_to_later_layers() {
        // One layer [sin] over one input, output reads the sin node: f = sin(x0 + 1).
        let arch = SymbolicArch::new(1, vec![vec![Op::Sin]]);
        assert_eq!(arch.n_weights(), 1 + 2);
        let w = [1.0, 0.0, 1.0];
        let b = [1.0, 0.0];
        let f: f64 = arch.forward(&w, &[1.0; 3], &b, &[0.5]);
        assert!((f - libm::sin(1.5)).abs() < 1e-15);
    }
}
