//! One gradient step with the symbolic network's fused CPU operation equals, within rounding,
//! the same step through candle's autograd: same batch, same noise, same initial agent.
//!
//! Compared: the step's losses (forward passes), the actor's gradient norm (the backward
//! pass, before clipping) and every parameter after the update. Adam's first update is
//! `lr * g / |g|` for every element, so where a gradient element is rounding-sized its sign,
//! and with it a `2 lr` change, can differ (the critics' too: their targets read the
//! actor): the parameters are compared as the share of elements that moved differently.

use candle_core::{DType, Device};
use csp_envs::EnvSpec;
use csp_train::config::{Setting, family_defaults};
use csp_train::nets::actor::Actor;
use csp_train::nets::noise::Noise;
use csp_train::rollout::collect::TaskBuffers;
use csp_train::sac::learner::Learner;
use csp_train::sac::schedule;
use csp_train::sac::step::{StepBatch, StepParams, StepStats};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The first step's statistics and the agent's parameters after it, with the fused symbolic
/// network or with autograd.
fn one_step(
    family: &str,
    obs: usize,
    act: usize,
    fused: bool,
) -> (StepStats, Vec<(String, Vec<f32>)>) {
    let dev = Device::Cpu;
    let cfg = family_defaults(family, Setting::Cpu).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let tasks = csp_envs::TaskSet {
        train: Vec::new(),
        test: Vec::new(),
    };
    let mut learner = Learner::new(
        &cfg,
        &EnvSpec::unbounded("fused-step", obs, act),
        &tasks,
        &dev,
        &mut rng,
    )
    .unwrap();
    if !fused {
        let Actor::Symbolic(sym) = &mut learner.policy.actor else {
            panic!("the CPU setting's actor is symbolic");
        };
        sym.net = sym.net.clone().autograd_only();
    }
    let buffers = TaskBuffers::random(
        cfg.meta_batch,
        obs,
        act,
        300,
        &mut ChaCha8Rng::seed_from_u64(1),
    );
    let layout = learner.policy.encoder.as_ref().map(|e| e.layout());
    let params = StepParams::from_config(&cfg);
    let sched = schedule::at(
        5,
        cfg.schedule_iterations,
        cfg.temperature_target,
        cfg.l0_target_ratio,
    );
    let mut noise_rng = ChaCha8Rng::seed_from_u64(2);
    let stats = {
        let batch = StepBatch::sample(
            &buffers,
            cfg.meta_batch,
            cfg.batch_size,
            cfg.context_draw(),
            layout,
            &mut rng,
            &dev,
        )
        .unwrap();
        let mut noise = Noise {
            rng: &mut noise_rng,
            device: &dev,
        };
        learner
            .train_step(&batch, &params, sched, &mut noise)
            .unwrap()
    };
    let params: Vec<(String, Vec<f32>)> = learner
        .ps
        .iter()
        .map(|(name, v)| {
            let t = v
                .as_tensor()
                .flatten_all()
                .unwrap()
                .to_dtype(DType::F32)
                .unwrap();
            (name.clone(), t.to_vec1::<f32>().unwrap())
        })
        .collect();
    (stats, params)
}

fn fused_step_matches_autograd(family: &str, obs: usize, act: usize) {
    let (sf, fused) = one_step(family, obs, act, true);
    let (sr, reference) = one_step(family, obs, act, false);
    let close = |what: &str, a: f64, b: f64| {
        assert!(
            (a - b).abs() <= 1e-4 * b.abs().max(1e-3),
            "{family}: {what} {a} (fused) vs {b} (autograd)"
        );
    };
    close("actor loss", sf.actor_loss, sr.actor_loss);
    close("penalty", sf.penalty, sr.penalty);
    close("critic loss", sf.q_loss, sr.q_loss);
    close("log pi", sf.log_pi, sr.log_pi);
    close(
        "actor gradient norm",
        sf.actor_grad_norm,
        sr.actor_grad_norm,
    );
    // Adam's first update moves an element by about `lr` either way: what counts is whether
    // the two steps moved it the same way (differences far below `lr` are rounding).
    let lr = family_defaults(family, Setting::Cpu).unwrap().learning_rate as f32;
    let (mut flipped, mut total, mut actor) = (0usize, 0usize, 0usize);
    for ((name, a), (name_b, b)) in fused.iter().zip(&reference) {
        assert_eq!(name, name_b);
        flipped += a
            .iter()
            .zip(b)
            .filter(|(x, y)| (*x - *y).abs() > 0.1 * lr)
            .count();
        total += a.len();
        actor += usize::from(name.starts_with("actor."));
    }
    assert!(actor > 0, "the comparison must reach the actor");
    let share = flipped as f64 / total as f64;
    eprintln!(
        "{family}: {flipped} of {total} parameter elements moved differently ({:.3} %)",
        100.0 * share
    );
    assert!(
        share < 0.01,
        "{family}: {flipped} of {total} parameter elements moved differently"
    );
}

#[test]
fn a_lunar_lander_step_fused_equals_autograd() {
    fused_step_matches_autograd("lunarlander-params", 8, 2);
}

#[test]
fn a_half_cheetah_step_fused_equals_autograd() {
    fused_step_matches_autograd("cheetah-vel-ood", 20, 6);
}
