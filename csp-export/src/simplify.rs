//! Simplification of a pruned formula, exact on the observation domain.
//!
//! Rewrites, applied bottom-up until nothing changes:
//! - constant folding: an operator of constants is evaluated with `Op::apply` (the runtime's
//!   semantics), a weighted constant moves into the bias;
//! - linear algebra: nested `Linear` terms are multiplied out into their parent (`x * 1`,
//!   `x + 0` and `1 * (a + b)` disappear with them), identical sub-expressions of one sum are
//!   merged into one term (`0.3 sin(u) + 0.2 sin(u)` -> `0.5 sin(u)`), zero terms dropped, a
//!   sum of one unit term is that term; observation terms are listed first, by index;
//! - guards, by interval arithmetic ([`crate::interval`]) over the domain box: `mul` whose
//!   factors stay in `[-100, 100]` becomes the exact product, `div` whose denominator stays at
//!   or above 0.01 the exact quotient (a product or quotient with a constant side becomes a
//!   linear term), `div` whose denominator stays below 0.01 is 0, a factor or exponent that is
//!   always past its clamp becomes the clamp value, `id(x)` is `x`, `cond(a, b, b)` is `b`.
//!
//! Every rewrite is an identity on the domain up to floating-point rounding (re-associated
//! sums, `w1 * (w2 * x)` computed as `(w1 * w2) * x`); verification measures the result
//! against the network. Outside the domain a replaced guard may differ: the domain is part of
//! the export's report.

use crate::interval::{self, Interval};
use csp_runtime::Expr;
use csp_runtime::Op;
use csp_runtime::ops::{DIV_MIN_DENOMINATOR, EXP_MAX, EXP_MIN, LOG_MIN, MUL_CLAMP};

/// Upper limit on simplification passes (each pass is bottom-up over the whole tree; the
/// rewrites only shrink the tree, so a handful is always enough).
const MAX_PASSES: usize = 32;

/// Simplifies `expr`, exactly (up to rounding) for observations in the box `domain`.
pub fn simplify(expr: &Expr, domain: &[Interval]) -> Expr {
    let mut current = expr.clone();
    for _ in 0..MAX_PASSES {
        let next = pass(&current, domain);
        if next == current {
            break;
        }
        current = next;
    }
    current
}

fn pass(e: &Expr, domain: &[Interval]) -> Expr {
    match e {
        Expr::Const(_) | Expr::Var(_) => e.clone(),
        Expr::Linear { terms, bias } => linear(
            terms.iter().map(|(w, t)| (*w, pass(t, domain))).collect(),
            *bias,
        ),
        Expr::Call(op, args) => call(*op, args.iter().map(|a| pass(a, domain)).collect(), domain),
        Expr::Product(a, b) => product(pass(a, domain), pass(b, domain)),
        Expr::Quotient(a, b) => quotient(pass(a, domain), pass(b, domain)),
    }
}

/// Sort key putting observation terms first (by index), other terms after, in order.
fn term_order(e: &Expr) -> (u8, usize) {
    match e {
        Expr::Var(i) => (0, *i),
        _ => (1, 0),
    }
}

/// `sum w_k e_k + bias`, flattened, merged and folded.
pub fn linear(terms: Vec<(f64, Expr)>, bias: f64) -> Expr {
    let mut b = bias;
    let mut out: Vec<(f64, Expr)> = Vec::with_capacity(terms.len());
    let push =
        |w: f64, e: Expr, out: &mut Vec<(f64, Expr)>| match out.iter_mut().find(|(_, x)| *x == e) {
            Some(t) => t.0 += w,
            None => out.push((w, e)),
        };
    for (w, e) in terms {
        if w == 0.0 {
            continue;
        }
        match e {
            Expr::Const(c) => b += w * c,
            Expr::Linear {
                terms: inner,
                bias: inner_bias,
            } => {
                b += w * inner_bias;
                for (w2, e2) in inner {
                    push(w * w2, e2, &mut out);
                }
            }
            other => push(w, other, &mut out),
        }
    }
    out.retain(|(w, _)| *w != 0.0);
    out.sort_by_key(|(_, e)| term_order(e));
    if out.is_empty() {
        return Expr::Const(b);
    }
    if out.len() == 1 && b == 0.0 && out[0].0 == 1.0 {
        return out.pop().expect("one term").1;
    }
    Expr::Linear {
        terms: out,
        bias: b,
    }
}

fn product(a: Expr, b: Expr) -> Expr {
    match (a, b) {
        (Expr::Const(x), Expr::Const(y)) => Expr::Const(x * y),
        (Expr::Const(c), e) | (e, Expr::Const(c)) => linear(vec![(c, e)], 0.0),
        (a, b) => Expr::Product(Box::new(a), Box::new(b)),
    }
}

fn quotient(a: Expr, b: Expr) -> Expr {
    match (a, b) {
        (Expr::Const(x), Expr::Const(y)) if (x / y).is_finite() => Expr::Const(x / y),
        (e, Expr::Const(c)) if c != 0.0 && (1.0 / c).is_finite() => linear(vec![(1.0 / c, e)], 0.0),
        (a, b) => Expr::Quotient(Box::new(a), Box::new(b)),
    }
}

