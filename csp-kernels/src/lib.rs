//! # csp-kernels
//!
//! The arithmetic of contextual symbolic policies, and nothing else: the operators of the
//! symbolic network with their regularizations ([`mul`], [`div`], [`sin`], [`cos`], [`exp`],
//! [`log`], [`cond`] and their constants), the float types they are evaluated in ([`Real`]:
//! `f64`, and `f32` for microcontrollers), the output transform from a formula's value to an
//! action ([`output_transform`]), and the exponential, hyperbolic tangent, sine and cosine
//! kernels those use ([`kernels`]).
//!
//! `#![no_std]`, no allocation, `libm` its only dependency: the crate a controller links to run
//! a policy csp-export generated as Rust (`csp-export --task ctx.json > policy.rs`), getting
//! csp-runtime's actions to the bit. csp-runtime re-exports all of it (`csp_runtime::ops`,
//! `csp_runtime::kernels`, `csp_runtime::policy::output_transform`) and adds what needs an
//! allocator: the formula trees, their formats and the compiled programs. What each operator
//! means is tabulated in `csp_runtime::ops` with everything else known about it.
#![no_std]

pub mod kernels;

use core::ops::{Add, Div, Mul, Neg, Sub};

/// Magnitude at which `mul` clamps each factor.
pub const MUL_CLAMP: f64 = 100.0;
/// `div` returns 0 when its denominator is below this.
pub const DIV_MIN_DENOMINATOR: f64 = 0.01;
/// Lower clamp of the exponent of `exp`.
pub const EXP_MIN: f64 = -10.0;
/// Upper clamp of the exponent of `exp`.
pub const EXP_MAX: f64 = 4.0;
/// `log` reads `max(x, LOG_MIN)`.
pub const LOG_MIN: f64 = 0.001;

/// The float types the evaluators work in (`f32` for microcontrollers, `f64` for reference).
pub trait Real:
    Copy
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + core::fmt::Debug
    + Send
    + Sync
    + 'static
{
    const ZERO: Self;
    const ONE: Self;
    const INFINITY: Self;
    /// The largest finite value.
    const MAX: Self;
    /// The type's name (`"f32"`, `"f64"`), for errors.
    const NAME: &'static str;
    fn from_f64(v: f64) -> Self;
    fn to_f64(self) -> f64;
    fn sin(self) -> Self;
    fn cos(self) -> Self;
    fn exp(self) -> Self;
    fn ln(self) -> Self;
    fn tanh(self) -> Self;
    fn is_finite(self) -> bool;
    fn is_nan(self) -> bool;
    /// [`Real::exp`] of every lane of a batch block. The default goes lane by lane; `f32`
    /// overrides it (and the three below) with [`crate::kernels::lanes`], which compiles to
    /// SIMD and returns the same bits.
    #[inline(always)]
    fn exp_lanes<const N: usize>(x: [Self; N]) -> [Self; N] {
        core::array::from_fn(|l| x[l].exp())
    }
    /// [`Real::tanh`] of every lane.
    #[inline(always)]
    fn tanh_lanes<const N: usize>(x: [Self; N]) -> [Self; N] {
        core::array::from_fn(|l| x[l].tanh())
    }
    /// [`Real::sin`] of every lane.
    #[inline(always)]
    fn sin_lanes<const N: usize>(x: [Self; N]) -> [Self; N] {
        core::array::from_fn(|l| x[l].sin())
    }
    /// [`Real::cos`] of every lane.
    #[inline(always)]
    fn cos_lanes<const N: usize>(x: [Self; N]) -> [Self; N] {
        core::array::from_fn(|l| x[l].cos())
    }
}

