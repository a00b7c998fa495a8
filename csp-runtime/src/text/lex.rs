//! Tokens of the text format, recognised with `nom`.
//!
//! The parser above works on one line at a time and keeps its position as the unparsed rest of
//! that line, so every token function takes and returns `&str` suffixes of the line; the column
//! of an error is computed from the length of the rest where it happened.

use nom::Parser;
use nom::bytes::complete::{take_while, take_while1};
use nom::character::complete::digit1;
#[cfg(test)]
use nom::character::complete::{char, one_of};
use nom::combinator::recognize;
#[cfg(test)]
use nom::combinator::{all_consuming, opt};

type NomResult<'a, O> = nom::IResult<&'a str, O, nom::error::Error<&'a str>>;

/// Skips spaces and tabs.
pub(super) fn ws(s: &str) -> &str {
    s.trim_start_matches([' ', '\t'])
}

/// `DIGITS [ "." DIGITS ] [ ("e" | "E") [ "+" | "-" ] DIGITS ]`: the grammar's definition of a
/// number, the oracle [`number_value`] is tested against.
#[cfg(test)]
fn number_grammar(s: &str) -> NomResult<'_, &str> {
    recognize((
        digit1,
        opt((char('.'), digit1)),
        opt((one_of("eE"), opt(one_of("+-")), digit1)),
    ))
    .parse(s)
}

/// Splits `s` (starting with a digit or `.`) into the longest run that was plausibly meant as
/// one number, and the rest: digits, letters, `_`, `.`, and a sign right after an exponent
/// letter. `1.2.3`, `1e`, `2x0` are each one run, so the error can quote all of it.
pub(super) fn number_run(s: &str) -> (&str, &str) {
    let bytes = s.as_bytes();
    let mut end = 0;
    while end < bytes.len() {
        let b = bytes[end];
        let sign_after_exponent =
            (b == b'+' || b == b'-') && end > 0 && matches!(bytes[end - 1], b'e' | b'E');
        if b.is_ascii_alphanumeric() || b == b'_' || b == b'.' || sign_after_exponent {
            end += 1;
        } else {
            break;
        }
    }
    (&s[..end], &s[end..])
}

/// Whether `run` is exactly one number of the grammar.
#[cfg(test)]
fn is_number(run: &str) -> bool {
    all_consuming(number_grammar).parse(run).is_ok()
}

/// The value of `run` if it is exactly one number of the grammar (`None` if not), on the hot
/// path of the formula parser: Rust's `f64` parser accepts a superset of the grammar on runs
/// (which start with a digit or `.` and hold no sign but after an exponent letter): also
/// `.5`, `1.` and `1.e5`, refused here. Equivalent to [`is_number`] then `parse` (tested).
pub(super) fn number_value(run: &str) -> Option<f64> {
    let b = run.as_bytes();
    let dot_ok = |i: usize| {
        i > 0 && b[i - 1].is_ascii_digit() && b.get(i + 1).is_some_and(u8::is_ascii_digit)
    };
    if !b.first().is_some_and(u8::is_ascii_digit)
        || b.iter().enumerate().any(|(i, &c)| c == b'.' && !dot_ok(i))
    {
        return None;
    }
    run.parse().ok()
}

/// An identifier `[A-Za-z_][A-Za-z0-9_]*`: a function, variable or statement keyword.
pub(super) fn ident(s: &str) -> Option<(&str, &str)> {
    let r: NomResult<'_, &str> = recognize((
        take_while1(|c: char| c.is_ascii_alphabetic() || c == '_'),
        take_while(|c: char| c.is_ascii_alphanumeric() || c == '_'),
    ))
    .parse(s);
    r.ok()
}

/// A name token of the metadata: `[A-Za-z0-9_.-]+` (validity is checked separately, so the
/// error can quote the whole name).
pub(super) fn name(s: &str) -> Option<(&str, &str)> {
    let r: NomResult<'_, &str> =
        take_while1(|c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '-')).parse(s);
    r.ok()
}

/// `DIGITS` as a `u64`, if `s` starts with a digit; `None` inside means the value overflows.
pub(super) fn integer(s: &str) -> Option<(&str, Option<u64>)> {
    let r: NomResult<'_, &str> = digit1(s);
    r.ok()
        .map(|(rest, digits)| (rest, digits.parse::<u64>().ok()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_follow_the_grammar() {
        for ok in ["0", "12", "0.5", "1e5", "1.5E-3", "2e+10"] {
            assert!(is_number(ok), "{ok}");
        }
        for bad in ["1.", ".5", "1e", "1.2.3", "1e+", "2x0", "1_0"] {
            assert!(!is_number(bad), "{bad}");
        }
    }

    #[test]
    fn the_fast_number_check_agrees_with_the_grammar() {
        for run in [
            "0", "12", "0.5", "1e5", "1.5E-3", "2e+10", "1.", ".5", "1e", "1.2.3", "1e+", "2x0",
            "1_0", "1.e5", "1..2", "0.5.", "1e5.5", "12.5e-7", "9e999", "1E", "00.10",
        ] {
            assert_eq!(number_value(run).is_some(), is_number(run), "{run}");
            if is_number(run) {
                assert_eq!(number_value(run), run.parse().ok(), "{run}");
            }
        }
        // Every run of up to 5 characters over the alphabet numbers are made of.
        let alphabet = ['0', '7', '.', 'e', 'E', '+', '-', 'x'];
        let mut runs = alloc::vec![alloc::string::String::new()];
        for _ in 0..5 {
            let longer: alloc::vec::Vec<_> = runs
                .iter()
                .flat_map(|r| alphabet.iter().map(move |c| alloc::format!("{r}{c}")))
                .collect();
            for run in &longer {
                assert_eq!(number_value(run).is_some(), is_number(run), "{run}");
            }
            runs = longer;
        }
    }

    #[test]
    fn number_runs_swallow_what_was_meant_as_a_number() {
        assert_eq!(number_run("1.2.3)"), ("1.2.3", ")"));
        assert_eq!(number_run("1e-7*x0"), ("1e-7", "*x0"));
        assert_eq!(number_run("2-x0"), ("2", "-x0"));
        assert_eq!(number_run("2x0 "), ("2x0", " "));
    }

    #[test]
    fn identifiers_and_names() {
        assert_eq!(ident("sin(x)"), Some(("(x)", "sin")));
        assert_eq!(ident("x12+1"), Some(("+1", "x12")));
        assert_eq!(ident("1x"), None);
        assert_eq!(name("cart-pole.v1 in"), Some((" in", "cart-pole.v1")));
        assert_eq!(integer("99999999999999999999999"), Some(("", None)));
    }
}
