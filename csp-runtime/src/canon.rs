//! The canonical form of an expression, and the smart constructors that build it.
//!
//! Many trees mean the same formula: `2*(3*x0 + 1)` and `6*x0 + 2`, `x0` and `1*x0 + 0`. Both
//! formats round-trip (`parse(print(p)) == p`) because the parsers build every node through the
//! constructors below, which keep a tree in one canonical shape:
//!
//! - a [`Expr::Linear`] has at least one term; no weight is zero; no term is a constant or itself a
//!   linear combination (nested combinations are merged, constants go to the bias); and it is not
//!   the trivial `1*e + 0` (that is just `e`);
//! - a [`Expr::Product`] has no constant factor (`c * e` is the linear combination `c*e`);
//! - a [`Expr::Quotient`] does not divide a constant by a constant (that is folded);
//! - everything else (calls, variables, constants) is kept as written: `sin(1)` stays `sin(1)`.
//!   Folding constant sub-expressions is the compiler's job ([`crate::Program`]).
//!
//! Terms keep their order and duplicates are not merged (`x0 + x0` stays two terms), so the
//! non-constant terms of a sum are added in the order written. Constants are not: they are
//! summed into the bias, and every evaluator adds the bias first ([`Expr::Linear`]), so
//! `x0 + x1 + 1` is `(1 + x0) + x1` (0, not 1, at `x0 = 1e16, x1 = -1e16`). Merging nested
//! linear combinations also rounds differently than the nested form (`2*(0.1*x0)` becomes
//! `0.2*x0`).
//!
//! [`Expr::canonical`] maps any tree to the tree the text parser returns for the printed text
//! of that tree, so for every tree `e`: `parse(print(e)) == e.canonical()`, and for a canonical
//! tree `e.canonical() == e`. The property tests in `tests/roundtrip.rs` check both.

use crate::expr::Expr;
use crate::ops::Op;
use alloc::boxed::Box;
use alloc::vec::Vec;

impl Expr {
    /// `w * self`, canonical: scales a linear combination's weights and bias, folds a constant,
    /// and otherwise wraps `self` in a one-term linear combination (`1 * e` is `e`).
    pub fn scaled(self, w: f64) -> Expr {
        match self {
            Expr::Const(c) => Expr::Const(c * w),
            Expr::Linear { terms, bias } => normalize(
                terms.into_iter().map(|(wk, e)| (wk * w, e)).collect(),
                bias * w,
            ),
            e => normalize(alloc::vec![(w, e)], 0.0),
        }
    }

    /// Whether [`Expr::scaled`] makes `w * self` the one-term combination `[(w, self)]` with
    /// bias 0 (not a folded constant, a merged combination, `self` itself or 0). The text
    /// parser keeps such products unallocated until it knows where they go.
    pub(crate) fn scales_into_one_term(&self, w: f64) -> bool {
        w != 0.0 && w != 1.0 && !matches!(self, Expr::Const(_) | Expr::Linear { .. })
    }

    /// `-self`, canonical (the same as `self.scaled(-1.0)`; negation is exact).
    pub fn negated(self) -> Expr {
        self.scaled(-1.0)
    }

    /// `a * b` as the text format reads it: constants fold or scale, otherwise the exact
    /// [`Expr::Product`].
    pub fn times(a: Expr, b: Expr) -> Expr {
        match (a, b) {
            (Expr::Const(x), Expr::Const(y)) => Expr::Const(x * y),
            (Expr::Const(x), e) => e.scaled(x),
            (e, Expr::Const(y)) => e.scaled(y),
            (a, b) => Expr::Product(Box::new(a), Box::new(b)),
        }
    }

    /// `a / b` as the text format reads it: two constants fold, otherwise the exact
    /// [`Expr::Quotient`] (dividing by a constant is kept exact, not turned into a weight).
    pub fn over(a: Expr, b: Expr) -> Expr {
        match (a, b) {
            (Expr::Const(x), Expr::Const(y)) => Expr::Const(x / y),
            (a, b) => Expr::Quotient(Box::new(a), Box::new(b)),
        }
    }

    /// The canonical tree with the same meaning (see the module documentation).
    pub fn canonical(&self) -> Expr {
        self.canon(&mut true)
    }

    /// [`Expr::canonical`], or `None` if a constant folded on the way is not finite. The text
    /// parser folds exactly these constants and rejects a non-finite one (`0*(3/0)`), so this
    /// is `Some` exactly when the printed tree parses.
    pub fn canonical_checked(&self) -> Option<Expr> {
        let mut finite = true;
        let e = self.canon(&mut finite);
        finite.then_some(e)
    }

