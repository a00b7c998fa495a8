//! The `f32` kernels over `N` values at once, for batch evaluation (`Program::act_batch`).
//!
//! Each scalar kernel of `single.rs` is a branch-free body for the common range, behind a
//! branch that sends the rest (huge arguments, NaN, overflow) to a cold path. Lane by lane,
//! that branch keeps the compiler from using SIMD. Here every lane runs the branch-free body (on
//! a harmless stand-in where its argument is out of range), a select picks the result, and the
//! rare lanes outside the range are recomputed by the scalar kernel afterwards. So each
//! function returns exactly the scalar kernel's bits in every lane (tested in
//! `tests/kernels.rs`), and a block of lanes compiles to vector instructions (SSE2 on any
//! x86-64: four `f32` at a time).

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

/// Recomputes with `scalar` the lanes where `fast` does not hold. Out of line: no lane needs it
/// for the arguments a policy's operators see.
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

/// [`single::expf`] of every lane.
#[inline(always)]
pub fn expf<const N: usize>(x: [f32; N]) -> [f32; N] {
    let mut out = [0.0; N];
    let mut all_fast = true;
    for (o, &v) in out.iter_mut().zip(&x) {
        let fast = expf_result_is_normal(v);
        all_fast &= fast;
        *o = expf_normal(if fast { v } else { 0.0 });
    }
    if !all_fast {
        redo(&mut out, &x, expf_result_is_normal, single::expf);
    }
    out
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

/// [`single::sinf`] of every lane.
#[inline(always)]
pub fn sinf<const N: usize>(x: [f32; N]) -> [f32; N] {
    let fast = |v: f32| abs(v) < TRIG_LIMIT_F32;
    let mut out = [0.0; N];
    let mut all_fast = true;
    for (o, &v) in out.iter_mut().zip(&x) {
        let reduce = fast(v);
        all_fast &= reduce;
        let s = sinf_reduced(if reduce { v } else { 0.0 });
        *o = if abs(v) < SIN_IS_X_BELOW_F32 { v } else { s };
    }
    if !all_fast {
        redo(&mut out, &x, fast, single::sinf);
    }
    out
}

/// [`single::cosf`] of every lane.
#[inline(always)]
pub fn cosf<const N: usize>(x: [f32; N]) -> [f32; N] {
    let fast = |v: f32| abs(v) < TRIG_LIMIT_F32;
    let mut out = [0.0; N];
    let mut all_fast = true;
    for (o, &v) in out.iter_mut().zip(&x) {
        let reduce = fast(v);
        all_fast &= reduce;
        *o = cosf_reduced(if reduce { v } else { 0.0 });
    }
    if !all_fast {
        redo(&mut out, &x, fast, single::cosf);
    }
    out
}
