//! The text parser: lines into statements, formulas into canonical expression trees.
//!
//! Statements are parsed line by line; a formula is parsed by recursive descent (one function
//! per precedence level of the grammar in [`super`]). Recursion only happens at parentheses and
//! call arguments, and that nesting is counted against [`MAX_DEPTH`]; the depth of each tree
//! built is checked against the same limit, so that a long chain like `x0*x1*x2*...` cannot
//! build a tree too deep to drop. Unary minus is a loop, not recursion.
//!
//! Every statement function returns the unparsed rest of the line on success (the expression
//! parser keeps it in a cursor instead, see [`ExprParser::rest`]), or a [`Fail`] holding the
//! rest of the line *where* the problem is, which [`parse_policy`] turns into a line and column.
//!
//! Most of the parser's time goes to moving results up through the levels of the grammar, to
//! the allocator, and to scanning bytes, so the code keeps results small (a boxed [`Fail`], a
//! [`Node`] returned as it came where a level adds nothing), allocates only what the tree
//! keeps (see [`Node::weight`]), and scans tokens and lines as bytes.

use super::lex::{self, ident, integer, name, numbered_index, ws};
use crate::canon::LinearBuilder;
use crate::error::{Counted, ErrorKind, ParseError};
use crate::expr::Expr;
use crate::limits::{
    MAX_ACTIONS, MAX_DEPTH, MAX_NODES, MAX_OBS, MAX_TASK_PARAMS, MAX_TEXT_LEN, MAX_Z,
};
use crate::ops::Op;
use crate::policy::{FORMAT_VERSION, Metadata, Policy};
use crate::validate::{valid_family, valid_name};
use alloc::boxed::Box;
use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;

/// A problem at `at`, the rest of the current line from the offending character on.
///
/// Boxed: every parsing function returns a `Result` with a `Fail` inside, and a one-pointer
/// error keeps those results as small as their values (errors are rare, the allocation cheap
/// next to building the message). With the position and kind inline, every result was at
/// least 64 bytes and copying them between the levels of the grammar was a tenth of the time.
struct Fail<'a>(Box<Failure<'a>>);

/// What a [`Fail`] holds.
struct Failure<'a> {
    at: &'a str,
    kind: ErrorKind,
}

type PResult<'a, T> = Result<(&'a str, T), Fail<'a>>;

fn fail<'a, T>(at: &'a str, kind: ErrorKind) -> Result<T, Fail<'a>> {
    Err(Fail(Box::new(Failure { at, kind })))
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

/// Consumes the ASCII character `c` after optional whitespace, or fails with "expected
/// `what`". Always inlined: it runs between most tokens of the metadata, and the call cost
/// more than its work.
#[inline(always)]
fn expect_char<'a>(s: &'a str, c: u8, what: &'static str) -> Result<&'a str, Fail<'a>> {
    let s = ws(s);
    if s.as_bytes().first() == Some(&c) {
        Ok(&s[1..])
    } else {
        expected(s, what)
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
    let mut unread = Some(text);
    while let Some(text) = unread {
        let (content, rest) = next_line(text);
        unread = rest;
        line_count += 1;
        state.line(content, line_count).map_err(|f| ParseError {
            column: column(content, f.0.at),
            kind: f.0.kind,
            line: line_count,
        })?;
    }
    state.finish(text)
}

/// The 1-based line and column just after the end of `text`, on its last line: a final line
/// break (`\n` or `\r\n`) ends the last line rather than starting another one. An error about
/// what is missing at the end (no version, no formula) points here.
fn end_position(text: &str) -> (usize, usize) {
    let (line, _) = crate::json::end_position(text.as_bytes());
    let body = text.strip_suffix('\n').unwrap_or(text);
    let body = body.strip_suffix('\r').unwrap_or(body);
    let last = body.rfind('\n').map_or(body, |i| &body[i + 1..]);
    (line, last.chars().count() + 1)
}

/// The first line of `text` without its comment and line end, and the text after its `\n`
/// (`None` after the last line). A comment runs from `#` to the end of the line (no token
/// contains `#`). One scan finds the end of the content, whichever of `#` and `\n` it is,
/// rather than one search for the line end and one for a comment in every line.
fn next_line(text: &str) -> (&str, Option<&str>) {
    let bytes = text.as_bytes();
    match line_break_or_comment(bytes) {
        Some(i) if bytes[i] == b'#' => {
            let rest = text[i..].find('\n').map(|j| &text[i + j + 1..]);
            (&text[..i], rest)
        }
        Some(i) => {
            let line = &text[..i];
            (
                line.strip_suffix('\r').unwrap_or(line),
                Some(&text[i + 1..]),
            )
        }
        None => (text.strip_suffix('\r').unwrap_or(text), None),
    }
}

