//! # csp-train
//!
//! Trains contextual symbolic policies (CSP) with candle:
//! a PEARL-style context encoder infers a task variable z from a few transitions; a parameter
//! generator and a path selector turn z into the weights and the active paths of a small
//! symbolic network, one per action dimension, which is the policy's mean; soft actor-critic
//! with twin Q networks trains it all. After training, each task's network collapses into a
//! closed-form formula (`csp-export`).
//!
//! Map of the crate, one folder per concern, in layers: a module imports only from the
//! entries listed before its own.
//! * the shared types: [`config`] (the one configuration struct, its CPU and paper settings),
//!   [`transition`] (what a context carries), [`task_space`] (task parameters as standardised
//!   points);
//! * [`support`]: atomic writes, digests, thread settings, the allocator, a median;
//! * [`nets`]: the networks (encoder, symbolic and MLP actors, critics), their parameters and
//!   Adam;
//! * [`checkpoint`]: the run directory's model and state files;
//! * [`rollout`]: episodes into replay buffers, and the evaluation protocol;
//! * [`sac`]: the learner and one gradient step;
//! * [`inference`]: a trained model as csp-export reads it, context files, and the context
//!   ablation;
//! * [`run`]: the training loop, its metrics and plots, and the results matrix.

pub mod checkpoint;
pub mod config;
pub mod inference;
pub mod nets;
pub mod rollout;
pub mod run;
pub mod sac;
pub mod support;
pub mod task_space;
pub mod transition;

pub use inference::context::{ContextFile, collect_context};
pub use inference::model::CspModel;
pub use nets::symbolic::params::ActionParams;
pub use transition::Transition;
