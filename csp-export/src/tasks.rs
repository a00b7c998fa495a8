//! Every test task of a trained model, exported into one directory in every format.
//!
//! Per test task `k` of the run (file stem `test-task-KK`):
//!
//! | file | what |
//! |---|---|
//! | `test-task-KK.ctx.json` | the task's context: the evaluation protocol's prior trajectories (`crate::context::collect_test_task_context`), with `z` set to the encoder's posterior mean of them |
//! | `test-task-KK.json` | the verified policy in csp-runtime's JSON format, exact constants |
//! | `test-task-KK.rs` | the same as a `no_std` Rust module (f64 and f32), exact constants |
//! | `test-task-KK.txt` | the readable report, also csp-runtime's text format (fewest digits within 1e-7) |
//! | `test-task-KK.tex` | LaTeX equations (fewest digits within 1e-7) |
//!
//! The policy files are what `csp-export --task test-task-KK.ctx.json -o test-task-KK.EXT`
//! writes (the same library calls with the CLI's defaults; `tests/shipped.rs` checks it against
//! the binary), so a user can re-export any task with other options from the context file. The
//! context names the model by a path relative to the directory it is written in (`run_ref`),
//! which csp-export resolves against the context file's directory.
//!
//! Everything is computed in memory first ([`export_test_tasks`]) and written afterwards
//! ([`write_files`], each file atomically), so a failed export writes nothing and the shipped
//! files can be compared without writing.

use crate::context::collect_test_task_context;
use crate::export::{Digits, ExportOptions, Exported, export_task};
use crate::print::{self, Format, rust::RustOptions};
use anyhow::{Context, Result};
use csp_envs::Task;
use csp_train::inference::context::ContextFile;
use csp_train::inference::model::CspModel;
use std::path::{Path, PathBuf};

/// The policy formats written per task, with the digits csp-export uses for each by default.
pub const FORMATS: [(Format, Digits); 4] = [
    (Format::Json, Digits::Exact),
    (Format::Rust, Digits::Exact),
    (Format::Text, Digits::Auto),
    (Format::Latex, Digits::Auto),
];

/// The file stem of test task `k`: `test-task-03`.
pub fn file_stem(k: usize) -> String {
    format!("test-task-{k:02}")
}

/// The label csp-export prints in titles: `test task 3`.
pub fn label(k: usize) -> String {
    format!("test task {k}")
}

/// One test task's export.
#[derive(Clone, Debug)]
pub struct TaskExport {
    /// Index among the run's test tasks.
    pub index: usize,
    /// The task's parameters.
    pub task: Task,
    /// The context the policy was exported from (z included).
    pub context: ContextFile,
    /// The policy with exact constants (JSON, Rust).
    pub exact: Exported,
    /// The policy with constants rounded for reading (text, LaTeX).
    pub readable: Exported,
    /// File name and content of every file, the context first.
    pub files: Vec<(String, String)>,
}

impl TaskExport {
    /// The readable formulas with the family's names, one `f<i> = ...` line per action.
    pub fn formula_lines(&self) -> Vec<String> {
        print::text::formula_lines(&self.readable.document())
            .into_iter()
            .filter(|l| l.starts_with('f'))
            .collect()
    }
}

/// csp-export's options for `digits`, everything else at the CLI's defaults (seed 0).
pub fn cli_default_options(digits: Digits) -> ExportOptions {
    ExportOptions {
        digits,
        ..ExportOptions::default()
    }
}

/// The context of test task `k` as [`export_test_tasks`] writes it:
/// [`collect_test_task_context`]'s, z set to their posterior mean, `run` set to `run_ref`.
pub fn test_task_context(
    model: &CspModel,
    k: usize,
    seed: u64,
    run_ref: &str,
) -> Result<ContextFile> {
    let mut ctx = collect_test_task_context(model, k, seed)?;
    if !model.is_single_task() {
        ctx.z = Some(model.posterior_mean(&ctx.transitions)?);
    }
    ctx.run = run_ref.to_string();
    ctx.label = Some(label(k));
    Ok(ctx)
}

/// Exports test task `k` from a given context (as `csp-export --task` does with it).
pub fn export_from_context(model: &CspModel, k: usize, ctx: ContextFile) -> Result<TaskExport> {
    let name = format!("{}.ctx.json", file_stem(k));
    let input = crate::context::task_input(model, &ctx, &name)?;
    // The error's own text, prefixed (as csp-export prints it), not as a chained context:
    // an `ExportError` repeats its source in its message.
    let export = |digits| {
        export_task(model, &input, &cli_default_options(digits))
            .map_err(|e| anyhow::anyhow!("{}: {e}", label(k)))
    };
    let exact = export(Digits::Exact)?;
    let readable = export(Digits::Auto)?;
    // Pretty JSON without a final newline, as `csp-train collect-context` writes it.
    let mut files = vec![(name.clone(), serde_json::to_string_pretty(&ctx)?)];
    for (format, digits) in FORMATS {
        let e = if digits == Digits::Exact {
            &exact
        } else {
            &readable
        };
        let text = print::render(&e.document(), format, RustOptions::default(), &e.obs_latex);
        files.push((format!("{}.{}", file_stem(k), format.extension()), text));
    }
    let task = ctx
        .task
        .clone()
        .with_context(|| format!("{name}: the context names no task"))?;
    Ok(TaskExport {
        index: k,
        task,
        context: ctx,
        exact,
        readable,
        files,
    })
}

/// Exports every test task of `model` (contexts from `seed`); see the module docs.
pub fn export_test_tasks(model: &CspModel, seed: u64, run_ref: &str) -> Result<Vec<TaskExport>> {
    (0..model.test_tasks().len())
        .map(|k| export_from_context(model, k, test_task_context(model, k, seed, run_ref)?))
        .collect()
}

/// Writes every file of `exports` into `dir` (created), each atomically; returns the paths.
pub fn write_files(dir: &Path, exports: &[TaskExport]) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut written = Vec::new();
    for (name, text) in exports.iter().flat_map(|e| &e.files) {
        let path = dir.join(name);
        csp_train::support::fsutil::write_atomic(&path, text.as_bytes())?;
        written.push(path);
    }
    Ok(written)
}
