//! One run's numbers for the table, computed once per checkpoint and kept in the run
//! directory (`summary.json`, exported formulas under `export/`).
//!
//! * **Returns**: the evaluation protocol (docs/method.md, "Evaluation") with the deployed policy (CSP: the
//!   formula with mask `p > 0.5` and the mean action; PEARL: the mean action), csp-train's own
//!   [`evaluate_tasks`], on every test task and every train task, `runs_per_task` times each.
//!   Each task set gets its own generator seeded with `eval_seed`, so the numbers are exactly
//!   what `csp-train evaluate --run RUN --tasks test|train --runs N --seed S` prints. A
//!   uniformly random policy on the test tasks is the floor to compare with.
//! * **Formulas** (CSP only): every test task exported as `csp-export --model RUN
//!   --all-test-tasks --stats --seed S` does (context from the protocol's prior trajectories,
//!   pruning, simplification, verification against the network), with the statistics it
//!   prints: selected paths (`p > 0.5`), kept paths and FLOPs of the final formula per action.
//!   A refused export is recorded with its reason, not hidden. The verified JSON of each task
//!   is written to `export/task-NN.json` (any other format is printed from it on demand:
//!   `csp-export --policy export/task-NN.json -o task-NN.rs`).
//!
//! * **Context** (every contextual run): the context ablation on the test tasks (own,
//!   farthest train task's, shuffled and prior z), with its path sets, coefficient spread and
//!   linear probe: exactly what `csp-train evaluate --run RUN --context-ablation --runs N
//!   --seed S` prints; and the cross matrix on the test tasks (every test task with every
//!   test task's z, `csp-train evaluate --run RUN --cross-matrix --runs N --seed S`), whose
//!   own gain is what a task's own z is worth to it beyond its difficulty and its formula's
//!   quality.
//!
//! A summary is current when it names the run's newest checkpoint and was made with the same
//! options; otherwise it is recomputed.

use crate::runs::Run;
use anyhow::{Context, Result, bail};
use candle_core::Device;
use csp_export::context::test_task_inputs;
use csp_export::export::{ExportOptions, export_task};
use csp_export::print::rust::RustOptions;
use csp_export::print::{self, Format};
use csp_export::stats::pearl_actor_flops;
use csp_train::config::{PolicyKind, Setting};
use csp_train::inference::ablation::{ContextAblation, context_ablation};
use csp_train::inference::cross::{CrossMatrix, cross_matrix};
use csp_train::inference::model::{CspModel, TrainedPolicy};
use csp_train::rollout::evaluate::{evaluate_tasks, random_policy_return};
use csp_train::run::metrics::Metrics;
use csp_train::support::fsutil::write_atomic;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// File name of a run's summary.
pub const SUMMARY_FILE: &str = "summary.json";
/// Directory of a run's exported test-task policies.
pub const EXPORT_DIR: &str = "export";
/// `format` field of summary files.
pub const SUMMARY_FORMAT: &str = "csp-results-summary";
/// Version of the summary layout; older summaries are recomputed.
pub const SUMMARY_VERSION: u32 = 2;

/// How a summary is computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SummaryOptions {
    /// Evaluation runs per task.
    pub runs_per_task: usize,
    /// Seed of the evaluation's generator (`csp-train evaluate --seed`).
    pub eval_seed: u64,
    /// Seed of the export's context collection and rollouts (`csp-export --seed`).
    pub export_seed: u64,
}

impl Default for SummaryOptions {
    fn default() -> Self {
        Self {
            runs_per_task: 5,
            eval_seed: 12345,
            export_seed: 0,
        }
    }
}

/// The protocol's result on one task set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SetResult {
    /// Mean over tasks (and runs) of the posterior trajectory's return.
    pub mean_return: f64,
    pub per_task: Vec<f64>,
    /// Mean kept paths of the deployed masks, summed over actions (0 for PEARL).
    pub mean_kept_paths: f64,
}

