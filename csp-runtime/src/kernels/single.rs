// csp-runtime's `f32` `expf` and `tanhf` (its module `kernels` says how and why).

/// `1 / ln 2` in `f32`.
const INV_LN2_F32: f32 = core::f32::consts::LOG2_E;
/// `ln 2` to 15 significant bits: `n * LN2_HI_F32` is exact for `|n| < 2^9`.
const LN2_HI_F32: f32 = f32::from_bits(0x3f31_7200);
/// `ln 2 - LN2_HI_F32`, rounded.
const LN2_LO_F32: f32 = f32::from_bits(0x35bf_be8e);
/// `1.5 * 2^23`: adding it rounds an `f32` below 2^22 in magnitude to an integer.
const ROUND_SHIFT_F32: f32 = 12_582_912.0;
/// Sign bit of an `f32`.
const SIGN_F32: u32 = 1 << 31;

/// `e^x` in `f32` arithmetic only (a Cortex-M4F has no `f64` unit): NaN for NaN, `inf` above
/// 88.72, `0` below -103.97 (subnormal results in between). No table: `x = n ln2 + r`,
/// `|r| <= ln2/2`, and Taylor to degree 7 (remainder below 2^-27 relative).
#[inline]
pub fn expf(x: f32) -> f32 {
    // Results stay normal and finite inside this range.
    if !(x > -86.0 && x < 88.0) {
        return expf_outside_normal_range(x);
    }
    let (r, n) = expf_reduce(x);
    let s = pow2f(n);
    s + s * expm1f_reduced(r)
}

/// `x = n ln2 + r`: returns `(r, n)`, `|r| <= ln2/2` (plus rounding).
#[inline(always)]
fn expf_reduce(x: f32) -> (f32, i32) {
    let n = (x * INV_LN2_F32 + ROUND_SHIFT_F32) - ROUND_SHIFT_F32;
    let r = (x - n * LN2_HI_F32) - n * LN2_LO_F32;
    (r, n as i32)
}

/// `e^r - 1` for `|r| <= ln2/2`: Taylor to degree 7.
#[inline(always)]
fn expm1f_reduced(r: f32) -> f32 {
    let r2 = r * r;
    let low = (0.5 + r * (1.0 / 6.0)) + r2 * (1.0 / 24.0 + r * (1.0 / 120.0));
    let high = 1.0 / 720.0 + r * (1.0 / 5040.0);
    r + r2 * (low + (r2 * r2) * high)
}

/// [`expf`] where the result overflows, is subnormal or zero, or `x` is NaN.
#[cold]
fn expf_outside_normal_range(x: f32) -> f32 {
    if x.is_nan() {
        return x;
    }
    if x > 88.722_84 {
        return f32::INFINITY;
    }
    if x < -103.972_08 {
        return 0.0;
    }
    let (r, n) = expf_reduce(x);
    let (n, last) = if n > 0 {
        (n - 1, 2.0)
    } else {
        (n + 100, pow2f(-100))
    };
    let s = pow2f(n);
    (s + s * expm1f_reduced(r)) * last
}

/// `2^n` for `-126 <= n <= 127`.
#[inline(always)]
fn pow2f(n: i32) -> f32 {
    f32::from_bits(((n + 127) as u32) << 23)
}

/// `tanh(x)` in `f32` arithmetic only: NaN for NaN, `±1` for `|x| >= 10`, otherwise
/// `m / (m + 2)` with `m = e^{2|x|} - 1 = (2^n - 1) + 2^n (e^r - 1)`: one formula below 10
/// (the `f64` `tanh` needs two, to keep a cheap polynomial above 0.55). `2^n - 1` is exact
/// while it matters (`n <= 24`), `m`'s relative error stays within about 1.3 times that of
/// `e^r - 1`, and for large `m` the quotient is insensitive to it.
#[inline]
pub fn tanhf(x: f32) -> f32 {
    let a = f32::from_bits(x.to_bits() & !SIGN_F32);
    let t = if a < 10.0 {
        let (r, n) = expf_reduce(2.0 * a);
        let s = pow2f(n);
        let m = (s - 1.0) + s * expm1f_reduced(r);
        m / (m + 2.0)
    } else if a.is_nan() {
        return x;
    } else {
        1.0
    };
    f32::from_bits(t.to_bits() | (x.to_bits() & SIGN_F32))
}
