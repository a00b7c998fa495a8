//! The text parser: lines into statements, formulas into canonical expression trees.
//!
//! Statements are parsed line by line; a formula is parsed by recursive descent (one function
//! per precedence level of the grammar in [`super`]). Recursion only happens at parentheses and
//! call arguments, and that nesting is counted against [`MAX_DEPTH`]; the depth of each tree
//! built is checked against the same limit, so that a long chain like `x0*x1*x2*...` cannot
//! build a tree too deep to drop. Unary minus is a loop, not recursion.
//!
//! Every function returns the unparsed rest of the line on success, or a [`Fail`] holding the
//! rest of the line *where* the problem is, which [`parse_policy`] turns into a line and column.

use super::lex::{ident, integer, name, number_run, number_value, ws};
use crate::canon::LinearBuilder;
use crate::error::{Counted, ErrorKind, ParseError};
use crate::expr::Expr;
use crate::limits::{
    MAX_ACTIONS, MAX_DEPTH, MAX_NODES, MAX_OBS, MAX_TASK_PARAMS, MAX_TEXT_LEN, MAX_Z,
};
use crate::ops::Op;
use crate::policy::{FORMAT_VERSION, Metadata, Policy};
use crate::validate::{valid_family, valid_name};
use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;

/// A problem at `at`, the rest of the current line from the offending character on.
struct Fail<'a> {
    at: &'a str,
    kind: ErrorKind,
}

type PResult<'a, T> = Result<(&'a str, T), Fail<'a>>;

fn fail<'a, T>(at: &'a str, kind: ErrorKind) -> Result<T, Fail<'a>> {
    Err(Fail { at, kind })
}

fn expected<'a, T>(at: &'a str, what: &'static str) -> Result<T, Fail<'a>> {
    fail(
        at,
        ErrorKind::Expected {
            expected: what,
            found: at.chars().next(),
        },
    )
}

/// Consumes `c` after optional whitespace, or fails with "expected `what`".
fn expect_char<'a>(s: &'a str, c: char, what: &'static str) -> Result<&'a str, Fail<'a>> {
    let s = ws(s);
    match s.strip_prefix(c) {
        Some(rest) => Ok(rest),
        None => expected(s, what),
    }
}

/// Only whitespace may remain.
fn expect_end(s: &str) -> Result<(), Fail<'_>> {
    let s = ws(s);
    if s.is_empty() {
        Ok(())
    } else {
        expected(s, "the end of the line")
    }
}

/// The column (1-based, in characters) of `at` within `line`.
fn column(line: &str, at: &str) -> usize {
    let offset = line.len().saturating_sub(at.len());
    line.get(..offset)
        .map_or(1, |head| head.chars().count() + 1)
}

/// Parses the text format (see [`super`]).
pub(crate) fn parse_policy(text: &str) -> Result<Policy, ParseError> {
    if text.len() > MAX_TEXT_LEN {
        return Err(ParseError {
            kind: ErrorKind::TooLong {
                len: text.len(),
                limit: MAX_TEXT_LEN,
            },
            line: 1,
            column: 1,
        });
    }
    let mut state = State::default();
    let mut line_count = 0;
    for (i, raw) in text.split('\n').enumerate() {
        line_count = i + 1;
        let line = raw.strip_suffix('\r').unwrap_or(raw);
        // A comment runs to the end of the line; no token contains `#`.
        let content = line.find('#').map_or(line, |i| &line[..i]);
        state.line(content, line_count).map_err(|f| ParseError {
            column: column(content, f.at),
            kind: f.kind,
            line: line_count,
        })?;
    }
    state.finish(line_count + 1)
}

/// Everything read so far.
#[derive(Default)]
struct State {
    seen_version: bool,
    family: Option<String>,
    obs_names: Vec<String>,
    obs_low: Vec<f64>,
    obs_high: Vec<f64>,
    /// Action bounds with the line and column of their statement, for a late error.
    bounds: Vec<(f64, f64, usize, usize)>,
    z: Option<Vec<f64>>,
    task: Vec<(String, f64)>,
    actions: Vec<Expr>,
    nodes: usize,
}

