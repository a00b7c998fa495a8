//! The compiled program against the tree evaluator, and the numeric guarantees: finite in,
//! finite out; NaN and infinite observations detectable.

mod common;

use csp_runtime::ops::{self, Op};
use csp_runtime::{ErrorKind, EvalError, Expr, Metadata, Policy, Program, Real, Scratch};
use proptest::prelude::*;

fn run<T: Real>(p: &Policy, prog: &mut Program<T>, obs: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let obs_t: Vec<T> = obs.iter().map(|&v| T::from_f64(v)).collect();
    let mut tree = vec![T::ZERO; p.action_dim()];
    p.act_reference(&obs_t, &mut tree);
    let mut tape = vec![T::ZERO; p.action_dim()];
    prog.act(&obs_t, &mut tape);
    (
        tree.iter().map(|v| v.to_f64()).collect(),
        tape.iter().map(|v| v.to_f64()).collect(),
    )
}

/// Whether `act_batch` over the rows of `inputs` gives `act`'s actions row by row, bit for bit.
fn batch_equals_single<T: Real>(p: &Policy, prog: &mut Program<T>, inputs: &[Vec<f64>]) -> bool {
    let flat: Vec<T> = inputs.concat().into_iter().map(T::from_f64).collect();
    let mut batch = vec![T::ZERO; inputs.len() * p.action_dim()];
    prog.act_batch(&flat, &mut batch);
    inputs.iter().enumerate().all(|(r, obs)| {
        let (_, single) = run(p, prog, obs);
        let row = &batch[r * p.action_dim()..(r + 1) * p.action_dim()];
        row.iter()
            .zip(&single)
            .all(|(a, b)| common::same(a.to_f64(), *b))
    })
}

fn policy_and_obs() -> impl Strategy<Value = (Policy, Vec<Vec<f64>>)> {
    common::policy().prop_flat_map(|p| {
        let n = p.obs_dim();
        (
            Just(p),
            prop::collection::vec(prop::collection::vec(common::obs_value(), n), 1..20),
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: common::cases(512), ..ProptestConfig::default() })]

    /// Same operations in the same order: the tape equals the tree bit for bit, in f64 and f32,
    /// single state and batch.
    #[test]
    fn tape_equals_tree_evaluator((p, inputs) in policy_and_obs()) {
        prop_assume!(p.validate().is_ok());
        let mut p64 = p.compile::<f64>().unwrap();
        // Constants beyond f32's range are refused in f32 (and only they).
        let mut p32 = match p.compile::<f32>() {
            Ok(p32) => Some(p32),
            Err(e) => {
                prop_assert!(matches!(e.kind, ErrorKind::OutOfRange { .. }), "{e}");
                None
            }
        };
        for obs in &inputs {
            let (tree, tape) = run(&p, &mut p64, obs);
            for (a, b) in tree.iter().zip(&tape) {
                prop_assert!(common::same(*a, *b), "f64 tree {a} tape {b}\n{}", p.to_text());
            }
            if let Some(p32) = &mut p32 {
                let (tree, tape) = run(&p, p32, obs);
                for (a, b) in tree.iter().zip(&tape) {
                    prop_assert!(common::same(*a, *b), "f32 tree {a} tape {b}\n{}", p.to_text());
                }
            }
        }
        // Batch: the rows one after the other (in f32 through the SIMD lane kernels).
        prop_assert!(batch_equals_single(&p, &mut p64, &inputs), "f64 batch\n{}", p.to_text());
        if let Some(p32) = &mut p32 {
            prop_assert!(batch_equals_single(&p, p32, &inputs), "f32 batch\n{}", p.to_text());
        }
    }

    /// For finite arguments every regularized operator is finite (the clamps' purpose), up to
    /// the documented edges: `div` by a tiny denominator of a huge numerator, and `cond`'s blend
    /// of two values near `f64::MAX`.
    #[test]
    fn operators_are_finite_on_finite_inputs(
        a in -1e300f64..1e300, b in -1e300f64..1e300, c in -1e300f64..1e300,
    ) {
        for op in Op::ALL {
            let v = op.apply(&[a, b, c]);
            prop_assert!(v.is_finite(), "{op}({a}, {b}, {c}) = {v}");
        }
        let small = [a * 1e-290, b * 1e-290, c * 1e-290];
        for op in Op::ALL {
            let v: f32 = op.apply(&[small[0] as f32, small[1] as f32, small[2] as f32]);
            prop_assert!(v.is_finite(), "f32 {op}{small:?} = {v}");
        }
    }

    /// Policies without exact products or quotients, with constants of at most 1e6 in
    /// magnitude, give finite actions for finite observations up to 1e6 (linear combinations
    /// are the only thing that can overflow, and these magnitudes keep them below 1e60).
    #[test]
    fn regularized_policies_give_finite_actions((p, inputs) in policy_and_obs()) {
        fn tame(c: f64) -> f64 {
            c.clamp(-1e6, 1e6)
        }
        /// The same tree with every exact product and quotient replaced by `mul` and `div`.
        fn regularize(e: &Expr) -> Expr {
            match e {
                Expr::Const(c) => Expr::Const(tame(*c)),
                Expr::Product(a, b) => Expr::Call(Op::Mul, vec![regularize(a), regularize(b)]),
                Expr::Quotient(a, b) => Expr::Call(Op::Div, vec![regularize(a), regularize(b)]),
                Expr::Call(op, args) => Expr::Call(*op, args.iter().map(regularize).collect()),
                Expr::Linear { terms, bias } => Expr::Linear {
                    terms: terms.iter().map(|(w, t)| (tame(*w), regularize(t))).collect(),
                    bias: tame(*bias),
                },
                leaf => leaf.clone(),
            }
        }
        let p = Policy { actions: p.actions.iter().map(regularize).collect(), ..p };
        prop_assume!(p.validate().is_ok());
        let mut prog = p.compile::<f64>().unwrap();
        let mut out = vec![0.0; p.action_dim()];
        for obs in &inputs {
            prop_assert_eq!(prog.act_checked(obs, &mut out), Ok(()));
        }
    }
}

