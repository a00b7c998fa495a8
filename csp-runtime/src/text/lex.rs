//! Tokens of the text format, recognised with `nom`.
//!
//! The parser above works on one line at a time and keeps its position as the unparsed rest of
//! that line, so every token function takes and returns `&str` suffixes of the line; the column
//! of an error is computed from the length of the rest where it happened.

use nom::Parser;
use nom::bytes::complete::take_while;
use nom::character::complete::digit1;
#[cfg(test)]
use nom::character::complete::{char, one_of};
#[cfg(test)]
use nom::combinator::{all_consuming, opt, recognize};

type NomResult<'a, O> = nom::IResult<&'a str, O, nom::error::Error<&'a str>>;

/// Skips spaces and tabs. Scanned as bytes: it runs before every token, and the `char`
/// pattern of `trim_start_matches` decodes UTF-8 first (both are ASCII, so the split is always
/// on a character boundary). Most tokens follow no blank at all: that case returns `s` itself.
pub(super) fn ws(s: &str) -> &str {
    match s.as_bytes().iter().position(|&b| b != b' ' && b != b'\t') {
        Some(0) => s,
        Some(blanks) => &s[blanks..],
        None => &s[s.len()..],
    }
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
        if continues_run(b) || sign_after_exponent {
            end += 1;
        } else {
            break;
        }
    }
    (&s[..end], &s[end..])
}

/// Whether `b` continues a number run whatever comes before it (a sign only does after an
/// exponent letter).
fn continues_run(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'_' || b == b'.'
}

/// The number at the start of `s` (which starts with a digit or `.`): its run (see
/// [`number_run`]), the run's value if it is a number (see [`number_value`]), and the rest.
///
/// A number the exact fast path reads, not followed by anything that continues a run, is
/// the whole run: then the run is not scanned a second time, which is what most numbers of a
/// policy get.
#[inline]
pub(super) fn number(s: &str) -> (&str, Option<f64>, &str) {
    if let Some((value, len)) = exact_decimal(s.as_bytes())
        && !s.as_bytes().get(len).copied().is_some_and(continues_run)
    {
        let (run, rest) = s.split_at(len);
        return (run, Some(value), rest);
    }
    let (run, rest) = number_run(s);
    (run, number_value(run), rest)
}

/// Whether `run` is exactly one number of the grammar.
#[cfg(test)]
fn is_number(run: &str) -> bool {
    all_consuming(number_grammar).parse(run).is_ok()
}

/// The value of `run` if it is exactly one number of the grammar (`None` if not), on the hot
/// path of the formula parser. Equivalent to [`is_number`] then `parse` (tested, also on
/// random runs).
///
/// The common case is read in one pass by [`exact_decimal`]. Anything else (an exponent, many
/// digits) is checked against the grammar and handed to Rust's `f64` parser, which accepts a
/// superset of it on runs (also `.5`, `1.` and `1.e5`, refused here).
pub(super) fn number_value(run: &str) -> Option<f64> {
    let b = run.as_bytes();
    if let Some((value, len)) = exact_decimal(b)
        && len == b.len()
    {
        return Some(value);
    }
    if !b.first().is_some_and(u8::is_ascii_digit) {
        return None; // `.5`, or a sign Rust's parser would take
    }
    let dot_ok = |i: usize| {
        i > 0 && b[i - 1].is_ascii_digit() && b.get(i + 1).is_some_and(u8::is_ascii_digit)
    };
    if b.iter().enumerate().any(|(i, &c)| c == b'.' && !dot_ok(i)) {
        return None;
    }
    run.parse().ok()
}

/// The value and length of `DIGITS [ "." DIGITS ]` at the start of `b`, when this fast path
/// computes it; `None` if `b` does not start with a digit or the value is out of its reach.
///
/// One pass reads the digits into an integer mantissa and a decimal exponent. When both are
/// small (mantissa below 2^53, at most 22 fractional digits) the value is `mantissa / 10^k` in
/// one IEEE division of two exactly represented numbers, which is correctly rounded
/// (Clinger's fast path), so it equals Rust's parser bit for bit; that is every number the
/// printer writes for typical weights. A `.` not followed by a digit is not read (`1.` is
/// `1` and a rest `.`).
#[inline]
fn exact_decimal(b: &[u8]) -> Option<(f64, usize)> {
    let mut mantissa: u64 = 0;
    let mut i = 0;
    while i < b.len() && b[i].is_ascii_digit() && mantissa < (1 << 53) {
        mantissa = mantissa * 10 + u64::from(b[i] - b'0');
        i += 1;
    }
    if i == 0 {
        return None;
    }
    let mut fraction_digits = 0;
    if i < b.len() && b[i] == b'.' && b.get(i + 1).is_some_and(u8::is_ascii_digit) {
        let start = i + 1;
        i = start;
        while i < b.len() && b[i].is_ascii_digit() && mantissa < (1 << 53) {
            mantissa = mantissa * 10 + u64::from(b[i] - b'0');
            i += 1;
        }
        fraction_digits = i - start;
    }
    if mantissa < (1 << 53) && fraction_digits <= 22 {
        // Both operands are exact f64 values (integers below 2^53, powers of ten up to 1e22).
        Some((mantissa as f64 / POWERS_OF_TEN[fraction_digits], i))
    } else {
        None
    }
}

