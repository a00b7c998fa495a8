//! `csp-quickstart`: the whole method on cart-pole in one command, through the libraries.
//!
//! Train (csp-train's `Trainer`, the CPU setting, its progress bar) -> evaluate the deployed
//! policy on the out-of-distribution test tasks (csp-train's `evaluate_tasks`; docs/method.md, "Evaluation")
//! -> export every test task (csp-export's pipeline with its verification, via
//! `csp_export::tasks`) -> run each exported formula through csp-runtime -> print.

use anyhow::{Context, Result, bail};
use clap::Parser;
use csp::closed_loop;
use csp_export::tasks::{self, TaskExport};
use csp_runtime::Policy;
use csp_train::checkpoint::BestModel;
use csp_train::config::{ConfigOverrides, PolicyKind, Setting, TrainConfig};
use csp_train::inference::model::CspModel;
use csp_train::rollout::evaluate::evaluate_tasks;
use csp_train::run::trainer::{RunSummary, Trainer, cpu_config};
use rand::SeedableRng;
use std::path::{Path, PathBuf};

/// The task family of the quick start.
const FAMILY: &str = "cartpole-fl-ood";

/// Seed of the final evaluation: `csp-train evaluate`'s default, so `csp-train evaluate --run
/// DIR --runs N` prints the same numbers.
const EVAL_SEED: u64 = 12345;

const LONG_ABOUT: &str = "\
Trains CSP on Cartpole-fl-ood and shows the formulas it found, one per test task.

  cargo run --release --bin csp-quickstart

1. trains a contextual symbolic policy with csp-train's CPU setting for this family (seed 0;
   its progress bar shows the gradient steps), into --out (default runs/quickstart): checkpoints,
   metrics.csv and plots, as `csp-train --env cartpole-fl-ood --out DIR` writes them;
2. evaluates the deployed policy (mask p > 0.5, mean action) on the 10 out-of-distribution test
   tasks with the evaluation protocol: two trajectories with z from the prior, then one
   with the posterior mean, whose return is the score (averaged over --eval-runs runs; the same
   numbers as `csp-train evaluate --run DIR --runs N`);
3. exports every test task's policy with csp-export (pruned, simplified, verified against the
   trained network) into DIR/policies/test-task-KK.{ctx.json,json,rs,txt,tex};
4. runs each exported JSON policy through csp-runtime in its task (--formula-episodes
   episodes) and prints every formula with its task, returns and size, then a summary.

Re-running on the same --out reuses the trained model (steps 2-4 take seconds); a run that was
stopped or killed continues from its last checkpoint; --iterations N extends a finished run.
A directory holding another kind of run is refused.";

