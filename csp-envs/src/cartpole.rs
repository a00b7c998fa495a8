//! Cartpole-fl-ood: the continuous cart-pole (the "continuous CartPole" gist), in plain Rust.
//!
//! The task sets the force magnitude and the pole half-length. Train tasks draw
//! `force_mag ~ U[7.5, 12.5]`, `length ~ U[0.3, 0.7]`; test tasks are out of distribution:
//! each parameter uniform over the union `[5, 7.5] ∪ [12.5, 15]` and `[0.2, 0.3] ∪ [0.7, 0.8]`.
//!
//! The step is written in the same operation order as Gymnasium's `CartPole-v1` (`np.square`
//! groupings included), so with `force_mag = 10`, `length = 0.5` and actions `±1` it reproduces
//! Gymnasium's f64 states bit for bit (`tests/cartpole_gym_parity.rs` replays a trajectory
//! recorded by `tools/gym_reference_cartpole.py`).

use crate::scene::{Scene, Shape};
use crate::{Env, EnvError, EnvSpec, StepResult, Task, TaskFamily, TaskSet};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

const GRAVITY: f64 = 9.8;
const MASS_CART: f64 = 1.0;
const MASS_POLE: f64 = 0.1;
const TOTAL_MASS: f64 = MASS_CART + MASS_POLE;
const TAU: f64 = 0.02;
const X_THRESHOLD: f64 = 2.4;
const THETA_THRESHOLD: f64 = 12.0 * 2.0 * std::f64::consts::PI / 360.0;
const HORIZON: usize = 200;
const N_TRAIN: usize = 40;
const N_TEST: usize = 10;

/// The cart-pole's task parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CartpoleTask {
    /// Force applied for action 1.0 (N).
    pub force_mag: f64,
    /// Half-length of the pole (m).
    pub length: f64,
}

impl Default for CartpoleTask {
    /// Gym's CartPole-v1 numbers.
    fn default() -> Self {
        Self {
            force_mag: 10.0,
            length: 0.5,
        }
    }
}

impl CartpoleTask {
    pub fn to_task(self) -> Task {
        Task::from_params(&self)
    }
}

/// The cart-pole environment.
#[derive(Debug, Clone)]
pub struct Cartpole {
    spec: EnvSpec,
    task: CartpoleTask,
    /// `[x, x_dot, theta, theta_dot]`.
    state: [f64; 4],
    steps: usize,
}

impl Default for Cartpole {
    fn default() -> Self {
        Self::new()
    }
}

impl Cartpole {
    pub fn new() -> Self {
        Self {
            spec: spec(),
            task: CartpoleTask::default(),
            state: [0.0; 4],
            steps: 0,
        }
    }

    pub fn task(&self) -> CartpoleTask {
        self.task
    }

    /// The physical state `[x, x_dot, theta, theta_dot]`.
    pub fn state(&self) -> [f64; 4] {
        self.state
    }

    /// Sets the typed task directly.
    pub fn set_params(&mut self, task: CartpoleTask) {
        self.task = task;
    }

    /// Puts the system in a given state `[x, x_dot, theta, theta_dot]` and restarts the
    /// horizon count (for replaying a recorded trajectory).
    pub fn set_state(&mut self, state: [f64; 4]) {
        self.state = state;
        self.steps = 0;
    }
}

fn spec() -> EnvSpec {
    let names = ["x", "x_dot", "theta", "theta_dot"];
    let latex = ["x", r"\dot{x}", r"\theta", r"\dot{\theta}"];
    EnvSpec {
        name: "cartpole-fl-ood",
        obs_dim: 4,
        action_dim: 1,
        obs_names: names.iter().map(|s| s.to_string()).collect(),
        obs_latex: latex.iter().map(|s| s.to_string()).collect(),
        // Position and angle are bounded by the termination thresholds (one step of overshoot
        // at most); velocities are not bounded by the physics.
        obs_low: vec![-4.8, f64::NEG_INFINITY, -0.42, f64::NEG_INFINITY],
        obs_high: vec![4.8, f64::INFINITY, 0.42, f64::INFINITY],
        action_low: vec![-1.0],
        action_high: vec![1.0],
        horizon: HORIZON,
    }
}

