//! The formulas of a model's test tasks side by side: how the closed-form policy changes with
//! the task.
//!
//! ```text
//! cargo run --release --example formulas_by_task                      # the shipped model
//! cargo run --release --example formulas_by_task -- --run runs/quickstart
//! ```
//!
//! Each test task is exported through csp-export's library (pruning, simplification and the
//! verification against the trained network, exactly as `csp-export --task` does), from the
//! shipped contexts for the shipped model, or from freshly collected contexts for `--run`.
//! The tasks are sorted by their parameters (for cart-pole: force magnitude, then pole
//! length). First every task's formula; then, per action, a table of the coefficient each
//! observation has in the outer linear combination, with the number of nonlinear terms: the
//! columns show which gains grow or shrink with the force and the length.

use anyhow::{Context, Result};
use clap::Parser;
use csp_export::tasks::{self, TaskExport};
use csp_runtime::Expr;
use csp_train::inference::model::CspModel;
use std::path::PathBuf;

/// Prints the exported formulas of every test task of a model, side by side.
#[derive(Parser, Debug)]
struct Args {
    /// Run directory (its selected model) or model file [default: the shipped cart-pole model]
    #[arg(long)]
    run: Option<PathBuf>,
    /// Seed of the contexts collected for `--run` (test task k uses seed + k)
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let mut exports = match &args.run {
        None => {
            let model = csp::shipped::load_model()?;
            csp::shipped::export_from_shipped_contexts(&model)?
        }
        Some(run) => {
            let model = CspModel::load(run, &candle_core::Device::Cpu)
                .with_context(|| format!("loading {}", run.display()))?;
            tasks::export_test_tasks(&model, args.seed, &run.display().to_string())?
        }
    };
    exports.sort_by(|a, b| {
        params(a)
            .partial_cmp(&params(b))
            .expect("finite task parameters")
    });

    for e in &exports {
        println!("{}: {}", tasks::label(e.index), task_text(e));
        for line in e.formula_lines() {
            println!("    {line}");
        }
    }
    let policy = &exports
        .first()
        .context("the model has no test tasks")?
        .readable
        .policy;
    for a in 0..policy.action_dim() {
        println!();
        println!("action {a}: coefficients of the outer linear combination");
        let names = &policy.meta.obs_names;
        let mut header = format!("{:<12} {:>30}", "task", "parameters");
        for n in names
            .iter()
            .map(String::as_str)
            .chain(["bias", "nonlinear terms"])
        {
            header += &format!(" {n:>10}");
        }
        println!("{header}");
        for e in &exports {
            let (gains, bias, nonlinear) = outer_terms(&e.readable.policy.actions[a], names.len());
            let mut row = format!("{:<12} {:>30}", format!("task {}", e.index), task_text(e));
            for g in gains {
                row += &format!(" {:>10}", g.map_or("-".into(), |g| format!("{g:.3}")));
            }
            row += &format!(" {bias:>10.3} {nonlinear:>10}");
            println!("{row}");
        }
    }
    Ok(())
}

/// The task's parameters in the family's order (for sorting).
fn params(e: &TaskExport) -> Vec<f64> {
    e.task.0.values().filter_map(|v| v.as_f64()).collect()
}

/// `force_mag 5.21, length 0.297`.
fn task_text(e: &TaskExport) -> String {
    e.task
        .0
        .iter()
        .map(|(k, v)| format!("{k} {:.3}", v.as_f64().unwrap_or(f64::NAN)))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The coefficient of each plain observation in the outer linear combination of `f` (`None`
/// when it does not appear there), the bias, and the number of other (nonlinear) terms.
fn outer_terms(f: &Expr, obs_dim: usize) -> (Vec<Option<f64>>, f64, usize) {
    let mut gains = vec![None; obs_dim];
    match f {
        Expr::Linear { terms, bias } => {
            let mut nonlinear = 0;
            for (w, e) in terms {
                match e {
                    Expr::Var(i) => *gains[*i].get_or_insert(0.0) += w,
                    _ => nonlinear += 1,
                }
            }
            (gains, *bias, nonlinear)
        }
        Expr::Var(i) => {
            gains[*i] = Some(1.0);
            (gains, 0.0, 0)
        }
        Expr::Const(c) => (gains, *c, 0),
        _ => (gains, 0.0, 1),
    }
}