/// `10^k` for `k` in `0..=22`, all exactly representable in f64.
const POWERS_OF_TEN: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// The longest prefix of `s` whose bytes satisfy `first` (its first byte) and `rest` (the
/// others), if not empty, and what follows it; `first` must imply `rest`. Scanned as bytes with
/// nom (the predicates only accept ASCII, so the split is always on a character boundary): the
/// `&str` combinators decode UTF-8 character by character, which made scanning names a tenth
/// of parsing time. The first byte is checked before nom runs: callers probe for a name where
/// a number or a bracket is as likely.
fn ascii_token(
    s: &str,
    first: impl Fn(u8) -> bool,
    rest: impl Fn(u8) -> bool,
) -> Option<(&str, &str)> {
    if !s.as_bytes().first().is_some_and(|&b| first(b)) {
        return None;
    }
    let r: nom::IResult<&[u8], &[u8], nom::error::Error<&[u8]>> =
        take_while(rest).parse(s.as_bytes());
    let (_, token) = r.ok()?;
    let (token, rest) = s.split_at(token.len());
    Some((rest, token))
}

/// An identifier `[A-Za-z_][A-Za-z0-9_]*`: a function, variable or statement keyword.
pub(super) fn ident(s: &str) -> Option<(&str, &str)> {
    ascii_token(
        s,
        |b| b.is_ascii_alphabetic() || b == b'_',
        |b| b.is_ascii_alphanumeric() || b == b'_',
    )
}

/// A name token of the metadata: `[A-Za-z0-9_.-]+` (validity is checked separately, so the
/// error can quote the whole name).
pub(super) fn name(s: &str) -> Option<(&str, &str)> {
    let name_byte = |b: u8| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'.' | b'-');
    ascii_token(s, name_byte, name_byte)
}

/// The index of a numbered name `PREFIX DIGITS` (`x3`, `a0`): `None` if `word` is not one,
/// `Some(None)` if the index overflows `usize`. A fold over the digits rather than
/// `str::parse`, which costs several times more on these short names (every variable of a
/// formula is one).
pub(super) fn numbered_index(word: &str, prefix: u8) -> Option<Option<usize>> {
    let digits = word.as_bytes().strip_prefix(&[prefix])?;
    if digits.is_empty() {
        return None;
    }
    let mut index = Some(0usize);
    for &b in digits {
        if !b.is_ascii_digit() {
            return None;
        }
        index = index
            .and_then(|i| i.checked_mul(10))
            .and_then(|i| i.checked_add(usize::from(b - b'0')));
    }
    Some(index)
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
    fn the_fast_path_rounds_like_rusts_parser() {
        // Decimals of 1 to 24 digits with the point anywhere, around the fast path's limits
        // (2^53, 22 fractional digits); a simple LCG keeps the test deterministic.
        let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = move || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            state >> 33
        };
        for _ in 0..20_000 {
            let len = 1 + (next() % 24) as usize;
            let digits: alloc::string::String = (0..len)
                .map(|_| char::from(b'0' + (next() % 10) as u8))
                .collect();
            let point = (next() % len as u64) as usize;
            let run = if point == 0 {
                digits.clone()
            } else {
                alloc::format!("{}.{}", &digits[..point], &digits[point..])
            };
            let expected: f64 = run.parse().unwrap();
            assert_eq!(
                number_value(&run).map(f64::to_bits),
                Some(expected.to_bits()),
                "{run}"
            );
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
    fn the_one_pass_number_is_the_run_and_its_value() {
        // Every start of a number (a digit or `.`, then up to 4 characters of the number
        // alphabet) followed by what can end a run.
        let alphabet = ['0', '7', '.', 'e', 'E', '+', '-', 'x', '_'];
        let mut heads: alloc::vec::Vec<alloc::string::String> = [
            "0",
            "7",
            ".",
            "9007199254740993",
            "1.2345678901234567890123",
        ]
        .iter()
        .map(|h| alloc::string::String::from(*h))
        .collect();
        for _ in 0..4 {
            let longer: alloc::vec::Vec<_> = heads
                .iter()
                .flat_map(|h| alphabet.iter().map(move |c| alloc::format!("{h}{c}")))
                .collect();
            heads.extend(longer);
        }
        for head in &heads {
            for tail in ["", ")", " +x0", "*x1", ",", "]"] {
                let s = alloc::format!("{head}{tail}");
                let (run, rest) = number_run(&s);
                let value = number_value(run).map(f64::to_bits);
                let (r, v, after) = number(&s);
                assert_eq!((r, v.map(f64::to_bits), after), (run, value, rest), "{s}");
            }
        }
    }

    #[test]
    fn identifiers_and_names() {
        assert_eq!(ident("sin(x)"), Some(("(x)", "sin")));
        assert_eq!(ident("x12+1"), Some(("+1", "x12")));
        assert_eq!(ident("1x"), None);
        assert_eq!(name("cart-pole.v1 in"), Some((" in", "cart-pole.v1")));
        assert_eq!(integer("99999999999999999999999"), Some(("", None)));
        assert_eq!(numbered_index("x12", b'x'), Some(Some(12)));
        assert_eq!(numbered_index("a0", b'a'), Some(Some(0)));
        assert_eq!(numbered_index("x99999999999999999999999", b'x'), Some(None));
        for not in ["x", "x1a", "y1", "", "x-1", "x+1"] {
            assert_eq!(numbered_index(not, b'x'), None, "{not}");
        }
    }
}
