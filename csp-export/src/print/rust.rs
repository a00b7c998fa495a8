//! Rust source: a `no_std` module with the policy as plain functions.
//!
//! The module has no `unsafe` and no allocation, and can be used as its own file
//! (`mod policy;`) or through `include!`. It defines `OBS_DIM`, `ACTION_DIM`, and per float
//! type `policy_f64`/`policy_f32` (the action) and `pre_tanh_f64`/`pre_tanh_f32` (the formulas
//! `f_i(obs)`); the formulas and the export's facts are in the doc comments.
//!
//! Two forms. By default the module is its formulas and links the `csp-kernels` crate
//! (`no_std`, no allocation, the runtime's operators and float kernels themselves):
//! `csp_kernels::mul::<f32>(a, b)`, `csp_kernels::output_transform(f[0], -1.0, 1.0)`.
//! [`RustOptions::standalone`] writes the operators out as small helper functions copied from
//! csp-kernels and appends the kernels' source (a module `csp_kernels`), so the file needs only
//! `core` and the `libm` crate.
//!
//! Numbers: the code mirrors `Expr::eval` operation for operation (sums bias first, see
//! [`super::infix`]; f32 literals are the f64 constants rounded to f32 as `Real::from_f64`
//! does), so the compiled functions return the runtime's values bit for bit, in both forms.
//! The compile tests hold it to that.

use super::Document;
use super::infix::{self, Spelling};
use csp_runtime::ops::{DIV_MIN_DENOMINATOR, EXP_MAX, EXP_MIN, Form, LOG_MIN, MUL_CLAMP};
use csp_runtime::{Expr, Op};
use std::collections::BTreeSet;
use std::fmt::Write;

/// The float types to emit functions for, and the form.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RustOptions {
    pub f64: bool,
    pub f32: bool,
    /// Helpers and kernels written into the module (needs `libm` only) instead of calls into
    /// the `csp-kernels` crate.
    pub standalone: bool,
}

impl Default for RustOptions {
    fn default() -> Self {
        Self {
            f64: true,
            f32: true,
            standalone: false,
        }
    }
}

/// One float type of the emitted code.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Float {
    F64,
    F32,
}

impl Float {
    fn name(self) -> &'static str {
        match self {
            Float::F64 => "f64",
            Float::F32 => "f32",
        }
    }

    /// A literal for `v` as `Real::from_f64` converts it (`{:?}` always has a `.` or an
    /// exponent, so it is a float literal; negative values come with their sign).
    fn literal(self, v: f64) -> String {
        match self {
            Float::F64 => format!("{v:?}"),
            Float::F32 => format!("{:?}", v as f32),
        }
    }

    /// `libm`'s name of a plain function of this type.
    fn libm(self, f: &str) -> String {
        match self {
            Float::F64 => format!("libm::{f}"),
            Float::F32 => format!("libm::{f}f"),
        }
    }

    /// The runtime's `sin` or `cos` for this type: `libm`'s in `f64`, csp-runtime's own kernel
    /// in `f32` (libm's `f32` ones compute in `f64`), as `csp_runtime::ops::Real` has them.
    fn sin_cos(self, f: &str) -> String {
        match self {
            Float::F64 => self.libm(f),
            Float::F32 => self.kernel(f),
        }
    }

    /// The runtime's function `f` (`exp`, `tanh`, or in `f32` `sin`, `cos`) for this type:
    /// csp-runtime's own kernel (emitted with the module, see [`kernels_module`]), named as
    /// libm names them.
    fn kernel(self, f: &str) -> String {
        match self {
            Float::F64 => format!("csp_kernels::{f}"),
            Float::F32 => format!("csp_kernels::{f}f"),
        }
    }
}

/// Spelling of one float type's functions: helper names for the regularized operators, or
/// csp-kernels' functions.
struct RustSpelling<'a> {
    float: Float,
    names: &'a [String],
    standalone: bool,
}

/// The helper function implementing a regularized or composite operator, `csp_<name>` (`None`:
/// a `libm` call or the identity).
fn helper(op: Op) -> Option<String> {
    match op.info().form {
        Form::Regularized | Form::Composite => Some(format!("csp_{}", op.name())),
        Form::Plain | Form::Identity => None,
    }
}

