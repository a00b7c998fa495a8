//! One environment type and one family type for all four robots.
//!
//! What differs between the robots is small and static (a model file, a frame skip, how to
//! read an observation, the reward and termination, the reset noise, the kind of task), so it
//! is a [`Robot`] trait of associated functions, and [`MujocoEnv<R>`] holds everything that is
//! the same: the [`Sim`], the task, the step counter and the horizon, and the [`Env`] plumbing.

use super::randomize::{self, Dynamics, DynamicsShape, DynamicsTask};
use super::sim::Sim;
use crate::scene::Scene;
use crate::{Env, EnvError, EnvSpec, StepResult, Task, TaskFamily, TaskSet};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::marker::PhantomData;

/// The most actuators of the four robots (Walker2d and HalfCheetah have 6).
const MAX_ACTIONS: usize = 6;

/// What a task sets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TaskKind {
    /// Per-element dynamics multipliers ([`randomize`]); train and test tasks from the same
    /// distribution.
    Dynamics { n_train: usize, n_test: usize },
    /// A target forward velocity (`{"goal_vel": v}`), train and test from the given ranges.
    Velocity {
        train: (f64, f64),
        n_train: usize,
        test: (f64, f64),
        n_test: usize,
    },
}

/// The typed task of a velocity family.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VelocityTask {
    /// Target forward velocity (m/s).
    pub goal_vel: f64,
}

/// A task in the form the step function reads.
#[derive(Clone, Debug, PartialEq)]
pub enum TaskParams {
    Dynamics(Dynamics),
    Velocity(f64),
}

impl TaskParams {
    /// The target velocity of a velocity task (0 for a dynamics task).
    pub fn goal_vel(&self) -> f64 {
        match self {
            TaskParams::Velocity(v) => *v,
            TaskParams::Dynamics(_) => 0.0,
        }
    }
}

/// The per-robot facts.
pub trait Robot: Send + Sync + 'static {
    /// Registry name.
    const NAME: &'static str;
    /// The MJCF model (`include_str!` of a file in `csp-envs/models`).
    const MODEL_XML: &'static str;
    /// MuJoCo steps per environment step.
    const FRAME_SKIP: usize;
    /// Sizes of the randomised arrays (checked against the compiled model by the tests).
    const SHAPE: DynamicsShape;
    const TASKS: TaskKind;
    const HORIZON: usize = 200;

    /// Names, sizes and bounds.
    fn spec() -> EnvSpec;

    /// Adds the reset noise to `qpos`/`qvel` (which hold the model's initial state).
    fn reset_noise(rng: &mut ChaCha8Rng, qpos: &mut [f64], qvel: &mut [f64]);

    /// Writes the observation of the current state.
    fn observe(sim: &Sim, obs: &mut [f64]);

    /// Reward and termination of the step just taken; `x_before` is `qpos[0]` before it and
    /// `action` the clipped action.
    fn outcome(sim: &Sim, task: &TaskParams, x_before: f64, action: &[f64]) -> (f64, bool);

    /// The world rectangle to draw, `[x_min, y_min, x_max, y_max]`.
    fn view(sim: &Sim) -> [f64; 4];
}

/// An environment of robot `R`.
#[derive(Debug)]
pub struct MujocoEnv<R: Robot> {
    sim: Sim,
    spec: EnvSpec,
    task: TaskParams,
    steps: usize,
    qpos: Vec<f64>,
    qvel: Vec<f64>,
    _robot: PhantomData<R>,
}

impl<R: Robot> MujocoEnv<R> {
    /// Compiles the model; the task is the nominal one (all multipliers 1, or goal velocity 0).
    pub fn new() -> Result<Self, EnvError> {
        let sim = Sim::from_xml(R::NAME, R::MODEL_XML, R::FRAME_SKIP)?;
        let task = match R::TASKS {
            TaskKind::Dynamics { .. } => TaskParams::Dynamics(Dynamics::ones(R::SHAPE)),
            TaskKind::Velocity { .. } => TaskParams::Velocity(0.0),
        };
        let (qpos, qvel) = (sim.init_qpos().to_vec(), sim.init_qvel().to_vec());
        let mut env = Self {
            sim,
            spec: R::spec(),
            task,
            steps: 0,
            qpos,
            qvel,
            _robot: PhantomData,
        };
        env.sim.reset_to(&env.qpos, &env.qvel);
        Ok(env)
    }

    /// The simulation (model and data), read-only.
    pub fn sim(&self) -> &Sim {
        &self.sim
    }

    /// The task now set.
    pub fn task(&self) -> &TaskParams {
        &self.task
    }

