//! Numerical edge cases of the evaluators, each in every evaluator: the tree evaluator
//! (`act_reference`), and the compiled program in `f32` and `f64`, one state and a batch.

use csp_runtime::ops::{self, Op};
use csp_runtime::{ErrorKind, Policy, Real};

/// The actions of `policy` at `obs` from each evaluator in `T`: tree, `act`, `act_batch` (the
/// state repeated over more than one block, so that both the full-block and the partial-block
/// path run).
fn all_actions<T: Real>(policy: &Policy, obs: &[T]) -> Vec<(&'static str, Vec<T>)> {
    let a = policy.action_dim();
    let mut tree = vec![T::ZERO; a];
    policy.act_reference(obs, &mut tree);
    let mut program = policy.compile::<T>().unwrap();
    let mut single = vec![T::ZERO; a];
    program.act(obs, &mut single);
    let rows = 11;
    let batch_obs: Vec<T> = (0..rows).flat_map(|_| obs.iter().copied()).collect();
    let mut batch = vec![T::ZERO; a * rows];
    program.act_batch(&batch_obs, &mut batch);
    let mut out = vec![("tree", tree), ("act", single)];
    for r in [0, 8, 10] {
        out.push(("act_batch", batch[r * a..(r + 1) * a].to_vec()));
    }
    out
}

fn bits<T: Real>(v: &[T]) -> Vec<u64> {
    v.iter().map(|x| x.to_f64().to_bits()).collect()
}

#[test]
fn actions_stay_inside_their_bounds_after_the_transform() {
    let p =
        Policy::parse("version: 1\nobs x0\naction a0: in [-1e6, 0.003]\na0 = tanh(x0)\n").unwrap();
    for (who, a) in all_actions::<f64>(&p, &[40.0]) {
        assert!(a[0] <= 0.003, "{who} f64: {:e}", a[0]);
        assert_eq!(a[0], 0.003, "{who} f64");
    }
    for (who, a) in all_actions::<f32>(&p, &[40.0]) {
        assert!(a[0] <= 0.003f32, "{who} f32: {:e}", a[0]);
    }
    // Both ends, many bounds and arguments: never outside [lo, hi] in the evaluation type, and
    // every evaluator gives the same bits.
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for _ in 0..300 {
        let lo = -(10f64.powf(next() * 12.0 - 6.0));
        let hi = 10f64.powf(next() * 12.0 - 6.0) * if next() < 0.3 { -1e-7 } else { 1.0 };
        let (lo, hi) = if lo < hi { (lo, hi) } else { (hi * 2.0, lo) };
        let text = format!(
            "version: 1\nobs x0\naction a0: in [{lo:e}, {hi:e}]\naction a1: in [{lo:e}, \
             {hi:e}]\na0 = tanh(x0)\na1 = tanh(-x0)\n"
        );
        let p = Policy::parse(&text).unwrap();
        let (lo, hi) = (p.meta.action_low[0], p.meta.action_high[0]);
        for x in [40.0, 20.0, 9.0, 3.0, 0.5, 0.0] {
            let runs = all_actions::<f64>(&p, &[x]);
            for (who, a) in &runs {
                for &v in a {
                    assert!(
                        lo <= v && v <= hi,
                        "{who} f64 {v:e} outside [{lo:e}, {hi:e}]"
                    );
                }
                assert_eq!(bits(a), bits(&runs[0].1), "{who} f64 at {x}");
            }
            let (lo, hi) = (lo as f32, hi as f32);
            let runs = all_actions::<f32>(&p, &[x as f32]);
            for (who, a) in &runs {
                for &v in a {
                    assert!(
                        lo <= v && v <= hi,
                        "{who} f32 {v:e} outside [{lo:e}, {hi:e}]"
                    );
                }
                assert_eq!(bits(a), bits(&runs[0].1), "{who} f32 at {x}");
            }
        }
    }
    // NaN stays NaN.
    for (who, a) in all_actions::<f64>(&p, &[f64::NAN]) {
        assert!(a[0].is_nan(), "{who}");
    }
}