impl Spelling for RustSpelling<'_> {
    fn var(&self, i: usize) -> String {
        self.names[i].clone()
    }
    fn number(&self, v: f64) -> String {
        self.float.literal(v)
    }
    fn function(&self, op: Op) -> Option<String> {
        if !self.standalone {
            // The operator set itself, generic over the float type (named, so that an
            // argument of literals alone is of the function's type too).
            return (op.info().form != Form::Identity)
                .then(|| format!("csp_kernels::{}::<{}>", op.name(), self.float.name()));
        }
        match (op, helper(op)) {
            (_, Some(h)) => Some(format!("{h}_{}", self.float.name())),
            (Op::Sin, None) => Some(self.float.sin_cos("sin")),
            (Op::Cos, None) => Some(self.float.sin_cos("cos")),
            _ => None,
        }
    }
    fn bias_first(&self) -> bool {
        true
    }
}

const KEYWORDS: &[&str] = &[
    "as", "break", "const", "continue", "crate", "else", "enum", "extern", "false", "fn", "for",
    "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub", "ref", "return",
    "self", "static", "struct", "super", "trait", "true", "type", "unsafe", "use", "where",
    "while", "async", "await", "dyn", "abstract", "become", "box", "do", "final", "macro",
    "override", "priv", "typeof", "unsized", "virtual", "yield", "try", "gen", "union",
];

/// Whether `name` can be a local variable of the emitted functions without a warning or a
/// clash (`snake_case`, not a keyword, not one of the module's own names).
fn valid_local(name: &str) -> bool {
    let mut chars = name.chars();
    let head_ok = chars
        .next()
        .is_some_and(|c| c.is_ascii_lowercase() || c == '_');
    head_ok
        && name != "_"
        && chars.all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        && !KEYWORDS.contains(&name)
        && !name.starts_with("csp_")
        && !["obs", "f", "libm", "core", "std"].contains(&name)
}

fn used_vars(e: &Expr, out: &mut BTreeSet<usize>) {
    if let Expr::Var(i) = e {
        out.insert(*i);
    }
    for c in e.children() {
        used_vars(c, out);
    }
}

fn used_ops(e: &Expr, out: &mut BTreeSet<Op>) {
    if let Expr::Call(op, _) = e {
        out.insert(*op);
    }
    for c in e.children() {
        used_ops(c, out);
    }
}

/// Prints the policy of `doc` as a Rust module.
pub fn print(doc: &Document<'_>, opts: RustOptions) -> String {
    let policy = doc.policy;
    let n = policy.obs_dim();
    let a = policy.action_dim();
    let names = super::variable_names(&policy.meta.obs_names, n, valid_local);
    let mut vars = BTreeSet::new();
    let mut ops = BTreeSet::new();
    for e in &policy.actions {
        used_vars(e, &mut vars);
        used_ops(e, &mut ops);
    }

    let mut out = String::new();
    let _ = writeln!(out, "// Closed-form CSP policy: {}.", doc.title);
    let needs = if opts.standalone {
        "only `core` and the `libm` crate (no_std)"
    } else {
        "the `csp-kernels` crate (no_std, no allocation: csp-runtime's operators and kernels)"
    };
    let _ = writeln!(
        out,
        "// Generated by csp-export {}. Needs {needs}.",
        env!("CARGO_PKG_VERSION")
    );
    for fact in &doc.facts {
        let _ = writeln!(out, "// {fact}");
    }
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "/// Number of observation values: `[{}]`.",
        names.join(", ")
    );
    let _ = writeln!(out, "pub const OBS_DIM: usize = {n};");
    let _ = writeln!(out, "/// Number of action dimensions.");
    let _ = writeln!(out, "pub const ACTION_DIM: usize = {a};");

    let formula_doc = formula_doc(doc, &ops);
    for float in [Float::F64, Float::F32] {
        let wanted = match float {
            Float::F64 => opts.f64,
            Float::F32 => opts.f32,
        };
        if wanted {
            functions(&mut out, doc, float, &names, &vars, &formula_doc, opts);
        }
    }
    for float in [Float::F64, Float::F32] {
        let wanted = match float {
            Float::F64 => opts.f64,
            Float::F32 => opts.f32,
        };
        if wanted && opts.standalone {
            helpers(&mut out, float, &ops, scaled_bounds(policy));
        }
    }
    if opts.standalone && (opts.f64 || opts.f32) {
        kernels_module(&mut out, opts);
    }
    out
}

