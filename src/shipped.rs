//! The trained cart-pole model and its exported policies shipped under `examples/`, so every
//! example runs without training first.
//!
//! ```text
//! examples/models/cartpole/model.safetensors       the encoder and the symbolic actor only
//! examples/policies/cartpole/test-task-KK.ctx.json  context of test task KK (z included)
//! examples/policies/cartpole/test-task-KK.{json,rs,txt,tex}
//! ```
//!
//! The model file is a run's `model.safetensors` with only the tensors inference reads (the
//! encoder and the actor: what `CspModel::load` restores), its metadata unchanged; the critics
//! and their targets are dropped, which makes it a third of the size. The policies are
//! [`csp_export::tasks`] of that model (seed 0), the contexts naming the model as
//! `../../models/cartpole`.
//!
//! `tests/shipped.rs` fails when these files go stale against the current formats and
//! exporter; [`refresh`] rewrites them from a trained run (`tools/refresh-shipped.sh RUN_DIR`).

use anyhow::{Context, Result, bail};
use csp_export::tasks::{self, TaskExport};
use csp_train::checkpoint::model_file;
use csp_train::inference::model::CspModel;
use csp_train::nets::params::HostTensors;
use std::path::{Path, PathBuf};

/// Parameter-name prefixes of the networks inference uses (csp-train's `TrainedPolicy` loads
/// exactly these); [`ship_model`] checks the result loads and generates the same parameters.
pub const INFERENCE_PREFIXES: [&str; 2] = ["encoder.", "actor."];

/// The model's path relative to the policies directory, as the contexts name it.
pub const MODEL_FROM_POLICIES: &str = "../../models/cartpole";

/// Seed of the shipped contexts (test task `k` uses `SEED + k`).
pub const SEED: u64 = 0;

/// The root of the workspace (the root package's directory).
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `examples/models/cartpole`.
pub fn model_dir() -> PathBuf {
    workspace_root().join("examples/models/cartpole")
}

/// `examples/policies/cartpole`.
pub fn policies_dir() -> PathBuf {
    workspace_root().join("examples/policies/cartpole")
}

/// The shipped model, loaded on the CPU.
pub fn load_model() -> Result<CspModel> {
    CspModel::load(&model_dir(), &candle_core::Device::Cpu)
}

/// Writes the inference part of the model at `from` (run directory, checkpoint directory or
/// model file) to `to` (a `model.safetensors`), and checks that it loads and generates the
/// same parameters and posterior as the original.
pub fn ship_model(from: &Path, to: &Path) -> Result<()> {
    let source = model_file(from)?;
    let (tensors, meta) = HostTensors::load(&source)?;
    let mut kept = HostTensors::default();
    for name in tensors.names() {
        if INFERENCE_PREFIXES.iter().any(|p| name.starts_with(p)) {
            let (shape, data) = tensors.get(name).expect("listed");
            kept.insert_raw(name, shape.clone(), data.clone());
        }
    }
    if let Some(dir) = to.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    kept.save(to, &meta)?;
    let dev = candle_core::Device::Cpu;
    let original = CspModel::load(&source, &dev)?;
    let shipped = CspModel::load(to, &dev)?;
    let task = original
        .test_tasks()
        .first()
        .cloned()
        .context("the model has no test tasks")?;
    let ctx = csp_train::collect_context(&original, &task, 0)?;
    let z = original.posterior_mean(&ctx.transitions)?;
    if shipped.posterior_mean(&ctx.transitions)? != z
        || shipped.symbolic_params(&z)? != original.symbolic_params(&z)?
    {
        bail!(
            "{}: the inference-only copy of {} infers a different policy (does csp-train's \
             model use networks beyond {INFERENCE_PREFIXES:?}?)",
            to.display(),
            source.display()
        );
    }
    Ok(())
}

/// The shipped policies as the exporter writes them now from the shipped model and contexts
/// (in memory, nothing written).
pub fn export_from_shipped_contexts(model: &CspModel) -> Result<Vec<TaskExport>> {
    (0..model.test_tasks().len())
        .map(|k| {
            let path = policies_dir().join(format!("{}.ctx.json", tasks::file_stem(k)));
            let ctx = csp_train::ContextFile::load(&path)?;
            tasks::export_from_context(model, k, ctx)
        })
        .collect()
}

/// Rewrites the shipped files: the model from `run` when given (else the shipped one stays),
/// then every policy and context from the model. Returns the files written.
pub fn refresh(run: Option<&Path>) -> Result<Vec<PathBuf>> {
    let model_path = model_dir().join("model.safetensors");
    if let Some(run) = run {
        ship_model(run, &model_path)?;
    }
    let model = load_model()?;
    let exports = tasks::export_test_tasks(&model, SEED, MODEL_FROM_POLICIES)?;
    let dir = policies_dir();
    // Remove policies of tasks the new model does not have.
    if dir.is_dir() {
        for entry in std::fs::read_dir(&dir)? {
            let path = entry?.path();
            let name = path.file_name().unwrap_or_default().to_string_lossy();
            if name.starts_with("test-task-") && !exports.iter().any(|e| has_file(e, &name)) {
                std::fs::remove_file(&path)
                    .with_context(|| format!("removing {}", path.display()))?;
            }
        }
    }
    let mut written = vec![model_path];
    written.extend(tasks::write_files(&dir, &exports)?);
    Ok(written)
}

fn has_file(e: &TaskExport, name: &str) -> bool {
    e.files.iter().any(|(n, _)| n == name)
}
