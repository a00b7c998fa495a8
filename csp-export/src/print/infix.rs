//! The infix printer shared by the Rust, C and text targets: `b + w * e - v * f`, calls as
//! `name(a, b)`.
//!
//! A target supplies a [`Spelling`] (variable names, number literals, function names, and
//! whether a sum starts with its bias). Grouping follows [`super::precedence`] and
//! [`super::parenthesize`]. With the bias first, the printed sum evaluates left to right in
//! exactly the order `Expr::eval` does (`((b + w1 e1) + w2 e2)`, `b - w e` being `b + (-w) e`
//! bit for bit), so a compiled Rust formula reproduces the runtime's numbers exactly.

use super::{INFIX, Precedence, PrecedenceTable, join_signed, operand, parenthesize, precedence};
use csp_runtime::{Expr, Op};

/// How one infix target writes the leaves and operators.
pub trait Spelling {
    /// Name of observation `i`.
    fn var(&self, i: usize) -> String;
    /// A number literal for `v` (finite; may be negative).
    fn number(&self, v: f64) -> String;
    /// The function applying `op`; `None` prints the argument alone (the identity).
    fn function(&self, op: Op) -> Option<String>;
    /// Whether a sum is written bias first (`b + w x`) or last (`w x + b`).
    fn bias_first(&self) -> bool;
    /// Whether a zero bias is written where csp-runtime's compiled program adds it
    /// ([`super::writes_bias`]), so that results keep the program's sign of zero.
    fn zero_bias(&self) -> bool {
        false
    }
}

/// The precedences of the target `sp`: csp-runtime's infix table, with its zero bias.
fn table(sp: &dyn Spelling) -> PrecedenceTable {
    PrecedenceTable {
        zero_bias: sp.zero_bias(),
        ..INFIX
    }
}

/// Prints `e`.
pub fn print(e: &Expr, sp: &dyn Spelling) -> String {
    print_prec(e, sp).0
}

fn operand_str(e: &Expr, sp: &dyn Spelling, need: Precedence) -> String {
    let (s, p) = print_prec(e, sp);
    parenthesize(s, p, need, "(", ")")
}

/// Prints `e` and returns how the printed form binds.
pub fn print_prec(e: &Expr, sp: &dyn Spelling) -> (String, Precedence) {
    let prec = precedence(e, table(sp));
    let s = match e {
        Expr::Const(c) => sp.number(*c),
        Expr::Var(i) => sp.var(*i),
        Expr::Call(op, args) => match sp.function(*op) {
            Some(name) => {
                let args: Vec<String> = args.iter().map(|a| print(a, sp)).collect();
                format!("{name}({})", args.join(", "))
            }
            None => format!("({})", print(&args[0], sp)),
        },
        Expr::Product(a, b) | Expr::Quotient(a, b) => {
            let sym = if matches!(e, Expr::Product(..)) {
                "*"
            } else {
                "/"
            };
            format!(
                "{} {sym} {}",
                operand_str(a, sp, operand(Precedence::Product, false)),
                operand_str(b, sp, operand(Precedence::Product, true)),
            )
        }
        Expr::Linear { terms, bias } => linear(terms, *bias, sp),
    };
    (s, prec)
}

/// One item of a sum: its sign and its magnitude as printed.
fn term(w: f64, e: &Expr, sp: &dyn Spelling) -> (bool, String) {
    let negative = w.is_sign_negative();
    let body = if w.abs() == 1.0 {
        operand_str(e, sp, operand(Precedence::Sum, true))
    } else {
        format!(
            "{} * {}",
            sp.number(w.abs()),
            operand_str(e, sp, operand(Precedence::Product, true))
        )
    };
    (negative, body)
}

fn linear(terms: &[(f64, Expr)], bias: f64, sp: &dyn Spelling) -> String {
    let mut items: Vec<(bool, String)> = terms.iter().map(|(w, e)| term(*w, e, sp)).collect();
    if super::writes_bias(terms, bias, sp.zero_bias()) {
        let b = (bias.is_sign_negative(), sp.number(bias.abs()));
        if sp.bias_first() {
            items.insert(0, b);
        } else {
            items.push(b);
        }
    }
    join_signed(items)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::print::shortest;

    struct Plain;
    impl Spelling for Plain {
        fn var(&self, i: usize) -> String {
            ["x", "v"][i].to_string()
        }
        fn number(&self, v: f64) -> String {
            shortest(v)
        }
        fn function(&self, op: Op) -> Option<String> {
            (op != Op::Id).then(|| op.name().to_string())
        }
        fn bias_first(&self) -> bool {
            false
        }
    }

    fn lin(terms: Vec<(f64, Expr)>, bias: f64) -> Expr {
        Expr::Linear { terms, bias }
    }

    #[test]
    fn sums_products_and_calls_print_with_minimal_brackets() {
        let e = lin(
            vec![
                (0.83, Expr::Var(0)),
                (
                    -1.2,
                    Expr::Call(Op::Sin, vec![lin(vec![(0.4, Expr::Var(1))], -0.1)]),
                ),
                (
                    1.0,
                    Expr::Product(Box::new(Expr::Var(0)), Box::new(Expr::Var(1))),
                ),
            ],
            0.5,
        );
        assert_eq!(
            print(&e, &Plain),
            "0.83 * x - 1.2 * sin(0.4 * v - 0.1) + x * v + 0.5"
        );
    }

    #[test]
    fn right_operands_keep_their_brackets() {
        let sum = lin(vec![(1.0, Expr::Var(0)), (1.0, Expr::Var(1))], 0.0);
        let neg = lin(vec![(-1.0, sum.clone())], 0.0);
        assert_eq!(print(&neg, &Plain), "-(x + v)");
        let q = Expr::Quotient(
            Box::new(Expr::Var(0)),
            Box::new(Expr::Product(
                Box::new(Expr::Var(0)),
                Box::new(Expr::Var(1)),
            )),
        );
        assert_eq!(print(&q, &Plain), "x / (x * v)");
        let scaled = lin(vec![(2.0, sum)], 1.0);
        assert_eq!(print(&scaled, &Plain), "2 * (x + v) + 1");
        let m = Expr::Call(Op::Mul, vec![Expr::Var(0), Expr::Const(-3.0)]);
        assert_eq!(print(&m, &Plain), "mul(x, -3)");
        assert_eq!(print(&lin(vec![], -2.5), &Plain), "-2.5");
    }
}
