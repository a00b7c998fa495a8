//! From a context file (or a test task of the run) to the [`TaskInput`] of the pipeline.
//!
//! The context file is csp-train's `ContextFile` (`csp_train::context`), read and validated by
//! csp-train's own loader. Here: which model it belongs to (its `run`, resolved against the
//! context file's directory first, then the working directory, unless `--model` overrides), that
//! it fits that model (family, sizes), and z (the context's own, else the encoder's posterior
//! mean of its transitions).

use crate::export::TaskInput;
use anyhow::{Context, Result, bail};
use csp_train::CspModel;
use csp_train::context::{ContextFile, collect_context};
use std::path::{Path, PathBuf};

/// The run a context names: relative to the context file's directory if that exists, else as
/// given (relative to the working directory).
pub fn resolve_run(ctx_path: &Path, run: &str) -> PathBuf {
    let given = PathBuf::from(run);
    if given.is_absolute() {
        return given;
    }
    let beside = ctx_path.parent().map(|d| d.join(&given));
    match beside {
        Some(p) if p.exists() => p,
        _ => given,
    }
}

/// Reads a context file (csp-train's loader: header, family, sizes, finite values).
pub fn load_context(path: &Path) -> Result<ContextFile> {
    ContextFile::load(path)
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

/// The inputs of every test task of the run: each context collected by the evaluation
/// protocol's prior trajectories (seed `seed + k` for test task `k`).
pub fn test_task_inputs(model: &CspModel, seed: u64) -> Result<Vec<TaskInput>> {
    model
        .test_tasks()
        .iter()
        .enumerate()
        .map(|(k, task)| {
            let mut ctx = collect_context(model, task, seed.wrapping_add(k as u64))
                .with_context(|| format!("collecting the context of test task {k}"))?;
            ctx.label = Some(format!("test task {k}"));
            task_input(model, &ctx, &format!("test task {k}"))
        })
        .collect()
}
