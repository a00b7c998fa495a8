//! Every kind of bad input gives its typed error, at the right line and column (text) or JSON
//! path, with a message that says what was expected.

use csp_runtime::limits::{MAX_ACTIONS, MAX_DEPTH, MAX_TEXT_LEN};
use csp_runtime::{Counted, ErrorKind, Expr, Metadata, Op, ParseError, Policy};

const HEAD: &str = "version: 1\nobs x0\nobs x1\n";

/// Parses `HEAD + body` and returns the error, with the line counted within `body`.
fn err(body: &str) -> (ErrorKind, usize, usize) {
    let text = format!("{HEAD}{body}");
    match Policy::parse(&text) {
        Ok(p) => panic!("parsed: {p:?}"),
        Err(ParseError { kind, line, column }) => (kind, line - 3, column),
    }
}

#[test]
fn unknown_function() {
    let (kind, line, col) = err("a0 = tanh(0.5*tan(x0))\n");
    assert_eq!(kind, ErrorKind::UnknownFunction { name: "tan".into() });
    assert_eq!((line, col), (1, 15));
}

#[test]
fn wrong_arity() {
    let (kind, line, col) = err("a0 = tanh(x1 + mul(x0))\n");
    assert_eq!(
        kind,
        ErrorKind::WrongArity {
            function: "mul",
            expected: 2,
            found: 1
        }
    );
    assert_eq!((line, col), (1, 16));
    let (kind, _, _) = err("a0 = tanh(cond(x0, x1))\n");
    assert!(matches!(
        kind,
        ErrorKind::WrongArity {
            function: "cond",
            expected: 3,
            found: 2
        }
    ));
}

#[test]
fn unknown_variable_and_variable_beyond_the_observation_size() {
    assert_eq!(
        err("a0 = tanh(y3)\n"),
        (ErrorKind::UnknownVariable { name: "y3".into() }, 1, 11)
    );
    assert_eq!(
        err("a0 = tanh(x0 +\tx2)\n"),
        (
            ErrorKind::VariableOutOfRange {
                index: 2,
                obs_dim: 2
            },
            1,
            16
        )
    );
    let (kind, _, _) = err("a0 = tanh(x99999999999999999999999)\n");
    assert!(matches!(kind, ErrorKind::UnknownVariable { .. }));
}

#[test]
fn a_syntax_error_is_reported_before_a_semantic_error_earlier_in_the_formula() {
    // No `obs` lines: `x0` is beyond the observation size, but the formula does not even parse.
    let e = Policy::parse("version: 1\na0 = tanh(x0 +)\n").unwrap_err();
    assert_eq!(
        (e.kind, e.line, e.column),
        (
            ErrorKind::Expected {
                expected: "an operand (a number, `x<i>`, a call or `(`)",
                found: Some(')')
            },
            2,
            15
        )
    );
    // Every kind of semantic error waits for the syntax of the rest of the formula.
    for bad in ["y3", "x7", "tan(x0)", "mul(x0)", "tanh(x0)"] {
        let (kind, line, col) = err(&format!("a0 = tanh({bad} + 2.3.4)\n"));
        assert_eq!(
            kind,
            ErrorKind::InvalidNumber {
                text: "2.3.4".into()
            },
            "{bad}"
        );
        assert_eq!((line, col), (1, 14 + bad.len()), "{bad}");
        let (kind, _, col) = err(&format!("a0 = tanh(1 + {bad}) )\n"));
        assert!(
            matches!(kind, ErrorKind::Expected { .. }),
            "{bad}: {kind:?}"
        );
        assert_eq!(col, 17 + bad.len(), "{bad}");
    }
    // Without a syntax error, the first semantic error is the one reported.
    assert_eq!(
        err("a0 = tanh(y3 + x7)\n"),
        (ErrorKind::UnknownVariable { name: "y3".into() }, 1, 11)
    );
    let (kind, _, col) = err("a0 = tanh(mul(x0) + tan(x9))\n");
    assert!(matches!(kind, ErrorKind::WrongArity { .. }), "{kind:?}");
    assert_eq!(col, 11);
}

#[test]
fn numbers_that_do_not_parse() {
    for (bad, col) in [
        ("1.2.3", 11),
        ("1e", 11),
        ("2x0", 11),
        (".5", 11),
        ("1.", 11),
    ] {
        let (kind, line, c) = err(&format!("a0 = tanh({bad})\n"));
        assert_eq!(kind, ErrorKind::InvalidNumber { text: bad.into() });
        assert_eq!((line, c), (1, col));
    }
    let (kind, _, col) = err("a0 = tanh(x0 + 1e999)\n");
    assert_eq!(kind, ErrorKind::NotFinite { what: "the number" });
    assert_eq!(col, 16);
    let (kind, _, _) = err("a0 = tanh(1e300*1e300*x0)\n");
    assert!(matches!(kind, ErrorKind::NotFinite { .. }));
    let (kind, _, _) = err("a0 = tanh(1e308 + 1e308 + x0)\n");
    assert!(matches!(kind, ErrorKind::NotFinite { .. }));
}

