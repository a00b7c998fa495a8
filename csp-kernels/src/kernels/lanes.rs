//! The `f32` kernels over `N` values at once, for batch evaluation (`Program::act_batch`).
//!
//! Each scalar kernel of `single.rs` is a branch-free body for the common range, behind a
//! branch that sends the rest (huge arguments, NaN, overflow) to a cold path. Lane by lane,
//! that branch keeps the compiler from using SIMD. Here every lane runs the branch-free body (on
//! a harmless stand-in where its argument is out of range), a select picks the result, and the
//! rare lanes outside the range are recomputed by the scalar kernel afterwards. So each
//! function returns exactly the scalar kernel's bits in every lane (tested in
//! `tests/kernels.rs`), and a block of lanes compiles to vector instructions (SSE2 on any
//! x86-64, four `f32` at a time; eight in `act_batch`'s AVX copy).

use super::single::{
    self, SIN_IS_X_BELOW_F32, TRIG_LIMIT_F32, cosf_reduced, expf_normal, expf_result_is_normal,
    sinf_reduced, tanhf_below_ten,
};

/// Sign bit of an `f32`.
const SIGN: u32 = 1 << 31;

/// `|x|`, as the scalar kernels compute it.
#[inline(always)]
fn abs(x: f32) -> f32 {
    f32::from_bits(x.to_bits() & !SIGN)
}

/// Recomputes with `scalar` the lanes where `fast` does not hold. Out of line, because it is
/// rare: the operators clamp `exp`'s argument, and `sin` and `cos` need `|x| >= 4096` or NaN.
#[cold]
#[inline(never)]
fn redo<const N: usize>(
    out: &mut [f32; N],
    x: &[f32; N],
    fast: impl Fn(f32) -> bool,
    scalar: fn(f32) -> f32,
) {
    for (o, &v) in out.iter_mut().zip(x) {
        if !fast(v) {
            *o = scalar(v);
        }
    }
}

/// `$body(x, x)` for each lane `x` where `$fast(x)` holds, and `$scalar(x)` for the others,
/// afterwards ([`redo`]); `$body(0, x)` is computed and discarded there, so the loop has no
/// branch. An array of the calling function's `N` lanes. A macro rather than a function taking
/// closures: through a function, the batch of the 205-node policy ran some 5 % slower (A/B).
macro_rules! body_or_scalar {
    ($x:expr, $fast:expr, $body:expr, $scalar:expr) => {{
        let x = $x;
        let mut out = [0.0; N];
        let mut all_fast = true;
        for (o, &v) in out.iter_mut().zip(&x) {
            let fast = $fast(v);
            all_fast &= fast;
            *o = $body(if fast { v } else { 0.0 }, v);
        }
        if !all_fast {
            redo(&mut out, &x, $fast, $scalar);
        }
        out
    }};
}

/// [`single::expf`] of every lane.
#[inline(always)]
pub fn expf<const N: usize>(x: [f32; N]) -> [f32; N] {
    body_or_scalar!(
        x,
        expf_result_is_normal,
        |a, _| expf_normal(a),
        single::expf
    )
}

/// [`single::tanhf`] of every lane (no scalar pass: its out-of-range results are constants).
#[inline(always)]
pub fn tanhf<const N: usize>(x: [f32; N]) -> [f32; N] {
    let mut out = [0.0; N];
    for (o, &v) in out.iter_mut().zip(&x) {
        let a = abs(v);
        let below = a < 10.0;
        let t = tanhf_below_ten(if below { a } else { 0.0 });
        let t = if below { t } else { 1.0 };
        let signed = f32::from_bits(t.to_bits() | (v.to_bits() & SIGN));
        *o = if a.is_nan() { v } else { signed };
    }
    out
}

/// Whether `sinf` and `cosf` reduce `x` in `f32` (their branch-free body).
#[inline(always)]
fn trig_reduces(x: f32) -> bool {
    abs(x) < TRIG_LIMIT_F32
}

/// [`single::sinf`] of every lane: `x` itself below `2^-12`.
#[inline(always)]
pub fn sinf<const N: usize>(x: [f32; N]) -> [f32; N] {
    let body = |a, v: f32| {
        let s = sinf_reduced(a);
        if abs(v) < SIN_IS_X_BELOW_F32 { v } else { s }
    };
    body_or_scalar!(x, trig_reduces, body, single::sinf)
}

/// [`single::cosf`] of every lane.
#[inline(always)]
pub fn cosf<const N: usize>(x: [f32; N]) -> [f32; N] {
    body_or_scalar!(x, trig_reduces, |a, _| cosf_reduced(a), single::cosf)
}
