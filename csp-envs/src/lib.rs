//! # csp-envs
//!
//! The six meta-RL task families of CSP, behind one
//! [`Env`] trait and one registry ([`family`], [`FAMILY_NAMES`]).
//!
//! A *family* is a distribution over tasks (force magnitude and pole length, gravity, dynamics
//! multipliers, target velocity) plus the environment those tasks parameterise. Its sampler is
//! deterministic by seed: the same seed gives the same train and test tasks on every machine.
//!
//! Modules:
//! - [`cartpole`]: Cartpole-fl-ood in plain Rust (bit for bit Gymnasium's CartPole equations).
//! - [`lunar_lander`]: LunarLander-params on Box2D 2.4 (`box2d-rs`), Gymnasium's continuous
//!   lander with a task gravity; its parity with Gymnasium (Box2D 2.3) is stated there.
//! - `mujoco` (feature `mujoco`): the four MuJoCo families.
//! - [`vec_env`]: many instances of one family stepped in parallel (rayon), flat buffers.
//! - [`check`]: the conformance checker every family's tests run.
//! - [`scene`] and [`render`]: a state as 2-D shapes, rasterised to PNG frames or a GIF.
//!
//! Without the `mujoco` feature the four MuJoCo names are still known to [`family`]: they give
//! [`EnvError::MujocoDisabled`], which says how to enable them.

use serde::{Deserialize, Serialize};

/// One task of a family: its parameters as a JSON object, e.g.
/// `{"force_mag": 6.0, "length": 0.75}` for the cart-pole. Each family parses the object into
/// its own typed parameters in [`Env::set_task`] and reports unknown or missing fields.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Task(pub serde_json::Map<String, serde_json::Value>);

impl Task {
    /// The task holding a family's typed parameters.
    ///
    /// # Panics
    /// If `params` does not serialise to a JSON object (a family's parameter struct always
    /// does).
    pub fn from_params<T: Serialize>(params: &T) -> Task {
        match serde_json::to_value(params) {
            Ok(serde_json::Value::Object(m)) => Task(m),
            Ok(other) => panic!("task parameters must serialise to a JSON object, got {other}"),
            Err(e) => panic!("task parameters failed to serialise: {e}"),
        }
    }

    /// Parses the task into a family's typed parameters; missing, unknown (with
    /// `#[serde(deny_unknown_fields)]`) or mistyped fields are an [`EnvError::BadTask`].
    pub fn parse<T: serde::de::DeserializeOwned>(
        &self,
        family: &'static str,
    ) -> Result<T, EnvError> {
        serde_json::from_value(serde_json::Value::Object(self.0.clone())).map_err(|e| {
            EnvError::BadTask {
                family,
                message: format!("{e} (task: {})", serde_json::Value::Object(self.0.clone())),
            }
        })
    }
}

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

impl EnvSpec {
    /// An environment description with `obs_dim` unbounded observations named `x0, x1, ...`,
    /// `action_dim` actions in `[-1, 1]` and 200-step episodes: what benchmarks and tests of
    /// the learner on synthetic data need.
    pub fn unbounded(name: &'static str, obs_dim: usize, action_dim: usize) -> Self {
        Self {
            name,
            obs_dim,
            action_dim,
            obs_names: (0..obs_dim).map(|i| format!("x{i}")).collect(),
            obs_latex: (0..obs_dim).map(|i| format!("x_{i}")).collect(),
            obs_low: vec![f64::NEG_INFINITY; obs_dim],
            obs_high: vec![f64::INFINITY; obs_dim],
            action_low: vec![-1.0; action_dim],
            action_high: vec![1.0; action_dim],
            horizon: 200,
        }
    }

