//! The symbolic network of CSP in candle: the operators ([`ops`], twins of
//! `csp_runtime::ops`), the batched network ([`network`]) and where its parameters come from
//! ([`params`]: the generator and selector of z, or free parameters in single-task mode); on
//! the CPU the network's forward and backward pass run as one fused operation ([`kernel`]), and
//! so do the actor loss's relaxed masks on the generated weights ([`mask`]) and its weight
//! regularizers ([`regularizers`]).

pub mod kernel;
pub mod mask;
pub mod network;
pub mod ops;
pub mod params;
pub mod regularizers;