macro_rules! impl_real {
    ($t:ty, $sin:path, $cos:path, $exp:path, $ln:path, $tanh:path $(, $lanes:item)*) => {
        impl Real for $t {
            $($lanes)*
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const INFINITY: Self = <$t>::INFINITY;
            const MAX: Self = <$t>::MAX;
            const NAME: &'static str = stringify!($t);
            #[inline(always)]
            fn from_f64(v: f64) -> Self {
                v as $t
            }
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn sin(self) -> Self {
                $sin(self)
            }
            #[inline(always)]
            fn cos(self) -> Self {
                $cos(self)
            }
            #[inline(always)]
            fn exp(self) -> Self {
                $exp(self)
            }
            #[inline(always)]
            fn ln(self) -> Self {
                $ln(self)
            }
            #[inline(always)]
            fn tanh(self) -> Self {
                $tanh(self)
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                <$t>::is_finite(self)
            }
            #[inline(always)]
            fn is_nan(self) -> bool {
                <$t>::is_nan(self)
            }
        }
    };
}
// `exp` and `tanh` come from `kernels` (what the evaluation time went into), and in `f32` also
// `sin` and `cos` (`libm`'s compute in `f64`, software routines on a Cortex-M4F); the `f32`
// kernels compute in `f32` only. The rest comes from `libm`.
impl_real!(
    f64,
    libm::sin,
    libm::cos,
    crate::kernels::exp,
    libm::log,
    crate::kernels::tanh
);
impl_real!(
    f32,
    crate::kernels::sinf,
    crate::kernels::cosf,
    crate::kernels::expf,
    libm::logf,
    crate::kernels::tanhf,
    #[inline(always)]
    fn exp_lanes<const N: usize>(x: [f32; N]) -> [f32; N] {
        crate::kernels::lanes::expf(x)
    },
    #[inline(always)]
    fn tanh_lanes<const N: usize>(x: [f32; N]) -> [f32; N] {
        crate::kernels::lanes::tanhf(x)
    },
    #[inline(always)]
    fn sin_lanes<const N: usize>(x: [f32; N]) -> [f32; N] {
        crate::kernels::lanes::sinf(x)
    },
    #[inline(always)]
    fn cos_lanes<const N: usize>(x: [f32; N]) -> [f32; N] {
        crate::kernels::lanes::cosf(x)
    }
);

/// `x` limited to `[lo, hi]`; NaN stays NaN.
#[inline(always)]
pub fn clamp<T: Real>(x: T, lo: T, hi: T) -> T {
    if x < lo {
        lo
    } else if x > hi {
        hi
    } else {
        x
    }
}

/// Regularized multiplication: each factor clamped to `[-100, 100]`.
#[inline(always)]
pub fn mul<T: Real>(a: T, b: T) -> T {
    let c = T::from_f64(MUL_CLAMP);
    clamp(a, -c, c) * clamp(b, -c, c)
}

/// Regularized division: 0 when the denominator is below 0.01 (negative ones included).
#[inline(always)]
pub fn div<T: Real>(a: T, b: T) -> T {
    if b < T::from_f64(DIV_MIN_DENOMINATOR) {
        T::ZERO
    } else {
        a / b
    }
}

/// Regularized exponential: the exponent clamped to `[-10, 4]`.
#[inline(always)]
pub fn exp<T: Real>(x: T) -> T {
    clamp(x, T::from_f64(EXP_MIN), T::from_f64(EXP_MAX)).exp()
}

/// Regularized logarithm: `ln(max(x, 0.001))`.
#[inline(always)]
pub fn log<T: Real>(x: T) -> T {
    let lo = T::from_f64(LOG_MIN);
    (if x < lo { lo } else { x }).ln()
}

/// The logistic function `1 / (1 + e^-x)`; `e^x` where `e^-x` overflows (`x` below about
/// -709.78 in `f64`, -88.72 in `f32`), which is the same value to within rounding and, unlike
/// `1 / inf`, not 0 until `e^x` itself underflows (below about -745.13 and -103.97).
#[inline(always)]
pub fn sigmoid<T: Real>(x: T) -> T {
    sigmoid_from_exp(x, (-x).exp())
}

/// The [`sigmoid`] of `x` once `e = e^-x` is known.
#[inline(always)]
fn sigmoid_from_exp<T: Real>(x: T, e: T) -> T {
    if e == T::INFINITY {
        // Cold: an input far in the tail.
        x.exp()
    } else {
        T::ONE / (T::ONE + e)
    }
}

