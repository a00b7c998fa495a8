//! Soft actor-critic on a meta-batch: [`learner`] holds everything trained (policy networks,
//! twin critics with targets, the three optimizers); [`step`] is one gradient step;
//! [`schedule`] the temperature and L0 target over training; [`phase_times`] times a step's
//! phases for the speed benchmark.

pub mod learner;
pub mod phase_times;
pub mod schedule;
pub mod step;
