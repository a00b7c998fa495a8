//! `csp._csp`: csp-runtime's policies, csp-export's exporter and csp-envs' task families for
//! Python. The Python package `csp` (`python/csp/`)
//! re-exports [`Policy`] and adds the sympy form (`csp/_sympy.py`), which reads the trees this
//! module hands out ([`Policy::_tree`]) and the operator constants of [`constants`].
//!
//! Evaluation is csp-runtime's compiled program, in `float64` or `float32` as the input array
//! is, one state (1-D) or a batch (2-D, rows evaluated side by side, the same bits as one at a
//! time), with no Python loop per row.

mod envs;
mod export;

use csp_runtime::{Expr, ParseError, Policy as RtPolicy, PolicyError as RtPolicyError, Program};
use numpy::{PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods, ToPyArray};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

pyo3::create_exception!(
    _csp,
    PolicyError,
    PyValueError,
    "A policy that does not parse or is invalid. `line` and `column` (1-based, or None) say \
     where in the text or JSON; `path` is the JSON path of a semantic error (or None)."
);

/// The exception for a parse error, with its position.
fn policy_error(
    py: Python<'_>,
    message: String,
    line: Option<usize>,
    column: Option<usize>,
    path: Option<String>,
) -> PyErr {
    let err = PolicyError::new_err(message);
    let value = err.value(py);
    let set = || -> PyResult<()> {
        value.setattr("line", line)?;
        value.setattr("column", column)?;
        value.setattr("path", path)?;
        Ok(())
    };
    match set() {
        Ok(()) => err,
        Err(e) => e,
    }
}

/// The exception for a text-format error; `prefix` (a file name and `: `, or empty) leads
/// the message.
fn from_parse_error(py: Python<'_>, prefix: &str, e: ParseError) -> PyErr {
    let (line, column) = (e.line, e.column);
    policy_error(py, format!("{prefix}{e}"), Some(line), Some(column), None)
}

/// The exception for a JSON or validation error, as [`from_parse_error`].
fn from_policy_error(py: Python<'_>, prefix: &str, e: RtPolicyError) -> PyErr {
    let (line, column) = match e.kind {
        csp_runtime::ErrorKind::JsonSyntax { line, column, .. } => (Some(line), Some(column)),
        _ => (None, None),
    };
    let path = (!e.path.is_empty()).then(|| e.path.clone());
    policy_error(py, format!("{prefix}{e}"), line, column, path)
}

/// A closed-form policy: one formula per action dimension, compiled for `float64` and (when
/// its constants fit) `float32`.
#[pyclass(module = "csp")]
struct Policy {
    policy: RtPolicy,
    f64: Program<f64>,
    f32: Option<Program<f32>>,
}

impl Policy {
    pub(crate) fn new(py: Python<'_>, policy: RtPolicy) -> PyResult<Self> {
        let f64 = policy
            .compile::<f64>()
            .map_err(|e| from_policy_error(py, "", e))?;
        let f32 = policy.compile::<f32>().ok();
        Ok(Self { policy, f64, f32 })
    }
}

/// Evaluates `obs` (1-D: one state; 2-D: one state per row) with `program`.
fn act_with<'py, T: csp_runtime::Real + numpy::Element>(
    py: Python<'py>,
    program: &mut Program<T>,
    obs: PyReadonlyArrayDyn<'py, T>,
) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    let (n, a) = (program.obs_dim(), program.action_dim());
    let shape = obs.shape().to_vec();
    let rows = match shape.as_slice() {
        [k] if *k == n => None,
        [r, k] if *k == n => Some(*r),
        _ => {
            return Err(PyValueError::new_err(format!(
                "observations of shape {shape:?}: expected ({n},) or (N, {n})"
            )));
        }
    };
    let slice = obs.as_slice()?;
    let mut out = vec![T::ZERO; rows.unwrap_or(1) * a];
    py.detach(|| match rows {
        None => program.act(slice, &mut out),
        Some(_) => program.act_batch(slice, &mut out),
    });
    let dims: Vec<usize> = match rows {
        None => vec![a],
        Some(r) => vec![r, a],
    };
    out.to_pyarray(py).reshape(dims)
}

#[pymethods]
impl Policy {
    /// Parses a policy in the text format.
    #[staticmethod]
    fn from_text(py: Python<'_>, text: &str) -> PyResult<Self> {
        let p = RtPolicy::parse(text).map_err(|e| from_parse_error(py, "", e))?;
        Self::new(py, p)
    }

