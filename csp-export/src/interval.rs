//! Interval arithmetic over expression trees, with the runtime's operator semantics.
//!
//! Given a box of observation values (one interval per variable), [`eval`] bounds every value a
//! sub-expression can take on the box. The simplifier uses it to prove that a regularized
//! operator behaves exactly like the plain one there: `mul`'s factors never leave
//! `[-MUL_CLAMP, MUL_CLAMP]`, `div`'s denominator never drops below `DIV_MIN_DENOMINATOR`,
//! `exp`'s exponent stays in `[EXP_MIN, EXP_MAX]`, `log`'s argument above `LOG_MIN` (the
//! constants of `csp_runtime::ops`). The printers use it to spell such operators as plain
//! math.
//!
//! Soundness over speed: IEEE arithmetic rounds to nearest, not outwards, so every computed
//! bound is widened by a few ulps ([`widen`]), and any endpoint that comes out NaN (`0 * inf`,
//! `inf - inf`) makes the whole interval the real line. A bound here may be loose, never wrong;
//! the tests check that on random points against `Op::apply`.

use csp_runtime::Expr;
use csp_runtime::Op;
use csp_runtime::ops::{self, DIV_MIN_DENOMINATOR, EXP_MAX, EXP_MIN, LOG_MIN, MUL_CLAMP};
use std::f64::consts::{FRAC_PI_2, TAU};

/// The closed interval `[lo, hi]` (endpoints may be infinite; never NaN).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    pub lo: f64,
    pub hi: f64,
}

/// Relative slack added to every computed endpoint, to cover rounding.
const SLACK: f64 = 1e-12;

impl Interval {
    /// The real line.
    pub const ALL: Interval = Interval {
        lo: f64::NEG_INFINITY,
        hi: f64::INFINITY,
    };

    /// `[lo, hi]`; a NaN endpoint or `lo > hi` gives the real line.
    pub fn new(lo: f64, hi: f64) -> Interval {
        if lo.is_nan() || hi.is_nan() || lo > hi {
            Interval::ALL
        } else {
            Interval { lo, hi }
        }
    }

    /// The single value `v`.
    pub fn point(v: f64) -> Interval {
        Interval::new(v, v)
    }

    /// Whether every value of `self` lies in `[lo, hi]`.
    pub fn within(self, lo: f64, hi: f64) -> bool {
        self.lo >= lo && self.hi <= hi
    }

    /// The smallest interval holding both.
    pub fn hull(self, other: Interval) -> Interval {
        Interval::new(self.lo.min(other.lo), self.hi.max(other.hi))
    }

    fn clamp(self, lo: f64, hi: f64) -> Interval {
        Interval::new(self.lo.clamp(lo, hi), self.hi.clamp(lo, hi))
    }

    fn add(self, other: Interval) -> Interval {
        Interval::new(self.lo + other.lo, self.hi + other.hi)
    }

    fn scale(self, w: f64) -> Interval {
        if w == 0.0 {
            Interval::point(0.0)
        } else if w > 0.0 {
            Interval::new(w * self.lo, w * self.hi)
        } else {
            Interval::new(w * self.hi, w * self.lo)
        }
    }

    fn mul(self, other: Interval) -> Interval {
        corners(self, other, |a, b| a * b)
    }

    /// `self / other` where `other` does not contain zero.
    fn div_nonzero(self, other: Interval) -> Interval {
        corners(self, other, |a, b| a / b)
    }
}

/// The hull of `f` at the four corners (valid for `*` and for `/` by a sign-definite interval).
fn corners(a: Interval, b: Interval, f: impl Fn(f64, f64) -> f64) -> Interval {
    let vals = [f(a.lo, b.lo), f(a.lo, b.hi), f(a.hi, b.lo), f(a.hi, b.hi)];
    if vals.iter().any(|v| v.is_nan()) {
        return Interval::ALL;
    }
    let lo = vals.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Interval::new(lo, hi)
}

/// `i` widened outwards by `SLACK` relative (and a tiny absolute amount), to cover rounding.
pub fn widen(i: Interval) -> Interval {
    // Infinite endpoints stay as they are (inf - inf would be NaN).
    let pad = |v: f64| {
        if v.is_finite() {
            SLACK * v.abs().max(1e-300)
        } else {
            0.0
        }
    };
    Interval::new(i.lo - pad(i.lo), i.hi + pad(i.hi))
}