/// One exported test task.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskExport {
    /// Index among the run's test tasks.
    pub task: usize,
    /// The task's parameters.
    pub params: serde_json::Value,
    /// Per action: selected paths (`p > 0.5`); empty when the export was refused.
    pub selected: Vec<usize>,
    /// Per action: paths left in the formula.
    pub kept: Vec<usize>,
    /// Per action: FLOPs of the final formula, tanh included (csp-export's count).
    pub flops: Vec<usize>,
    /// Why the export was refused, if it was.
    pub error: Option<String>,
}

impl TaskExport {
    pub fn ok(&self) -> bool {
        self.error.is_none()
    }

    /// FLOPs of all actions together (one decision).
    pub fn total_flops(&self) -> usize {
        self.flops.iter().sum()
    }
}

/// A run's numbers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSummary {
    pub format: String,
    pub version: u32,
    pub options: SummaryOptions,
    pub family: String,
    pub policy: PolicyKind,
    pub setting: Setting,
    pub seed: u64,
    /// The run's newest checkpoint (`ckpt-000060`): what makes this summary current.
    pub checkpoint: String,
    /// Iterations the run has completed (its newest checkpoint's).
    pub trained_iterations: usize,
    /// The iteration of the model evaluated: the run's selected model (csp-train's
    /// `checkpoints/BEST`, best deployed return on train tasks), or its newest checkpoint.
    pub iteration: usize,
    /// Iterations the run was configured for.
    pub iterations: usize,
    /// Environment steps and wall-clock seconds of the whole training run (up to its newest
    /// checkpoint).
    pub env_steps: f64,
    pub wall_s: f64,
    pub obs_dim: usize,
    pub action_dim: usize,
    pub latent_dim: usize,
    pub test: SetResult,
    pub train: SetResult,
    /// A uniformly random policy on the test tasks.
    pub random_test_return: f64,
    /// Every test task's export (CSP only; empty for PEARL).
    pub exports: Vec<TaskExport>,
    /// FLOPs of one forward pass of PEARL's actor at this family's sizes (csp-export's count).
    pub pearl_actor_flops: usize,
    /// The context ablation on the test tasks (`csp-train evaluate --context-ablation`);
    /// absent in records summarised before it existed.
    #[serde(default)]
    pub context: Option<ContextAblation>,
    /// The cross matrix on the test tasks (`csp-train evaluate --cross-matrix`); absent in
    /// records summarised before it existed.
    #[serde(default)]
    pub cross: Option<CrossMatrix>,
}

impl RunSummary {
    /// Whether this summary describes `run`'s newest checkpoint under the setting its
    /// configuration is, made with `opts`.
    pub fn is_current(&self, run: &Run, opts: &SummaryOptions) -> bool {
        self.format == SUMMARY_FORMAT
            && self.version == SUMMARY_VERSION
            && self.options == *opts
            && run.checkpoint.as_deref() == Some(self.checkpoint.as_str())
            && self.setting == run.config.setting
    }

    pub fn finished(&self) -> bool {
        self.trained_iterations >= self.iterations
    }

    /// The exports that passed verification.
    pub fn exported(&self) -> impl Iterator<Item = &TaskExport> {
        self.exports.iter().filter(|e| e.ok())
    }

    /// Reads a summary file; errors name the file.
    pub fn load(path: &Path) -> Result<RunSummary> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("{}", path.display()))
    }

    pub fn save(&self, path: &Path) -> Result<()> {
        write_atomic(path, serde_json::to_string_pretty(self)?.as_bytes())
    }
}

/// Path of the exported policy of test task `task` in `run_dir`, with extension `ext`.
pub fn export_path(run_dir: &Path, task: usize, ext: &str) -> PathBuf {
    run_dir
        .join(EXPORT_DIR)
        .join(format!("task-{task:02}.{ext}"))
}

