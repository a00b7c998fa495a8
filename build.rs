//! Lets the root package's binary (`csp-quickstart --features mujoco`) and tests find the MuJoCo
//! library when run directly (see `build-support/mujoco_rpath.rs`).

include!("build-support/mujoco_rpath.rs");

fn main() {
    emit_mujoco_rpath();
}
