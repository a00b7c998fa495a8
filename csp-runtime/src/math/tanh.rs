//! `tanh` in `f64`, within 1 ulp, with one exponential and one division.
//!
//! Four ranges of `a = |x|` (the result takes the sign of `x`):
//!
//! - `a < 2^-28`: `x` (the next term, `x^3/3`, is below half an ulp).
//! - `a < 0.55`: `x + x s P(s) / Q(s)` with `s = x^2`, the rational approximation of Cephes'
//!   `tanh.c` (also Go's `math.Tanh`); its own error is below 0.006 * 2^-53 relative on this
//!   range (`tools/math_tables.py check`). The correction term is at most 10 % of the result,
//!   so its rounding errors are damped tenfold, and the result rounds once at the end.
//! - `0.55 <= a < 20`: `1 - q` with `q = 2 / (e + 1)`, `e = exp(2a)`. Computed naively this
//!   loses up to 1.3 ulp (the errors of `e`, `e + 1` and the division, each relative, land on
//!   `q <= 0.5`). Here `e` comes unrounded from the exponential's kernel as `s + s tmp`, `e + 1`
//!   is kept as a double-double (two exact Fast2Sum steps), its low part corrects `q` to first
//!   order, and `1 - q` is another Fast2Sum. What is left is the division's rounding, at most
//!   `ulp(q) / 2 <= ulp(t) / 4` (since `q < 0.5 < t`), and the final rounding: 0.75 ulp + 2^-60.
//! - `a >= 20`: `+-1`, which is `tanh(x)` rounded (`1 - tanh(20) < 2^-55`). NaN stays NaN.
//!
//! `tests/math.rs` measures the error against a double-double reference.

use super::exp::kernel;

/// `P` and `Q` of the rational approximation on `|x| < 0.55` (Q monic).
const P0: f64 = -0.9643991794250523;
const P1: f64 = -99.28772310019185;
const P2: f64 = -1614.6876844170845;
const Q0: f64 = 112.81167849163293;
const Q1: f64 = 2235.4883906010045;
const Q2: f64 = 4844.063053251255;

/// Below this (`2^-28`) `tanh(x)` rounds to `x`.
const TINY: f64 = 3.725_290_298_461_914e-9;
/// Below this the rational approximation is used.
const SMALL: f64 = 0.55;
/// At and above this `tanh` rounds to 1.
const LARGE: f64 = 20.0;

/// The hyperbolic tangent; see the module documentation.
#[inline]
pub fn tanh(x: f64) -> f64 {
    let a = x.abs();
    if a < SMALL {
        if a < TINY {
            return x; // tanh(x) = x (1 - x^2/3 + ...) rounds to x; keeps -0.0
        }
        let s = x * x;
        let r = ((P0 * s + P1) * s + P2) / (((s + Q0) * s + Q1) * s + Q2);
        return x + x * s * r;
    }
    if a >= LARGE {
        return 1.0f64.copysign(x);
    }
    // e = exp(2a) = s (1 + tmp); 2a is in [1.1, 40), so no special case of exp applies and
    // s >= 2.9. (A NaN gets here too, and comes out as NaN: every step propagates it.)
    let (sbits, tmp, _) = kernel(2.0 * a);
    let s = f64::from_bits(sbits);
    let p = s * tmp;
    // d_hi + d_lo = 1 + s + p exactly (Fast2Sum twice: s >= 1, |1 + s| >= |p|).
    let d1 = s + 1.0;
    let e1 = 1.0 - (d1 - s);
    let d_hi = d1 + p;
    let e2 = p - (d_hi - d1);
    let d_lo = e1 + e2;
    // q = 2 / (d_hi + d_lo) = q_hi (1 - d_lo / d_hi) to first order, and d_lo / d_hi = q_hi d_lo / 2.
    let q_hi = 2.0 / d_hi;
    let q_corr = q_hi * q_hi * 0.5 * d_lo;
    // t = 1 - q_hi + q_corr, with 1 - q_hi exact as t_hi + t_lo (Fast2Sum: 1 >= q_hi).
    let t_hi = 1.0 - q_hi;
    let t_lo = (1.0 - t_hi) - q_hi;
    (t_hi + (t_lo + q_corr)).copysign(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn odd_bounded_and_special_cases() {
        assert_eq!(tanh(0.0), 0.0);
        assert!(tanh(-0.0).is_sign_negative());
        assert_eq!(tanh(1e-300), 1e-300);
        assert_eq!(tanh(20.0), 1.0);
        assert_eq!(tanh(-1e300), -1.0);
        assert_eq!(tanh(f64::INFINITY), 1.0);
        assert_eq!(tanh(f64::NEG_INFINITY), -1.0);
        assert!(tanh(f64::NAN).is_nan());
        for x in [0.1, 0.5, 0.55, 0.7, 1.0, 3.0, 10.0, 19.9] {
            assert_eq!(tanh(-x), -tanh(x));
            assert!(tanh(x) > 0.0 && tanh(x) <= 1.0);
        }
        assert!(tanh(19.0) < 1.0);
    }
}
