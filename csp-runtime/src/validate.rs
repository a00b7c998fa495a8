//! What makes a policy valid: the checks both formats and [`crate::Policy::compile`] rely on.
//!
//! A valid policy prints to text and JSON that parse back to it, compiles, and evaluates without
//! panicking. Errors carry the path the JSON format would have (`actions[1].args[0]`,
//! `observations[3].name`), which is also how a policy built in code is located.
//!
//! The tree depth is checked first, iteratively, so a tree built too deep in code is reported
//! instead of overflowing the stack in the recursive checks that follow.

use crate::error::{Counted, ErrorKind, PolicyError};
use crate::expr::Expr;
use crate::limits::{
    MAX_ACTIONS, MAX_DEPTH, MAX_NAME_LEN, MAX_NODES, MAX_OBS, MAX_TASK_PARAMS, MAX_Z,
};
use crate::policy::Policy;
use alloc::format;
use alloc::string::String;
use alloc::vec::Vec;

/// An observation or task parameter name: `[A-Za-z_][A-Za-z0-9_.-]*`, not `in`, short enough.
pub fn valid_name(s: &str) -> bool {
    s.len() <= MAX_NAME_LEN
        && s != "in"
        && s.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_')
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '-'))
}

/// A family name: like [`valid_name`] but may start with a digit.
pub fn valid_family(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= MAX_NAME_LEN
        && s != "in"
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '-'))
}

/// Whether the tree's depth (nodes from root to deepest leaf) is at most `limit`, without
/// recursion.
pub fn depth_at_most(e: &Expr, limit: usize) -> bool {
    let mut stack: Vec<(&Expr, usize)> = alloc::vec![(e, 1)];
    while let Some((node, d)) = stack.pop() {
        if d > limit {
            return false;
        }
        stack.extend(node.children().map(|c| (c, d + 1)));
    }
    true
}

fn err(kind: ErrorKind, path: impl Into<String>) -> Result<(), PolicyError> {
    Err(PolicyError::new(kind, path))
}

impl Policy {
    /// Checks everything the parsers check, for a policy from any source: sizes consistent and
    /// within [`crate::limits`], names valid and unique, bounds ordered (action bounds finite with
    /// `low < high`), every constant finite, every variable below the observation size, every
    /// call with its operator's arity, trees no deeper than [`MAX_DEPTH`], and finite constants
    /// in the canonical form too (so the text format can write the policy).
    pub fn validate(&self) -> Result<(), PolicyError> {
        let m = &self.meta;
        let n = m.obs_names.len();
        if n > MAX_OBS {
            return err(
                ErrorKind::TooMany {
                    what: Counted::Observations,
                    limit: MAX_OBS,
                },
                "observations",
            );
        }
        for (what, len) in [("obs_low", m.obs_low.len()), ("obs_high", m.obs_high.len())] {
            if len != n {
                return err(
                    ErrorKind::LengthMismatch {
                        what,
                        expected: n,
                        found: len,
                    },
                    "observations",
                );
            }
        }
        if let Some(f) = &m.family
            && !valid_family(f)
        {
            return err(ErrorKind::InvalidName { name: f.clone() }, "family");
        }
        for (i, name) in m.obs_names.iter().enumerate() {
            if !valid_name(name) {
                return err(
                    ErrorKind::InvalidName { name: name.clone() },
                    format!("observations[{i}].name"),
                );
            }
            if m.obs_names[..i].contains(name) {
                return err(
                    ErrorKind::Duplicate {
                        what: format!("observation name `{name}`"),
                    },
                    format!("observations[{i}].name"),
                );
            }
            let (low, high) = (m.obs_low[i], m.obs_high[i]);
            if low.is_nan() || high.is_nan() || low > high {
                return err(
                    ErrorKind::InvalidBounds { low, high },
                    format!("observations[{i}]"),
                );
            }
        }

        let a = self.actions.len();
        if a == 0 {
            return err(ErrorKind::EmptyPolicy, "actions");
        }
        if a > MAX_ACTIONS {
            return err(
                ErrorKind::TooMany {
                    what: Counted::Actions,
                    limit: MAX_ACTIONS,
                },
                "actions",
            );
        }
        for (what, len) in [
            ("action_low", m.action_low.len()),
            ("action_high", m.action_high.len()),
        ] {
            if len != a {
                return err(
                    ErrorKind::LengthMismatch {
                        what,
                        expected: a,
                        found: len,
                    },
                    "action_bounds",
                );
            }
        }
        for i in 0..a {
            let (low, high) = (m.action_low[i], m.action_high[i]);
            if !(low.is_finite() && high.is_finite() && low < high) {
                return err(
                    ErrorKind::InvalidBounds { low, high },
                    format!("action_bounds[{i}]"),
                );
            }
        }

        if let Some(z) = &m.z {
            if z.len() > MAX_Z {
                return err(
                    ErrorKind::TooMany {
                        what: Counted::ContextValues,
                        limit: MAX_Z,
                    },
                    "z",
                );
            }
            if let Some(i) = z.iter().position(|v| !v.is_finite()) {
                return err(
                    ErrorKind::NotFinite { what: "the value" },
                    format!("z[{i}]"),
                );
            }
        }
        if m.task.len() > MAX_TASK_PARAMS {
            return err(
                ErrorKind::TooMany {
                    what: Counted::TaskParameters,
                    limit: MAX_TASK_PARAMS,
                },
                "task",
            );
        }
        for (i, (name, value)) in m.task.iter().enumerate() {
            if !valid_name(name) {
                return err(
                    ErrorKind::InvalidName { name: name.clone() },
                    format!("task[{i}].name"),
                );
            }
            if m.task[..i].iter().any(|(k, _)| k == name) {
                return err(
                    ErrorKind::Duplicate {
                        what: format!("task parameter `{name}`"),
                    },
                    format!("task[{i}].name"),
                );
            }
            if !value.is_finite() {
                return err(
                    ErrorKind::NotFinite { what: "the value" },
                    format!("task[{i}].value"),
                );
            }
        }

        let mut nodes = 0;
        for (i, e) in self.actions.iter().enumerate() {
            if !depth_at_most(e, MAX_DEPTH) {
                return err(
                    ErrorKind::TooDeep { limit: MAX_DEPTH },
                    format!("actions[{i}]"),
                );
            }
            nodes += e.node_count();
            if nodes > MAX_NODES {
                return err(
                    ErrorKind::TooMany {
                        what: Counted::Nodes,
                        limit: MAX_NODES,
                    },
                    format!("actions[{i}]"),
                );
            }
            check_expr(
                e,
                n,
                &NodePath {
                    parent: None,
                    index: i,
                },
            )?;
            // The text format folds constants (`1e300*1e300`, `0/0`): the folded values must be
            // finite too, so that every valid policy can be written as text.
            if e.canonical_checked().is_none() {
                return err(
                    ErrorKind::NotFinite {
                        what: "a constant folded by the canonical form",
                    },
                    format!("actions[{i}]"),
                );
            }
        }
        Ok(())
    }
}