/// csp-runtime's `exp` and `tanh`, and `sinf`, `cosf` (`csp_runtime::kernels`) for the float
/// types `opts` asks for, their source verbatim in a module: the emitted functions then
/// compute the runtime's bits, with `libm` and `core` only.
fn kernels_module(out: &mut String, opts: RustOptions) {
    let _ = writeln!(out);
    // `expf`, `sinf` and `cosf` are unused where no formula calls them (`tanhf` needs none).
    let _ = writeln!(out, "#[allow(dead_code)]");
    let _ = writeln!(out, "mod csp_kernels {{");
    let sources = [
        (opts.f64, csp_runtime::kernels::F64_SOURCE),
        (opts.f32, csp_runtime::kernels::F32_SOURCE),
    ];
    let mut first = true;
    for (_, source) in sources.iter().filter(|(wanted, _)| *wanted) {
        if !first {
            let _ = writeln!(out);
        }
        first = false;
        for line in source.lines() {
            if line.is_empty() {
                let _ = writeln!(out);
            } else {
                let _ = writeln!(out, "    {line}");
            }
        }
    }
    let _ = writeln!(out, "}}");
}

/// The doc-comment lines with the formulas (text format) and a note on the operators.
fn formula_doc(doc: &Document<'_>, ops: &BTreeSet<Op>) -> Vec<String> {
    let mut lines = vec!["```text".to_string()];
    lines.extend(super::text::formula_lines(doc));
    lines.push("```".to_string());
    let guarded: Vec<&str> = ops
        .iter()
        .filter(|op| op.is_regularized())
        .map(|op| op.name())
        .collect();
    if !guarded.is_empty() {
        lines.push(String::new());
        lines.push(format!(
            "`{}`: csp-runtime's regularized operators (clamped factors, guarded \
             denominators; see `csp_runtime::ops`).",
            guarded.join("`, `")
        ));
    }
    lines
}

fn functions(
    out: &mut String,
    doc: &Document<'_>,
    float: Float,
    names: &[String],
    vars: &BTreeSet<usize>,
    formula_doc: &[String],
    opts: RustOptions,
) {
    let policy = doc.policy;
    let (n, a, t) = (policy.obs_dim(), policy.action_dim(), float.name());
    let standalone = opts.standalone;
    let sp = RustSpelling {
        float,
        names,
        standalone,
    };
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "/// The action for observation `obs = [{}]` ({t}):",
        names.join(", ")
    );
    let _ = writeln!(out, "///");
    for line in formula_doc {
        if line.is_empty() {
            let _ = writeln!(out, "///");
        } else {
            let _ = writeln!(out, "/// {line}");
        }
    }
    let _ = writeln!(out, "pub fn policy_{t}(obs: &[{t}; {n}]) -> [{t}; {a}] {{");
    let _ = writeln!(out, "    let f = pre_tanh_{t}(obs);");
    let actions: Vec<String> = (0..a)
        .map(|i| {
            let (lo, hi) = (policy.meta.action_low[i], policy.meta.action_high[i]);
            if !standalone {
                return format!("csp_kernels::output_transform(f[{i}], {lo:?}, {hi:?})");
            }
            let tanh = format!("{}(f[{i}])", float.kernel("tanh"));
            if lo == -1.0 && hi == 1.0 {
                tanh
            } else {
                // Clamped like csp-runtime's `output_transform`: rounding can pass `hi`.
                let (lo, hi) = (float.literal(lo), float.literal(hi));
                format!("csp_clamp_{t}({lo} + ({tanh} + 1.0) * 0.5 * ({hi} - {lo}), {lo}, {hi})")
            }
        })
        .collect();
    let _ = writeln!(out, "    [{}]", actions.join(", "));
    let _ = writeln!(out, "}}");
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "/// The pre-tanh outputs `f_i(obs)` of [`policy_{t}`], one per action dimension."
    );
    let _ = writeln!(
        out,
        "pub fn pre_tanh_{t}(obs: &[{t}; {n}]) -> [{t}; {a}] {{"
    );
    if vars.is_empty() {
        let _ = writeln!(out, "    let _ = obs;");
    }
    for &i in vars {
        let _ = writeln!(out, "    let {} = obs[{i}];", names[i]);
    }
    let exprs: Vec<String> = policy
        .actions
        .iter()
        .map(|e| infix::print(e, &sp))
        .collect();
    if a == 1 && exprs[0].len() <= WRAP_AT {
        let _ = writeln!(out, "    [{}]", exprs[0]);
    } else {
        let _ = writeln!(out, "    [");
        for e in exprs {
            let _ = writeln!(out, "        {},", wrap_sum(&e, "            "));
        }
        let _ = writeln!(out, "    ]");
    }
    let _ = writeln!(out, "}}");
}

