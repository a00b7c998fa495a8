//! Walker2d-params: Gym's walker2d (right foot friction 0.9, left 1.9, as in the older model)
//! with RK4 at timestep 0.004 and frame_skip 4 (0.016 s per step), random dynamics per task.
//!
//! - Observation (17): `qpos[1..]` (8) and `clip(qvel, -10, 10)` (9).
//! - Reward as the hopper: `(x_after - x_before) / dt + 1 - 1e-3 |a|^2` on every step.
//! - Terminates unless `0.8 < height < 2` and `-1 < pitch < 1`.
//! - Reset: qpos and qvel plus `U(-0.005, 0.005)`.

use super::Sim;
use super::env::{MujocoEnv, MujocoFamily, Robot, TaskKind, TaskParams, add_uniform};
use super::hopper::{forward_alive_reward, observe_planar_walker, planar_walker_spec};
use super::randomize::DynamicsShape;
use crate::EnvSpec;
use rand_chacha::ChaCha8Rng;

/// The walker robot.
#[derive(Debug, Clone, Copy, Default)]
pub struct Walker2d;

/// The Walker2d-params environment.
pub type Walker2dEnv = MujocoEnv<Walker2d>;
/// The Walker2d-params family.
pub type Walker2dFamily = MujocoFamily<Walker2d>;

const OBS: [(&str, &str); 17] = [
    ("z", "z"),
    ("pitch", r"\theta"),
    ("thigh_r", r"\theta_{thigh,r}"),
    ("leg_r", r"\theta_{leg,r}"),
    ("foot_r", r"\theta_{foot,r}"),
    ("thigh_l", r"\theta_{thigh,l}"),
    ("leg_l", r"\theta_{leg,l}"),
    ("foot_l", r"\theta_{foot,l}"),
    ("x_dot", r"\dot{x}"),
    ("z_dot", r"\dot{z}"),
    ("pitch_dot", r"\dot{\theta}"),
    ("thigh_r_dot", r"\dot{\theta}_{thigh,r}"),
    ("leg_r_dot", r"\dot{\theta}_{leg,r}"),
    ("foot_r_dot", r"\dot{\theta}_{foot,r}"),
    ("thigh_l_dot", r"\dot{\theta}_{thigh,l}"),
    ("leg_l_dot", r"\dot{\theta}_{leg,l}"),
    ("foot_l_dot", r"\dot{\theta}_{foot,l}"),
];

impl Robot for Walker2d {
    const NAME: &'static str = "walker2d-params";
    const MODEL_XML: &'static str = include_str!("../../models/walker2d.xml");
    const FRAME_SKIP: usize = 4;
    const SHAPE: DynamicsShape = DynamicsShape {
        nbody: 8,
        nv: 9,
        ngeom: 8,
    };
    const TASKS: TaskKind = TaskKind::Dynamics {
        n_train: 40,
        n_test: 10,
    };

    fn spec() -> EnvSpec {
        planar_walker_spec(Self::NAME, &OBS, 8, 6, Self::HORIZON)
    }

    fn reset_noise(rng: &mut ChaCha8Rng, qpos: &mut [f64], qvel: &mut [f64]) {
        add_uniform(rng, qpos, 5e-3);
        add_uniform(rng, qvel, 5e-3);
    }

    fn observe(sim: &Sim, obs: &mut [f64]) {
        observe_planar_walker(sim, obs);
    }

    fn outcome(sim: &Sim, _task: &TaskParams, x_before: f64, action: &[f64]) -> (f64, bool) {
        let reward = forward_alive_reward(sim, x_before, action);
        let (z, pitch) = (sim.qpos()[1], sim.qpos()[2]);
        let healthy = 0.8 < z && z < 2.0 && -1.0 < pitch && pitch < 1.0;
        (reward, !healthy)
    }

    fn view(sim: &Sim) -> [f64; 4] {
        let x = sim.qpos()[0];
        [x - 2.0, -0.3, x + 2.0, 1.9]
    }
}
