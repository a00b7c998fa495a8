//! Process and file plumbing every other module leans on: atomic writes ([`fsutil`]), SHA-256
//! digests of files and tensors ([`digest`]), the thread settings every binary applies first
//! thing ([`threads`]), the training binary's allocator ([`allocator`]) and a median
//! ([`stats`]).

pub mod allocator;
pub mod digest;
pub mod fsutil;
pub mod stats;
pub mod threads;
