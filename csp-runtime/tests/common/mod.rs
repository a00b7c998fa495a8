//! Random trees, policies and inputs for the property tests.
#![allow(
    dead_code,
    reason = "each test binary uses a different part of this module"
)]

use csp_runtime::{Expr, Metadata, Op, Policy};
use proptest::prelude::*;

/// Constants as exported policies have them (short decimals, small integers), plus the
/// awkward ones: any finite f64, tiny and huge magnitudes, and negative zero.
pub fn number() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => (-20i32..20).prop_map(f64::from),
        4 => (-2000i32..2000, 1i32..5).prop_map(|(m, d)| f64::from(m) / 10f64.powi(d)),
        3 => -10.0f64..10.0,
        1 => prop::num::f64::NORMAL | prop::num::f64::SUBNORMAL | prop::num::f64::ZERO,
        1 => prop_oneof![Just(-0.0), Just(1e-7), Just(-2.5e20), Just(123456789.0)],
    ]
}

/// Any tree over `obs_dim` variables, canonical or not, of depth at most about `depth`.
pub fn expr(obs_dim: usize, depth: u32) -> BoxedStrategy<Expr> {
    let leaf = if obs_dim == 0 {
        number().prop_map(Expr::Const).boxed()
    } else {
        prop_oneof![
            number().prop_map(Expr::Const),
            (0..obs_dim).prop_map(Expr::Var),
        ]
        .boxed()
    };
    leaf.prop_recursive(depth, 160, 4, |inner| {
        prop_oneof![
            3 => (prop::collection::vec((number(), inner.clone()), 0..5), number())
                .prop_map(|(terms, bias)| Expr::Linear { terms, bias }),
            3 => (prop::sample::select(Op::ALL.to_vec()), prop::collection::vec(inner.clone(), 3))
                .prop_map(|(op, mut args)| {
                    args.truncate(op.arity());
                    Expr::Call(op, args)
                }),
            1 => (inner.clone(), inner.clone())
                .prop_map(|(a, b)| Expr::Product(Box::new(a), Box::new(b))),
            1 => (inner.clone(), inner)
                .prop_map(|(a, b)| Expr::Quotient(Box::new(a), Box::new(b))),
        ]
    })
    .boxed()
}

fn name() -> impl Strategy<Value = String> {
    "[A-Za-z_][A-Za-z0-9_.-]{0,10}".prop_filter("`in` is a keyword", |s| s != "in")
}

fn bounds() -> impl Strategy<Value = (f64, f64)> {
    prop_oneof![
        Just((f64::NEG_INFINITY, f64::INFINITY)),
        (number(), 0.0f64..100.0).prop_map(|(lo, w)| (lo, lo + w)),
        number().prop_map(|lo| (lo, f64::INFINITY)),
        number().prop_map(|hi| (f64::NEG_INFINITY, hi)),
    ]
}

fn action_bounds() -> impl Strategy<Value = (f64, f64)> {
    prop_oneof![
        Just((-1.0, 1.0)),
        (number(), 0.001f64..100.0).prop_map(|(lo, w)| (lo, lo + w)),
    ]
    .prop_filter("low < high", |(lo, hi)| lo < hi && hi.is_finite())
}

/// Metadata with random names (made unique by an index suffix), bounds, z and task.
pub fn metadata(obs_dim: usize, action_dim: usize) -> impl Strategy<Value = Metadata> {
    (
        prop::option::of("[a-z0-9][a-z0-9_.-]{0,12}"),
        prop::collection::vec((name(), bounds()), obs_dim),
        prop::collection::vec(action_bounds(), action_dim),
        prop::option::of(prop::collection::vec(number(), 0..6)),
        prop::collection::vec((name(), number()), 0..3),
    )
        .prop_map(|(family, obs, acts, z, task)| Metadata {
            family: family.filter(|f| f != "in"),
            obs_names: obs
                .iter()
                .enumerate()
                .map(|(i, (n, _))| format!("{}{i}", &n[..n.len().min(8)]))
                .collect(),
            obs_low: obs.iter().map(|(_, b)| b.0).collect(),
            obs_high: obs.iter().map(|(_, b)| b.1).collect(),
            action_low: acts.iter().map(|b| b.0).collect(),
            action_high: acts.iter().map(|b| b.1).collect(),
            z,
            task: task
                .into_iter()
                .enumerate()
                .map(|(i, (n, v))| (format!("{}{i}", &n[..n.len().min(8)]), v))
                .collect(),
        })
}

/// A policy over 0..6 observations with 1..4 random (not necessarily canonical) formulas.
pub fn policy() -> impl Strategy<Value = Policy> {
    (0usize..6, 1usize..4)
        .prop_flat_map(|(n, a)| (metadata(n, a), prop::collection::vec(expr(n, 5), a)))
        .prop_map(|(meta, actions)| Policy { meta, actions })
}

/// Observation values: mostly ordinary magnitudes, some where the clamps bind.
pub fn obs_value() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => -3.0f64..3.0,
        2 => -200.0f64..200.0,
        1 => prop_oneof![Just(0.0), Just(0.01), Just(0.001), Just(-0.0), Just(4.0), Just(-10.0)],
        1 => -1e6f64..1e6,
    ]
}

/// Same value, treating all NaNs as equal and -0 as 0 (what `==` already does).
pub fn same(a: f64, b: f64) -> bool {
    a == b || (a.is_nan() && b.is_nan())
}

/// `PROPTEST_CASES` from the environment if set (a longer fuzz campaign), else `default`.
pub fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}
