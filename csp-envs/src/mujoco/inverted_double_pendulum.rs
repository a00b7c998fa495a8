//! InvDoublePend-params: Gym's inverted double pendulum (RK4, timestep 0.01) with
//! frame_skip 5 (0.05 s per step), random dynamics per task (friction has no effect: the model
//! has no contacts).
//!
//! - Observation (11): `[x, sin q1, sin q2, cos q1, cos q2, clip(qvel, -10, 10) (3),
//!   clip(qfrc_constraint, -10, 10) (3)]` (Gym v2-v4; Gymnasium v5 keeps only the first
//!   constraint force).
//! - Reward: `10 - (0.01 x_tip^2 + (y_tip - 2)^2) - (1e-3 w1^2 + 5e-3 w2^2)`, with the tip site's
//!   position and the two hinge velocities; the alive bonus 10 on every step (v5 drops it on
//!   the terminating one). Squares are numpy's `**` ([`super::pow2`]).
//! - Terminates when `y_tip <= 1`.
//! - Reset: qpos plus `U(-0.1, 0.1)`, qvel plus `0.1 N(0, 1)`.

use super::env::{MujocoEnv, MujocoFamily, Robot, TaskKind, TaskParams, add_normal, add_uniform};
use super::randomize::DynamicsShape;
use super::{Sim, names, pow2};
use crate::EnvSpec;
use rand_chacha::ChaCha8Rng;

/// The cart with two poles.
#[derive(Debug, Clone, Copy, Default)]
pub struct InvertedDoublePendulum;

/// The InvDoublePend-params environment.
pub type InvertedDoublePendulumEnv = MujocoEnv<InvertedDoublePendulum>;
/// The InvDoublePend-params family.
pub type InvertedDoublePendulumFamily = MujocoFamily<InvertedDoublePendulum>;

const OBS: [(&str, &str); 11] = [
    ("x", "x"),
    ("sin_q1", r"\sin\theta_1"),
    ("sin_q2", r"\sin\theta_2"),
    ("cos_q1", r"\cos\theta_1"),
    ("cos_q2", r"\cos\theta_2"),
    ("x_dot", r"\dot{x}"),
    ("q1_dot", r"\dot{\theta}_1"),
    ("q2_dot", r"\dot{\theta}_2"),
    ("fc_x", r"f^c_x"),
    ("fc_q1", r"f^c_1"),
    ("fc_q2", r"f^c_2"),
];

/// Index of the `tip` site.
const TIP_SITE: usize = 0;

impl Robot for InvertedDoublePendulum {
    const NAME: &'static str = "invdoublependulum-params";
    const MODEL_XML: &'static str = include_str!("../../models/inverted_double_pendulum.xml");
    const FRAME_SKIP: usize = 5;
    const SHAPE: DynamicsShape = DynamicsShape {
        nbody: 4,
        nv: 3,
        ngeom: 5,
    };
    const TASKS: TaskKind = TaskKind::Dynamics {
        n_train: 40,
        n_test: 10,
    };

    fn spec() -> EnvSpec {
        let (obs_names, obs_latex) = names(&OBS);
        let mut obs_low = vec![-10.0; 11];
        let mut obs_high = vec![10.0; 11];
        obs_low[0] = f64::NEG_INFINITY;
        obs_high[0] = f64::INFINITY;
        for i in 1..5 {
            obs_low[i] = -1.0;
            obs_high[i] = 1.0;
        }
        EnvSpec {
            name: Self::NAME,
            obs_dim: 11,
            action_dim: 1,
            obs_names,
            obs_latex,
            obs_low,
            obs_high,
            action_low: vec![-1.0],
            action_high: vec![1.0],
            horizon: Self::HORIZON,
        }
    }

    fn reset_noise(rng: &mut ChaCha8Rng, qpos: &mut [f64], qvel: &mut [f64]) {
        add_uniform(rng, qpos, 0.1);
        add_normal(rng, qvel, 0.1);
    }

    fn observe(sim: &Sim, obs: &mut [f64]) {
        let (qpos, qvel) = (sim.qpos(), sim.qvel());
        let fc = sim.data().qfrc_constraint();
        obs[0] = qpos[0];
        obs[1] = qpos[1].sin();
        obs[2] = qpos[2].sin();
        obs[3] = qpos[1].cos();
        obs[4] = qpos[2].cos();
        for i in 0..3 {
            obs[5 + i] = qvel[i].clamp(-10.0, 10.0);
            obs[8 + i] = fc[i].clamp(-10.0, 10.0);
        }
    }

    fn outcome(sim: &Sim, _task: &TaskParams, _x_before: f64, _action: &[f64]) -> (f64, bool) {
        let [x, _, y] = sim.data().site_xpos()[TIP_SITE];
        let (v1, v2) = (sim.qvel()[1], sim.qvel()[2]);
        let dist_penalty = 0.01 * pow2(x) + pow2(y - 2.0);
        let vel_penalty = 1e-3 * pow2(v1) + 5e-3 * pow2(v2);
        (10.0 - dist_penalty - vel_penalty, y <= 1.0)
    }

    fn view(_sim: &Sim) -> [f64; 4] {
        [-1.6, -0.4, 1.6, 1.5]
    }
}
