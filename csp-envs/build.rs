//! Lets csp-envs' own tests, examples and benches find the MuJoCo library when run directly.
//!
//! With the `mujoco` feature, `mujoco-rs` links `libmujoco.so` from `MUJOCO_DYNAMIC_LINK_DIR`
//! (`.cargo/config.toml` points it at `target/mujoco/lib`, filled by `cargo xtask mujoco`).
//! Cargo does not put that directory on the loader path of the binaries it runs (without this
//! script `cargo test` stops with "libmujoco.so.3.17.0: cannot open shared object file"), so
//! this records it as the binaries' rpath: `cargo test`, `cargo run` and a binary started by
//! hand all find the library, the user's own install included. `cargo::rustc-link-arg` reaches
//! only this package's targets: every other crate whose tests, examples or binaries link
//! MuJoCo needs the same lines in its own build script.

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    let mujoco = std::env::var_os("CARGO_FEATURE_MUJOCO").is_some();
    let unix = std::env::var("CARGO_CFG_TARGET_FAMILY").is_ok_and(|f| f == "unix");
    if let (true, true, Ok(dir)) = (mujoco, unix, std::env::var("MUJOCO_DYNAMIC_LINK_DIR")) {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
