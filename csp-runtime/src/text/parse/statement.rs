//! Statements: one line of a policy file at a time (`version`, `family`, `obs`, `action`,
//! `z`, `task`, and formulas `aI = ...`), gathered into a [`State`].

use super::expr::ExprParser;
use super::number::{sign, signed, signed_number};
use super::{Fail, PResult, column, end_position, expect_char, expect_end, expected, fail};
use crate::error::{Counted, ErrorKind, ParseError};
use crate::expr::Expr;
use crate::limits::{MAX_ACTIONS, MAX_NODES, MAX_OBS, MAX_TASK_PARAMS, MAX_Z};
use crate::policy::{FORMAT_VERSION, Metadata, Policy};
use crate::text::lex::{ident, integer, name, numbered_index, ws};
use crate::validate::{valid_family, valid_name};
use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;

/// Everything read so far.
#[derive(Default)]
pub(super) struct State {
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
    pub(super) fn line<'a>(&mut self, line: &'a str, line_no: usize) -> Result<(), Fail<'a>> {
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

    pub(super) fn version<'a>(&mut self, start: &'a str, rest: &'a str) -> Result<(), Fail<'a>> {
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

    pub(super) fn family<'a>(&mut self, start: &'a str, rest: &'a str) -> Result<(), Fail<'a>> {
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
    pub(super) fn obs<'a>(&mut self, rest: &'a str) -> Result<(), Fail<'a>> {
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
    pub(super) fn has_obs_name(&self, name: &str) -> bool {
        self.obs_name_bits & name_bit(name) != 0 && self.obs.iter().any(|(n, ..)| n == name)
    }

    /// `action aI: in [LO, HI]`
    pub(super) fn action_bounds<'a>(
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
    pub(super) fn z<'a>(&mut self, start: &'a str, rest: &'a str) -> Result<(), Fail<'a>> {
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
    pub(super) fn task<'a>(&mut self, rest: &'a str) -> Result<(), Fail<'a>> {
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
    pub(super) fn formula<'a>(&mut self, start: &'a str, rest: &'a str) -> Result<(), Fail<'a>> {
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

    pub(super) fn finish(mut self, text: &str) -> Result<Policy, ParseError> {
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
