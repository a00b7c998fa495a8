//! The text parser: lines into statements, formulas into canonical expression trees.
//!
//! Statements are parsed line by line; a formula is parsed by recursive descent (one function
//! per precedence level of the grammar in [`super`]). Recursion only happens at parentheses and
//! call arguments, and that nesting is counted against [`crate::limits::MAX_DEPTH`]; the depth of each tree
//! built is checked against the same limit, so that a long chain like `x0*x1*x2*...` cannot
//! build a tree too deep to drop. Unary minus is a loop, not recursion.
//!
//! Every statement function returns the unparsed rest of the line on success (the expression
//! parser keeps it in a cursor instead, see [`expr::ExprParser::rest`]), or a [`Fail`] holding the
//! rest of the line *where* the problem is, which [`parse_policy`] turns into a line and column.
//!
//! Most of the parser's time goes to moving results up through the levels of the grammar, to
//! the allocator, and to scanning bytes, so the code keeps results small (a boxed [`Fail`], a
//! [`expr::Node`] returned as it came where a level adds nothing), allocates only what the tree
//! keeps (see [`expr::Node::weight`]), and scans tokens and lines as bytes.

//! The parts: this file holds the entry point and the error plumbing; [`statement`] the
//! lines, [`expr`] the formulas, [`number`] the numbers both read.

mod expr;
mod number;
mod statement;

use super::lex::ws;
use crate::error::{ErrorKind, ParseError};
use crate::limits::MAX_TEXT_LEN;
use crate::policy::Policy;
use alloc::boxed::Box;
use statement::State;

/// A problem at `at`, the rest of the current line from the offending character on.
///
/// Boxed: every parsing function returns a `Result` with a `Fail` inside, and a one-pointer
/// error keeps those results as small as their values (errors are rare, the allocation cheap
/// next to building the message). With the position and kind inline, every result was at
/// least 64 bytes and copying them between the levels of the grammar was a tenth of the time.
pub(super) struct Fail<'a>(Box<Failure<'a>>);

/// What a [`Fail`] holds.
pub(super) struct Failure<'a> {
    at: &'a str,
    kind: ErrorKind,
}

pub(super) type PResult<'a, T> = Result<(&'a str, T), Fail<'a>>;

pub(super) fn fail<'a, T>(at: &'a str, kind: ErrorKind) -> Result<T, Fail<'a>> {
    Err(Fail(Box::new(Failure { at, kind })))
}

pub(super) fn expected<'a, T>(at: &'a str, what: &'static str) -> Result<T, Fail<'a>> {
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
pub(super) fn expect_char<'a>(s: &'a str, c: u8, what: &'static str) -> Result<&'a str, Fail<'a>> {
    let s = ws(s);
    if s.as_bytes().first() == Some(&c) {
        Ok(&s[1..])
    } else {
        expected(s, what)
    }
}

/// Only whitespace may remain.
pub(super) fn expect_end(s: &str) -> Result<(), Fail<'_>> {
    let s = ws(s);
    if s.is_empty() {
        Ok(())
    } else {
        expected(s, "the end of the line")
    }
}

/// The column (1-based, in characters) of `at` within `line`.
pub(super) fn column(line: &str, at: &str) -> usize {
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
pub(super) fn end_position(text: &str) -> (usize, usize) {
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
pub(super) fn next_line(text: &str) -> (&str, Option<&str>) {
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
pub(super) fn line_break_or_comment(bytes: &[u8]) -> Option<usize> {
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
