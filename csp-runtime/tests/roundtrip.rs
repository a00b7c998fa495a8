//! Both formats round-trip: `parse(print(p)) == p` on canonical policies (text) and on every
//! valid policy (JSON), and the printer's output of anything parsed is a fixed point.

mod common;

use csp_runtime::{Expr, Op, Policy};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig { cases: common::cases(512), ..ProptestConfig::default() })]

    /// For any tree, the text parser returns exactly the canonical form of the printed tree;
    /// the canonical form is canonical and a fixed point.
    #[test]
    fn text_parses_back_to_the_canonical_form(p in common::policy()) {
        // Valid includes: folding the constants for the canonical form stays finite.
        prop_assume!(p.validate().is_ok());
        let canonical = p.canonical();
        prop_assert!(canonical.validate().is_ok());
        for e in &canonical.actions {
            prop_assert!(e.is_canonical(), "not canonical: {e:?}");
            prop_assert_eq!(&e.canonical(), e);
        }
        let text = p.to_text();
        let parsed = Policy::parse(&text)
            .map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
        prop_assert_eq!(&parsed, &canonical, "text:\n{}", text);
        // And a canonical policy prints to the same text and parses to itself.
        let reparsed = Policy::parse(&canonical.to_text());
        prop_assert_eq!(reparsed.as_ref(), Ok(&canonical));
    }

    /// JSON keeps the tree exactly as it is, canonical or not.
    #[test]
    fn json_round_trips_exactly(p in common::policy()) {
        prop_assume!(p.validate().is_ok());
        let json = p.to_json();
        let back = Policy::from_json(&json)
            .map_err(|e| TestCaseError::fail(format!("{e}\n{json}")))?;
        prop_assert_eq!(back, p);
    }

    /// Every f64 that a formula can hold survives the text format bit for bit.
    #[test]
    fn numbers_round_trip_exactly(w in prop::num::f64::NORMAL | prop::num::f64::SUBNORMAL) {
        let p = Policy {
            meta: csp_runtime::Metadata::unbounded(1, 1),
            actions: vec![Expr::Var(0).scaled(w)],
        };
        let back = Policy::parse(&p.to_text()).unwrap();
        let Expr::Linear { terms, .. } = &back.actions[0] else {
            return Err(TestCaseError::fail("not a linear term"));
        };
        prop_assert_eq!(terms[0].0.to_bits(), w.to_bits());
    }
}

#[test]
fn the_documented_example_parses_and_prints_back() {
    let text = "\
# cart-pole, exported for one task
version: 1
family: cartpole-fl-ood
obs x0: cart_position in [-4.8, 4.8]
obs x1: cart_velocity in [-inf, inf]
obs x2: pole_angle in [-0.418, 0.418]
obs x3: pole_velocity
action a0: in [-1, 1]
z: [0.12, -0.5, 0.03, 0.9, -1.1]
task pole_length: 0.5
a0 = tanh(0.83*x2 + 1.2*sin(0.4*x3 - 0.1))
";
    let p = Policy::parse(text).unwrap();
    assert_eq!(p.obs_dim(), 4);
    assert_eq!(p.meta.obs_names[3], "pole_velocity");
    assert_eq!(p.meta.obs_high[3], f64::INFINITY);
    assert_eq!(p.meta.task, vec![("pole_length".to_string(), 0.5)]);
    let printed = p.to_text();
    assert_eq!(
        printed,
        "\
version: 1
family: cartpole-fl-ood
obs x0: cart_position in [-4.8, 4.8]
obs x1: cart_velocity in [-inf, inf]
obs x2: pole_angle in [-0.418, 0.418]
obs x3: pole_velocity in [-inf, inf]
action a0: in [-1, 1]
z: [0.12, -0.5, 0.03, 0.9, -1.1]
task pole_length: 0.5
a0 = tanh(0.83*x2 + 1.2*sin(0.4*x3 - 0.1))
"
    );
    assert_eq!(Policy::parse(&printed).unwrap(), p);
    assert_eq!(Policy::from_json(&p.to_json()).unwrap(), p);
}

#[test]
fn the_parser_builds_the_documented_node_kinds() {
    let p = Policy::parse(
        "version: 1\nobs x0\nobs x1\n\
         a0 = tanh(mul(x0, x1) + x0*x1 + x0/x1 + x0/2 + 2*3*x0 - -x1 + cond(x0, 1, 2))\n",
    )
    .unwrap();
    let Expr::Linear { terms, bias } = &p.actions[0] else {
        panic!("expected a sum, got {:?}", p.actions[0]);
    };
    assert_eq!(*bias, 0.0);
    let x = |i| Box::new(Expr::Var(i));
    assert_eq!(
        terms,
        &vec![
            (1.0, Expr::Call(Op::Mul, vec![Expr::Var(0), Expr::Var(1)])),
            (1.0, Expr::Product(x(0), x(1))),
            (1.0, Expr::Quotient(x(0), x(1))),
            (1.0, Expr::Quotient(x(0), Box::new(Expr::Const(2.0)))),
            (6.0, Expr::Var(0)),
            (1.0, Expr::Var(1)),
            (
                1.0,
                Expr::Call(
                    Op::Cond,
                    vec![Expr::Var(0), Expr::Const(1.0), Expr::Const(2.0)]
                )
            ),
        ]
    );
}

#[test]
fn whitespace_comments_and_crlf_do_not_matter() {
    let a = Policy::parse("version: 1\nobs x0\na0 = tanh(0.5*x0 + 1)\n").unwrap();
    let b = Policy::parse(
        "  # header\r\n\tversion:1 # v\r\n\r\nobs   x0 :\r\na0=tanh( 0.5 * x0+1 )   # done",
    )
    .unwrap();
    assert_eq!(a, b);
}

/// Trees exactly at the depth limit, of every shape the printer writes, parse back: the
/// parser's depth bookkeeping is exact on printed text.
#[test]
fn trees_at_the_depth_limit_round_trip() {
    use csp_runtime::limits::MAX_DEPTH;
    let shapes: [fn(Expr) -> Expr; 5] = [
        |e| Expr::Call(Op::Sin, vec![e]),
        |e| Expr::Product(Box::new(e), Box::new(Expr::Var(1))),
        |e| Expr::Quotient(Box::new(Expr::Var(1)), Box::new(e)),
        |e| Expr::Call(Op::Cos, vec![e]).scaled(0.5),
        |e| Expr::Linear {
            terms: vec![(-1.0, Expr::Call(Op::Exp, vec![e])), (2.0, Expr::Var(0))],
            bias: 1.0,
        },
    ];
    for (k, shape) in shapes.iter().enumerate() {
        let mut e = Expr::Var(0);
        for _ in 0..MAX_DEPTH {
            let next = shape(e.clone());
            if next.depth() > MAX_DEPTH {
                break;
            }
            e = next;
        }
        assert!(e.depth() >= MAX_DEPTH - 1, "shape {k}: depth {}", e.depth());
        let p = Policy {
            meta: csp_runtime::Metadata::unbounded(2, 1),
            actions: vec![e.canonical()],
        };
        let text = p.to_text();
        assert_eq!(Policy::parse(&text).unwrap(), p, "shape {k}");
        // One level more is refused.
        let deeper = Policy {
            actions: vec![Expr::Call(Op::Cos, vec![p.actions[0].clone()])],
            ..p.clone()
        };
        if deeper.actions[0].depth() > MAX_DEPTH {
            assert!(Policy::parse(&deeper.to_text()).is_err(), "shape {k}");
        }
    }
}