#[test]
fn nesting_deeper_than_the_limit_is_an_error_not_a_stack_overflow() {
    let deep = format!(
        "a0 = tanh({}x0{})\n",
        "(".repeat(MAX_DEPTH + 1),
        ")".repeat(MAX_DEPTH + 1)
    );
    let (kind, line, col) = err(&deep);
    assert_eq!(kind, ErrorKind::TooDeep { limit: MAX_DEPTH });
    assert_eq!((line, col), (1, 11 + MAX_DEPTH));
    // Exactly at the limit is fine.
    let ok = format!(
        "{HEAD}a0 = tanh({}x0{})\n",
        "(".repeat(MAX_DEPTH),
        ")".repeat(MAX_DEPTH)
    );
    assert!(Policy::parse(&ok).is_ok());
    // Long chains deepen the tree without any parenthesis.
    let chain = format!("a0 = tanh(x0{})\n", "*x1".repeat(200));
    assert!(matches!(err(&chain).0, ErrorKind::TooDeep { .. }));
    let calls = format!(
        "a0 = tanh({}x0{})\n",
        "sin(".repeat(100_000),
        ")".repeat(100_000)
    );
    assert!(matches!(err(&calls).0, ErrorKind::TooDeep { .. }));
    // Unary minus is a loop: any number of them is fine.
    let minus = format!("{HEAD}a0 = tanh({}x0)\n", "-".repeat(100_001));
    let p = Policy::parse(&minus).unwrap();
    assert_eq!(p.actions[0], Expr::Var(0).negated());
}

#[test]
fn too_long_input() {
    let text = " ".repeat(MAX_TEXT_LEN + 1);
    let e = Policy::parse(&text).unwrap_err();
    assert_eq!(
        e.kind,
        ErrorKind::TooLong {
            len: MAX_TEXT_LEN + 1,
            limit: MAX_TEXT_LEN
        }
    );
}

#[test]
fn empty_policy() {
    let e = Policy::parse(HEAD).unwrap_err();
    assert_eq!(e.kind, ErrorKind::EmptyPolicy);
    assert_eq!(
        (e.line, e.column),
        (3, 7),
        "just after the last line's text"
    );
    assert_eq!(
        Policy::parse("").unwrap_err().kind,
        ErrorKind::MissingVersion
    );
}

#[test]
fn the_end_of_the_input_is_on_its_last_line() {
    let at = |text: &str| {
        let e = Policy::parse(text).unwrap_err();
        (e.line, e.column)
    };
    assert_eq!(at(""), (1, 1));
    assert_eq!(at("\n"), (1, 1));
    assert_eq!(at("# only a comment"), (1, 17));
    assert_eq!(at("version: 1"), (1, 11));
    assert_eq!(at("version: 1\n"), (1, 11));
    assert_eq!(at("version: 1\r\n"), (1, 11));
    assert_eq!(at("version: 1\n\n"), (2, 1));
    assert_eq!(at("version: 1\nobs x0 # é\n"), (2, 11));
}

#[test]
fn too_many_actions() {
    let mut text = String::from("version: 1\n");
    for i in 0..=MAX_ACTIONS {
        text.push_str(&format!("a{i} = tanh({i})\n"));
    }
    let e = Policy::parse(&text).unwrap_err();
    assert_eq!(
        e.kind,
        ErrorKind::TooMany {
            what: Counted::Actions,
            limit: MAX_ACTIONS
        }
    );
    assert_eq!((e.line, e.column), (MAX_ACTIONS + 2, 1));
}

#[test]
fn version_first_and_supported() {
    let e = Policy::parse("obs x0\n").unwrap_err();
    assert_eq!(
        (e.kind, e.line, e.column),
        (ErrorKind::MissingVersion, 1, 1)
    );
    let e = Policy::parse("version: 7\n").unwrap_err();
    assert_eq!(
        (e.kind, e.line, e.column),
        (ErrorKind::UnsupportedVersion { found: 7 }, 1, 10)
    );
}