fn cartpole() -> Policy {
    Policy::parse(
        "version: 1\nobs x0\nobs x1\naction a0: in [-10, 10]\n\
         a0 = tanh(0.5*x0 + mul(x1, x0) + log(x1))\n",
    )
    .unwrap()
}

#[test]
fn nan_and_infinite_observations_are_reported_by_the_checked_act() {
    let mut prog = cartpole().compile::<f64>().unwrap();
    let mut out = [0.0];
    assert_eq!(prog.act_checked(&[0.1, 0.2], &mut out), Ok(()));
    assert!(out[0].is_finite());
    assert_eq!(
        prog.act_checked(&[0.1, f64::NAN], &mut out)
            .map_err(|e| match e {
                EvalError::NonFiniteObservation { row, index, .. } => (row, index),
                other => panic!("{other:?}"),
            }),
        Err((0, 1))
    );
    // Unchecked, NaN propagates to the action: every operator keeps NaN.
    prog.act(&[f64::NAN, 0.2], &mut out);
    assert!(out[0].is_nan());
    // An infinite observation is NOT visible in the unchecked result when a clamp binds first:
    // mul clamps inf to 100 and log(inf) is inf, tanh(inf) = 1: a finite action.
    prog.act(&[0.1, f64::INFINITY], &mut out);
    assert_eq!(out[0], 10.0);
    assert!(matches!(
        prog.act_checked(&[0.1, f64::INFINITY], &mut out),
        Err(EvalError::NonFiniteObservation { index: 1, .. })
    ));
}

#[test]
fn overflow_from_huge_finite_observations_is_reported_as_a_non_finite_action() {
    // x0*x0 overflows to inf, and inf - inf is NaN.
    let p = Policy::parse("version: 1\nobs x0\na0 = tanh(x0*x0 - x0*x0)\n").unwrap();
    let mut prog = p.compile::<f64>().unwrap();
    let mut out = [0.0];
    assert_eq!(
        prog.act_checked(&[1e200], &mut out),
        Err(EvalError::NonFiniteAction { row: 0, index: 0 })
    );
    assert_eq!(prog.act_checked(&[3.0], &mut out), Ok(()));
}

