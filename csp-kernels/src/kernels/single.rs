// csp-runtime's `f32` `expf`, `tanhf`, `sinf` and `cosf` (its module `kernels` says how and
// why). The branch-free bodies behind their range tests are `pub(super)`: csp-runtime's
// batch evaluation runs them on several values at once.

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
    if expf_result_is_normal(x) {
        expf_normal(x)
    } else {
        expf_outside_normal_range(x)
    }
}

/// Whether `e^x` is normal and finite with room to spare: where [`expf_normal`] computes
/// [`expf`] (false for NaN).
#[inline(always)]
pub(super) fn expf_result_is_normal(x: f32) -> bool {
    x > -86.0 && x < 88.0
}

/// [`expf`] where [`expf_result_is_normal`]: no branch.
#[inline(always)]
pub(super) fn expf_normal(x: f32) -> f32 {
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
        tanhf_below_ten(a)
    } else if a.is_nan() {
        return x;
    } else {
        1.0
    };
    f32::from_bits(t.to_bits() | (x.to_bits() & SIGN_F32))
}

/// `tanh(a)` for `0 <= a < 10`: no branch.
#[inline(always)]
pub(super) fn tanhf_below_ten(a: f32) -> f32 {
    let (r, n) = expf_reduce(2.0 * a);
    let s = pow2f(n);
    let m = (s - 1.0) + s * expm1f_reduced(r);
    m / (m + 2.0)
}

/// `π/2` in four parts, `P1 + P2 + P3 + P4` (the sum is within 2^-68 of `π/2`). The first three
/// have 12 significant bits, so `n * P1`, `n * P2` and `n * P3` are exact for `|n| < 2^12`.
const PIO2_1_F32: f32 = f32::from_bits(0x3fc9_1000);
const PIO2_2_F32: f32 = f32::from_bits(0xb695_7000);
const PIO2_3_F32: f32 = f32::from_bits(0xb06f_5000);
const PIO2_4_F32: f32 = f32::from_bits(0x298c_234c);
/// Below this, `sinf` and `cosf` reduce in `f32` (`|n| < 2^12`); above, and for NaN and the
/// infinities, they call `libm`'s, which reduce in `f64` (rare: operator arguments are
/// combinations of bounded observations).
pub(super) const TRIG_LIMIT_F32: f32 = 4096.0;
/// Below this (`2^-12`), `sin(x)` rounds to `x` itself.
pub(super) const SIN_IS_X_BELOW_F32: f32 = 2.441_406_3e-4;

/// `sin(x)` in `f32` arithmetic only for `|x| < 4096` (`libm::sinf` above): within 0.85 ulp
/// of the exact result there (`libm::sinf`, which computes in `f64`, is within 0.5; on a
/// Cortex-M4F its `f64` operations are software routines). `x` itself below `2^-12` (signed
/// zero kept), else `x = n π/2 + r` and `±sin r` or `±cos r`, both computed and one selected
/// without a branch (the quadrant of an operator's argument is unpredictable).
#[inline]
pub fn sinf(x: f32) -> f32 {
    let a = f32::from_bits(x.to_bits() & !SIGN_F32);
    if a < SIN_IS_X_BELOW_F32 {
        return x;
    }
    if a < TRIG_LIMIT_F32 {
        sinf_reduced(x)
    } else {
        sinf_outside_reduction_range(x)
    }
}

/// [`sinf`] for `|x| < 4096`, `x` not below `2^-12` in magnitude: no branch.
#[inline(always)]
pub(super) fn sinf_reduced(x: f32) -> f32 {
    let (r, tail, n) = trig_reduce(x);
    let (s, c) = (sin_reduced(r, tail), cos_reduced(r, tail));
    let v = if n & 1 == 0 { s } else { c };
    f32::from_bits(v.to_bits() ^ ((n & 2) << 30))
}

/// `cos(x)` in `f32` arithmetic only for `|x| < 4096` (`libm::cosf` above), within 0.85 ulp
/// of the exact result there; as [`sinf`].
#[inline]
pub fn cosf(x: f32) -> f32 {
    let a = f32::from_bits(x.to_bits() & !SIGN_F32);
    if a < TRIG_LIMIT_F32 {
        cosf_reduced(x)
    } else {
        cosf_outside_reduction_range(x)
    }
}

/// [`cosf`] for `|x| < 4096`: no branch.
#[inline(always)]
pub(super) fn cosf_reduced(x: f32) -> f32 {
    let (r, tail, n) = trig_reduce(x);
    let (s, c) = (sin_reduced(r, tail), cos_reduced(r, tail));
    let v = if n & 1 == 0 { c } else { s };
    f32::from_bits(v.to_bits() ^ ((n.wrapping_add(1) & 2) << 30))
}

/// [`sinf`] for `|x| >= 4096`, NaN and the infinities.
#[cold]
fn sinf_outside_reduction_range(x: f32) -> f32 {
    libm::sinf(x)
}

/// [`cosf`] for `|x| >= 4096`, NaN and the infinities.
#[cold]
fn cosf_outside_reduction_range(x: f32) -> f32 {
    libm::cosf(x)
}

/// `x = n π/2 + r + tail` for `|x| < 4096`: returns `(r, tail, n)` with `|r| <= π/4` (plus
/// rounding) and `tail` within about an ulp of `r`. The products with the first three parts of
/// `π/2` are exact, `x - n P1` is exact, and the rounding errors of the next two subtractions
/// are recovered into `tail` (each difference is exact, or the larger operand comes first),
/// so arguments near a multiple of `π/2` keep their relative accuracy.
#[inline(always)]
fn trig_reduce(x: f32) -> (f32, f32, u32) {
    let n = (x * core::f32::consts::FRAC_2_PI + ROUND_SHIFT_F32) - ROUND_SHIFT_F32;
    let r1 = x - n * PIO2_1_F32;
    let p2 = n * PIO2_2_F32;
    let r2 = r1 - p2;
    let p3 = n * PIO2_3_F32;
    let r3 = r2 - p3;
    let tail = (((r1 - r2) - p2) + ((r2 - r3) - p3)) - n * PIO2_4_F32;
    (r3, tail, n as i32 as u32)
}

/// `sin(r + tail)` for `|r| <= π/4`, `tail` below an ulp of `r`: a degree-7 polynomial in `r`
/// (Cephes' single-precision coefficients), plus `tail * cos r` to first order.
#[inline(always)]
fn sin_reduced(r: f32, tail: f32) -> f32 {
    let z = r * r;
    let p = -1.666_665_5e-1 + z * (8.332_161e-3 + z * -1.951_529_6e-4);
    r + (r * z * p + tail * (1.0 - 0.5 * z))
}

/// `cos(r + tail)` for `|r| <= π/4`, `tail` below an ulp of `r`: `1 - r²/2 + r⁴ q(r²)` with
/// the rounding error of `1 - r²/2` added back, minus `tail * sin r` to first order.
#[inline(always)]
fn cos_reduced(r: f32, tail: f32) -> f32 {
    let z = r * r;
    let half = 0.5 * z;
    let w = 1.0 - half;
    let q = 4.166_664_6e-2 + z * (-1.388_731_6e-3 + z * 2.443_315_7e-5);
    w + ((((1.0 - w) - half) + z * z * q) - r * tail)
}
