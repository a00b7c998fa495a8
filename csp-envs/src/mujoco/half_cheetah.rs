//! Cheetah-vel-ood: Gym's half cheetah (timestep 0.01) with frame_skip 5 (0.05 s per step);
//! the task is a target forward velocity (PEARL's HalfCheetahVelEnv), out of distribution at
//! test time.
//!
//! - Observation (20): `qpos[1..]` (8), `qvel` (9), and the torso body frame's world position
//!   (3; Gym's `get_body_com("torso")` is MuJoCo's `xpos`, not `xipos`).
//! - Reward: `-|v_x - v_goal| - 0.05 |a|^2` with `v_x = (x_after - x_before) / dt`.
//! - Never terminates.
//! - Reset: qpos plus `U(-0.1, 0.1)`, qvel plus `0.1 N(0, 1)`.
//! - Tasks: train `v_goal ~ U[0, 2.5]` (50), test `v_goal ~ U[2.5, 3]` (15), as
//!   `{"goal_vel": v}`.

use super::env::{MujocoEnv, MujocoFamily, Robot, TaskKind, TaskParams, add_normal, add_uniform};
use super::randomize::DynamicsShape;
use super::{Sim, names, sum_of_squares};
use crate::EnvSpec;
use rand_chacha::ChaCha8Rng;

/// The half cheetah.
#[derive(Debug, Clone, Copy, Default)]
pub struct HalfCheetah;

/// The Cheetah-vel-ood environment.
pub type HalfCheetahEnv = MujocoEnv<HalfCheetah>;
/// The Cheetah-vel-ood family.
pub type HalfCheetahFamily = MujocoFamily<HalfCheetah>;

const OBS: [(&str, &str); 20] = [
    ("z", "z"),
    ("pitch", r"\theta"),
    ("bthigh", r"\theta_{bthigh}"),
    ("bshin", r"\theta_{bshin}"),
    ("bfoot", r"\theta_{bfoot}"),
    ("fthigh", r"\theta_{fthigh}"),
    ("fshin", r"\theta_{fshin}"),
    ("ffoot", r"\theta_{ffoot}"),
    ("x_dot", r"\dot{x}"),
    ("z_dot", r"\dot{z}"),
    ("pitch_dot", r"\dot{\theta}"),
    ("bthigh_dot", r"\dot{\theta}_{bthigh}"),
    ("bshin_dot", r"\dot{\theta}_{bshin}"),
    ("bfoot_dot", r"\dot{\theta}_{bfoot}"),
    ("fthigh_dot", r"\dot{\theta}_{fthigh}"),
    ("fshin_dot", r"\dot{\theta}_{fshin}"),
    ("ffoot_dot", r"\dot{\theta}_{ffoot}"),
    ("torso_x", r"p_x"),
    ("torso_y", r"p_y"),
    ("torso_z", r"p_z"),
];

/// Index of the `torso` body (after the world body).
const TORSO_BODY: usize = 1;

impl Robot for HalfCheetah {
    const NAME: &'static str = "cheetah-vel-ood";
    const MODEL_XML: &'static str = include_str!("../../models/half_cheetah.xml");
    const FRAME_SKIP: usize = 5;
    const SHAPE: DynamicsShape = DynamicsShape {
        nbody: 8,
        nv: 9,
        ngeom: 9,
    };
    const TASKS: TaskKind = TaskKind::Velocity {
        train: (0.0, 2.5),
        n_train: 50,
        test: (2.5, 3.0),
        n_test: 15,
    };

    fn spec() -> EnvSpec {
        let (obs_names, obs_latex) = names(&OBS);
        EnvSpec {
            name: Self::NAME,
            obs_dim: 20,
            action_dim: 6,
            obs_names,
            obs_latex,
            obs_low: vec![f64::NEG_INFINITY; 20],
            obs_high: vec![f64::INFINITY; 20],
            action_low: vec![-1.0; 6],
            action_high: vec![1.0; 6],
            horizon: Self::HORIZON,
        }
    }

    fn reset_noise(rng: &mut ChaCha8Rng, qpos: &mut [f64], qvel: &mut [f64]) {
        add_uniform(rng, qpos, 0.1);
        add_normal(rng, qvel, 0.1);
    }

    fn observe(sim: &Sim, obs: &mut [f64]) {
        let (qpos, qvel) = (sim.qpos(), sim.qvel());
        obs[..8].copy_from_slice(&qpos[1..]);
        obs[8..17].copy_from_slice(qvel);
        obs[17..20].copy_from_slice(&sim.data().xpos()[TORSO_BODY]);
    }

    fn outcome(sim: &Sim, task: &TaskParams, x_before: f64, action: &[f64]) -> (f64, bool) {
        let x_velocity = (sim.qpos()[0] - x_before) / sim.dt();
        let forward = -(x_velocity - task.goal_vel()).abs();
        (forward - 0.05 * sum_of_squares(action), false)
    }

    fn view(sim: &Sim) -> [f64; 4] {
        let x = sim.qpos()[0];
        [x - 2.0, -0.4, x + 2.0, 1.6]
    }
}
