//! Printers: one tree, one printer per target.
//!
//! Every printer matches exhaustively on [`Expr`] and decides parentheses with the one
//! [`precedence`] table and the one [`parenthesize`] helper here, so the targets cannot
//! disagree on how `a - (b + c)` or `w * (x * y)` is grouped. What each operator is (its name,
//! whether it is regularized, its LaTeX spelling, its cost) is csp-runtime's operator table
//! (`csp_runtime::Op::info`); the printers add only their syntax.
//!
//! - [`rust`]: a `no_std` module (f64 and f32 functions, `libm` only);
//! - [`c`]: a header-only C99 policy (f64 and f32 functions, no libm), also valid C++;
//! - [`latex`]: one equation per action dimension;
//! - [`text`]: the terminal report (formulas plus paths, operation counts, metadata);
//! - JSON is csp-runtime's own format (`csp_runtime::json`), not printed here.

pub mod c;
pub mod infix;
pub mod latex;
pub mod rust;
pub mod text;

use crate::interval::Interval;
use csp_runtime::{Expr, Policy};

/// What a printer prints: the policy and the facts of its export.
#[derive(Clone, Debug)]
pub struct Document<'a> {
    pub policy: &'a Policy,
    /// What the policy is for, e.g. `cartpole-fl-ood, test task 3`.
    pub title: String,
    /// One-line facts (task, z, paths, operations, verification), printed as comments.
    pub facts: Vec<String>,
    /// The observation box on which the formulas were simplified and verified; a printer
    /// spells a regularized operator as plain math where its guard cannot bind on it.
    pub domain: Vec<Interval>,
}

/// An output format.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// csp-runtime's JSON format.
    Json,
    /// A `no_std` Rust module.
    Rust,
    /// A header-only C99 policy.
    C,
    /// LaTeX equations.
    Latex,
    /// The terminal report (also csp-runtime's text format).
    Text,
}

impl Format {
    /// The format a file name's extension implies: `.json`, `.rs`, `.h`, `.tex`, `.txt`.
    pub fn from_extension(path: &std::path::Path) -> Option<Format> {
        match path.extension()?.to_str()? {
            "json" => Some(Format::Json),
            "rs" => Some(Format::Rust),
            "h" => Some(Format::C),
            "tex" => Some(Format::Latex),
            "txt" => Some(Format::Text),
            _ => None,
        }
    }

    /// The file extension of the format.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Json => "json",
            Format::Rust => "rs",
            Format::C => "h",
            Format::Latex => "tex",
            Format::Text => "txt",
        }
    }
}

/// The options of the code printers.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct PrintOptions {
    pub rust: rust::RustOptions,
    pub c: c::COptions,
}

impl From<rust::RustOptions> for PrintOptions {
    /// The Rust options, and the default C names.
    fn from(rust: rust::RustOptions) -> Self {
        Self {
            rust,
            c: c::COptions::default(),
        }
    }
}

/// Prints `doc` in `format` with `opts` (a [`PrintOptions`], or [`rust::RustOptions`] alone
/// for the default C names); `latex_names` are the family's LaTeX spellings of the
/// observations.
pub fn render(
    doc: &Document<'_>,
    format: Format,
    opts: impl Into<PrintOptions>,
    latex_names: &[String],
) -> String {
    let opts = opts.into();
    match format {
        Format::Json => {
            let mut s = doc.policy.to_json();
            if !s.ends_with('\n') {
                s.push('\n');
            }
            s
        }
        Format::Rust => rust::print(doc, opts.rust),
        Format::C => c::print(doc, &opts.c),
        Format::Latex => latex::print(doc, latex_names),
        Format::Text => text::print(doc),
    }
}

/// How tightly a printed expression binds, weakest first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Prec {
    /// `a + b`, `a - b`.
    Sum,
    /// `a * b`, `w x`, `a / b` (infix targets).
    Product,
    /// A leading minus: `-x`, `-0.5 x`.
    Neg,
    /// `a^b`.
    Power,
    /// Variables, non-negative numbers, calls, anything bracketed.
    Atom,
}

/// Target-dependent entries of the precedence table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PrecTable {
    /// How an exact quotient binds: `Product` for `a / b`, `Atom` for `\frac{a}{b}`.
    pub quotient: Prec,
    /// How a number written with an exponent binds: `Atom` for `1e-5`, `Product` for
    /// `10^{-5}` notation.
    pub scientific: Prec,
    /// Whether a zero bias is written where csp-runtime's compiled program adds it (see
    /// [`writes_bias`]), so that a sum has the program's sign of zero.
    pub zero_bias: bool,
}

