//! The task families of csp-envs for Python: [`Env`] is one environment (the Gymnasium
//! wrapper `csp.make` sits on it, in `python/csp/envs.py`), [`VecEnv`] many of one family
//! stepped together in Rust (under `csp.make_vec`'s native vector environment), [`tasks`] a
//! family's seeded task sets, [`rollout`] a whole episode stepped in Rust (what the tests
//! compare the wrapper with).

use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
    ToPyArray,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::Mutex;

fn env_error(e: csp_envs::EnvError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A task from its JSON object of parameters.
fn parse_task(json: &str) -> PyResult<csp_envs::Task> {
    serde_json::from_str(json)
        .map_err(|e| PyValueError::new_err(format!("task {json}: not a JSON object ({e})")))
}

/// One environment of a family, on one task. The environment sits behind a mutex: Python
/// objects may be shared between threads, csp-envs' environments only moved.
#[pyclass(module = "csp")]
pub struct Env(Mutex<Stepper>);

/// An environment and its observation buffer.
struct Stepper {
    env: Box<dyn csp_envs::Env>,
    obs: Vec<f64>,
}

impl Stepper {
    fn open(family: &str, task: Option<&str>) -> PyResult<Self> {
        let fam = csp_envs::family(family).map_err(env_error)?;
        let mut env = fam.make_env().map_err(env_error)?;
        if let Some(t) = task {
            env.set_task(&parse_task(t)?).map_err(env_error)?;
        }
        let obs = vec![0.0; env.spec().obs_dim];
        Ok(Self { env, obs })
    }
}

impl Env {
    /// The stepper (a panic in an earlier call cannot leave it half-updated in a way that
    /// matters here: the next reset starts over).
    fn lock(&self) -> std::sync::MutexGuard<'_, Stepper> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }
}

#[pymethods]
impl Env {
    /// The environment of `family` on `task` (a JSON object of parameters; None: the family's
    /// default task).
    #[new]
    #[pyo3(signature = (family, task=None))]
    fn new(family: &str, task: Option<&str>) -> PyResult<Self> {
        Ok(Self(Mutex::new(Stepper::open(family, task)?)))
    }

    /// Switches to another task (a JSON object of parameters); takes effect at the next reset.
    fn set_task(&mut self, task: &str) -> PyResult<()> {
        self.lock()
            .env
            .set_task(&parse_task(task)?)
            .map_err(env_error)
    }

    /// The spaces and names: a dict of `name`, `obs_dim`, `action_dim`, `obs_names`,
    /// `obs_low`, `obs_high`, `action_low`, `action_high`, `horizon`.
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        spec_dict(py, self.lock().env.spec())
    }

    /// Starts an episode from the state `seed` draws; returns the observation.
    fn reset<'py>(&mut self, py: Python<'py>, seed: u64) -> Bound<'py, PyArray1<f64>> {
        let mut s = self.lock();
        let Stepper { env, obs } = &mut *s;
        env.reset(seed, obs);
        obs.to_pyarray(py)
    }

    /// One step: `(observation, reward, terminated, truncated)`.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, f64, bool, bool)> {
        let a = action.as_slice()?;
        let mut s = self.lock();
        let Stepper { env, obs } = &mut *s;
        let n = env.spec().action_dim;
        if a.len() != n {
            return Err(PyValueError::new_err(format!(
                "an action of {} values, expected {n}",
                a.len()
            )));
        }
        let r = env.step(a, obs);
        Ok((obs.to_pyarray(py), r.reward, r.terminated, r.truncated))
    }

    /// The current state drawn `width` pixels wide: an `(height, width, 3)` `uint8` array.
    fn render<'py>(&self, py: Python<'py>, width: u32) -> PyResult<Bound<'py, PyAny>> {
        let frame = csp_envs::render::Frame::render(&self.lock().env.scene(), width)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let shape = [frame.height as usize, frame.width as usize, 3];
        Ok(frame.rgb.to_pyarray(py).reshape(shape)?.into_any())
    }
}

/// Environments of one family, one per task, stepped together: one call per step for all of
/// them, no Python per environment (csp-envs' `VecEnv`, on threads unless the family's step is
/// cheap). Environments that ended in the previous step are reset instead of stepped
/// (Gymnasium's next-step autoreset), each with the seed the caller gives.
#[pyclass(module = "csp")]
pub struct VecEnv(Mutex<csp_envs::vec_env::VecEnv>);

impl VecEnv {
    fn lock(&self) -> std::sync::MutexGuard<'_, csp_envs::vec_env::VecEnv> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// An environment's spec as the dict `Env.spec()` and `VecEnv.spec()` return.
fn spec_dict<'py>(py: Python<'py>, s: &csp_envs::EnvSpec) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("name", s.name)?;
    d.set_item("obs_dim", s.obs_dim)?;
    d.set_item("action_dim", s.action_dim)?;
    d.set_item("obs_names", s.obs_names.clone())?;
    d.set_item("obs_low", s.obs_low.clone())?;
    d.set_item("obs_high", s.obs_high.clone())?;
    d.set_item("action_low", s.action_low.clone())?;
    d.set_item("action_high", s.action_high.clone())?;
    d.set_item("horizon", s.horizon)?;
    Ok(d)
}

