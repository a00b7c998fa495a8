//! C: a header-only C99 policy, also valid C++, equal to csp-runtime's evaluation bit for bit.
//!
//! The header defines `static inline` functions `<prefix>_act(const double *obs, double
//! *action)` and `<prefix>_act_f32(const float *, float *)` (the action), `<prefix>_pre_tanh`
//! and `<prefix>_pre_tanh_f32` (the formulas `f_i(obs)`), the macros `<PREFIX>_OBS_DIM`,
//! `<PREFIX>_ACTION_DIM`, `<PREFIX>_OBS_NAMES`, `<PREFIX>_ACTION_LOW` and `_HIGH`, and an
//! include guard `<PREFIX>_H`; the prefix is `csp_policy` unless [`COptions`] names another,
//! so that several policies can be included in one translation unit. The formulas, the
//! observation and action bounds and the export's facts are in the leading comment.
//!
//! Numbers: every function csp-runtime evaluates with is carried in C (`c_kernels.h`: its own
//! `exp`, `tanh`, `expf`, `tanhf`, `sinf`, `cosf`, and ports of the Rust `libm` crate's `sin`,
//! `cos`, `log`, `logf`, `sinf`, `cosf`, which it uses for the rest), the regularized operators
//! are written from `csp_runtime::ops`' constants, every constant is an exact hexadecimal
//! literal (`f`-suffixed in the `float` functions: the `f64` value rounded to `f32`, as
//! `Real::from_f64` does), and sums are written bias first with the zero biases the runtime's
//! compiled program adds ([`super::writes_bias`]), so the header computes `Program<f64>`'s and
//! `Program<f32>`'s bits, the sign of zero included. That needs IEEE binary64/binary32
//! arithmetic without excess precision (`FLT_EVAL_METHOD == 0`), round to nearest, no flushing
//! of subnormals and no contraction into fused multiply-adds: the header checks what the
//! preprocessor can see with `#error` and switches contraction off itself. The kernels, the
//! operators and the checks are one block with its own guard (`CSP_RT_KERNELS`, the block's
//! fingerprint), shared by every header of a translation unit.

use super::Document;
use super::infix::{self, Spelling};
use csp_runtime::ops::{DIV_MIN_DENOMINATOR, EXP_MAX, EXP_MIN, Form, LOG_MIN, MUL_CLAMP};
use csp_runtime::{Expr, Op};
use std::collections::BTreeSet;
use std::fmt::Write;

/// The C source of the math kernels, emitted into every header.
pub const KERNELS: &str = include_str!("c_kernels.h");

/// The prefix of the emitted names when none is given.
pub const DEFAULT_PREFIX: &str = "csp_policy";

/// The names of the emitted header.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct COptions {
    /// Prefix of the functions (`<prefix>_act`) and, upper-cased, of the macros
    /// (`<PREFIX>_OBS_DIM`) and the include guard; see [`check_prefix`].
    pub prefix: String,
}

impl Default for COptions {
    fn default() -> Self {
        Self {
            prefix: DEFAULT_PREFIX.to_string(),
        }
    }
}

/// Whether `prefix` can start the header's names: a lowercase C identifier (`[a-z][a-z0-9_]*`,
/// at most 64 characters, no `__`, not ending in `_`), not a C or C++ keyword and not in the
/// shared block's namespace `csp_rt`.
pub fn check_prefix(prefix: &str) -> Result<(), String> {
    let mut chars = prefix.chars();
    let ok = chars.next().is_some_and(|c| c.is_ascii_lowercase())
        && chars.all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        && prefix.len() <= 64
        && !prefix.contains("__")
        && !prefix.ends_with('_');
    if !ok {
        return Err(format!(
            "`{prefix}`: expected a lowercase C identifier ([a-z][a-z0-9_]*, at most 64 \
             characters, no `__`, not ending in `_`)"
        ));
    }
    if KEYWORDS.contains(&prefix) || prefix == "csp_rt" || prefix.starts_with("csp_rt_") {
        return Err(format!(
            "`{prefix}`: a C or C++ keyword, or the kernels' namespace `csp_rt`"
        ));
    }
    Ok(())
}