    /// Parses a policy in the JSON format.
    #[staticmethod]
    fn from_json(py: Python<'_>, json: &str) -> PyResult<Self> {
        let p = RtPolicy::from_json(json).map_err(|e| from_policy_error(py, "", e))?;
        Self::new(py, p)
    }

    /// Reads a policy file: JSON when its name ends in `.json`, otherwise the text format.
    #[staticmethod]
    fn load(py: Python<'_>, path: std::path::PathBuf) -> PyResult<Self> {
        let text = std::fs::read_to_string(&path)
            .map_err(|e| PyOSError::new_err(format!("{}: {e}", path.display())))?;
        let prefix = format!("{}: ", path.display());
        let policy = if path.extension().is_some_and(|e| e == "json") {
            RtPolicy::from_json(&text).map_err(|e| from_policy_error(py, &prefix, e))?
        } else {
            RtPolicy::parse(&text).map_err(|e| from_parse_error(py, &prefix, e))?
        };
        Self::new(py, policy)
    }

    /// The actions for `obs`: shape `(obs_dim,)` gives `(action_dim,)`, `(N, obs_dim)` gives
    /// `(N, action_dim)`. `float32` input is evaluated in `float32`, anything else in
    /// `float64`. Every action lies in its bounds.
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        // A contiguous float64 or float32 array is read in place; anything else is copied
        // by numpy first (strided arrays as they are, other types converted to float64).
        let np = || py.import("numpy");
        if let Ok(arr) = obs.extract::<PyReadonlyArrayDyn<f32>>() {
            let program = self.f32.as_mut().ok_or_else(|| {
                PyValueError::new_err(
                    "a constant of this policy does not fit in float32: pass float64 observations",
                )
            })?;
            let arr = if arr.is_c_contiguous() {
                arr
            } else {
                np()?.call_method1("ascontiguousarray", (obs,))?.extract()?
            };
            return Ok(act_with(py, program, arr)?.into_any());
        }
        let arr = match obs.extract::<PyReadonlyArrayDyn<f64>>() {
            Ok(arr) if arr.is_c_contiguous() => arr,
            _ => {
                let kw = PyDict::new(py);
                kw.set_item("dtype", np()?.getattr("float64")?)?;
                np()?
                    .call_method("ascontiguousarray", (obs,), Some(&kw))?
                    .extract()?
            }
        };
        Ok(act_with(py, &mut self.f64, arr)?.into_any())
    }

    /// The actions by csp-runtime's tree evaluator (the reference semantics) for one state, in
    /// `float64`: what `act` returns, bit for bit.
    fn act_reference(&self, obs: Vec<f64>) -> PyResult<Vec<f64>> {
        if obs.len() != self.policy.obs_dim() {
            return Err(PyValueError::new_err(format!(
                "{} observations, expected {}",
                obs.len(),
                self.policy.obs_dim()
            )));
        }
        let mut out = vec![0.0; self.policy.action_dim()];
        self.policy.act_reference(&obs, &mut out);
        Ok(out)
    }

    /// Number of observation values.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.policy.obs_dim()
    }

    /// Number of action values.
    #[getter]
    fn action_dim(&self) -> usize {
        self.policy.action_dim()
    }

    /// The observation names (`x0`, `x1`, ... where the policy names none).
    #[getter]
    fn obs_names(&self) -> Vec<String> {
        self.policy.meta.obs_names.clone()
    }

    /// The observation bounds, `(low, high)` per observation (`-inf`/`inf` where unbounded).
    #[getter]
    fn obs_bounds(&self) -> Vec<(f64, f64)> {
        let m = &self.policy.meta;
        m.obs_low
            .iter()
            .copied()
            .zip(m.obs_high.iter().copied())
            .collect()
    }

    /// The action bounds, `(low, high)` per action.
    #[getter]
    fn action_bounds(&self) -> Vec<(f64, f64)> {
        let m = &self.policy.meta;
        m.action_low
            .iter()
            .copied()
            .zip(m.action_high.iter().copied())
            .collect()
    }

    /// The task family the policy was exported for, or None.
    #[getter]
    fn family(&self) -> Option<String> {
        self.policy.meta.family.clone()
    }

    /// The task parameters recorded with the policy, as a dict.
    #[getter]
    fn task<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (k, v) in &self.policy.meta.task {
            d.set_item(k, v)?;
        }
        Ok(d)
    }

    /// The task context z the policy was generated from, or None.
    #[getter]
    fn z(&self) -> Option<Vec<f64>> {
        self.policy.meta.z.clone()
    }

    /// One formula per action, as the text format writes it (`tanh(...)` included).
    fn formulas(&self) -> Vec<String> {
        self.policy
            .actions
            .iter()
            .map(|e| {
                let mut s = String::from("tanh(");
                csp_runtime::text::write_expr(&mut s, e);
                s.push(')');
                s
            })
            .collect()
    }

    /// One sympy expression per action, over symbols named as the observations, equal to
    /// `act` within rounding (needs sympy: `pip install "csp[sympy]"`).
    fn to_sympy<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyAny>> {
        slf.py()
            .import("csp._sympy")?
            .call_method1("to_sympy", (slf,))
    }

    /// One LaTeX string per action, sympy's rendering of `to_sympy()` (clamps as `\max` and
    /// `\min`, guards as cases).
    fn latex<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyAny>> {
        slf.py().import("csp._sympy")?.call_method1("latex", (slf,))
    }

    /// The policy in the text format.
    fn to_text(&self) -> String {
        self.policy.to_text()
    }

    /// The policy in the JSON format.
    fn to_json(&self) -> String {
        self.policy.to_json()
    }

    /// The pre-tanh formula of action `index` as nested tuples, for `csp._sympy`:
    /// `("const", v)`, `("var", i)`, `("linear", [(w, node), ...], bias)`, `("call", name,
    /// [node, ...])`, `("product", a, b)`, `("quotient", a, b)`.
    fn _tree<'py>(&self, py: Python<'py>, index: usize) -> PyResult<Bound<'py, PyAny>> {
        let e = self
            .policy
            .actions
            .get(index)
            .ok_or_else(|| PyValueError::new_err(format!("no action {index}")))?;
        tree(py, e)
    }

    fn __repr__(&self) -> String {
        format!(
            "Policy(family={:?}, obs_dim={}, action_dim={})",
            self.policy.meta.family.as_deref().unwrap_or(""),
            self.policy.obs_dim(),
            self.policy.action_dim()
        )
    }

    fn __str__(&self) -> String {
        self.policy.to_text()
    }
}