/// A 1-D array argument of length `n`, or an error naming it.
fn row<'a, T: numpy::Element>(
    name: &str,
    a: &'a PyReadonlyArray1<'_, T>,
    n: usize,
) -> PyResult<&'a [T]> {
    let s = a.as_slice()?;
    if s.len() != n {
        return Err(PyValueError::new_err(format!(
            "{name}: {} values, expected {n} (one per environment)",
            s.len()
        )));
    }
    Ok(s)
}

#[pymethods]
impl VecEnv {
    /// One environment of `family` per task (JSON objects of parameters).
    #[new]
    fn new(family: &str, tasks: Vec<String>) -> PyResult<Self> {
        if tasks.is_empty() {
            return Err(PyValueError::new_err("tasks: at least one task is needed"));
        }
        let fam = csp_envs::family(family).map_err(env_error)?;
        let tasks = tasks
            .iter()
            .map(|t| parse_task(t))
            .collect::<PyResult<Vec<_>>>()?;
        let mut envs =
            csp_envs::vec_env::VecEnv::new(fam.as_ref(), tasks.len()).map_err(env_error)?;
        envs.set_tasks(&tasks).map_err(env_error)?;
        Ok(Self(Mutex::new(envs)))
    }

    /// Number of environments.
    fn __len__(&self) -> usize {
        self.lock().len()
    }

    /// The family's spaces and names, as `Env.spec()` gives them.
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        spec_dict(py, self.lock().spec())
    }

    /// Resets environment `i` with `seeds[i]`; returns the `(N, obs_dim)` observations.
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: PyReadonlyArray1<'py, u64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let mut guard = self.lock();
        let envs = &mut *guard;
        let (n, d) = (envs.len(), envs.spec().obs_dim);
        let seeds = row("seeds", &seeds, n)?;
        let obs = py.detach(|| envs.reset_all(seeds)).map_err(env_error)?;
        obs.to_pyarray(py).reshape([n, d])
    }

    /// One step of every environment: row `i` of `actions` (`(N, action_dim)`) steps
    /// environment `i`, except where `reset[i]` is set: that one is reset with `seeds[i]`
    /// instead (reward 0, neither flag). Returns `(observations, rewards, terminated,
    /// truncated)` as arrays.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f64>,
        reset: PyReadonlyArray1<'py, bool>,
        seeds: PyReadonlyArray1<'py, u64>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
    )> {
        let mut guard = self.lock();
        let envs = &mut *guard;
        let (n, d, a) = (envs.len(), envs.spec().obs_dim, envs.spec().action_dim);
        if actions.shape() != [n, a] {
            return Err(PyValueError::new_err(format!(
                "actions of shape {:?}, expected ({n}, {a})",
                actions.shape()
            )));
        }
        let acts = actions.as_slice()?;
        let (reset, seeds) = (row("reset", &reset, n)?, row("seeds", &seeds, n)?);
        let b = py
            .detach(|| envs.step_or_reset(acts, reset, seeds))
            .map_err(env_error)?;
        Ok((
            b.obs.to_pyarray(py).reshape([n, d])?,
            b.rewards.to_pyarray(py),
            b.terminated.to_pyarray(py),
            b.truncated.to_pyarray(py),
        ))
    }
}

/// The family's seeded task sets: `split` "train" or "test", each task a JSON object.
#[pyfunction]
#[pyo3(signature = (family, split="train", seed=0))]
pub fn tasks(family: &str, split: &str, seed: u64) -> PyResult<Vec<String>> {
    let set = csp_envs::family(family)
        .map_err(env_error)?
        .sample_tasks(seed);
    let list = match split {
        "train" => set.train,
        "test" => set.test,
        other => {
            return Err(PyValueError::new_err(format!(
                "split {other:?}: expected \"train\" or \"test\""
            )));
        }
    };
    Ok(list
        .iter()
        .map(|t| serde_json::to_string(t).unwrap_or_default())
        .collect())
}

/// Steps one episode entirely in Rust: reset with `seed`, then the rows of `actions` until
/// the episode ends; returns the observations (reset's first) and the rewards.
#[pyfunction]
#[pyo3(signature = (family, task, seed, actions))]
pub fn rollout<'py>(
    py: Python<'py>,
    family: &str,
    task: Option<&str>,
    seed: u64,
    actions: PyReadonlyArray2<'py, f64>,
) -> PyResult<(Bound<'py, PyArray2<f64>>, Vec<f64>)> {
    let mut env = Stepper::open(family, task)?;
    let n = env.env.spec().obs_dim;
    env.env.reset(seed, &mut env.obs);
    let mut observations = env.obs.clone();
    let mut rewards = Vec::new();
    for a in actions.as_array().rows() {
        let a: Vec<f64> = a.to_vec();
        let r = env.env.step(&a, &mut env.obs);
        observations.extend_from_slice(&env.obs);
        rewards.push(r.reward);
        if r.terminated || r.truncated {
            break;
        }
    }
    let rows = observations.len() / n;
    Ok((observations.to_pyarray(py).reshape([rows, n])?, rewards))
}