/// A `mul` factor that is past its clamp everywhere on the domain is the clamp value.
fn pin_factor(e: Expr, range: Interval) -> Expr {
    if range.lo >= MUL_CLAMP {
        Expr::Const(MUL_CLAMP)
    } else if range.hi <= -MUL_CLAMP {
        Expr::Const(-MUL_CLAMP)
    } else {
        e
    }
}

fn call(op: Op, mut args: Vec<Expr>, domain: &[Interval]) -> Expr {
    let consts: Option<Vec<f64>> = args
        .iter()
        .map(|a| match a {
            Expr::Const(c) => Some(*c),
            _ => None,
        })
        .collect();
    if let Some(vals) = consts {
        return Expr::Const(op.apply(&vals));
    }
    let range = |e: &Expr| interval::eval(e, domain);
    match op {
        Op::Id => args.pop().expect("id has one argument"),
        Op::Mul => {
            let b = args.pop().expect("mul has two arguments");
            let a = args.pop().expect("mul has two arguments");
            if matches!(a, Expr::Const(c) if c == 0.0) || matches!(b, Expr::Const(c) if c == 0.0) {
                return Expr::Const(0.0);
            }
            let (ra, rb) = (range(&a), range(&b));
            let (a, b) = (pin_factor(a, ra), pin_factor(b, rb));
            if interval::guard_may_bind(Op::Mul, &[range(&a), range(&b)]) {
                Expr::Call(Op::Mul, vec![a, b])
            } else {
                product(a, b)
            }
        }
        Op::Div => {
            let b = args.pop().expect("div has two arguments");
            let a = args.pop().expect("div has two arguments");
            let rb = range(&b);
            if rb.hi < DIV_MIN_DENOMINATOR || matches!(a, Expr::Const(c) if c == 0.0) {
                Expr::Const(0.0)
            } else if rb.lo >= DIV_MIN_DENOMINATOR {
                quotient(a, b)
            } else {
                Expr::Call(Op::Div, vec![a, b])
            }
        }
        Op::Exp => {
            let r = range(&args[0]);
            if r.hi <= EXP_MIN {
                Expr::Const(op.apply(&[EXP_MIN]))
            } else if r.lo >= EXP_MAX {
                Expr::Const(op.apply(&[EXP_MAX]))
            } else {
                Expr::Call(op, args)
            }
        }
        Op::Log => {
            if range(&args[0]).hi <= LOG_MIN {
                Expr::Const(op.apply(&[LOG_MIN]))
            } else {
                Expr::Call(op, args)
            }
        }
        Op::Cond if args[1] == args[2] => args.swap_remove(1),
        Op::Sin | Op::Cos | Op::Cond => Expr::Call(op, args),
    }
}

/// Rounds every constant, weight and bias of `expr` to `digits` significant decimal digits
/// (for printing formulas people read; verification then checks the rounded formula).
pub fn round_to_digits(expr: &Expr, digits: usize) -> Expr {
    let r = |v: f64| round_value(v, digits);
    match expr {
        Expr::Const(c) => Expr::Const(r(*c)),
        Expr::Var(i) => Expr::Var(*i),
        Expr::Linear { terms, bias } => linear(
            terms
                .iter()
                .map(|(w, e)| (r(*w), round_to_digits(e, digits)))
                .collect(),
            r(*bias),
        ),
        Expr::Call(op, args) => Expr::Call(
            *op,
            args.iter().map(|a| round_to_digits(a, digits)).collect(),
        ),
        Expr::Product(a, b) => product(round_to_digits(a, digits), round_to_digits(b, digits)),
        Expr::Quotient(a, b) => quotient(round_to_digits(a, digits), round_to_digits(b, digits)),
    }
}