/// C99 and C++ keywords (and C23's), none of which may name a local variable or the prefix.
const KEYWORDS: &[&str] = &[
    "auto",
    "break",
    "case",
    "char",
    "const",
    "continue",
    "default",
    "do",
    "double",
    "else",
    "enum",
    "extern",
    "float",
    "for",
    "goto",
    "if",
    "inline",
    "int",
    "long",
    "register",
    "restrict",
    "return",
    "short",
    "signed",
    "sizeof",
    "static",
    "struct",
    "switch",
    "typedef",
    "union",
    "unsigned",
    "void",
    "volatile",
    "while",
    "alignas",
    "alignof",
    "and",
    "and_eq",
    "asm",
    "bitand",
    "bitor",
    "bool",
    "catch",
    "char8_t",
    "char16_t",
    "char32_t",
    "class",
    "compl",
    "concept",
    "consteval",
    "constexpr",
    "constinit",
    "const_cast",
    "co_await",
    "co_return",
    "co_yield",
    "decltype",
    "delete",
    "dynamic_cast",
    "explicit",
    "export",
    "false",
    "friend",
    "mutable",
    "namespace",
    "new",
    "noexcept",
    "not",
    "not_eq",
    "nullptr",
    "operator",
    "or",
    "or_eq",
    "private",
    "protected",
    "public",
    "reinterpret_cast",
    "requires",
    "static_assert",
    "static_cast",
    "template",
    "this",
    "thread_local",
    "throw",
    "true",
    "try",
    "typeid",
    "typename",
    "using",
    "virtual",
    "wchar_t",
    "xor",
    "xor_eq",
    "typeof",
    "typeof_unqual",
];

/// Whether `name` can be a local variable of the emitted functions: a lowercase C identifier,
/// not a keyword, not a name C reserves for the included headers (`*_t`, `mem*`, `str*`), not
/// one of the functions' own names.
fn valid_local(name: &str, prefix: &str) -> bool {
    let mut chars = name.chars();
    let head_ok = chars.next().is_some_and(|c| c.is_ascii_lowercase());
    head_ok
        && chars.all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        && !name.contains("__")
        && !name.ends_with("_t")
        && !["mem", "str", "wcs", "csp"]
            .iter()
            .any(|p| name.starts_with(p))
        && !name.starts_with(prefix)
        && !KEYWORDS.contains(&name)
        && !["obs", "action", "f"].contains(&name)
}

/// One float type of the emitted code.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Float {
    F64,
    F32,
}

impl Float {
    fn c_type(self) -> &'static str {
        match self {
            Float::F64 => "double",
            Float::F32 => "float",
        }
    }

    /// The suffix of the names of this type's functions.
    fn suffix(self) -> &'static str {
        match self {
            Float::F64 => "f64",
            Float::F32 => "f32",
        }
    }

    /// An exact literal for `v` converted as `Real::from_f64` does (`float`: rounded to
    /// `f32`, which may overflow to an infinity, written as a call then).
    fn literal(self, v: f64) -> String {
        match self {
            Float::F64 => super::hex_float(v),
            Float::F32 => {
                let s = v as f32;
                if s.is_infinite() {
                    let sign = if s < 0.0 { "-" } else { "" };
                    format!("{sign}csp_rt_inf_f32()")
                } else {
                    format!("{}f", super::hex_float(f64::from(s)))
                }
            }
        }
    }

    /// The function computing `f` (`sin`, `cos`, `exp`, `ln`, `tanh`) in this type, as
    /// `csp_runtime::ops::Real` has it: csp-runtime's own kernel or `libm`'s (ported in
    /// `c_kernels.h`).
    fn real_fn(self, f: &str) -> &'static str {
        match (self, f) {
            (Float::F64, "sin") => "csp_rt_libm_sin",
            (Float::F64, "cos") => "csp_rt_libm_cos",
            (Float::F64, "exp") => "csp_rt_kernel_exp",
            (Float::F64, "ln") => "csp_rt_libm_log",
            (Float::F64, _) => "csp_rt_kernel_tanh",
            (Float::F32, "sin") => "csp_rt_kernel_sinf",
            (Float::F32, "cos") => "csp_rt_kernel_cosf",
            (Float::F32, "exp") => "csp_rt_kernel_expf",
            (Float::F32, "ln") => "csp_rt_libm_logf",
            (Float::F32, _) => "csp_rt_kernel_tanhf",
        }
    }
}