impl State {
    /// One line, comment removed.
    fn line<'a>(&mut self, line: &'a str, line_no: usize) -> Result<(), Fail<'a>> {
        let s = ws(line);
        if s.is_empty() {
            return Ok(());
        }
        let Some((rest, word)) = ident(s) else {
            return expected(
                s,
                "a statement (`version:`, `family:`, `obs`, `action`, `z:`, `task` or \
                 `a<i> = tanh(...)`)",
            );
        };
        if !self.seen_version && word != "version" {
            return fail(s, ErrorKind::MissingVersion);
        }
        let is_formula = formula_index(word).is_some();
        if !is_formula && !self.actions.is_empty() {
            return fail(s, ErrorKind::MetadataAfterFormula);
        }
        match word {
            "version" => self.version(s, rest),
            "family" => self.family(s, rest),
            "obs" => self.obs(rest),
            "action" => self.action_bounds(line, s, rest, line_no),
            "z" => self.z(s, rest),
            "task" => self.task(rest),
            _ if is_formula => self.formula(s, rest),
            _ => expected(
                s,
                "a statement (`version:`, `family:`, `obs`, `action`, `z:`, `task` or \
                 `a<i> = tanh(...)`)",
            ),
        }
    }

    fn version<'a>(&mut self, start: &'a str, rest: &'a str) -> Result<(), Fail<'a>> {
        if self.seen_version {
            return fail(
                start,
                ErrorKind::Duplicate {
                    what: "version".into(),
                },
            );
        }
        let s = ws(expect_char(rest, ':', "`:`")?);
        let Some((rest, value)) = integer(s) else {
            return expected(s, "the format version number");
        };
        match value {
            Some(v) if v == u64::from(FORMAT_VERSION) => {}
            Some(v) => return fail(s, ErrorKind::UnsupportedVersion { found: v }),
            None => {
                let text = s[..s.len() - rest.len()].to_string();
                return fail(s, ErrorKind::InvalidNumber { text });
            }
        }
        self.seen_version = true;
        expect_end(rest)
    }

    fn family<'a>(&mut self, start: &'a str, rest: &'a str) -> Result<(), Fail<'a>> {
        if self.family.is_some() {
            return fail(
                start,
                ErrorKind::Duplicate {
                    what: "family".into(),
                },
            );
        }
        let s = ws(expect_char(rest, ':', "`:`")?);
        let Some((rest, family)) = name(s) else {
            return expected(s, "a family name");
        };
        if !valid_family(family) {
            return fail(
                s,
                ErrorKind::InvalidName {
                    name: family.into(),
                },
            );
        }
        self.family = Some(family.into());
        expect_end(rest)
    }

    /// `obs xI: [NAME] [in [LO, HI]]`
    fn obs<'a>(&mut self, rest: &'a str) -> Result<(), Fail<'a>> {
        let s = ws(rest);
        let index = self.obs_names.len();
        let rest = numbered(s, 'x', index, "obs x")?;
        if index >= MAX_OBS {
            return fail(
                s,
                ErrorKind::TooMany {
                    what: Counted::Observations,
                    limit: MAX_OBS,
                },
            );
        }
        let mut obs_name: Option<String> = None;
        let (mut low, mut high) = (f64::NEG_INFINITY, f64::INFINITY);
        let mut s = ws(rest);
        if let Some(after_colon) = s.strip_prefix(':') {
            s = ws(after_colon);
            if let Some((after, word)) = name(s)
                && word != "in"
            {
                if !valid_name(word) {
                    return fail(s, ErrorKind::InvalidName { name: word.into() });
                }
                if self.obs_names.iter().any(|n| n == word) {
                    return fail(
                        s,
                        ErrorKind::Duplicate {
                            what: format!("observation name `{word}`"),
                        },
                    );
                }
                obs_name = Some(word.into());
                s = ws(after);
            }
            if let Some(after) = keyword(s, "in") {
                let (after, (lo, hi)) = interval(after, s, false)?;
                (low, high) = (lo, hi);
                s = after;
            }
        }
        expect_end(s)?;
        let obs_name = obs_name.unwrap_or_else(|| format!("x{index}"));
        if self.obs_names.contains(&obs_name) {
            return fail(
                rest,
                ErrorKind::Duplicate {
                    what: format!("observation name `{obs_name}`"),
                },
            );
        }
        self.obs_names.push(obs_name);
        self.obs_low.push(low);
        self.obs_high.push(high);
        Ok(())
    }

    /// `action aI: in [LO, HI]`
    fn action_bounds<'a>(
        &mut self,
        line: &'a str,
        start: &'a str,
        rest: &'a str,
        line_no: usize,
    ) -> Result<(), Fail<'a>> {
        let s = ws(rest);
        let index = self.bounds.len();
        let rest = numbered(s, 'a', index, "action a")?;
        if index >= MAX_ACTIONS {
            return fail(
                s,
                ErrorKind::TooMany {
                    what: Counted::Actions,
                    limit: MAX_ACTIONS,
                },
            );
        }
        let s = ws(expect_char(rest, ':', "`:`")?);
        let Some(after) = keyword(s, "in") else {
            return expected(s, "`in [low, high]`");
        };
        let (rest, (low, high)) = interval(after, s, true)?;
        expect_end(rest)?;
        self.bounds.push((low, high, line_no, column(line, start)));
        Ok(())
    }

    /// `z: [V, V, ...]`
    fn z<'a>(&mut self, start: &'a str, rest: &'a str) -> Result<(), Fail<'a>> {
        if self.z.is_some() {
            return fail(start, ErrorKind::Duplicate { what: "z".into() });
        }
        let mut s = ws(expect_char(rest, ':', "`:`")?);
        s = expect_char(s, '[', "`[`")?;
        let mut values = Vec::new();
        if let Some(after) = ws(s).strip_prefix(']') {
            s = after;
        } else {
            loop {
                let at = ws(s);
                let (after, v) = signed_number(at, "a value of z")?;
                if values.len() >= MAX_Z {
                    return fail(
                        at,
                        ErrorKind::TooMany {
                            what: Counted::ContextValues,
                            limit: MAX_Z,
                        },
                    );
                }
                values.push(v);
                let after = ws(after);
                if let Some(a) = after.strip_prefix(',') {
                    s = a;
                } else if let Some(a) = after.strip_prefix(']') {
                    s = a;
                    break;
                } else {
                    return expected(after, "`,` or `]`");
                }
            }
        }
        expect_end(s)?;
        self.z = Some(values);
        Ok(())
    }

    /// `task NAME: V`
    fn task<'a>(&mut self, rest: &'a str) -> Result<(), Fail<'a>> {
        let s = ws(rest);
        let Some((after, key)) = name(s) else {
            return expected(s, "a task parameter name");
        };
        if !valid_name(key) {
            return fail(s, ErrorKind::InvalidName { name: key.into() });
        }
        if self.task.iter().any(|(k, _)| k == key) {
            return fail(
                s,
                ErrorKind::Duplicate {
                    what: format!("task parameter `{key}`"),
                },
            );
        }
        if self.task.len() >= MAX_TASK_PARAMS {
            return fail(
                s,
                ErrorKind::TooMany {
                    what: Counted::TaskParameters,
                    limit: MAX_TASK_PARAMS,
                },
            );
        }
        let after = ws(expect_char(after, ':', "`:`")?);
        let (after, value) = signed_number(after, "the parameter's value")?;
        expect_end(after)?;
        self.task.push((key.into(), value));
        Ok(())
    }

    /// `aI = tanh(EXPR)`
    fn formula<'a>(&mut self, start: &'a str, rest: &'a str) -> Result<(), Fail<'a>> {
        let index = self.actions.len();
        let found = formula_index(&start[..start.len() - rest.len()]);
        if found != Some(index) {
            return fail(
                start,
                ErrorKind::OutOfOrder {
                    expected: format!("formula a{index}"),
                    found: format!("a{}", &start[1..start.len() - rest.len()]),
                },
            );
        }
        if index >= MAX_ACTIONS {
            return fail(
                start,
                ErrorKind::TooMany {
                    what: Counted::Actions,
                    limit: MAX_ACTIONS,
                },
            );
        }
        let s = ws(expect_char(rest, '=', "`=`")?);
        let after_tanh = match ident(s) {
            Some((after, "tanh")) => after,
            _ => return fail(s, ErrorKind::MissingTanh),
        };
        let s = expect_char(after_tanh, '(', "`(` after `tanh`")?;
        let mut parser = ExprParser {
            obs_dim: self.obs_names.len(),
            nest: 0,
            work: 0,
        };
        let (s, Node { e: expr, .. }) = parser.sum(s)?;
        let s = expect_char(s, ')', "`)` closing `tanh(`")?;
        expect_end(s)?;
        self.nodes += expr.node_count();
        if self.nodes > MAX_NODES {
            return fail(
                start,
                ErrorKind::TooMany {
                    what: Counted::Nodes,
                    limit: MAX_NODES,
                },
            );
        }
        self.actions.push(expr);
        Ok(())
    }

    fn finish(self, end_line: usize) -> Result<Policy, ParseError> {
        let at_end = |kind| ParseError {
            kind,
            line: end_line,
            column: 1,
        };
        if !self.seen_version {
            return Err(at_end(ErrorKind::MissingVersion));
        }
        if self.actions.is_empty() {
            return Err(at_end(ErrorKind::EmptyPolicy));
        }
        if let Some(&(_, _, line, column)) = self.bounds.get(self.actions.len()) {
            return Err(ParseError {
                kind: ErrorKind::BoundsWithoutFormula {
                    action: self.actions.len(),
                },
                line,
                column,
            });
        }
        let n = self.actions.len();
        let bound = |i: usize| self.bounds.get(i).map_or((-1.0, 1.0), |b| (b.0, b.1));
        let meta = Metadata {
            family: self.family,
            obs_names: self.obs_names,
            obs_low: self.obs_low,
            obs_high: self.obs_high,
            action_low: (0..n).map(|i| bound(i).0).collect(),
            action_high: (0..n).map(|i| bound(i).1).collect(),
            z: self.z,
            task: self.task,
        };
        Ok(Policy {
            meta,
            actions: self.actions,
        })
    }
}

