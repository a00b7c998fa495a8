//! # csp-runtime
//!
//! The deployable half of CSP: a contextual symbolic policy, once exported for a task, is one
//! closed-form expression per action dimension. This crate holds the one definition of the
//! operator set and its semantics ([`ops`]), the expression tree ([`Expr`]), the description of
//! the symbolic network those trees are pruned from ([`arch`]), and the policy container
//! ([`policy`]).
//!
//! The crate is `#![no_std]` with `alloc`: it links into a bare-metal controller. Float
//! functions come from `libm`, never from `std`.
#![no_std]

extern crate alloc;
#[cfg(feature = "std")]
extern crate std;

pub mod arch;
pub mod expr;
pub mod ops;
pub mod policy;

pub use arch::SymbolicArch;
pub use expr::Expr;
pub use ops::{Op, Real};
pub use policy::Policy;