    /// One observation called `obs_name` in `[-1, 1]`, one action in `[-1, 1]`, episodes of
    /// `horizon` steps: the toy tasks tests of the learner build.
    pub fn one_dimensional(name: &'static str, obs_name: &str, horizon: usize) -> Self {
        Self {
            name,
            obs_dim: 1,
            action_dim: 1,
            obs_names: vec![obs_name.to_string()],
            obs_latex: vec![obs_name.to_string()],
            obs_low: vec![-1.0],
            obs_high: vec![1.0],
            action_low: vec![-1.0],
            action_high: vec![1.0],
            horizon,
        }
    }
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
    #[error(
        "task family `{name}` needs MuJoCo, which this build leaves out: run `cargo xtask mujoco` \
         (fetches the pinned MuJoCo library) and build with `--features mujoco` \
         (e.g. `cargo test -p csp-envs --features mujoco`)"
    )]
    MujocoDisabled { name: String },
    #[error(
        "bad task selector `{selector}`: expected `train:N` or `test:N` (N below {n_train} and \
         {n_test}) or a JSON object of parameters ({message})"
    )]
    BadTaskSelector {
        selector: String,
        n_train: usize,
        n_test: usize,
        message: String,
    },
    #[error("{context}: expected {expected} {what}, got {got}")]
    WrongLength {
        context: String,
        what: &'static str,
        expected: usize,
        got: usize,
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

impl TaskSet {
    /// The task a user names: `train:N` or `test:N` (0-based index into this set), or a JSON
    /// object of parameters such as `{"force_mag": 6.0, "length": 0.75}` (checked by the
    /// family's [`Env::set_task`], not here).
    pub fn pick(&self, selector: &str) -> Result<Task, EnvError> {
        let bad = |message: String| EnvError::BadTaskSelector {
            selector: selector.to_string(),
            n_train: self.train.len(),
            n_test: self.test.len(),
            message,
        };
        let s = selector.trim();
        if s.starts_with('{') {
            return serde_json::from_str(s).map_err(|e| bad(format!("invalid JSON: {e}")));
        }
        let (set, index) = s
            .split_once(':')
            .ok_or_else(|| bad("no `:` and not a JSON object".into()))?;
        let tasks = match set.trim() {
            "train" => &self.train,
            "test" => &self.test,
            other => return Err(bad(format!("unknown set `{other}`"))),
        };
        let i: usize = index
            .trim()
            .parse()
            .map_err(|e| bad(format!("index `{index}`: {e}")))?;
        tasks
            .get(i)
            .cloned()
            .ok_or_else(|| bad(format!("index {i} out of range")))
    }
}

/// A task family: its environment and its task distributions.
pub trait TaskFamily: Send + Sync {
    /// Registry name, one of [`FAMILY_NAMES`].
    fn name(&self) -> &'static str;

    /// The environment's static facts (sizes, bounds, names, horizon).
    fn spec(&self) -> EnvSpec;

    /// A fresh environment instance (set a task before stepping it).
    fn make_env(&self) -> Result<Box<dyn Env>, EnvError>;

    /// The family's train and test tasks, deterministic in `seed`.
    fn sample_tasks(&self, seed: u64) -> TaskSet;

    /// Whether one step costs less than handing it to another thread (nanoseconds: cart-pole),
    /// so [`vec_env::VecEnv`] steps this family on the calling thread by default.
    fn cheap_step(&self) -> bool {
        false
    }
}

pub mod cartpole;
pub mod check;
pub mod lunar_lander;
#[cfg(feature = "mujoco")]
pub mod mujoco;
pub mod render;
pub mod scene;
pub mod vec_env;

/// The family registered under `name` (one of [`FAMILY_NAMES`]).
pub fn family(name: &str) -> Result<Box<dyn TaskFamily>, EnvError> {
    match name {
        "cartpole-fl-ood" => Ok(Box::new(cartpole::CartpoleFamily)),
        "lunarlander-params" => Ok(Box::new(lunar_lander::LunarLanderFamily)),
        #[cfg(feature = "mujoco")]
        "hopper-params" => Ok(Box::new(mujoco::hopper::HopperFamily::default())),
        #[cfg(feature = "mujoco")]
        "walker2d-params" => Ok(Box::new(mujoco::walker2d::Walker2dFamily::default())),
        #[cfg(feature = "mujoco")]
        "invdoublependulum-params" => Ok(Box::new(
            mujoco::inverted_double_pendulum::InvertedDoublePendulumFamily::default(),
        )),
        #[cfg(feature = "mujoco")]
        "cheetah-vel-ood" => Ok(Box::new(mujoco::half_cheetah::HalfCheetahFamily::default())),
        #[cfg(not(feature = "mujoco"))]
        "hopper-params" | "walker2d-params" | "invdoublependulum-params" | "cheetah-vel-ood" => {
            Err(EnvError::MujocoDisabled {
                name: name.to_string(),
            })
        }
        _ => Err(EnvError::UnknownFamily {
            name: name.to_string(),
        }),
    }
}