fn tree<'py>(py: Python<'py>, e: &Expr) -> PyResult<Bound<'py, PyAny>> {
    let t: Bound<'py, PyTuple> = match e {
        Expr::Const(c) => ("const", *c).into_pyobject(py)?,
        Expr::Var(i) => ("var", *i).into_pyobject(py)?,
        Expr::Linear { terms, bias } => {
            let terms = terms
                .iter()
                .map(|(w, t)| Ok((*w, tree(py, t)?)))
                .collect::<PyResult<Vec<_>>>()?;
            ("linear", terms, *bias).into_pyobject(py)?
        }
        Expr::Call(op, args) => {
            let args = args
                .iter()
                .map(|a| tree(py, a))
                .collect::<PyResult<Vec<_>>>()?;
            ("call", op.name(), args).into_pyobject(py)?
        }
        Expr::Product(a, b) => ("product", tree(py, a)?, tree(py, b)?).into_pyobject(py)?,
        Expr::Quotient(a, b) => ("quotient", tree(py, a)?, tree(py, b)?).into_pyobject(py)?,
    };
    Ok(t.into_any())
}

/// The operators' constants, from csp-runtime (the one definition): `MUL_CLAMP`,
/// `DIV_MIN_DENOMINATOR`, `EXP_MIN`, `EXP_MAX`, `LOG_MIN`.
fn constants<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
    use csp_runtime::ops::*;
    let d = PyDict::new(py);
    d.set_item("MUL_CLAMP", MUL_CLAMP)?;
    d.set_item("DIV_MIN_DENOMINATOR", DIV_MIN_DENOMINATOR)?;
    d.set_item("EXP_MIN", EXP_MIN)?;
    d.set_item("EXP_MAX", EXP_MAX)?;
    d.set_item("LOG_MIN", LOG_MIN)?;
    Ok(d)
}

#[pymodule]
fn _csp(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Policy>()?;
    m.add_class::<envs::Env>()?;
    m.add_class::<envs::VecEnv>()?;
    m.add_function(wrap_pyfunction!(envs::tasks, m)?)?;
    m.add_function(wrap_pyfunction!(envs::rollout, m)?)?;
    m.add("FAMILIES", csp_envs::FAMILY_NAMES.to_vec())?;
    m.add("PolicyError", m.py().get_type::<PolicyError>())?;
    m.add_function(wrap_pyfunction!(export::export, m)?)?;
    m.add("ExportError", m.py().get_type::<export::ExportError>())?;
    m.add("OPERATOR_CONSTANTS", constants(m.py())?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
