//! Does the context choose the policy? The ablation and the context columns of `metrics.csv`
//! on a family where it must: two kinds of task whose best actions have opposite signs, told
//! apart only by the rewards in the context.

use csp_envs::{Env, EnvError, EnvSpec, StepResult, Task, TaskFamily, TaskSet};
use csp_train::config::{
    ConfigOverrides, ContextSource, PolicyKind, Setting, TrainConfig, family_defaults, resolve,
};
use csp_train::inference::ablation::context_ablation;
use csp_train::inference::cross::{CrossMatrix, cross_matrix};
use csp_train::rollout::evaluate::Protocol;
use csp_train::run::trainer::Trainer;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Reward `sign * (a + 0.5)` per step for 10 steps: the observation is always 0, so only z can
/// tell the policy which way to push (best return +15 or +5, the wrong sign's 20 less), and
/// every reward tells the encoder the sign, whatever the action. With `inert`, the reward is
/// `a + 0.5` whatever the sign: the tasks differ in a parameter nothing can observe.
struct SignFamily {
    inert: bool,
}

struct SignEnv {
    spec: EnvSpec,
    sign: f64,
    inert: bool,
    steps: usize,
}

fn sign_spec() -> EnvSpec {
    EnvSpec::one_dimensional("sign", "x", 10)
}