impl Env for Cartpole {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn set_task(&mut self, task: &Task) -> Result<(), EnvError> {
        let t: CartpoleTask = task.parse("cartpole-fl-ood")?;
        if !(t.force_mag.is_finite() && t.length.is_finite() && t.length > 0.0) {
            return Err(EnvError::BadTask {
                family: "cartpole-fl-ood",
                message: format!(
                    "force_mag must be finite and length finite and positive, got {t:?}"
                ),
            });
        }
        self.task = t;
        Ok(())
    }

    fn reset(&mut self, seed: u64, obs: &mut [f64]) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for s in &mut self.state {
            *s = rng.random_range(-0.05..0.05);
        }
        self.steps = 0;
        obs[..4].copy_from_slice(&self.state);
    }

    fn step(&mut self, action: &[f64], obs: &mut [f64]) -> StepResult {
        let a = action[0].clamp(-1.0, 1.0);
        let force = self.task.force_mag * a;
        let l = self.task.length;
        let polemass_length = MASS_POLE * l;
        let [x, x_dot, theta, theta_dot] = self.state;
        let (sin, cos) = theta.sin_cos();
        // Grouped as Gymnasium's `np.square(theta_dot)` and `np.square(costheta)`.
        let temp = (force + polemass_length * (theta_dot * theta_dot) * sin) / TOTAL_MASS;
        let theta_acc =
            (GRAVITY * sin - cos * temp) / (l * (4.0 / 3.0 - MASS_POLE * (cos * cos) / TOTAL_MASS));
        let x_acc = temp - polemass_length * theta_acc * cos / TOTAL_MASS;
        self.state = [
            x + TAU * x_dot,
            x_dot + TAU * x_acc,
            theta + TAU * theta_dot,
            theta_dot + TAU * theta_acc,
        ];
        self.steps += 1;
        obs[..4].copy_from_slice(&self.state);
        let terminated = self.state[0].abs() > X_THRESHOLD || self.state[2].abs() > THETA_THRESHOLD;
        StepResult {
            reward: 1.0,
            terminated,
            truncated: !terminated && self.steps >= HORIZON,
        }
    }

    fn scene(&self) -> Scene {
        self.draw()
    }
}

impl Cartpole {
    fn draw(&self) -> Scene {
        let [x, _, theta, _] = self.state;
        let (cart_w, cart_h, track_y) = (0.5, 0.3, 0.0);
        let pivot = [x, track_y + cart_h / 2.0];
        let tip = [
            pivot[0] + 2.0 * self.task.length * theta.sin(),
            pivot[1] + 2.0 * self.task.length * theta.cos(),
        ];
        Scene {
            shapes: vec![
                Shape::Line {
                    a: [-X_THRESHOLD - 0.3, track_y],
                    b: [X_THRESHOLD + 0.3, track_y],
                    width: 0.02,
                    color: [0, 0, 0],
                },
                Shape::Polygon {
                    points: vec![
                        [x - cart_w / 2.0, track_y],
                        [x + cart_w / 2.0, track_y],
                        [x + cart_w / 2.0, track_y + cart_h],
                        [x - cart_w / 2.0, track_y + cart_h],
                    ],
                    fill: [40, 40, 40],
                },
                Shape::Capsule {
                    a: pivot,
                    b: tip,
                    radius: 0.04,
                    fill: [202, 152, 101],
                },
                Shape::Circle {
                    center: pivot,
                    radius: 0.05,
                    fill: [129, 132, 203],
                },
            ],
            view: [-X_THRESHOLD - 0.4, -0.6, X_THRESHOLD + 0.4, 2.2],
            background: [255, 255, 255],
        }
    }
}

/// The Cartpole-fl-ood family.
#[derive(Debug, Clone, Copy, Default)]
pub struct CartpoleFamily;

/// Uniform over the union of two intervals, weighted by their lengths.
fn uniform_union(rng: &mut impl Rng, a: (f64, f64), b: (f64, f64)) -> f64 {
    let (la, lb) = (a.1 - a.0, b.1 - b.0);
    let u = rng.random_range(0.0..la + lb);
    if u < la { a.0 + u } else { b.0 + (u - la) }
}

