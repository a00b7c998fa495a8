//! The README's flow through the real binaries: `csp-train collect-context` with a relative
//! run directory, then `csp-export --task ctx.json` from other working directories. The context
//! names its model by absolute path and digest, so the export finds it from anywhere, says on
//! stderr which model it used, and a failed `-o FILE` leaves no file.
//!
//! The run is a copy of the shipped model (a checkpoint directory): no training, seconds.

mod common;

use common::{binary, root, run};
use std::process::Output;

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn collect_context_then_export_from_another_directory() {
    let dir = tempfile::tempdir().unwrap();
    let work = dir.path().join("work");
    std::fs::create_dir_all(work.join("runs/cp")).unwrap();
    std::fs::copy(
        root().join("examples/models/cartpole/model.safetensors"),
        work.join("runs/cp/model.safetensors"),
    )
    .unwrap();
    let out = run(
        &binary("csp-train"),
        &[
            "collect-context",
            "--run",
            "runs/cp",
            "--test-task",
            "3",
            "--out",
            "ctx.json",
        ],
        &work,
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let ctx: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(work.join("ctx.json")).unwrap()).unwrap();
    let abs = std::fs::canonicalize(work.join("runs/cp")).unwrap();
    assert_eq!(ctx["run"], abs.display().to_string());
    assert_eq!(ctx["run_relative"], "runs/cp");
    let digest = csp_train::support::digest::file_sha256(&abs.join("model.safetensors")).unwrap();
    assert_eq!(ctx["model_sha256"], digest.as_str());

    // `csp-export --task ctx.json > policy.rs`, from another directory, with the context
    // copied there alone.
    let other = dir.path().join("other");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::copy(work.join("ctx.json"), other.join("ctx.json")).unwrap();
    let exe = binary("csp-export");
    let out = run(&exe, &["--task", "ctx.json"], &other);
    assert!(out.status.success(), "{}", stderr(&out));
    let policy = String::from_utf8(out.stdout.clone()).unwrap();
    assert!(
        policy.contains("pub fn policy_f64(obs: &[f64; 4]) -> [f64; 1]"),
        "{policy}"
    );
    assert_eq!(
        stderr(&out),
        format!(
            "csp-export: model {} (the context's absolute path `run`)\n",
            abs.join("model.safetensors").display()
        )
    );
    // From a third directory, naming the context where it was written: the same policy.
    let out = run(&exe, &["--task", "work/ctx.json"], dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(String::from_utf8(out.stdout).unwrap(), policy);

    // A failed export to a file leaves no file (and no temporary) behind.
    let out = run(
        &exe,
        &[
            "--task",
            "ctx.json",
            "--model",
            "no-such-run",
            "-o",
            "policy.rs",
        ],
        &other,
    );
    assert_eq!(out.status.code(), Some(3), "{}", stderr(&out));
    let names: Vec<String> = std::fs::read_dir(&other)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["ctx.json"], "left behind");
}
