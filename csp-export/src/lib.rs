//! # csp-export
//!
//! From a trained CSP model and a task context to a verified closed-form policy.
//!
//! Pipeline (one module per stage):
//! ctx.json -> z (posterior mean, or z given) -> Phi(z), Psi(z) -> [`prune`] (deterministic
//! mask p > 0.5, negligible weights, over `csp_runtime::SymbolicArch`) -> `csp_runtime::Expr`
//! per action -> [`simplify`] (constant folding, linear merging, guards removed by
//! [`interval`] arithmetic over the observation domain) -> [`verify`] against the trained
//! network's forward pass -> [`print`] (JSON through csp-runtime, Rust, LaTeX, text).
//! [`stats`] summarises many tasks of a run like the paper's tables.

pub mod context;
pub mod domain;
pub mod export;
pub mod interval;
pub mod model;
pub mod print;
pub mod prune;
pub mod simplify;
pub mod stats;
pub mod verify;
