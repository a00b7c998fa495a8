//! Project tasks, run as `cargo xtask <command>` (the alias lives in `.cargo/config.toml`).
//!
//! Commands:
//! - `test`: the whole test suite, exactly what CI runs (see [`ci`]).
//! - `mujoco`: fetch the pinned MuJoCo C library into `target/mujoco/lib` (see [`mujoco`]).

mod ci;
mod mujoco;

use anyhow::{Result, bail};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

const HELP: &str = "\
cargo xtask <command>

Commands:
  test [--skip-lints] [--no-install]
                         The whole test suite, exactly what CI (.ci/run) runs: fetch MuJoCo,
                         cargo fmt --check, clippy -D warnings, every crate's tests with all
                         six families compiled in, rustdoc -D warnings, the no_std builds
                         of the runtime and the bare-metal controller (host and
                         thumbv7em-none-eabihf), csp-runtime on QEMU's Cortex-M4F
                         (csp-runtime/m4f-bench/run.sh; its actions must equal the host's),
                         and a tiny sweep on a one-node Slurm cluster started on this machine
                         (tools/slurm/test_sweep.sh: a job array, one run requeued mid-way
                         that must resume to the uninterrupted run's checkpoint, the results
                         job's table). QEMU, slurm-wlm and munge are installed with apt-get
                         when missing and run as root; the Slurm test needs root.
                         --skip-lints leaves out fmt and clippy. --no-install adds no rustup
                         target and installs no packages (the steps needing them are
                         skipped with a warning).
                         CSP_SKIP_LATEX_CHECK=1 skips the LaTeX parser checks (their
                         latex2mathml virtualenv and KaTeX npm install under target/).
  mujoco [--print-dir]   Fetch MuJoCo 3.17.0 (the C library that csp-envs' `mujoco` feature
                         links) from PyPI's pinned `mujoco` wheel with `python3 -m pip`, verify
                         its SHA-256, cache the wheel in ~/.cache/csp (or $CSP_CACHE_DIR) and
                         install libmujoco.so into target/mujoco/lib. Does nothing when already
                         installed. Run it before `cargo build/test --features mujoco`.
                         A MUJOCO_DYNAMIC_LINK_DIR you set to your own MuJoCo 3.17.0 lib/
                         directory is used instead. --print-dir prints the library directory.
  help                   This text.
";

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask lives one level below the repository root")
        .to_path_buf()
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("mujoco") => {
            let mut print_dir = false;
            for a in &args[1..] {
                match a.as_str() {
                    "--print-dir" => print_dir = true,
                    "-h" | "--help" => {
                        print!("{HELP}");
                        return Ok(());
                    }
                    other => bail!("unknown option `{other}` for `cargo xtask mujoco`\n\n{HELP}"),
                }
            }
            let dir = mujoco::ensure_mujoco(&repo_root())?;
            if print_dir {
                println!("{}", dir.display());
            }
            Ok(())
        }
        Some("test") => {
            let mut opts = ci::Options::default();
            for a in &args[1..] {
                match a.as_str() {
                    "--skip-lints" => opts.skip_lints = true,
                    "--no-install" => opts.no_install = true,
                    "-h" | "--help" => {
                        print!("{HELP}");
                        return Ok(());
                    }
                    other => bail!("unknown option `{other}` for `cargo xtask test`\n\n{HELP}"),
                }
            }
            ci::run(&repo_root(), &opts)
        }
        None | Some("help" | "-h" | "--help") => {
            print!("{HELP}");
            Ok(())
        }
        Some(other) => bail!("unknown command `{other}`\n\n{HELP}"),
    }
}
