//! The MuJoCo families' tasks, randomisation, resets and registry entries.
//!
//! Parity with Gymnasium is `mujoco_parity.rs`; this file pins the rest of the spec: per-element
//! multipliers with the spec's bases and ranges, zero entries staying zero, derived constants
//! recomputed, tasks that neither compound nor get undone by a reset, deterministic samplers
//! with the spec's counts, and clear errors for bad tasks.
#![cfg(feature = "mujoco")]

use csp_envs::mujoco::half_cheetah::HalfCheetah;
use csp_envs::mujoco::hopper::Hopper;
use csp_envs::mujoco::inverted_double_pendulum::InvertedDoublePendulum;
use csp_envs::mujoco::walker2d::Walker2d;
use csp_envs::mujoco::{Dynamics, DynamicsTask, MujocoEnv, MujocoFamily, Robot};
use csp_envs::scene::Shape;
use csp_envs::{Env, Task, TaskFamily, family};

const PARAMS_FAMILIES: [&str; 3] = [
    "hopper-params",
    "walker2d-params",
    "invdoublependulum-params",
];

fn task(json: &str) -> Task {
    serde_json::from_str(json).unwrap()
}

fn rollout(env: &mut dyn Env, seed: u64, steps: usize) -> Vec<u64> {
    let spec = env.spec().clone();
    let mut obs = vec![0.0; spec.obs_dim];
    env.reset(seed, &mut obs);
    let mut trace: Vec<u64> = obs.iter().map(|x| x.to_bits()).collect();
    for t in 0..steps {
        let action: Vec<f64> = (0..spec.action_dim)
            .map(|i| ((t * 7 + i * 3) as f64 * 0.37).sin())
            .collect();
        let r = env.step(&action, &mut obs);
        trace.extend(obs.iter().map(|x| x.to_bits()));
        trace.push(r.reward.to_bits());
    }
    trace
}

fn check_shape<R: Robot>() {
    let env = MujocoEnv::<R>::new().unwrap();
    let m = env.sim().model();
    let (nbody, nv, ngeom) = (
        m.body_mass().len(),
        m.dof_damping().len(),
        m.geom_friction().len(),
    );
    assert_eq!(
        (R::SHAPE.nbody, R::SHAPE.nv, R::SHAPE.ngeom),
        (nbody, nv, ngeom),
        "{}: SHAPE disagrees with the compiled model",
        R::NAME
    );
    let spec = env.spec();
    assert_eq!(spec.action_dim, m.actuator_ctrlrange().len(), "{}", R::NAME);
    assert_eq!(spec.obs_names.len(), spec.obs_dim);
    assert_eq!(spec.obs_latex.len(), spec.obs_dim);
    assert_eq!(
        (spec.obs_low.len(), spec.obs_high.len()),
        (spec.obs_dim, spec.obs_dim)
    );
    assert_eq!(spec.horizon, 200);
}

#[test]
fn shapes_match_the_compiled_models() {
    check_shape::<Hopper>();
    check_shape::<Walker2d>();
    check_shape::<InvertedDoublePendulum>();
    check_shape::<HalfCheetah>();
}

#[test]
fn registry_builds_every_mujoco_family() {
    for name in PARAMS_FAMILIES.iter().chain(&["cheetah-vel-ood"]) {
        let fam = family(name).unwrap();
        assert_eq!(fam.name(), *name);
        let env = fam.make_env().unwrap();
        assert_eq!(env.spec(), &fam.spec());
    }
    let dims: Vec<_> = [
        "hopper-params",
        "walker2d-params",
        "invdoublependulum-params",
        "cheetah-vel-ood",
    ]
    .iter()
    .map(|n| {
        let s = family(n).unwrap().spec();
        (s.obs_dim, s.action_dim)
    })
    .collect();
    assert_eq!(dims, [(11, 3), (17, 6), (11, 1), (20, 6)]);
}

