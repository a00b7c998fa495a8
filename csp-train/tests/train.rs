//! End-to-end tests of the trainer: learning on a trivial task, same-seed determinism, exact
//! resume, NaN stop, and a short smoke run per compiled-in family and actor.

use csp_envs::{Env, EnvError, EnvSpec, StepResult, Task, TaskFamily, TaskSet};
use csp_train::config::{PolicyKind, Setting, TrainConfig, family_defaults};
use csp_train::inference::model::CspModel;
use csp_train::nets::params::HostTensors;
use csp_train::run::trainer::Trainer;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A trivial contextual task: the observation is the task's target `c`, the reward
/// `-(a - c)^2` per step for 10 steps (best return 0).
struct TargetFamily;

struct TargetEnv {
    spec: EnvSpec,
    c: f64,
    steps: usize,
}

fn target_spec() -> EnvSpec {
    EnvSpec::one_dimensional("target", "c", 10)
}

impl Env for TargetEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn set_task(&mut self, task: &Task) -> Result<(), EnvError> {
        self.c = task.0["c"].as_f64().unwrap();
        Ok(())
    }
    fn reset(&mut self, _seed: u64, obs: &mut [f64]) {
        self.steps = 0;
        obs[0] = self.c;
    }
    fn step(&mut self, action: &[f64], obs: &mut [f64]) -> StepResult {
        self.steps += 1;
        obs[0] = self.c;
        let a = action[0].clamp(-1.0, 1.0);
        StepResult {
            reward: -(a - self.c).powi(2),
            terminated: false,
            truncated: self.steps >= 10,
        }
    }
    fn scene(&self) -> csp_envs::scene::Scene {
        csp_envs::scene::Scene {
            shapes: vec![],
            view: [0.0, 0.0, 1.0, 1.0],
            background: [255, 255, 255],
        }
    }
}

impl TaskFamily for TargetFamily {
    fn name(&self) -> &'static str {
        "target"
    }
    fn spec(&self) -> EnvSpec {
        target_spec()
    }
    fn make_env(&self) -> Result<Box<dyn Env>, EnvError> {
        Ok(Box::new(TargetEnv {
            spec: target_spec(),
            c: 0.0,
            steps: 0,
        }))
    }
    fn sample_tasks(&self, seed: u64) -> TaskSet {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut t = |n: usize| -> Vec<Task> {
            (0..n)
                .map(|_| {
                    serde_json::from_value(serde_json::json!({"c": rng.random_range(-0.5..0.5)}))
                        .unwrap()
                })
                .collect()
        };
        let train = t(8);
        let test = t(4);
        TaskSet { train, test }
    }
}

/// Small networks and short schedules: a run of seconds in the dev profile.
fn tiny(c: TrainConfig) -> TrainConfig {
    c.shrunk_for_tests()
}

fn target_config() -> TrainConfig {
    let mut c = tiny(family_defaults("cartpole-fl-ood", Setting::Cpu).unwrap());
    c.env = "target".into();
    c.discount = 0.9;
    c
}

/// Metrics without the wall-clock columns.
fn timeless(t: &Trainer) -> Vec<Vec<Option<f64>>> {
    let skip = ["wall_s", "collect_steps_per_s", "ms_per_grad_step"];
    t.metrics()
        .rows
        .iter()
        .map(|r| {
            csp_train::run::metrics::COLUMNS
                .iter()
                .zip(&r.values)
                .filter(|(c, _)| !skip.contains(c))
                .map(|(_, v)| *v)
                .collect()
        })
        .collect()
}

fn params(t: &Trainer) -> HostTensors {
    t.learner.ps.to_host("").unwrap()
}

