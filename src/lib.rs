//! # csp: the whole path, as a new user meets it
//!
//! The root package of the workspace. The real code lives in the member crates (csp-runtime,
//! csp-envs, csp-train, csp-export); this package strings them together:
//!
//! * `csp-quickstart` (`src/bin/csp-quickstart.rs`, `cargo run --release --bin
//!   csp-quickstart`): trains CSP on cart-pole with the CPU setting, evaluates the deployed
//!   policy on the out-of-distribution test tasks, exports every test task's policy and prints
//!   the formulas with their returns;
//! * the examples (`examples/`, see `examples/README.md`): controllers that load an exported
//!   policy (JSON, or the generated Rust compiled in), a `no_std` bare-metal controller, and the
//!   formulas of many tasks side by side;
//! * the end-to-end tests (`tests/`): a tiny training run through export to the runtime, the
//!   command-line errors of the binaries, and the shipped files against the current formats.
//!
//! Modules used by those (every test task of a model exported into a directory is
//! `csp_export::tasks`):
//! * [`closed_loop`]: episodes of a csp-runtime policy in a csp-envs task;
//! * [`shipped`]: the model and policies shipped under `examples/`, and their refresh.

pub mod closed_loop;
pub mod shipped;
