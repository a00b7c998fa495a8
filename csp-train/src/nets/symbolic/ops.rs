//! The candle twins of the operator set defined in `csp_runtime::ops`.
//!
//! Every function here computes exactly the runtime's formula, element-wise, on tensors of any
//! shape and float dtype, so autograd gives the operators' gradients. The constants come from
//! `csp_runtime::ops`; the tests at the bottom check values (f32 and f64) and gradients on grids
//! against the runtime functions, so the training network and the deployed formula cannot
//! drift apart.
//!
//! Gradients where a clamp binds are zero (the runtime's value is constant there), which is why
//! the penalties below exist: they push the operator inputs back into the region where the
//! regularized operator equals the plain one.

use anyhow::Result;
use candle_core::Tensor;
use csp_runtime::Op;
use csp_runtime::ops::{DIV_MIN_DENOMINATOR, EXP_MAX, EXP_MIN, LOG_MIN, MUL_CLAMP};

/// `x` clamped to `[lo, hi]` (either may be infinite), with gradient 1 where `x` is inside and
/// 0 where the clamp binds: the same values as `Tensor::clamp`, whose backward pass makes about
/// five times as many element-wise passes (masks for both sides of a `maximum` and of a
/// `minimum`, ties halved, and a reduction for each scalar bound broadcast to `x`'s shape).
/// The symbolic actor's backward pass runs one per operator input of every `mul`, `exp`,
/// `log` and `div`; this cut its time by about a quarter on the hopper sizes.
pub fn clamp(x: &Tensor, lo: f64, hi: f64) -> Result<Tensor> {
    let bound = x.detach().clamp(lo, hi)?;
    // Where the clamp does not bind it returns x itself, so equality is the inside mask.
    let inside = bound.eq(&x.detach())?;
    Ok(inside.where_cond(x, &bound)?)
}

/// `op` applied to `args` (each of the same shape; `op.arity()` of them).
pub fn apply(op: Op, args: &[Tensor]) -> Result<Tensor> {
    Ok(match op {
        Op::Mul => {
            let a = clamp(&args[0], -MUL_CLAMP, MUL_CLAMP)?;
            let b = clamp(&args[1], -MUL_CLAMP, MUL_CLAMP)?;
            (a * b)?
        }
        Op::Div => {
            // 0 where b < 0.01; the denominator is floored so the unused branch stays finite
            // and its gradient is exactly zero instead of 0 * inf.
            let (a, b) = (&args[0], &args[1]);
            let keep = b.ge(DIV_MIN_DENOMINATOR)?.to_dtype(a.dtype())?;
            ((a * keep)? / clamp(b, DIV_MIN_DENOMINATOR, f64::INFINITY)?)?
        }
        Op::Sin => args[0].sin()?,
        Op::Cos => args[0].cos()?,
        Op::Exp => clamp(&args[0], EXP_MIN, EXP_MAX)?.exp()?,
        Op::Log => clamp(&args[0], LOG_MIN, f64::INFINITY)?.log()?,
        Op::Id => args[0].clone(),
        Op::Cond => {
            let s = candle_nn::ops::sigmoid(&args[0])?;
            let one_minus = s.affine(-1.0, 1.0)?;
            ((&s * &args[1])? + (one_minus * &args[2])?)?
        }
    })
}