#[test]
fn f32_programs_refuse_constants_outside_the_f32_range() {
    let cases = [
        ("sin(1e39*x0)", "1e39", "actions[0].args[0].weights[0]"),
        ("sin(x0) + 1e39", "1e39", "actions[0].bias"),
        ("mul(x0, -4e38)", "-4e38", "actions[0].args[1]"),
        ("x0*5e38", "5e38", "actions[0].weights[0]"),
    ];
    for (formula, constant, path) in cases {
        let text = format!("version: 1\nobs x0\na0 = tanh({formula})\n");
        let p = Policy::parse(&text).unwrap();
        assert!(p.compile::<f64>().is_ok(), "{formula}");
        let e = p.compile::<f32>().unwrap_err();
        let ErrorKind::OutOfRange { value, float } = e.kind else {
            panic!("{formula}: {e}");
        };
        assert_eq!(value, constant.parse::<f64>().unwrap(), "{formula}");
        assert_eq!(float, "f32");
        assert_eq!(e.path, path, "{formula}");
        assert_eq!(
            e.to_string(),
            format!("at {path}: the constant {constant} is outside the range of f32")
        );
    }
    // Action bounds too.
    let p = Policy::parse("version: 1\nobs x0\naction a0: in [-1e39, 1]\na0 = tanh(x0)\n").unwrap();
    let e = p.compile::<f32>().unwrap_err();
    assert!(matches!(e.kind, ErrorKind::OutOfRange { .. }), "{e}");
    assert_eq!(e.path, "action_bounds[0].low");
    // The largest f32 itself, and constants that round to it, are fine; so are tiny ones.
    for c in ["3.4028235e38", "3.40282356e38", "1e-50"] {
        let text = format!("version: 1\nobs x0\na0 = tanh(sin({c}*x0))\n");
        let p = Policy::parse(&text).unwrap();
        assert!(p.compile::<f32>().is_ok(), "{c}");
    }
}

#[test]
fn cond_has_an_exact_tail_and_no_nan_from_zero_times_infinity() {
    let inf = f64::INFINITY;
    // The sigmoid below where e^-a overflows: e^a, not 0.
    assert_eq!(ops::sigmoid(-720.0f64), csp_runtime::kernels::exp(-720.0));
    assert!(ops::sigmoid(-720.0f64) > 0.0);
    assert!(ops::sigmoid(-95.0f32) > 0.0);
    assert_eq!(ops::sigmoid(-95.0f32), csp_runtime::kernels::expf(-95.0));
    assert_eq!(ops::sigmoid(-inf), 0.0);
    assert_eq!(ops::sigmoid(inf), 1.0);
    // Where the sigmoid does not overflow, the same bits as before: 1 / (1 + e^-a).
    for a in [-709.0, -50.0, -1.5, 0.0, 2.0, 40.0] {
        let want = 1.0 / (1.0 + csp_runtime::kernels::exp(-a));
        assert_eq!(ops::sigmoid(a).to_bits(), want.to_bits(), "{a}");
    }
    // Both weights of the blend are positive for finite `a`: an infinite branch wins.
    let cases: [([f64; 3], f64); 12] = [
        ([-710.0, inf, 0.5], inf),
        ([-1000.0, inf, 0.5], inf),
        ([40.0, 0.5, inf], inf),
        ([1000.0, 0.5, -inf], -inf),
        ([0.0, inf, inf], inf),
        ([-inf, inf, 0.5], inf),
        ([inf, 0.5, -inf], -inf),
        (
            [-720.0, 1e300, 0.5],
            0.5 + csp_runtime::kernels::exp(-720.0) * 1e300,
        ),
        ([-1000.0, 2.0, 0.5], 0.5),
        ([1000.0, 2.0, 0.5], 2.0),
        ([f64::NAN, inf, 0.5], f64::NAN),
        ([0.0, inf, -inf], f64::NAN),
    ];
    for (args, want) in cases {
        let got = Op::Cond.apply(&args);
        assert!(
            got == want || (got.is_nan() && want.is_nan()),
            "cond{args:?} = {got}, want {want}"
        );
    }
    let inf32 = f32::INFINITY;
    assert_eq!(Op::Cond.apply(&[-100.0f32, inf32, 0.5]), inf32);
    assert_eq!(Op::Cond.apply(&[-200.0f32, inf32, 0.5]), inf32);
    assert_eq!(Op::Cond.apply(&[30.0f32, 0.5, -inf32]), -inf32);
    assert!(Op::Cond.apply(&[f32::NAN, inf32, 0.5]).is_nan());
    // Every evaluator: an infinite observation in the branch.
    let p =
        Policy::parse("version: 1\nobs x0\nobs x1\na0 = tanh(cond(x0, x1, 0.5) - 1e30)\n").unwrap();
    for (x0, x1) in [(-710.0, inf), (-1000.0, inf), (-100.0, inf), (3.0, -inf)] {
        let want = if x1 > 0.0 { 1.0 } else { -1.0 };
        for (who, a) in all_actions::<f64>(&p, &[x0, x1]) {
            assert_eq!(a[0], want, "{who} f64 at {x0}, {x1}");
        }
        for (who, a) in all_actions::<f32>(&p, &[x0 as f32, x1 as f32]) {
            assert_eq!(a[0], want as f32, "{who} f32 at {x0}, {x1}");
        }
    }
}
