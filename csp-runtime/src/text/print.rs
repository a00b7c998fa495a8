//! The text printer: the inverse of the parser on canonical trees.
//!
//! One precedence table ([`Precedence`], [`precedence`]), shared with csp-export's printers
//! (each target's differences in a [`PrecedenceTable`]), decides every parenthesis: a child is
//! wrapped when its printed form binds more loosely than its position requires. The positions
//! are chosen so that the parser rebuilds the same tree: the right operand of `*` and `/` is
//! wrapped unless it is an atom (`a*(b*c)`), and the expression of a weighted term too
//! (`0.5*(x0*x1)`, since `0.5*x0*x1` would read as the product `(0.5*x0)*x1`). Numbers have one
//! format too ([`format_number`]), for every printer.

use crate::expr::Expr;
use crate::policy::{FORMAT_VERSION, Policy};
use alloc::string::String;
use core::fmt::Write;

/// How tightly a printed expression binds, loosest first. One table for every printer: this
/// module's text format and csp-export's Rust, C, text and LaTeX targets; what differs between
/// targets is a [`PrecedenceTable`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Precedence {
    /// `a + b`, `a - b`
    Sum,
    /// `a * b`, `a / b`, `w*e`
    Product,
    /// A leading minus: `-e`, `-0.5*x`, negative numbers
    Unary,
    /// `a^b` (LaTeX's `10^{-5}`)
    Power,
    /// Variables, non-negative numbers, calls, anything bracketed
    Atom,
}

/// The target-dependent entries of the precedence table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PrecedenceTable {
    /// How an exact quotient binds: `Product` for `a / b`, `Atom` for `\frac{a}{b}`.
    pub quotient: Precedence,
    /// How a number written with an exponent binds: `Atom` for `1e-5`, `Product` for
    /// `1 \cdot 10^{-5}`.
    pub scientific: Precedence,
    /// Whether a zero bias is written where csp-runtime's compiled program adds it (see
    /// [`writes_bias`]), so that a sum has the program's sign of zero.
    pub zero_bias: bool,
}

/// Infix targets (this text format, Rust, C): `a / b` binds like `a * b`, `1e-5` is an atom,
/// a zero bias is left out.
pub const INFIX: PrecedenceTable = PrecedenceTable {
    quotient: Precedence::Product,
    scientific: Precedence::Atom,
    zero_bias: false,
};

/// The precedence of `e` as printed by a target with table `t`.
pub fn precedence(e: &Expr, t: PrecedenceTable) -> Precedence {
    let number = |c: f64| {
        if c.is_sign_negative() {
            Precedence::Unary
        } else if is_scientific(c) {
            t.scientific
        } else {
            Precedence::Atom
        }
    };
    match e {
        Expr::Const(c) => number(*c),
        Expr::Var(_) | Expr::Call(..) => Precedence::Atom,
        Expr::Linear { terms, bias } => match terms.as_slice() {
            [] => number(*bias),
            [(w, inner)] if !writes_bias(terms, *bias, t.zero_bias) => {
                if *w == 1.0 {
                    precedence(inner, t)
                } else if w.is_sign_negative() {
                    Precedence::Unary
                } else {
                    Precedence::Product
                }
            }
            _ => Precedence::Sum,
        },
        Expr::Product(..) => Precedence::Product,
        Expr::Quotient(..) => t.quotient,
    }
}

/// Whether the sum `bias + w_1 e_1 + ...` is printed with its bias: always where the bias is
/// nonzero or alone. A zero one only where the target asks for it (`zero_bias`), and then as
/// the compiled program adds it: in every sum but `0 + 1*e` of a non-constant `e`, which the
/// program reads as `e` itself (constant sums it folds with the tree evaluator, which adds
/// every bias).
pub fn writes_bias(terms: &[(f64, Expr)], bias: f64, zero_bias: bool) -> bool {
    if bias != 0.0 || terms.is_empty() {
        return true;
    }
    zero_bias && !matches!(terms, [(w, e)] if *w == 1.0 && e.max_var().is_some())
}