#[test]
fn checked_batch_reports_lengths_and_rows() {
    let mut prog = cartpole().compile::<f32>().unwrap();
    let mut out = [0.0f32; 3];
    assert_eq!(
        prog.act_batch_checked(&[0.0; 5], &mut out),
        Err(EvalError::ObsLength {
            expected: 6,
            found: 5
        })
    );
    let obs = [0.1, 0.2, 0.3, f32::NEG_INFINITY, 0.5, 0.6];
    assert!(matches!(
        prog.act_batch_checked(&obs, &mut out),
        Err(EvalError::NonFiniteObservation {
            row: 1,
            index: 1,
            ..
        })
    ));
    assert_eq!(
        prog.act_checked(&[0.0; 3], &mut out[..1]),
        Err(EvalError::ObsLength {
            expected: 2,
            found: 3
        })
    );
}

#[test]
fn constants_fold_and_leaves_cost_no_instruction() {
    // sin(1)*2 + x0: the constant folds, and the output instruction computes the affine sum
    // itself (`OutAffine`), so the whole policy is one instruction.
    let p = Policy::parse("version: 1\nobs x0\na0 = tanh(2*sin(1) + x0)\n").unwrap();
    let prog = p.compile::<f64>().unwrap();
    assert_eq!(prog.n_instructions(), 1);
    // An operator computes its own argument's sum too: exp(0.5*x0 + 1), then the output.
    let p = Policy::parse("version: 1\nobs x0\na0 = tanh(exp(0.5*x0 + 1))\n").unwrap();
    assert_eq!(p.compile::<f64>().unwrap().n_instructions(), 2);
    // A whole constant formula is just the output instruction.
    let p = Policy::parse("version: 1\nobs x0\na0 = tanh(exp(cos(0.5)))\n").unwrap();
    assert_eq!(p.compile::<f32>().unwrap().n_instructions(), 1);
    // Two- and three-argument operators compute their one-term operands: mul, then the output.
    let p =
        Policy::parse("version: 1\nobs x0\nobs x1\na0 = tanh(mul(0.5*x0 + 1, 2*x1))\n").unwrap();
    assert_eq!(p.compile::<f64>().unwrap().n_instructions(), 2);
}

#[test]
fn plain_operands_read_a_negative_zero_as_it_is() {
    // A plain operand of a two-argument instruction is computed as `-0 + 1*v`, which keeps the
    // sign of a zero: `1 / -0` is `-inf` in the tree evaluator, so the action is -1 in both.
    let p = Policy::parse("version: 1\nobs x0\nobs x1\na0 = tanh(x1 / x0)\n").unwrap();
    for obs in [[-0.0, 1.0], [0.0, 1.0]] {
        let mut tree = [0.0];
        p.act_reference(&obs, &mut tree);
        let mut tape = [0.0];
        p.compile::<f64>().unwrap().act(&obs, &mut tape);
        assert_eq!(tape, tree);
        assert_eq!(tape[0], if obs[0].is_sign_negative() { -1.0 } else { 1.0 });
    }
}

#[test]
fn outputs_map_to_the_action_bounds() {
    let mut meta = Metadata::unbounded(1, 2);
    meta.action_low = vec![-1.0, 0.0];
    meta.action_high = vec![1.0, 4.0];
    let p = Policy {
        meta,
        actions: vec![Expr::Var(0), Expr::Var(0)],
    };
    let mut prog = p.compile::<f64>().unwrap();
    let mut out = [0.0; 2];
    prog.act(&[0.3], &mut out);
    let t = csp_runtime::kernels::tanh(0.3);
    assert_eq!(out, [t, (t + 1.0) * 0.5 * 4.0]);
    // The regularized operators are the ones of `ops`.
    assert_eq!(ops::div(1.0, 0.005), 0.0);
}