impl TaskFamily for CartpoleFamily {
    fn name(&self) -> &'static str {
        "cartpole-fl-ood"
    }

    /// About 80 ns a step: threads cost more than they save (`cargo bench -p csp-envs --bench
    /// vec_env`: 0.17x on two).
    fn cheap_step(&self) -> bool {
        true
    }

    fn spec(&self) -> EnvSpec {
        spec()
    }

    fn make_env(&self) -> Result<Box<dyn Env>, EnvError> {
        Ok(Box::new(Cartpole::new()))
    }

    fn sample_tasks(&self, seed: u64) -> TaskSet {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let train = (0..N_TRAIN)
            .map(|_| {
                CartpoleTask {
                    force_mag: rng.random_range(7.5..12.5),
                    length: rng.random_range(0.3..0.7),
                }
                .to_task()
            })
            .collect();
        let test = (0..N_TEST)
            .map(|_| {
                CartpoleTask {
                    force_mag: uniform_union(&mut rng, (5.0, 7.5), (12.5, 15.0)),
                    length: uniform_union(&mut rng, (0.2, 0.3), (0.7, 0.8)),
                }
                .to_task()
            })
            .collect();
        TaskSet { train, test }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_step_follows_the_spec_equations() {
        let mut env = Cartpole::new();
        env.set_params(CartpoleTask {
            force_mag: 6.0,
            length: 0.75,
        });
        env.state = [0.01, -0.02, 0.03, 0.04];
        let mut obs = [0.0; 4];
        let r = env.step(&[0.5], &mut obs);
        // Independent computation of the same Euler step.
        let (f, l, mp, mc, g) = (3.0, 0.75, 0.1, 1.0, 9.8);
        let th: f64 = 0.03;
        let temp = (f + mp * l * (0.04 * 0.04) * th.sin()) / (mp + mc);
        let thacc = (g * th.sin() - th.cos() * temp)
            / (l * (4.0 / 3.0 - mp * (th.cos() * th.cos()) / (mp + mc)));
        let xacc = temp - mp * l * thacc * th.cos() / (mc + mp);
        let expect = [
            0.01 + 0.02 * -0.02,
            -0.02 + 0.02 * xacc,
            0.03 + 0.02 * 0.04,
            0.04 + 0.02 * thacc,
        ];
        assert_eq!(obs, expect);
        assert_eq!(r.reward, 1.0);
        assert!(!r.terminated && !r.truncated);
    }

    #[test]
    fn horizon_truncates_and_falling_terminates() {
        let mut env = Cartpole::new();
        let mut obs = [0.0; 4];
        env.reset(0, &mut obs);
        let mut steps = 0;
        loop {
            let r = env.step(&[1.0], &mut obs);
            steps += 1;
            if r.terminated || r.truncated {
                assert!(r.terminated, "pushing one way must topple the pole");
                break;
            }
        }
        assert!(steps < HORIZON);
        // Balanced at rest with no force: stays up exactly until the horizon.
        env.reset(0, &mut obs);
        env.state = [0.0; 4];
        let mut last = None;
        for _ in 0..HORIZON {
            last = Some(env.step(&[0.0], &mut obs));
        }
        assert!(last.unwrap().truncated);
    }

    #[test]
    fn tasks_are_deterministic_and_in_their_ranges() {
        let fam = CartpoleFamily;
        let a = fam.sample_tasks(7);
        assert_eq!(a, fam.sample_tasks(7));
        assert_ne!(a, fam.sample_tasks(8));
        assert_eq!((a.train.len(), a.test.len()), (40, 10));
        let parse = |t: &Task| -> CartpoleTask {
            serde_json::from_value(serde_json::Value::Object(t.0.clone())).unwrap()
        };
        for t in a.train.iter().map(parse) {
            assert!((7.5..12.5).contains(&t.force_mag) && (0.3..0.7).contains(&t.length));
        }
        for t in a.test.iter().map(parse) {
            let f_ok = (5.0..=7.5).contains(&t.force_mag) || (12.5..=15.0).contains(&t.force_mag);
            let l_ok = (0.2..=0.3).contains(&t.length) || (0.7..=0.8).contains(&t.length);
            assert!(f_ok && l_ok, "{t:?}");
        }
    }

    #[test]
    fn set_task_reports_unknown_fields() {
        let mut env = Cartpole::new();
        let task: Task = serde_json::from_str(r#"{"force_mag": 6.0, "lenght": 0.75}"#).unwrap();
        let err = env.set_task(&task).unwrap_err().to_string();
        assert!(err.contains("lenght"), "{err}");
    }
}