/// The run's summary: the current one from its directory, or a new one computed and saved
/// (unless `cached_only`, which makes a missing or stale summary an error).
pub fn summary(run: &Run, opts: &SummaryOptions, cached_only: bool) -> Result<(RunSummary, bool)> {
    let path = run.dir.join(SUMMARY_FILE);
    if run.record {
        let s = RunSummary::load(&path)?;
        if !s.is_current(run, opts) {
            bail!(
                "{}: this run record (no checkpoints) holds a summary of format {} version {} made \
                 with {:?}, and {SUMMARY_FORMAT} version {SUMMARY_VERSION} with {:?} was asked for; \
                 a record cannot be evaluated again: ask for its options, or summarise the run \
                 directory it came from",
                run.dir.display(),
                s.format,
                s.version,
                s.options,
                opts
            );
        }
        return Ok((s, false));
    }
    if path.is_file() {
        let old = RunSummary::load(&path);
        // A run directory's summary from before the context ablation is recomputed to add it;
        // one from before the cross matrix gets the matrix alone, unless only cached summaries
        // are asked for (a record's cannot be: it has no model).
        if let Ok(s) = old
            && s.is_current(run, opts)
        {
            if s.latent_dim == 0 || s.context.is_some() && (s.cross.is_some() || cached_only) {
                return Ok((s, false));
            }
            if s.context.is_some() {
                let p = TrainedPolicy::load(&run.dir, &Device::Cpu)?;
                let s = RunSummary {
                    cross: Some(test_cross_matrix(&p, opts)?),
                    ..s
                };
                s.save(&path)?;
                return Ok((s, true));
            }
        }
    }
    if cached_only {
        bail!(
            "{}: no current summary (run `csp-results {} --summary-only` first)",
            run.dir.display(),
            run.dir.display()
        );
    }
    let s = compute(run, opts)?;
    s.save(&path)?;
    Ok((s, true))
}

/// The cross matrix of `p`'s test tasks, seeded like `csp-train evaluate --cross-matrix --seed
/// S`: the same figures.
fn test_cross_matrix(p: &TrainedPolicy, opts: &SummaryOptions) -> Result<CrossMatrix> {
    let family = csp_envs::family(&p.config.env)?;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.eval_seed);
    cross_matrix(
        &p.protocol(family.as_ref(), opts.runs_per_task),
        &p.tasks.test,
        &mut rng,
    )
    .context("the cross matrix")
}

/// Evaluates and (for CSP) exports the run's newest checkpoint.
pub fn compute(run: &Run, opts: &SummaryOptions) -> Result<RunSummary> {
    let Some(checkpoint) = run.checkpoint.clone() else {
        bail!(
            "{}: no checkpoint yet (has the run finished its first iteration?)",
            run.dir.display()
        );
    };
    let dev = Device::Cpu;
    let p = TrainedPolicy::load(&run.dir, &dev)?;
    let family =
        csp_envs::family(&p.config.env).with_context(|| format!("run {}", run.dir.display()))?;
    let spec = family.spec();
    let protocol = p.protocol(family.as_ref(), opts.runs_per_task);
    let eval = |tasks: &[csp_envs::Task]| -> Result<SetResult> {
        let mut rng = ChaCha8Rng::seed_from_u64(opts.eval_seed);
        let s = evaluate_tasks(&protocol, tasks, &mut rng)?;
        Ok(SetResult {
            mean_return: s.mean_return,
            per_task: s.per_task,
            mean_kept_paths: s.mean_kept_paths,
        })
    };
    let test = eval(&p.tasks.test).context("evaluating the test tasks")?;
    let train = eval(&p.tasks.train).context("evaluating the train tasks")?;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.eval_seed.wrapping_add(1));
    let random_test_return =
        random_policy_return(family.as_ref(), &p.tasks.test, opts.runs_per_task, &mut rng)?;

    let metrics = Metrics::load(&run.dir.join("metrics.csv"))?;
    // The row of the newest checkpoint's last iteration (rows are numbered from 0); a run
    // still training may have rows past its newest checkpoint.
    let wanted = run.iteration.saturating_sub(1) as f64;
    let last = metrics
        .rows
        .iter()
        .find(|r| r.get("iteration") == Some(wanted))
        .or(metrics.rows.last());
    let env_steps = last.and_then(|r| r.get("env_steps")).unwrap_or(f64::NAN);
    let wall_s = last.and_then(|r| r.get("wall_s")).unwrap_or(f64::NAN);

    let latent_dim = p.model.latent_dim;
    let context = if p.model.is_contextual() {
        // Seeded like `csp-train evaluate --context-ablation --seed S`: the same figures.
        let mut rng = ChaCha8Rng::seed_from_u64(opts.eval_seed);
        Some(context_ablation(&protocol, &p.tasks, &mut rng).context("the context ablation")?)
    } else {
        None
    };
    let cross = if p.model.is_contextual() {
        Some(test_cross_matrix(&p, opts)?)
    } else {
        None
    };
    let exports = match p.config.policy {
        PolicyKind::Symbolic => export_all(&run.dir, opts.export_seed)?,
        PolicyKind::Mlp => Vec::new(),
    };
    Ok(RunSummary {
        format: SUMMARY_FORMAT.into(),
        version: SUMMARY_VERSION,
        options: *opts,
        family: p.config.env.clone(),
        policy: p.config.policy,
        // The run's, which is the setting its configuration is (runs::setting_of).
        setting: run.config.setting,
        seed: p.config.seed,
        checkpoint,
        trained_iterations: run.iteration,
        iteration: p.iteration,
        iterations: p.config.iterations,
        env_steps,
        wall_s,
        obs_dim: spec.obs_dim,
        action_dim: spec.action_dim,
        latent_dim,
        test,
        train,
        random_test_return,
        exports,
        pearl_actor_flops: pearl_actor_flops(spec.obs_dim, latent_dim, spec.action_dim),
        context,
        cross,
    })
}