/// The index `I` of a formula name `aI`.
fn formula_index(word: &str) -> Option<usize> {
    let digits = word.strip_prefix('a')?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    Some(digits.parse().unwrap_or(usize::MAX))
}

/// `PREFIX INDEX` where the index must be `expected` (items come in order).
fn numbered<'a>(
    s: &'a str,
    prefix: char,
    expected: usize,
    what: &'static str,
) -> Result<&'a str, Fail<'a>> {
    let Some((rest, word)) = ident(s) else {
        return fail(
            s,
            ErrorKind::Expected {
                expected: if prefix == 'x' { "`x<i>`" } else { "`a<i>`" },
                found: s.chars().next(),
            },
        );
    };
    let digits = word.strip_prefix(prefix).unwrap_or("");
    let index = (!digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()))
        .then(|| digits.parse::<usize>().unwrap_or(usize::MAX));
    if index != Some(expected) {
        return fail(
            s,
            ErrorKind::OutOfOrder {
                expected: format!("{what}{expected}"),
                found: format!("{}{word}", &what[..what.len() - 1]),
            },
        );
    }
    Ok(rest)
}

/// The keyword `kw` as a whole word.
fn keyword<'a>(s: &'a str, kw: &str) -> Option<&'a str> {
    match ident(s) {
        Some((rest, word)) if word == kw => Some(rest),
        _ => None,
    }
}