/// Formulas longer than this are written one top-level term per line.
const WRAP_AT: usize = 80;

/// `s` with a line break before each `+` or `-` between top-level terms (outside brackets),
/// when it is longer than [`WRAP_AT`] (the C printer's too: the same brackets and signs).
pub(super) fn wrap_sum(s: &str, indent: &str) -> String {
    if s.len() <= WRAP_AT {
        return s.to_string();
    }
    let mut out = String::with_capacity(s.len() + 64);
    let mut depth = 0i32;
    let bytes = s.as_bytes();
    let mut i = 0;
    while i < bytes.len() {
        let c = bytes[i];
        match c {
            b'(' | b'[' => depth += 1,
            b')' | b']' => depth -= 1,
            _ => {}
        }
        let binary = depth == 0
            && c == b' '
            && i + 2 < bytes.len()
            && matches!(bytes[i + 1], b'+' | b'-')
            && bytes[i + 2] == b' ';
        if binary {
            out.push('\n');
            out.push_str(indent);
        } else {
            out.push(c as char);
        }
        i += 1;
    }
    out
}

/// Whether some action has bounds other than `[-1, 1]`: its transform is scaled, and clamped.
fn scaled_bounds(policy: &csp_runtime::Policy) -> bool {
    (0..policy.action_dim())
        .any(|i| policy.meta.action_low[i] != -1.0 || policy.meta.action_high[i] != 1.0)
}

