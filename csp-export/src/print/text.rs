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

/// The text output: the facts and the formulas with the family's
/// names as `#` comment lines, then the policy in csp-runtime's text format, so the whole
/// output is both a report and a file `csp_runtime::Policy::parse` reads.
pub fn print(doc: &Document<'_>) -> String {
    let mut lines = vec![format!("CSP policy: {}", doc.title)];
    lines.extend(doc.facts.iter().cloned());
    lines.push(String::new());
    lines.extend(formula_lines(doc));
    let guarded: Vec<&str> = Op::ALL
        .into_iter()
        .filter(|op| op.is_regularized() && doc.policy.actions.iter().any(|e| uses(e, *op)))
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

#[cfg(test)]
mod tests {
    use super::*;
    use csp_runtime::policy::Metadata;
    use csp_runtime::{Expr, Policy};

    #[test]
    fn text_is_comments_then_the_runtime_format() {
        let mut meta = Metadata::unbounded(2, 1);
        meta.obs_names = vec!["theta".into(), "theta_dot".into()];
        let policy = Policy {
            meta,
            actions: vec![Expr::Linear {
                terms: vec![
                    (2.5, Expr::Var(0)),
                    (0.4, Expr::Call(Op::Sin, vec![Expr::Var(1)])),
                    (-1.0, Expr::Call(Op::Log, vec![Expr::Var(1)])),
                ],
                bias: 0.0,
            }],
        };
        let doc = Document {
            policy: &policy,
            title: "fixture".into(),
            facts: vec!["action 0: 3 of 9 paths selected".into()],
            domain: vec![],
        };
        let expect = "\
# CSP policy: fixture
# action 0: 3 of 9 paths selected
#
# a0 = tanh(f0)
# f0 = 2.5 * theta + 0.4 * sin(theta_dot) - log(theta_dot)
# log: regularized operators (clamped factors, guarded denominators; see csp_runtime::ops)
";
        let text = print(&doc);
        assert!(text.starts_with(expect), "{text}");
        assert_eq!(&text[expect.len()..], policy.to_text());
        assert_eq!(Policy::parse(&text).unwrap(), policy);
    }
}
