//! # csp-export
//!
//! From a trained CSP model and a task context to a verified closed-form policy.
//!
//! Pipeline, one module per stage (the `csp-export` binary drives it; see the README):
//!
//! 1. [`context`]: the context file (csp-train's `ContextFile`) and its model; z is the given
//!    one or the encoder's posterior mean of the context's transitions.
//! 2. [`prune`]: Phi(z), Psi(z) -> deterministic mask (p > 0.5) and negligible weights, walked
//!    over `csp_runtime::SymbolicArch` (the description the candle network is built from) into
//!    one `csp_runtime::Expr` per action.
//! 3. [`domain`]: the observation box: the family's bounds, and where they are infinite, what
//!    rollouts of the task reach (widened).
//! 4. [`simplify`]: constant folding, linear merging, identical terms, and guards removed
//!    where [`interval`] arithmetic proves they cannot bind on the box.
//! 5. [`verify`]: the formula against the network's own forward pass (candle, f64) on states
//!    from the box and from rollouts; [`export`] runs stages 2-5 and refuses on mismatch.
//! 6. [`mod@print`]: Rust, C, LaTeX and text (JSON is csp-runtime's own format).
//!
//! [`tasks`] exports every test task of a run into one directory in every format (the
//! shipped policies, the quickstart and `csp.export` from Python use it).
//! [`reprint`] prints an existing policy file in another format (`--policy`), without a model.
//! [`stats`] summarises many tasks of a run like the paper's tables; [`model`] is the trait
//! the pipeline reads a model through (implemented by `csp_train::CspModel`).

pub mod context;
pub mod domain;
pub mod export;
pub mod interval;
pub mod model;
pub mod print;
pub mod prune;
pub mod reprint;
pub mod simplify;
pub mod stats;
pub mod tasks;
pub mod verify;