/// The weakest precedence an operand may have at a given position: the left operand of a
/// left-associative operator of precedence `p` may bind like `p`, the right one must bind
/// tighter (so `a - (b - c)` and `a / (b * c)` keep their brackets).
pub fn operand(p: Precedence, right: bool) -> Precedence {
    if !right {
        return p;
    }
    match p {
        Precedence::Sum => Precedence::Product,
        Precedence::Product => Precedence::Unary,
        Precedence::Unary => Precedence::Power,
        Precedence::Power | Precedence::Atom => Precedence::Atom,
    }
}

/// Whether [`format_number`] writes `v` with an exponent: finite, nonzero and outside
/// `[1e-4, 1e6)` in magnitude.
pub fn is_scientific(v: f64) -> bool {
    v != 0.0 && v.is_finite() && !(1e-4..1e6).contains(&v.abs())
}

/// Appends `x` in the shortest form that parses back to the same `f64`, the one number format
/// of every printer: plain in `[1e-4, 1e6)` and for zero (`0.5`, `12`, `-3.25`, integers
/// without a fraction), with an exponent outside ([`is_scientific`]: `1.5e-7`, `3e7`); `inf`,
/// `-inf` and `NaN` for the non-finite values (which only bounds may hold).
pub fn format_number(out: &mut String, x: f64) {
    let result = if x.is_nan() {
        out.write_str("NaN")
    } else if x.is_infinite() {
        out.write_str(if x > 0.0 { "inf" } else { "-inf" })
    } else if is_scientific(x) {
        write!(out, "{x:e}")
    } else {
        write!(out, "{x}")
    };
    // Writing into a String cannot fail.
    debug_assert!(result.is_ok());
}

/// [`format_number`] into a new string.
pub fn shortest(x: f64) -> String {
    let mut s = String::new();
    format_number(&mut s, x);
    s
}

/// Appends the text form of `e`.
pub fn write_expr(out: &mut String, e: &Expr) {
    match e {
        Expr::Const(c) => format_number(out, *c),
        Expr::Var(i) => push_fmt(out, format_args!("x{i}")),
        Expr::Call(op, args) => {
            out.push_str(op.name());
            out.push('(');
            for (k, a) in args.iter().enumerate() {
                if k > 0 {
                    out.push_str(", ");
                }
                write_expr(out, a);
            }
            out.push(')');
        }
        Expr::Product(a, b) => {
            write_at(out, a, Precedence::Product);
            out.push('*');
            write_at(out, b, Precedence::Atom);
        }
        Expr::Quotient(a, b) => {
            write_at(out, a, Precedence::Product);
            out.push('/');
            write_at(out, b, Precedence::Atom);
        }
        Expr::Linear { terms, bias } => {
            let Some(((w0, e0), rest)) = terms.split_first() else {
                format_number(out, *bias);
                return;
            };
            if *w0 == 1.0 {
                write_at(out, e0, Precedence::Product);
            } else if *w0 == -1.0 {
                out.push('-');
                write_at(out, e0, Precedence::Atom);
            } else {
                format_number(out, *w0);
                out.push('*');
                write_at(out, e0, Precedence::Atom);
            }
            for (w, e) in rest {
                out.push_str(if *w < 0.0 { " - " } else { " + " });
                let m = w.abs();
                if m == 1.0 {
                    write_at(out, e, Precedence::Product);
                } else {
                    format_number(out, m);
                    out.push('*');
                    write_at(out, e, Precedence::Atom);
                }
            }
            if *bias != 0.0 {
                out.push_str(if *bias < 0.0 { " - " } else { " + " });
                format_number(out, bias.abs());
            }
        }
    }
}

impl core::fmt::Display for Expr {
    /// The text form of the expression (as on the right of `aI = tanh(...)`).
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let mut s = String::new();
        write_expr(&mut s, self);
        f.write_str(&s)
    }
}

/// Writes `e`, in parentheses if it binds more loosely than `min`.
fn write_at(out: &mut String, e: &Expr, min: Precedence) {
    if precedence(e, INFIX) < min {
        out.push('(');
        write_expr(out, e);
        out.push(')');
    } else {
        write_expr(out, e);
    }
}

fn push_fmt(out: &mut String, args: core::fmt::Arguments<'_>) {
    let result = out.write_fmt(args);
    debug_assert!(result.is_ok());
}

