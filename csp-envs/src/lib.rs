//! # csp-envs
//!
//! The six meta-RL task families of CSP (`../shared/spec/environments.md`), behind one
//! [`Env`] trait and one registry ([`family`], [`FAMILY_NAMES`]).
//!
//! A *family* is a distribution over tasks (force magnitude and pole length, gravity, dynamics
//! multipliers, target velocity) plus the environment those tasks parameterise. Its sampler is
//! deterministic by seed: the same seed gives the same train and test tasks on every machine.

use serde::{Deserialize, Serialize};

/// One task of a family: its parameters as a JSON object, e.g.
/// `{"force_mag": 6.0, "length": 0.75}` for the cart-pole. Each family parses the object into
/// its own typed parameters in [`Env::set_task`] and reports unknown or missing fields.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Task(pub serde_json::Map<String, serde_json::Value>);

/// What one call of [`Env::step`] returns besides the observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepResult {
    pub reward: f64,
    /// A true terminal state: the value target must not bootstrap through it.
    pub terminated: bool,
    /// The horizon was reached (not a terminal state: bootstrap through it).
    pub truncated: bool,
}

/// Static facts about a family's environment.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvSpec {
    /// Registry name, e.g. `cartpole-fl-ood`.
    pub name: &'static str,
    pub obs_dim: usize,
    pub action_dim: usize,
    /// Observation names for printing formulas (e.g. `x`, `x_dot`, `theta`, `theta_dot`).
    pub obs_names: Vec<String>,
    /// LaTeX spelling of each observation (e.g. `\dot{x}`).
    pub obs_latex: Vec<String>,
    /// Bounds of the observations (`±inf` where unbounded).
    pub obs_low: Vec<f64>,
    pub obs_high: Vec<f64>,
    /// Every action component is clipped to `[-1, 1]` before it reaches the physics.
    pub action_low: Vec<f64>,
    pub action_high: Vec<f64>,
    /// Episode length limit (a truncation, not a terminal).
    pub horizon: usize,
}

/// One environment instance of a family.
pub trait Env: Send {
    fn spec(&self) -> &EnvSpec;

    /// Sets the task's parameters. The task persists across resets until set again.
    fn set_task(&mut self, task: &Task) -> Result<(), EnvError>;

    /// Starts an episode with the reset noise drawn from `seed`; writes the first observation.
    fn reset(&mut self, seed: u64, obs: &mut [f64]);

    /// Advances one step with `action` (clipped to the action bounds); writes the next
    /// observation.
    fn step(&mut self, action: &[f64], obs: &mut [f64]) -> StepResult;

    /// The current state as 2-D shapes, for drawing rollouts.
    fn scene(&self) -> scene::Scene;
}

/// The errors of this crate.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    #[error("unknown task family `{name}`; valid names: {}", FAMILY_NAMES.join(", "))]
    UnknownFamily { name: String },
    #[error("bad task for {family}: {message}")]
    BadTask {
        family: &'static str,
        message: String,
    },
    #[error("{0}")]
    Unavailable(String),
}

/// The registry names of the six families, in the paper's order.
pub const FAMILY_NAMES: [&str; 6] = [
    "cartpole-fl-ood",
    "lunarlander-params",
    "hopper-params",
    "walker2d-params",
    "invdoublependulum-params",
    "cheetah-vel-ood",
];

/// The train and test tasks of one family, drawn from one seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TaskSet {
    pub train: Vec<Task>,
    pub test: Vec<Task>,
}

/// A task family: its environment and its task distributions.
pub trait TaskFamily: Send + Sync {
    /// Registry name, one of [`FAMILY_NAMES`].
    fn name(&self) -> &'static str;

    /// The environment's static facts (sizes, bounds, names, horizon).
    fn spec(&self) -> EnvSpec;

    /// A fresh environment instance (set a task before stepping it).
    fn make_env(&self) -> Result<Box<dyn Env>, EnvError>;

    /// The spec's train and test tasks, deterministic in `seed`.
    fn sample_tasks(&self, seed: u64) -> TaskSet;
}

pub mod cartpole;
pub mod scene;

/// The family registered under `name` (one of [`FAMILY_NAMES`]).
pub fn family(name: &str) -> Result<Box<dyn TaskFamily>, EnvError> {
    match name {
        "cartpole-fl-ood" => Ok(Box::new(cartpole::CartpoleFamily)),
        _ => Err(EnvError::UnknownFamily {
            name: name.to_string(),
        }),
    }
}
