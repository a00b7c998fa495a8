//! Train (tiny) -> export -> csp-runtime: the exported policy, loaded from its JSON file and
//! evaluated by csp-runtime, acts like the trainer's own deployed policy on rollouts.
//!
//! The run is a few seconds (`TrainConfig::sparse_for_tests`: small networks, a selector that
//! keeps a handful of paths).

use csp::closed_loop;
use csp_export::tasks;
use csp_runtime::Policy;
use csp_train::config::{Setting, TrainConfig, family_defaults};
use csp_train::inference::model::CspModel;
use csp_train::nets::host::ActMode;
use csp_train::run::trainer::Trainer;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Cart-pole, CPU setting, shrunk to seconds; a sparse selector after four iterations.
fn tiny_sparse_config() -> TrainConfig {
    family_defaults("cartpole-fl-ood", Setting::Cpu)
        .unwrap()
        .sparse_for_tests()
}

/// The largest difference of the runtime's action from the trainer's that the test accepts:
/// csp-export's verification tolerance (on the pre-tanh value; tanh only shrinks it).
const TOLERANCE: f64 = 1e-5;

#[test]
fn a_tiny_run_exports_policies_that_the_runtime_evaluates_like_the_trainer() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let mut trainer = Trainer::create(tiny_sparse_config(), &run).unwrap();
    trainer.progress = false;
    trainer.verbose = false;
    trainer.run().unwrap();
    let model = CspModel::load(&run, &candle_core::Device::Cpu).unwrap();

    let exports = tasks::export_test_tasks(&model, 0, "..").unwrap();
    assert_eq!(exports.len(), 10);
    let policies = run.join("policies");
    let written = tasks::write_files(&policies, &exports).unwrap();
    assert_eq!(written.len(), 10 * 5);

    let family = csp_envs::family("cartpole-fl-ood").unwrap();
    let mut env = family.make_env().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (mut steps, mut worst, mut worst_network) = (0usize, 0.0f64, 0.0f64);
    for e in &exports {
        let kept: usize = e.exact.actions.iter().map(|a| a.kept).sum();
        assert!(
            (1..=200).contains(&kept),
            "{}: {kept} paths kept; the tiny run should leave a few",
            tasks::label(e.index)
        );
        // The controller's view: the JSON file, compiled by csp-runtime.
        let path = policies.join(format!("{}.json", tasks::file_stem(e.index)));
        let policy = Policy::from_json(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let mut program = policy.compile::<f64>().unwrap();
        // The trainer's deployed policy for the same z (what its evaluation runs).
        let z = e.context.z.clone().expect("the export sets z");
        let trainer_policy = model
            .policy()
            .host_actor(Some(&z))
            .unwrap()
            .policy(ActMode::Deterministic, &mut rng);
        env.set_task(&e.task).unwrap();
        for seed in 0..3 {
            // The runtime drives the plant; at every state, the trainer's action is computed
            // on the same observation (rounded to f32, as the trainer's rollouts do).
            let mut visited = Vec::new();
            let mut trainer_actions = Vec::new();
            let ep = closed_loop::run_episode(&mut program, env.as_mut(), seed, |obs, _| {
                let obs32: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
                let mut a = [0.0];
                trainer_policy.act(&obs32, &mut rng, &mut a);
                trainer_actions.push(a[0]);
                visited.push(obs.to_vec());
            });
            // Replay with the runtime on the rounded observations to compare like for like.
            for (obs, want) in visited.iter().zip(&trainer_actions) {
                let rounded: Vec<f64> = obs.iter().map(|&v| f64::from(v as f32)).collect();
                let mut got = [0.0];
                program.act(&rounded, &mut got);
                let diff = (got[0] - want).abs();
                worst = worst.max(diff);
                assert!(
                    diff <= TOLERANCE,
                    "{} seed {seed}: at {rounded:?} the runtime acts {}, the trainer {want}",
                    tasks::label(e.index),
                    got[0]
                );
            }
            // The network itself (candle, f64), on the exact observations.
            let flat: Vec<f64> = visited.iter().flatten().copied().collect();
            let f = model
                .deterministic_forward_f64(&z, &flat, visited.len())
                .unwrap();
            for (obs, f) in visited.iter().zip(&f) {
                let mut got = [0.0];
                program.act(obs, &mut got);
                worst_network = worst_network.max((got[0] - f.tanh()).abs());
            }
            // The trainer's own rollout from the same reset reaches the same return.
            let trainer_ep = csp_train::rollout::collect::rollout(
                env.as_mut(),
                &trainer_policy,
                seed,
                &mut rng,
                |_| {},
            );
            assert_eq!(
                trainer_ep.ret,
                ep.ret,
                "{} seed {seed}: the trainer's rollout returns {}, the runtime's {}",
                tasks::label(e.index),
                trainer_ep.ret,
                ep.ret
            );
            steps += ep.steps;
        }
        // The readable text format parses and stays within its rounding budget.
        let txt = e
            .files
            .iter()
            .find(|(n, _)| n.ends_with(".txt"))
            .map(|(_, t)| t)
            .unwrap();
        let mut rounded = Policy::parse(txt).unwrap().compile::<f64>().unwrap();
        let obs = [0.1, -0.2, 0.03, 0.1];
        let (mut a, mut b) = ([0.0], [0.0]);
        program.act(&obs, &mut a);
        rounded.act(&obs, &mut b);
        assert!((a[0] - b[0]).abs() < 1e-6, "{a:?} vs {b:?}");
    }
    assert!(worst_network <= TOLERANCE, "{worst_network}");
    eprintln!(
        "{steps} states over 30 episodes: largest action difference runtime vs trainer {worst:.1e}, \
         runtime vs candle network {worst_network:.1e}"
    );
}
