//! The MuJoCo families step bit for bit like Gymnasium's environments.
//!
//! `tools/gym_reference_mujoco.py` ran Gymnasium 1.4 (MuJoCo 3.17) on the same model files with
//! the same frame skips, task parameters and actions, and recorded, per step, qpos, qvel, the
//! spec's observation and reward, Gymnasium's own reward and the termination flag into
//! `tests/fixtures/mujoco_*.json` (floats as exact repr strings). Each episode here starts from
//! the recorded reset state and replays the recorded actions; every number must be equal to the
//! last bit.
#![cfg(feature = "mujoco")]

use csp_envs::mujoco::half_cheetah::HalfCheetah;
use csp_envs::mujoco::hopper::Hopper;
use csp_envs::mujoco::inverted_double_pendulum::InvertedDoublePendulum;
use csp_envs::mujoco::walker2d::Walker2d;
use csp_envs::mujoco::{MujocoEnv, Robot, TaskKind};
use csp_envs::{Env, Task};
use serde_json::Value;

fn fixture(name: &str) -> Value {
    let path = format!("{}/tests/fixtures/{name}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn num(v: &Value) -> f64 {
    let s = v
        .as_str()
        .unwrap_or_else(|| panic!("expected a float string, got {v}"));
    s.parse().unwrap_or_else(|e| panic!("bad float `{s}`: {e}"))
}

fn nums(v: &Value) -> Vec<f64> {
    v.as_array().expect("an array").iter().map(num).collect()
}

/// The recorded task with its float strings turned into JSON numbers (exact f64 values).
fn task(v: &Value) -> Task {
    fn convert(v: &Value) -> Value {
        match v {
            Value::String(_) => Value::from(num(v)),
            Value::Array(a) => Value::Array(a.iter().map(convert).collect()),
            Value::Object(o) => {
                Value::Object(o.iter().map(|(k, x)| (k.clone(), convert(x))).collect())
            }
            other => other.clone(),
        }
    }
    match convert(v) {
        Value::Object(m) => Task(m),
        other => panic!("task must be an object, got {other}"),
    }
}

fn assert_bits(what: &str, ours: &[f64], theirs: &[f64]) {
    assert_eq!(ours.len(), theirs.len(), "{what}: length");
    for (i, (a, b)) in ours.iter().zip(theirs).enumerate() {
        assert!(
            a.to_bits() == b.to_bits(),
            "{what}[{i}]: ours {a:e} ({:#018x}), Gymnasium {b:e} ({:#018x})",
            a.to_bits(),
            b.to_bits()
        );
    }
}

/// Replays every episode of `file`; returns the number of steps compared.
fn replay<R: Robot>(file: &str) -> usize {
    let doc = fixture(file);
    assert_eq!(doc["family"], R::NAME);
    assert_eq!(doc["mujoco"], "3.17.0");
    assert_eq!(doc["frame_skip"].as_u64(), Some(R::FRAME_SKIP as u64));
    let dynamics = matches!(R::TASKS, TaskKind::Dynamics { .. });
    let mut env = MujocoEnv::<R>::new().expect("model compiles");
    let n_obs = env.spec().obs_dim;
    let mut obs = vec![0.0; n_obs];
    let mut compared = 0;
    for (e, ep) in doc["episodes"].as_array().unwrap().iter().enumerate() {
        env.set_task(&task(&ep["task"]))
            .expect("recorded task is valid");
        env.reset_to_state(&nums(&ep["qpos"]), &nums(&ep["qvel"]), &mut obs)
            .unwrap();
        assert_bits(&format!("episode {e} reset obs"), &obs, &nums(&ep["obs"]));
        for (t, step) in ep["steps"].as_array().unwrap().iter().enumerate() {
            let at = format!("{} episode {e} step {t}", R::NAME);
            let r = env.step(&nums(&step["action"]), &mut obs);
            assert_bits(
                &format!("{at} qpos"),
                env.sim().qpos(),
                &nums(&step["qpos"]),
            );
            assert_bits(
                &format!("{at} qvel"),
                env.sim().qvel(),
                &nums(&step["qvel"]),
            );
            assert_bits(&format!("{at} obs"), &obs, &nums(&step["obs"]));
            assert_bits(
                &format!("{at} reward"),
                &[r.reward],
                &[num(&step["reward"])],
            );
            let terminated = step["terminated"].as_bool().unwrap();
            assert_eq!(r.terminated, terminated, "{at} terminated");
            if dynamics && !terminated {
                // Where the spec's reward and Gymnasium v5's agree, they agree to the bit.
                assert_bits(
                    &format!("{at} gym reward"),
                    &[r.reward],
                    &[num(&step["gym_reward"])],
                );
            }
            compared += 1;
        }
    }
    compared
}

#[test]
fn hopper_steps_like_gymnasium() {
    assert_eq!(replay::<Hopper>("mujoco_hopper.json"), 300);
}

#[test]
fn walker2d_steps_like_gymnasium() {
    assert_eq!(replay::<Walker2d>("mujoco_walker2d.json"), 300);
}

#[test]
fn inverted_double_pendulum_steps_like_gymnasium() {
    assert_eq!(
        replay::<InvertedDoublePendulum>("mujoco_inverted_double_pendulum.json"),
        300
    );
}

#[test]
fn half_cheetah_steps_like_gymnasium() {
    assert_eq!(replay::<HalfCheetah>("mujoco_half_cheetah.json"), 300);
}
