//! A training run and its directory: [`trainer`] is the loop (collect, step, evaluate,
//! checkpoint), [`metrics`] its per-iteration CSV, [`plots`] the learning-curve and ablation
//! charts, [`sweep`] the results matrix of many runs (locally or as a Slurm job array).

pub mod metrics;
pub mod plots;
pub mod sweep;
pub mod trainer;