#[test]
fn tanh_is_the_output_transform_only() {
    assert_eq!(err("a0 = 0.5*x0\n"), (ErrorKind::MissingTanh, 1, 6));
    assert_eq!(
        err("a0 = tanh(tanh(x0))\n"),
        (ErrorKind::MisplacedTanh, 1, 11)
    );
    let (kind, _, col) = err("a0 = tanh(x0) + 1\n");
    assert_eq!(
        kind,
        ErrorKind::Expected {
            expected: "the end of the line",
            found: Some('+')
        }
    );
    assert_eq!(col, 15);
}

#[test]
fn statements_order_and_duplicates() {
    assert_eq!(
        err("a1 = tanh(x0)\n"),
        (
            ErrorKind::OutOfOrder {
                expected: "formula a0".into(),
                found: "a1".into()
            },
            1,
            1
        )
    );
    assert_eq!(
        err("obs x3\n").0,
        ErrorKind::OutOfOrder {
            expected: "obs x2".into(),
            found: "obs x3".into()
        }
    );
    assert_eq!(
        err("a0 = tanh(x0)\nfamily: cartpole\n"),
        (ErrorKind::MetadataAfterFormula, 2, 1)
    );
    assert!(matches!(
        err("family: a\nfamily: b\na0 = tanh(x0)\n").0,
        ErrorKind::Duplicate { .. }
    ));
    assert!(matches!(
        err("task k: 1\ntask k: 2\na0 = tanh(x0)\n"),
        (ErrorKind::Duplicate { .. }, 2, 6)
    ));
    assert_eq!(
        err("action a0: in [-1, 1]\naction a1: in [0, 2]\na0 = tanh(x0)\n"),
        (ErrorKind::BoundsWithoutFormula { action: 1 }, 2, 1)
    );
}

#[test]
fn bounds_and_names() {
    assert!(matches!(
        err("obs x2: speed in [3, 1]\na0 = tanh(x0)\n"),
        (ErrorKind::InvalidBounds { .. }, 1, 15)
    ));
    assert!(matches!(
        err("action a0: in [-inf, 1]\na0 = tanh(x0)\n").0,
        ErrorKind::InvalidBounds { .. }
    ));
    assert_eq!(
        err("obs x2: 9lives\na0 = tanh(x0)\n"),
        (
            ErrorKind::InvalidName {
                name: "9lives".into()
            },
            1,
            9
        )
    );
    assert_eq!(
        err("z: [1, 2,]\na0 = tanh(x0)\n").0,
        ErrorKind::Expected {
            expected: "a value of z",
            found: Some(']')
        }
    );
}

#[test]
fn columns_count_characters_and_ignore_comments() {
    // `é` is two bytes; the column counts it as one character.
    let (kind, line, col) = err("# é\na0 = tanh(x0 + q) # é é\n");
    assert!(matches!(kind, ErrorKind::UnknownVariable { .. }));
    assert_eq!((line, col), (2, 16));
    let text = format!("{HEAD}a0 = tanh(x0 + é)\n");
    let e = Policy::parse(&text).unwrap_err();
    assert_eq!(e.column, 16);
    assert_eq!(
        e.to_string(),
        "line 4, column 16: expected an operand (a number, `x<i>`, a call or `(`), found `é`"
    );
}

#[test]
fn messages_say_what_was_expected() {
    let e = Policy::parse(&format!("{HEAD}a0 = tanh(sin(x0)\n")).unwrap_err();
    assert_eq!(
        e.to_string(),
        "line 4, column 18: expected `)` closing `tanh(`, found the end of the line"
    );
    let e = Policy::parse(&format!("{HEAD}a0 = tanh(x0 + x5)\n")).unwrap_err();
    assert_eq!(
        e.to_string(),
        "line 4, column 16: variable x5 is beyond the observation size 2 (x0 .. x1)"
    );
    let e = Policy::parse("version: 1\na0 = tanh(x0)\n").unwrap_err();
    assert_eq!(
        e.to_string(),
        "line 2, column 11: variable x0 is beyond the observation size 0 (the policy declares \
         no observations)"
    );
}

// ---------------------------------------------------------------------------------------------
// JSON

fn json_err(text: &str) -> (ErrorKind, String) {
    let e = Policy::from_json(text).unwrap_err();
    (e.kind, e.path)
}

const OBS: &str = r#""version": 1, "observations": [{"name": "a"}, {"name": "b"}]"#;

