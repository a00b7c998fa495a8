//! # csp-train
//!
//! Trains contextual symbolic policies (CSP) with candle:
//! a PEARL-style context encoder infers a task variable z from a few transitions; a parameter
//! generator and a path selector turn z into the weights and the active paths of a small
//! symbolic network, one per action dimension, which is the policy's mean; soft actor-critic
//! with twin Q networks trains it all. After training, each task's network collapses into a
//! closed-form formula (`csp-export`).
//!
//! Map of the crate (data flows in this order during training):
//! * [`config`]: the one configuration struct, its CPU and paper settings, the CLI overrides.
//! * [`collect`], [`host`], [`replay`]: rollouts of the host-side policy into per-task buffers.
//! * [`encoder`], [`symbolic`], [`actor`], [`critic`]: the networks; [`nn`] and [`params`]
//!   their building blocks; [`fused`] the critics' fused element-wise steps; [`optim`] Adam;
//!   [`noise`] seeded random tensors.
//! * [`sac`]: one gradient step on a meta-batch ([`phase_times`] times its phases);
//!   [`schedule`]: temperature and L0 target.
//! * [`trainer`]: the loop (Algorithm 1 with PEARL's data schedule), with [`metrics`],
//!   [`plots`] and [`checkpoint`]s; [`evaluate`]: the evaluation protocol.
//! * [`model`] and [`context`]: what `csp-export` reads (`CspModel`, `ctx.json`);
//!   [`transition`]: the transitions a context carries.
//! * [`task_space`], [`diagnostics`] and [`ablation`]: whether the context matters (task
//!   parameters as points, the probe and variance ratio of z, own against foreign z).
//! * [`digest`]: SHA-256 of files and tensors (integrity of checkpoints, which model a context
//!   belongs to).
//! * [`sweep`]: the results matrix (families x actors x seeds) as numbered runs, run one by
//!   one or as a Slurm job array.
//! * [`allocator`]: the training binary's memory allocator (mimalloc, kept memory);
//!   [`threads`]: the thread settings every binary applies first thing.

pub mod ablation;
pub mod actor;
pub mod agent;
pub mod allocator;
pub mod checkpoint;
pub mod collect;
pub mod config;
pub mod context;
pub mod critic;
pub mod diagnostics;
pub mod digest;
pub mod encoder;
pub mod evaluate;
pub mod fsutil;
pub mod fused;
pub mod host;
pub mod metrics;
pub mod model;
pub mod nn;
pub mod noise;
pub mod optim;
pub mod params;
pub mod phase_times;
pub mod plots;
pub mod replay;
pub mod sac;
pub mod schedule;
pub mod sweep;
pub mod symbolic;
pub mod task_space;
pub mod threads;
pub mod trainer;
pub mod transition;

pub use context::{ContextFile, collect_context};
pub use model::CspModel;
pub use symbolic::params::ActionParams;
pub use transition::Transition;
