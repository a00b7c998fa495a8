//! Pruning: from one action dimension's generated parameters to an expression tree.
//!
//! The trained network for a task is `SymbolicArch` + the weights and biases Phi(z) generated +
//! the path-selection probabilities Psi(z) gave. Export uses the *deterministic* mask of the
//! spec (section 3): a path (one weight) is kept iff its probability is above
//! [`SELECT_THRESHOLD`](csp_runtime::arch::SELECT_THRESHOLD) = 0.5. On top of that, a kept
//! path whose weight is at most [`PruneOptions::min_weight`] in magnitude (default
//! [`DEFAULT_MIN_WEIGHT`] = 1e-6) is dropped as negligible: its contribution `w * x` stays
//! below 1e-5 as long as `|x| < 10`, the verification tolerance, and a weight that small is
//! what an "off" path of a generator that does not output exact zeros looks like.
//! Verification afterwards checks the whole formula against the masked network anyway, so a
//! threshold that mattered would be caught.
//!
//! The walk follows [`SymbolicArch::layer_layouts`], the same description the candle network
//! is built from, so the wiring is never re-derived here:
//! 1. backwards from the output row, mark the nodes some kept path reaches the output from;
//! 2. forwards, build each marked node as `Call(op, [Linear(kept inputs of slot) + bias])`.
//!
//! A slot whose every path is pruned is its bias alone, so a node whose inputs are all pruned is
//! the constant `op(bias, ..)`; the simplifier folds it. Because every layer reads every earlier
//! node, the tree can be exponentially larger than the network when many paths survive (an
//! untrained network keeps ~95% of them): the tree size is computed on the DAG first and
//! refused above [`PruneOptions::max_nodes`].

use csp_runtime::arch::is_selected;
use csp_runtime::{Expr, SymbolicArch};

/// Default magnitude at or below which a selected path's weight counts as negligible.
pub const DEFAULT_MIN_WEIGHT: f64 = 1e-6;
/// Default limit on the number of tree nodes of one action's formula.
pub const DEFAULT_MAX_NODES: usize = 200_000;

/// How much to prune.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PruneOptions {
    /// Selected paths with `|w| <= min_weight` are dropped.
    pub min_weight: f64,
    /// Refuse trees with more nodes than this.
    pub max_nodes: usize,
}

impl Default for PruneOptions {
    fn default() -> Self {
        Self {
            min_weight: DEFAULT_MIN_WEIGHT,
            max_nodes: DEFAULT_MAX_NODES,
        }
    }
}

/// One action dimension's network parameters, in `SymbolicArch`'s flat layout.
#[derive(Clone, Copy, Debug)]
pub struct NetworkParams<'a> {
    pub weights: &'a [f32],
    pub biases: &'a [f32],
    /// Selection probabilities `p = sigmoid(score)`, one per weight.
    pub probs: &'a [f32],
}

/// The pruned formula of one action dimension and what pruning kept.
#[derive(Clone, Debug, PartialEq)]
pub struct Pruned {
    /// The pre-tanh output `f(s)` as a tree, not yet simplified.
    pub expr: Expr,
    /// Paths with `p > 0.5` (the L0 norm of the deterministic mask).
    pub selected: usize,
    /// Flat weight indices of the selected, non-negligible paths that reach the output.
    pub kept: Vec<usize>,
    /// Flat weight indices of the selected paths (`p > 0.5`), in order.
    pub selected_paths: Vec<usize>,
}

/// Why a network could not be pruned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PruneError {
    #[error("{what}: expected {expected} values for this architecture, got {got}")]
    WrongLength {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("{what}[{index}] is {value}, expected a finite number")]
    NotFinite {
        what: &'static str,
        index: usize,
        value: f32,
    },
    #[error(
        "the pruned formula would have {nodes} tree nodes, more than the limit of {limit} \
         ({kept} paths survive pruning; is the model trained?)"
    )]
    TooLarge {
        nodes: u128,
        limit: usize,
        kept: usize,
    },
}

fn check(what: &'static str, values: &[f32], expected: usize) -> Result<(), PruneError> {
    if values.len() != expected {
        return Err(PruneError::WrongLength {
            what,
            expected,
            got: values.len(),
        });
    }
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(PruneError::NotFinite {
            what,
            index,
            value: values[index],
        }),
        None => Ok(()),
    }
}