/// Exports every test task of the run (as `csp-export --all-test-tasks`), writing each
/// verified policy as JSON under `export/` and removing files of refused tasks.
fn export_all(run_dir: &Path, seed: u64) -> Result<Vec<TaskExport>> {
    let model = CspModel::load(run_dir, &Device::Cpu)?;
    let inputs = test_task_inputs(&model, seed)?;
    let tasks = model.test_tasks();
    let opts = ExportOptions {
        rollouts: csp_export::domain::RolloutOptions {
            seed,
            ..Default::default()
        },
        ..ExportOptions::default()
    };
    let mut out = Vec::with_capacity(inputs.len());
    for (k, input) in inputs.iter().enumerate() {
        let params = serde_json::to_value(&tasks[k])?;
        match export_task(&model, input, &opts) {
            Ok(e) => {
                let text = print::render(
                    &e.document(),
                    Format::Json,
                    RustOptions::default(),
                    &e.obs_latex,
                );
                write_atomic(&export_path(run_dir, k, "json"), text.as_bytes())?;
                // A Rust file of an earlier summary would no longer match.
                let _ = std::fs::remove_file(export_path(run_dir, k, "rs"));
                out.push(TaskExport {
                    task: k,
                    params,
                    selected: e.actions.iter().map(|a| a.selected.len()).collect(),
                    kept: e.actions.iter().map(|a| a.kept).collect(),
                    flops: e.actions.iter().map(|a| a.ops.flops()).collect(),
                    error: None,
                });
            }
            Err(err) => {
                for ext in ["json", "rs"] {
                    let _ = std::fs::remove_file(export_path(run_dir, k, ext));
                }
                out.push(TaskExport {
                    task: k,
                    params,
                    selected: Vec::new(),
                    kept: Vec::new(),
                    flops: Vec::new(),
                    error: Some(format!("{err}")),
                });
            }
        }
    }
    Ok(out)
}

/// One line about a summary, for the terminal.
pub fn describe(s: &RunSummary) -> String {
    let exported = if s.policy == PolicyKind::Symbolic {
        format!(
            ", {} of {} test tasks exported",
            s.exported().count(),
            s.exports.len()
        )
    } else {
        String::new()
    };
    format!(
        "{} {} seed {}: model of iteration {} (trained {}/{}), test return {:.2}, train return {:.2} (random {:.2}){exported}",
        s.family,
        s.policy.name(),
        s.seed,
        s.iteration,
        s.trained_iterations,
        s.iterations,
        s.test.mean_return,
        s.train.mean_return,
        s.random_test_return
    )
}