/// The C function applying `op` in `float` (`None`: the identity, its argument alone):
/// `csp_rt_<op>_<f64|f32>`, defined in the header's operator block ([`operators`]).
fn function(op: Op, float: Float) -> Option<String> {
    (op.info().form != Form::Identity).then(|| format!("csp_rt_{}_{}", op.name(), float.suffix()))
}

/// The spelling of one float type's formulas.
struct CSpelling<'a> {
    float: Float,
    names: &'a [String],
}

impl Spelling for CSpelling<'_> {
    fn var(&self, i: usize) -> String {
        self.names[i].clone()
    }
    fn number(&self, v: f64) -> String {
        self.float.literal(v)
    }
    fn function(&self, op: Op) -> Option<String> {
        function(op, self.float)
    }
    fn bias_first(&self) -> bool {
        true
    }
    fn zero_bias(&self) -> bool {
        true
    }
}

/// csp-runtime's regularized operators (`csp_runtime::ops`) and its `tanh` in both types, from
/// the runtime's constants.
fn operators() -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "/* ---- csp-runtime's operators (csp_runtime::ops), csp_rt_<op>_<f64|f32> ---- */"
    );
    let _ = write!(
        out,
        "
static inline double csp_rt_inf_f64(void) {{
    return csp_rt_from_bits_f64(0x7ff0000000000000u);
}}

/* Infinity in float (also what a constant beyond the f32 range becomes). */
static inline float csp_rt_inf_f32(void) {{
    return csp_rt_from_bits_f32(0x7f800000u);
}}
"
    );
    for float in [Float::F64, Float::F32] {
        let (t, s) = (float.c_type(), float.suffix());
        let l = |v: f64| float.literal(v);
        let one = l(1.0);
        let _ = write!(
            out,
            "
/* x limited to [lo, hi]; NaN stays NaN. */
static inline {t} csp_rt_clamp_{s}({t} x, {t} lo, {t} hi) {{
    return x < lo ? lo : (x > hi ? hi : x);
}}

/* mul: each factor clamped to [-{c}, {c}]. */
static inline {t} csp_rt_mul_{s}({t} a, {t} b) {{
    return csp_rt_clamp_{s}(a, {nc}, {pc}) * csp_rt_clamp_{s}(b, {nc}, {pc});
}}

/* div: 0 when the denominator is below {d} (negative ones included). */
static inline {t} csp_rt_div_{s}({t} a, {t} b) {{
    return b < {dl} ? {zero} : a / b;
}}

static inline {t} csp_rt_sin_{s}({t} x) {{
    return {sin}(x);
}}

static inline {t} csp_rt_cos_{s}({t} x) {{
    return {cos}(x);
}}

/* exp: the exponent clamped to [{emin}, {emax}]. */
static inline {t} csp_rt_exp_{s}({t} x) {{
    return {exp}(csp_rt_clamp_{s}(x, {eminl}, {emaxl}));
}}

/* log: ln(max(x, {m})). */
static inline {t} csp_rt_log_{s}({t} x) {{
    return {ln}(x < {ml} ? {ml} : x);
}}

/* cond: sigmoid(a) * b + (1 - sigmoid(a)) * c, with the sigmoid e^a where e^-a overflows,
 * and b + c where the product form is NaN but the sigmoid is not (an infinite b or c: both
 * weights are positive). */
static inline {t} csp_rt_cond_{s}({t} a, {t} b, {t} c) {{
    {t} e = {exp}(-a);
    {t} s = e == csp_rt_inf_{s}() ? {exp}(a) : {one} / ({one} + e);
    {t} v = s * b + ({one} - s) * c;
    return (v != v && s == s) ? b + c : v;
}}

static inline {t} csp_rt_tanh_{s}({t} x) {{
    return {tanh}(x);
}}
",
            c = super::shortest(MUL_CLAMP),
            nc = l(-MUL_CLAMP),
            pc = l(MUL_CLAMP),
            d = super::shortest(DIV_MIN_DENOMINATOR),
            dl = l(DIV_MIN_DENOMINATOR),
            zero = l(0.0),
            sin = float.real_fn("sin"),
            cos = float.real_fn("cos"),
            exp = float.real_fn("exp"),
            ln = float.real_fn("ln"),
            tanh = float.real_fn("tanh"),
            emin = super::shortest(EXP_MIN),
            emax = super::shortest(EXP_MAX),
            eminl = l(EXP_MIN),
            emaxl = l(EXP_MAX),
            m = super::shortest(LOG_MIN),
            ml = l(LOG_MIN),
        );
    }
    out
}