/// Where a node is: `actions[i]` then `.args[k]` per level, kept on the stack and rendered only
/// for an error (validation runs on every parse and compile).
struct NodePath<'a> {
    parent: Option<&'a NodePath<'a>>,
    index: usize,
}

impl NodePath<'_> {
    fn render(&self, suffix: core::fmt::Arguments<'_>) -> String {
        fn write(p: &NodePath<'_>, out: &mut String) {
            match p.parent {
                None => {
                    let _ = core::fmt::Write::write_fmt(out, format_args!("actions[{}]", p.index));
                }
                Some(parent) => {
                    write(parent, out);
                    let _ = core::fmt::Write::write_fmt(out, format_args!(".args[{}]", p.index));
                }
            }
        }
        let mut out = String::new();
        write(self, &mut out);
        let _ = core::fmt::Write::write_fmt(&mut out, suffix);
        out
    }
}

/// Recursive checks of one (depth-checked) tree at `path`.
fn check_expr(e: &Expr, obs_dim: usize, path: &NodePath<'_>) -> Result<(), PolicyError> {
    let child = |index: usize, e: &Expr| {
        check_expr(
            e,
            obs_dim,
            &NodePath {
                parent: Some(path),
                index,
            },
        )
    };
    match e {
        Expr::Const(c) => {
            if !c.is_finite() {
                return err(
                    ErrorKind::NotFinite {
                        what: "the constant",
                    },
                    path.render(format_args!("")),
                );
            }
        }
        Expr::Var(i) => {
            if *i >= obs_dim {
                return err(
                    ErrorKind::VariableOutOfRange { index: *i, obs_dim },
                    path.render(format_args!(".var")),
                );
            }
        }
        Expr::Linear { terms, bias } => {
            if !bias.is_finite() {
                return err(
                    ErrorKind::NotFinite { what: "the bias" },
                    path.render(format_args!(".bias")),
                );
            }
            for (k, (w, t)) in terms.iter().enumerate() {
                if !w.is_finite() {
                    return err(
                        ErrorKind::NotFinite { what: "the weight" },
                        path.render(format_args!(".weights[{k}]")),
                    );
                }
                child(k, t)?;
            }
        }
        Expr::Call(op, args) => {
            if args.len() != op.arity() {
                return err(
                    ErrorKind::WrongArity {
                        function: op.name(),
                        expected: op.arity(),
                        found: args.len(),
                    },
                    path.render(format_args!(".args")),
                );
            }
            for (k, a) in args.iter().enumerate() {
                child(k, a)?;
            }
        }
        Expr::Product(a, b) | Expr::Quotient(a, b) => {
            child(0, a)?;
            child(1, b)?;
        }
    }
    Ok(())
}