/// Whether `v` is printed with an exponent (`1.5e-7`): outside `[1e-4, 1e6)` in magnitude.
pub fn is_scientific(v: f64) -> bool {
    v != 0.0 && v.is_finite() && !(1e-4..1e6).contains(&v.abs())
}

/// `v` exactly, in hexadecimal (C99's `%a` notation): `0x1.8p+1` for 3, `-0x1.47ae147ae147bp-7`
/// for -0.01, `0x0p+0` for zero, `0x0.8p-1022` for a subnormal. Finite values only.
pub fn hex_float(v: f64) -> String {
    let bits = v.to_bits();
    let sign = if v.is_sign_negative() { "-" } else { "" };
    let exponent = ((bits >> 52) & 0x7ff) as i64;
    let mantissa = bits & ((1u64 << 52) - 1);
    if exponent == 0 && mantissa == 0 {
        return format!("{sign}0x0p+0");
    }
    let (lead, e) = if exponent == 0 {
        (0, -1022)
    } else {
        (1, exponent - 1023)
    };
    let digits = format!("{mantissa:013x}");
    let digits = digits.trim_end_matches('0');
    let point = if digits.is_empty() { "" } else { "." };
    format!("{sign}0x{lead}{point}{digits}p{e:+}")
}

/// The shortest decimal that reads back as exactly `v`, with an exponent outside
/// `[1e-4, 1e6)`: `0.83`, `-2.5`, `1.5e-7`, `3e7`. Integers print without a fraction.
pub fn shortest(v: f64) -> String {
    if is_scientific(v) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// The precedence of `e` as printed by a target with table `t`.
pub fn precedence(e: &Expr, t: PrecTable) -> Prec {
    let number = |c: f64| {
        if c < 0.0 || (c == 0.0 && c.is_sign_negative()) {
            Prec::Neg
        } else if is_scientific(c) {
            t.scientific
        } else {
            Prec::Atom
        }
    };
    match e {
        Expr::Const(c) => number(*c),
        Expr::Var(_) | Expr::Call(..) => Prec::Atom,
        Expr::Linear { terms, bias } => match terms.as_slice() {
            [] => number(*bias),
            [(w, inner)] if !writes_bias(terms, *bias, t.zero_bias) => {
                if *w == 1.0 {
                    precedence(inner, t)
                } else if w.is_sign_negative() {
                    Prec::Neg
                } else {
                    Prec::Product
                }
            }
            _ => Prec::Sum,
        },
        Expr::Product(..) => Prec::Product,
        Expr::Quotient(..) => t.quotient,
    }
}

/// Whether the sum `bias + w_1 e_1 + ...` is printed with its bias: always where the bias is
/// nonzero or alone. A zero one only where the target asks for it (`zero_bias`), and then as
/// csp-runtime's compiled program adds it: in every sum but `0 + 1*e` of a non-constant `e`,
/// which the program reads as `e` itself (constant sums it folds with the tree evaluator,
/// which adds every bias).
pub fn writes_bias(terms: &[(f64, Expr)], bias: f64, zero_bias: bool) -> bool {
    if bias != 0.0 || terms.is_empty() {
        return true;
    }
    zero_bias && !matches!(terms, [(w, e)] if *w == 1.0 && e.max_var().is_some())
}

/// `s` (printed with precedence `child`) in `open`/`close` brackets where it would otherwise
/// bind more loosely than its parent needs: an operand at position `need` requires
/// `child >= need`.
pub fn parenthesize(s: String, child: Prec, need: Prec, open: &str, close: &str) -> String {
    if child >= need {
        s
    } else {
        format!("{open}{s}{close}")
    }
}

/// The weakest precedence an operand may have at a given position: the left operand of a
/// left-associative operator of precedence `p` may bind like `p`, the right one must bind
/// tighter (so `a - (b - c)` and `a / (b * c)` keep their brackets).
pub fn operand(p: Prec, right: bool) -> Prec {
    if !right {
        return p;
    }
    match p {
        Prec::Sum => Prec::Product,
        Prec::Product => Prec::Neg,
        Prec::Neg => Prec::Power,
        Prec::Power | Prec::Atom => Prec::Atom,
    }
}

/// Display names of the observation variables: the family's where given (and distinct),
/// otherwise `x0 .. x{n-1}`.
pub fn variable_names(given: &[String], n: usize, valid: impl Fn(&str) -> bool) -> Vec<String> {
    let fallback = || (0..n).map(|i| format!("x{i}")).collect();
    if given.len() != n || !given.iter().all(|s| valid(s)) {
        return fallback();
    }
    let mut sorted: Vec<&String> = given.iter().collect();
    sorted.sort();
    sorted.dedup();
    if sorted.len() != n {
        return fallback();
    }
    given.to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;

    const INFIX: PrecTable = PrecTable {
        quotient: Prec::Product,
        scientific: Prec::Atom,
        zero_bias: false,
    };

    #[test]
    fn hex_floats_are_exact() {
        assert_eq!(hex_float(3.0), "0x1.8p+1");
        assert_eq!(hex_float(1.0), "0x1p+0");
        assert_eq!(hex_float(-0.01), "-0x1.47ae147ae147bp-7");
        assert_eq!(hex_float(0.0), "0x0p+0");
        assert_eq!(hex_float(-0.0), "-0x0p+0");
        assert_eq!(hex_float(f64::from_bits(1)), "0x0.0000000000001p-1022");
        assert_eq!(hex_float(f64::MAX), "0x1.fffffffffffffp+1023");
        assert_eq!(hex_float(f64::from(0.1f32)), "0x1.99999ap-4");
    }

    #[test]
    fn a_zero_bias_is_written_where_the_program_adds_it() {
        let x = || Expr::Var(0);
        assert!(!writes_bias(&[(2.0, x())], 0.0, false));
        assert!(writes_bias(&[(2.0, x())], 0.0, true));
        assert!(!writes_bias(&[(1.0, x())], 0.0, true));
        assert!(writes_bias(&[(1.0, Expr::Const(3.0))], 0.0, true));
        assert!(writes_bias(&[(1.0, x()), (1.0, x())], -0.0, true));
        assert!(writes_bias(&[], 0.0, false));
        let scaled = Expr::Linear {
            terms: vec![(2.0, x())],
            bias: 0.0,
        };
        let c = PrecTable {
            zero_bias: true,
            ..INFIX
        };
        assert_eq!(precedence(&scaled, INFIX), Prec::Product);
        assert_eq!(precedence(&scaled, c), Prec::Sum);
    }

    #[test]
    fn shortest_numbers_read_back_exactly() {
        for v in [
            0.83,
            -2.5,
            1.5e-7,
            3e7,
            1.0,
            0.1 + 0.2,
            f64::from(0.83f32),
            123456.75,
        ] {
            let s = shortest(v);
            assert_eq!(s.parse::<f64>().unwrap(), v, "{s}");
        }
        assert_eq!(shortest(2.0), "2");
        assert_eq!(shortest(1.5e-7), "1.5e-7");
        assert_eq!(shortest(-0.25), "-0.25");
    }

    #[test]
    fn the_table_orders_sums_below_products_below_atoms() {
        let sum = Expr::Linear {
            terms: vec![(2.0, Expr::Var(0))],
            bias: 1.0,
        };
        let scaled = Expr::Linear {
            terms: vec![(2.0, Expr::Var(0))],
            bias: 0.0,
        };
        let negated = Expr::Linear {
            terms: vec![(-1.0, Expr::Var(0))],
            bias: 0.0,
        };
        assert_eq!(precedence(&sum, INFIX), Prec::Sum);
        assert_eq!(precedence(&scaled, INFIX), Prec::Product);
        assert_eq!(precedence(&negated, INFIX), Prec::Neg);
        assert_eq!(precedence(&Expr::Const(-1.0), INFIX), Prec::Neg);
        assert_eq!(precedence(&Expr::Var(3), INFIX), Prec::Atom);
        assert_eq!(
            parenthesize(
                "a + b".into(),
                Prec::Sum,
                operand(Prec::Product, true),
                "(",
                ")"
            ),
            "(a + b)"
        );
        assert_eq!(
            parenthesize(
                "a * b".into(),
                Prec::Product,
                operand(Prec::Product, false),
                "(",
                ")"
            ),
            "a * b"
        );
        assert_eq!(
            parenthesize(
                "a * b".into(),
                Prec::Product,
                operand(Prec::Product, true),
                "(",
                ")"
            ),
            "(a * b)"
        );
    }

    #[test]
    fn duplicate_or_missing_names_fall_back_to_indices() {
        let ok = |_: &str| true;
        let names: Vec<String> = ["x", "v"].iter().map(|s| s.to_string()).collect();
        assert_eq!(variable_names(&names, 2, ok), names);
        let dup: Vec<String> = ["x", "x"].iter().map(|s| s.to_string()).collect();
        assert_eq!(variable_names(&dup, 2, ok), ["x0", "x1"]);
        assert_eq!(variable_names(&[], 2, ok), ["x0", "x1"]);
    }
}
