//! The lunar lander against Gymnasium's (`LunarLander-v3`, continuous, Box2D 2.3.10), replayed
//! from `fixtures/lunar_lander_gym.json` (written by `tools/gym_reference_box2d.py`): the same
//! gravity, terrain, initial force, dispersions and actions.
//!
//! Box2D 2.4 (box2d-rs) and 2.3 agree to f32 rounding until a leg's revolute joint meets its
//! limit (about step 14), where the two versions' limit solvers part; the gap then grows
//! slowly, and contacts amplify it. The bounds below are what this port reaches, with about 2x
//! headroom over the largest difference seen in the fixture; `print_parity` shows the numbers.

use csp_envs::lunar_lander::{LunarLander, LunarLanderTask, ResetDraw};
use serde::Deserialize;

#[derive(Deserialize)]
struct Fixture {
    episodes: Vec<Episode>,
}

#[derive(Deserialize)]
struct Episode {
    gravity: f64,
    seed: u64,
    policy: String,
    heights: [f64; 12],
    force: [f64; 2],
    reset_dispersion: [f64; 2],
    reset_obs: Vec<f64>,
    steps: Vec<Step>,
}

#[derive(Deserialize)]
struct Step {
    action: [f64; 2],
    dispersion: [f64; 2],
    obs: Vec<f64>,
    reward: f64,
    terminated: bool,
}

/// Largest differences over one window of steps: observation components 0..6 (position,
/// velocity, angle, angular velocity in Gymnasium's normalised units) and the reward.
#[derive(Debug, Default, Clone, Copy)]
struct Gap {
    obs: f64,
    reward: f64,
}

struct Replay {
    name: String,
    /// Steps 0..10 (reset step included), 0..50, and the whole flight before Gymnasium's first
    /// leg contact.
    first10: Gap,
    first50: Gap,
    flight: Gap,
    flight_steps: usize,
    /// (ours, Gymnasium's) step of termination by a crash, if within the recording.
    crash: Option<(Option<usize>, usize)>,
    /// (ours, Gymnasium's) step of falling asleep after landing; ours continues past the
    /// recording with Gymnasium's heuristic and no dispersion.
    sleep: Option<(Option<usize>, usize)>,
}

fn replay(ep: &Episode) -> Replay {
    let mut env = LunarLander::new();
    env.set_params(LunarLanderTask {
        gravity: ep.gravity,
    })
    .unwrap();
    let mut obs = [0.0; 8];
    let draw = ResetDraw {
        heights: ep.heights,
        force: ep.force,
    };
    env.reset_to(&draw, ep.reset_dispersion, &mut obs);
    let gap = |ours: &[f64], gym: &[f64]| -> f64 {
        ours[..6]
            .iter()
            .zip(&gym[..6])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    };
    let mut r = Replay {
        name: format!("g {} seed {} {}", ep.gravity, ep.seed, ep.policy),
        first10: Gap {
            obs: gap(&obs, &ep.reset_obs),
            reward: 0.0,
        },
        first50: Gap::default(),
        flight: Gap::default(),
        flight_steps: 0,
        crash: None,
        sleep: None,
    };
    r.first50 = r.first10;
    r.flight = r.first10;
    let mut in_flight = true;
    let mut our_end = None;
    for (t, s) in ep.steps.iter().enumerate() {
        let res = env.step_with_dispersion(&s.action, s.dispersion, &mut obs);
        let g = Gap {
            obs: gap(&obs, &s.obs),
            reward: (res.reward - s.reward).abs(),
        };
        let widen = |w: &mut Gap| {
            w.obs = w.obs.max(g.obs);
            w.reward = w.reward.max(g.reward);
        };
        in_flight &= s.obs[6] == 0.0 && s.obs[7] == 0.0 && !s.terminated;
        if t + 1 < 10 {
            widen(&mut r.first10);
        }
        if t + 1 < 50 {
            widen(&mut r.first50);
        }
        if in_flight {
            widen(&mut r.flight);
            r.flight_steps = t + 1;
        }
        if res.terminated && our_end.is_none() {
            our_end = Some(t);
        }
        if s.terminated && s.reward == -100.0 {
            r.crash = Some((our_end, t));
        }
        if s.terminated && s.reward == 100.0 {
            let mut act = [0.0; 2];
            for extra in 1..=300 {
                if our_end.is_some() {
                    break;
                }
                csp_envs::lunar_lander::heuristic(&obs, &mut act);
                if env
                    .step_with_dispersion(&act, [0.0; 2], &mut obs)
                    .terminated
                {
                    our_end = Some(t + extra);
                }
            }
            r.sleep = Some((our_end, t));
        }
    }
    r
}

fn replays() -> Vec<Replay> {
    let f: Fixture = serde_json::from_str(include_str!("fixtures/lunar_lander_gym.json")).unwrap();
    assert_eq!(f.episodes.len(), 4);
    f.episodes.iter().map(replay).collect()
}

/// (window, largest observation difference, largest reward difference) allowed.
const BOUNDS: [(&str, f64, f64); 3] = [
    ("first 10 steps", 5e-4, 1e-2),
    ("first 50 steps", 1e-2, 0.2),
    ("flight until the first leg contact", 0.06, 2.0),
];

#[test]
fn stays_close_to_gymnasium() {
    for r in replays() {
        for ((window, max_obs, max_reward), gap) in
            BOUNDS.iter().zip([r.first10, r.first50, r.flight])
        {
            assert!(
                gap.obs <= *max_obs && gap.reward <= *max_reward,
                "{}: {window}: {gap:?} beyond ({max_obs}, {max_reward})",
                r.name
            );
        }
        assert!(
            r.flight_steps >= 120,
            "{}: flight of {} steps",
            r.name,
            r.flight_steps
        );
    }
}

/// Where Gymnasium's lander crashed (the open-loop probe episodes), ours crashes on the very
/// same step.
#[test]
fn crashes_on_the_same_step() {
    let crashes: Vec<_> = replays().into_iter().filter_map(|r| r.crash).collect();
    assert_eq!(crashes.len(), 2);
    for (ours, gym) in crashes {
        assert_eq!(ours, Some(gym));
    }
}

/// Where Gymnasium's lander landed and fell asleep (+100), ours does too, at most 30 steps
/// later (0.6 s: the settling after touchdown differs).
#[test]
fn lands_and_sleeps_like_gymnasium() {
    let sleeps: Vec<_> = replays().into_iter().filter_map(|r| r.sleep).collect();
    assert_eq!(sleeps.len(), 2);
    for (ours, gym) in sleeps {
        let ours = ours.expect("our lander never fell asleep");
        assert!(ours.abs_diff(gym) <= 30, "ours {ours}, Gymnasium {gym}");
    }
}

#[test]
fn print_parity() {
    for r in replays() {
        println!(
            "{}: first 10 steps {:?}, first 50 {:?}, flight ({} steps) {:?}, crash {:?}, \
             sleep {:?}",
            r.name, r.first10, r.first50, r.flight_steps, r.flight, r.crash, r.sleep
        );
    }
}