/// The sum over all elements of `op`'s penalty on `args`, or `None` for operators without one.
pub fn penalty_sum(op: Op, args: &[Tensor]) -> Result<Option<Tensor>> {
    Ok(match op {
        // relu(x - c) + relu(-c - x) == relu(|x| - c).
        Op::Mul => Some(
            ((args[0].abs()? - MUL_CLAMP)?.relu()?.sum_all()?
                + (args[1].abs()? - MUL_CLAMP)?.relu()?.sum_all()?)?,
        ),
        Op::Div => Some(
            args[1]
                .affine(-1.0, DIV_MIN_DENOMINATOR)?
                .relu()?
                .sum_all()?,
        ),
        Op::Exp => {
            let x = &args[0];
            Some(
                ((x - EXP_MAX)?.relu()?.sum_all()?
                    + x.affine(-1.0, EXP_MIN)?.relu()?.sum_all()?)?,
            )
        }
        Op::Log => Some(args[0].affine(-1.0, LOG_MIN)?.relu()?.sum_all()?),
        Op::Sin | Op::Cos | Op::Id | Op::Cond => None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device, Var};

    /// Inputs that cover every clamp region of every operator.
    fn grid() -> Vec<f64> {
        let mut g: Vec<f64> = (-60..=60).map(|i| i as f64 * 0.137).collect();
        g.extend([
            -250.0, -120.0, -100.5, -99.5, -12.0, -10.5, -9.5, -0.02, -0.0005, 0.0, 0.0005, 0.002,
            0.009, 0.011, 0.5, 3.9, 4.1, 99.5, 100.5, 130.0, 250.0,
        ]);
        g
    }

    fn args_for(op: Op) -> Vec<Vec<f64>> {
        let g = grid();
        match op.arity() {
            1 => vec![g],
            2 => {
                let (mut a, mut b) = (Vec::new(), Vec::new());
                for &x in g.iter().step_by(3) {
                    for &y in g.iter().step_by(2) {
                        a.push(x);
                        b.push(y);
                    }
                }
                vec![a, b]
            }
            _ => {
                let (mut a, mut b, mut c) = (Vec::new(), Vec::new(), Vec::new());
                for &x in g.iter().step_by(7) {
                    for &y in g.iter().step_by(9) {
                        a.push(x);
                        b.push(y);
                        c.push(-0.5 * y + 1.0);
                    }
                }
                vec![a, b, c]
            }
        }
    }

    #[test]
    fn values_equal_the_runtime_on_grids_in_f64_and_f32() {
        let dev = Device::Cpu;
        for op in Op::ALL {
            let cols = args_for(op);
            let n = cols[0].len();
            // f64: identical formulas, so equal to the last ulp or two.
            let t: Vec<Tensor> = cols
                .iter()
                .map(|c| Tensor::new(c.as_slice(), &dev).unwrap())
                .collect();
            let got = apply(op, &t).unwrap().to_vec1::<f64>().unwrap();
            for i in 0..n {
                let a: Vec<f64> = cols.iter().map(|c| c[i]).collect();
                let want = op.apply(&a);
                let tol = 1e-12 * want.abs().max(1.0);
                assert!(
                    (got[i] - want).abs() <= tol,
                    "{op} {a:?}: {} vs {want}",
                    got[i]
                );
            }
            // f32 against the runtime's f32 evaluation.
            let t32: Vec<Tensor> = t.iter().map(|x| x.to_dtype(DType::F32).unwrap()).collect();
            let got = apply(op, &t32).unwrap().to_vec1::<f32>().unwrap();
            for i in 0..n {
                let a: Vec<f32> = cols.iter().map(|c| c[i] as f32).collect();
                let want = op.apply(&a);
                let tol = 2e-6 * want.abs().max(1.0);
                assert!(
                    (got[i] - want).abs() <= tol,
                    "{op} f32 {a:?}: {} vs {want}",
                    got[i]
                );
            }
        }
    }

    #[test]
    fn penalties_equal_the_runtime_on_grids() {
        let dev = Device::Cpu;
        for op in Op::ALL {
            let cols = args_for(op);
            let n = cols[0].len();
            let want: f64 = (0..n)
                .map(|i| op.penalty(&cols.iter().map(|c| c[i]).collect::<Vec<_>>()))
                .sum();
            let t: Vec<Tensor> = cols
                .iter()
                .map(|c| Tensor::new(c.as_slice(), &dev).unwrap())
                .collect();
            let got = penalty_sum(op, &t)
                .unwrap()
                .map(|p| p.to_scalar::<f64>().unwrap());
            match got {
                Some(g) => assert!(
                    (g - want).abs() <= 1e-9 * want.max(1.0),
                    "{op}: {g} vs {want}"
                ),
                None => assert_eq!(want, 0.0, "{op} has a runtime penalty but no candle one"),
            }
        }
    }

    #[test]
    fn clamp_has_tensor_clamps_values_and_the_inside_mask_as_gradient() {
        let dev = Device::Cpu;
        let xs = [
            -7.0,
            -2.0,
            -1.999,
            0.0,
            2.5,
            3.0,
            3.001,
            1e30,
            f64::INFINITY,
        ];
        let (lo, hi) = (-2.0, 3.0);
        let v = Var::new(&xs[..], &dev).unwrap();
        let y = clamp(v.as_tensor(), lo, hi).unwrap();
        let want = v
            .as_tensor()
            .clamp(lo, hi)
            .unwrap()
            .to_vec1::<f64>()
            .unwrap();
        assert_eq!(y.to_vec1::<f64>().unwrap(), want);
        let g = y.sum_all().unwrap().backward().unwrap();
        let g = g.get(v.as_tensor()).unwrap().to_vec1::<f64>().unwrap();
        let inside: Vec<f64> = xs
            .iter()
            .map(|&x| if (lo..=hi).contains(&x) { 1.0 } else { 0.0 })
            .collect();
        assert_eq!(g, inside);
        // One-sided, as `log` and `div` use it.
        let y = clamp(v.as_tensor(), 0.001, f64::INFINITY).unwrap();
        let want = v
            .as_tensor()
            .maximum(0.001)
            .unwrap()
            .to_vec1::<f64>()
            .unwrap();
        assert_eq!(y.to_vec1::<f64>().unwrap(), want);
    }

    /// Gradients from autograd against central differences of the runtime function, at every
    /// grid point where the operator is smooth (away from its kinks by more than the step).
    #[test]
    fn gradients_equal_finite_differences_of_the_runtime() {
        let dev = Device::Cpu;
        let h = 1e-6;
        let kinks = [
            -MUL_CLAMP,
            MUL_CLAMP,
            DIV_MIN_DENOMINATOR,
            EXP_MIN,
            EXP_MAX,
            LOG_MIN,
        ];
        let smooth = |x: f64| kinks.iter().all(|k| (x - k).abs() > 10.0 * h);
        for op in Op::ALL {
            let cols = args_for(op);
            let n = cols[0].len();
            let vars: Vec<Var> = cols
                .iter()
                .map(|c| Var::new(c.as_slice(), &dev).unwrap())
                .collect();
            let ts: Vec<Tensor> = vars.iter().map(|v| v.as_tensor().clone()).collect();
            let grads = apply(op, &ts)
                .unwrap()
                .sum_all()
                .unwrap()
                .backward()
                .unwrap();
            for (j, v) in vars.iter().enumerate() {
                let g = grads
                    .get(v.as_tensor())
                    .map(|g| g.to_vec1::<f64>().unwrap());
                for i in 0..n {
                    let a: Vec<f64> = cols.iter().map(|c| c[i]).collect();
                    if !a.iter().all(|&x| smooth(x)) {
                        continue;
                    }
                    let (mut lo, mut hi) = (a.clone(), a.clone());
                    lo[j] -= h;
                    hi[j] += h;
                    let fd = (op.apply(&hi) - op.apply(&lo)) / (2.0 * h);
                    let got = g.as_ref().map_or(0.0, |g| g[i]);
                    let tol = 1e-5 * fd.abs().max(1.0);
                    assert!(
                        (got - fd).abs() <= tol,
                        "{op} d/dx{j} at {a:?}: {got} vs {fd}"
                    );
                }
            }
        }
    }
}
