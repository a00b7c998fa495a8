//! Lets csp-envs' own tests, examples and benches find the MuJoCo library when run directly.
//!
//! With the `mujoco` feature, `mujoco-rs` links `libmujoco.so` from `MUJOCO_DYNAMIC_LINK_DIR`
//! (`.cargo/config.toml` points it at `target/mujoco/lib`, filled by `cargo xtask mujoco`).
//! `cargo test`/`cargo run` put that directory on the loader path themselves only when it is
//! inside the target directory; an rpath makes a binary started by hand (or from a user's own
//! MuJoCo install) work too. `cargo::rustc-link-arg` reaches only this package's targets: a
//! binary crate of the workspace that links MuJoCo needs the same three lines in its own build
//! script.

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    let mujoco = std::env::var_os("CARGO_FEATURE_MUJOCO").is_some();
    let unix = std::env::var("CARGO_CFG_TARGET_FAMILY").is_ok_and(|f| f == "unix");
    if let (true, true, Ok(dir)) = (mujoco, unix, std::env::var("MUJOCO_DYNAMIC_LINK_DIR")) {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
