//! The C side of the ABI, built with the system compilers: `include/csp_runtime.h` compiles in
//! C99 (`-Wall -Wextra -Werror -pedantic`) and C++17, and the cart-pole controller of
//! `examples/c/cartpole.c`, linked against the static library and against the shared one,
//! balances every shipped cart-pole policy's task in both formats, with actions equal to
//! csp-runtime's bit for bit along its trajectory. A controller that sends no force lets the
//! pole fall, so the balancing is the policy's doing; a broken policy file is reported with its
//! line and column.
//!
//! The files are written to `target/tmp/csp-runtime-c-example`.

mod shipped;
use shipped::{Shipped, shipped};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn work_dir() -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("csp-runtime-c-example");
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Where cargo put this crate's `staticlib` and `cdylib`: beside the test binary, in `deps/`.
fn library_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().unwrap().to_path_buf();
    assert!(
        dir.join("libcsp_runtime_c.a").exists(),
        "no libcsp_runtime_c.a in {}",
        dir.display()
    );
    dir
}

/// Runs a command, failing with its output when it fails to start or exits non-zero.
fn run(cmd: &mut Command) -> Output {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("{cmd:?} did not start ({e}); the C compilers `cc` and `c++` come with Debian's build-essential"));
    assert!(
        out.status.success(),
        "{cmd:?} failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The system libraries a Rust static library needs on Linux (the README gives the same).
const NATIVE_LIBS: [&str; 3] = ["-lm", "-lpthread", "-ldl"];

/// The example, built once for every test: (label, executable). C99 and C++17 against the
/// static library, C99 against the shared one.
fn build() -> &'static [(&'static str, PathBuf)] {
    static BUILT: std::sync::OnceLock<Vec<(&'static str, PathBuf)>> = std::sync::OnceLock::new();
    BUILT.get_or_init(build_all)
}

fn build_all() -> Vec<(&'static str, PathBuf)> {
    let (libs, dir) = (library_dir(), work_dir());
    let c99: &[&str] = &[
        "-std=c99",
        "-Wall",
        "-Wextra",
        "-Werror",
        "-pedantic",
        "-O2",
    ];
    let cxx17: &[&str] = &[
        "-std=c++17",
        "-Wall",
        "-Wextra",
        "-Werror",
        "-O2",
        "-x",
        "c++",
    ];
    // (label, compiler, flags, static library or shared, executable)
    let builds = [
        ("C99, static", "cc", c99, true, "cartpole-c99"),
        ("C++17, static", "c++", cxx17, true, "cartpole-cxx17"),
        ("C99, shared", "cc", c99, false, "cartpole-c99-shared"),
    ];
    builds
        .into_iter()
        .map(|(label, compiler, flags, static_lib, name)| {
            let exe = dir.join(name);
            let mut cmd = Command::new(compiler);
            cmd.args(flags)
                .arg("-I")
                .arg(root().join("csp-runtime-c/include"))
                .arg(root().join("examples/c/cartpole.c"));
            if static_lib {
                // `-x none`: what follows is not C++ source (after `-x c++`).
                cmd.args(["-x", "none"])
                    .arg(libs.join("libcsp_runtime_c.a"))
                    .args(NATIVE_LIBS);
            } else {
                cmd.arg(format!("-L{}", libs.display()))
                    .arg(format!("-Wl,-rpath,{}", libs.display()))
                    .args(["-lcsp_runtime_c", "-lm"]);
            }
            run(cmd.arg("-o").arg(&exe));
            (label, exe)
        })
        .collect()
}

/// The episode returns the example prints.
fn returns(stdout: &str) -> Vec<u32> {
    stdout
        .lines()
        .filter_map(|l| {
            l.split_once(": return ")
                .map(|(_, r)| r.trim().parse().unwrap())
        })
        .collect()
}

#[test]
fn the_c_controller_balances_every_shipped_policy_with_the_runtimes_actions() {
    let built = build();
    let policies = shipped();
    for (label, exe) in built {
        for s in &policies {
            let path = &s.path;
            let out = run(Command::new(exe).arg(path).args([
                "--episodes",
                "3",
                "--timing-steps",
                "0",
                "--trace",
            ]));
            let stdout = String::from_utf8(out.stdout).unwrap();
            assert_eq!(
                returns(&stdout),
                [200, 200, 200],
                "{label}, {}: every episode balances for the 200-step horizon",
                path.display()
            );
            check_trace(s, &stdout);
        }
    }
}

/// Every traced step's action equals csp-runtime's `Program<f64>` on the traced observation,
/// bit for bit (`%.17g` prints a double exactly enough to read back the same bits).
fn check_trace(s: &Shipped, stdout: &str) {
    let path = &s.path;
    let mut program = s.policy.compile::<f64>().unwrap();
    let mut steps = 0;
    for line in stdout.lines().filter_map(|l| l.strip_prefix("step ")) {
        let v: Vec<f64> = line.split(' ').map(|s| s.parse().unwrap()).collect();
        let mut want = [0.0];
        program.act(&v[..4], &mut want);
        assert_eq!(
            v[4].to_bits(),
            want[0].to_bits(),
            "{}: step {line}",
            path.display()
        );
        steps += 1;
    }
    assert_eq!(steps, 600, "3 episodes of 200 traced steps");
}

#[test]
fn without_the_policy_the_pole_falls() {
    // The first shipped policy's task, with the formula replaced by no force at all.
    let source =
        std::fs::read_to_string(root().join("examples/policies/cartpole/test-task-00.txt"))
            .unwrap();
    let idle = source
        .lines()
        .filter(|l| !l.starts_with("a0 ="))
        .chain(["a0 = tanh(0)"])
        .collect::<Vec<_>>()
        .join("\n");
    let path = work_dir().join("idle.txt");
    std::fs::write(&path, idle).unwrap();
    let (_, exe) = &build()[0];
    let out = run(Command::new(exe).arg(&path).args(["--timing-steps", "0"]));
    let r = returns(&String::from_utf8(out.stdout).unwrap());
    assert_eq!(r.len(), 5);
    assert!(
        r.iter().all(|&r| r < 200),
        "an idle cart should drop the pole: {r:?}"
    );
}

#[test]
fn a_broken_policy_file_is_reported_with_its_line_and_column() {
    let path = work_dir().join("broken.txt");
    std::fs::write(
        &path,
        "version: 1\nfamily: cartpole-fl-ood\nobs x0\na0 = tanh(x0 +)\n",
    )
    .unwrap();
    let (_, exe) = &build()[0];
    let out = Command::new(exe).arg(&path).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(
        stderr.contains("broken.txt: line 4, column 15: ")
            && stderr.contains("(not a valid policy)"),
        "{stderr}"
    );
}