/// The index of the first `\n` or `#` in `bytes`. Blocks of 16 bytes with neither are
/// skipped whole: the test of a block has no early exit, so the compiler makes it a few vector
/// instructions instead of a branch per byte.
fn line_break_or_comment(bytes: &[u8]) -> Option<usize> {
    let stops = |b: u8| b == b'\n' || b == b'#';
    let mut start = 0;
    for block in bytes.chunks_exact(16) {
        if block.iter().fold(false, |found, &b| found | stops(b)) {
            break;
        }
        start += 16;
    }
    bytes[start..]
        .iter()
        .position(|&b| stops(b))
        .map(|i| start + i)
}

/// Everything read so far.
#[derive(Default)]
struct State {
    seen_version: bool,
    family: Option<String>,
    /// Each observation's name and bounds, split into the three lists of [`Metadata`] at the
    /// end: one vector grows while the lines are read instead of three.
    obs: Vec<(String, f64, f64)>,
    /// The observation names seen, as bits of [`name_bit`]: a name whose bit is clear is new,
    /// so the names are compared only when a duplicate is possible (comparing each name with
    /// all those before it took about a tenth of the time of an `obs` line).
    obs_name_bits: u64,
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
        let s = ws(expect_char(rest, b':', "`:`")?);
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
        let s = ws(expect_char(rest, b':', "`:`")?);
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
        let index = self.obs.len();
        let rest = numbered(s, b'x', index, "obs x")?;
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
                if self.has_obs_name(word) {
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
        let obs_name = match obs_name {
            // A written name was checked against the others above.
            Some(written) => written,
            None => {
                let default = format!("x{index}");
                if self.has_obs_name(&default) {
                    return fail(
                        rest,
                        ErrorKind::Duplicate {
                            what: format!("observation name `{default}`"),
                        },
                    );
                }
                default
            }
        };
        self.obs_name_bits |= name_bit(&obs_name);
        self.obs.push((obs_name, low, high));
        Ok(())
    }