/// The condition operator: a sigmoid blend `sigmoid(a) * b + (1 - sigmoid(a)) * c`.
///
/// Both weights are positive for finite `a`, so an infinite `b` or `c` gives its infinity
/// (and `b + c`, NaN, for opposite ones) even where a weight rounds to 0, where the product
/// would be `0 * inf`; the same holds for `a = ±inf`, as the limit. NaN in any argument gives
/// NaN.
#[inline(always)]
pub fn cond<T: Real>(a: T, b: T, c: T) -> T {
    blend(sigmoid(a), b, c)
}

/// `s * b + (1 - s) * c`: [`cond`] once its sigmoid is known. The product form is NaN only
/// when an argument is NaN or infinite (finite ones give at most `max(|b|, |c|)`, to
/// rounding); then, unless `s` (so `a`) is NaN, the value is the sum `b + c` of the
/// infinities, which is what both positive weights give.
#[inline(always)]
fn blend<T: Real>(s: T, b: T, c: T) -> T {
    let v = s * b + (T::ONE - s) * c;
    if v.is_nan() && !s.is_nan() { b + c } else { v }
}

/// [`exp`] of every lane of a batch block, with the same operations ([`Real::exp_lanes`]):
/// what csp-runtime's batch evaluation calls.
#[inline(always)]
pub fn exp_lanes<T: Real, const N: usize>(x: [T; N]) -> [T; N] {
    let (lo, hi) = (T::from_f64(EXP_MIN), T::from_f64(EXP_MAX));
    T::exp_lanes(core::array::from_fn(|l| clamp(x[l], lo, hi)))
}

/// [`cond`] of every lane of a batch block, with the same operations.
#[inline(always)]
pub fn cond_lanes<T: Real, const N: usize>(a: [T; N], b: [T; N], c: [T; N]) -> [T; N] {
    let e: [T; N] = T::exp_lanes(core::array::from_fn(|l| -a[l]));
    // Every lane as if `e^-a` were finite, which compiles to SIMD; then the rare lanes in the
    // sigmoid's tail again, with the scalar operator (the same operations as `cond`).
    let mut out = core::array::from_fn(|l| blend(T::ONE / (T::ONE + e[l]), b[l], c[l]));
    if e.iter().fold(false, |any, &v| any | (v == T::INFINITY)) {
        for (l, o) in out.iter_mut().enumerate() {
            if e[l] == T::INFINITY {
                *o = blend(a[l].exp(), b[l], c[l]);
            }
        }
    }
    out
}

/// The plain sine of the operator set, as [`Real::sin`] computes it (`libm`'s in `f64`,
/// [`kernels::sinf`] in `f32`).
#[inline(always)]
pub fn sin<T: Real>(x: T) -> T {
    x.sin()
}

/// The plain cosine of the operator set, as [`Real::cos`] computes it.
#[inline(always)]
pub fn cos<T: Real>(x: T) -> T {
    x.cos()
}

/// Maps a pre-tanh value to the action interval: `low + (tanh(f) + 1) / 2 * (high - low)`,
/// computed as `lo + (t + 1) * 0.5 * (hi - lo)` in `T` with `lo`, `hi` the bounds in `T`, then
/// clamped to `[lo, hi]`: rounding can carry the product past `hi` (`tanh(40)` is 1 and
/// `-1e6 + 2 * 0.5 * (0.003 + 1e6)` is 0.0030000000260770321), and an action must never leave
/// its bounds. NaN stays NaN. The bounds `[-1, 1]` are `tanh(f)` itself, which never leaves
/// them.
#[inline(always)]
pub fn output_transform<T: Real>(f: T, low: f64, high: f64) -> T {
    let t = f.tanh();
    if low == -1.0 && high == 1.0 {
        return t;
    }
    let (lo, hi) = (T::from_f64(low), T::from_f64(high));
    clamp(lo + (t + T::ONE) * T::from_f64(0.5) * (hi - lo), lo, hi)
}
