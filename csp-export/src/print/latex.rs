//! LaTeX: one `equation` per action dimension, as a mathematician would write it.
//!
//! Observations use the family's LaTeX names (`x`, `\dot{x}`, `\theta`, ...) or `s_{i}`;
//! coefficients are juxtaposed (`0.83 x`), exact products use `\cdot`, exact quotients
//! `\frac`, brackets are `\left( \right)`, numbers with an exponent are written
//! `1.5 \cdot 10^{-7}`. `exp` and `log` whose clamp cannot bind on the domain are `\exp` and
//! `\ln`; operators whose guard may bind keep their identity as named operators
//! (`\operatorname{mul}`, `\operatorname{div}`, `\operatorname{cexp}`, `\operatorname{clog}`,
//! `\operatorname{cond}`), explained in a comment line above the equations.

use super::{
    Document, Precedence, PrecedenceTable, join_signed, operand, parenthesize, precedence,
};
use crate::interval;
use csp_runtime::ops::{DIV_MIN_DENOMINATOR, EXP_MAX, EXP_MIN, LOG_MIN, MUL_CLAMP};
use csp_runtime::{Expr, Op};
use std::fmt::Write;

/// Precedences in LaTeX: `\frac` is an atom, `1.5 \cdot 10^{-7}` a product.
const LATEX: PrecedenceTable = PrecedenceTable {
    quotient: Precedence::Atom,
    scientific: Precedence::Product,
    zero_bias: false,
};

/// What each guarded spelling (`op.info().latex.1`) means, for the legend, with the
/// operators' constants.
fn legend(op: Op) -> String {
    let n = super::shortest;
    let g = op.info().latex.1;
    match op {
        Op::Mul => {
            let clip = |v| {
                format!(
                    r"\operatorname{{clip}}({v},{},{})",
                    n(-MUL_CLAMP),
                    n(MUL_CLAMP)
                )
            };
            format!(r"{g}(a,b) = {}\,{}", clip("a"), clip("b"))
        }
        Op::Div => format!(
            r"{g}(a,b) = a/b if b \ge {}, else 0",
            n(DIV_MIN_DENOMINATOR)
        ),
        Op::Exp => format!(
            r"{g}(a) = \exp(\operatorname{{clip}}(a,{},{}))",
            n(EXP_MIN),
            n(EXP_MAX)
        ),
        Op::Log => format!(r"{g}(a) = \ln(\max(a,{}))", n(LOG_MIN)),
        Op::Cond => format!(r"{g}(a,b,c) = \sigma(a)\,b + (1-\sigma(a))\,c"),
        Op::Sin | Op::Cos | Op::Id => String::new(),
    }
}

struct Printer<'a> {
    names: Vec<String>,
    domain: &'a [interval::Interval],
}

/// A LaTeX number: `0.83`, `-2`, `1.5 \cdot 10^{-7}`.
fn number(v: f64) -> String {
    let s = super::shortest(v);
    match s.split_once('e') {
        Some(("1", e)) => format!("10^{{{e}}}"),
        Some(("-1", e)) => format!("-10^{{{e}}}"),
        Some((m, e)) => format!(r"{m} \cdot 10^{{{e}}}"),
        None => s,
    }
}