/// Prunes one action dimension's network into its formula `f(s)`.
pub fn prune(
    arch: &SymbolicArch,
    params: NetworkParams<'_>,
    opts: PruneOptions,
) -> Result<Pruned, PruneError> {
    check("weights", params.weights, arch.n_weights())?;
    check("biases", params.biases, arch.n_biases())?;
    check("probs", params.probs, arch.n_weights())?;
    let selected_paths: Vec<usize> = (0..arch.n_weights())
        .filter(|&k| is_selected(params.probs[k]))
        .collect();
    let active = |k: usize| {
        is_selected(params.probs[k]) && f64::from(params.weights[k]).abs() > opts.min_weight
    };

    let layouts = arch.layer_layouts();
    let out_row = arch.output_weight_offset();
    let width = arch.final_width();

    // 1. Backwards: which nodes feed the output through kept paths.
    let mut needed = vec![false; width];
    for (col, slot) in needed.iter_mut().enumerate() {
        *slot = active(out_row + col);
    }
    for (ops, layout) in arch.layers().iter().zip(&layouts).rev() {
        let mut row = 0;
        for (k, op) in ops.iter().enumerate() {
            if needed[layout.out_offset + k] {
                for r in row..row + op.arity() {
                    let base = layout.weight_offset + r * layout.in_width;
                    for (col, slot) in needed.iter_mut().enumerate().take(layout.in_width) {
                        *slot |= active(base + col);
                    }
                }
            }
            row += op.arity();
        }
    }

    // 2. Tree sizes on the DAG, so an exponential tree is refused before it is built.
    let mut size = vec![1u128; width];
    let mut kept = Vec::new();
    for (ops, layout) in arch.layers().iter().zip(&layouts) {
        let mut row = 0;
        for (k, op) in ops.iter().enumerate() {
            let node = layout.out_offset + k;
            if needed[node] {
                let mut s = 1u128;
                for r in row..row + op.arity() {
                    let base = layout.weight_offset + r * layout.in_width;
                    s = s.saturating_add(1);
                    for col in (0..layout.in_width).filter(|&c| active(base + c)) {
                        kept.push(base + col);
                        s = s.saturating_add(size[col]);
                    }
                }
                size[node] = s;
            }
            row += op.arity();
        }
    }
    let mut total = 1u128;
    for col in (0..width).filter(|&c| active(out_row + c)) {
        kept.push(out_row + col);
        total = total.saturating_add(size[col]);
    }
    kept.sort_unstable();
    if total > opts.max_nodes as u128 {
        return Err(PruneError::TooLarge {
            nodes: total,
            limit: opts.max_nodes,
            kept: kept.len(),
        });
    }

    // 3. Forwards: build each needed node from its kept inputs.
    let linear = |base: usize, in_width: usize, bias: f32, nodes: &[Option<Expr>]| Expr::Linear {
        terms: (0..in_width)
            .filter(|&c| active(base + c))
            .map(|c| {
                let input = nodes[c].clone().expect("a kept path reads a built node");
                (f64::from(params.weights[base + c]), input)
            })
            .collect(),
        bias: f64::from(bias),
    };
    let mut nodes: Vec<Option<Expr>> = vec![None; width];
    for (i, node) in nodes.iter_mut().enumerate().take(arch.n_inputs()) {
        *node = Some(Expr::Var(i));
    }
    for (ops, layout) in arch.layers().iter().zip(&layouts) {
        let mut row = 0;
        for (k, op) in ops.iter().enumerate() {
            let node = layout.out_offset + k;
            if needed[node] {
                let args = (row..row + op.arity())
                    .map(|r| {
                        let base = layout.weight_offset + r * layout.in_width;
                        let bias = params.biases[layout.bias_offset + r];
                        linear(base, layout.in_width, bias, &nodes)
                    })
                    .collect();
                nodes[node] = Some(Expr::Call(*op, args));
            }
            row += op.arity();
        }
    }
    let expr = linear(out_row, width, params.biases[arch.n_biases() - 1], &nodes);
    Ok(Pruned {
        expr,
        selected: selected_paths.len(),
        kept,
        selected_paths,
    })
}

