//! The expression tree a pruned symbolic network becomes.
//!
//! Node kinds are few on purpose: every printer (text, JSON, Rust, LaTeX) and both evaluators
//! match exhaustively on them.
//! - [`Expr::Const`] and [`Expr::Var`] (observation `x{i}`) are the leaves;
//! - [`Expr::Linear`] is the weighted sum `sum_k w_k * e_k + bias` that every layer of the
//!   network computes (with pruned paths left out);
//! - [`Expr::Call`] applies one regularized operator of [`crate::ops`];
//! - [`Expr::Product`] and [`Expr::Quotient`] are the *exact* `a * b` and `a / b`, which
//!   csp-export substitutes for `mul` and `div` where interval arithmetic proves that no clamp
//!   or guard can bind over the observation bounds.

use crate::ops::{Op, Real};
use alloc::boxed::Box;
use alloc::vec::Vec;

/// One node of an expression over the observation variables.
#[derive(Clone, Debug, PartialEq)]
pub enum Expr {
    /// A constant.
    Const(f64),
    /// Observation value `x{index}`.
    Var(usize),
    /// `sum_k w_k * e_k + bias`, evaluated as `((bias + w_0*e_0) + w_1*e_1) + ...`: the bias
    /// first, then the terms in order (every evaluator and csp-export's Rust add in this order,
    /// so that they agree bit for bit).
    Linear { terms: Vec<(f64, Expr)>, bias: f64 },
    /// A regularized operator applied to exactly `op.arity()` arguments.
    Call(Op, Vec<Expr>),
    /// Exact product `a * b` (no clamp).
    Product(Box<Expr>, Box<Expr>),
    /// Exact quotient `a / b` (no guard).
    Quotient(Box<Expr>, Box<Expr>),
}

impl Expr {
    /// Evaluates the tree recursively: the reference semantics the compiled form is tested
    /// against. `obs[i]` is the value of `x{i}`.
    ///
    /// # Panics
    /// If a variable index is out of `obs`'s range or a call has the wrong number of arguments
    /// (trees from the parsers never do).
    pub fn eval<T: Real>(&self, obs: &[T]) -> T {
        match self {
            Expr::Const(c) => T::from_f64(*c),
            Expr::Var(i) => obs[*i],
            Expr::Linear { terms, bias } => terms.iter().fold(T::from_f64(*bias), |acc, (w, e)| {
                acc + T::from_f64(*w) * e.eval(obs)
            }),
            Expr::Call(op, args) => {
                let mut vals = [T::ZERO; 3];
                for (slot, a) in vals.iter_mut().zip(args) {
                    *slot = a.eval(obs);
                }
                op.apply(&vals[..op.arity()])
            }
            Expr::Product(a, b) => a.eval(obs) * b.eval(obs),
            Expr::Quotient(a, b) => a.eval(obs) / b.eval(obs),
        }
    }

    /// Number of nodes in the tree.
    pub fn node_count(&self) -> usize {
        // A match rather than `children()`: the parsers count every formula they read.
        match self {
            Expr::Const(_) | Expr::Var(_) => 1,
            Expr::Linear { terms, .. } => {
                1 + terms.iter().map(|(_, e)| e.node_count()).sum::<usize>()
            }
            Expr::Call(_, args) => 1 + args.iter().map(Expr::node_count).sum::<usize>(),
            Expr::Product(a, b) | Expr::Quotient(a, b) => 1 + a.node_count() + b.node_count(),
        }
    }

    /// Depth of the tree (a leaf has depth 1).
    pub fn depth(&self) -> usize {
        1 + self.children().map(Expr::depth).max().unwrap_or(0)
    }

    /// The direct sub-expressions, in order.
    pub fn children(&self) -> impl Iterator<Item = &Expr> {
        let (slice, pair): (&[Expr], [Option<&Expr>; 2]) = match self {
            Expr::Const(_) | Expr::Var(_) => (&[], [None, None]),
            Expr::Call(_, args) => (args.as_slice(), [None, None]),
            Expr::Product(a, b) | Expr::Quotient(a, b) => (&[], [Some(a), Some(b)]),
            Expr::Linear { .. } => (&[], [None, None]),
        };
        let linear = match self {
            Expr::Linear { terms, .. } => Some(terms.iter().map(|(_, e)| e)),
            _ => None,
        };
        slice
            .iter()
            .chain(pair.into_iter().flatten())
            .chain(linear.into_iter().flatten())
    }

    /// Largest variable index used, if any variable is.
    pub fn max_var(&self) -> Option<usize> {
        match self {
            Expr::Const(_) => None,
            Expr::Var(i) => Some(*i),
            Expr::Linear { terms, .. } => terms.iter().filter_map(|(_, e)| e.max_var()).max(),
            Expr::Call(_, args) => args.iter().filter_map(Expr::max_var).max(),
            Expr::Product(a, b) | Expr::Quotient(a, b) => a.max_var().max(b.max_var()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec;

    fn sample() -> Expr {
        // 0.83*x2 + 1.2*sin(0.4*x3 - 0.1) + 0.5
        Expr::Linear {
            terms: vec![
                (0.83, Expr::Var(2)),
                (
                    1.2,
                    Expr::Call(
                        Op::Sin,
                        vec![Expr::Linear {
                            terms: vec![(0.4, Expr::Var(3))],
                            bias: -0.1,
                        }],
                    ),
                ),
            ],
            bias: 0.5,
        }
    }

    #[test]
    fn eval_matches_hand_computation() {
        let obs = [0.0, 0.0, 0.3, -0.7];
        let expect = 0.83 * 0.3 + 1.2 * libm::sin(0.4 * -0.7 - 0.1) + 0.5;
        assert!((sample().eval(&obs) - expect).abs() < 1e-15);
        let f: f32 = sample().eval(&[0.0f32, 0.0, 0.3, -0.7]);
        assert!((f as f64 - expect).abs() < 1e-6);
    }

    #[test]
    fn counts_nodes_depth_and_variables() {
        let e = sample();
        assert_eq!(e.node_count(), 5);
        assert_eq!(e.depth(), 4);
        assert_eq!(e.max_var(), Some(3));
        assert_eq!(Expr::Const(1.0).max_var(), None);
    }
}
