//! Hopper-params: Gym's hopper with RK4 at timestep 0.004 and frame_skip 4 (0.016 s per step),
//! random dynamics per task.
//!
//! - Observation (11): `qpos[1..]` (height, torso pitch, thigh, leg, foot) and
//!   `clip(qvel, -10, 10)` (6).
//! - Reward: `(x_after - x_before) / dt + 1 - 1e-3 |a|^2`, the alive bonus on every step,
//!   the terminating one included (rand_param_envs; Gymnasium v5 drops it on that step).
//! - Terminates unless every qpos/qvel entry is finite, `|state[2..]| < 100`, height > 0.7 and
//!   `|pitch| < 0.2`.
//! - Reset: qpos and qvel plus `U(-0.005, 0.005)`.

use super::env::{MujocoEnv, MujocoFamily, Robot, TaskKind, TaskParams, add_uniform};
use super::randomize::DynamicsShape;
use super::{Sim, names, sum_of_squares};
use crate::EnvSpec;
use rand_chacha::ChaCha8Rng;

/// The hopper robot.
#[derive(Debug, Clone, Copy, Default)]
pub struct Hopper;

/// The Hopper-params environment.
pub type HopperEnv = MujocoEnv<Hopper>;
/// The Hopper-params family.
pub type HopperFamily = MujocoFamily<Hopper>;

const OBS: [(&str, &str); 11] = [
    ("z", "z"),
    ("pitch", r"\theta"),
    ("thigh", r"\theta_{thigh}"),
    ("leg", r"\theta_{leg}"),
    ("foot", r"\theta_{foot}"),
    ("x_dot", r"\dot{x}"),
    ("z_dot", r"\dot{z}"),
    ("pitch_dot", r"\dot{\theta}"),
    ("thigh_dot", r"\dot{\theta}_{thigh}"),
    ("leg_dot", r"\dot{\theta}_{leg}"),
    ("foot_dot", r"\dot{\theta}_{foot}"),
];

impl Robot for Hopper {
    const NAME: &'static str = "hopper-params";
    const MODEL_XML: &'static str = include_str!("../../models/hopper.xml");
    const FRAME_SKIP: usize = 4;
    const SHAPE: DynamicsShape = DynamicsShape {
        nbody: 5,
        nv: 6,
        ngeom: 5,
    };
    const TASKS: TaskKind = TaskKind::Dynamics {
        n_train: 40,
        n_test: 10,
    };

    fn spec() -> EnvSpec {
        planar_walker_spec(Self::NAME, &OBS, 5, 3, Self::HORIZON)
    }

    fn reset_noise(rng: &mut ChaCha8Rng, qpos: &mut [f64], qvel: &mut [f64]) {
        add_uniform(rng, qpos, 5e-3);
        add_uniform(rng, qvel, 5e-3);
    }

    fn observe(sim: &Sim, obs: &mut [f64]) {
        observe_planar_walker(sim, obs);
    }

    fn outcome(sim: &Sim, _task: &TaskParams, x_before: f64, action: &[f64]) -> (f64, bool) {
        let (qpos, qvel) = (sim.qpos(), sim.qvel());
        let reward = forward_alive_reward(sim, x_before, action);
        let state_ok = qpos.iter().chain(qvel).all(|x| x.is_finite())
            && qpos[2..]
                .iter()
                .chain(qvel)
                .all(|x| -100.0 < *x && *x < 100.0);
        let (z, pitch) = (qpos[1], qpos[2]);
        let healthy = state_ok && 0.7 < z && -0.2 < pitch && pitch < 0.2;
        (reward, !healthy)
    }

    fn view(sim: &Sim) -> [f64; 4] {
        let x = sim.qpos()[0];
        [x - 2.0, -0.3, x + 2.0, 1.9]
    }
}

/// The spec of a planar walker observing `qpos[1..]` (`n_pos` entries) and clipped `qvel`.
pub(crate) fn planar_walker_spec(
    name: &'static str,
    obs: &[(&str, &str)],
    n_pos: usize,
    action_dim: usize,
    horizon: usize,
) -> EnvSpec {
    let (obs_names, obs_latex) = names(obs);
    let n = obs.len();
    let mut obs_low = vec![f64::NEG_INFINITY; n];
    let mut obs_high = vec![f64::INFINITY; n];
    for i in n_pos..n {
        obs_low[i] = -10.0;
        obs_high[i] = 10.0;
    }
    EnvSpec {
        name,
        obs_dim: n,
        action_dim,
        obs_names,
        obs_latex,
        obs_low,
        obs_high,
        action_low: vec![-1.0; action_dim],
        action_high: vec![1.0; action_dim],
        horizon,
    }
}

/// `qpos[1..]` then `clip(qvel, -10, 10)` (Gymnasium's Hopper/Walker2d `_get_obs`).
pub(crate) fn observe_planar_walker(sim: &Sim, obs: &mut [f64]) {
    let (qpos, qvel) = (sim.qpos(), sim.qvel());
    let n = qpos.len() - 1;
    obs[..n].copy_from_slice(&qpos[1..]);
    for (o, v) in obs[n..n + qvel.len()].iter_mut().zip(qvel) {
        *o = v.clamp(-10.0, 10.0);
    }
}

/// `(forward velocity + 1) - 1e-3 |a|^2`, in Gymnasium's order of operations.
pub(crate) fn forward_alive_reward(sim: &Sim, x_before: f64, action: &[f64]) -> f64 {
    let x_velocity = (sim.qpos()[0] - x_before) / sim.dt();
    (x_velocity + 1.0) - 1e-3 * sum_of_squares(action)
}