/// Where one path (flat weight index) of `arch` goes: `(target, source)`, with the target a
/// layer/operator/slot or the output, and the source an input or an earlier node.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PathEnd {
    /// `Some((layer, operator index in layer, argument index))`, or `None` for the output row.
    pub target: Option<(usize, usize, usize)>,
    /// Column of `x` the path reads: `< n_inputs` for an observation.
    pub source: usize,
}

/// Decodes a flat weight index into the path it is (`None` if out of range).
pub fn path_end(arch: &SymbolicArch, index: usize) -> Option<PathEnd> {
    for (l, (ops, layout)) in arch.layers().iter().zip(arch.layer_layouts()).enumerate() {
        let len = layout.slots * layout.in_width;
        if index < layout.weight_offset + len {
            let local = index - layout.weight_offset;
            let (row, source) = (local / layout.in_width, local % layout.in_width);
            let mut first = 0;
            for (k, op) in ops.iter().enumerate() {
                if row < first + op.arity() {
                    return Some(PathEnd {
                        target: Some((l, k, row - first)),
                        source,
                    });
                }
                first += op.arity();
            }
        }
    }
    let out = arch.output_weight_offset();
    (index >= out && index < arch.n_weights()).then(|| PathEnd {
        target: None,
        source: index - out,
    })
}

/// A readable name for column `col` of `x` (`obs_names[col]` or `layer.op` of a node).
pub fn column_name(arch: &SymbolicArch, col: usize, obs_names: &[String]) -> String {
    if col < arch.n_inputs() {
        return obs_names
            .get(col)
            .cloned()
            .unwrap_or_else(|| format!("x{col}"));
    }
    for (l, (ops, layout)) in arch.layers().iter().zip(arch.layer_layouts()).enumerate() {
        if col < layout.out_offset + ops.len() {
            let k = col - layout.out_offset;
            return format!("L{}.{}{}", l + 1, ops[k].name(), k);
        }
    }
    format!("col{col}")
}

