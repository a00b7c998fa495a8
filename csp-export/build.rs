//! Lets this crate's tests, examples and binaries find the MuJoCo library when run directly
//! (see `build-support/mujoco_rpath.rs`).

include!("../build-support/mujoco_rpath.rs");

fn main() {
    emit_mujoco_rpath();
}