/// The range of `sin` over `x`.
fn sin_range(x: Interval) -> Interval {
    if !(x.lo.is_finite() && x.hi.is_finite()) || x.hi - x.lo >= TAU {
        return Interval::new(-1.0, 1.0);
    }
    let (a, b) = (x.lo.sin(), x.hi.sin());
    let (mut lo, mut hi) = (a.min(b), a.max(b));
    // Is there a maximum pi/2 + 2k pi, or a minimum -pi/2 + 2k pi, inside?
    let hits = |peak: f64| {
        let k = ((x.lo - peak) / TAU).ceil();
        peak + k * TAU <= x.hi
    };
    if hits(FRAC_PI_2) {
        hi = 1.0;
    }
    if hits(-FRAC_PI_2) {
        lo = -1.0;
    }
    // op_range widens the result: sin of a rounded endpoint can be an ulp off.
    Interval::new(lo, hi)
}

/// The range of operator `op` (regularized, as `csp_runtime::ops` defines it) over `args`.
pub fn op_range(op: Op, args: &[Interval]) -> Interval {
    let out = match op {
        Op::Mul => {
            let c = MUL_CLAMP;
            args[0].clamp(-c, c).mul(args[1].clamp(-c, c))
        }
        Op::Div => {
            let (a, b) = (args[0], args[1]);
            if b.lo >= DIV_MIN_DENOMINATOR {
                a.div_nonzero(b)
            } else if b.hi < DIV_MIN_DENOMINATOR {
                Interval::point(0.0)
            } else {
                a.div_nonzero(Interval::new(DIV_MIN_DENOMINATOR, b.hi))
                    .hull(Interval::point(0.0))
            }
        }
        Op::Sin => sin_range(args[0]),
        Op::Cos => sin_range(args[0].add(Interval::point(FRAC_PI_2))),
        Op::Exp => {
            let e = args[0].clamp(EXP_MIN, EXP_MAX);
            Interval::new(e.lo.exp(), e.hi.exp())
        }
        Op::Log => {
            let l = args[0].clamp(LOG_MIN, f64::INFINITY);
            Interval::new(l.lo.ln(), l.hi.ln())
        }
        Op::Id => args[0],
        Op::Cond => {
            // A convex combination of b and c (the weight sigmoid(a) lies in [0, 1]).
            let s = Interval::new(ops::sigmoid(args[0].lo), ops::sigmoid(args[0].hi));
            let one_minus = Interval::new(1.0 - s.hi, 1.0 - s.lo);
            let blend = s.mul(args[1]).add(one_minus.mul(args[2]));
            let hull = args[1].hull(args[2]);
            Interval::new(blend.lo.max(hull.lo), blend.hi.min(hull.hi))
        }
    };
    let out = widen(out);
    match op {
        Op::Sin | Op::Cos => out.clamp(-1.0, 1.0),
        _ => out,
    }
}

/// Bounds `expr` over the box `domain` (`domain[i]` holds variable `x{i}`).
///
/// # Panics
/// If `expr` reads a variable outside `domain`.
pub fn eval(expr: &Expr, domain: &[Interval]) -> Interval {
    match expr {
        Expr::Const(c) => Interval::point(*c),
        Expr::Var(i) => domain[*i],
        Expr::Linear { terms, bias } => {
            let sum = terms.iter().fold(Interval::point(*bias), |acc, (w, e)| {
                acc.add(eval(e, domain).scale(*w))
            });
            widen(sum)
        }
        Expr::Call(op, args) => {
            let a: Vec<Interval> = args.iter().map(|e| eval(e, domain)).collect();
            op_range(*op, &a)
        }
        Expr::Product(a, b) => widen(eval(a, domain).mul(eval(b, domain))),
        Expr::Quotient(a, b) => {
            let (a, b) = (eval(a, domain), eval(b, domain));
            if b.lo > 0.0 || b.hi < 0.0 {
                widen(a.div_nonzero(b))
            } else {
                Interval::ALL
            }
        }
    }
}

/// Whether `op`'s clamp or guard can bind for arguments in `args`: `false` means the
/// regularized operator equals the plain one (`*`, `/`, `exp`, `ln`, ...) on this range.
pub fn guard_may_bind(op: Op, args: &[Interval]) -> bool {
    match op {
        Op::Mul => {
            !(args[0].within(-MUL_CLAMP, MUL_CLAMP) && args[1].within(-MUL_CLAMP, MUL_CLAMP))
        }
        Op::Div => args[1].lo < DIV_MIN_DENOMINATOR,
        Op::Exp => !args[0].within(EXP_MIN, EXP_MAX),
        Op::Log => args[0].lo < LOG_MIN,
        Op::Sin | Op::Cos | Op::Id | Op::Cond => false,
    }
}

