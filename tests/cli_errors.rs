//! Bad input through the real binaries: `csp-export`, `csp-train` and `csp-quickstart` answer
//! with their documented one-line errors and exit codes, and write nothing.
//!
//! csp-export's codes (its README): 1 output not writable, 2 bad command line, 3 bad input
//! (context, model), 4 export refused. csp-train and csp-quickstart exit 1 on any error after
//! the command line parsed (clap's usage errors exit 2). Every error is one line on stderr,
//! `<binary>: error: ...`.
//!
//! csp-export and csp-train belong to other packages; `common::binary` builds them.

mod common;

use common::{binary, root, run};
use std::path::{Path, PathBuf};
use std::process::Output;

/// Asserts exit `code`, nothing on stdout, and exactly one stderr line that starts with
/// `<binary>: error: ` and contains every one of `parts`; returns the line.
fn fails(out: &Output, code: i32, binary: &str, parts: &[&str]) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(code), "stderr: {stderr}");
    assert!(
        out.stdout.is_empty(),
        "stdout: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    let line = stderr.strip_suffix('\n').unwrap_or(&stderr);
    assert!(!line.contains('\n'), "not one line: {stderr}");
    assert!(line.starts_with(&format!("{binary}: error: ")), "{line}");
    for p in parts {
        assert!(line.contains(p), "`{p}` missing from: {line}");
    }
    line.to_string()
}

fn shipped_model() -> PathBuf {
    root().join("examples/models/cartpole")
}