impl Printer<'_> {
    /// Whether `op`'s guard may bind for these arguments on the domain.
    fn guarded(&self, op: Op, args: &[Expr]) -> bool {
        if !op.is_regularized() {
            return false;
        }
        let fits = args
            .iter()
            .all(|a| a.max_var().is_none_or(|v| v < self.domain.len()));
        if !fits {
            return true;
        }
        let ranges: Vec<interval::Interval> = args
            .iter()
            .map(|a| interval::eval(a, self.domain))
            .collect();
        interval::guard_may_bind(op, &ranges)
    }

    fn operand(&self, e: &Expr, need: Precedence) -> String {
        let (s, p) = self.print(e);
        parenthesize(s, p, need, r"\left(", r"\right)")
    }

    fn print(&self, e: &Expr) -> (String, Precedence) {
        let prec = precedence(e, LATEX);
        let s = match e {
            Expr::Const(c) => number(*c),
            Expr::Var(i) => self.names[*i].clone(),
            Expr::Call(op, args) => {
                let (plain, guarded) = op.info().latex;
                let name = if self.guarded(*op, args) {
                    guarded
                } else {
                    plain
                };
                let args: Vec<String> = args.iter().map(|a| self.print(a).0).collect();
                format!(r"{name}\left({}\right)", args.join(", "))
            }
            Expr::Product(a, b) => format!(
                r"{} \cdot {}",
                self.operand(a, operand(Precedence::Product, false)),
                self.operand(b, operand(Precedence::Product, true))
            ),
            Expr::Quotient(a, b) => {
                format!(r"\frac{{{}}}{{{}}}", self.print(a).0, self.print(b).0)
            }
            Expr::Linear { terms, bias } => self.linear(terms, *bias),
        };
        (s, prec)
    }

    /// One item of a sum: its sign and magnitude.
    fn term(&self, w: f64, e: &Expr) -> (bool, String) {
        if w.abs() == 1.0 {
            return (w < 0.0, self.operand(e, operand(Precedence::Sum, true)));
        }
        let (s, p) = self.print(e);
        // Juxtaposition needs a factor that does not start with a sign or a digit.
        let body = if p < Precedence::Product || p == Precedence::Unary {
            format!(r"\left({s}\right)")
        } else {
            s
        };
        let coef = number(w.abs());
        let starts_with_digit = body.starts_with(|c: char| c.is_ascii_digit() || c == '.');
        let sep = if starts_with_digit || coef.contains(r"\cdot") && p == Precedence::Product {
            r" \cdot "
        } else {
            " "
        };
        (w < 0.0, format!("{coef}{sep}{body}"))
    }

    fn linear(&self, terms: &[(f64, Expr)], bias: f64) -> String {
        let mut items: Vec<(bool, String)> = terms.iter().map(|(w, e)| self.term(*w, e)).collect();
        if bias != 0.0 || terms.is_empty() {
            items.push((bias < 0.0, number(bias.abs())));
        }
        join_signed(items)
    }
}

/// Whether `name` is safe to paste into math mode: balanced braces, no `%`, `$`, `#`, `&`.
fn valid_latex_name(name: &str) -> bool {
    let mut depth = 0i32;
    for c in name.chars() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            '%' | '$' | '#' | '&' | '\n' => return false,
            _ => {}
        }
        if depth < 0 {
            return false;
        }
    }
    depth == 0 && !name.trim().is_empty()
}

/// The LaTeX names of the observations: the family's, else `s_{i}`.
fn names(latex_names: &[String], n: usize) -> Vec<String> {
    let given = super::variable_names(latex_names, n, valid_latex_name);
    if given == latex_names {
        given
    } else {
        (0..n).map(|i| format!("s_{{{i}}}")).collect()
    }
}

/// The right-hand side `f_i(s)` of action `i` (no `tanh`), for tests and reuse.
pub fn formula(
    e: &Expr,
    latex_names: &[String],
    n: usize,
    domain: &[interval::Interval],
) -> String {
    let p = Printer {
        names: names(latex_names, n),
        domain,
    };
    p.print(e).0
}

/// The whole LaTeX output: comment lines with the facts and the legend, then one
/// `equation` environment per action dimension.
pub fn print(doc: &Document<'_>, latex_names: &[String]) -> String {
    let policy = doc.policy;
    let n = policy.obs_dim();
    let p = Printer {
        names: names(latex_names, n),
        domain: &doc.domain,
    };
    let mut out = String::new();
    let _ = writeln!(out, "% Closed-form CSP policy: {}.", one_line(&doc.title));
    for fact in &doc.facts {
        let _ = writeln!(out, "% {}", one_line(fact));
    }
    let mut used = Vec::new();
    for e in &policy.actions {
        collect_guarded(&p, e, &mut used);
    }
    used.sort();
    used.dedup();
    for op in used {
        let _ = writeln!(out, "% {}", legend(op));
    }
    for (i, e) in policy.actions.iter().enumerate() {
        let (lo, hi) = (policy.meta.action_low[i], policy.meta.action_high[i]);
        let f = p.print(e).0;
        let tanh = format!(r"\tanh\left({f}\right)");
        let rhs = if lo == -1.0 && hi == 1.0 {
            tanh
        } else {
            format!(
                r"{} + \frac{{{}}}{{2}} \left({tanh} + 1\right)",
                number(lo),
                number(hi - lo)
            )
        };
        let _ = writeln!(out, r"\begin{{equation}}");
        let _ = writeln!(out, "  a_{{{i}}} = {rhs}");
        let _ = writeln!(out, r"\end{{equation}}");
    }
    out
}

