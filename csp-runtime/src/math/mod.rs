//! The elementary functions every evaluator of a policy uses: `exp`, `tanh`, `sin`, `cos` (and
//! `ln`, which is `libm`'s), in `f64` and `f32`.
//!
//! Why not just `libm`: a compiled policy spends most of its time in these functions (the
//! 60-node benchmark policy makes ten calls per action vector), and `libm`'s (FreeBSD msun's,
//! via musl) were written for code size: `exp` divides, `tanh` goes through `expm1`, which
//! divides too, and `sin`/`cos` branch through a ladder of special cases first. The versions
//! here are as accurate (at most 1 ulp, measured by `tests/math.rs` against a double-double
//! reference) and faster:
//!
//! | function | algorithm | error bound |
//! |---|---|---|
//! | [`exp`] | ARM optimized-routines: 128-entry table, degree-5 polynomial, no division ([`exp`](self::exp::exp)) | 0.52 ulp |
//! | [`tanh`] | rational on `|x| < 0.55`, else `1 - 2/(exp(2|x|) + 1)` with the rounding errors of `exp` and the sum corrected ([`tanh`](self::tanh::tanh)) | 1 ulp (0.75 ulp above 0.55) |
//! | [`sin`], [`cos`] | fdlibm's kernels and reduction, as `libm`, without its special-case ladder ([`sin`](self::trig::sin)) | < 1 ulp, same as `libm` |
//! | `ln` | `libm::log` | < 1 ulp |
//!
//! The `f32` functions evaluate the `f64` ones and round once: an `f64` result within 1 ulp of
//! `f64` is within `2^-29` ulp of `f32` before that rounding, so they are within
//! `0.5 + 2^-29` ulp (correctly rounded but for ties closer than that), which `tests/math.rs`
//! checks against `libm`'s `f64` functions on every `f32` in a range (exhaustively with
//! `--ignored`).
//!
//! These functions are the semantics: [`crate::ops`] implements the operators with them, so
//! the tree evaluator and the compiled program compute the same bits, and csp-export's Rust
//! printer emits this module's source ([`SOURCE`]) into every generated policy so that the
//! generated code does too. The module therefore depends only on `core` and `libm`, and its
//! files are self-contained (no `crate::` paths).

mod exp;
mod exp_table;
mod tanh;
mod trig;

pub use exp::exp;
pub use tanh::tanh;
pub use trig::{cos, sin};

/// The natural logarithm (`libm::log`).
#[inline]
pub fn ln(x: f64) -> f64 {
    libm::log(x)
}

/// [`exp`] in `f32`: the `f64` result rounded once.
#[inline]
pub fn expf(x: f32) -> f32 {
    exp(x as f64) as f32
}

/// [`tanh`] in `f32`: the `f64` result rounded once.
#[inline]
pub fn tanhf(x: f32) -> f32 {
    tanh(x as f64) as f32
}

/// [`sin`] in `f32`: the `f64` result rounded once.
#[inline]
pub fn sinf(x: f32) -> f32 {
    sin(x as f64) as f32
}

/// [`cos`] in `f32`: the `f64` result rounded once.
#[inline]
pub fn cosf(x: f32) -> f32 {
    cos(x as f64) as f32
}

/// The natural logarithm in `f32` (`libm::logf`).
#[inline]
pub fn lnf(x: f32) -> f32 {
    libm::logf(x)
}