/// The stdout of a command that must have succeeded (its stderr in the failure message).
fn stdout_of_success(out: &std::process::Output) -> String {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn shipped_context() -> serde_json::Value {
    let path = root().join("examples/policies/cartpole/test-task-00.ctx.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn write_json(dir: &Path, name: &str, v: &serde_json::Value) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, serde_json::to_string(v).unwrap()).unwrap();
    p
}

fn no_files(dir: &Path, except: &[&str]) {
    let names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| !except.contains(&n.as_str()))
        .collect();
    assert!(names.is_empty(), "left behind: {names:?}");
}

#[test]
fn csp_export_bad_contexts_are_input_errors_with_the_field() {
    let exe = binary("csp-export");
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let model = shipped_model();
    let model = model.to_str().unwrap();

    let out = run(&exe, &["--task", "missing.json", "--model", model], d);
    fails(&out, 3, "csp-export", &["missing.json", "No such file"]);

    std::fs::write(d.join("garbage.json"), "{ not json").unwrap();
    let out = run(&exe, &["--task", "garbage.json", "--model", model], d);
    fails(&out, 3, "csp-export", &["garbage.json", "line 1"]);

    let mut ctx = shipped_context();
    ctx["transitions"][12]["obs"]
        .as_array_mut()
        .unwrap()
        .push(1.0.into());
    write_json(d, "wide.json", &ctx);
    let out = run(&exe, &["--task", "wide.json", "--model", model], d);
    fails(
        &out,
        3,
        "csp-export",
        &["wide.json: transitions[12].obs: expected 4 values, got 5"],
    );

    let mut ctx = shipped_context();
    ctx["family"] = "nope".into();
    write_json(d, "family.json", &ctx);
    let out = run(&exe, &["--task", "family.json", "--model", model], d);
    fails(
        &out,
        3,
        "csp-export",
        &["family.json", "unknown task family `nope`"],
    );

    let mut ctx = shipped_context();
    ctx["z"] = serde_json::json!([0.1, 0.2]);
    write_json(d, "z.json", &ctx);
    let out = run(&exe, &["--task", "z.json", "--model", model], d);
    fails(
        &out,
        3,
        "csp-export",
        &["z.json", "z: expected 5 values, got 2"],
    );

    no_files(d, &["garbage.json", "wide.json", "family.json", "z.json"]);
}

#[test]
fn csp_export_bad_models_usage_refusals_and_unwritable_output() {
    let exe = binary("csp-export");
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let ctx = write_json(d, "ctx.json", &shipped_context());
    let ctx = ctx.to_str().unwrap();
    let model = shipped_model();
    let model = model.to_str().unwrap();

    let out = run(&exe, &["--task", ctx, "--model", "no-such-run"], d);
    fails(
        &out,
        3,
        "csp-export",
        &["model no-such-run", "no such run directory"],
    );

    let bytes = std::fs::read(shipped_model().join("model.safetensors")).unwrap();
    std::fs::write(d.join("cut.safetensors"), &bytes[..bytes.len() / 2]).unwrap();
    let out = run(&exe, &["--task", ctx, "--model", "cut.safetensors"], d);
    fails(
        &out,
        3,
        "csp-export",
        &["cut.safetensors", "not a safetensors file"],
    );

    // The context names `../../models/cartpole`, which does not exist from here.
    let out = run(&exe, &["--task", ctx], d);
    fails(&out, 3, "csp-export", &["../../models/cartpole"]);

    let out = run(&exe, &["--task", ctx, "--model", model, "-o", "p.pdf"], d);
    fails(
        &out,
        2,
        "csp-export",
        &["-o p.pdf", "cannot tell the format"],
    );
    let out = run(&exe, &["--task", ctx, "--model", model, "--digits", "0"], d);
    fails(
        &out,
        2,
        "csp-export",
        &["--digits", "expected a number from 1 to 17"],
    );
    let out = run(&exe, &["--task", ctx, "--model", model, "--bogus"], d);
    fails(&out, 2, "csp-export", &["--bogus", "(see --help)"]);

    // A tolerance no floating-point formula meets: verification refuses the export.
    let args = [
        "--task",
        ctx,
        "--model",
        model,
        "--tolerance",
        "1e-300",
        "-o",
        "p.rs",
    ];
    let out = run(&exe, &args, d);
    fails(
        &out,
        4,
        "csp-export",
        &["verification failed", "tolerance 1e-300"],
    );

    let out = run(
        &exe,
        &["--task", ctx, "--model", model, "-o", "missing/p.rs"],
        d,
    );
    fails(&out, 1, "csp-export", &["missing/p.rs"]);

    no_files(d, &["ctx.json", "cut.safetensors"]);
}

#[test]
fn evaluate_on_a_given_task_scores_it_as_the_run_scores_its_own() {
    // The run's first test task given by its parameters: the same task on the same RNG
    // stream, so the same return to the printed digit.
    let exe = binary("csp-train");
    let dir = tempfile::tempdir().unwrap();
    let model = shipped_model();
    let model = model.to_str().unwrap();
    let common = ["evaluate", "--run", model, "--runs", "1", "--seed", "7"];
    let out = run(
        &exe,
        &[&common[..], &["--tasks", "test"]].concat(),
        dir.path(),
    );
    let stdout = stdout_of_success(&out);
    let first = stdout
        .lines()
        .find_map(|l| l.trim().strip_prefix("test task  0 "))
        .expect("a line for test task 0");
    let (task, ret) = first.rsplit_once(": ").unwrap();
    let out = run(&exe, &[&common[..], &["--task", task]].concat(), dir.path());
    let stdout = stdout_of_success(&out);
    let want = format!("given task  0 {task}: {ret}");
    assert!(
        stdout.lines().any(|l| l.trim() == want),
        "expected `{want}` in:\n{stdout}"
    );
}

#[test]
fn the_cross_matrix_scores_every_test_task_with_every_test_tasks_z() {
    let exe = binary("csp-train");
    let dir = tempfile::tempdir().unwrap();
    let model = shipped_model();
    let model = model.to_str().unwrap();
    let common = ["evaluate", "--run", model, "--cross-matrix", "--runs", "1"];
    let out = run(
        &exe,
        &[&common[..], &["--json", "cross.json"]].concat(),
        dir.path(),
    );
    let stdout = stdout_of_success(&out);
    assert!(stdout.contains("own gain"), "{stdout}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("cross.json")).unwrap())
            .unwrap();
    let rows = m["returns"].as_array().unwrap();
    assert!(rows.len() >= 3, "{} test tasks", rows.len());
    for row in rows {
        assert_eq!(row.as_array().unwrap().len(), rows.len(), "a square matrix");
    }
    assert_eq!(m["own_gain"].as_array().unwrap().len(), rows.len());
    // One task set at a time: `all` is two.
    let out = run(
        &exe,
        &[&common[..], &["--tasks", "all"]].concat(),
        dir.path(),
    );
    fails(&out, 1, "csp-train", &["one task set at a time"]);
}

#[test]
fn evaluate_takes_the_number_of_prior_trajectories_the_protocol_infers_z_from() {
    let exe = binary("csp-train");
    let dir = tempfile::tempdir().unwrap();
    let model = shipped_model();
    let model = model.to_str().unwrap();
    let common = ["evaluate", "--run", model, "--runs", "1"];
    let prior_of = |extra: &[&str]| {
        let out = run(
            &exe,
            &[&common[..], &["--json", "e.json"], extra].concat(),
            dir.path(),
        );
        let stdout = stdout_of_success(&out);
        let e: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join("e.json")).unwrap())
                .unwrap();
        (stdout, e["prior_trajectories"].as_u64().unwrap())
    };
    // The run's own protocol (PEARL's two) unless told otherwise, and then the header says so.
    let (stdout, n) = prior_of(&[]);
    assert_eq!(n, 2);
    assert!(!stdout.contains("prior trajectories"), "{stdout}");
    let (stdout, n) = prior_of(&["--prior-trajectories", "3"]);
    assert_eq!(n, 3);
    assert!(stdout.contains("3 prior trajectories"), "{stdout}");
    // z is inferred from them: none is refused.
    let out = run(
        &exe,
        &[&common[..], &["--prior-trajectories", "0"]].concat(),
        dir.path(),
    );
    fails(
        &out,
        1,
        "csp-train",
        &["--prior-trajectories: expected at least 1"],
    );
    // collect-context writes such a longer context: more transitions than the protocol's.
    let transitions = |extra: &[&str]| -> usize {
        let args = [
            &["collect-context", "--run", model, "--test-task", "2"][..],
            extra,
        ]
        .concat();
        let out = run(&exe, &args, dir.path());
        let stdout = stdout_of_success(&out);
        let (_, rest) = stdout.split_once(": ").unwrap();
        rest.split_whitespace().next().unwrap().parse().unwrap()
    };
    assert!(transitions(&["--prior-trajectories", "3"]) > transitions(&[]));
}

