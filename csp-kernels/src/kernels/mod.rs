//! The exponential and hyperbolic tangent of the operator set, in `f64` and `f32`, and its sine
//! and cosine in `f32`.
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
//! `sinf` and `cosf` are here for the same reason: `libm`'s compute in `f64` (the reduction
//! and the polynomials), which a Cortex-M4F runs as software routines. Under QEMU's
//! Cortex-M4F (`m4f-bench/`) `libm::sinf` executes about 1255 instructions per call, ours
//! about 60. They reduce `x = n π/2 + r` in `f32` with `π/2` in four parts and the rounding
//! errors carried in a tail, evaluate both the sine and the cosine polynomial (degree 7 and
//! 8) and let the quadrant pick one without a branch: an operator's argument falls in an
//! unpredictable quadrant, and on x86 the mispredicted branch cost more than the second
//! polynomial. Within 0.85 ulp of the exact result for every `|x| < 4096` (tested
//! exhaustively), where libm's are within 0.5; at 4096 and beyond they call libm's. On x86,
//! alone in a loop, they take about 15.5 ns from argument to result against libm's 9-11 ns
//! (7-9 ns against 6 ns of throughput), where libm's reduce in one `f64` step; inside a
//! policy's evaluation the difference mostly disappears among the other work (the ratios
//! bench).
//!
//! [`lanes`] has the `f32` kernels over several values at once, for batch evaluation: every
//! lane runs the scalar kernel's branch-free body and the rare out-of-range lanes are redone by
//! the scalar kernel, so each lane gets the scalar kernel's bits while a block compiles to SIMD
//! (`Program::act_batch` in `f32` took 0.44x of the single-state time per state on the 58-node
//! bench policy, against 0.73x with the scalar kernels lane by lane).
//!
//! The two files `double.rs` and `single.rs` are also emitted verbatim into the standalone Rust
//! source csp-export writes (`--standalone`: inside a module `csp_kernels`, the files its
//! functions use), so a generated controller that links nothing but `libm` computes the
//! runtime's actions bit for bit. Keep them self-contained:
//! `core` and `libm` only, no `use`, no links outside the file, no inner doc comments, no
//! tests.

mod double;
pub mod lanes;
mod single;

pub use double::{exp, tanh};
pub use single::{cosf, expf, sinf, tanhf};

/// The source of the `f64` kernels ([`exp`], [`tanh`]), for csp-export's Rust printer.
pub const F64_SOURCE: &str = include_str!("double.rs");
/// The source of the `f32` kernels ([`expf`], [`tanhf`], [`sinf`], [`cosf`]), for csp-export's
/// Rust printer.
pub const F32_SOURCE: &str = include_str!("single.rs");