    /// Starts an episode from an exact state (Gymnasium's `reset` followed by
    /// `set_state(qpos, qvel)`) and writes the observation. Used to replay recorded
    /// trajectories; [`Env::reset`] draws the state from a seed instead.
    pub fn reset_to_state(
        &mut self,
        qpos: &[f64],
        qvel: &[f64],
        obs: &mut [f64],
    ) -> Result<(), EnvError> {
        let (nq, nv) = (self.qpos.len(), self.qvel.len());
        for (what, got, expected) in [("qpos", qpos.len(), nq), ("qvel", qvel.len(), nv)] {
            if got != expected {
                return Err(EnvError::WrongLength {
                    context: format!("{} reset_to_state", R::NAME),
                    what,
                    expected,
                    got,
                });
            }
        }
        self.sim.reset_to(qpos, qvel);
        self.steps = 0;
        R::observe(&self.sim, obs);
        Ok(())
    }

    /// Parses a task of this family.
    pub fn parse_task(task: &Task) -> Result<TaskParams, EnvError> {
        match R::TASKS {
            TaskKind::Dynamics { .. } => {
                DynamicsTask::validate(task, R::NAME, R::SHAPE).map(TaskParams::Dynamics)
            }
            TaskKind::Velocity { .. } => {
                let t: VelocityTask = task.parse(R::NAME)?;
                if !t.goal_vel.is_finite() {
                    return Err(EnvError::BadTask {
                        family: R::NAME,
                        message: format!("goal_vel must be finite, got {}", t.goal_vel),
                    });
                }
                Ok(TaskParams::Velocity(t.goal_vel))
            }
        }
    }
}

impl<R: Robot> Env for MujocoEnv<R> {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn set_task(&mut self, task: &Task) -> Result<(), EnvError> {
        let params = Self::parse_task(task)?;
        if let TaskParams::Dynamics(m) = &params {
            self.sim.set_dynamics(m);
        }
        self.task = params;
        Ok(())
    }

    fn reset(&mut self, seed: u64, obs: &mut [f64]) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        self.qpos.copy_from_slice(self.sim.init_qpos());
        self.qvel.copy_from_slice(self.sim.init_qvel());
        R::reset_noise(&mut rng, &mut self.qpos, &mut self.qvel);
        self.sim.reset_to(&self.qpos, &self.qvel);
        self.steps = 0;
        R::observe(&self.sim, obs);
    }

    fn step(&mut self, action: &[f64], obs: &mut [f64]) -> StepResult {
        let n = self.spec.action_dim;
        let mut clipped = [0.0; MAX_ACTIONS];
        for (c, a) in clipped[..n].iter_mut().zip(action) {
            *c = a.clamp(-1.0, 1.0);
        }
        let x_before = self.sim.qpos()[0];
        self.sim.step(&clipped[..n]);
        R::observe(&self.sim, obs);
        let (reward, terminated) = R::outcome(&self.sim, &self.task, x_before, &clipped[..n]);
        self.steps += 1;
        StepResult {
            reward,
            terminated,
            truncated: !terminated && self.steps >= R::HORIZON,
        }
    }

    fn scene(&self) -> Scene {
        super::draw::scene(&self.sim, R::view(&self.sim))
    }
}

/// The family of robot `R`: its environment and its task sampler.
#[derive(Debug)]
pub struct MujocoFamily<R: Robot>(PhantomData<R>);

impl<R: Robot> Default for MujocoFamily<R> {
    fn default() -> Self {
        Self(PhantomData)
    }
}

impl<R: Robot> TaskFamily for MujocoFamily<R> {
    fn name(&self) -> &'static str {
        R::NAME
    }

    fn spec(&self) -> EnvSpec {
        R::spec()
    }

    fn make_env(&self) -> Result<Box<dyn Env>, EnvError> {
        Ok(Box::new(MujocoEnv::<R>::new()?))
    }

    fn sample_tasks(&self, seed: u64) -> TaskSet {
        match R::TASKS {
            TaskKind::Dynamics { n_train, n_test } => {
                randomize::sample_task_set(seed, R::SHAPE, n_train, n_test)
            }
            TaskKind::Velocity {
                train,
                n_train,
                test,
                n_test,
            } => {
                use rand::Rng;
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let mut draw = |(lo, hi): (f64, f64)| {
                    Task::from_params(&VelocityTask {
                        goal_vel: rng.random_range(lo..=hi),
                    })
                };
                let train = (0..n_train).map(|_| draw(train)).collect();
                let test = (0..n_test).map(|_| draw(test)).collect();
                TaskSet { train, test }
            }
        }
    }
}

/// Uniform noise `U(-scale, scale)` added to every entry.
pub(crate) fn add_uniform(rng: &mut ChaCha8Rng, v: &mut [f64], scale: f64) {
    use rand::Rng;
    for x in v {
        *x += rng.random_range(-scale..scale);
    }
}

/// Gaussian noise `scale * N(0, 1)` added to every entry.
pub(crate) fn add_normal(rng: &mut ChaCha8Rng, v: &mut [f64], scale: f64) {
    use rand::Rng;
    for x in v {
        let n: f64 = rng.sample(rand_distr::StandardNormal);
        *x += scale * n;
    }
}