    /// The canonical form; clears `finite` if any folded constant is not finite.
    fn canon(&self, finite: &mut bool) -> Expr {
        fn check(e: Expr, finite: &mut bool) -> Expr {
            *finite &= folded_constants_finite(&e);
            e
        }
        match self {
            Expr::Const(_) | Expr::Var(_) => self.clone(),
            Expr::Call(op, args) => Expr::Call(*op, args.iter().map(|a| a.canon(finite)).collect()),
            Expr::Product(a, b) => {
                let (a, b) = (a.canon(finite), b.canon(finite));
                check(Expr::times(a, b), finite)
            }
            Expr::Quotient(a, b) => {
                let (a, b) = (a.canon(finite), b.canon(finite));
                check(Expr::over(a, b), finite)
            }
            Expr::Linear { terms, bias } => {
                // Mirrors what the parser does with the printer's output: the first term with
                // its sign, each further term as `+ |w|*e` or `- |w|*e`, the bias last.
                let Some(((w0, e0), rest)) = terms.split_first() else {
                    return Expr::Const(*bias);
                };
                let first = e0.canon(finite);
                let first = check(first.scaled(*w0), finite);
                if rest.is_empty() && *bias == 0.0 {
                    return first;
                }
                let mut sum = LinearBuilder::new();
                sum.add(first, false);
                for (w, e) in rest {
                    let term = e.canon(finite);
                    sum.add(check(term.scaled(w.abs()), finite), *w < 0.0);
                }
                if *bias != 0.0 {
                    sum.add(Expr::Const(bias.abs()), *bias < 0.0);
                }
                check(sum.finish(), finite)
            }
        }
    }

    /// Whether the tree is in canonical form (then `self.canonical() == *self`).
    pub fn is_canonical(&self) -> bool {
        match self {
            Expr::Const(_) | Expr::Var(_) => true,
            Expr::Call(op, args) => args.len() == op.arity() && args.iter().all(Expr::is_canonical),
            Expr::Product(a, b) => {
                !matches!(**a, Expr::Const(_))
                    && !matches!(**b, Expr::Const(_))
                    && a.is_canonical()
                    && b.is_canonical()
            }
            Expr::Quotient(a, b) => {
                !(matches!(**a, Expr::Const(_)) && matches!(**b, Expr::Const(_)))
                    && a.is_canonical()
                    && b.is_canonical()
            }
            Expr::Linear { terms, bias } => {
                let trivial = match terms.as_slice() {
                    [] => true,
                    [(w, _)] => *w == 1.0 && *bias == 0.0,
                    _ => false,
                };
                !trivial
                    && terms.iter().all(|(w, e)| {
                        *w != 0.0
                            && !matches!(e, Expr::Const(_) | Expr::Linear { .. })
                            && e.is_canonical()
                    })
            }
        }
    }

    /// `op(args)`; the arity is not checked here (validation and the parsers do).
    pub fn call(op: Op, args: Vec<Expr>) -> Expr {
        Expr::Call(op, args)
    }
}

/// Accumulates `± t1 ± t2 ...` into one canonical linear combination, in order.
#[derive(Debug, Default)]
pub struct LinearBuilder {
    terms: Vec<(f64, Expr)>,
    bias: f64,
}

impl LinearBuilder {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds `e` (or `-e` when `negative`): a constant goes to the bias, a linear combination is
    /// merged term by term, anything else becomes a term of weight ±1.
    pub fn add(&mut self, e: Expr, negative: bool) {
        let s = if negative { -1.0 } else { 1.0 };
        match e {
            Expr::Const(c) => self.bias += s * c,
            Expr::Linear { terms, bias } => {
                self.terms
                    .extend(terms.into_iter().map(|(w, t)| (s * w, t)));
                self.bias += s * bias;
            }
            e => self.terms.push((s, e)),
        }
    }

    /// Adds `w*e` (or `-w*e`): the same as adding the one-term combination
    /// `Expr::Linear { terms: vec![(w, e)], bias: 0.0 }`, without allocating it. The text
    /// parser adds most weighted terms this way. (That `add` would also add `±0.0` to the bias,
    /// which changes no value the bias can hold: it starts at `+0.0`, and a sum is `-0.0` only
    /// when both operands are.)
    pub fn add_term(&mut self, w: f64, e: Expr, negative: bool) {
        let s = if negative { -1.0 } else { 1.0 };
        self.terms.push((s * w, e));
    }

