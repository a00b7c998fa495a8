//! Text: the formulas for a terminal, with the export's facts around them.
//!
//! Formula lines are written in the infix text notation (`0.83 * x - 1.2 * sin(theta)`,
//! regularized operators as calls by their `csp_runtime::Op` names, exact products and
//! quotients as `*` and `/`), with the family's observation names.

use super::Document;
use super::infix::{self, Spelling};

use csp_runtime::Op;

struct TextSpelling<'a> {
    names: &'a [String],
}

impl Spelling for TextSpelling<'_> {
    fn var(&self, i: usize) -> String {
        self.names[i].clone()
    }
    fn number(&self, v: f64) -> String {
        super::shortest(v)
    }
    fn function(&self, op: Op) -> Option<String> {
        Some(op.name().to_string())
    }
    fn bias_first(&self) -> bool {
        false
    }
}

/// A name is usable in text if it is a plain identifier (`x_dot`, `theta`).
fn valid_name(name: &str) -> bool {
    let mut chars = name.chars();
    chars
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// The observation names the text formulas use.
pub fn names(doc: &Document<'_>) -> Vec<String> {
    super::variable_names(&doc.policy.meta.obs_names, doc.policy.obs_dim(), valid_name)
}

/// `a{i} = tanh(f{i})` (with the action bounds where they are not `[-1, 1]`), then
/// `f{i} = <formula>`, per action dimension.
pub fn formula_lines(doc: &Document<'_>) -> Vec<String> {
    let names = names(doc);
    let sp = TextSpelling { names: &names };
    let meta = &doc.policy.meta;
    let mut lines = Vec::new();
    for (i, e) in doc.policy.actions.iter().enumerate() {
        let (lo, hi) = (meta.action_low[i], meta.action_high[i]);
        if lo == -1.0 && hi == 1.0 {
            lines.push(format!("a{i} = tanh(f{i})"));
        } else {
            lines.push(format!(
                "a{i} = {} + ({} - {}) * (tanh(f{i}) + 1) / 2",
                super::shortest(lo),
                super::shortest(hi),
                super::shortest(lo)
            ));
        }
        lines.push(format!("f{i} = {}", infix::print(e, &sp)));
    }
    lines
}

/// The text output: the facts, the observation domain and the formulas with the family's
/// names as `#` comment lines, then the policy in csp-runtime's text format, so the whole
/// output is both a report and a file `csp_runtime::Policy::parse` reads.
pub fn print(doc: &Document<'_>) -> String {
    let mut lines = vec![format!("CSP policy: {}", doc.title)];
    lines.extend(doc.facts.iter().cloned());
    let names = names(doc);
    if doc.domain.len() == names.len() && !names.is_empty() {
        let ranges: Vec<String> = names
            .iter()
            .zip(&doc.domain)
            .map(|(n, d)| format!("{n} in [{}, {}]", short(d.lo), short(d.hi)))
            .collect();
        lines.push(format!("simplified exactly on: {}", ranges.join(", ")));
    }
    lines.push(String::new());
    lines.extend(formula_lines(doc));
    let guarded: Vec<&str> = Op::ALL
        .into_iter()
        .filter(|op| super::is_guarded(*op) && doc.policy.actions.iter().any(|e| uses(e, *op)))
        .map(|op| op.name())
        .collect();
    if !guarded.is_empty() {
        lines.push(format!(
            "{}: regularized operators (clamped factors, guarded denominators; see \
             csp_runtime::ops)",
            guarded.join(", ")
        ));
    }
    let mut out = String::new();
    for line in lines {
        out.push('#');
        if !line.is_empty() {
            out.push(' ');
            out.push_str(&line.replace(['\n', '\r'], " "));
        }
        out.push('\n');
    }
    out.push_str(&doc.policy.to_text());
    out
}

/// Whether `e` calls `op` anywhere.
pub fn uses(e: &csp_runtime::Expr, op: Op) -> bool {
    matches!(e, csp_runtime::Expr::Call(o, _) if *o == op) || e.children().any(|c| uses(c, op))
}

/// A bound, with four significant digits (bounds are for reading).
fn short(v: f64) -> String {
    if v.is_infinite() {
        return if v > 0.0 { "inf".into() } else { "-inf".into() };
    }
    super::shortest(crate::simplify::round_value(v, 4))
}
