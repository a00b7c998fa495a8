//! A trained model after training: what csp-export reads and whether the context matters.
//!
//! * [`model`]: [`model::TrainedPolicy`] (any actor, loaded from a run) and
//!   [`model::CspModel`] (the symbolic one: z from a context, then each action's generated
//!   parameters and mask);
//! * [`context`]: the context file (`ctx.json`) a task's transitions are kept in;
//! * [`ablation`]: own against foreign z on every test task; [`cross`]: every test task with
//!   every test task's z; [`probe`]: the measures the ablation and training report (linear
//!   probe of z to the task parameters, variance ratio).

pub mod ablation;
pub mod context;
pub mod cross;
pub mod model;
pub mod probe;
