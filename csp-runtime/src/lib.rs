//! # csp-runtime
//!
//! The deployable half of CSP: a contextual symbolic policy, once exported for a task, is one
//! closed-form expression per action dimension. This crate holds the one definition of the
//! operator set and its semantics ([`ops`]), the expression tree ([`Expr`]) and its canonical
//! form ([`canon`]), the description of the symbolic network those trees are pruned from
//! ([`arch`]), the policy container ([`policy`]), its two formats ([`text`], [`json`]), and its
//! evaluation: the tree evaluator [`Expr::eval`] for reference, and the compiled register
//! program [`Program`] for the hot path.
//!
//! Stages are types: text or JSON --parse--> [`Policy`] (valid, see [`Policy::validate`])
//! --[`Policy::compile`]--> [`Program<T>`] --[`Program::act`]--> actions. Every stage that reads
//! outside input returns a typed error ([`ParseError`] with line and column, [`PolicyError`]
//! with a JSON path, [`EvalError`]) and never panics; the limits are in [`limits`].
//!
//! The crate is `#![no_std]` with `alloc`: it links into a bare-metal controller. The operators'
//! arithmetic, the float types and the float kernels are csp-kernels' (no allocation; what
//! generated Rust policies link), re-exported in [`ops`], [`kernels`] and
//! [`policy::output_transform`]. Float functions come from `libm`, never from `std`, except
//! `exp` and `tanh`, which are csp-kernels' own ([`kernels`]: faster, and as accurate). The
//! `std` feature only adds `std::error::Error` impls.
#![no_std]

extern crate alloc;
#[cfg(feature = "std")]
extern crate std;

pub mod arch;
pub mod canon;
pub mod compile;
pub mod error;
pub mod expr;
pub mod json;
/// csp-kernels' float functions (`exp`, `tanh`, and in `f32` `sin`, `cos`), re-exported.
pub use csp_kernels::kernels;
pub mod limits;
pub mod ops;
pub mod policy;
mod program;
pub mod text;
mod validate;

pub use arch::SymbolicArch;
pub use error::{Counted, ErrorKind, EvalError, ParseError, PolicyError};
pub use expr::Expr;
pub use ops::{Op, Real};
pub use policy::{Metadata, Policy};
pub use program::{LANES, Program, Scratch};
pub use validate::{depth_at_most, valid_family, valid_name};