/// Runs each of `evaluators` on a thread of its own over every state, each in its own order
/// (strides coprime to the count), so that no two register files are ever in the same state;
/// the actions, per thread, in state order.
fn on_threads<E: Send>(
    states: &[[f64; 2]],
    evaluators: Vec<E>,
    act: impl Fn(&mut E, &[f64]) -> f64 + Sync,
) -> Vec<Vec<f64>> {
    let act = &act;
    std::thread::scope(|scope| {
        let handles: Vec<_> = evaluators
            .into_iter()
            .zip([1, 3, 7, 9])
            .map(|(mut e, step)| {
                scope.spawn(move || {
                    let mut out = vec![0.0; states.len()];
                    for i in (0..states.len()).map(|i| (i * step) % states.len()) {
                        out[i] = act(&mut e, &states[i]);
                    }
                    out
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    })
}

fn assert_same_bits(results: &[Vec<f64>], want: &[f64]) {
    for got in results {
        assert!(
            got.iter()
                .zip(want)
                .all(|(g, w)| g.to_bits() == w.to_bits())
        );
    }
}

#[test]
fn clones_share_the_plan_and_evaluate_on_their_own_threads_with_the_same_bits() {
    fn send_sync<T: Send + Sync>() {}
    send_sync::<Program<f32>>();
    send_sync::<Program<f64>>();
    send_sync::<Scratch<f64>>();

    let p = cartpole();
    let mut single = p.compile::<f64>().unwrap();
    let states: Vec<[f64; 2]> = (0..400)
        .map(|k| {
            let t = k as f64 * 0.37;
            [3.0 * t.sin(), 2.0 * (0.7 * t).cos()]
        })
        .collect();
    let want: Vec<f64> = states
        .iter()
        .map(|s| {
            let mut a = [0.0];
            single.act(s, &mut a);
            a[0]
        })
        .collect();
    // Four clones, each on its own thread, all sharing one plan.
    let clones: Vec<Program<f64>> = (0..4).map(|_| single.clone()).collect();
    assert!(clones.iter().all(|c| c.shares_plan_with(&single)));
    let results = on_threads(&states, clones, |prog, s| {
        let mut a = [0.0];
        prog.act(s, &mut a);
        a[0]
    });
    assert_same_bits(&results, &want);
    let other = p.compile::<f64>().unwrap();
    assert!(!other.shares_plan_with(&single));

    // One `&Program` for every thread, each with a scratch of its own: the same bits.
    let shared = &single;
    let scratches: Vec<Scratch<f64>> = (0..4).map(|_| shared.scratch()).collect();
    let results = on_threads(&states, scratches, |scratch, s| {
        let mut a = [0.0];
        shared.act_with(scratch, s, &mut a);
        a[0]
    });
    assert_same_bits(&results, &want);
    // The batch and checked forms agree with the program's own.
    let flat: Vec<f64> = states.iter().flatten().copied().collect();
    let mut scratch = single.scratch();
    let mut batch = vec![0.0; states.len()];
    single.act_batch_with(&mut scratch, &flat, &mut batch);
    assert_same_bits(&[batch.clone()], &want);
    let mut checked = vec![0.0; states.len()];
    single
        .act_batch_checked_with(&mut scratch, &flat, &mut checked)
        .unwrap();
    assert_eq!(batch, checked);
    let mut a = [0.0];
    single
        .act_checked_with(&mut scratch, &states[5], &mut a)
        .unwrap();
    assert_eq!(a[0].to_bits(), want[5].to_bits());
    assert!(
        single
            .act_checked_with(&mut scratch, &[f64::NAN, 0.0], &mut a)
            .is_err()
    );
}

#[test]
#[should_panic(expected = "a scratch made by another program")]
fn a_scratch_serves_only_its_own_program() {
    let p = Policy::parse("version: 1\nobs x0\na0 = tanh(2*x0)\n").unwrap();
    let (one, two) = (p.compile::<f32>().unwrap(), p.compile::<f32>().unwrap());
    let mut foreign = two.scratch();
    one.act_with(&mut foreign, &[1.0], &mut [0.0]);
}
