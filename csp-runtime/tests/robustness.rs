//! Nothing panics on any input: random bytes, random token soup, and random edits of valid
//! policies, in both formats, each held to the contract of `contract/mod.rs` (errors point
//! inside the input; whatever parses is valid, prints to a fixed point, compiles and evaluates
//! like the tree).
//!
//! This is the fuzz suite of the crate, as property tests so it runs with `cargo test`; raise
//! `PROPTEST_CASES` for a longer campaign (e.g. `PROPTEST_CASES=100000`). The same contract is
//! fuzzed with coverage guidance by the cargo-fuzz targets of `csp-runtime/fuzz/` (nightly).

mod common;
mod contract;

use csp_runtime::Policy;
use proptest::prelude::*;

/// [`contract::check_text`] as a property-test result.
fn check_text(text: &str) -> Result<(), TestCaseError> {
    contract::check_text(text).map_err(TestCaseError::fail)
}

/// [`contract::check_json`] as a property-test result.
fn check_json(bytes: &[u8]) -> Result<(), TestCaseError> {
    contract::check_json(bytes).map_err(TestCaseError::fail)
}

/// Tokens of the text grammar, and some that are not, to glue into near-policies.
const TOKENS: &[&str] = &[
    "version: 1\n",
    "version",
    ":",
    "1",
    "obs x0\n",
    "obs",
    "x0",
    "x1",
    "x2",
    "x9",
    " in ",
    "[",
    "]",
    "-inf",
    "inf",
    ",",
    "action a0: in [-1, 1]\n",
    "a0",
    "a1",
    " = ",
    "tanh",
    "(",
    ")",
    "+",
    "-",
    "*",
    "/",
    "sin",
    "cos",
    "exp",
    "log",
    "mul",
    "div",
    "cond",
    "id",
    "tan",
    "0.5",
    "2",
    "1e-7",
    "1e400",
    "1.2.3",
    "#",
    "\n",
    "\r\n",
    " ",
    "\t",
    "z: [1, 2]\n",
    "task k: 1\n",
    "family: f\n",
    "é",
    "\u{0}",
    "a0 = tanh(",
    "9",
];

fn token_soup() -> impl Strategy<Value = String> {
    prop::collection::vec(prop::sample::select(TOKENS), 0..60).prop_map(|t| t.concat())
}

/// A random edit: replace, insert or delete one byte-ish position (on char boundaries).
fn mutate(text: &str, edits: &[(usize, u8, u8)]) -> String {
    let mut chars: Vec<char> = text.chars().collect();
    for &(pos, what, byte) in edits {
        if chars.is_empty() {
            chars.push(byte as char);
            continue;
        }
        let i = pos % chars.len();
        let c = TOKENS[byte as usize % TOKENS.len()];
        match what % 4 {
            0 => chars[i] = (byte % 128) as char,
            1 => chars.insert(i, (byte % 128) as char),
            2 => {
                chars.remove(i);
            }
            _ => {
                for (k, t) in c.chars().enumerate() {
                    chars.insert(i + k, t);
                }
            }
        }
    }
    chars.into_iter().collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: common::cases(1024), ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        check_text(&String::from_utf8_lossy(&bytes))?;
        check_json(&bytes)?;
    }

    #[test]
    fn token_soup_never_panics(soup in token_soup()) {
        check_text(&soup)?;
        check_text(&format!("version: 1\nobs x0\nobs x1\n{soup}"))?;
        check_text(&format!("version: 1\nobs x0\nobs x1\na0 = tanh({soup}"))?;
    }

    #[test]
    fn edited_text_policies_never_panic(
        p in common::policy(),
        edits in prop::collection::vec((any::<usize>(), any::<u8>(), any::<u8>()), 1..6),
    ) {
        let text = p.to_text();
        check_text(&mutate(&text, &edits))?;
    }

    #[test]
    fn edited_json_policies_never_panic(
        p in common::policy(),
        edits in prop::collection::vec((any::<usize>(), any::<u8>(), any::<u8>()), 1..6),
    ) {
        let json = p.to_json();
        check_json(mutate(&json, &edits).as_bytes())?;
    }
}

#[test]
fn pathological_shapes_are_fast_errors_or_fast_successes() {
    let head = "version: 1\nobs x0\nobs x1\n";
    let wide = format!("{head}a0 = tanh({}x0)\n", "x1 + ".repeat(20_000));
    assert!(Policy::parse(&wide).is_ok());
    // Repeated scaling of a wide sum is bounded work (see `MAX_WORK` in text/parse/expr.rs).
    let scaled = format!(
        "{head}a0 = tanh(({}x0){})\n",
        "x1 + ".repeat(20_000),
        "*0.5*2".repeat(20_000)
    );
    assert!(Policy::parse(&scaled).is_err());
    for shape in ["(", "sin(", "-(", "x0*(", "cond(x0, x1, "] {
        let text = format!("{head}a0 = tanh({}", shape.repeat(50_000));
        assert!(Policy::parse(&text).is_err(), "{shape}");
    }
    let nested_json = format!(
        r#"{{"version": 1, "observations": [], "actions": [{}1{}]}}"#,
        r#"{"op": "sin", "args": ["#.repeat(10_000),
        "]}".repeat(10_000)
    );
    assert!(Policy::from_json(&nested_json).is_err());
}

#[test]
fn the_largest_valid_policies_fit_the_length_limits() {
    use csp_runtime::limits::{MAX_ACTIONS, MAX_JSON_LEN, MAX_NODES, MAX_TEXT_LEN};
    use csp_runtime::{Expr, Metadata, Op};
    // Long numbers everywhere: sums of `w*sin(w*x0 - b)` terms, 4 nodes per term.
    let w = -2.2250738585072014e-300;
    let term = || {
        let inner = Expr::Linear {
            terms: vec![(w, Expr::Var(0))],
            bias: w,
        };
        (w, Expr::Call(Op::Sin, vec![inner]))
    };
    let per_action = MAX_NODES / MAX_ACTIONS;
    let action = Expr::Linear {
        terms: (0..(per_action - 1) / 3).map(|_| term()).collect(),
        bias: w,
    };
    let p = Policy {
        meta: Metadata::unbounded(1, MAX_ACTIONS),
        actions: vec![action; MAX_ACTIONS],
    };
    assert!(p.validate().is_ok());
    let total: usize = p.actions.iter().map(Expr::node_count).sum();
    assert!(total > MAX_NODES - 2 * MAX_ACTIONS, "{total}");
    let text = p.to_text();
    assert!(text.len() < MAX_TEXT_LEN, "{} bytes", text.len());
    assert_eq!(Policy::parse(&text).unwrap(), p);
    let json = p.to_json();
    assert!(json.len() < MAX_JSON_LEN, "{} bytes", json.len());
    assert_eq!(Policy::from_json(&json).unwrap(), p);
}