/// What the shared block needs from the compiler, checked by the preprocessor.
const CHECKS: &str = "\
#if !defined(FLT_EVAL_METHOD) || FLT_EVAL_METHOD != 0
#error \"csp policy header: needs FLT_EVAL_METHOD == 0 (float and double arithmetic without excess precision: SSE2, ARM, ...; not the x87 FPU)\"
#endif
#if FLT_RADIX != 2 || DBL_MANT_DIG != 53 || DBL_MAX_EXP != 1024 || FLT_MANT_DIG != 24 || FLT_MAX_EXP != 128
#error \"csp policy header: needs IEEE 754 binary64 double and binary32 float\"
#endif
#if defined(__FAST_MATH__)
#error \"csp policy header: compiled with -ffast-math (or -Ofast), which changes floating-point results\"
#endif
";

/// The block every header carries once per translation unit: the checks, the kernels and the
/// operators, behind a guard whose value is the block's fingerprint (FNV-1a), so that headers
/// with different kernels in one translation unit are an error rather than a silent mix.
fn shared_block() -> String {
    let body = format!("{CHECKS}\n{KERNELS}\n{}", operators());
    let id = fnv1a(body.as_bytes());
    format!(
        "#ifndef CSP_RT_KERNELS\n#define CSP_RT_KERNELS 0x{id:08x}u\n\n{body}\n\
         #elif CSP_RT_KERNELS != 0x{id:08x}u\n\
         #error \"csp policy headers with different kernels in one translation unit: print them \
         with one csp-export\"\n#endif /* CSP_RT_KERNELS */\n"
    )
}

/// 32-bit FNV-1a.
fn fnv1a(bytes: &[u8]) -> u32 {
    bytes.iter().fold(0x811c_9dc5u32, |h, &b| {
        (h ^ u32::from(b)).wrapping_mul(0x0100_0193)
    })
}

/// `line` safe inside a `/* */` comment.
fn comment_safe(line: &str) -> String {
    line.replace("*/", "* /").replace(['\n', '\r'], " ")
}

/// `s` as a C string literal, ASCII only (other bytes, quotes, `\` and `?`, which could start
/// a trigraph, escaped).
fn c_string(s: &str) -> String {
    let mut out = String::from("\"");
    for b in s.bytes() {
        match b {
            b'"' => out.push_str("\\\""),
            b'\\' => out.push_str("\\\\"),
            b'?' => out.push_str("\\?"),
            0x20..=0x7e => out.push(b as char),
            _ => {
                let _ = write!(out, "\\{b:03o}");
            }
        }
    }
    out.push('"');
    out
}

fn used_vars(e: &Expr, out: &mut BTreeSet<usize>) {
    if let Expr::Var(i) = e {
        out.insert(*i);
    }
    for c in e.children() {
        used_vars(c, out);
    }
}