#[test]
fn samplers_are_deterministic_with_the_spec_counts_and_ranges() {
    let lo = |b: f64| b.powf(-3.0);
    let hi = |b: f64| b.powf(3.0);
    for name in PARAMS_FAMILIES {
        let fam = family(name).unwrap();
        let a = fam.sample_tasks(11);
        assert_eq!(a, fam.sample_tasks(11), "{name}");
        assert_ne!(a, fam.sample_tasks(12), "{name}");
        assert_eq!((a.train.len(), a.test.len()), (40, 10), "{name}");
        for t in a.train.iter().chain(&a.test) {
            let t: DynamicsTask = t.parse(name).unwrap();
            let in_range = |x: f64, b: f64| lo(b) <= x && x <= hi(b);
            assert!(t.body_mass.iter().all(|x| in_range(*x, 1.5)));
            assert!(t.body_inertia.iter().flatten().all(|x| in_range(*x, 1.5)));
            assert!(t.dof_damping.iter().all(|x| in_range(*x, 1.3)));
            assert!(t.geom_friction.iter().flatten().all(|x| in_range(*x, 1.5)));
        }
        // Per element, not one factor per array: the multipliers of one array differ.
        let t: DynamicsTask = a.train[0].parse(name).unwrap();
        let m = t.body_mass;
        assert!(m.windows(2).any(|w| w[0] != w[1]), "{name}: {m:?}");
    }
    let fam = family("cheetah-vel-ood").unwrap();
    let a = fam.sample_tasks(3);
    assert_eq!(a, fam.sample_tasks(3));
    assert_eq!((a.train.len(), a.test.len()), (50, 15));
    let goal = |t: &Task| t.0["goal_vel"].as_f64().unwrap();
    assert!(a.train.iter().map(goal).all(|v| (0.0..=2.5).contains(&v)));
    assert!(a.test.iter().map(goal).all(|v| (2.5..=3.0).contains(&v)));
}

/// The multipliers land in the model element by element, zeros stay zero, and the derived
/// constants follow the new masses.
fn check_task_is_applied<R: Robot>() {
    let fam = MujocoFamily::<R>::default();
    let t = fam.sample_tasks(5).train[2].clone();
    let mut env = MujocoEnv::<R>::new().unwrap();
    let nominal = env.sim().nominal().clone();
    let nominal_invweight = env.sim().model().dof_invweight0().to_vec();
    env.set_task(&t).unwrap();
    let m: DynamicsTask = t.parse(R::NAME).unwrap();
    let scale =
        |b: &[f64], k: &[f64]| -> Vec<f64> { b.iter().zip(k).map(|(b, k)| b * k).collect() };
    let scale3 = |b: &[[f64; 3]], k: &[[f64; 3]]| -> Vec<[f64; 3]> {
        b.iter()
            .zip(k)
            .map(|(b, k)| [b[0] * k[0], b[1] * k[1], b[2] * k[2]])
            .collect()
    };
    let expected = Dynamics {
        body_mass: scale(&nominal.body_mass, &m.body_mass),
        body_inertia: scale3(&nominal.body_inertia, &m.body_inertia),
        dof_damping: scale(&nominal.dof_damping, &m.dof_damping),
        geom_friction: scale3(&nominal.geom_friction, &m.geom_friction),
    };
    let now = env.sim().current();
    assert_eq!(now, expected, "{}", R::NAME);
    // Zero entries stay zero: the world body, and every zero damping (root joints).
    assert_eq!(now.body_mass[0], 0.0);
    assert_eq!(now.body_inertia[0], [0.0; 3]);
    for (n, x) in nominal.dof_damping.iter().zip(&now.dof_damping) {
        assert_eq!(*n == 0.0, *x == 0.0);
    }
    // mj_setConst ran: the world's subtree mass is the new total, inverse weights moved.
    let m = env.sim().model();
    let total: f64 = m.body_mass().iter().sum();
    assert!(
        (m.body_subtreemass()[0] - total).abs() < 1e-9 * total,
        "{}",
        R::NAME
    );
    assert_ne!(m.dof_invweight0(), &nominal_invweight[..], "{}", R::NAME);
}

