//! Every family the registry builds passes `csp_envs::check::conformance`, and the registry
//! keeps the spec's task counts. The MuJoCo families join automatically when the crate is
//! built with `--features mujoco`; without it their names must say how to enable them.

use csp_envs::check::{Policy, conformance, probe_action};
use csp_envs::{EnvError, FAMILY_NAMES, family};

/// The spec's train and test task counts (`docs/environments.md`).
const TASK_COUNTS: [(&str, usize, usize); 6] = [
    ("cartpole-fl-ood", 40, 10),
    ("lunarlander-params", 40, 10),
    ("hopper-params", 40, 10),
    ("walker2d-params", 40, 10),
    ("invdoublependulum-params", 40, 10),
    ("cheetah-vel-ood", 50, 15),
];

/// A PD rule that keeps the pole up (so the horizon is reached).
fn balance_pole(obs: &[f64], action: &mut [f64]) {
    let [x, x_dot, theta, theta_dot] = [obs[0], obs[1], obs[2], obs[3]];
    action[0] = (10.0 * theta + 2.0 * theta_dot + 0.1 * x + 0.3 * x_dot).clamp(-1.0, 1.0);
}

/// Gymnasium's heuristic aimed at hovering 0.5 (normalised) above the pad instead of landing,
/// so the episode runs to the horizon.
fn hover_lander(obs: &[f64], action: &mut [f64]) {
    let angle_targ = (obs[0] * 0.5 + obs[2]).clamp(-0.4, 0.4);
    let angle_todo = (angle_targ - obs[4]) * 0.5 - obs[5];
    let hover_todo = (0.5 - obs[1]) * 0.5 - obs[3] * 0.5;
    action[0] = (hover_todo * 20.0 - 1.0).clamp(-1.0, 1.0);
    action[1] = (-angle_todo * 20.0).clamp(-1.0, 1.0);
}

/// Holds every actuated hinge of a planar walker at angle 0 (stiff legs under the torso) with
/// a PD rule of gain `p`; `joints` is where the hinge angles start in the observation
/// (`qpos[1:]`: height, torso angle, hinges), `vels` where their velocities start.
fn stand(obs: &[f64], action: &mut [f64], p: f64, joints: usize, vels: usize) {
    for (i, a) in action.iter_mut().enumerate() {
        *a = (-p * obs[joints + i] - 0.1 * p * obs[vels + i]).clamp(-1.0, 1.0);
    }
}

fn stand_hopper(obs: &[f64], action: &mut [f64]) {
    stand(obs, action, 5.0, 2, 8);
}

/// The walker also leans its hips against the torso's tilt (gains found by trying a few).
fn stand_walker(obs: &[f64], action: &mut [f64]) {
    stand(obs, action, 20.0, 2, 11);
    for hip in [0, 3] {
        action[hip] = (action[hip] - 10.0 * obs[1] - obs[10]).clamp(-1.0, 1.0);
    }
}

/// Open-loop probe actions (for families without a horizon-keeping policy here).
fn probe(_obs: &[f64], action: &mut [f64]) {
    for (k, a) in action.iter_mut().enumerate() {
        *a = probe_action(0, k);
    }
}

fn policy(name: &str) -> Policy<'static> {
    match name {
        "cartpole-fl-ood" => &balance_pole,
        "lunarlander-params" => &hover_lander,
        "hopper-params" => &stand_hopper,
        "walker2d-params" => &stand_walker,
        _ => &probe,
    }
}

#[test]
fn every_available_family_conforms() {
    let mut checked = Vec::new();
    for name in FAMILY_NAMES {
        let fam = match family(name) {
            Ok(f) => f,
            Err(e @ EnvError::MujocoDisabled { .. }) if !cfg!(feature = "mujoco") => {
                let msg = e.to_string();
                assert!(
                    msg.contains("cargo xtask mujoco") && msg.contains("--features mujoco"),
                    "{msg}"
                );
                continue;
            }
            Err(e) => panic!("{name}: {e}"),
        };
        let report = conformance(fam.as_ref(), policy(name)).unwrap_or_else(|v| panic!("{v}"));
        println!("{report:?}");
        // All but the double pendulum have a horizon-keeping policy here (the cheetah never
        // terminates): truncation was seen.
        if name != "invdoublependulum-params" {
            assert!(report.reached_horizon, "{report:?}");
        }
        checked.push(name);
    }
    assert!(checked.contains(&"cartpole-fl-ood") && checked.contains(&"lunarlander-params"));
}

#[test]
fn task_counts_are_the_specs() {
    for (name, n_train, n_test) in TASK_COUNTS {
        let Ok(fam) = family(name) else { continue };
        let set = fam.sample_tasks(42);
        assert_eq!(
            (set.train.len(), set.test.len()),
            (n_train, n_test),
            "{name}"
        );
    }
}

#[test]
fn unknown_family_lists_the_valid_names() {
    let err = family("cartpole").err().unwrap().to_string();
    for name in FAMILY_NAMES {
        assert!(err.contains(name), "{err}");
    }
}

#[test]
fn users_name_tasks_by_index_or_parameters() {
    let fam = family("cartpole-fl-ood").unwrap();
    let set = fam.sample_tasks(0);
    assert_eq!(set.pick("test:3").unwrap(), set.test[3]);
    assert_eq!(set.pick(" train : 0 ").unwrap(), set.train[0]);
    let own = set.pick(r#"{"force_mag": 6.0, "length": 0.75}"#).unwrap();
    let mut env = fam.make_env().unwrap();
    env.set_task(&own).unwrap();
    for bad in ["test:10", "valid:1", "test", "{force_mag: 6}", "train:-1"] {
        let err = set.pick(bad).unwrap_err().to_string();
        assert!(err.contains(bad.trim()) && err.contains("train:N"), "{err}");
    }
}
