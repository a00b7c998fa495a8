//! The networks and their building blocks, on candle tensors.
//!
//! * [`params`]: the one parameter store (named variables, save and load); [`nn`]: linear
//!   layers and MLPs on it; [`noise`]: seeded random tensors; [`optim`]: Adam, whose moments
//!   checkpoints keep.
//! * [`encoder`]: PEARL's context encoder (transitions -> posterior of z).
//! * [`symbolic`]: the symbolic network with its parameter generator and path selector;
//!   [`actor`]: the two actors (symbolic, and PEARL's MLP) with their losses; [`critic`]: the
//!   twin Q networks; [`fused`]: the critics' and optimizer's fused element-wise steps.
//! * [`host`]: the same actors on plain `f32` slices, for rollouts without autograd.
//! * [`policy`]: encoder and actor together, what inference needs.

pub mod actor;
pub mod critic;
pub mod encoder;
pub mod fused;
pub mod host;
pub mod nn;
pub mod noise;
pub mod optim;
pub mod params;
pub mod policy;
pub mod symbolic;
