//! Running a policy in its tasks: episodes into per-task replay buffers ([`collect`],
//! [`replay`]) and the evaluation protocol ([`evaluate`]: a few transitions of a task infer z,
//! then the deployed policy runs on it).

pub mod collect;
pub mod evaluate;
pub mod replay;