/// `[LO, HI]`; `finite` for action bounds (which must be finite with `LO < HI`).
fn interval<'a>(s: &'a str, start: &'a str, finite: bool) -> PResult<'a, (f64, f64)> {
    let s = expect_char(s, '[', "`[`")?;
    let (s, low) = bound(ws(s))?;
    let s = expect_char(s, ',', "`,`")?;
    let (s, high) = bound(ws(s))?;
    let s = expect_char(s, ']', "`]`")?;
    let ok = if finite {
        low.is_finite() && high.is_finite() && low < high
    } else {
        low <= high
    };
    if !ok {
        return fail(start, ErrorKind::InvalidBounds { low, high });
    }
    Ok((s, (low, high)))
}

/// A bound: a signed number or `inf`.
fn bound(s: &str) -> PResult<'_, f64> {
    let (body, negative) = sign(s);
    if let Some(rest) = keyword(body, "inf") {
        let v = if negative {
            f64::NEG_INFINITY
        } else {
            f64::INFINITY
        };
        return Ok((rest, v));
    }
    signed_number(s, "a bound (a number, `inf` or `-inf`)")
}

/// An optional `+` or `-`, and whether it was `-`.
fn sign(s: &str) -> (&str, bool) {
    if let Some(r) = s.strip_prefix('-') {
        (ws(r), true)
    } else if let Some(r) = s.strip_prefix('+') {
        (ws(r), false)
    } else {
        (s, false)
    }
}