/// A readable description of path `index`, e.g. `x_dot -> L1.mul0[1]` or `L4.sin2 -> out`.
pub fn describe_path(arch: &SymbolicArch, index: usize, obs_names: &[String]) -> String {
    match path_end(arch, index) {
        None => format!("path {index} (out of range)"),
        Some(PathEnd { target, source }) => {
            let from = column_name(arch, source, obs_names);
            match target {
                None => format!("{from} -> out"),
                Some((l, k, arg)) => {
                    let to = column_name(arch, arch.layer_layouts()[l].out_offset + k, obs_names);
                    format!("{from} -> {to}[{arg}]")
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use csp_runtime::Op;

    /// A parameter set with every path off, biases zero.
    fn blank(arch: &SymbolicArch) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        (
            vec![0.7; arch.n_weights()],
            vec![0.0; arch.n_biases()],
            vec![0.1; arch.n_weights()],
        )
    }

    fn params<'a>(w: &'a [f32], b: &'a [f32], p: &'a [f32]) -> NetworkParams<'a> {
        NetworkParams {
            weights: w,
            biases: b,
            probs: p,
        }
    }

    #[test]
    fn only_selected_paths_reaching_the_output_are_kept() {
        // One layer [sin, mul] over two inputs; output reads x1 and sin.
        let arch = SymbolicArch::new(2, vec![vec![Op::Sin, Op::Mul]]);
        let (mut w, mut b, mut p) = blank(&arch);
        // sin slot (row 0) reads x0 with weight 2; mul's slots read x1 but mul is not read.
        w[0] = 2.0;
        p[0] = 0.9;
        p[2 + 1] = 0.9;
        p[4 + 1] = 0.9;
        b[0] = 0.25;
        let out = arch.output_weight_offset();
        p[out + 1] = 0.6; // x1
        p[out + 2] = 0.8; // sin node
        w[out + 2] = -1.5;
        *b.last_mut().unwrap() = 0.5;
        let pruned = prune(&arch, params(&w, &b, &p), PruneOptions::default()).unwrap();
        assert_eq!(pruned.selected, 5);
        assert_eq!(pruned.kept, vec![0, out + 1, out + 2]);
        let expect = Expr::Linear {
            terms: vec![
                (0.7f32 as f64, Expr::Var(1)),
                (
                    -1.5,
                    Expr::Call(
                        Op::Sin,
                        vec![Expr::Linear {
                            terms: vec![(2.0, Expr::Var(0))],
                            bias: 0.25,
                        }],
                    ),
                ),
            ],
            bias: 0.5,
        };
        assert_eq!(pruned.expr, expect);
    }

    #[test]
    fn pruned_tree_evaluates_like_the_masked_network() {
        let arch = SymbolicArch::architecture_a(3);
        let n = arch.n_weights();
        // Deterministic pseudo-random parameters, about 5% of paths selected.
        let mut state = 12345u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 33) as f64 / (1u64 << 31) as f64) as f32
        };
        let w: Vec<f32> = (0..n).map(|_| next() * 2.0 - 1.0).collect();
        let b: Vec<f32> = (0..arch.n_biases()).map(|_| next() - 0.5).collect();
        let p: Vec<f32> = (0..n)
            .map(|_| if next() < 0.05 { 0.9 } else { 0.2 })
            .collect();
        let mask: Vec<f64> = p
            .iter()
            .map(|&q| f64::from(u8::from(is_selected(q))))
            .collect();
        let w64: Vec<f64> = w.iter().map(|&v| v.into()).collect();
        let b64: Vec<f64> = b.iter().map(|&v| v.into()).collect();
        let pruned = prune(&arch, params(&w, &b, &p), PruneOptions::default()).unwrap();
        for i in 0..50 {
            let s = [0.1 * i as f64 - 2.0, 0.5 - 0.03 * i as f64, 0.7];
            let want = arch.forward(&w64, &mask, &b64, &s);
            let got: f64 = pruned.expr.eval(&s);
            assert!(
                (want - got).abs() <= 1e-12 * want.abs().max(1.0),
                "{want} {got}"
            );
        }
    }

    #[test]
    fn negligible_weights_are_dropped() {
        let arch = SymbolicArch::new(2, vec![]);
        let w = [1e-7, 0.5];
        let (b, p) = ([0.0], [0.9, 0.9]);
        let pruned = prune(&arch, params(&w, &b, &p), PruneOptions::default()).unwrap();
        assert_eq!(pruned.selected, 2);
        assert_eq!(pruned.kept, vec![1]);
    }

    #[test]
    fn bad_lengths_and_non_finite_values_name_the_field() {
        let arch = SymbolicArch::new(2, vec![]);
        let err = prune(
            &arch,
            params(&[1.0], &[0.0], &[0.9, 0.9]),
            PruneOptions::default(),
        )
        .unwrap_err();
        assert_eq!(
            err.to_string(),
            "weights: expected 2 values for this architecture, got 1"
        );
        let err = prune(
            &arch,
            params(&[1.0, 2.0], &[0.0], &[0.9, f32::NAN]),
            PruneOptions::default(),
        )
        .unwrap_err();
        assert_eq!(err.to_string(), "probs[1] is NaN, expected a finite number");
    }

    #[test]
    fn an_all_selected_network_is_refused_not_built() {
        let arch = SymbolicArch::architecture_a(4);
        let w = vec![0.5; arch.n_weights()];
        let p = vec![0.95; arch.n_weights()];
        let b = vec![0.0; arch.n_biases()];
        let err = prune(&arch, params(&w, &b, &p), PruneOptions::default()).unwrap_err();
        assert!(matches!(err, PruneError::TooLarge { .. }), "{err}");
    }

    #[test]
    fn paths_are_described_by_their_ends() {
        let arch = SymbolicArch::new(2, vec![vec![Op::Sin, Op::Mul]]);
        let names = vec!["x".to_string(), "v".to_string()];
        assert_eq!(describe_path(&arch, 0, &names), "x -> L1.sin0[0]");
        assert_eq!(describe_path(&arch, 5, &names), "v -> L1.mul1[1]");
        let out = arch.output_weight_offset();
        assert_eq!(describe_path(&arch, out + 3, &names), "L1.mul1 -> out");
        assert_eq!(path_end(&arch, arch.n_weights()), None);
    }
}