    /// The canonical expression of the sum.
    pub fn finish(self) -> Expr {
        normalize(self.terms, self.bias)
    }
}

/// Whether the constants a constructor may have folded into `e`'s top node are finite.
fn folded_constants_finite(e: &Expr) -> bool {
    match e {
        Expr::Const(c) => c.is_finite(),
        Expr::Linear { terms, bias } => {
            bias.is_finite() && terms.iter().all(|(w, _)| w.is_finite())
        }
        _ => true,
    }
}

/// Drops zero weights, turns an empty sum into its bias and `1*e + 0` into `e`.
fn normalize(mut terms: Vec<(f64, Expr)>, bias: f64) -> Expr {
    terms.retain(|(w, _)| *w != 0.0);
    if terms.is_empty() {
        return Expr::Const(bias);
    }
    if terms.len() == 1 && terms[0].0 == 1.0 && bias == 0.0 {
        return terms.pop().map(|(_, e)| e).unwrap_or(Expr::Const(bias));
    }
    Expr::Linear { terms, bias }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec;

    fn lin(terms: Vec<(f64, Expr)>, bias: f64) -> Expr {
        Expr::Linear { terms, bias }
    }

    #[test]
    fn nested_linear_combinations_merge() {
        // 2*(3*x0 + 1) == 6*x0 + 2
        let inner = lin(vec![(3.0, Expr::Var(0))], 1.0);
        assert_eq!(inner.scaled(2.0), lin(vec![(6.0, Expr::Var(0))], 2.0));
        let nested = lin(vec![(2.0, lin(vec![(3.0, Expr::Var(0))], 1.0))], 0.0);
        assert_eq!(nested.canonical(), lin(vec![(6.0, Expr::Var(0))], 2.0));
    }

    #[test]
    fn scales_into_one_term_says_what_scaled_builds() {
        let exprs = [
            Expr::Const(2.0),
            Expr::Var(1),
            lin(vec![(3.0, Expr::Var(0))], 1.0),
            Expr::Call(Op::Sin, vec![Expr::Var(0)]),
            Expr::Product(Box::new(Expr::Var(0)), Box::new(Expr::Var(1))),
        ];
        for e in exprs {
            for w in [0.0, 1.0, -1.0, 0.5, -2.5] {
                let one_term = lin(vec![(w, e.clone())], 0.0);
                assert_eq!(
                    e.scales_into_one_term(w),
                    e.clone().scaled(w) == one_term,
                    "{e:?} {w}"
                );
            }
        }
    }

    #[test]
    fn trivial_combinations_collapse() {
        assert_eq!(
            lin(vec![(1.0, Expr::Var(3))], 0.0).canonical(),
            Expr::Var(3)
        );
        assert_eq!(lin(vec![], 2.5).canonical(), Expr::Const(2.5));
        assert_eq!(
            lin(vec![(0.0, Expr::Var(1))], 0.5).canonical(),
            Expr::Const(0.5)
        );
        assert_eq!(Expr::Var(0).negated().negated(), Expr::Var(0));
    }

    #[test]
    fn constant_factors_become_weights_but_divisors_stay_exact() {
        let p = Expr::times(Expr::Var(0), Expr::Const(2.0));
        assert_eq!(p, lin(vec![(2.0, Expr::Var(0))], 0.0));
        let q = Expr::over(Expr::Var(0), Expr::Const(3.0));
        assert!(matches!(q, Expr::Quotient(..)));
        assert_eq!(
            Expr::over(Expr::Const(1.0), Expr::Const(4.0)),
            Expr::Const(0.25)
        );
    }

    #[test]
    fn canonical_trees_are_fixed_points() {
        let e = lin(
            vec![
                (0.83, Expr::Var(2)),
                (
                    -1.0,
                    Expr::Call(Op::Sin, vec![lin(vec![(0.4, Expr::Var(3))], -0.1)]),
                ),
                (
                    1.0,
                    Expr::Product(Box::new(Expr::Var(0)), Box::new(Expr::Var(1))),
                ),
            ],
            -0.5,
        );
        assert!(e.is_canonical());
        assert_eq!(e.canonical(), e);
        let not = Expr::Product(Box::new(Expr::Const(2.0)), Box::new(Expr::Var(0)));
        assert!(!not.is_canonical());
        assert!(not.canonical().is_canonical());
    }
}