/// A finite number with an optional sign.
fn signed_number<'a>(s: &'a str, what: &'static str) -> PResult<'a, f64> {
    let (body, negative) = sign(s);
    if !body.starts_with(|c: char| c.is_ascii_digit() || c == '.') {
        return expected(body, what);
    }
    let (rest, v) = number(body)?;
    Ok((rest, if negative { -v } else { v }))
}

/// An unsigned finite number; `s` starts with a digit or `.`.
fn number(s: &str) -> PResult<'_, f64> {
    let (run, rest) = number_run(s);
    match number_value(run) {
        Some(v) if v.is_finite() => Ok((rest, v)),
        Some(_) => fail(s, ErrorKind::NotFinite { what: "the number" }),
        None => fail(s, ErrorKind::InvalidNumber { text: run.into() }),
    }
}

/// Most terms copied while scaling and merging linear combinations of one formula: keeps
/// adversarial inputs like `(x0 + ... + x9999)*0.5*2*0.5*2...` linear-time.
const MAX_WORK: usize = 1 << 24;

/// An expression being built, with its depth: exact for what the printer writes, an upper
/// bound when folding collapses a written node (`1*(x0)`), so computing it never needs a walk.
struct Node {
    e: Expr,
    depth: usize,
}

impl Node {
    fn leaf(e: Expr) -> Self {
        Node { e, depth: 1 }
    }

    fn is_linear(&self) -> bool {
        matches!(self.e, Expr::Linear { .. })
    }
}

/// The recursive-descent expression parser of one formula.
struct ExprParser {
    obs_dim: usize,
    /// Current nesting of parentheses and calls.
    nest: usize,
    /// Terms copied so far (see [`MAX_WORK`]).
    work: usize,
}

