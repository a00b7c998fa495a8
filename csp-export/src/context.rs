//! From a context file (or a test task of the run) to the [`TaskInput`] of the pipeline.
//!
//! The context file is csp-train's `ContextFile` (`csp_train::inference::context`), read and validated by
//! csp-train's own loader. Here: which model it belongs to ([`resolve_model`], unless `--model`
//! overrides), that it fits that model (family, sizes), and z (the context's own, else the
//! encoder's posterior mean of its transitions).

use crate::export::TaskInput;
use anyhow::{Context, Result, bail};
use candle_core::Device;
use csp_train::CspModel;
use csp_train::checkpoint::model_file;
use csp_train::inference::context::{ContextFile, collect_context};
use csp_train::support::digest::file_sha256;
use std::path::{Path, PathBuf};

/// The model a context names, and how it was found.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ResolvedModel {
    /// What to load: the run directory, checkpoint directory or model file found.
    pub path: PathBuf,
    /// Which of the context's names found it (`the context's absolute path`, ...).
    pub how: &'static str,
    /// Set when the context records its model's digest and no candidate has it: the model
    /// found is used anyway, and this says so.
    pub mismatch: Option<String>,
}

/// Finds the model a context names. The candidates, in order: `run` when it is absolute;
/// `run_relative` from the context file's directory; and, for a relative `run` (files written
/// before the context recorded an absolute path), `run` from the context file's directory, then
/// from the working directory. A candidate counts when it exists; when the context records the
/// model file's digest (`model_sha256`), the first candidate whose model file has that digest
/// wins, and if none has it the first that exists is used, with [`ResolvedModel::mismatch`]
/// set. A different model is a warning rather than an error: the context's transitions are
/// still the task's, z is inferred by the model loaded, and the export is verified against that
/// model, so the result is a correct policy of the model used; the warning says that it is not
/// the model the context was collected with (`--model` names one explicitly).
pub fn resolve_model(ctx_path: &Path, ctx: &ContextFile) -> Result<ResolvedModel> {
    // `ctx.json` has the parent "", so paths beside it stay as short as they were given.
    let ctx_dir = ctx_path.parent().unwrap_or(Path::new(""));
    let run = PathBuf::from(&ctx.run);
    let mut candidates: Vec<(PathBuf, &'static str)> = Vec::new();
    if run.is_absolute() {
        candidates.push((run.clone(), "the context's absolute path `run`"));
    }
    if let Some(rel) = &ctx.run_relative {
        candidates.push((
            ctx_dir.join(rel),
            "the context's `run_relative`, from the context file's directory",
        ));
    }
    if !run.is_absolute() {
        candidates.push((
            ctx_dir.join(&run),
            "the context's `run`, from the context file's directory",
        ));
        candidates.push((
            run.clone(),
            "the context's `run`, from the working directory",
        ));
    }
    let mut first: Option<(PathBuf, &'static str, Option<String>)> = None;
    for (path, how) in &candidates {
        if !path.exists() {
            continue;
        }
        let Some(want) = &ctx.model_sha256 else {
            return Ok(ResolvedModel {
                path: path.clone(),
                how,
                mismatch: None,
            });
        };
        // A candidate whose model cannot be read is left to the loader to report, if it is used.
        let got = model_file(path)
            .and_then(|f| Ok((file_sha256(&f)?, f)))
            .ok();
        if got.as_ref().is_some_and(|(d, _)| d == want) {
            return Ok(ResolvedModel {
                path: path.clone(),
                how,
                mismatch: None,
            });
        }
        if first.is_none() {
            let what = match &got {
                Some((d, f)) => format!("{} has sha256 {d}", f.display()),
                None => format!("{} has no readable model file", path.display()),
            };
            first = Some((path.clone(), how, Some(what)));
        }
    }
    match first {
        Some((path, how, what)) => Ok(ResolvedModel {
            mismatch: what.map(|what| {
                format!(
                    "{}: the model found is not the one this context was collected with ({what}, \
                     the context's `model_sha256` is {}); exporting with it anyway (--model \
                     chooses the model explicitly)",
                    ctx_path.display(),
                    ctx.model_sha256.as_deref().unwrap_or_default()
                )
            }),
            path,
            how,
        }),
        None => bail!(
            "{}: no such run directory or checkpoint file as the context names (tried {}); \
             pass --model PATH",
            ctx_path.display(),
            candidates
                .iter()
                .map(|(p, _)| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// Reads a context file (csp-train's loader: header, family, sizes, finite values).
pub fn load_context(path: &Path) -> Result<ContextFile> {
    ContextFile::load(path)
}

/// Loads the model at `path` (a run directory, checkpoint directory or model file) on `dev`;
/// the error names the path.
pub fn load_model(path: &Path, dev: &Device) -> Result<CspModel> {
    CspModel::load(path, dev).with_context(|| format!("model {}", path.display()))
}

/// A context file opened for export: the model it belongs to, loaded, and the task's input.
#[derive(Debug)]
pub struct OpenedContext {
    pub model: CspModel,
    pub input: TaskInput,
    /// How the model was found ([`ResolvedModel::how`]); `None` when the caller named it.
    pub how: Option<&'static str>,
    /// [`ResolvedModel::mismatch`]: the model found is not the one the context was collected
    /// with.
    pub mismatch: Option<String>,
}

/// Reads the context file at `ctx_path`, loads `model` (or the model the context names, found
/// by [`resolve_model`]) on `dev`, checks that they fit and computes z: everything before the
/// pipeline, for `csp-export --task` and Python's `csp.export` alike.
pub fn open_context(ctx_path: &Path, model: Option<&Path>, dev: &Device) -> Result<OpenedContext> {
    let ctx = load_context(ctx_path)?;
    let (model_path, how, mismatch) = match model {
        Some(p) => (p.to_path_buf(), None, None),
        None => {
            let found = resolve_model(ctx_path, &ctx)?;
            (found.path, Some(found.how), found.mismatch)
        }
    };
    let model = load_model(&model_path, dev)?;
    let input = task_input(&model, &ctx, &ctx_path.display().to_string())?;
    Ok(OpenedContext {
        model,
        input,
        how,
        mismatch,
    })
}

/// Checks `ctx` against `model` and computes z; `ctx_name` prefixes the errors.
pub fn task_input(model: &CspModel, ctx: &ContextFile, ctx_name: &str) -> Result<TaskInput> {
    if ctx.family != model.family() {
        bail!(
            "{ctx_name}: family: the context is from {}, the model ({}) from {}",
            ctx.family,
            model.source().display(),
            model.family()
        );
    }
    let latent = (!model.is_single_task()).then(|| model.latent_dim());
    ctx.validate(model.obs_dim(), model.action_dim(), latent)
        .with_context(|| ctx_name.to_string())?;
    let z = if model.is_single_task() {
        Vec::new()
    } else if let Some(z) = &ctx.z {
        z.clone()
    } else {
        model
            .posterior_mean(&ctx.transitions)
            .with_context(|| format!("{ctx_name}: inferring z from the transitions"))?
    };
    let context_states = ctx
        .transitions
        .iter()
        .flat_map(|t| t.obs.iter().chain(&t.next_obs).map(|&v| f64::from(v)))
        .collect();
    Ok(TaskInput {
        z,
        task: ctx.task.clone(),
        fallback_tasks: model.test_tasks(),
        label: ctx.label.clone(),
        context_states,
    })
}

/// Test task `k`'s context: the evaluation protocol's prior trajectories, collected with seed
/// `seed + k` so each task gets its own trajectories and one `seed` reproduces them all. The
/// one home of this rule: `csp-export --all-test-tasks` and the batch export ([`crate::tasks`])
/// must collect the same context for a task, or their formulas would differ.
pub fn collect_test_task_context(model: &CspModel, k: usize, seed: u64) -> Result<ContextFile> {
    let tasks = model.test_tasks();
    let task = tasks
        .get(k)
        .with_context(|| format!("test task {k}: the model has {} test tasks", tasks.len()))?;
    collect_context(model, task, seed.wrapping_add(k as u64))
        .with_context(|| format!("collecting the context of test task {k}"))
}

/// The inputs of every test task of the run, each from [`collect_test_task_context`].
pub fn test_task_inputs(model: &CspModel, seed: u64) -> Result<Vec<TaskInput>> {
    (0..model.test_tasks().len())
        .map(|k| {
            let mut ctx = collect_test_task_context(model, k, seed)?;
            ctx.label = Some(format!("test task {k}"));
            task_input(model, &ctx, &format!("test task {k}"))
        })
        .collect()
}