/// Prints the policy of `doc` as a C header.
pub fn print(doc: &Document<'_>, opts: &COptions) -> String {
    let policy = doc.policy;
    let meta = &policy.meta;
    let (n, a) = (policy.obs_dim(), policy.action_dim());
    let prefix = opts.prefix.as_str();
    let upper = prefix.to_ascii_uppercase();
    let names = super::variable_names(&meta.obs_names, n, |s| valid_local(s, prefix));
    let mut vars = BTreeSet::new();
    for e in &policy.actions {
        used_vars(e, &mut vars);
    }

    let mut head = vec![format!("Closed-form CSP policy: {}.", doc.title)];
    head.push(format!(
        "Generated by csp-export {}: a header-only C99 policy, also valid C++, that needs only \
         <float.h>, <stdint.h> and <string.h> (no libm, no allocation, no global state).",
        env!("CARGO_PKG_VERSION")
    ));
    head.extend(doc.facts.iter().cloned());
    head.push(String::new());
    head.push("Use:".into());
    head.push("    #include \"policy.h\"".into());
    head.push(format!(
        "    double obs[{upper}_OBS_DIM] = {{...}}, action[{upper}_ACTION_DIM];"
    ));
    head.push(format!(
        "    {prefix}_act(obs, action);     (float: {prefix}_act_f32)"
    ));
    head.push(String::new());
    let width = names.iter().map(String::len).max().unwrap_or(0);
    for (i, name) in names.iter().enumerate() {
        let (lo, hi) = (meta.obs_low[i], meta.obs_high[i]);
        head.push(format!(
            "obs[{i}]  {name:width$}  in [{}, {}]",
            super::shortest(lo),
            super::shortest(hi)
        ));
    }
    for i in 0..a {
        head.push(format!(
            "action[{i}]  in [{}, {}]",
            super::shortest(meta.action_low[i]),
            super::shortest(meta.action_high[i])
        ));
    }
    head.push(String::new());
    head.extend(super::text::formula_lines(doc));
    let guarded: Vec<&str> = Op::ALL
        .into_iter()
        .filter(|op| {
            op.is_regularized() && policy.actions.iter().any(|e| super::text::uses(e, *op))
        })
        .map(|op| op.name())
        .collect();
    if !guarded.is_empty() {
        head.push(String::new());
        head.push(format!(
            "{}: csp-runtime's regularized operators (clamped factors, guarded denominators; \
             see csp_runtime::ops), csp_rt_<op>_f64 and _f32 below.",
            guarded.join(", ")
        ));
    }
    head.push(String::new());
    head.extend(
        [
            "The functions return csp-runtime's values (Program<f64>, Program<f32>) bit for bit:",
            "every kernel it evaluates with is carried below, constants are exact hexadecimal",
            "literals. That needs IEEE binary64 double and binary32 float without excess",
            "precision (FLT_EVAL_METHOD == 0: SSE2, ARM; not x87), round to nearest, subnormals",
            "kept (no flush-to-zero), no -ffast-math (checked by #error where the preprocessor",
            "can see it) and no contraction of a * b + c into fused multiply-adds, which the",
            "header turns off itself (#pragma GCC optimize on GCC, #pragma STDC FP_CONTRACT",
            "elsewhere; compile with -ffp-contract=off where neither is honoured).",
        ]
        .map(String::from),
    );

    let mut out = String::from("/*\n");
    for line in &head {
        if line.is_empty() {
            out.push_str(" *\n");
        } else {
            let _ = writeln!(out, " * {}", comment_safe(line));
        }
    }
    out.push_str(" */\n");
    let _ = writeln!(out, "#ifndef {upper}_H\n#define {upper}_H\n");
    out.push_str("#include <float.h>\n#include <stdint.h>\n#include <string.h>\n\n");
    let _ = writeln!(out, "#define {upper}_OBS_DIM {n}");
    let _ = writeln!(out, "#define {upper}_ACTION_DIM {a}");
    let _ = writeln!(
        out,
        "/* Initializers, e.g. static const char *const names[] = {upper}_OBS_NAMES; */"
    );
    let quoted: Vec<String> = meta.obs_names.iter().map(|s| c_string(s)).collect();
    let _ = writeln!(out, "#define {upper}_OBS_NAMES {{{}}}", quoted.join(", "));
    let bounds = |v: &[f64]| {
        v.iter()
            .map(|&x| super::hex_float(x))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let _ = writeln!(
        out,
        "#define {upper}_ACTION_LOW {{{}}}",
        bounds(&meta.action_low)
    );
    let _ = writeln!(
        out,
        "#define {upper}_ACTION_HIGH {{{}}}",
        bounds(&meta.action_high)
    );
    out.push_str(
        "\n/* No contraction of a * b + c into fused multiply-adds in what follows (GCC ignores \
         the standard pragma). */\n\
         #if defined(__GNUC__) && !defined(__clang__)\n#pragma GCC push_options\n\
         #pragma GCC optimize(\"fp-contract=off\")\n#else\n#pragma STDC FP_CONTRACT OFF\n#endif\n\n",
    );
    out.push_str(&shared_block());
    for float in [Float::F64, Float::F32] {
        functions(&mut out, doc, float, prefix, &names, &vars);
    }
    out.push_str(
        "\n#if defined(__GNUC__) && !defined(__clang__)\n#pragma GCC pop_options\n#else\n\
         #pragma STDC FP_CONTRACT DEFAULT\n#endif\n",
    );
    let _ = writeln!(out, "\n#endif /* {upper}_H */");
    out
}

fn functions(
    out: &mut String,
    doc: &Document<'_>,
    float: Float,
    prefix: &str,
    names: &[String],
    vars: &BTreeSet<usize>,
) {
    let policy = doc.policy;
    let (t, a) = (float.c_type(), policy.action_dim());
    let name = |f: &str| match float {
        Float::F64 => format!("{prefix}_{f}"),
        Float::F32 => format!("{prefix}_{f}_f32"),
    };
    let sp = CSpelling { float, names };
    let _ = writeln!(
        out,
        "\n/* The pre-tanh outputs f_i(obs) of {}, one per action dimension ({t}). */",
        name("act")
    );
    let _ = writeln!(
        out,
        "static inline void {}(const {t} *obs, {t} *f) {{",
        name("pre_tanh")
    );
    if vars.is_empty() {
        let _ = writeln!(out, "    (void)obs;");
    }
    for &i in vars {
        let _ = writeln!(out, "    const {t} {} = obs[{i}];", names[i]);
    }
    for (i, e) in policy.actions.iter().enumerate() {
        let code = infix::print(e, &sp);
        let _ = writeln!(
            out,
            "    f[{i}] = {};",
            super::rust::wrap_sum(&code, "        ")
        );
    }
    let _ = writeln!(out, "}}");
    let _ = writeln!(
        out,
        "\n/* The action for obs ({t}): action[i] = tanh(f_i(obs)), mapped to the action's \
         bounds (and clamped to them). */"
    );
    let _ = writeln!(
        out,
        "static inline void {}(const {t} *obs, {t} *action) {{",
        name("act")
    );
    let _ = writeln!(out, "    {t} f[{a}];");
    let _ = writeln!(out, "    {}(obs, f);", name("pre_tanh"));
    let tanh = format!("csp_rt_tanh_{}", float.suffix());
    for i in 0..a {
        let (lo, hi) = (policy.meta.action_low[i], policy.meta.action_high[i]);
        if lo == -1.0 && hi == 1.0 {
            let _ = writeln!(out, "    action[{i}] = {tanh}(f[{i}]);");
        } else {
            // csp_runtime::policy::output_transform: lo + (t + 1) * 0.5 * (hi - lo), clamped
            // to [lo, hi] (rounding can pass hi).
            let (lo, hi) = (float.literal(lo), float.literal(hi));
            let _ = writeln!(
                out,
                "    action[{i}] = csp_rt_clamp_{s}(({lo}) + ({tanh}(f[{i}]) + {one}) * {half} \
                 * (({hi}) - ({lo})), {lo}, {hi});",
                s = float.suffix(),
                one = float.literal(1.0),
                half = float.literal(0.5),
            );
        }
    }
    let _ = writeln!(out, "}}");
}

#[cfg(test)]
mod tests {
    use super::*;
    use csp_runtime::Policy;
    use csp_runtime::policy::Metadata;

    #[test]
    fn prefixes_must_be_plain_lowercase_identifiers() {
        assert!(check_prefix("csp_policy").is_ok());
        assert!(check_prefix("cartpole2").is_ok());
        for bad in [
            "", "Policy", "2x", "a__b", "x_", "int", "csp_rt", "csp_rt_x", "a-b",
        ] {
            assert!(check_prefix(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn locals_avoid_keywords_reserved_and_own_names() {
        assert!(valid_local("x_dot", "csp_policy"));
        assert!(valid_local("theta", "csp_policy"));
        for bad in [
            "int",
            "size_t",
            "memo",
            "obs",
            "f",
            "csp_x",
            "csp_policy_act",
            "X",
        ] {
            assert!(!valid_local(bad, "csp_policy"), "{bad}");
        }
    }

    #[test]
    fn literals_are_exact_and_typed() {
        assert_eq!(Float::F64.literal(0.01), "0x1.47ae147ae147bp-7");
        assert_eq!(Float::F32.literal(0.01), "0x1.47ae14p-7f");
        assert_eq!(Float::F32.literal(-1e39), "-csp_rt_inf_f32()");
        assert_eq!(Float::F32.literal(-0.0), "-0x0p+0f");
    }

    #[test]
    fn strings_and_comments_stay_inside_their_delimiters() {
        assert_eq!(c_string("a\"b\\c??/"), "\"a\\\"b\\\\c\\?\\?/\"");
        assert_eq!(c_string("é"), "\"\\303\\251\"");
        assert_eq!(comment_safe("a */ b"), "a * / b");
    }

    #[test]
    fn sums_carry_the_zero_bias_the_program_adds() {
        let mut meta = Metadata::unbounded(2, 1);
        meta.obs_names = vec!["theta".into(), "omega".into()];
        let policy = Policy {
            meta,
            actions: vec![Expr::Linear {
                terms: vec![
                    (-0.5, Expr::Var(0)),
                    (
                        1.0,
                        Expr::Call(
                            Op::Sin,
                            vec![Expr::Linear {
                                terms: vec![(1.0, Expr::Var(1))],
                                bias: 0.0,
                            }],
                        ),
                    ),
                    (
                        2.0,
                        Expr::Product(
                            Box::new(Expr::Linear {
                                terms: vec![(3.0, Expr::Var(1))],
                                bias: 0.0,
                            }),
                            Box::new(Expr::Var(0)),
                        ),
                    ),
                ],
                bias: 0.0,
            }],
        };
        let doc = Document {
            policy: &policy,
            title: "fixture".into(),
            facts: vec![],
            domain: vec![],
        };
        let code = print(&doc, &COptions::default());
        assert!(
            code.contains(
                "    f[0] = 0x0p+0\n        - 0x1p-1 * theta\n        + csp_rt_sin_f64(omega)\n        \
                 + 0x1p+1 * ((0x0p+0 + 0x1.8p+1 * omega) * theta);\n"
            ),
            "{code}"
        );
        assert!(code.contains(
            "    f[0] = 0x0p+0f\n        - 0x1p-1f * theta\n        + csp_rt_sin_f32(omega)\n        \
             + 0x1p+1f * ((0x0p+0f + 0x1.8p+1f * omega) * theta);\n"
        ));
        assert!(
            code.contains(
                "static inline void csp_policy_act_f32(const float *obs, float *action) {"
            )
        );
        assert!(code.contains("#define CSP_POLICY_OBS_NAMES {\"theta\", \"omega\"}"));
    }
}
