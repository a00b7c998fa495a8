//! `csp-results`: the results of CSP against PEARL's neural actor from run directories.
//! See `csp-results --help`; the design is in `src/lib.rs`.

use anyhow::{Context, Result, bail};
use clap::Parser;
use csp_results::curves::{self, FamilyCurves};
use csp_results::inference;
use csp_results::policies;
use csp_results::records;
use csp_results::runs::{self, Run};
use csp_results::summary::{self, RunSummary, SummaryOptions};
use csp_results::table;
use csp_train::config::TrainConfig;
use csp_train::run::metrics::Metrics;
use csp_train::support::fsutil::write_atomic;
use std::path::PathBuf;
use std::time::Instant;

const LONG_ABOUT: &str = "\
Builds the results table of CSP against PEARL's neural actor from run directories.

  cargo run --release -p csp-results --features mujoco -- runs/matrix --out results/

finds every run under RUNS (a directory holding config.toml; the matrix script lays them out
as RUNS/<family>/<policy>/seed<S>), and for each finished run reads or computes its summary
(RUN/summary.json): the evaluation protocol with the deployed policy on every test and train
task (csp-train's evaluation code; the same numbers as `csp-train evaluate --runs N`), a random
policy on the test tasks, for a contextual run the context ablation and the test tasks' cross
matrix (`csp-train evaluate --context-ablation`, `--cross-matrix`), and for CSP every test task
exported and verified as `csp-export --all-test-tasks --stats` does (exported files in
RUN/export/). A summary is recomputed only when the run has a newer checkpoint or other
options were asked for; one from before the cross matrix existed gets the matrix alone.

Writes into --out: table.md and table.csv (mean ± std over seeds per family), curves/*.png and
curves.png (test return against env steps, mean over seeds, min-max shaded), policies/
(one exported CSP policy per family, compiled into `cargo bench -p csp-results --bench inference`), and
runs/<family>/<setting>/<policy>/seed<S>/, a record of each tabulated run (its config.toml,
metrics.csv, summary.json and exports: everything above but the checkpoints). Records are read
like runs, so the table can be rebuilt once the run directories are gone, and new runs added to
it (a run supersedes the record of the same family, setting, actor and seed):

  cargo run --release -p csp-results -- results/runs --out results/ --cached-only
  cargo run --release -p csp-results --features mujoco -- results/runs runs/new --out results/

The table's inference columns come from OUT/inference.csv, which that benchmark writes: run the
benchmark after this command, then this command again to fold the timings in.

Runs of the MuJoCo families need a build with `--features mujoco` to be evaluated; their
summaries, once computed, are read by any build.";

/// Results table, learning curves and benchmark policies from run directories.
#[derive(Parser, Debug)]
#[command(name = "csp-results", version, long_about = LONG_ABOUT)]
struct Args {
    /// Directories of runs or run records (searched for directories holding config.toml),
    /// or single run directories
    #[arg(value_name = "RUNS", required = true, num_args = 1..)]
    runs: Vec<PathBuf>,

    /// Output directory for table.md, table.csv, curves/, curves.png, policies/ and runs/
    /// (the run records)
    #[arg(long, default_value = "results", value_name = "DIR")]
    out: PathBuf,

    /// Only compute (or refresh) the summaries of the runs under RUNS; write nothing else
    #[arg(long)]
    summary_only: bool,

    /// Never evaluate: use the summaries the run directories hold (a missing or outdated
    /// one is an error)
    #[arg(long, conflicts_with = "summary_only")]
    cached_only: bool,

    /// Also use runs that have not finished their configured iterations (at their newest
    /// checkpoint); by default they are listed and left out
    #[arg(long)]
    include_unfinished: bool,

    /// Evaluation runs per task
    #[arg(long, default_value_t = SummaryOptions::default().runs_per_task, value_name = "N")]
    runs_per_task: usize,

    /// Seed of the evaluation (as `csp-train evaluate --seed`)
    #[arg(long, default_value_t = SummaryOptions::default().eval_seed)]
    eval_seed: u64,

    /// Seed of the export's contexts and rollouts (as `csp-export --seed`)
    #[arg(long, default_value_t = SummaryOptions::default().export_seed)]
    export_seed: u64,

    /// Inference timings written by `cargo bench -p csp-results --bench inference` [default: OUT/inference.csv]
    #[arg(long, value_name = "CSV")]
    inference: Option<PathBuf>,
}

fn main() {
    // SAFETY: first thing in `main`, before any other thread exists.
    unsafe { csp_train::support::threads::set_thread_defaults() };
    let args = Args::parse();
    if let Err(e) = run(&args) {
        eprintln!("csp-results: error: {e:#}");
        std::process::exit(1);
    }
}

fn run(args: &Args) -> Result<()> {
    if args.runs_per_task == 0 {
        bail!("--runs-per-task: expected at least 1, got 0");
    }
    let opts = SummaryOptions {
        runs_per_task: args.runs_per_task,
        eval_seed: args.eval_seed,
        export_seed: args.export_seed,
    };
    let mut candidates: Vec<Run> = Vec::new();
    for root in &args.runs {
        let dirs = runs::discover(root)?;
        if dirs.is_empty() {
            bail!(
                "{}: no run directories (directories holding config.toml) found",
                root.display()
            );
        }
        for dir in &dirs {
            let run = Run::open(dir)?;
            let name = describe_run(&run);
            if run.checkpoint.is_none() {
                eprintln!("{name}: no checkpoint yet, left out");
                continue;
            }
            if !run.finished() && !args.include_unfinished {
                eprintln!(
                    "{name}: unfinished ({} of {} iterations), left out (--include-unfinished uses it)",
                    run.iteration, run.config.iterations
                );
                continue;
            }
            candidates.push(run);
        }
    }
    let mut summaries: Vec<(PathBuf, RunSummary)> = Vec::new();
    let mut metrics: Vec<(RunSummary, Metrics)> = Vec::new();
    let tabulated = runs::drop_superseded_records(candidates);
    let configs: Vec<(PathBuf, TrainConfig)> = tabulated
        .iter()
        .map(|r| (r.dir.clone(), r.config.clone()))
        .collect();
    // Before any evaluation: a mixed set is refused in a second, not after minutes.
    runs::check_comparable(&configs)?;
    for run in &tabulated {
        let dir = &run.dir;
        let started = Instant::now();
        let (s, computed) = summary::summary(run, &opts, args.cached_only)
            .with_context(|| format!("summarising {}", dir.display()))?;
        let how = if computed {
            format!("computed in {:.0} s", started.elapsed().as_secs_f64())
        } else {
            "cached".to_string()
        };
        eprintln!("{} [{how}]", summary::describe(&s));
        if !args.summary_only {
            let m = Metrics::load(&dir.join("metrics.csv"))?;
            metrics.push((s.clone(), m));
        }
        summaries.push((dir.clone(), s));
    }
    if args.summary_only {
        return Ok(());
    }
    if summaries.is_empty() {
        bail!(
            "no finished run to tabulate (see the lines above; --include-unfinished uses unfinished ones)"
        );
    }
    check_unique(&summaries)?;
    write_outputs(args, &summaries, &metrics)
}

/// `DIR (family actor seed S)`, or `... [record]` for a run record.
fn describe_run(run: &Run) -> String {
    format!(
        "{} ({} {} seed {}){}",
        run.dir.display(),
        run.family(),
        run.policy().name(),
        run.seed(),
        if run.record { " [record]" } else { "" }
    )
}

/// Two runs of the same family, setting, actor and seed would be averaged as two seeds.
fn check_unique(summaries: &[(PathBuf, RunSummary)]) -> Result<()> {
    for (i, (a_dir, a)) in summaries.iter().enumerate() {
        for (b_dir, b) in &summaries[i + 1..] {
            if (&a.family, a.setting, a.policy, a.seed) == (&b.family, b.setting, b.policy, b.seed)
            {
                bail!(
                    "{} and {} are both {} {} seed {}: keep one of them out of RUNS",
                    a_dir.display(),
                    b_dir.display(),
                    a.family,
                    a.policy.name(),
                    a.seed
                );
            }
        }
    }
    Ok(())
}

fn write_outputs(
    args: &Args,
    summaries: &[(PathBuf, RunSummary)],
    metrics: &[(RunSummary, Metrics)],
) -> Result<()> {
    let out = &args.out;
    let csv_path = args
        .inference
        .clone()
        .unwrap_or_else(|| out.join("inference.csv"));
    let timings = if csv_path.is_file() {
        let text = std::fs::read_to_string(&csv_path)
            .with_context(|| format!("reading {}", csv_path.display()))?;
        inference::parse_csv(&text, &csv_path.display().to_string())?
    } else {
        eprintln!(
            "{}: no inference timings yet (run `cargo bench -p csp-results --bench inference`, then this again)",
            csv_path.display()
        );
        Vec::new()
    };
    let only: Vec<RunSummary> = summaries.iter().map(|(_, s)| s.clone()).collect();
    let rows = table::rows(&only, &timings);

    let records = records::write(out, summaries)?;

    let choices = policies::choose(summaries);
    policies::write(&out.join("policies"), &choices)?;

    let curves: Vec<FamilyCurves> = rows
        .iter()
        .map(|r| FamilyCurves {
            family: r.family.clone(),
            setting: r.setting,
            bands: [
                csp_train::config::PolicyKind::Symbolic,
                csp_train::config::PolicyKind::Mlp,
            ]
            .into_iter()
            .map(|p| {
                let m: Vec<Metrics> = metrics
                    .iter()
                    .filter(|(s, _)| {
                        s.family == r.family && s.setting == r.setting && s.policy == p
                    })
                    .map(|(_, m)| m.clone())
                    .collect();
                (p, curves::band(&m))
            })
            .filter(|(_, b)| b.seeds > 0)
            .collect(),
        })
        .collect();
    let pngs = curves::write(&out.join("curves"), &out.join("curves.png"), &curves)?;

    let mut md = String::from(
        "<!-- Generated by `cargo run --release -p csp-results --features mujoco -- RUNS --out DIR`; do not edit. -->\n\n",
    );
    md.push_str(&table::markdown(&rows));
    md.push_str(&notes(summaries, &choices, &timings, &pngs));
    write_atomic(&out.join("table.md"), md.as_bytes())?;
    write_atomic(&out.join("table.csv"), table::csv(&rows).as_bytes())?;
    println!("{}", table::markdown(&rows));
    println!(
        "wrote {}, {}, {} plot(s) under {}, {} policy file pair(s) under {}",
        out.join("table.md").display(),
        out.join("table.csv").display(),
        pngs.len(),
        out.join("curves").display(),
        choices.len(),
        out.join("policies").display()
    );
    println!(
        "wrote {} run record(s) under {}",
        records.len(),
        out.join(records::RECORDS_DIR).display()
    );
    Ok(())
}

/// The notes under the tables: where every number comes from.
fn notes(
    summaries: &[(PathBuf, RunSummary)],
    choices: &[policies::Choice],
    timings: &[inference::Timing],
    pngs: &[String],
) -> String {
    let o = summaries
        .first()
        .map(|(_, s)| s.options)
        .unwrap_or_default();
    let mut s = format!(
        "\nReturns: the evaluation protocol (docs/method.md, \"Evaluation\") with the deployed policy, {} runs per task, \
         seed {} (`csp-train evaluate --run RUN --tasks test|train --runs {} --seed {}`), on all test \
         and all train tasks; per seed the mean over tasks, then mean ± sample std over seeds. \
         Random: a uniformly random policy on the test tasks. Paths and FLOPs: every test task exported \
         and verified as `csp-export --model RUN --all-test-tasks --stats --seed {}` does; selected \
         paths (p > 0.5) and FLOPs of the final formula per action dimension, averaged over tasks and \
         actions, then over seeds. PEARL FLOPs: its actor (n+{}) -> 300 -> 300 -> 300 -> 2A at 2 FLOPs \
         per multiply-add (csp-export's count).\n",
        o.runs_per_task,
        o.eval_seed,
        o.runs_per_task,
        o.eval_seed,
        o.export_seed,
        summaries.first().map_or(5, |(_, s)| s.latent_dim)
    );
    if timings.is_empty() {
        s.push_str(
            "\nInference: not measured yet (`cargo bench -p csp-results --bench inference`).\n",
        );
    } else {
        s.push_str(
            "\nInference: criterion's median time of one decision (one state in, every action \
             out) from `cargo bench -p csp-results --bench inference` (results/inference.csv), on one exported \
             policy per family:\n",
        );
        for c in choices {
            s.push_str(&format!(
                "- {}: {} test task {} ({} FLOPs per decision)\n",
                c.family,
                c.run.display(),
                c.test_task,
                c.flops
            ));
        }
    }
    if !pngs.is_empty() {
        s.push_str("\nLearning curves (in-training evaluation, `eval_runs` per task; mean over seeds, min-max shaded):\n\n");
        for p in pngs {
            s.push_str(&format!("![{p}](curves/{p})\n"));
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn the_command_line_parses_the_documented_form() {
        let a = Args::try_parse_from(["csp-results", "runs/matrix", "--out", "results/"]).unwrap();
        assert_eq!(a.runs, [Path::new("runs/matrix")]);
        assert_eq!(a.out, Path::new("results/"));
        assert_eq!(a.runs_per_task, 5);
        assert!(Args::try_parse_from(["csp-results"]).is_err());
        assert!(
            Args::try_parse_from(["csp-results", "r", "--summary-only", "--cached-only"]).is_err()
        );
    }
}