impl ExprParser {
    /// `EXPR = TERM { ("+" | "-") TERM }`
    fn sum<'a>(&mut self, s: &'a str) -> PResult<'a, Node> {
        let start = ws(s);
        let (mut s, first) = self.term(start)?;
        let mut sum: Option<(LinearBuilder, usize)> = None;
        let mut pending = Some(first);
        loop {
            let t = ws(s);
            let negative = match t.chars().next() {
                Some('+') => false,
                Some('-') => true,
                _ => break,
            };
            let (builder, deepest) = sum.get_or_insert_with(|| (LinearBuilder::new(), 0));
            if let Some(first) = pending.take() {
                self.charge(&first.e, t)?;
                *deepest = (*deepest).max(term_depth(&first));
                builder.add(first.e, false);
            }
            let (rest, next) = self.term(&t[1..])?;
            self.charge(&next.e, t)?;
            *deepest = (*deepest).max(term_depth(&next));
            builder.add(next.e, negative);
            s = rest;
        }
        match (sum, pending) {
            (None, Some(n)) => Ok((s, n)),
            (Some((b, deepest)), _) => {
                let e = b.finish();
                check_finite_constant(&e, start)?;
                check_finite_weights(&e, start)?;
                let depth = match e {
                    Expr::Const(_) => 1,
                    Expr::Linear { .. } => deepest + 1,
                    _ => deepest,
                };
                check_depth(depth, start)?;
                Ok((s, Node { e, depth }))
            }
            (None, None) => expected(start, "an expression"),
        }
    }

    /// `TERM = UNARY { ("*" | "/") UNARY }`
    fn term<'a>(&mut self, s: &'a str) -> PResult<'a, Node> {
        let (mut s, mut acc) = self.unary(s)?;
        loop {
            let t = ws(s);
            let divide = match t.chars().next() {
                Some('*') => false,
                Some('/') => true,
                _ => break,
            };
            let (rest, rhs) = self.unary(&t[1..])?;
            self.charge(&acc.e, t)?;
            self.charge(&rhs.e, t)?;
            // Which operand a constant scales, if one does: decided before the move.
            let acc_const = matches!(acc.e, Expr::Const(_));
            let (da, la) = (acc.depth, acc.is_linear());
            let (db, lb) = (rhs.depth, rhs.is_linear());
            let e = if divide {
                Expr::over(acc.e, rhs.e)
            } else {
                Expr::times(acc.e, rhs.e)
            };
            check_finite_constant(&e, t)?;
            check_finite_weights(&e, t)?;
            let depth = match &e {
                Expr::Const(_) => 1,
                Expr::Product(..) | Expr::Quotient(..) => 1 + da.max(db),
                r => {
                    // A constant scaled the other operand: a linear combination keeps its
                    // shape, anything else is wrapped in one.
                    let (d, linear) = if acc_const { (db, lb) } else { (da, la) };
                    if matches!(r, Expr::Linear { .. }) && !linear {
                        d + 1
                    } else {
                        d
                    }
                }
            };
            check_depth(depth, t)?;
            acc = Node { e, depth };
            s = rest;
        }
        Ok((s, acc))
    }

    /// `UNARY = { "-" } PRIMARY`, as a loop: an even number of signs cancels exactly.
    fn unary<'a>(&mut self, s: &'a str) -> PResult<'a, Node> {
        let start = ws(s);
        let mut s = start;
        let mut negative = false;
        while let Some(rest) = s.strip_prefix('-') {
            negative = !negative;
            s = ws(rest);
        }
        let (rest, n) = self.primary(s)?;
        if !negative {
            return Ok((rest, n));
        }
        self.charge(&n.e, start)?;
        let (d, linear) = (n.depth, n.is_linear());
        let e = n.e.negated();
        let depth = match e {
            Expr::Const(_) => 1,
            Expr::Linear { .. } if !linear => d + 1,
            _ => d,
        };
        check_depth(depth, start)?;
        Ok((rest, Node { e, depth }))
    }

    /// `PRIMARY = NUMBER | "x" DIGITS | FUNC "(" EXPR { "," EXPR } ")" | "(" EXPR ")"`
    fn primary<'a>(&mut self, s: &'a str) -> PResult<'a, Node> {
        let s = ws(s);
        let Some(first) = s.chars().next() else {
            return expected(s, "an operand (a number, `x<i>`, a call or `(`)");
        };
        if first == '(' {
            self.enter(s)?;
            let (rest, n) = self.sum(&s[1..])?;
            let rest = expect_char(rest, ')', "`)`")?;
            self.nest -= 1;
            return Ok((rest, n));
        }
        if first.is_ascii_digit() || first == '.' {
            let (rest, v) = number(s)?;
            return Ok((rest, Node::leaf(Expr::Const(v))));
        }
        let Some((rest, word)) = ident(s) else {
            return expected(s, "an operand (a number, `x<i>`, a call or `(`)");
        };
        let after = ws(rest);
        if let Some(args_start) = after.strip_prefix('(') {
            return self.call(s, word, after, args_start);
        }
        if let Some(digits) = word.strip_prefix('x')
            && !digits.is_empty()
            && digits.bytes().all(|b| b.is_ascii_digit())
        {
            let Ok(index) = digits.parse::<usize>() else {
                return fail(s, ErrorKind::UnknownVariable { name: word.into() });
            };
            if index >= self.obs_dim {
                return fail(
                    s,
                    ErrorKind::VariableOutOfRange {
                        index,
                        obs_dim: self.obs_dim,
                    },
                );
            }
            return Ok((rest, Node::leaf(Expr::Var(index))));
        }
        if word == "tanh" || Op::from_name(word).is_some() {
            return expected(after, "`(` after the function name");
        }
        fail(s, ErrorKind::UnknownVariable { name: word.into() })
    }

    /// `FUNC "(" EXPR { "," EXPR } ")"`; `s` is at the name, `paren` at `(`.
    fn call<'a>(
        &mut self,
        s: &'a str,
        word: &str,
        paren: &'a str,
        args_start: &'a str,
    ) -> PResult<'a, Node> {
        if word == "tanh" {
            return fail(s, ErrorKind::MisplacedTanh);
        }
        let Some(op) = Op::from_name(word) else {
            return fail(s, ErrorKind::UnknownFunction { name: word.into() });
        };
        self.enter(paren)?;
        let mut args = Vec::with_capacity(op.arity());
        let mut deepest = 0;
        let mut rest = args_start;
        loop {
            let (after, arg) = self.sum(rest)?;
            deepest = deepest.max(arg.depth);
            args.push(arg.e);
            let after = ws(after);
            if let Some(a) = after.strip_prefix(',') {
                rest = a;
            } else if let Some(a) = after.strip_prefix(')') {
                rest = a;
                break;
            } else {
                return expected(after, "`,` or `)`");
            }
        }
        self.nest -= 1;
        if args.len() != op.arity() {
            return fail(
                s,
                ErrorKind::WrongArity {
                    function: op.name(),
                    expected: op.arity(),
                    found: args.len(),
                },
            );
        }
        check_depth(deepest + 1, s)?;
        Ok((
            rest,
            Node {
                e: Expr::call(op, args),
                depth: deepest + 1,
            },
        ))
    }

    /// One level deeper into parentheses or a call.
    fn enter<'a>(&mut self, at: &'a str) -> Result<(), Fail<'a>> {
        self.nest += 1;
        if self.nest > MAX_DEPTH {
            return fail(at, ErrorKind::TooDeep { limit: MAX_DEPTH });
        }
        Ok(())
    }

    /// Counts the terms a scale or merge of `e` will copy.
    fn charge<'a>(&mut self, e: &Expr, at: &'a str) -> Result<(), Fail<'a>> {
        if let Expr::Linear { terms, .. } = e {
            self.work += terms.len();
            if self.work > MAX_WORK {
                return fail(
                    at,
                    ErrorKind::TooMany {
                        what: Counted::Nodes,
                        limit: MAX_NODES,
                    },
                );
            }
        }
        Ok(())
    }
}