    /// Whether an observation read so far is named `name`.
    fn has_obs_name(&self, name: &str) -> bool {
        self.obs_name_bits & name_bit(name) != 0 && self.obs.iter().any(|(n, ..)| n == name)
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
        let rest = numbered(s, b'a', index, "action a")?;
        if index >= MAX_ACTIONS {
            return fail(
                s,
                ErrorKind::TooMany {
                    what: Counted::Actions,
                    limit: MAX_ACTIONS,
                },
            );
        }
        let s = ws(expect_char(rest, b':', "`:`")?);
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
        let mut s = ws(expect_char(rest, b':', "`:`")?);
        s = expect_char(s, b'[', "`[`")?;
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
        let after = ws(expect_char(after, b':', "`:`")?);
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
        let s = ws(expect_char(rest, b'=', "`=`")?);
        let after_tanh = match ident(s) {
            Some((after, "tanh")) => after,
            _ => return fail(s, ErrorKind::MissingTanh),
        };
        let s = expect_char(after_tanh, b'(', "`(` after `tanh`")?;
        let mut parser = ExprParser {
            rest: s,
            obs_dim: self.obs.len(),
            nest: 0,
            work: 0,
            written: MAX_NODES - self.nodes,
            deferred: None,
        };
        let parsed = parser.sum().and_then(|n| {
            let s = expect_char(parser.rest, b')', "`)` closing `tanh(`")?;
            expect_end(s)?;
            Ok(n)
        });
        let expr = parser.finish(parsed)?.into_expr();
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

    fn finish(mut self, text: &str) -> Result<Policy, ParseError> {
        let at_end = |kind| {
            let (line, column) = end_position(text);
            ParseError { kind, line, column }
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
            obs_low: self.obs.iter().map(|o| o.1).collect(),
            obs_high: self.obs.iter().map(|o| o.2).collect(),
            // Drained: collecting `into_iter()` would reuse the triples' larger buffer.
            obs_names: self.obs.drain(..).map(|o| o.0).collect(),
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

/// The bit of a 64-bit set that stands for `name` (a hash of its length and last byte).
fn name_bit(name: &str) -> u64 {
    let last = name.as_bytes().last().copied().unwrap_or(0);
    1 << ((name.len() * 7 + usize::from(last)) % 64)
}

/// The index `I` of a formula name `aI`.
fn formula_index(word: &str) -> Option<usize> {
    numbered_index(word, b'a').map(|i| i.unwrap_or(usize::MAX))
}

/// `PREFIX INDEX` where the index must be `expected` (items come in order).
fn numbered<'a>(
    s: &'a str,
    prefix: u8,
    expected: usize,
    what: &'static str,
) -> Result<&'a str, Fail<'a>> {
    let Some((rest, word)) = ident(s) else {
        return fail(
            s,
            ErrorKind::Expected {
                expected: if prefix == b'x' { "`x<i>`" } else { "`a<i>`" },
                found: s.chars().next(),
            },
        );
    };
    let index = numbered_index(word, prefix).map(|i| i.unwrap_or(usize::MAX));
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
    let s = expect_char(s, b'[', "`[`")?;
    let (s, low) = bound(ws(s))?;
    let s = expect_char(s, b',', "`,`")?;
    let (s, high) = bound(ws(s))?;
    let s = expect_char(s, b']', "`]`")?;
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
    signed(body, negative, "a bound (a number, `inf` or `-inf`)")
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
    signed(body, negative, what)
}

/// The finite number `body`, after a sign that was `-` if `negative`.
fn signed<'a>(body: &'a str, negative: bool, what: &'static str) -> PResult<'a, f64> {
    if !body
        .as_bytes()
        .first()
        .is_some_and(|&b| b.is_ascii_digit() || b == b'.')
    {
        return expected(body, what);
    }
    let (rest, v) = number(body)?;
    Ok((rest, if negative { -v } else { v }))
}

/// An unsigned finite number; `s` starts with a digit or `.`.
fn number(s: &str) -> PResult<'_, f64> {
    let (run, value, rest) = lex::number(s);
    match value {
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
///
/// A node is 64 bytes, and each level of the grammar that takes one out of a callee's
/// `Result` and puts it into its own copies it, reading back right away what was just
/// written field by field (a stall on store forwarding); so a level that adds nothing to a
/// node returns the callee's `Result` as it is (`unary` without a sign, `sum` of one term).
struct Node {
    e: Expr,
    /// `None`: the node is `e`. `Some(w)`: it is `w*e`, the one-term combination
    /// `Expr::Linear { terms: vec![(w, e)], bias: 0.0 }` that [`Expr::times`] makes of a
    /// constant `w` (not 0 or 1) and an `e` that is neither a constant nor a combination, not
    /// yet allocated: most such products (`0.5*x3`, `1.2*sin(...)`) are terms of a sum, whose
    /// builder would only copy the term out of the combination and free it. Anything else
    /// takes [`Node::into_expr`].
    weight: Option<f64>,
    depth: usize,
}

impl Node {
    fn new(e: Expr, depth: usize) -> Self {
        Node {
            e,
            weight: None,
            depth,
        }
    }

    fn leaf(e: Expr) -> Self {
        Node::new(e, 1)
    }

    /// Whether the node is a weight not yet applied (see [`Node::weight`]).
    fn is_scaled(&self) -> bool {
        self.weight.is_some()
    }

    fn is_linear(&self) -> bool {
        self.is_scaled() || matches!(self.e, Expr::Linear { .. })
    }

    fn is_const(&self) -> bool {
        self.constant().is_some()
    }

    /// The value of a constant node.
    fn constant(&self) -> Option<f64> {
        match self.e {
            Expr::Const(c) if !self.is_scaled() => Some(c),
            _ => None,
        }
    }

    /// The number of terms if the node is a linear combination, or 0.
    fn term_count(&self) -> usize {
        match &self.e {
            _ if self.is_scaled() => 1,
            Expr::Linear { terms, .. } => terms.len(),
            _ => 0,
        }
    }

    /// The expression, with a pending weight applied.
    fn into_expr(self) -> Expr {
        match self.weight {
            Some(w) => Expr::Linear {
                terms: alloc::vec![(w, self.e)],
                bias: 0.0,
            },
            None => self.e,
        }
    }

    /// Adds the node (or its negation) to a sum.
    fn add_to(self, sum: &mut LinearBuilder, negative: bool) {
        match self.weight {
            Some(w) => sum.add_term(w, self.e, negative),
            None => sum.add(self.e, negative),
        }
    }
}

/// `a * b` as [`Expr::times`] builds it, with a one-term result left as a pending weight
/// (see [`Node::weight`]); the depth is left to the caller. The weight is taken straight from
/// the nodes, not by way of `Expr::times`, so the common `0.5*x3` moves `x3` once.
fn times(a: Node, b: Node) -> Node {
    let (w, e) = match (a.constant(), b.constant()) {
        (Some(w), None) if !b.is_scaled() && b.e.scales_into_one_term(w) => (w, b.e),
        (None, Some(w)) if !a.is_scaled() && a.e.scales_into_one_term(w) => (w, a.e),
        _ => return Node::new(Expr::times(a.into_expr(), b.into_expr()), 0),
    };
    Node {
        e,
        weight: Some(w),
        depth: 0,
    }
}

/// The recursive-descent expression parser of one formula.
struct ExprParser<'a> {
    /// The unparsed rest of the line. Each function below parses from here and leaves it after
    /// what it read: a cursor rather than a rest returned with every node, which keeps the
    /// results that move up through the levels of the grammar small (see [`Node`]).
    rest: &'a str,
    obs_dim: usize,
    /// Current nesting of parentheses and calls.
    nest: usize,
    /// Terms copied so far (see [`MAX_WORK`]).
    work: usize,
    /// How many more variables and calls the formula may write: the policy's nodes left under
    /// [`MAX_NODES`]. Every written variable and call is a node of the tree unless folding drops
    /// it (`0*x0`), so this refuses a formula past the limit while it is read, before a sum of
    /// a million terms or a call of a million arguments is built (the memory ceiling of
    /// [`crate::limits::MAX_PARSE_MEMORY`]).
    written: usize,
    /// The first semantic error of the formula (an unknown name, a variable beyond the
    /// observation size, a call with the wrong arity), kept while parsing goes on: a syntax
    /// error anywhere in the formula is the more useful report, because fixing the name first
    /// would only reveal it (see [`ExprParser::finish`]).
    deferred: Option<Fail<'a>>,
}

impl<'a> ExprParser<'a> {
    /// Records a semantic error at `at` (the first one wins) and returns the operand that stands
    /// in for the bad one, so that parsing can check the rest of the formula's syntax. The
    /// stand-in is a variable, never a constant: it folds into nothing, so it cannot cause an
    /// error of its own.
    fn defer(&mut self, at: &'a str, kind: ErrorKind) -> Node {
        if self.deferred.is_none() {
            self.deferred = Some(Fail(Box::new(Failure { at, kind })));
        }
        Node::leaf(Expr::Var(0))
    }

    /// The outcome of a formula parsed up to `result`: a syntax error (a token or number that
    /// does not parse) is reported first; otherwise the first semantic error, which comes
    /// before anything else that stopped the parser (a limit, a constant that overflows).
    fn finish<T>(&mut self, result: Result<T, Fail<'a>>) -> Result<T, Fail<'a>> {
        match (result, self.deferred.take()) {
            (Err(f), _)
                if matches!(
                    f.0.kind,
                    ErrorKind::Expected { .. } | ErrorKind::InvalidNumber { .. }
                ) =>
            {
                Err(f)
            }
            (_, Some(d)) => Err(d),
            (result, None) => result,
        }
    }

    /// `EXPR = TERM { ("+" | "-") TERM }`
    fn sum(&mut self) -> Result<Node, Fail<'a>> {
        let start = ws(self.rest);
        self.rest = start;
        let first = self.term();
        let t = ws(self.rest);
        if first.is_err() || !matches!(t.as_bytes().first(), Some(b'+' | b'-')) {
            // A single term is the sum, returned as it is (see [`Node`]).
            return first;
        }
        let first = first?;
        self.charge(&first, t)?;
        let mut deepest = term_depth(&first);
        let mut builder = LinearBuilder::new();
        first.add_to(&mut builder, false);
        loop {
            let t = ws(self.rest);
            let negative = match t.as_bytes().first() {
                Some(b'+') => false,
                Some(b'-') => true,
                _ => break,
            };
            self.rest = &t[1..];
            let next = self.term()?;
            self.charge(&next, t)?;
            deepest = deepest.max(term_depth(&next));
            next.add_to(&mut builder, negative);
        }
        let n = Node::new(builder.finish(), 0);
        check_finite_constant(&n.e, start)?;
        check_finite_weights(&n, start)?;
        let depth = match n.e {
            Expr::Const(_) => 1,
            Expr::Linear { .. } => deepest + 1,
            _ => deepest,
        };
        check_depth(depth, start)?;
        Ok(Node { depth, ..n })
    }

    /// `TERM = UNARY { ("*" | "/") UNARY }`
    fn term(&mut self) -> Result<Node, Fail<'a>> {
        let mut acc = self.unary()?;
        loop {
            let t = ws(self.rest);
            let divide = match t.as_bytes().first() {
                Some(b'*') => false,
                Some(b'/') => true,
                _ => break,
            };
            self.rest = &t[1..];
            let rhs = self.unary()?;
            self.charge(&acc, t)?;
            self.charge(&rhs, t)?;
            // Which operand a constant scales, if one does: decided before the move.
            let acc_const = acc.is_const();
            let (da, la) = (acc.depth, acc.is_linear());
            let (db, lb) = (rhs.depth, rhs.is_linear());
            let product = if divide {
                Node::new(Expr::over(acc.into_expr(), rhs.into_expr()), 0)
            } else {
                times(acc, rhs)
            };
            check_finite_constant(&product.e, t)?;
            check_finite_weights(&product, t)?;
            let depth = match product.e {
                // `w*e`: the operand `e` (not a combination) wrapped in a combination.
                _ if product.is_scaled() => 1 + if acc_const { db } else { da },
                Expr::Const(_) => 1,
                Expr::Product(..) | Expr::Quotient(..) => 1 + da.max(db),
                _ => {
                    // A constant scaled the other operand: a linear combination keeps its
                    // shape, anything else is wrapped in one.
                    let (d, linear) = if acc_const { (db, lb) } else { (da, la) };
                    if product.is_linear() && !linear {
                        d + 1
                    } else {
                        d
                    }
                }
            };
            check_depth(depth, t)?;
            acc = Node { depth, ..product };
        }
        Ok(acc)
    }

    /// `UNARY = { "-" } PRIMARY`, as a loop: an even number of signs cancels exactly.
    fn unary(&mut self) -> Result<Node, Fail<'a>> {
        let start = ws(self.rest);
        let mut s = start;
        let mut negative = false;
        while let Some(rest) = s.strip_prefix('-') {
            negative = !negative;
            s = ws(rest);
        }
        self.rest = s;
        let n = self.primary();
        if !negative {
            // Returned as it is, not taken out and put back: see [`Node`].
            return n;
        }
        let n = n?;
        self.charge(&n, start)?;
        let (d, linear) = (n.depth, n.is_linear());
        let e = n.into_expr().negated();
        let depth = match e {
            Expr::Const(_) => 1,
            Expr::Linear { .. } if !linear => d + 1,
            _ => d,
        };
        check_depth(depth, start)?;
        Ok(Node::new(e, depth))
    }

    /// `PRIMARY = NUMBER | "x" DIGITS | FUNC "(" EXPR { "," EXPR } ")" | "(" EXPR ")"`, from
    /// the cursor, where [`ExprParser::unary`] left it after the blanks.
    fn primary(&mut self) -> Result<Node, Fail<'a>> {
        let s = self.rest;
        let Some(&first) = s.as_bytes().first() else {
            return expected(s, "an operand (a number, `x<i>`, a call or `(`)");
        };
        if first == b'(' {
            self.enter(s)?;
            self.rest = &s[1..];
            let n = self.sum()?;
            self.rest = expect_char(self.rest, b')', "`)`")?;
            self.nest -= 1;
            return Ok(n);
        }
        if first.is_ascii_digit() || first == b'.' {
            let (rest, v) = number(s)?;
            self.rest = rest;
            return Ok(Node::leaf(Expr::Const(v)));
        }
        let Some((rest, word)) = ident(s) else {
            return expected(s, "an operand (a number, `x<i>`, a call or `(`)");
        };
        let after = ws(rest);
        if let Some(args_start) = after.strip_prefix('(') {
            self.rest = args_start;
            return self.call(s, word, after);
        }
        if word == "tanh" || Op::from_name(word).is_some() {
            return expected(after, "`(` after the function name");
        }
        self.rest = rest;
        let index = match numbered_index(word, b'x') {
            Some(Some(index)) if index < self.obs_dim => {
                self.write(s)?;
                return Ok(Node::leaf(Expr::Var(index)));
            }
            Some(Some(index)) => ErrorKind::VariableOutOfRange {
                index,
                obs_dim: self.obs_dim,
            },
            _ => ErrorKind::UnknownVariable { name: word.into() },
        };
        Ok(self.defer(s, index))
    }

