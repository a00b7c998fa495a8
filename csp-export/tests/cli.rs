//! The `csp-export` binary end to end, on hand-made sparse checkpoints (see `common`):
//! the documented command, every format, and every kind of bad input (one-line error, exit
//! code, nothing on stdout, no output file touched).

mod common;

use candle_core::Device;
use csp_runtime::Policy;
use csp_train::CspModel;
use std::path::{Path, PathBuf};
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_csp-export");

struct Fixture {
    dir: tempfile::TempDir,
    run: PathBuf,
    ctx: PathBuf,
}

/// A sparse cart-pole run `cp` and a context `ctx.json` for its test task 2, side by side.
fn fixture() -> Fixture {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("cp");
    common::sparse_checkpoint(&run, "cartpole-fl-ood", 3, Some(&common::cartpole_paths()));
    let ctx = common::write_context(&run, 2, "ctx.json");
    Fixture { dir, run, ctx }
}

struct Out {
    code: i32,
    stdout: String,
    stderr: String,
}

fn run_in(cwd: &Path, args: &[&str]) -> Out {
    let o = Command::new(BIN)
        .args(args)
        .current_dir(cwd)
        .output()
        .unwrap();
    Out {
        code: o.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A failure: the exit code, one line on stderr containing `needle`, nothing on stdout.
fn assert_fails(out: &Out, code: i32, needle: &str) {
    assert_eq!(out.code, code, "stderr: {}", out.stderr);
    assert!(out.stdout.is_empty(), "stdout on failure: {}", out.stdout);
    assert_eq!(
        out.stderr.lines().count(),
        1,
        "not one line: {}",
        out.stderr
    );
    assert!(
        out.stderr.starts_with("csp-export: error: "),
        "{}",
        out.stderr
    );
    assert!(
        out.stderr.contains(needle),
        "{:?} not in {}",
        needle,
        out.stderr
    );
}

#[test]
fn the_documented_command_prints_rust_to_stdout() {
    let f = fixture();
    // `csp-export --task ctx.json > policy.rs`, run where ctx.json is.
    let out = run_in(f.dir.path(), &["--task", "ctx.json"]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    // One line on stderr: which model, found how.
    assert_eq!(
        out.stderr,
        "csp-export: model cp/model.safetensors (the context's `run`, from the context file's \
         directory)\n"
    );
    assert!(
        out.stdout
            .starts_with("// Closed-form CSP policy: cartpole-fl-ood, test task 2."),
        "{}",
        &out.stdout[..200.min(out.stdout.len())]
    );
    assert!(
        out.stdout
            .contains("pub fn policy_f32(obs: &[f32; 4]) -> [f32; 1]")
    );
    assert!(
        out.stdout
            .contains("pub fn policy_f64(obs: &[f64; 4]) -> [f64; 1]")
    );
    assert!(out.stdout.contains("11 of 535 paths selected"));
    // From another directory, the run named in the context is found beside the context.
    let elsewhere = tempfile::tempdir().unwrap();
    let again = run_in(elsewhere.path(), &["--task", s(&f.ctx)]);
    assert_eq!(again.code, 0, "{}", again.stderr);
    assert_eq!(again.stdout, out.stdout, "same inputs, same output");
}

#[test]
fn json_output_loads_in_the_runtime_and_acts_like_the_model() {
    let f = fixture();
    let path = f.dir.path().join("policy.json");
    let out = run_in(f.dir.path(), &["--task", "ctx.json", "-o", s(&path)]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    assert!(out.stdout.is_empty());
    let policy = Policy::from_json(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(policy.meta.family.as_deref(), Some("cartpole-fl-ood"));
    assert_eq!(policy.meta.obs_names, ["x", "x_dot", "theta", "theta_dot"]);
    let task: Vec<&str> = policy.meta.task.iter().map(|(k, _)| k.as_str()).collect();
    assert_eq!(task, ["force_mag", "length"]);
    let z: Vec<f32> = policy
        .meta
        .z
        .as_ref()
        .unwrap()
        .iter()
        .map(|&v| v as f32)
        .collect();

    let model = CspModel::load(&f.run, &Device::Cpu).unwrap();
    let mut program = policy.compile::<f64>().unwrap();
    let states: Vec<f64> = (0..200)
        .flat_map(|k| {
            let t = k as f64 / 200.0;
            [4.0 * t - 2.0, 1.0 - t, 0.4 * t - 0.2, 2.0 * t - 1.0]
        })
        .collect();
    let f_net = model.deterministic_forward_f64(&z, &states, 200).unwrap();
    let mut actions = vec![0.0; 200];
    program.act_batch(&states, &mut actions);
    for (a, f) in actions.iter().zip(&f_net) {
        assert!(
            (a - f.tanh()).abs() < 1e-9,
            "runtime {a}, network {}",
            f.tanh()
        );
    }
}

#[test]
fn text_output_is_a_report_and_the_runtime_text_format() {
    let f = fixture();
    let out = run_in(f.dir.path(), &["--task", "ctx.json", "--format", "text"]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    let t = &out.stdout;
    assert!(
        t.starts_with("# CSP policy: cartpole-fl-ood, test task 2\n"),
        "{t}"
    );
    assert!(
        t.contains("# action 0: 11 of 535 paths selected (p > 0.5), 11 kept;"),
        "{t}"
    );
    assert!(t.contains("# task: force_mag = "), "{t}");
    assert!(t.contains("# f0 = "), "{t}");
    assert!(t.contains("theta_dot"), "{t}");
    assert!(t.contains("# constants rounded to "), "{t}");
    let p = Policy::parse(t).unwrap();
    assert_eq!(p.action_dim(), 1);
}

#[test]
fn the_format_follows_the_output_extension() {
    let f = fixture();
    for (ext, start) in [
        ("rs", "// Closed-form CSP policy"),
        ("tex", "% Closed-form CSP policy"),
        ("txt", "# CSP policy"),
        ("json", "{"),
        ("h", "/*\n * Closed-form CSP policy"),
    ] {
        let path = f.dir.path().join(format!("policy.{ext}"));
        let out = run_in(f.dir.path(), &["--task", "ctx.json", "-o", s(&path)]);
        assert_eq!(out.code, 0, "{ext}: {}", out.stderr);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with(start), "{ext}: {text}");
    }
    let bad = f.dir.path().join("policy.yaml");
    let out = run_in(f.dir.path(), &["--task", "ctx.json", "-o", s(&bad)]);
    assert_fails(&out, 2, "cannot tell the format from the extension");
    assert!(!bad.exists());
    let out = run_in(f.dir.path(), &["--task", "ctx.json", "--format", "yaml"]);
    assert_fails(&out, 2, "invalid value 'yaml' for '--format <FORMAT>'");
    assert!(
        out.stderr.contains("json, rust, latex, text"),
        "{}",
        out.stderr
    );
    let out = run_in(f.dir.path(), &["--task", "ctx.json", "--digits", "many"]);
    assert_fails(
        &out,
        2,
        "expected a number from 1 to 17, `auto` or `exact`, got `many`",
    );
    let out = run_in(f.dir.path(), &[]);
    assert_fails(&out, 2, "--task");
}

#[test]
fn the_context_finds_its_model_by_absolute_path_then_relative_path_and_checks_its_digest() {
    let f = fixture();
    let mut ctx = common::read_context(&f.ctx);
    ctx.name_model(&f.run, &f.ctx).unwrap();
    ctx.save(&f.ctx).unwrap();
    let run = std::fs::canonicalize(&f.run).unwrap();
    assert_eq!(ctx.run, run.display().to_string());
    assert_eq!(ctx.run_relative.as_deref(), Some("cp"));
    let want = run.join("model.safetensors");
    let original = std::fs::read(&want).unwrap();

    // A copy of the context alone, elsewhere: found by the absolute path.
    let elsewhere = tempfile::tempdir().unwrap();
    std::fs::copy(&f.ctx, elsewhere.path().join("ctx.json")).unwrap();
    let out = run_in(elsewhere.path(), &["--task", "ctx.json"]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    assert_eq!(
        out.stderr,
        format!(
            "csp-export: model {} (the context's absolute path `run`)\n",
            want.display()
        )
    );
    let reference = out.stdout;

    // The run and the context moved together: the absolute path is gone, the relative one
    // finds it.
    let moved = elsewhere.path().join("moved");
    std::fs::rename(f.dir.path(), &moved)
        .or_else(|_| {
            // Another file system: copy instead.
            std::fs::create_dir_all(moved.join("cp"))?;
            std::fs::copy(
                run.join("model.safetensors"),
                moved.join("cp/model.safetensors"),
            )?;
            std::fs::copy(&f.ctx, moved.join("ctx.json")).map(|_| ())
        })
        .unwrap();
    let out = run_in(elsewhere.path(), &["--task", "moved/ctx.json"]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    assert!(
        out.stderr
            .contains("(the context's `run_relative`, from the context file's directory)"),
        "{}",
        out.stderr
    );
    assert_eq!(out.stdout, reference);

    // Another model where the context's run was: the digest tells, the export goes on with a
    // warning naming both digests.
    let other = tempfile::tempdir().unwrap();
    let other_run = other.path().join("cp");
    common::sparse_checkpoint(
        &other_run,
        "cartpole-fl-ood",
        4,
        Some(&common::cartpole_paths()),
    );
    std::fs::remove_dir_all(moved.join("cp")).unwrap();
    std::fs::create_dir_all(&run).unwrap();
    std::fs::copy(other_run.join("model.safetensors"), &want).unwrap();
    let out = run_in(elsewhere.path(), &["--task", "ctx.json"]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    let lines: Vec<&str> = out.stderr.lines().collect();
    assert_eq!(lines.len(), 2, "{}", out.stderr);
    assert!(
        lines[0].starts_with(
            "csp-export: warning: ctx.json: the model found is not the one this \
             context was collected with"
        ),
        "{}",
        lines[0]
    );
    assert!(
        lines[0].contains(ctx.model_sha256.as_deref().unwrap()),
        "{}",
        lines[0]
    );
    assert_ne!(out.stdout, reference, "another model, another formula");
    // With the right model back beside the context, the digest picks it over the wrong one at
    // the absolute path.
    std::fs::create_dir_all(moved.join("cp")).unwrap();
    std::fs::write(moved.join("cp/model.safetensors"), &original).unwrap();
    let out = run_in(elsewhere.path(), &["--task", "moved/ctx.json"]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    assert_eq!(out.stderr.lines().count(), 1, "{}", out.stderr);
    assert!(out.stderr.contains("`run_relative`"), "{}", out.stderr);
    assert_eq!(out.stdout, reference);
}

#[test]
fn model_overrides_the_run_the_context_names() {
    let f = fixture();
    let mut ctx = common::read_context(&f.ctx);
    ctx.run = "no-such-run".into();
    let moved = f.dir.path().join("moved.json");
    ctx.save(&moved).unwrap();
    let out = run_in(f.dir.path(), &["--task", "moved.json"]);
    assert_fails(&out, 3, "no-such-run");
    let out = run_in(
        f.dir.path(),
        &["--task", "moved.json", "--model", s(&f.run)],
    );
    assert_eq!(out.code, 0, "{}", out.stderr);
}

/// Each bad input gives its exit code and a one-line error, writes nothing on stdout and
/// leaves an existing output file as it was.
#[test]
fn bad_inputs_fail_with_one_line_and_touch_nothing() {
    let f = fixture();
    let dir = f.dir.path();
    let good = common::read_context(&f.ctx);
    let save = |name: &str, ctx: &csp_train::ContextFile| {
        let p = dir.join(name);
        ctx.save(&p).unwrap();
        p
    };
    let raw = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let mut cases: Vec<(PathBuf, i32, &str)> = Vec::new();

    // Missing and corrupted checkpoints.
    let mut c = good.clone();
    c.run = "missing".into();
    cases.push((save("missing-run.json", &c), 3, "missing"));
    let broken = dir.join("broken");
    std::fs::create_dir_all(&broken).unwrap();
    std::fs::write(broken.join("model.safetensors"), b"not a safetensors file").unwrap();
    c.run = "broken".into();
    cases.push((save("broken-run.json", &c), 3, "broken"));
    let truncated = dir.join("truncated");
    std::fs::create_dir_all(&truncated).unwrap();
    let bytes = std::fs::read(f.run.join("model.safetensors")).unwrap();
    std::fs::write(
        truncated.join("model.safetensors"),
        &bytes[..bytes.len() / 2],
    )
    .unwrap();
    c.run = "truncated".into();
    cases.push((save("truncated-run.json", &c), 3, "truncated"));

    // A context of another family (its own sizes), and one relabelled with the wrong sizes.
    cases.push((
        raw(
            "lander.json",
            r#"{"format": "csp-context", "version": 1, "run": "cp",
                "family": "lunarlander-params", "z": [0, 0, 0, 0, 0]}"#,
        ),
        3,
        "family: the context is from lunarlander-params",
    ));
    let mut c = good.clone();
    c.family = "lunarlander-params".into();
    cases.push((
        save("relabelled.json", &c),
        3,
        "transitions[0].obs: expected 8 values, got 4",
    ));

    // Wrong dimensions, empty transitions, non-finite values, z of the wrong size.
    let mut c = good.clone();
    c.transitions[3].obs.push(0.5);
    cases.push((
        save("dims.json", &c),
        3,
        "transitions[3].obs: expected 4 values, got 5",
    ));
    let mut c = good.clone();
    c.transitions.clear();
    cases.push((save("empty.json", &c), 3, "transitions: empty"));
    let text = std::fs::read_to_string(&f.ctx).unwrap();
    let inf = text.replacen("\"reward\": 1.0", "\"reward\": 1e39", 1);
    assert_ne!(inf, text, "the fixture has a reward of 1.0");
    // JSON has no NaN or infinity: an overflowing number is the way a non-finite value arrives.
    cases.push((
        raw("inf.json", &inf),
        3,
        "inf.json: number out of range at line",
    ));
    let mut c = good.clone();
    c.z = Some(vec![0.0; 3]);
    cases.push((save("short-z.json", &c), 3, "z: expected 5 values, got 3"));
    cases.push((raw("garbage.json", "{ this is not json"), 3, "garbage.json"));
    cases.push((dir.join("absent.json"), 3, "absent.json"));

    let target = dir.join("keep.rs");
    for (ctx, code, needle) in cases {
        std::fs::write(&target, "previous content").unwrap();
        let out = run_in(dir, &["--task", s(&ctx)]);
        assert_fails(&out, code, needle);
        let out = run_in(dir, &["--task", s(&ctx), "-o", s(&target)]);
        assert_fails(&out, code, needle);
        assert_eq!(
            std::fs::read_to_string(&target).unwrap(),
            "previous content"
        );
    }
    let leftovers: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

#[test]
fn an_untrained_network_is_refused_not_printed() {
    let f = fixture();
    let dense = f.dir.path().join("dense");
    common::sparse_checkpoint(&dense, "cartpole-fl-ood", 3, None);
    let out = run_in(f.dir.path(), &["--task", "ctx.json", "--model", s(&dense)]);
    assert_fails(&out, 4, "is the model trained?");
}

#[test]
fn a_formula_that_does_not_match_the_network_is_not_written() {
    let f = fixture();
    let target = f.dir.path().join("p.rs");
    // Two significant digits change the formula by far more than the tolerance.
    let out = run_in(
        f.dir.path(),
        &["--task", "ctx.json", "--digits", "2", "-o", s(&target)],
    );
    assert_fails(
        &out,
        4,
        "verification failed on states drawn from the observation box",
    );
    assert!(
        out.stderr.contains("the exported formula gives"),
        "{}",
        out.stderr
    );
    assert!(out.stderr.contains("the network"), "{}", out.stderr);
    assert!(!target.exists());
}

#[test]
fn all_test_tasks_statistics_and_files() {
    let f = fixture();
    let outdir = f.dir.path().join("policies");
    let out = run_in(
        f.dir.path(),
        &[
            "--model",
            s(&f.run),
            "--all-test-tasks",
            "--stats",
            "-o",
            s(&outdir),
            "--format",
            "json",
        ],
    );
    assert_eq!(out.code, 0, "{}", out.stderr);
    let r = &out.stdout;
    assert!(
        r.starts_with("10 tasks, 1 actions, 535 paths per action network"),
        "{r}"
    );
    assert_eq!(r.matches("test task ").count(), 10, "{r}");
    // The selector picks the same 11 paths for every z.
    assert!(
        r.contains("action 0: selected paths mean 11.0 (min 11, max 11)"),
        "{r}"
    );
    assert!(r.contains("theta -> out (10/10)"), "{r}");
    assert!(
        r.contains("PEARL actor (4+5 -> 300 -> 300 -> 300 -> 2)"),
        "{r}"
    );
    for k in 0..10 {
        let p = outdir.join(format!("task-{k:02}.json"));
        Policy::from_json(&std::fs::read_to_string(&p).unwrap()).unwrap();
    }
    let out = run_in(f.dir.path(), &["--model", s(&f.run), "--all-test-tasks"]);
    assert_fails(&out, 2, "nothing to write");
    let out = run_in(f.dir.path(), &["--all-test-tasks", "--stats"]);
    assert_fails(&out, 2, "--model");
}

#[test]
fn help_explains_formats_and_exit_codes() {
    let out = run_in(Path::new("."), &["--help"]);
    assert_eq!(out.code, 0);
    for needle in [
        "--task",
        "--model",
        "--format",
        "--all-test-tasks",
        "--policy",
        "Exit codes",
        "p > 0.5",
    ] {
        assert!(out.stdout.contains(needle), "{needle} missing from --help");
    }
}

/// `--policy`: a policy file (text or JSON) printed in another format, without a model.
#[test]
fn a_policy_file_is_printed_in_every_format() {
    let dir = tempfile::tempdir().unwrap();
    let text = "version: 1\nfamily: cartpole-fl-ood\nobs x0: x in [-4.8, 4.8]\nobs x1: x_dot\n\
        obs x2: theta in [-0.42, 0.42]\nobs x3: theta_dot\n\
        a0 = tanh(1.5*x2 + 0.3*sin(x3) - 0.2*mul(x0, x1))\n";
    std::fs::write(dir.path().join("p.txt"), text).unwrap();
    let policy = Policy::parse(text).unwrap();

    let out = run_in(dir.path(), &["--policy", "p.txt"]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    assert!(
        out.stdout
            .contains("pub fn policy_f64(obs: &[f64; 4]) -> [f64; 1]")
    );
    assert!(out.stdout.contains("printed from p.txt as written"));

    let out = run_in(dir.path(), &["--policy", "p.txt", "-o", "p.json"]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    let json = std::fs::read_to_string(dir.path().join("p.json")).unwrap();
    assert_eq!(Policy::from_json(&json).unwrap(), policy);
    // And back from the JSON file, as the text format.
    let out = run_in(dir.path(), &["--policy", "p.json", "--format", "text"]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    assert_eq!(Policy::parse(&out.stdout).unwrap(), policy.canonical());

    let out = run_in(dir.path(), &["--policy", "p.txt", "--format", "latex"]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    assert!(out.stdout.contains("\\begin{equation}"), "{}", out.stdout);
}

#[test]
fn a_bad_policy_file_fails_with_its_place() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("bad.txt"),
        "version: 1\nobs x0:\na0 = tanh(x0 +)\n",
    )
    .unwrap();
    let out = run_in(dir.path(), &["--policy", "bad.txt", "-o", "p.rs"]);
    assert_fails(&out, 3, "bad.txt: line 3, column 15");
    assert!(!dir.path().join("p.rs").exists());
    let out = run_in(dir.path(), &["--policy", "missing.json"]);
    assert_fails(&out, 3, "missing.json");
    // The model's options make no sense without a model.
    let out = run_in(dir.path(), &["--policy", "bad.txt", "--tolerance", "1e-3"]);
    assert_fails(&out, 2, "cannot be used with");
}