/// The depth a summand contributes to the sum it is added to: a linear combination is merged
/// (its terms become the sum's), a constant goes to the bias.
fn term_depth(n: &Node) -> usize {
    match n.e {
        Expr::Const(_) => 0,
        Expr::Linear { .. } => n.depth - 1,
        _ => n.depth,
    }
}

fn check_depth(depth: usize, at: &str) -> Result<(), Fail<'_>> {
    if depth > MAX_DEPTH {
        return fail(at, ErrorKind::TooDeep { limit: MAX_DEPTH });
    }
    Ok(())
}

/// Folding `1e300*1e300` or `1e308 + 1e308` overflows.
fn check_finite_constant<'a>(e: &Expr, at: &'a str) -> Result<(), Fail<'a>> {
    if let Expr::Const(c) = e
        && !c.is_finite()
    {
        return fail(
            at,
            ErrorKind::NotFinite {
                what: "the folded constant",
            },
        );
    }
    Ok(())
}

/// Scaling by a constant can overflow a weight or bias (`1e300*(1e300*x0 + 1)`).
fn check_finite_weights<'a>(e: &Expr, at: &'a str) -> Result<(), Fail<'a>> {
    if let Expr::Linear { terms, bias } = e
        && (!bias.is_finite() || terms.iter().any(|(w, _)| !w.is_finite()))
    {
        return fail(
            at,
            ErrorKind::NotFinite {
                what: "a weight after folding constants",
            },
        );
    }
    Ok(())
}
