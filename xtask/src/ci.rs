//! `cargo xtask test`: the whole test suite, exactly what CI runs (`.ci/run` calls it).
//!
//! One place lists the checks, so a developer runs locally what CI runs: formatting, clippy
//! with warnings as errors, every crate's tests with the MuJoCo families compiled in, the
//! documentation, the proofs that the runtime (and the generated bare-metal controller)
//! build without `std`, a run of the runtime on an emulated Cortex-M4F
//! (`csp-runtime/m4f-bench`, whose actions must equal the host's bit for bit), and a tiny
//! sweep on a real one-node Slurm cluster (`tools/slurm/test_sweep.sh`: a job array, one run
//! requeued mid-way that must resume to the uninterrupted run's checkpoint, the results job's
//! table), and the Python package (`csp-py/tools/test.sh`: the wheel built by maturin into a
//! fresh virtualenv, pytest on it). Setup it needs is done here too: the MuJoCo library is
//! fetched first (`cargo xtask mujoco`), the bare-metal target is added with rustup when it is
//! missing, and QEMU, Slurm and munge are installed with apt-get when they are missing and the
//! user is root;
//! `--no-install` leaves them alone (the steps that need them are then skipped with a
//! warning).

use anyhow::{Context, Result, bail};
use std::path::Path;
use std::process::Command;
use std::time::Instant;

/// The bare-metal target the runtime must build for (a Cortex-M4F).
const BARE_METAL_TARGET: &str = "thumbv7em-none-eabihf";

/// Features that compile every family in; `cuda` is left out (it needs the CUDA toolkit).
const FEATURES: &str = "csp-envs/mujoco,csp-train/mujoco,csp-export/mujoco,csp-results/mujoco";

/// The `no_std` crates built for the host and the bare-metal target, by manifest path.
const NO_STD_CRATES: &[&str] = &[
    "csp-runtime/nostd-check/Cargo.toml",
    "examples/nostd-controller/Cargo.toml",
];

/// The Cortex-M4F image run under QEMU (a crate outside the workspace, like the above).
const M4F_BENCH_MANIFEST: &str = "csp-runtime/m4f-bench/Cargo.toml";

/// The Python package (outside the workspace: it links against Python), built by maturin into
/// `target/py/` (`csp-py/tools/test.sh`).
const PYTHON_MANIFEST: &str = "csp-py/Cargo.toml";

/// Options of `cargo xtask test`.
#[derive(Debug, Default)]
pub struct Options {
    /// Skip `cargo fmt --check` and clippy (for a quick local test run).
    pub skip_lints: bool,
    /// Install nothing outside the repository: no `rustup target add`, no `apt-get`.
    pub no_install: bool,
}

