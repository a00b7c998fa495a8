//! Lets `csp-results --features mujoco`, its tests and its benchmark find the MuJoCo library
//! when run directly (see `build-support/mujoco_rpath.rs`).

include!("../build-support/mujoco_rpath.rs");

fn main() {
    emit_mujoco_rpath();
}