#[test]
fn tasks_are_applied_per_element_and_recompute_constants() {
    check_task_is_applied::<Hopper>();
    check_task_is_applied::<Walker2d>();
    check_task_is_applied::<InvertedDoublePendulum>();
}

#[test]
fn reset_never_undoes_a_task_and_tasks_never_compound() {
    for name in PARAMS_FAMILIES {
        let fam = family(name).unwrap();
        let tasks = fam.sample_tasks(1);
        let (a, b) = (&tasks.train[0], &tasks.train[1]);
        // B on a fresh environment.
        let mut fresh = fam.make_env().unwrap();
        fresh.set_task(b).unwrap();
        let want = rollout(fresh.as_mut(), 9, 60);
        // A, some steps and resets, then B: the same trajectory (B starts from the nominal
        // values, not from A's), twice in a row (resets keep B).
        let mut env = fam.make_env().unwrap();
        env.set_task(a).unwrap();
        rollout(env.as_mut(), 4, 30);
        env.set_task(b).unwrap();
        assert_eq!(rollout(env.as_mut(), 9, 60), want, "{name}");
        assert_eq!(
            rollout(env.as_mut(), 9, 60),
            want,
            "{name}: a reset undid the task"
        );
        // And the task matters.
        let mut nominal = fam.make_env().unwrap();
        assert_ne!(rollout(nominal.as_mut(), 9, 60), want, "{name}");
    }
}