/// Trains CSP on Cartpole-fl-ood, evaluates, exports and prints the formulas.
#[derive(Parser, Debug)]
#[command(name = "csp-quickstart", version, long_about = LONG_ABOUT)]
struct Args {
    /// Run directory: created, or continued or reused when it holds a quick-start run
    #[arg(long, default_value = "runs/quickstart", value_name = "DIR")]
    out: PathBuf,
    /// Seed of the run (task sets, initial weights, data, noise)
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Training iterations in total [default: the CPU setting's]; fewer for a quick look, more
    /// to extend a finished run
    #[arg(long, value_name = "N")]
    iterations: Option<usize>,
    /// Evaluation runs per test task (the protocol's score averages them)
    #[arg(long, default_value_t = 5, value_name = "N")]
    eval_runs: usize,
    /// Episodes of each exported formula run through csp-runtime
    #[arg(long, default_value_t = 5, value_name = "N")]
    formula_episodes: usize,
    /// No progress bar or per-iteration lines
    #[arg(long)]
    quiet: bool,
}

fn main() {
    // SAFETY: first thing in `main`, before any other thread exists.
    unsafe { csp_train::support::threads::set_thread_defaults() };
    let args = Args::parse();
    if let Err(e) = run(&args) {
        eprintln!(
            "csp-quickstart: error: {}",
            format!("{e:#}").replace('\n', " ")
        );
        std::process::exit(1);
    }
}

fn run(args: &Args) -> Result<()> {
    if args.eval_runs == 0 || args.formula_episodes == 0 {
        bail!("--eval-runs and --formula-episodes must be at least 1");
    }
    let mut trainer = open_run(args)?;
    trainer.progress = !args.quiet;
    trainer.verbose = !args.quiet;
    let training = trainer.run()?;
    drop(trainer);

    let dev = candle_core::Device::Cpu;
    let model = CspModel::load(&args.out, &dev)?;
    let family = csp_envs::family(FAMILY)?;
    let tasks = model.test_tasks();
    eprintln!(
        "evaluating {} test tasks x {} runs, exporting their policies ...",
        tasks.len(),
        args.eval_runs
    );
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(EVAL_SEED);
    let protocol = evaluate_tasks(
        &model.protocol(family.as_ref(), args.eval_runs),
        &tasks,
        &mut rng,
    )?;

    let policies = args.out.join("policies");
    let mut exports = Vec::new();
    let mut refused = Vec::new();
    for k in 0..tasks.len() {
        let exported = tasks::test_task_context(&model, k, 0, "..")
            .and_then(|ctx| tasks::export_from_context(&model, k, ctx));
        match exported {
            Ok(e) => exports.push(e),
            Err(e) => refused.push((k, format!("{e:#}"))),
        }
    }
    tasks::write_files(&policies, &exports)?;
    let mut formula_returns = Vec::with_capacity(exports.len());
    for e in &exports {
        // The file a controller would load, read back from disk.
        let path = policies.join(format!("{}.json", tasks::file_stem(e.index)));
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let policy = Policy::from_json(&text).with_context(|| format!("{}", path.display()))?;
        formula_returns.push(closed_loop::mean_return(
            &policy,
            family.as_ref(),
            &e.task,
            args.formula_episodes,
            0,
        )?);
    }

    let report = Report {
        args,
        model: &model,
        training: &training,
        exports: &exports,
        refused: &refused,
        protocol_returns: &protocol.per_task,
        protocol_mean: protocol.mean_return,
        formula_returns: &formula_returns,
        policies: &policies,
    };
    report.print();
    let json = report.json();
    csp_train::support::fsutil::write_atomic(
        &args.out.join("quickstart.json"),
        serde_json::to_string_pretty(&json)?.as_bytes(),
    )?;
    if !refused.is_empty() {
        bail!(
            "{} of {} test tasks could not be exported (above); a model trained for only a few \
             iterations still selects almost every path: train longer (--iterations)",
            refused.len(),
            tasks.len()
        );
    }
    Ok(())
}

/// A new run in `args.out`, or the quick-start run already there (to continue or reuse).
fn open_run(args: &Args) -> Result<Trainer> {
    let config_path = args.out.join("config.toml");
    if !config_path.exists() {
        let mut cfg = cpu_config(FAMILY)?;
        cfg.seed = args.seed;
        if let Some(n) = args.iterations {
            cfg.iterations = n;
        }
        eprintln!(
            "training CSP on {FAMILY} (CPU setting, seed {}, {} iterations x {} gradient steps) \
             into {}",
            cfg.seed,
            cfg.iterations,
            cfg.train_steps_per_iteration,
            args.out.display()
        );
        return Trainer::create(cfg, &args.out);
    }
    let saved = TrainConfig::load(&config_path)?;
    check_quickstart_run(&saved, args.seed, &args.out)?;
    let overrides = ConfigOverrides {
        iterations: args.iterations,
        ..ConfigOverrides::default()
    };
    let trainer = Trainer::resume(&args.out, &overrides)?;
    let (done, total) = (trainer.iteration(), trainer.cfg.iterations);
    if done >= total {
        eprintln!(
            "{}: already trained ({done} iterations); reusing the model",
            args.out.display()
        );
    } else {
        eprintln!(
            "{}: continuing at iteration {done} of {total}",
            args.out.display()
        );
    }
    Ok(trainer)
}

/// Refuses a run directory that holds anything but a quick-start run with this seed.
fn check_quickstart_run(saved: &TrainConfig, seed: u64, out: &Path) -> Result<()> {
    let what = |c: &TrainConfig| {
        format!(
            "{} ({:?} setting, {:?} policy{}, seed {})",
            c.env,
            c.setting,
            c.policy,
            if c.single_task { ", single task" } else { "" },
            c.seed
        )
    };
    let ours = saved.env == FAMILY
        && saved.setting == Setting::Cpu
        && saved.policy == PolicyKind::Symbolic
        && !saved.single_task;
    if !ours || saved.seed != seed {
        bail!(
            "{} holds a run of {}, not a quick-start run ({FAMILY}, CPU setting, symbolic, seed \
             {seed}); choose another --out",
            out.display(),
            what(saved)
        );
    }
    Ok(())
}

/// Everything the quick start prints.
struct Report<'a> {
    args: &'a Args,
    model: &'a CspModel,
    training: &'a RunSummary,
    exports: &'a [TaskExport],
    /// Test tasks whose export was refused, with the reason.
    refused: &'a [(usize, String)],
    protocol_returns: &'a [f64],
    protocol_mean: f64,
    formula_returns: &'a [f64],
    policies: &'a Path,
}

