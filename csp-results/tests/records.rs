//! `csp-results` keeps a record of every run it tabulates, and the table rebuilt from the
//! records alone (the run directory deleted) is the same table.

use csp_results::summary::RunSummary;
use csp_train::config::{Setting, family_defaults};
use csp_train::run::trainer::Trainer;
use std::path::Path;
use std::process::Command;

fn csp_results(args: &[&Path]) -> std::process::Output {
    let out = Command::new(env!("CARGO_BIN_EXE_csp-results"))
        .args(args)
        .output()
        .expect("running csp-results");
    assert!(
        out.status.success(),
        "csp-results {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn the_table_is_rebuilt_from_the_run_records_once_the_run_is_gone() {
    let dir = tempfile::tempdir().unwrap();
    let runs = dir.path().join("runs");
    let run = runs.join("cartpole-fl-ood/symbolic/seed0");
    let config = family_defaults("cartpole-fl-ood", Setting::Cpu)
        .unwrap()
        .sparse_for_tests();
    let mut trainer = Trainer::create(config, &run).unwrap();
    (trainer.progress, trainer.verbose) = (false, false);
    trainer.run().unwrap();

    let first = dir.path().join("first");
    let p = |s: &str| dir.path().join(s);
    // One evaluation run per task keeps the test to seconds.
    let fast = ["--runs-per-task", "1"].map(Path::new);
    let args: Vec<&Path> = [runs.as_path(), Path::new("--out"), first.as_path()]
        .into_iter()
        .chain(fast)
        .collect();
    csp_results(&args);
    let record = first.join("runs/cartpole-fl-ood/cpu/symbolic/seed0");
    for f in ["config.toml", "metrics.csv", "summary.json"] {
        assert_eq!(read(&record.join(f)), read(&run.join(f)), "{f}");
    }
    assert!(!record.join("checkpoints").exists());
    let exports = std::fs::read_dir(record.join("export")).unwrap().count();
    assert!(exports > 0, "the record keeps the exported policies");

    // The summary holds the cross matrix of the test tasks, and the table its own gain.
    let summary = RunSummary::load(&run.join("summary.json")).unwrap();
    let cross = summary
        .cross
        .clone()
        .expect("a contextual run's cross matrix");
    let n = summary.test.per_task.len();
    assert_eq!(cross.returns.len(), n);
    assert!(cross.returns.iter().all(|row| row.len() == n));
    let table = read(&first.join("table.md"));
    assert!(table.contains("| own gain |"), "{table}");
    let csv = read(&first.join("table.csv"));
    let (header, row) = csv.split_once('\n').unwrap();
    let col = header.split(',').position(|c| c == "csp_own_gain").unwrap();
    let cell: f64 = row.split(',').nth(col).unwrap().parse().unwrap();
    assert_eq!(cell, cross.own_gain_mean.mean);

    // A summary made before the cross matrix existed gets the matrix alone, the same one:
    // the rest is kept as it was (a marked field stays marked), not recomputed.
    let marked = RunSummary {
        random_test_return: -1234.5,
        ..summary.clone()
    };
    let without = RunSummary {
        cross: None,
        ..marked.clone()
    };
    without.save(&run.join("summary.json")).unwrap();
    // Asked for cached summaries only, it is taken as it is.
    let cached: Vec<&Path> = args
        .iter()
        .copied()
        .chain([Path::new("--cached-only")])
        .collect();
    csp_results(&cached);
    assert_eq!(
        RunSummary::load(&run.join("summary.json")).unwrap(),
        without
    );
    csp_results(&args);
    assert_eq!(RunSummary::load(&run.join("summary.json")).unwrap(), marked);

    // The run is gone: the records alone give the same table, curves and policies.
    std::fs::remove_dir_all(&runs).unwrap();
    let second = p("second");
    let records = first.join("runs");
    let args: Vec<&Path> = [
        records.as_path(),
        Path::new("--out"),
        second.as_path(),
        Path::new("--cached-only"),
    ]
    .into_iter()
    .chain(fast)
    .collect();
    csp_results(&args);
    assert_eq!(
        read(&second.join("table.csv")),
        read(&first.join("table.csv"))
    );
    let policy = "policies/cartpole-fl-ood.json";
    assert_eq!(read(&second.join(policy)), read(&first.join(policy)));
    assert!(second.join("curves/cartpole-fl-ood-cpu.png").is_file());

    // A record cannot be evaluated again under other options: the error says so.
    let out = Command::new(env!("CARGO_BIN_EXE_csp-results"))
        .args([records.as_path(), Path::new("--out"), p("third").as_path()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cannot be evaluated again"), "{err}");
}
