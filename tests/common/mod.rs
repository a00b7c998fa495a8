//! Helpers shared by the end-to-end tests.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// Features of the xtask suite, passed on when this build has MuJoCo compiled in.
const MUJOCO_FEATURES: &str = "csp-envs/mujoco,csp-train/mujoco,csp-export/mujoco";

/// The workspace root (the root package's directory).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The path of `csp-export` or `csp-train` (binaries of other packages, which
/// `CARGO_BIN_EXE_*` does not name), built on first use by `cargo build` in this test's own
/// target directory and profile. The build selects what `cargo test --workspace` selects (every
/// member, its tests, so the dev-dependencies too): cargo unifies features over the selection,
/// and a narrower one (`-p csp-export -p csp-train --bins`) resolves csp-runtime and getrandom
/// with other features, which rebuilt candle and both binaries inside the suite (four minutes
/// here). With the same selection the build is a no-op after the suite's own. The MuJoCo
/// features are passed on when this build has them compiled in, for the same reason.
pub fn binary(name: &str) -> PathBuf {
    static PROFILE_DIR: OnceLock<PathBuf> = OnceLock::new();
    let profile_dir = PROFILE_DIR.get_or_init(|| {
        // A test runs as <target>/<profile>/deps/<test>-<hash>.
        let exe = std::env::current_exe().expect("test executable path");
        let profile_dir = exe
            .parent()
            .and_then(Path::parent)
            .expect("<target>/<profile>/deps/")
            .to_path_buf();
        let target_dir = profile_dir.parent().expect("<target>/<profile>");
        let profile = profile_dir.file_name().unwrap().to_string_lossy();
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = Command::new(cargo);
        cmd.current_dir(root())
            .args(["build", "--quiet", "--workspace", "--bins", "--tests"])
            .arg("--target-dir")
            .arg(target_dir);
        match profile.as_ref() {
            "debug" => {}
            "release" => {
                cmd.arg("--release");
            }
            other => {
                cmd.args(["--profile", other]);
            }
        }
        let mujoco = !matches!(
            csp_envs::family("hopper-params"),
            Err(csp_envs::EnvError::MujocoDisabled { .. })
        );
        if mujoco {
            cmd.args(["--features", MUJOCO_FEATURES]);
        }
        let status = cmd.status().expect("running cargo build");
        assert!(status.success(), "building csp-export and csp-train failed");
        profile_dir
    });
    profile_dir.join(name)
}

/// Runs `exe` with `args` in `cwd` and collects its output.
#[allow(
    dead_code,
    reason = "each test crate compiles this module; not all run binaries"
)]
pub fn run(exe: &Path, args: &[&str], cwd: &Path) -> Output {
    Command::new(exe)
        .args(args)
        .current_dir(cwd)
        .output()
        .unwrap_or_else(|e| panic!("running {}: {e}", exe.display()))
}
