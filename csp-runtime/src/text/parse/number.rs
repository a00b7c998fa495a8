//! Numbers: signs, finite literals and interval bounds' values.

use super::{PResult, expected, fail};
use crate::error::ErrorKind;
use crate::text::lex::{self, ws};

/// An optional `+` or `-`, and whether it was `-`.
pub(super) fn sign(s: &str) -> (&str, bool) {
    if let Some(r) = s.strip_prefix('-') {
        (ws(r), true)
    } else if let Some(r) = s.strip_prefix('+') {
        (ws(r), false)
    } else {
        (s, false)
    }
}

/// A finite number with an optional sign.
pub(super) fn signed_number<'a>(s: &'a str, what: &'static str) -> PResult<'a, f64> {
    let (body, negative) = sign(s);
    signed(body, negative, what)
}

/// The finite number `body`, after a sign that was `-` if `negative`.
pub(super) fn signed<'a>(body: &'a str, negative: bool, what: &'static str) -> PResult<'a, f64> {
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
pub(super) fn number(s: &str) -> PResult<'_, f64> {
    let (run, value, rest) = lex::number(s);
    match value {
        Some(v) if v.is_finite() => Ok((rest, v)),
        Some(_) => fail(s, ErrorKind::NotFinite { what: "the number" }),
        None => fail(s, ErrorKind::InvalidNumber { text: run.into() }),
    }
}