/// Appends the whole policy in the text format (see [`super`]).
pub(crate) fn write_policy(out: &mut String, p: &Policy) {
    let m = &p.meta;
    push_fmt(out, format_args!("version: {FORMAT_VERSION}\n"));
    if let Some(family) = &m.family {
        push_fmt(out, format_args!("family: {family}\n"));
    }
    for (i, name) in m.obs_names.iter().enumerate() {
        push_fmt(out, format_args!("obs x{i}: {name} in ["));
        format_number(out, m.obs_low.get(i).copied().unwrap_or(f64::NEG_INFINITY));
        out.push_str(", ");
        format_number(out, m.obs_high.get(i).copied().unwrap_or(f64::INFINITY));
        out.push_str("]\n");
    }
    for i in 0..p.actions.len() {
        push_fmt(out, format_args!("action a{i}: in ["));
        format_number(out, m.action_low.get(i).copied().unwrap_or(-1.0));
        out.push_str(", ");
        format_number(out, m.action_high.get(i).copied().unwrap_or(1.0));
        out.push_str("]\n");
    }
    if let Some(z) = &m.z {
        out.push_str("z: [");
        for (k, v) in z.iter().enumerate() {
            if k > 0 {
                out.push_str(", ");
            }
            format_number(out, *v);
        }
        out.push_str("]\n");
    }
    for (name, v) in &m.task {
        push_fmt(out, format_args!("task {name}: "));
        format_number(out, *v);
        out.push('\n');
    }
    for (i, e) in p.actions.iter().enumerate() {
        push_fmt(out, format_args!("a{i} = tanh("));
        write_expr(out, e);
        out.push_str(")\n");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::Op;
    use alloc::boxed::Box;
    use alloc::vec;

    fn text(e: &Expr) -> String {
        let mut s = String::new();
        write_expr(&mut s, e);
        s
    }

    #[test]
    fn numbers_are_shortest_and_switch_to_exponents_at_the_extremes() {
        let f = shortest;
        assert_eq!(f(0.83), "0.83");
        assert_eq!(f(-3.0), "-3");
        assert_eq!(f(1e-7), "1e-7");
        assert_eq!(f(2.5e20), "2.5e20");
        assert_eq!(f(123456.0), "123456");
        // The switch points: plain from 1e-4 up to (not including) 1e6.
        assert_eq!(f(1e-4), "0.0001");
        assert_eq!(f(-9.5e-5), "-9.5e-5");
        assert_eq!(f(999999.5), "999999.5");
        assert_eq!(f(1e6), "1e6");
        assert_eq!(f(0.0), "0");
        assert_eq!(f(-0.0), "-0");
        assert_eq!(f(f64::NEG_INFINITY), "-inf");
        assert_eq!(f(0.1 + 0.2), "0.30000000000000004");
    }

    #[test]
    fn golden_formulas() {
        let sample = Expr::Linear {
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
            bias: 0.0,
        };
        assert_eq!(text(&sample), "0.83*x2 + 1.2*sin(0.4*x3 - 0.1)");
        let prod = Expr::Product(Box::new(Expr::Var(0)), Box::new(Expr::Var(1)));
        let weighted = Expr::Linear {
            terms: vec![(0.5, prod.clone()), (-1.0, prod.clone())],
            bias: -2.0,
        };
        assert_eq!(text(&weighted), "0.5*(x0*x1) - x0*x1 - 2");
        let nested = Expr::Quotient(
            Box::new(prod.clone()),
            Box::new(Expr::Product(
                Box::new(Expr::Var(2)),
                Box::new(Expr::Var(3)),
            )),
        );
        assert_eq!(text(&nested), "x0*x1/(x2*x3)");
        let neg = Expr::Linear {
            terms: vec![(-1.0, prod)],
            bias: 0.0,
        };
        assert_eq!(text(&neg), "-(x0*x1)");
        let cond = Expr::Call(
            Op::Cond,
            vec![Expr::Var(0), Expr::Const(-1.5), Expr::Const(2.0)],
        );
        assert_eq!(text(&cond), "cond(x0, -1.5, 2)");
        assert_eq!(alloc::format!("{cond}"), "cond(x0, -1.5, 2)");
    }
}
