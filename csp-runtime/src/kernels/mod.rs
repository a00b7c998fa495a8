//! The exponential and hyperbolic tangent of the operator set, in `f64` and `f32`.
//!
//! Every action goes through `tanh`, and the `exp` and `cond` (a sigmoid) operators call `exp`.
//! `libm`'s versions (ports of musl's) are accurate but slow, with divisions and branches: in
//! `perf`, 68 % of a 58-node policy's `f64` evaluation was spent in them. These divide only
//! where the formula itself does, and are as accurate: within 1 ulp (`exp`) and 2 ulp (`tanh`)
//! of the correctly rounded result, like libm's and glibc's (`tests/kernels.rs` checks that on
//! a 60-digit reference and against both libraries on every range, and the special values:
//! NaN, infinities, signed zero, overflow and underflow thresholds; the `f32` ones against the
//! `f64` ones rounded, and against libm's `f32` functions).
//!
//! `exp` reduces `x = (64 k + j) ln2/64 + r` with `|r| <= ln2/128`, reads `2^(j/64)` from a table
//! and evaluates `e^r - 1` by its Taylor polynomial of degree 5 (remainder below 2^-56).
//! `tanh` is `1 - 2/(e^{2|x|} + 1)` where that has no cancellation (`|x| > 0.55`, result above
//! one half), and `m / (m + 2)` with `m = e^{2|x|} - 1` below, `m` from a reduction by whole
//! powers of two (exact, unlike the table's entries) and a Taylor polynomial of degree 13.
//!
//! The `f32` ones compute in `f32` only (a Cortex-M4F has no `f64` unit), without the table:
//! `e^r - 1` to degree 7 on `|r| <= ln2/2`, and `tanh` as `m / (m + 2)` on its whole range.
//!
//! The two files `double.rs` and `single.rs` are also emitted verbatim into the Rust source
//! csp-export writes (inside a module `csp_kernels`, the files its functions use), so a
//! generated controller computes the runtime's actions bit for bit. Keep them self-contained:
//! `core` only, no `use`, no links outside the file, no inner doc comments, no tests.

mod double;
mod single;

pub use double::{exp, tanh};
pub use single::{expf, tanhf};

/// The source of the `f64` kernels ([`exp`], [`tanh`]), for csp-export's Rust printer.
pub const F64_SOURCE: &str = include_str!("double.rs");
/// The source of the `f32` kernels ([`expf`], [`tanhf`]), for csp-export's Rust printer.
pub const F32_SOURCE: &str = include_str!("single.rs");