impl Env for SignEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn set_task(&mut self, task: &Task) -> Result<(), EnvError> {
        self.sign = task.0["sign"].as_f64().unwrap();
        Ok(())
    }
    fn reset(&mut self, _seed: u64, obs: &mut [f64]) {
        self.steps = 0;
        obs[0] = 0.0;
    }
    fn step(&mut self, action: &[f64], obs: &mut [f64]) -> StepResult {
        self.steps += 1;
        obs[0] = 0.0;
        StepResult {
            reward: if self.inert { 1.0 } else { self.sign } * (action[0].clamp(-1.0, 1.0) + 0.5),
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

impl TaskFamily for SignFamily {
    fn name(&self) -> &'static str {
        "sign"
    }
    fn spec(&self) -> EnvSpec {
        sign_spec()
    }
    fn make_env(&self) -> Result<Box<dyn Env>, EnvError> {
        Ok(Box::new(SignEnv {
            spec: sign_spec(),
            sign: 1.0,
            inert: self.inert,
            steps: 0,
        }))
    }
    fn sample_tasks(&self, _seed: u64) -> TaskSet {
        let tasks = |n: usize| -> Vec<Task> {
            (0..n)
                .map(|i| {
                    let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
                    serde_json::from_value(serde_json::json!({ "sign": sign })).unwrap()
                })
                .collect()
        };
        TaskSet {
            train: tasks(20),
            test: tasks(4),
        }
    }
}

fn sign_config() -> TrainConfig {
    let mut c = family_defaults("cartpole-fl-ood", Setting::Cpu)
        .unwrap()
        .shrunk_for_tests();
    c.env = "sign".into();
    c.discount = 0.9;
    c.iterations = 8;
    c.train_steps_per_iteration = 100;
    c.learning_rate = 0.003;
    c.schedule_iterations = 4;
    c.l0_target_ratio = 0.05;
    c.eval_train_tasks = 10;
    c
}

fn train(c: TrainConfig, family: SignFamily) -> (tempfile::TempDir, Trainer) {
    let dir = tempfile::tempdir().unwrap();
    let mut t = Trainer::create_with_family(c, dir.path(), Box::new(family)).unwrap();
    t.progress = false;
    t.verbose = false;
    t.run().unwrap();
    (dir, t)
}

/// The protocol the tests score with: 2 runs per task or cell, 2 prior trajectories.
fn protocol<'a>(t: &'a Trainer, family: &'a SignFamily) -> Protocol<'a> {
    Protocol {
        model: &t.learner.policy,
        family,
        runs: 2,
        n_prior: 2,
    }
}

fn ablate(t: &Trainer) -> csp_train::inference::ablation::ContextAblation {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let family = SignFamily { inert: false };
    context_ablation(&protocol(t, &family), t.tasks(), &mut rng).unwrap()
}

fn cross(t: &Trainer, inert: bool) -> CrossMatrix {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let family = SignFamily { inert };
    let m = cross_matrix(&protocol(t, &family), &t.tasks().test, &mut rng).unwrap();
    eprintln!("{}", m.report());
    m
}

#[test]
fn own_context_beats_the_far_tasks_context_when_the_best_actions_differ_in_sign() {
    let (_dir, t) = train(sign_config(), SignFamily { inert: false });
    let r = ablate(&t);
    eprintln!("{}", r.report());
    // Own z: the right sign (return near 10 on average); far z: the other sign's task (near
    // -10).
    assert!(r.mean[0] > 7.0, "own-context return {}", r.mean[0]);
    assert!(
        r.own_minus_far.mean > 10.0,
        "own - far {:?}",
        r.own_minus_far
    );
    // Neighbouring test tasks alternate in sign, so the shuffled z is always the wrong one.
    assert!(
        r.own_minus_shuffled.mean > 10.0,
        "{:?}",
        r.own_minus_shuffled
    );
    // The cross matrix: test tasks alternate in sign, so half of each row's formulas push the
    // wrong way. Beyond the task's and the formula's own effects, the diagonal keeps
    // 10 * 4 / 3 = 13.3 for a perfect policy, and the other same-sign task's formula does no
    // better than the task's own.
    let m = cross(&t, false);
    assert!(m.own_gain_mean.mean > 8.0, "{:?}", m.own_gain_mean);
    for (k, d) in m.best_other_minus_own.iter().enumerate() {
        assert!(
            *d < 3.0,
            "task {k}: another test task's z is {d} better than its own"
        );
    }
    // z tells the two kinds of task apart, in training too.
    assert!(r.probe_r2.unwrap() > 0.8, "probe {:?}", r.probe_r2);
    let last = t.metrics().rows.last().unwrap();
    assert!(last.get("z_probe_r2").unwrap() > 0.8, "{:?}", last);
    assert!(last.get("z_between_within").unwrap() > 10.0, "{:?}", last);
}

#[test]
fn a_collapsed_encoder_reads_as_a_probe_r2_near_zero() {
    // The task parameter changes nothing: whatever the encoder does with the context, z
    // cannot carry the task, and the probe must say so.
    let mut c = sign_config();
    c.iterations = 3;
    let (_dir, t) = train(c, SignFamily { inert: true });
    for row in &t.metrics().rows {
        let r2 = row.get("z_probe_r2").unwrap();
        let ratio = row.get("z_between_within").unwrap();
        eprintln!("probe R^2 {r2:.3}, between/within {ratio:.3}");
        assert!(r2 < 0.2, "probe R^2 of a collapsed encoder: {r2}");
    }
    // Every formula does the same on every task (the tasks differ in nothing the reward
    // sees), so the cross matrix's diagonal keeps nothing beyond its rows and columns.
    let m = cross(&t, true);
    assert!(m.own_gain_mean.mean.abs() < 2.0, "{:?}", m.own_gain_mean);
}

#[test]
fn the_oracle_context_gives_z_from_the_task_and_trains() {
    let mut c = sign_config();
    c.context = ContextSource::Oracle;
    let (_dir, t) = train(c, SignFamily { inert: false });
    let model = &t.learner.policy;
    assert!(model.encoder.is_none());
    assert_eq!(model.latent_dim, 1);
    assert_eq!(
        model.oracle_z(&t.tasks().train[0]).unwrap(),
        Some(vec![1.0])
    );
    assert_eq!(
        model.oracle_z(&t.tasks().train[1]).unwrap(),
        Some(vec![-1.0])
    );
    let r = ablate(&t);
    eprintln!("{}", r.report());
    assert!(r.own_minus_far.mean > 10.0, "{:?}", r.own_minus_far);
    // No encoder, no context columns.
    assert_eq!(t.metrics().rows.last().unwrap().get("z_probe_r2"), None);
}

#[test]
fn actor_z_grad_sends_the_actor_loss_into_the_encoder() {
    let encoder_after = |actor_z_grad: bool| {
        let mut c = sign_config();
        c.iterations = 1;
        c.train_steps_per_iteration = 5;
        c.actor_z_grad = actor_z_grad;
        let (_dir, t) = train(c, SignFamily { inert: false });
        let host = t.learner.ps.to_host("encoder.").unwrap();
        let names: Vec<String> = host.names().cloned().collect();
        names
            .iter()
            .flat_map(|n| host.get(n).unwrap().1.to_vec())
            .collect::<Vec<f32>>()
    };
    // Same seed, same data: only the encoder's gradient differs.
    assert_ne!(encoder_after(true), encoder_after(false));
    // Asked for without an encoder, the flag is an error; by default it follows the method.
    let flags = |context, policy, actor_z_grad| ConfigOverrides {
        env: Some("lunarlander-params".into()),
        context: Some(context),
        policy: Some(policy),
        actor_z_grad,
        ..ConfigOverrides::default()
    };
    let e = resolve(
        &flags(ContextSource::Oracle, PolicyKind::Symbolic, Some(true)),
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("actor_z_grad"), "{e}");
    for (context, policy, default) in [
        (ContextSource::Encoder, PolicyKind::Symbolic, true),
        (ContextSource::Encoder, PolicyKind::Mlp, false),
        (ContextSource::Oracle, PolicyKind::Symbolic, false),
    ] {
        let c = resolve(&flags(context, policy, None), None).unwrap();
        assert_eq!(c.actor_z_grad, default, "{context:?} {policy:?}");
    }
    let mut paper = flags(ContextSource::Encoder, PolicyKind::Symbolic, None);
    paper.setting = Some(Setting::Paper);
    assert!(!resolve(&paper, None).unwrap().actor_z_grad);
    let detached = flags(ContextSource::Encoder, PolicyKind::Symbolic, Some(false));
    assert!(!resolve(&detached, None).unwrap().actor_z_grad);
    let mut c = sign_config();
    c.context = ContextSource::Oracle;
    c.single_task = true;
    assert!(c.validate().unwrap_err().to_string().contains("oracle"));
}