fn helpers(out: &mut String, float: Float, ops: &BTreeSet<Op>, scaled: bool) {
    let t = float.name();
    let l = |v: f64| float.literal(v);
    let needs_clamp = ops.contains(&Op::Mul) || ops.contains(&Op::Exp) || scaled;
    if needs_clamp {
        let _ = write!(
            out,
            "
/// `x` limited to `[lo, hi]`; NaN stays NaN.
#[inline]
fn csp_clamp_{t}(x: {t}, lo: {t}, hi: {t}) -> {t} {{
    if x < lo {{
        lo
    }} else if x > hi {{
        hi
    }} else {{
        x
    }}
}}
"
        );
    }
    for op in ops {
        let body = match op {
            Op::Mul => format!(
                "/// csp-runtime's `mul`: each factor clamped to `[-{c}, {c}]`.
#[inline]
fn csp_mul_{t}(a: {t}, b: {t}) -> {t} {{
    csp_clamp_{t}(a, -{c}, {c}) * csp_clamp_{t}(b, -{c}, {c})
}}",
                c = l(MUL_CLAMP)
            ),
            Op::Div => format!(
                "/// csp-runtime's `div`: 0 when the denominator is below {d}.
#[inline]
fn csp_div_{t}(a: {t}, b: {t}) -> {t} {{
    if b < {d} {{ 0.0 }} else {{ a / b }}
}}",
                d = l(DIV_MIN_DENOMINATOR)
            ),
            Op::Exp => format!(
                "/// csp-runtime's `exp`: the exponent clamped to `[{lo}, {hi}]`.
#[inline]
fn csp_exp_{t}(x: {t}) -> {t} {{
    {exp}(csp_clamp_{t}(x, {lo}, {hi}))
}}",
                lo = l(EXP_MIN),
                hi = l(EXP_MAX),
                exp = float.kernel("exp")
            ),
            Op::Log => format!(
                "/// csp-runtime's `log`: `ln(max(x, {m}))`.
#[inline]
fn csp_log_{t}(x: {t}) -> {t} {{
    {ln}(if x < {m} {{ {m} }} else {{ x }})
}}",
                m = l(LOG_MIN),
                ln = float.libm("log")
            ),
            Op::Cond => format!(
                "/// csp-runtime's `cond`: `sigmoid(a) * b + (1 - sigmoid(a)) * c`, with the sigmoid
/// `e^a` where `e^-a` overflows, and `b + c` where the product form is NaN but `a` is not
/// (an infinite `b` or `c`: both weights are positive).
#[inline]
fn csp_cond_{t}(a: {t}, b: {t}, c: {t}) -> {t} {{
    let e = {exp}(-a);
    let s = if e == {t}::INFINITY {{ {exp}(a) }} else {{ 1.0 / (1.0 + e) }};
    let v = s * b + (1.0 - s) * c;
    if v.is_nan() && !s.is_nan() {{ b + c }} else {{ v }}
}}",
                exp = float.kernel("exp")
            ),
            Op::Sin | Op::Cos | Op::Id => continue,
        };
        let _ = writeln!(out);
        let _ = writeln!(out, "{body}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locals_must_be_plain_snake_case_names() {
        assert!(valid_local("x_dot"));
        assert!(valid_local("theta"));
        assert!(!valid_local("Theta"));
        assert!(!valid_local("type"));
        assert!(!valid_local("csp_mul_f64"));
        assert!(!valid_local("obs"));
        assert!(!valid_local("\\dot{x}"));
        assert!(!valid_local("2x"));
    }

    #[test]
    fn long_sums_break_before_top_level_terms() {
        let long = format!("{} + libm::sin(a - b) - 2.0 * (c + d)", "x".repeat(80));
        assert_eq!(
            wrap_sum(&long, "  "),
            format!(
                "{}\n  + libm::sin(a - b)\n  - 2.0 * (c + d)",
                "x".repeat(80)
            )
        );
        assert_eq!(wrap_sum("a + b", "  "), "a + b");
    }

    #[test]
    fn literals_are_float_literals_of_the_converted_value() {
        assert_eq!(Float::F64.literal(2.0), "2.0");
        assert_eq!(Float::F64.literal(-1e-7), "-1e-7");
        assert_eq!(Float::F32.literal(f64::from(0.83f32)), "0.83");
        assert_eq!(Float::F32.literal(0.1), "0.1");
    }
}

#[cfg(test)]
mod golden {
    use super::*;
    use csp_runtime::Policy;
    use csp_runtime::policy::Metadata;

    /// The fixture of both golden tests: `2.5 * x0 - 0.4 * div(x1, x0) + 0.125`.
    fn fixture() -> Policy {
        let mut meta = Metadata::unbounded(2, 1);
        meta.obs_names = vec!["theta".into(), "Theta dot".into()];
        Policy {
            meta,
            actions: vec![Expr::Linear {
                terms: vec![
                    (2.5, Expr::Var(0)),
                    (-0.4, Expr::Call(Op::Div, vec![Expr::Var(1), Expr::Var(0)])),
                ],
                bias: 0.125,
            }],
        }
    }

    fn document(policy: &Policy) -> Document<'_> {
        Document {
            policy,
            title: "fixture".into(),
            facts: vec!["one fact".into()],
            domain: vec![],
        }
    }

    #[test]
    fn a_small_policy_prints_as_this_module_linking_csp_kernels() {
        let policy = fixture();
        let code = print(&document(&policy), RustOptions::default());
        let expect = format!(
            "\
// Closed-form CSP policy: fixture.
// Generated by csp-export {}. Needs the `csp-kernels` crate (no_std, no allocation: csp-runtime's operators and kernels).
// one fact

/// Number of observation values: `[x0, x1]`.
pub const OBS_DIM: usize = 2;
/// Number of action dimensions.
pub const ACTION_DIM: usize = 1;

/// The action for observation `obs = [x0, x1]` (f64):
///
/// ```text
/// a0 = tanh(f0)
/// f0 = 2.5 * x0 - 0.4 * div(x1, x0) + 0.125
/// ```
///
/// `div`: csp-runtime's regularized operators (clamped factors, guarded denominators; see `csp_runtime::ops`).
pub fn policy_f64(obs: &[f64; 2]) -> [f64; 1] {{
    let f = pre_tanh_f64(obs);
    [csp_kernels::output_transform(f[0], -1.0, 1.0)]
}}

/// The pre-tanh outputs `f_i(obs)` of [`policy_f64`], one per action dimension.
pub fn pre_tanh_f64(obs: &[f64; 2]) -> [f64; 1] {{
    let x0 = obs[0];
    let x1 = obs[1];
    [0.125 + 2.5 * x0 - 0.4 * csp_kernels::div::<f64>(x1, x0)]
}}

/// The action for observation `obs = [x0, x1]` (f32):
///
/// ```text
/// a0 = tanh(f0)
/// f0 = 2.5 * x0 - 0.4 * div(x1, x0) + 0.125
/// ```
///
/// `div`: csp-runtime's regularized operators (clamped factors, guarded denominators; see `csp_runtime::ops`).
pub fn policy_f32(obs: &[f32; 2]) -> [f32; 1] {{
    let f = pre_tanh_f32(obs);
    [csp_kernels::output_transform(f[0], -1.0, 1.0)]
}}

/// The pre-tanh outputs `f_i(obs)` of [`policy_f32`], one per action dimension.
pub fn pre_tanh_f32(obs: &[f32; 2]) -> [f32; 1] {{
    let x0 = obs[0];
    let x1 = obs[1];
    [0.125 + 2.5 * x0 - 0.4 * csp_kernels::div::<f32>(x1, x0)]
}}
",
            env!("CARGO_PKG_VERSION")
        );
        assert_eq!(code, expect);
    }

    #[test]
    fn a_small_policy_prints_as_this_standalone_module() {
        let policy = fixture();
        let opts = RustOptions {
            f64: false,
            f32: true,
            standalone: true,
        };
        let code = print(&document(&policy), opts);
        let expect = format!(
            "\
// Closed-form CSP policy: fixture.
// Generated by csp-export {}. Needs only `core` and the `libm` crate (no_std).
// one fact

/// Number of observation values: `[x0, x1]`.
pub const OBS_DIM: usize = 2;
/// Number of action dimensions.
pub const ACTION_DIM: usize = 1;

/// The action for observation `obs = [x0, x1]` (f32):
///
/// ```text
/// a0 = tanh(f0)
/// f0 = 2.5 * x0 - 0.4 * div(x1, x0) + 0.125
/// ```
///
/// `div`: csp-runtime's regularized operators (clamped factors, guarded denominators; see `csp_runtime::ops`).
pub fn policy_f32(obs: &[f32; 2]) -> [f32; 1] {{
    let f = pre_tanh_f32(obs);
    [csp_kernels::tanhf(f[0])]
}}

/// The pre-tanh outputs `f_i(obs)` of [`policy_f32`], one per action dimension.
pub fn pre_tanh_f32(obs: &[f32; 2]) -> [f32; 1] {{
    let x0 = obs[0];
    let x1 = obs[1];
    [0.125 + 2.5 * x0 - 0.4 * csp_div_f32(x1, x0)]
}}

/// csp-runtime's `div`: 0 when the denominator is below 0.01.
#[inline]
fn csp_div_f32(a: f32, b: f32) -> f32 {{
    if b < 0.01 {{ 0.0 }} else {{ a / b }}
}}
",
            env!("CARGO_PKG_VERSION")
        );
        let mut kernels = String::new();
        kernels_module(&mut kernels, opts);
        assert_eq!(code, expect + &kernels);
    }
}