/// Comments must stay on one line: a `%` comment ends at the newline.
fn one_line(s: &str) -> String {
    s.replace(['\n', '\r'], " ")
}

fn collect_guarded(p: &Printer<'_>, e: &Expr, out: &mut Vec<Op>) {
    if let Expr::Call(op, args) = e
        && (p.guarded(*op, args) || *op == Op::Cond)
    {
        out.push(*op);
    }
    for c in e.children() {
        collect_guarded(p, c, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_legend_states_the_operators_constants() {
        assert_eq!(
            legend(Op::Mul),
            r"\operatorname{mul}(a,b) = \operatorname{clip}(a,-100,100)\,\operatorname{clip}(b,-100,100)"
        );
        assert_eq!(
            legend(Op::Div),
            r"\operatorname{div}(a,b) = a/b if b \ge 0.01, else 0"
        );
        assert_eq!(
            legend(Op::Exp),
            r"\operatorname{cexp}(a) = \exp(\operatorname{clip}(a,-10,4))"
        );
        assert_eq!(
            legend(Op::Log),
            r"\operatorname{clog}(a) = \ln(\max(a,0.001))"
        );
    }
    use crate::interval::Interval;

    fn cartpole_names() -> Vec<String> {
        ["x", r"\dot{x}", r"\theta", r"\dot{\theta}"]
            .iter()
            .map(|s| s.to_string())
            .collect()
    }

    #[test]
    fn formulas_read_like_mathematics() {
        let e = Expr::Linear {
            terms: vec![
                (0.83, Expr::Var(0)),
                (
                    -1.2,
                    Expr::Call(
                        Op::Sin,
                        vec![Expr::Linear {
                            terms: vec![(0.4, Expr::Var(2))],
                            bias: -0.1,
                        }],
                    ),
                ),
                (
                    2.5e-7,
                    Expr::Quotient(Box::new(Expr::Var(1)), Box::new(Expr::Var(3))),
                ),
                (
                    1.0,
                    Expr::Product(Box::new(Expr::Var(1)), Box::new(Expr::Var(3))),
                ),
            ],
            bias: 0.5,
        };
        let dom = vec![Interval::new(-1.0, 1.0); 4];
        assert_eq!(
            formula(&e, &cartpole_names(), 4, &dom),
            r"0.83 x - 1.2 \sin\left(0.4 \theta - 0.1\right) + 2.5 \cdot 10^{-7} \frac{\dot{x}}{\dot{\theta}} + \dot{x} \cdot \dot{\theta} + 0.5"
        );
    }

    #[test]
    fn exp_and_log_are_plain_only_where_their_clamps_cannot_bind() {
        let e = Expr::Linear {
            terms: vec![
                (1.0, Expr::Call(Op::Exp, vec![Expr::Var(0)])),
                (1.0, Expr::Call(Op::Log, vec![Expr::Var(0)])),
            ],
            bias: 0.0,
        };
        let inside = [Interval::new(0.5, 1.0)];
        assert_eq!(
            formula(&e, &[], 1, &inside),
            r"\exp\left(s_{0}\right) + \ln\left(s_{0}\right)"
        );
        let wide = [Interval::new(-20.0, 1.0)];
        assert_eq!(
            formula(&e, &[], 1, &wide),
            r"\operatorname{cexp}\left(s_{0}\right) + \operatorname{clog}\left(s_{0}\right)"
        );
    }

    #[test]
    fn coefficients_of_sums_and_negations_get_brackets() {
        let sum = Expr::Linear {
            terms: vec![(1.0, Expr::Var(0)), (1.0, Expr::Var(1))],
            bias: 0.0,
        };
        let neg = Expr::Linear {
            terms: vec![(-1.0, Expr::Var(0))],
            bias: 0.0,
        };
        let e = Expr::Linear {
            terms: vec![(2.0, sum), (3.0, neg)],
            bias: 0.0,
        };
        assert_eq!(
            formula(&e, &[], 2, &[]),
            r"2 \left(s_{0} + s_{1}\right) + 3 \left(-s_{0}\right)"
        );
        assert_eq!(number(1e-7), "10^{-7}");
        assert_eq!(number(-3e9), r"-3 \cdot 10^{9}");
    }
}