/// Whether `x` lies in `i` (a NaN value is never claimed to be bounded).
#[cfg(test)]
fn contains(i: Interval, x: f64) -> bool {
    i.lo <= x && x <= i.hi
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_interval(rng: &mut ChaCha8Rng, scale: f64) -> Interval {
        let a = rng.random_range(-scale..scale);
        let b = a + rng.random_range(0.0..scale);
        Interval::new(a, b)
    }

    #[test]
    fn every_operator_range_contains_its_values() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for op in Op::ALL {
            for scale in [0.05, 1.0, 20.0, 300.0] {
                for _ in 0..500 {
                    let args: Vec<Interval> = (0..op.arity())
                        .map(|_| random_interval(&mut rng, scale))
                        .collect();
                    let range = op_range(op, &args);
                    for _ in 0..20 {
                        let x: Vec<f64> = args
                            .iter()
                            .map(|i| {
                                if i.lo == i.hi {
                                    i.lo
                                } else {
                                    rng.random_range(i.lo..=i.hi)
                                }
                            })
                            .collect();
                        let v = op.apply(&x);
                        assert!(
                            contains(range, v),
                            "{op} {args:?} at {x:?} = {v} not in {range:?}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn sine_range_finds_interior_extremes() {
        let r = sin_range(Interval::new(1.0, 2.0));
        assert_eq!(r.hi, 1.0);
        assert!((r.lo - 1.0f64.sin()).abs() < 1e-15);
        let r = sin_range(Interval::new(4.0, 5.0));
        assert_eq!(r.lo, -1.0);
        assert_eq!(sin_range(Interval::new(0.0, 7.0)), Interval::new(-1.0, 1.0));
        let c = op_range(Op::Cos, &[Interval::new(-0.1, 0.1)]);
        assert!(c.hi >= 1.0 && c.lo > 0.99 && c.lo < 0.9951);
    }

    #[test]
    fn expression_bounds_hold_on_random_trees() {
        // 0.5*mul(x0, x1) + div(sin(x0), x1 + 1) + exp(2*x0) - log(x1)
        let e = Expr::Linear {
            terms: vec![
                (0.5, Expr::Call(Op::Mul, vec![Expr::Var(0), Expr::Var(1)])),
                (
                    1.0,
                    Expr::Call(
                        Op::Div,
                        vec![
                            Expr::Call(Op::Sin, vec![Expr::Var(0)]),
                            Expr::Linear {
                                terms: vec![(1.0, Expr::Var(1))],
                                bias: 1.0,
                            },
                        ],
                    ),
                ),
                (
                    1.0,
                    Expr::Call(
                        Op::Exp,
                        vec![Expr::Linear {
                            terms: vec![(2.0, Expr::Var(0))],
                            bias: 0.0,
                        }],
                    ),
                ),
                (-1.0, Expr::Call(Op::Log, vec![Expr::Var(1)])),
                (
                    1.0,
                    Expr::Quotient(Box::new(Expr::Var(0)), Box::new(Expr::Const(3.0))),
                ),
            ],
            bias: 0.25,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for _ in 0..200 {
            let dom = [
                random_interval(&mut rng, 3.0),
                random_interval(&mut rng, 3.0),
            ];
            let range = eval(&e, &dom);
            for _ in 0..50 {
                let s = [
                    rng.random_range(dom[0].lo..=dom[0].hi),
                    rng.random_range(dom[1].lo..=dom[1].hi),
                ];
                let v: f64 = e.eval(&s);
                assert!(contains(range, v), "{v} not in {range:?} over {dom:?}");
            }
        }
    }

    #[test]
    fn infinities_give_the_real_line_not_nan() {
        let all = Interval::ALL;
        let z = Interval::point(0.0);
        assert_eq!(
            eval(
                &Expr::Product(Box::new(Expr::Var(0)), Box::new(Expr::Var(1))),
                &[all, z]
            ),
            Interval::ALL
        );
        let m = op_range(Op::Mul, &[all, Interval::new(0.0, 2.0)]);
        assert!(m.within(-200.0 - 1e-6, 200.0 + 1e-6));
        assert!(!guard_may_bind(Op::Div, &[all, Interval::new(0.5, 1.0)]));
        assert!(guard_may_bind(Op::Mul, &[all, z]));
        assert!(!guard_may_bind(Op::Exp, &[Interval::new(-3.0, 3.0)]));
    }

    #[test]
    fn widening_never_shrinks() {
        for v in [0.0, 1.0, -3.5, 1e300, -1e-300] {
            let w = widen(Interval::point(v));
            assert!(w.lo <= v && v <= w.hi);
        }
    }
}