impl Report<'_> {
    fn task_params(e: &TaskExport) -> String {
        e.task
            .0
            .iter()
            .map(|(k, v)| match v.as_f64() {
                Some(x) => format!("{k} {x:.3}"),
                None => format!("{k} {v}"),
            })
            .collect::<Vec<_>>()
            .join(", ")
    }

    fn print(&self) {
        let n_paths = self.model.arch().n_weights();
        println!();
        for (i, e) in self.exports.iter().enumerate() {
            let kept: usize = e.readable.actions.iter().map(|a| a.kept).sum();
            let ops: usize = e.readable.actions.iter().map(|a| a.ops.flops()).sum();
            println!(
                "{} ({}): test return {:.1} (protocol, {} runs), {:.1} (exported formula in \
                 csp-runtime, {} episodes); {kept} of {n_paths} paths, {ops} operations",
                tasks::label(e.index),
                Self::task_params(e),
                self.protocol_returns[e.index],
                self.args.eval_runs,
                self.formula_returns[i],
                self.args.formula_episodes,
            );
            for line in e.formula_lines() {
                println!("    {line}");
            }
        }
        for (k, why) in self.refused {
            println!(
                "{}: test return {:.1} (protocol, {} runs); not exported: {why}",
                tasks::label(*k),
                self.protocol_returns[*k],
                self.args.eval_runs
            );
        }
        let ops: Vec<usize> = self
            .exports
            .iter()
            .map(|e| e.readable.actions.iter().map(|a| a.ops.flops()).sum())
            .collect();
        let n = self.exports.len().max(1) as f64;
        let formula_mean = self.formula_returns.iter().sum::<f64>() / n;
        println!();
        println!(
            "{}",
            model_line(
                self.model.iteration(),
                self.training.iterations,
                self.training.best.as_ref(),
                self.model.config().schedule_iterations
            )
        );
        println!(
            "mean test return: {:.2} (evaluation protocol, {} test tasks x {} runs; \
             `csp-train evaluate --run {} --runs {}` gives the same)",
            self.protocol_mean,
            self.protocol_returns.len(),
            self.args.eval_runs,
            self.args.out.display(),
            self.args.eval_runs
        );
        let exported: Vec<usize> = self.exports.iter().map(|e| e.index).collect();
        let selected = self.training.best.is_some();
        println!(
            "{}",
            export_line(
                self.protocol_returns.len(),
                &exported,
                self.refused,
                selected
            )
        );
        if self.exports.is_empty() {
            println!(
                "run: {} (checkpoints, metrics.csv, plots, quickstart.json); no policy files written",
                self.args.out.display()
            );
            return;
        }
        println!(
            "mean return of the exported formulas through csp-runtime: {formula_mean:.2} ({} \
             exported tasks x {} episodes)",
            self.exports.len(),
            self.args.formula_episodes
        );
        println!(
            "operations per formula: mean {:.1}, min {}, max {} (tanh included)",
            ops.iter().sum::<usize>() as f64 / n,
            ops.iter().min().copied().unwrap_or(0),
            ops.iter().max().copied().unwrap_or(0)
        );
        println!(
            "training: {} iterations, {} env steps, {} gradient steps, {:.0} s",
            self.training.iterations,
            self.training.env_steps,
            self.training.grad_steps,
            self.training.wall_s
        );
        println!(
            "run: {} (checkpoints, metrics.csv, plots, quickstart.json)",
            self.args.out.display()
        );
        let which = if self.refused.is_empty() {
            "KK".to_string()
        } else {
            let ks: Vec<String> = exported.iter().map(|k| format!("{k:02}")).collect();
            format!("{{{}}}", ks.join(","))
        };
        println!(
            "policies: {}/test-task-{which}.{{ctx.json,json,rs,txt,tex}}",
            self.policies.display()
        );
        if let Some(e) = self.exports.first() {
            println!(
                "next: cargo run --release --example controller_json -- --policy {}/{}.json",
                self.policies.display(),
                tasks::file_stem(e.index)
            );
        }
    }

    fn json(&self) -> serde_json::Value {
        let tasks: Vec<serde_json::Value> = self
            .exports
            .iter()
            .enumerate()
            .map(|(i, e)| {
                serde_json::json!({
                    "index": e.index,
                    "task": e.task,
                    "protocol_return": self.protocol_returns[e.index],
                    "formula_return": self.formula_returns[i],
                    "kept_paths": e.readable.actions.iter().map(|a| a.kept).sum::<usize>(),
                    "operations": e.readable.actions.iter().map(|a| a.ops.flops()).sum::<usize>(),
                    "formulas": e.formula_lines(),
                })
            })
            .collect();
        serde_json::json!({
            "family": FAMILY,
            "checkpoint_iteration": self.model.iteration(),
            "selected_model": self.training.best.is_some(),
            "eval_runs": self.args.eval_runs,
            "eval_seed": EVAL_SEED,
            "formula_episodes": self.args.formula_episodes,
            "mean_test_return": self.protocol_mean,
            "training_wall_s": self.training.wall_s,
            "tasks": tasks,
            "not_exported": self.refused.iter().map(|(k, why)| serde_json::json!({"index": k, "reason": why})).collect::<Vec<_>>(),
        })
    }
}