pub fn run(root: &Path, opts: &Options) -> Result<()> {
    let started = Instant::now();
    report_free_disk(root);
    step("fetch MuJoCo", || {
        crate::mujoco::ensure_mujoco(root).map(|_| ())
    })?;
    if !opts.skip_lints {
        step("cargo fmt --check", || {
            cargo(root, &["fmt", "--all", "--", "--check"])?;
            // The crates outside the workspace (`--all` does not reach them).
            for manifest in NO_STD_CRATES
                .iter()
                .chain([&M4F_BENCH_MANIFEST, &PYTHON_MANIFEST])
            {
                cargo(root, &["fmt", "--manifest-path", manifest, "--", "--check"])?;
            }
            Ok(())
        })?;
        lint_while_building();
        if lint_env().next().is_some() {
            // clippy runs inside this build: every target `cargo clippy --all-targets` would
            // check (benches included), compiled once for the tests and linted as it compiles.
            step("cargo build, linted by clippy", || {
                cargo_linted(
                    root,
                    &[
                        "test",
                        "--workspace",
                        "--all-targets",
                        "--no-run",
                        "--features",
                        FEATURES,
                    ],
                )
            })?;
        } else {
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
    }
    step("cargo test", || {
        cargo_linted(root, &["test", "--workspace", "--features", FEATURES])
    })?;
    // The wheel's crate is linted as it compiles too (its own workspace).
    step("Python package", || {
        bash_env(
            root,
            "csp-py/tools/test.sh",
            &[],
            &lint_env().collect::<Vec<_>>(),
        )
    })?;
    let install = !opts.no_install;
    step("sweep on Slurm", || slurm_sweep(root, install))?;
    step("cargo doc", || {
        cargo_env(
            root,
            &["doc", "--workspace", "--no-deps", "--features", FEATURES],
            &[("RUSTDOCFLAGS", "-D warnings")],
        )
    })?;
    step("no_std builds", || no_std_builds(root, install))?;
    step("Cortex-M4F under QEMU", || cortex_m4f_run(root, install))?;
    println!(
        "\nall checks passed in {:.1} min",
        started.elapsed().as_secs_f64() / 60.0
    );
    Ok(())
}

/// Builds each `no_std` crate for the host (a `#![no_std]` crate with its own panic handler
/// fails there if `std` slips in) and for the bare-metal target (where `std` does not exist).
fn no_std_builds(root: &Path, install: bool) -> Result<()> {
    let have_target = ensure_target(BARE_METAL_TARGET, install);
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

/// Runs `csp-runtime/m4f-bench/run.sh`: csp-runtime's evaluators and the generated Rust on
/// QEMU's Cortex-M4F, which fail unless their actions equal the host's bit for bit (and
/// print instruction counts). Skipped, with a warning, where the target or QEMU cannot be had.
fn cortex_m4f_run(root: &Path, install: bool) -> Result<()> {
    if !ensure_target(BARE_METAL_TARGET, install) {
        println!("warning: no {BARE_METAL_TARGET} target: the Cortex-M4F run is skipped");
        return Ok(());
    }
    if !ensure_qemu(install) {
        println!(
            "warning: qemu-system-arm is not installed and could not be (apt-get, as root): \
             the Cortex-M4F run is skipped"
        );
        return Ok(());
    }
    bash(root, "csp-runtime/m4f-bench/run.sh", &[])
}

/// The environment under which cargo compiles the workspace's own crates with clippy-driver
/// (`cargo clippy`'s own mechanism: `RUSTC_WORKSPACE_WRAPPER`, lints in `CLIPPY_ARGS`), so one
/// build both lints with `-D warnings` and produces the test binaries; dependencies are built
/// as usual. Unset until [`lint_while_building`] finds clippy-driver. Every
/// workspace build of the suite gets it ([`cargo_linted`]), so their builds match (the tests'
/// own nested `cargo build` inherits it) instead of rebuilding the workspace without it; the
/// Python wheel's build gets it too. The `no_std` crates and `cargo doc` do not.
static LINT_ENV: std::sync::OnceLock<Vec<(String, String)>> = std::sync::OnceLock::new();

fn lint_env() -> impl Iterator<Item = (&'static str, &'static str)> {
    LINT_ENV
        .get()
        .into_iter()
        .flatten()
        .map(|(k, v)| (k.as_str(), v.as_str()))
}

/// Sets [`LINT_ENV`] when rustup knows this toolchain's clippy-driver; otherwise leaves it
/// empty (the suite then runs `cargo clippy` as a step of its own).
fn lint_while_building() {
    let driver = Command::new("rustup")
        .args(["which", "clippy-driver"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .filter(|p| !p.is_empty() && Path::new(p).is_file());
    let env = match driver {
        Some(d) => vec![
            ("RUSTC_WORKSPACE_WRAPPER".to_string(), d),
            (
                "CLIPPY_ARGS".to_string(),
                "-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__".to_string(),
            ),
        ],
        None => {
            println!("warning: no clippy-driver from rustup: clippy runs as a step of its own");
            Vec::new()
        }
    };
    let _ = LINT_ENV.set(env);
}

/// Runs `bash script args...` in `root`, failing when it fails.
fn bash(root: &Path, script: &str, args: &[&str]) -> Result<()> {
    bash_env(root, script, args, &[])
}

/// [`bash`] with `env` added to the script's environment.
fn bash_env(root: &Path, script: &str, args: &[&str], env: &[(&str, &str)]) -> Result<()> {
    println!("$ bash {script} {}", args.join(" "));
    let status = Command::new("bash")
        .arg(script)
        .args(args)
        .envs(SUITE_ENV.iter().chain(env).copied())
        .current_dir(root)
        .status()
        .context("could not start bash")?;
    if !status.success() {
        bail!("`{script}` exited with {status}");
    }
    Ok(())
}

/// Runs `tools/slurm/test_sweep.sh` on the debug binaries `cargo test` built: a one-node
/// Slurm cluster on this machine, a tiny sweep as a job array with one run requeued mid-way,
/// the results job. Skipped, with a warning, where Slurm cannot be had or the user is not root
/// (the test cluster's daemons run as root).
fn slurm_sweep(root: &Path, install: bool) -> Result<()> {
    if !is_root() {
        println!("warning: not root: the Slurm sweep test is skipped (its daemons run as root)");
        return Ok(());
    }
    if !ensure_slurm(install) {
        println!(
            "warning: Slurm and munge (slurm-wlm, munge) are not installed and could not be \
             (apt-get): the Slurm sweep test is skipped"
        );
        return Ok(());
    }
    // The binaries of the suite's own selection: a no-op after `cargo test` above.
    cargo_linted(
        root,
        &[
            "build",
            "--workspace",
            "--bins",
            "--tests",
            "--features",
            FEATURES,
        ],
    )?;
    bash(
        root,
        "tools/slurm/test_sweep.sh",
        &["--bin-dir", "target/debug"],
    )
}

/// True when every Slurm and munge program the sweep test starts runs, installing Debian's
/// packages first if one is missing and `install` allows it.
fn ensure_slurm(install: bool) -> bool {
    // The clients (sbatch, scontrol, ...) print no version without a slurm.conf: the daemons
    // are run, the clients looked up on PATH.
    let runs = || {
        ["munged", "mungekey", "slurmctld", "slurmd"]
            .iter()
            .all(|p| {
                let flag = if p.starts_with("slurm") {
                    "-V"
                } else {
                    "--version"
                };
                Command::new(p)
                    .arg(flag)
                    .output()
                    .is_ok_and(|o| o.status.success())
            })
            && ["sbatch", "scontrol", "squeue", "sinfo", "scancel"]
                .iter()
                .all(|p| {
                    Command::new("sh")
                        .args(["-c", &format!("command -v {p}")])
                        .output()
                        .is_ok_and(|o| o.status.success())
                })
    };
    runs() || install && apt_install(&["slurm-wlm", "munge"]) && runs()
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
}

/// True when `qemu-system-arm` runs, installing Debian's package first if it is missing,
/// `install` allows it and apt-get can be used (root).
fn ensure_qemu(install: bool) -> bool {
    let runs = || {
        Command::new("qemu-system-arm")
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    };
    runs() || install && apt_install(&["qemu-system-arm"]) && runs()
}

/// Installs Debian packages with apt-get (as root only; false otherwise or on failure).
fn apt_install(packages: &[&str]) -> bool {
    if !is_root() {
        return false;
    }
    let apt = |args: &[&str]| {
        println!("$ apt-get {}", args.join(" "));
        Command::new("apt-get")
            .args(args)
            .env("DEBIAN_FRONTEND", "noninteractive")
            .status()
            .is_ok_and(|s| s.success())
    };
    let mut install = vec!["install", "-y", "-q", "--no-install-recommends"];
    install.extend(packages);
    // The package lists of a fresh machine may be missing or stale: update once on failure.
    apt(&install) || (apt(&["update", "-q"]) && apt(&install))
}

/// True when `target` is installed, adding it with rustup if needed and `install` allows it.
fn ensure_target(target: &str, install: bool) -> bool {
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
        || install
            && Command::new("rustup")
                .args(["target", "add", target])
                .status()
                .map(|s| s.success())
                .unwrap_or(false)
}

/// Disk the suite needs, about: its debug, release-wheel and `no_std` builds with incremental
/// compilation off (see [`SUITE_ENV`]), plus MuJoCo and the wheel's virtualenv.
const DISK_NEEDED_GIB: f64 = 4.0;

/// What `cargo` runs under in every step, besides the lint environment. Incremental
/// compilation is off: a suite's build is compiled once, and incremental's caches would add
/// about 1.2 GiB of disk to it for nothing.
const SUITE_ENV: &[(&str, &str)] = &[("CARGO_INCREMENTAL", "0")];

/// Free disk under `root` in GiB, from `df` (None where it cannot be read).
fn free_disk_gib(root: &Path) -> Option<f64> {
    let out = Command::new("df").args(["-Pk"]).arg(root).output().ok()?;
    let text = String::from_utf8_lossy(&out.stdout);
    let kib: f64 = text
        .lines()
        .nth(1)?
        .split_whitespace()
        .nth(3)?
        .parse()
        .ok()?;
    Some(kib / (1024.0 * 1024.0))
}

/// Prints the free disk, with a warning when it is less than the suite needs, so that a
/// build that dies of a full disk says so before it starts.
fn report_free_disk(root: &Path) {
    match free_disk_gib(root) {
        Some(gib) if gib < DISK_NEEDED_GIB => println!(
            "warning: {gib:.1} GiB of disk free under {}; the suite's builds take about \
             {DISK_NEEDED_GIB} GiB",
            root.display()
        ),
        Some(gib) => println!("disk: {gib:.1} GiB free under {}", root.display()),
        None => println!("disk: could not read the free space (`df` failed)"),
    }
}

fn step(name: &str, f: impl FnOnce() -> Result<()>) -> Result<()> {
    println!("\n==> {name}");
    let t = Instant::now();
    f().with_context(|| {
        let disk = free_disk_gib(Path::new("."))
            .map(|g| format!(" ({g:.1} GiB of disk free)"))
            .unwrap_or_default();
        format!("step `{name}` failed{disk}")
    })?;
    println!("==> {name}: ok ({:.0} s)", t.elapsed().as_secs_f64());
    Ok(())
}

fn cargo(root: &Path, args: &[&str]) -> Result<()> {
    cargo_env(root, args, &[])
}

/// [`cargo`] under [`LINT_ENV`]: the workspace builds that clippy lints as they compile.
fn cargo_linted(root: &Path, args: &[&str]) -> Result<()> {
    cargo_env(root, args, &lint_env().collect::<Vec<_>>())
}

fn cargo_env(root: &Path, args: &[&str], env: &[(&str, &str)]) -> Result<()> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    println!("$ cargo {}", args.join(" "));
    let status = Command::new(cargo)
        .args(args)
        .envs(SUITE_ENV.iter().chain(env).copied())
        .current_dir(root)
        .status()
        .context("could not start cargo")?;
    if !status.success() {
        bail!("`cargo {}` exited with {status}", args.join(" "));
    }
    Ok(())
}