#[test]
fn json_errors_carry_the_path() {
    let (kind, path) = json_err(&format!(
        r#"{{{OBS}, "actions": [{{"var": 0}}, 1.5, {{"op": "sin", "args": [{{"op": "tan", "args": [1]}}]}}]}}"#
    ));
    assert_eq!(kind, ErrorKind::UnknownFunction { name: "tan".into() });
    assert_eq!(path, "actions[2].args[0].op");

    let (kind, path) = json_err(&format!(
        r#"{{{OBS}, "actions": [{{"op": "mul", "args": [{{"var": 0}}]}}]}}"#
    ));
    assert_eq!(
        kind,
        ErrorKind::WrongArity {
            function: "mul",
            expected: 2,
            found: 1
        }
    );
    assert_eq!(path, "actions[0].args");

    let (kind, path) = json_err(&format!(
        r#"{{{OBS}, "actions": [{{"op": "linear", "weights": [1, 2], "args": [{{"var": 0}}, {{"var": 5}}]}}]}}"#
    ));
    assert_eq!(
        kind,
        ErrorKind::VariableOutOfRange {
            index: 5,
            obs_dim: 2
        }
    );
    assert_eq!(path, "actions[0].args[1].var");

    let (kind, path) = json_err(&format!(r#"{{{OBS}, "actions": [{{"var": -1}}]}}"#));
    assert_eq!(
        kind,
        ErrorKind::WrongType {
            expected: "a non-negative integer",
            found: "a number"
        }
    );
    assert_eq!(path, "actions[0].var");

    let (kind, path) = json_err(&format!(r#"{{{OBS}, "actions": [], "extra": 1}}"#));
    assert_eq!(
        kind,
        ErrorKind::UnknownField {
            field: "extra".into()
        }
    );
    assert_eq!(path, "extra");

    let (kind, path) = json_err(&format!(r#"{{{OBS}, "actions": []}}"#));
    assert_eq!((kind, path.as_str()), (ErrorKind::EmptyPolicy, "actions"));

    let (kind, path) = json_err(r#"{"observations": [], "actions": [1]}"#);
    assert_eq!(
        (kind, path.as_str()),
        (ErrorKind::MissingVersion, "version")
    );

    let (kind, path) = json_err(
        r#"{"version": 1, "actions": [1], "observations": [{"name": "a", "low": "-infinity"}]}"#,
    );
    assert!(matches!(kind, ErrorKind::WrongType { .. }));
    assert_eq!(path, "observations[0].low");
}

#[test]
fn json_syntax_errors_carry_line_and_column() {
    let (kind, path) = json_err("{\n  \"version\": 1,\n  \"actions\": [1,]\n}");
    let ErrorKind::JsonSyntax { line, column, .. } = kind else {
        panic!("{kind:?}");
    };
    assert_eq!((line, column), (3, 17));
    assert_eq!(path, "");
    // Read as it streams: deep nesting is refused where it starts, without recursing into it.
    let (kind, path) = json_err(&"[".repeat(100_000));
    assert_eq!(
        (kind, path.as_str()),
        (
            ErrorKind::WrongType {
                expected: "an object",
                found: "an array"
            },
            ""
        )
    );
    let (kind, path) = json_err(&format!(r#"{{{OBS}, "actions": {}"#, "[".repeat(100_000)));
    assert!(matches!(kind, ErrorKind::WrongType { .. }), "{kind:?}");
    assert_eq!(path, "actions[0]");
}

#[test]
fn json_end_of_input_errors_are_on_the_last_line() {
    let at = |text: &str| match Policy::from_json(text).unwrap_err().kind {
        ErrorKind::JsonSyntax { line, column, .. } => (line, column),
        kind => panic!("{kind:?}"),
    };
    assert_eq!(at(""), (1, 1));
    assert_eq!(at("\n"), (1, 1));
    assert_eq!(at("  "), (1, 3));
    assert_eq!(at("{"), (1, 2));
    assert_eq!(at("{\n"), (1, 2));
    assert_eq!(at("{\n  \"version\": 1,\n"), (2, 16));
    assert_eq!(at("{\"version\": 1, \"family\": \"ab"), (1, 29));
}

#[test]
fn json_strings_longer_than_any_field_are_refused_before_reading() {
    use csp_runtime::limits::MAX_JSON_STRING_LEN;
    let with = |s: &str| format!("{{\n  {OBS},\n  \"family\": \"{s}\", \"actions\": [0]}}");
    let long = "a".repeat(MAX_JSON_STRING_LEN + 1);
    match Policy::from_json(&with(&long)).unwrap_err().kind {
        ErrorKind::JsonSyntax { line, column, .. } => assert_eq!((line, column), (3, 13)),
        kind => panic!("{kind:?}"),
    }
    // At the limit the string is read (and refused as a name, being too long for one).
    let at_limit = "a".repeat(MAX_JSON_STRING_LEN);
    let (kind, path) = json_err(&with(&at_limit));
    assert!(matches!(kind, ErrorKind::InvalidName { .. }), "{kind:?}");
    assert_eq!(path, "family");
    // Escaped quotes do not end a string.
    let quotes = "\\\"".repeat(MAX_JSON_STRING_LEN / 2 + 1);
    assert!(matches!(
        Policy::from_json(&with(&quotes)).unwrap_err().kind,
        ErrorKind::JsonSyntax { .. }
    ));
}

#[test]
fn duplicate_json_keys_are_errors() {
    let dup = |text: &str| match Policy::from_json(text) {
        Err(e) => (e.kind, e.path),
        Ok(p) => panic!("accepted {text}: {p:?}"),
    };
    let duplicate = |key: &str| ErrorKind::Duplicate {
        what: format!("JSON key `{key}`"),
    };
    let (kind, path) = dup(&format!(
        r#"{{{OBS}, "actions": [{{"var": 0, "var": 1}}]}}"#
    ));
    assert_eq!((kind, path.as_str()), (duplicate("var"), "actions[0].var"));
    // Escapes spell the same key.
    let (kind, path) = dup(&format!(
        r#"{{{OBS}, "actions": [{{"var": 0, "v\u0061r": 1}}]}}"#
    ));
    assert_eq!((kind, path.as_str()), (duplicate("var"), "actions[0].var"));
    let (kind, path) = dup(&format!(r#"{{{OBS}, "actions": [1], "actions": [2]}}"#));
    assert_eq!((kind, path.as_str()), (duplicate("actions"), "actions"));
    let (kind, path) = dup(&format!(
        r#"{{{OBS}, "actions": [{{"op": "sin", "op": "cos", "args": [1]}}]}}"#
    ));
    assert_eq!((kind, path.as_str()), (duplicate("op"), "actions[0].op"));
    let (kind, path) = dup(&format!(
        r#"{{{OBS}, "actions": [0], "task": [{{"name": "k", "value": 1, "value": 2}}]}}"#
    ));
    assert_eq!((kind, path.as_str()), (duplicate("value"), "task[0].value"));
    let (kind, path) = dup(r#"{"version": 1, "version": 1, "observations": [], "actions": [0]}"#);
    assert_eq!((kind, path.as_str()), (duplicate("version"), "version"));
    let e = Policy::from_json(&format!(
        r#"{{{OBS}, "actions": [{{"op": "linear", "weights": [1], "args": [1], "bias": 0, "bias": 1}}]}}"#
    ))
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "at actions[0].bias: JSON key `bias` is given twice"
    );
}

#[test]
fn json_depth_is_limited() {
    let mut e = String::from(r#"{"var": 0}"#);
    for _ in 0..MAX_DEPTH {
        e = format!(r#"{{"op": "sin", "args": [{e}]}}"#);
    }
    let (kind, path) = json_err(&format!(r#"{{{OBS}, "actions": [{e}]}}"#));
    assert_eq!(kind, ErrorKind::TooDeep { limit: MAX_DEPTH });
    assert!(path.starts_with("actions[0].args[0]"));
}

#[test]
fn validation_reports_json_paths_for_policies_built_in_code() {
    let mut p = Policy {
        meta: Metadata::unbounded(2, 1),
        actions: vec![Expr::Call(Op::Sin, vec![Expr::Var(0), Expr::Var(1)])],
    };
    let e = p.validate().unwrap_err();
    assert_eq!(e.path, "actions[0].args");
    p.actions[0] = Expr::Linear {
        terms: vec![(1.0, Expr::Var(0)), (f64::NAN, Expr::Var(1))],
        bias: 0.0,
    };
    assert_eq!(p.validate().unwrap_err().path, "actions[0].weights[1]");
    p.actions[0] = Expr::Var(0);
    p.meta.obs_names[1] = "x0".into();
    assert_eq!(p.validate().unwrap_err().path, "observations[1].name");
    // A tree far deeper than the limit is rejected without recursing through it.
    let mut deep = Expr::Var(0);
    for _ in 0..200_000 {
        deep = Expr::Call(Op::Sin, vec![deep]);
    }
    p.meta.obs_names[1] = "x1".into();
    p.actions[0] = deep;
    assert_eq!(
        p.validate().unwrap_err().kind,
        ErrorKind::TooDeep { limit: MAX_DEPTH }
    );
    // Dropping such a tree recursively would overflow the stack: unwind it by hand.
    let mut e = p.actions.pop().unwrap();
    while let Expr::Call(_, mut args) = e {
        e = args.pop().unwrap_or(Expr::Const(0.0));
    }
}
