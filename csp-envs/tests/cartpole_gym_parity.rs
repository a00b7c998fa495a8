//! The cart-pole against Gymnasium's `CartPole-v1`, replayed from `fixtures/cartpole_gym.json`
//! (written by `tools/gym_reference_cartpole.py`). CartPole-v1 is our cart-pole with
//! `force_mag = 10`, `length = 0.5` and actions `±1`; from Gymnasium's reset state the f64
//! states must agree bit for bit at every step, and so must the rewards and terminations.

use csp_envs::Env;
use csp_envs::cartpole::{Cartpole, CartpoleTask};
use serde::Deserialize;

#[derive(Deserialize)]
struct Fixture {
    episodes: Vec<Episode>,
}

#[derive(Deserialize)]
struct Episode {
    seed: u64,
    initial_state: [f64; 4],
    steps: Vec<Step>,
}

#[derive(Deserialize)]
struct Step {
    action: f64,
    state: [f64; 4],
    reward: f64,
    terminated: bool,
}

#[test]
fn steps_bit_for_bit_like_gymnasium() {
    let f: Fixture = serde_json::from_str(include_str!("fixtures/cartpole_gym.json")).unwrap();
    let mut total = 0;
    for ep in &f.episodes {
        let mut env = Cartpole::new();
        env.set_params(CartpoleTask {
            force_mag: 10.0,
            length: 0.5,
        });
        env.set_state(ep.initial_state);
        let mut obs = [0.0; 4];
        let mut truncated = false;
        for (t, s) in ep.steps.iter().enumerate() {
            let r = env.step(&[s.action], &mut obs);
            truncated = r.truncated;
            assert_eq!(obs, s.state, "seed {} step {t}", ep.seed);
            assert_eq!(
                (r.reward, r.terminated),
                (s.reward, s.terminated),
                "seed {} step {t}",
                ep.seed
            );
            total += 1;
        }
        // Our horizon (200) truncates where Gymnasium's TimeLimit (500) does not.
        let last = ep.steps.last().unwrap();
        assert_eq!(truncated, ep.steps.len() == 200 && !last.terminated);
    }
    // Two balanced episodes of 200 steps and two falls.
    assert!(total > 400, "{total}");
}