    /// `FUNC "(" EXPR { "," EXPR } ")"`; `s` is at the name, `paren` at `(`, the cursor after
    /// it.
    fn call(&mut self, s: &'a str, word: &str, paren: &'a str) -> Result<Node, Fail<'a>> {
        let op = match Op::from_name(word) {
            Some(op) => Some(op),
            None if word == "tanh" => {
                self.defer(s, ErrorKind::MisplacedTanh);
                None
            }
            None => {
                self.defer(s, ErrorKind::UnknownFunction { name: word.into() });
                None
            }
        };
        self.write(s)?;
        self.enter(paren)?;
        // Arguments past the operator's arity are parsed for their syntax and counted, not kept.
        let arity = op.map_or(0, Op::arity);
        let mut args = Vec::with_capacity(arity);
        let mut found = 0;
        let mut deepest = 0;
        loop {
            let arg = self.sum()?;
            deepest = deepest.max(arg.depth);
            found += 1;
            if args.len() < arity {
                args.push(arg.into_expr());
            }
            let after = ws(self.rest);
            if let Some(a) = after.strip_prefix(',') {
                self.rest = a;
            } else if let Some(a) = after.strip_prefix(')') {
                self.rest = a;
                break;
            } else {
                return expected(after, "`,` or `)`");
            }
        }
        self.nest -= 1;
        let Some(op) = op else {
            // Already deferred: the arguments were parsed for their syntax only.
            return Ok(Node::leaf(Expr::Var(0)));
        };
        if found != op.arity() {
            let kind = ErrorKind::WrongArity {
                function: op.name(),
                expected: op.arity(),
                found,
            };
            return Ok(self.defer(s, kind));
        }
        check_depth(deepest + 1, s)?;
        Ok(Node::new(Expr::call(op, args), deepest + 1))
    }

    /// Counts one written variable or call, at `at`, against [`ExprParser::written`].
    fn write(&mut self, at: &'a str) -> Result<(), Fail<'a>> {
        if self.written == 0 {
            return fail(
                at,
                ErrorKind::TooMany {
                    what: Counted::Nodes,
                    limit: MAX_NODES,
                },
            );
        }
        self.written -= 1;
        Ok(())
    }

    /// One level deeper into parentheses or a call.
    fn enter(&mut self, at: &'a str) -> Result<(), Fail<'a>> {
        self.nest += 1;
        if self.nest > MAX_DEPTH {
            return fail(at, ErrorKind::TooDeep { limit: MAX_DEPTH });
        }
        Ok(())
    }

    /// Counts the terms a scale or merge of `n` will copy.
    fn charge(&mut self, n: &Node, at: &'a str) -> Result<(), Fail<'a>> {
        self.work += n.term_count();
        if self.work > MAX_WORK {
            return fail(
                at,
                ErrorKind::TooMany {
                    what: Counted::Nodes,
                    limit: MAX_NODES,
                },
            );
        }
        Ok(())
    }
}

/// The depth a summand contributes to the sum it is added to: a linear combination is merged
/// (its terms become the sum's), a constant goes to the bias.
fn term_depth(n: &Node) -> usize {
    if n.is_const() {
        0
    } else if n.is_linear() {
        n.depth - 1
    } else {
        n.depth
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
fn check_finite_weights<'a>(n: &Node, at: &'a str) -> Result<(), Fail<'a>> {
    let finite = match &n.e {
        _ if n.is_scaled() => n.weight.is_some_and(f64::is_finite),
        Expr::Linear { terms, bias } => {
            bias.is_finite() && terms.iter().all(|(w, _)| w.is_finite())
        }
        _ => true,
    };
    if !finite {
        return fail(
            at,
            ErrorKind::NotFinite {
                what: "a weight after folding constants",
            },
        );
    }
    Ok(())
}