#[test]
fn csp_train_errors_are_one_line_and_exit_1() {
    let exe = binary("csp-train");
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let model = shipped_model();
    let model = model.to_str().unwrap();

    let out = run(&exe, &[], d);
    let line = fails(&out, 1, "csp-train", &[]);
    assert_eq!(
        line,
        "csp-train: error: no run directory: pass --out DIR (see --help)"
    );

    let out = run(&exe, &["--env", "nope", "--out", "r"], d);
    fails(
        &out,
        1,
        "csp-train",
        &["unknown task family `nope`; valid names: cartpole-fl-ood"],
    );

    let out = run(
        &exe,
        &[
            "--env",
            "cartpole-fl-ood",
            "--out",
            "r",
            "--iterations",
            "0",
        ],
        d,
    );
    fails(
        &out,
        1,
        "csp-train",
        &["config field `iterations` must be at least 1"],
    );

    std::fs::write(d.join("bad.toml"), "learning_rat = 0.1\n").unwrap();
    let out = run(
        &exe,
        &[
            "--env",
            "cartpole-fl-ood",
            "--out",
            "r",
            "--config",
            "bad.toml",
        ],
        d,
    );
    fails(&out, 1, "csp-train", &["bad.toml", "learning_rat"]);

    let out = run(&exe, &["resume", "--run", "no-such-run"], d);
    fails(&out, 1, "csp-train", &["no-such-run"]);

    let out = run(&exe, &["evaluate", "--run", model, "--tasks", "bogus"], d);
    fails(
        &out,
        1,
        "csp-train",
        &["--tasks: expected test, train or all, got `bogus`"],
    );

    let out = run(
        &exe,
        &["evaluate", "--run", model, "--task", r#"{"lenght": 1}"#],
        d,
    );
    fails(&out, 1, "csp-train", &["unknown field `lenght`"]);

    let args = [
        "collect-context",
        "--run",
        model,
        "--test-task",
        "99",
        "--out",
        "c.json",
    ];
    let out = run(&exe, &args, d);
    fails(
        &out,
        1,
        "csp-train",
        &["--test-task 99: the run has 10 test tasks"],
    );

    // A usage error is clap's (exit 2), naming the flag.
    let out = run(&exe, &["--bogus"], d);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("'--bogus'"));

    no_files(d, &["bad.toml"]);
}

#[test]
fn csp_quickstart_refuses_another_run_and_bad_counts() {
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_csp-quickstart"));
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let other = d.join("other");
    std::fs::create_dir(&other).unwrap();
    let mut cfg = csp_train::run::trainer::cpu_config("cartpole-fl-ood").unwrap();
    cfg.seed = 5;
    std::fs::write(other.join("config.toml"), cfg.to_toml().unwrap()).unwrap();
    let out = run(&exe, &["--out", "other"], d);
    fails(
        &out,
        1,
        "csp-quickstart",
        &[
            "other holds a run of cartpole-fl-ood",
            "seed 5",
            "choose another --out",
        ],
    );
    assert_eq!(
        std::fs::read_dir(&other).unwrap().count(),
        1,
        "the run was touched"
    );

    let out = run(&exe, &["--out", "new", "--eval-runs", "0"], d);
    fails(
        &out,
        1,
        "csp-quickstart",
        &["--eval-runs and --formula-episodes must be at least 1"],
    );
    assert!(!d.join("new").exists());
}
