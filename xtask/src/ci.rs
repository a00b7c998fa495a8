//! `cargo xtask test`: the whole test suite, exactly what CI runs (`.ci/run` calls it).
//!
//! One place lists the checks, so a developer runs locally what CI runs: formatting, clippy
//! with warnings as errors, every crate's tests with the MuJoCo families compiled in, the
//! documentation, and the proofs that the runtime (and the generated bare-metal controller)
//! build without `std`. Setup it needs is done here too: the MuJoCo library is fetched first
//! (`cargo xtask mujoco`), the bare-metal target is added with rustup when it is missing.

use anyhow::{Context, Result, bail};
use std::path::Path;
use std::process::Command;
use std::time::Instant;

/// The bare-metal target the runtime must build for (a Cortex-M4F).
const BARE_METAL_TARGET: &str = "thumbv7em-none-eabihf";

/// Features that compile every family in; `cuda` is left out (it needs the CUDA toolkit).
const FEATURES: &str = "csp-envs/mujoco,csp-train/mujoco,csp-export/mujoco";

/// The `no_std` crates built for the host and the bare-metal target, by manifest path.
const NO_STD_CRATES: &[&str] = &[
    "csp-runtime/nostd-check/Cargo.toml",
    "examples/nostd-controller/Cargo.toml",
];

/// Options of `cargo xtask test`.
#[derive(Debug, Default)]
pub struct Options {
    /// Skip `cargo fmt --check` and clippy (for a quick local test run).
    pub skip_lints: bool,
}

pub fn run(root: &Path, opts: &Options) -> Result<()> {
    let started = Instant::now();
    step("fetch MuJoCo", || {
        crate::mujoco::ensure_mujoco(root).map(|_| ())
    })?;
    if !opts.skip_lints {
        step("cargo fmt --check", || {
            cargo(root, &["fmt", "--all", "--", "--check"])
        })?;
        step("cargo clippy", || {
            cargo(
                root,
                &[
                    "clippy",
                    "--workspace",
                    "--all-targets",
                    "--features",
                    FEATURES,
                    "--",
                    "-D",
                    "warnings",
                ],
            )
        })?;
    }
    step("cargo test", || {
        cargo(root, &["test", "--workspace", "--features", FEATURES])
    })?;
    step("cargo doc", || {
        cargo_env(
            root,
            &["doc", "--workspace", "--no-deps", "--features", FEATURES],
            &[("RUSTDOCFLAGS", "-D warnings")],
        )
    })?;
    step("no_std builds", || no_std_builds(root))?;
    println!(
        "\nall checks passed in {:.1} min",
        started.elapsed().as_secs_f64() / 60.0
    );
    Ok(())
}

/// Builds each `no_std` crate for the host (a `#![no_std]` crate with its own panic handler
/// fails there if `std` slips in) and for the bare-metal target (where `std` does not exist).
fn no_std_builds(root: &Path) -> Result<()> {
    let have_target = ensure_target(BARE_METAL_TARGET);
    for manifest in NO_STD_CRATES {
        if !root.join(manifest).is_file() {
            bail!("{manifest} is missing");
        }
        let target_dir = format!("target/nostd/{}", manifest.replace('/', "_"));
        let base = [
            "build",
            "--release",
            "--manifest-path",
            manifest,
            "--target-dir",
            &target_dir,
        ];
        cargo(root, &base)?;
        if have_target {
            let mut args = base.to_vec();
            args.extend(["--target", BARE_METAL_TARGET]);
            cargo(root, &args)?;
        }
    }
    if !have_target {
        println!(
            "warning: the {BARE_METAL_TARGET} target could not be added with rustup; only the \
             host no_std builds ran (they fail too if std slips in)"
        );
    }
    Ok(())
}

/// True when `target` is installed, adding it with rustup if needed.
fn ensure_target(target: &str) -> bool {
    let installed = Command::new("rustup")
        .args(["target", "list", "--installed"])
        .output()
        .map(|o| {
            String::from_utf8_lossy(&o.stdout)
                .lines()
                .any(|l| l.trim() == target)
        })
        .unwrap_or(false);
    installed
        || Command::new("rustup")
            .args(["target", "add", target])
            .status()
            .map(|s| s.success())
            .unwrap_or(false)
}

fn step(name: &str, f: impl FnOnce() -> Result<()>) -> Result<()> {
    println!("\n==> {name}");
    let t = Instant::now();
    f().with_context(|| format!("step `{name}` failed"))?;
    println!("==> {name}: ok ({:.0} s)", t.elapsed().as_secs_f64());
    Ok(())
}

fn cargo(root: &Path, args: &[&str]) -> Result<()> {
    cargo_env(root, args, &[])
}

fn cargo_env(root: &Path, args: &[&str], env: &[(&str, &str)]) -> Result<()> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    println!("$ cargo {}", args.join(" "));
    let status = Command::new(cargo)
        .args(args)
        .envs(env.iter().copied())
        .current_dir(root)
        .status()
        .context("could not start cargo")?;
    if !status.success() {
        bail!("`cargo {}` exited with {status}", args.join(" "));
    }
    Ok(())
}