#[test]
fn goal_velocity_changes_the_reward_only() {
    let fam = family("cheetah-vel-ood").unwrap();
    let mut slow = fam.make_env().unwrap();
    let mut fast = fam.make_env().unwrap();
    slow.set_task(&task(r#"{"goal_vel": 0.5}"#)).unwrap();
    fast.set_task(&task(r#"{"goal_vel": 2.9}"#)).unwrap();
    let (mut o1, mut o2) = (vec![0.0; 20], vec![0.0; 20]);
    slow.reset(2, &mut o1);
    fast.reset(2, &mut o2);
    let a = [0.3, -0.2, 0.5, -0.4, 0.1, 0.9];
    let (r1, r2) = (slow.step(&a, &mut o1), fast.step(&a, &mut o2));
    assert_eq!(o1, o2);
    assert!(r1.reward != r2.reward);
    assert!(!r1.terminated && !r2.terminated);
}

#[test]
fn json_round_trip_of_a_sampled_task_is_exact() {
    for name in PARAMS_FAMILIES {
        let fam = family(name).unwrap();
        let t = fam.sample_tasks(21).test[3].clone();
        let text = serde_json::to_string(&t).unwrap();
        let back: Task = serde_json::from_str(&text).unwrap();
        let (mut e1, mut e2) = (fam.make_env().unwrap(), fam.make_env().unwrap());
        e1.set_task(&t).unwrap();
        e2.set_task(&back).unwrap();
        assert_eq!(
            rollout(e1.as_mut(), 0, 20),
            rollout(e2.as_mut(), 0, 20),
            "{name}: {text}"
        );
    }
}

#[test]
fn bad_tasks_are_reported_with_the_field() {
    let fam = family("hopper-params").unwrap();
    let mut env = fam.make_env().unwrap();
    let nominal = DynamicsTask::nominal(Hopper::SHAPE).to_task();
    let with = |field: &str, value: serde_json::Value| {
        let mut t = nominal.clone();
        t.0.insert(field.to_string(), value);
        t
    };
    let mut err = |t: Task| env.set_task(&t).unwrap_err().to_string();
    let e = err(with("body_mas", serde_json::json!([1, 1, 1, 1, 1])));
    assert!(e.contains("body_mas"), "{e}");
    let e = err(with("body_mass", serde_json::json!([1, 1, 1])));
    assert!(
        e.contains("`body_mass`") && e.contains("expected 5") && e.contains("got 3"),
        "{e}"
    );
    let e = err(with("dof_damping", serde_json::json!([1, 1, 1, -2, 1, 1])));
    assert!(e.contains("`dof_damping`[3] is -2"), "{e}");
    let e = err(with("geom_friction", serde_json::json!([[1, 1]])));
    assert!(e.contains("geom_friction"), "{e}");
    let mut partial = nominal.clone();
    partial.0.remove("body_inertia");
    let e = err(partial);
    assert!(e.contains("body_inertia"), "{e}");
    assert!(err(task("{}")).contains("body_mass"));
    let mut cheetah = family("cheetah-vel-ood").unwrap().make_env().unwrap();
    let e = cheetah
        .set_task(&task(r#"{"goal": 1.0}"#))
        .unwrap_err()
        .to_string();
    assert!(e.contains("goal"), "{e}");
    // The all-ones task is the nominal model: the same trajectory as a fresh environment.
    let mut fresh = fam.make_env().unwrap();
    env.set_task(&nominal).unwrap();
    assert_eq!(rollout(env.as_mut(), 3, 20), rollout(fresh.as_mut(), 3, 20));
}

#[test]
fn reset_noise_is_seeded_and_bounded() {
    let mut env = MujocoEnv::<Hopper>::new().unwrap();
    let init: Vec<f64> = env.sim().init_qpos().to_vec();
    let mut o1 = vec![0.0; 11];
    let mut o2 = vec![0.0; 11];
    env.reset(5, &mut o1);
    let qpos = env.sim().qpos().to_vec();
    assert!(qpos.iter().zip(&init).all(|(q, i)| (q - i).abs() <= 5e-3));
    assert!(qpos != init);
    env.reset(5, &mut o2);
    assert_eq!(o1, o2);
    env.reset(6, &mut o2);
    assert_ne!(o1, o2);
}

#[test]
fn actions_are_clipped_before_the_physics() {
    let fam = family("walker2d-params").unwrap();
    let (mut a, mut b) = (fam.make_env().unwrap(), fam.make_env().unwrap());
    let (mut oa, mut ob) = (vec![0.0; 17], vec![0.0; 17]);
    a.reset(1, &mut oa);
    b.reset(1, &mut ob);
    let ra = a.step(&[5.0, -3.0, 0.5, 1.0, -1.0, 2.0], &mut oa);
    let rb = b.step(&[1.0, -1.0, 0.5, 1.0, -1.0, 1.0], &mut ob);
    assert_eq!(oa, ob);
    assert_eq!(ra, rb);
}

#[test]
fn episodes_truncate_at_the_horizon() {
    let mut env = family("cheetah-vel-ood").unwrap().make_env().unwrap();
    let mut obs = vec![0.0; 20];
    env.reset(0, &mut obs);
    for t in 1..=200 {
        let r = env.step(&[0.0; 6], &mut obs);
        assert!(!r.terminated);
        assert_eq!(r.truncated, t == 200, "step {t}");
    }
    // The inverted double pendulum left alone falls over: a true termination.
    let mut env = family("invdoublependulum-params")
        .unwrap()
        .make_env()
        .unwrap();
    let mut obs = vec![0.0; 11];
    env.reset(0, &mut obs);
    let fell = (0..200).any(|_| env.step(&[0.0], &mut obs).terminated);
    assert!(fell);
}

#[test]
fn scenes_draw_every_capsule_and_the_ground() {
    for name in PARAMS_FAMILIES.iter().chain(&["cheetah-vel-ood"]) {
        let fam = family(name).unwrap();
        let mut env = fam.make_env().unwrap();
        let mut obs = vec![0.0; env.spec().obs_dim];
        env.reset(0, &mut obs);
        let scene = env.scene();
        let capsules = scene
            .shapes
            .iter()
            .filter(|s| matches!(s, Shape::Capsule { .. }))
            .count();
        let lines = scene
            .shapes
            .iter()
            .filter(|s| matches!(s, Shape::Line { .. }))
            .count();
        let expected = match *name {
            "hopper-params" => 4,
            "walker2d-params" => 7,
            "invdoublependulum-params" => 4,
            _ => 8,
        };
        assert_eq!(capsules, expected, "{name}");
        assert!(lines >= 1, "{name}: no ground");
        let [x0, y0, x1, y1] = scene.view;
        assert!(x0 < x1 && y0 < y1);
    }
    // A capsule is drawn between its end points: the hopper's torso (0.2 half-length, upright)
    // spans 0.4 m in z around the torso's height.
    let mut env = MujocoEnv::<Hopper>::new().unwrap();
    let mut obs = vec![0.0; 11];
    env.reset_to_state(&[0.0, 1.25, 0.0, 0.0, 0.0, 0.0], &[0.0; 6], &mut obs)
        .unwrap();
    let torso = env
        .scene()
        .shapes
        .into_iter()
        .find_map(|s| match s {
            Shape::Capsule { a, b, radius, .. } => Some((a, b, radius)),
            _ => None,
        })
        .unwrap();
    let (a, b, r) = torso;
    assert!((a[0] - b[0]).abs() < 1e-12 && ((b[1] - a[1]).abs() - 0.4).abs() < 1e-9);
    assert!(((a[1] + b[1]) / 2.0 - 1.25).abs() < 1e-9);
    assert_eq!(r, 0.05);
}

#[test]
fn nominal_dynamics_are_the_model_files_own() {
    let env = MujocoEnv::<Walker2d>::new().unwrap();
    let n: &Dynamics = env.sim().nominal();
    // Walker2d keeps the older foot frictions: right 0.9, left 1.9.
    assert_eq!(n.geom_friction[4][0], 0.9);
    assert_eq!(n.geom_friction[7][0], 1.9);
    assert_eq!(env.sim().model().opt().timestep, 0.004);
    let hopper = MujocoEnv::<Hopper>::new().unwrap();
    assert_eq!(hopper.sim().dt(), 0.004 * 4.0);
    assert_eq!(hopper.sim().nominal().geom_friction[4][0], 2.0);
}

/// Every sampled task of the params families simulates a whole episode without a MuJoCo
/// warning (no instability, no automatic reset by MuJoCo) and with finite observations.
fn check_sampled_tasks_are_stable<R: Robot>() {
    let fam = MujocoFamily::<R>::default();
    let tasks = fam.sample_tasks(0);
    let mut env = MujocoEnv::<R>::new().unwrap();
    let spec = env.spec().clone();
    let mut obs = vec![0.0; spec.obs_dim];
    let mut act = vec![0.0; spec.action_dim];
    for (i, t) in tasks.train.iter().chain(&tasks.test).enumerate() {
        env.set_task(t).unwrap();
        env.reset(i as u64, &mut obs);
        for step in 0..spec.horizon {
            for (k, a) in act.iter_mut().enumerate() {
                *a = csp_envs::check::probe_action(step + 17 * i, k);
            }
            // On through a termination: the physics must stay sound after a fall too.
            env.step(&act, &mut obs);
            assert!(obs.iter().all(|x| x.is_finite()), "{} task {i}", R::NAME);
        }
        assert_eq!(env.sim().warning_count(), 0, "{} task {i}", R::NAME);
    }
}

#[test]
fn sampled_tasks_simulate_without_mujoco_warnings() {
    check_sampled_tasks_are_stable::<Hopper>();
    check_sampled_tasks_are_stable::<Walker2d>();
    check_sampled_tasks_are_stable::<InvertedDoublePendulum>();
    // The counter does see an unstable simulation: damping far beyond the sampled range
    // makes the explicit integrator blow up.
    let mut env = MujocoEnv::<Hopper>::new().unwrap();
    let mut t = DynamicsTask::nominal(Hopper::SHAPE);
    t.dof_damping = vec![1e9; 6];
    env.set_task(&t.to_task()).unwrap();
    let mut obs = vec![0.0; 11];
    env.reset(0, &mut obs);
    for _ in 0..50 {
        env.step(&[1.0, -1.0, 1.0], &mut obs);
    }
    assert!(env.sim().warning_count() > 0);
}
