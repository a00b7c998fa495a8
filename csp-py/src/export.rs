//! `csp.export`: csp-export's pipeline from Python. A trained model and a task's context in, that
//! task's pruned and verified policy out, as a [`Policy`]: the same library calls, with the same
//! defaults, as `csp-export --task ctx.json` (so `csp.export(None, "ctx.json").to_json()` is the
//! policy `csp-export --task ctx.json --format json` writes).
//!
//! The context is a context file (`csp-train collect-context`, or the `*.ctx.json` files beside
//! exported policies), or a test task's index, whose context is then collected as
//! `csp-export --all-test-tasks` collects it (the evaluation protocol's prior trajectories,
//! seeded by `seed + k`). The model runs on the CPU; the GIL is released while it does.

use crate::Policy;
use anyhow::{Result, anyhow};
use csp_export::context::{load_model, open_context, task_input};
use csp_export::export::{Digits, export_task};
use csp_export::tasks::{cli_default_options, label, test_task_context};
use csp_runtime::Policy as RtPolicy;
use pyo3::exceptions::{PyTypeError, PyUserWarning, PyValueError};
use pyo3::prelude::*;
use std::path::PathBuf;

pyo3::create_exception!(
    _csp,
    ExportError,
    PyValueError,
    "An export that could not be done: a model or context file that is missing or does not \
     fit, or a formula that failed verification against the trained network. The message \
     names the file and field, or the action and state."
);

/// Where the task's context comes from.
enum Source {
    /// A context file.
    File(PathBuf),
    /// Test task `k` of the model, its context collected here.
    TestTask(usize),
}

/// Reads `digits`: `"exact"`, `"auto"` or a number of significant digits.
fn parse_digits(digits: &Bound<'_, PyAny>) -> PyResult<Digits> {
    if let Ok(n) = digits.extract::<usize>() {
        return if (1..=17).contains(&n) {
            Ok(Digits::Fixed(n))
        } else {
            Err(PyValueError::new_err(format!(
                "digits: expected 1 to 17 significant digits, got {n}"
            )))
        };
    }
    match digits.extract::<String>().as_deref() {
        Ok("exact") => Ok(Digits::Exact),
        Ok("auto") => Ok(Digits::Auto),
        Ok(other) => Err(PyValueError::new_err(format!(
            "digits: expected \"exact\", \"auto\" or a number of digits, got {other:?}"
        ))),
        Err(_) => Err(PyTypeError::new_err(
            "digits: expected \"exact\", \"auto\" or an int",
        )),
    }
}

/// The export itself, without the GIL: the policy, and a warning when the model found is not
/// the one the context was collected with.
fn run(
    model: Option<PathBuf>,
    source: Source,
    digits: Digits,
    seed: u64,
) -> Result<(RtPolicy, Option<String>)> {
    let dev = candle_core::Device::Cpu;
    let (model, input, name, warning) = match source {
        Source::File(path) => {
            let opened = open_context(&path, model.as_deref(), &dev)?;
            let name = path.display().to_string();
            (opened.model, opened.input, name, opened.mismatch)
        }
        Source::TestTask(k) => {
            let path = model.ok_or_else(|| {
                anyhow!(
                    "model: a test task's index needs the model (a run directory or model file)"
                )
            })?;
            let model = load_model(&path, &dev)?;
            let ctx = test_task_context(&model, k, seed, &path.display().to_string())?;
            let input = task_input(&model, &ctx, &label(k))?;
            (model, input, label(k), None)
        }
    };
    let mut opts = cli_default_options(digits);
    opts.rollouts.seed = seed;
    let exported = export_task(&model, &input, &opts).map_err(|e| anyhow!("{name}: {e}"))?;
    Ok((exported.policy, warning))
}

/// Exports one task's policy from a trained model (see the module docs).
#[pyfunction]
#[pyo3(signature = (model, context, *, digits = None, seed = 0))]
pub fn export(
    py: Python<'_>,
    model: Option<PathBuf>,
    context: &Bound<'_, PyAny>,
    digits: Option<&Bound<'_, PyAny>>,
    seed: u64,
) -> PyResult<Policy> {
    let source = if let Ok(k) = context.extract::<usize>() {
        Source::TestTask(k)
    } else if let Ok(path) = context.extract::<PathBuf>() {
        Source::File(path)
    } else {
        return Err(PyTypeError::new_err(
            "context: expected a context file's path or a test task's index",
        ));
    };
    let digits = digits.map_or(Ok(Digits::Exact), parse_digits)?;
    let (policy, warning) = py
        .detach(|| run(model, source, digits, seed))
        .map_err(|e| ExportError::new_err(format!("{e:#}")))?;
    if let Some(w) = warning {
        PyErr::warn(
            py,
            &py.get_type::<PyUserWarning>(),
            &std::ffi::CString::new(w)?,
            1,
        )?;
    }
    Policy::new(py, policy)
}