/// Which model the results are of: the run's selected one (and why it was selected), or its
/// newest checkpoint when none was selected yet, and why not. The iteration matters: the model
/// selected is often not the last one (csp-train's README, "Model selection").
fn model_line(
    iteration: usize,
    trained: usize,
    best: Option<&BestModel>,
    schedule_iterations: usize,
) -> String {
    match best {
        Some(b) => format!(
            "model: the run's selected model, after iteration {iteration} of {trained} (best \
             deployed return on the train tasks: {:.2}; test {:.2} at that evaluation)",
            b.train_return, b.test_return
        ),
        None => format!(
            "model: the newest checkpoint, after iteration {iteration} of {trained}; no model was \
             selected, because only models trained past the schedules' {schedule_iterations} \
             iterations (at the final sparsity) are eligible"
        ),
    }
}

/// What was exported, said plainly: all test tasks, some (which were refused), or none, with
/// the likely cause when the model is from before the end of the schedules (`selected` false):
/// such a selector keeps almost every path, and the formula is refused as too large or does
/// not verify. Each refusal's own reason is printed on its task's line above.
fn export_line(
    n_tasks: usize,
    exported: &[usize],
    refused: &[(usize, String)],
    selected: bool,
) -> String {
    let cause = if selected {
        "the reason of each is on its line above"
    } else {
        "the reason of each is on its line above; the model is from before the schedules' end, \
         where the selector still keeps almost every path: train longer (--iterations)"
    };
    let list = |ks: &[usize]| {
        ks.iter()
            .map(usize::to_string)
            .collect::<Vec<_>>()
            .join(", ")
    };
    let refused_ks: Vec<usize> = refused.iter().map(|(k, _)| *k).collect();
    if refused.is_empty() {
        format!("exported: all {n_tasks} test tasks")
    } else if exported.is_empty() {
        format!(
            "exported: nothing; the export of every one of the {n_tasks} test tasks was refused ({cause})"
        )
    } else {
        format!(
            "exported: {} of {n_tasks} test tasks; refused: test task{} {} ({cause})",
            exported.len(),
            if refused.len() == 1 { "" } else { "s" },
            list(&refused_ks)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_summary_says_plainly_what_was_exported_and_why_not() {
        let why = |k| (k, "refused".to_string());
        assert_eq!(
            export_line(3, &[0, 1, 2], &[], true),
            "exported: all 3 test tasks"
        );
        let none = export_line(2, &[], &[why(0), why(1)], false);
        assert!(
            none.starts_with(
                "exported: nothing; the export of every one of the 2 test tasks was refused"
            ),
            "{none}"
        );
        assert!(none.contains("train longer (--iterations)"), "{none}");
        let some = export_line(4, &[0, 2], &[why(1), why(3)], true);
        assert!(
            some.starts_with("exported: 2 of 4 test tasks; refused: test tasks 1, 3 ("),
            "{some}"
        );
        assert!(!some.contains("train longer"), "{some}");
        assert!(export_line(2, &[1], &[why(0)], true).contains("refused: test task 0 ("));
    }

    #[test]
    fn the_summary_names_the_iteration_of_the_model() {
        let best = BestModel {
            iteration: 38,
            train_return: 200.0,
            test_return: 199.5,
        };
        let line = model_line(38, 40, Some(&best), 30);
        assert!(
            line.starts_with("model: the run's selected model, after iteration 38 of 40"),
            "{line}"
        );
        assert!(line.contains("200.00") && line.contains("199.50"), "{line}");
        let line = model_line(2, 2, None, 30);
        assert!(
            line.starts_with(
                "model: the newest checkpoint, after iteration 2 of 2; no model was selected"
            ),
            "{line}"
        );
        assert!(line.contains("30 iterations"), "{line}");
    }
}