/// `v` rounded to `digits` (1..=17) significant decimal digits.
pub fn round_value(v: f64, digits: usize) -> f64 {
    if !v.is_finite() || v == 0.0 {
        return v;
    }
    let digits = digits.clamp(1, 17);
    format!("{:.*e}", digits - 1, v).parse().unwrap_or(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn var(i: usize) -> Expr {
        Expr::Var(i)
    }
    fn lin(terms: Vec<(f64, Expr)>, bias: f64) -> Expr {
        Expr::Linear { terms, bias }
    }
    fn call(op: Op, args: Vec<Expr>) -> Expr {
        Expr::Call(op, args)
    }
    fn unit_box(n: usize) -> Vec<Interval> {
        vec![Interval::new(-1.0, 1.0); n]
    }

    #[test]
    fn constants_fold_through_operators() {
        let e = lin(
            vec![(2.0, call(Op::Sin, vec![lin(vec![], 0.5)])), (1.0, var(0))],
            1.0,
        );
        let s = simplify(&e, &unit_box(1));
        assert_eq!(s, lin(vec![(1.0, var(0))], 1.0 + 2.0 * 0.5f64.sin()));
    }

    #[test]
    fn unit_weights_and_zero_biases_vanish() {
        let e = lin(
            vec![(1.0, call(Op::Sin, vec![lin(vec![(1.0, var(0))], 0.0)]))],
            0.0,
        );
        assert_eq!(simplify(&e, &unit_box(1)), call(Op::Sin, vec![var(0)]));
    }

    #[test]
    fn nested_sums_are_multiplied_out_and_like_terms_merged() {
        // 2 * (3 x0 + sin(x1) + 1) + 0.5 sin(x1) - 6 x0
        let s1 = call(Op::Sin, vec![var(1)]);
        let e = lin(
            vec![
                (2.0, lin(vec![(3.0, var(0)), (1.0, s1.clone())], 1.0)),
                (0.5, s1.clone()),
                (-6.0, var(0)),
            ],
            0.0,
        );
        assert_eq!(simplify(&e, &unit_box(2)), lin(vec![(2.5, s1)], 2.0));
    }

    #[test]
    fn mul_becomes_a_product_only_where_no_clamp_binds() {
        let m = call(Op::Mul, vec![var(0), lin(vec![(50.0, var(1))], 0.0)]);
        // x1 in [-1, 1]: 50 x1 stays inside [-100, 100].
        let s = simplify(&m, &unit_box(2));
        assert_eq!(
            s,
            Expr::Product(Box::new(var(0)), Box::new(lin(vec![(50.0, var(1))], 0.0)))
        );
        // x1 in [-3, 3]: 50 x1 can reach 150, the clamp may bind.
        let wide = vec![Interval::new(-1.0, 1.0), Interval::new(-3.0, 3.0)];
        assert_eq!(simplify(&m, &wide), m);
        // x1 in [3, 4]: the clamp always binds, the factor is 100.
        let high = vec![Interval::new(-1.0, 1.0), Interval::new(3.0, 4.0)];
        assert_eq!(simplify(&m, &high), lin(vec![(100.0, var(0))], 0.0));
    }

    #[test]
    fn div_guard_is_removed_or_decided_by_the_denominator_range() {
        let d = |den: Expr| call(Op::Div, vec![var(0), den]);
        let pos = lin(vec![(1.0, var(1))], 2.0); // x1 + 2 in [1, 3]
        assert_eq!(
            simplify(&d(pos.clone()), &unit_box(2)),
            Expr::Quotient(Box::new(var(0)), Box::new(pos))
        );
        let neg = lin(vec![(1.0, var(1))], -2.0); // in [-3, -1]: always 0
        assert_eq!(simplify(&d(neg), &unit_box(2)), Expr::Const(0.0));
        let mixed = d(var(1));
        assert_eq!(simplify(&mixed, &unit_box(2)), mixed);
        // A constant denominator is a linear term.
        assert_eq!(
            simplify(&d(Expr::Const(4.0)), &unit_box(1)),
            lin(vec![(0.25, var(0))], 0.0)
        );
    }

    #[test]
    fn saturated_exp_and_log_become_their_clamp_values() {
        let e = call(Op::Exp, vec![lin(vec![(1.0, var(0))], 10.0)]);
        assert_eq!(simplify(&e, &unit_box(1)), Expr::Const(4.0f64.exp()));
        let l = call(Op::Log, vec![lin(vec![(1.0, var(0))], -5.0)]);
        assert_eq!(simplify(&l, &unit_box(1)), Expr::Const(0.001f64.ln()));
        let inside = call(Op::Exp, vec![var(0)]);
        assert_eq!(simplify(&inside, &unit_box(1)), inside);
    }

    #[test]
    fn simplified_trees_evaluate_like_the_originals_on_the_domain() {
        let e = lin(
            vec![
                (
                    0.7,
                    call(
                        Op::Mul,
                        vec![
                            lin(vec![(1.0, var(0)), (0.0, var(1))], 0.0),
                            call(Op::Div, vec![var(1), lin(vec![(0.5, var(0))], 1.0)]),
                        ],
                    ),
                ),
                (
                    1.0,
                    call(
                        Op::Id,
                        vec![call(Op::Cos, vec![lin(vec![(1.0, var(1))], 0.0)])],
                    ),
                ),
                (0.3, call(Op::Cond, vec![var(0), var(1), var(1)])),
            ],
            0.1,
        );
        let s = simplify(&e, &unit_box(2));
        assert!(s.node_count() < e.node_count());
        for i in 0..=20 {
            for j in 0..=20 {
                let obs = [i as f64 / 10.0 - 1.0, j as f64 / 10.0 - 1.0];
                let (a, b): (f64, f64) = (e.eval(&obs), s.eval(&obs));
                assert!((a - b).abs() < 1e-12, "{obs:?}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn rounding_keeps_the_requested_significant_digits() {
        assert_eq!(round_value(0.8299999833106995, 6), 0.83);
        assert_eq!(round_value(-123456.789, 3), -123000.0);
        assert_eq!(round_value(1.44e-7, 1), 1e-7);
        let e = lin(vec![(0.99999994, var(0))], 0.0);
        assert_eq!(round_to_digits(&e, 6), var(0));
    }
}
