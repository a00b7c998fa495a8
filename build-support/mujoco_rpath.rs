// Shared by the build scripts of every crate whose tests, examples or binaries link MuJoCo
// (csp-envs, csp-train, csp-export, csp-results, the root package), through `include!`: one
// definition of the rpath rule.
//
// With the `mujoco` feature, `mujoco-rs` links `libmujoco.so` from `MUJOCO_DYNAMIC_LINK_DIR`
// (`.cargo/config.toml` points it at `target/mujoco/lib`, filled by `cargo xtask mujoco`).
// Cargo does not put that directory on the loader path of the binaries it runs, so it is
// recorded as their rpath: `cargo test`, `cargo run` and a binary started by hand all find the
// library, a user's own install included. `cargo::rustc-link-arg` reaches only the package
// whose build script prints it, hence one call per crate.

/// Prints the rpath link argument on unix whenever `MUJOCO_DYNAMIC_LINK_DIR` is set, with or
/// without this package's own `mujoco` feature: features unify across a workspace build, so a
/// package can link libmujoco through a dependency's feature (`cargo test --workspace
/// --features csp-envs/mujoco` links it into the root package's tests). An rpath to a
/// directory a binary does not need costs nothing.
fn emit_mujoco_rpath() {
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    let unix = std::env::var("CARGO_CFG_TARGET_FAMILY").is_ok_and(|f| f == "unix");
    if let (true, Ok(dir)) = (unix, std::env::var("MUJOCO_DYNAMIC_LINK_DIR")) {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
