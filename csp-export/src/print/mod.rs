//! Printers: one tree, one printer per target.
//!
//! Every printer matches exhaustively on [`Expr`](csp_runtime::Expr) and decides parentheses with the one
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
use csp_runtime::Policy;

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

// The precedence table and the number format are csp-runtime's, shared with its text printer.
pub use csp_runtime::text::{
    INFIX, Precedence, PrecedenceTable, is_scientific, operand, precedence, shortest, writes_bias,
};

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

/// `s` (printed with precedence `child`) in `open`/`close` brackets where it would otherwise
/// bind more loosely than its parent needs: an operand at position `need` requires
/// `child >= need`.
pub fn parenthesize(
    s: String,
    child: Precedence,
    need: Precedence,
    open: &str,
    close: &str,
) -> String {
    if child >= need {
        s
    } else {
        format!("{open}{s}{close}")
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

/// Signed terms joined as a sum: `a + b - c`, the first one's sign a unary minus (`-a + b`).
/// Each item is `(negative, body)` with the body printed without its sign.
pub(crate) fn join_signed(items: Vec<(bool, String)>) -> String {
    let mut out = String::new();
    for (k, (negative, body)) in items.into_iter().enumerate() {
        match (k, negative) {
            (0, false) => {}
            (0, true) => out.push('-'),
            (_, false) => out.push_str(" + "),
            (_, true) => out.push_str(" - "),
        }
        out.push_str(&body);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use csp_runtime::Expr;

    #[test]
    fn signed_terms_join_with_their_signs() {
        let s = |v: &[(bool, &str)]| v.iter().map(|&(n, b)| (n, b.to_string())).collect();
        assert_eq!(
            join_signed(s(&[(true, "a"), (false, "b"), (true, "c")])),
            "-a + b - c"
        );
        assert_eq!(join_signed(s(&[(false, "a")])), "a");
        assert_eq!(join_signed(Vec::new()), "");
    }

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
        let c = PrecedenceTable {
            zero_bias: true,
            ..INFIX
        };
        assert_eq!(precedence(&scaled, INFIX), Precedence::Product);
        assert_eq!(precedence(&scaled, c), Precedence::Sum);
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
        assert_eq!(precedence(&sum, INFIX), Precedence::Sum);
        assert_eq!(precedence(&scaled, INFIX), Precedence::Product);
        assert_eq!(precedence(&negated, INFIX), Precedence::Unary);
        assert_eq!(precedence(&Expr::Const(-1.0), INFIX), Precedence::Unary);
        assert_eq!(precedence(&Expr::Var(3), INFIX), Precedence::Atom);
        assert_eq!(
            parenthesize(
                "a + b".into(),
                Precedence::Sum,
                operand(Precedence::Product, true),
                "(",
                ")"
            ),
            "(a + b)"
        );
        assert_eq!(
            parenthesize(
                "a * b".into(),
                Precedence::Product,
                operand(Precedence::Product, false),
                "(",
                ")"
            ),
            "a * b"
        );
        assert_eq!(
            parenthesize(
                "a * b".into(),
                Precedence::Product,
                operand(Precedence::Product, true),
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