#[test]
fn learns_a_trivial_contextual_task() {
    let dir = tempfile::tempdir().unwrap();
    let mut c = target_config();
    c.iterations = 20;
    // 150: with the actor loss training the encoder too (the default), 100 steps per
    // iteration ended at -1.17, short of the bar (z detached reached it).
    c.train_steps_per_iteration = 150;
    c.batch_size = 64;
    c.schedule_iterations = 6;
    c.l0_target_ratio = 0.05;
    let mut t = Trainer::create_with_family(c, dir.path(), Box::new(TargetFamily)).unwrap();
    t.progress = false;
    t.verbose = false;
    let first = t.evaluate_set(0, true).unwrap().mean_return;
    let s = t.run().unwrap();
    let last = s.last_test_return.unwrap();
    assert!(
        first < -2.0,
        "the untrained policy already solves the task ({first})"
    );
    assert!(
        last > -1.0,
        "deployed test return {last} (before training {first}) did not reach -1 (best 0)"
    );

    // Model selection: the kept model is the last of the eligible iterations (trained at the
    // schedules' final values: iteration >= 6 here) with the best train-task return, and a
    // run directory resolves to it.
    let train: Vec<f64> = t
        .metrics()
        .rows
        .iter()
        .map(|r| r.get("train_return").unwrap())
        .collect();
    let top = train[6..].iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let at = train.iter().rposition(|&v| v == top).unwrap();
    assert!(at >= 6);
    let best = s.best.expect("a run that evaluated selects a model");
    assert_eq!((best.iteration, best.train_return), (at + 1, top));
    let test_at = t.metrics().rows[at].get("test_return").unwrap();
    assert_eq!(best.test_return, test_at);
    let resolved = csp_train::checkpoint::model_file(dir.path()).unwrap();
    assert!(
        resolved.ends_with(format!("checkpoints/best-{:06}/model.safetensors", at + 1)),
        "{}",
        resolved.display()
    );
    let dirs: Vec<String> = std::fs::read_dir(dir.path().join("checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("best-"))
        .collect();
    assert_eq!(dirs.len(), 1, "older selected models are removed: {dirs:?}");
    let model = CspModel::load(dir.path(), &candle_core::Device::Cpu).unwrap();
    assert_eq!(model.iteration(), at + 1);
}

#[test]
fn same_seed_same_curves_and_weights() {
    let run = || {
        let dir = tempfile::tempdir().unwrap();
        let mut t =
            Trainer::create_with_family(target_config(), dir.path(), Box::new(TargetFamily))
                .unwrap();
        t.progress = false;
        t.verbose = false;
        t.run().unwrap();
        (timeless(&t), params(&t))
    };
    let (m1, p1) = run();
    let (m2, p2) = run();
    assert_eq!(m1, m2);
    assert!(p1 == p2, "same seed gave different weights");
    let dir = tempfile::tempdir().unwrap();
    let mut c = target_config();
    c.seed = 1;
    let mut t = Trainer::create_with_family(c, dir.path(), Box::new(TargetFamily)).unwrap();
    t.progress = false;
    t.run().unwrap();
    assert!(params(&t) != p1, "another seed gave the same weights");
}

fn cartpole_tiny() -> TrainConfig {
    tiny(family_defaults("cartpole-fl-ood", Setting::Cpu).unwrap())
}

#[test]
fn resumed_run_equals_an_uninterrupted_one() {
    let full_dir = tempfile::tempdir().unwrap();
    let mut c = cartpole_tiny();
    c.iterations = 3;
    let mut full = Trainer::create(c.clone(), full_dir.path()).unwrap();
    full.progress = false;
    full.run().unwrap();

    let part_dir = tempfile::tempdir().unwrap();
    c.iterations = 2;
    let mut part = Trainer::create(c, part_dir.path()).unwrap();
    part.progress = false;
    part.run().unwrap();
    drop(part);
    let o = csp_train::config::ConfigOverrides {
        iterations: Some(3),
        ..Default::default()
    };
    let mut resumed = Trainer::resume(part_dir.path(), &o).unwrap();
    assert_eq!(resumed.iteration(), 2);
    resumed.progress = false;
    resumed.run().unwrap();
    assert_eq!(timeless(&resumed), timeless(&full));
    assert!(params(&resumed) == params(&full), "resumed weights differ");
    // Shape-changing overrides are refused.
    let bad = csp_train::config::ConfigOverrides {
        batch_size: Some(7),
        ..Default::default()
    };
    let err = Trainer::resume(part_dir.path(), &bad)
        .unwrap_err()
        .to_string();
    assert!(err.contains("batch_size"), "{err}");
}

#[test]
fn nan_stops_training_with_a_clear_message() {
    let dir = tempfile::tempdir().unwrap();
    let mut c = target_config();
    c.learning_rate = 1e30;
    c.reward_scale = 1e30;
    let mut t = Trainer::create_with_family(c, dir.path(), Box::new(TargetFamily)).unwrap();
    t.progress = false;
    let err = t.run().unwrap_err().to_string();
    assert!(err.contains("not finite"), "{err}");
    assert!(
        err.contains("no checkpoint was written yet") || err.contains("last good checkpoint"),
        "{err}"
    );
}

fn smoke(mut c: TrainConfig) -> Trainer {
    c.iterations = 1;
    c.train_steps_per_iteration = 5;
    let dir = tempfile::tempdir().unwrap().keep();
    let mut t = Trainer::create(c, &dir).unwrap();
    t.progress = false;
    let s = t.run().unwrap();
    assert!(s.last_test_return.unwrap().is_finite());
    for f in ["metrics.csv", "config.toml", "returns.png", "losses.png"] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    t
}

#[test]
fn smoke_cartpole_symbolic_then_export_contract() {
    let t = smoke(cartpole_tiny());
    let m = CspModel::load(t.run_dir(), &candle_core::Device::Cpu).unwrap();
    assert_eq!(m.iteration(), 1);
    let ctx = csp_train::collect_context(&m, &m.test_tasks()[0], 3).unwrap();
    let z = m.posterior_mean(&ctx.transitions).unwrap();
    let f = m
        .deterministic_forward_f64(&z, &[0.0, 0.1, -0.02, 0.3], 1)
        .unwrap();
    assert!(f[0].is_finite());
    std::fs::remove_dir_all(t.run_dir()).unwrap();
}

#[test]
fn a_context_delta_model_carries_its_standardisation_to_export() {
    let mut c = cartpole_tiny();
    c.context_delta = true;
    let t = smoke(c);
    let scale = t.learner.ps.get("encoder_input.scale").unwrap();
    let scale = scale.as_tensor().to_vec1::<f32>().unwrap();
    assert!(
        scale[scale.len() - 4..].iter().all(|&s| s > 1.0),
        "{scale:?}"
    );
    // The exported model infers the trainer's z from the same context.
    let m = CspModel::load(t.run_dir(), &candle_core::Device::Cpu).unwrap();
    let ctx = csp_train::collect_context(&m, &m.test_tasks()[0], 2).unwrap();
    let rows = t.learner.policy.transition_rows(&ctx.transitions);
    let want = t.learner.policy.posterior(&rows).unwrap().0;
    assert_eq!(m.posterior_mean(&ctx.transitions).unwrap(), want);
    std::fs::remove_dir_all(t.run_dir()).unwrap();
    // Without the next observation there is no change of state to carry.
    let mut c = cartpole_tiny();
    c.context_delta = true;
    c.context_next_obs = false;
    assert!(
        c.validate()
            .unwrap_err()
            .to_string()
            .contains("context_next_obs")
    );
}

#[test]
fn smoke_cartpole_mlp_and_single_task() {
    let mut c = cartpole_tiny();
    c.policy = PolicyKind::Mlp;
    let t = smoke(c);
    let err = CspModel::load(t.run_dir(), &candle_core::Device::Cpu)
        .unwrap_err()
        .to_string();
    assert!(err.contains("neural actor"), "{err}");
    std::fs::remove_dir_all(t.run_dir()).unwrap();
    for policy in [PolicyKind::Symbolic, PolicyKind::Mlp] {
        let mut c = cartpole_tiny();
        c.single_task = true;
        c.policy = policy;
        let t = smoke(c);
        assert_eq!(t.tasks().train.len(), 1);
        std::fs::remove_dir_all(t.run_dir()).unwrap();
    }
}

#[test]
fn smoke_lunar_lander() {
    let mut c = tiny(family_defaults("lunarlander-params", Setting::Cpu).unwrap());
    c.initial_steps = 50;
    c.prior_steps = 50;
    c.posterior_steps = 0;
    c.eval_train_tasks = 1;
    let t = smoke(c.clone());
    std::fs::remove_dir_all(t.run_dir()).unwrap();
    c.single_task = true;
    let t = smoke(c);
    std::fs::remove_dir_all(t.run_dir()).unwrap();
}
