//! The conformance checker every family's tests run (after stable-baselines3's `env_checker`).
//!
//! [`conformance`] drives a family only through the [`TaskFamily`] and [`Env`] traits and
//! checks what the rest of the project relies on:
//! - **spec**: the family's and the environment's [`EnvSpec`] agree; names, LaTeX spellings
//!   and bounds have `obs_dim` entries; action bounds are `[-1, 1]`; the horizon is positive.
//! - **tasks**: the sampler is deterministic in its seed and differs across seeds; every
//!   task survives a JSON round trip and is accepted by `set_task`; a task with an unknown
//!   field or with no fields is rejected.
//! - **determinism**: two instances with the same task, seed and actions produce the same
//!   trajectory bit for bit, and so does the same instance after another episode; another
//!   seed gives another first observation.
//! - **reset keeps the task**: after `set_task(b)`, resets keep `b` (the trajectory equals a
//!   fresh instance's with `b` and differs from one with another task `a`).
//! - **episodes**: observations finite and within the spec's bounds, rewards finite, never
//!   terminated and truncated at once, truncated exactly when the horizon is reached.
//! - **clipping**: out-of-range actions act like their clipped values.
//! - **scene**: the scene has shapes, a non-empty view and finite coordinates.
//!
//! Open-loop actions come from [`probe_action`] (also used by the speed benchmarks and
//! `tools/bench_gym.py`). The horizon can only be observed if an episode survives that long,
//! so the caller passes a policy that keeps the system alive; [`Report::reached_horizon`]
//! says whether it did, and tests assert it.

use crate::scene::Shape;
use crate::{Env, EnvSpec, FAMILY_NAMES, StepResult, Task, TaskFamily};

/// Component `k` of the open-loop probe action at step `t`: `sin(0.37 t + 1.3 k)`. It sweeps
/// every action component through `[-1, 1]` with different phases.
pub fn probe_action(t: usize, k: usize) -> f64 {
    (0.37 * t as f64 + 1.3 * k as f64).sin()
}

/// A closed-loop policy: observation in, action out.
pub type Policy<'a> = &'a dyn Fn(&[f64], &mut [f64]);

/// A broken promise: which check failed and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{family}: conformance check `{check}` failed: {message}")]
pub struct Violation {
    pub family: &'static str,
    pub check: &'static str,
    pub message: String,
}

/// What a passing run observed.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    pub family: &'static str,
    /// The longest episode seen (steps).
    pub longest_episode: usize,
    /// Whether some episode ran to the horizon (and was truncated there).
    pub reached_horizon: bool,
    /// Environment steps taken by the whole check.
    pub steps: usize,
}

/// Everything one episode produced, compared bit for bit.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Trace {
    obs: Vec<u64>,
    rewards: Vec<u64>,
    flags: Vec<(bool, bool)>,
}

enum Actions<'a> {
    Probe,
    Policy(Policy<'a>),
}

struct Checker<'a> {
    family: &'a dyn TaskFamily,
    name: &'static str,
    spec: EnvSpec,
    report: Report,
}

/// Runs every check on `family`, using `policy` for the episodes meant to reach the horizon.
pub fn conformance(family: &dyn TaskFamily, policy: Policy<'_>) -> Result<Report, Violation> {
    let name = family.name();
    let mut c = Checker {
        family,
        name,
        spec: family.spec(),
        report: Report {
            family: name,
            longest_episode: 0,
            reached_horizon: false,
            steps: 0,
        },
    };
    c.spec()?;
    let tasks = c.tasks()?;
    let (a, b) = (&tasks.train[0], &tasks.test[0]);
    c.determinism(a)?;
    c.reset_keeps_task(a, b)?;
    c.episodes(&tasks.train, policy)?;
    c.clipping(a)?;
    c.scene(a)?;
    Ok(c.report)
}

impl Checker<'_> {
    fn fail(&self, check: &'static str, message: String) -> Violation {
        Violation {
            family: self.name,
            check,
            message,
        }
    }

    fn ensure(
        &self,
        ok: bool,
        check: &'static str,
        message: impl FnOnce() -> String,
    ) -> Result<(), Violation> {
        if ok {
            Ok(())
        } else {
            Err(self.fail(check, message()))
        }
    }

    fn env_with(&self, task: &Task) -> Result<Box<dyn Env>, Violation> {
        let mut env = self
            .family
            .make_env()
            .map_err(|e| self.fail("make_env", e.to_string()))?;
        env.set_task(task)
            .map_err(|e| self.fail("tasks", format!("set_task({task:?}): {e}")))?;
        Ok(env)
    }

    fn spec(&self) -> Result<(), Violation> {
        let s = &self.spec;
        let env = self
            .family
            .make_env()
            .map_err(|e| self.fail("make_env", e.to_string()))?;
        self.ensure(env.spec() == s, "spec", || {
            format!("family spec {s:?} != env spec {:?}", env.spec())
        })?;
        self.ensure(
            s.name == self.name && FAMILY_NAMES.contains(&s.name),
            "spec",
            || format!("spec name `{}` vs family `{}`", s.name, self.name),
        )?;
        let d = s.obs_dim;
        let lens = [
            s.obs_names.len(),
            s.obs_latex.len(),
            s.obs_low.len(),
            s.obs_high.len(),
        ];
        self.ensure(d > 0 && lens.iter().all(|&l| l == d), "spec", || {
            format!("obs_dim {d} but names/latex/low/high have {lens:?} entries")
        })?;
        let mut names = s.obs_names.clone();
        names.sort();
        names.dedup();
        self.ensure(
            names.len() == d && s.obs_names.iter().all(|n| !n.is_empty()),
            "spec",
            || {
                format!(
                    "observation names must be distinct and non-empty: {:?}",
                    s.obs_names
                )
            },
        )?;
        self.ensure(
            s.obs_low.iter().zip(&s.obs_high).all(|(l, h)| l < h),
            "spec",
            || {
                format!(
                    "obs_low {:?} not below obs_high {:?}",
                    s.obs_low, s.obs_high
                )
            },
        )?;
        let a = s.action_dim;
        self.ensure(
            a > 0 && s.action_low == vec![-1.0; a] && s.action_high == vec![1.0; a],
            "spec",
            || {
                format!(
                    "actions must be [-1, 1]^{a}: {:?} .. {:?}",
                    s.action_low, s.action_high
                )
            },
        )?;
        self.ensure(s.horizon > 0, "spec", || "horizon 0".into())
    }

    fn tasks(&self) -> Result<crate::TaskSet, Violation> {
        let f = self.family;
        let t0 = f.sample_tasks(0);
        self.ensure(t0 == f.sample_tasks(0), "tasks", || {
            "sample_tasks(0) differs between calls".into()
        })?;
        self.ensure(t0 != f.sample_tasks(1), "tasks", || {
            "sample_tasks(0) == sample_tasks(1)".into()
        })?;
        self.ensure(!t0.train.is_empty() && !t0.test.is_empty(), "tasks", || {
            format!("{} train and {} test tasks", t0.train.len(), t0.test.len())
        })?;
        let mut env = f
            .make_env()
            .map_err(|e| self.fail("make_env", e.to_string()))?;
        for task in t0.train.iter().chain(&t0.test) {
            let json =
                serde_json::to_string(task).map_err(|e| self.fail("tasks", e.to_string()))?;
            let back: Task =
                serde_json::from_str(&json).map_err(|e| self.fail("tasks", e.to_string()))?;
            self.ensure(&back == task, "tasks", || {
                format!("JSON round trip changed {json}")
            })?;
            env.set_task(task)
                .map_err(|e| self.fail("tasks", format!("set_task({json}): {e}")))?;
        }
        let mut extra = t0.train[0].clone();
        extra.0.insert("__not_a_parameter__".into(), 1.0.into());
        self.ensure(env.set_task(&extra).is_err(), "tasks", || {
            "set_task accepted an unknown field `__not_a_parameter__`".into()
        })?;
        self.ensure(
            env.set_task(&Task(Default::default())).is_err(),
            "tasks",
            || "set_task accepted an empty task".into(),
        )?;
        Ok(t0)
    }

    /// Resets `env` with `seed` and steps until done or `max_steps`, checking every step.
    fn episode(
        &mut self,
        env: &mut dyn Env,
        seed: u64,
        actions: &Actions<'_>,
        max_steps: usize,
    ) -> Result<Trace, Violation> {
        let s = &self.spec;
        let mut obs = vec![0.0; s.obs_dim];
        let mut act = vec![0.0; s.action_dim];
        env.reset(seed, &mut obs);
        let mut trace = Trace {
            obs: obs.iter().map(|x| x.to_bits()).collect(),
            rewards: Vec::new(),
            flags: Vec::new(),
        };
        self.check_obs(&obs, 0)?;
        for t in 1..=max_steps {
            match actions {
                Actions::Probe => act
                    .iter_mut()
                    .enumerate()
                    .for_each(|(k, a)| *a = probe_action(t - 1, k)),
                Actions::Policy(p) => p(&obs, &mut act),
            }
            let StepResult {
                reward,
                terminated,
                truncated,
            } = env.step(&act, &mut obs);
            self.report.steps += 1;
            self.check_obs(&obs, t)?;
            self.ensure(reward.is_finite(), "episodes", || {
                format!("reward {reward} at step {t}")
            })?;
            self.ensure(!(terminated && truncated), "episodes", || {
                format!("terminated and truncated at once at step {t}")
            })?;
            let at_horizon = t == s.horizon;
            self.ensure(truncated == (at_horizon && !terminated), "episodes", || {
                format!(
                    "truncated = {truncated} at step {t} (horizon {}, terminated = {terminated})",
                    s.horizon
                )
            })?;
            trace.obs.extend(obs.iter().map(|x| x.to_bits()));
            trace.rewards.push(reward.to_bits());
            trace.flags.push((terminated, truncated));
            if terminated || truncated {
                self.report.longest_episode = self.report.longest_episode.max(t);
                self.report.reached_horizon |= truncated;
                return Ok(trace);
            }
        }
        self.report.longest_episode = self.report.longest_episode.max(max_steps);
        Ok(trace)
    }

    fn check_obs(&self, obs: &[f64], t: usize) -> Result<(), Violation> {
        let s = &self.spec;
        for (i, &x) in obs.iter().enumerate() {
            self.ensure(
                x.is_finite() && x >= s.obs_low[i] && x <= s.obs_high[i],
                "episodes",
                || {
                    format!(
                        "observation `{}` = {x} at step {t} outside [{}, {}] or not finite",
                        s.obs_names[i], s.obs_low[i], s.obs_high[i]
                    )
                },
            )?;
        }
        Ok(())
    }

    fn determinism(&mut self, task: &Task) -> Result<(), Violation> {
        let h = self.spec.horizon;
        let mut e1 = self.env_with(task)?;
        let mut e2 = self.env_with(task)?;
        let a = self.episode(e1.as_mut(), 11, &Actions::Probe, h)?;
        let b = self.episode(e2.as_mut(), 11, &Actions::Probe, h)?;
        self.ensure(a == b, "determinism", || {
            "two instances, same task/seed/actions, differ".into()
        })?;
        self.episode(e1.as_mut(), 12, &Actions::Probe, h)?;
        let c = self.episode(e1.as_mut(), 11, &Actions::Probe, h)?;
        self.ensure(a == c, "determinism", || {
            "the same seed after another episode gives another trajectory (state leaks across resets)".into()
        })?;
        let other = self.episode(e2.as_mut(), 12, &Actions::Probe, 0)?;
        let d = self.spec.obs_dim;
        self.ensure(other.obs[..d] != a.obs[..d], "determinism", || {
            "reset seeds 11 and 12 give the same first observation (no reset noise?)".into()
        })
    }

    fn reset_keeps_task(&mut self, a: &Task, b: &Task) -> Result<(), Violation> {
        const STEPS: usize = 40;
        let mut env = self.env_with(a)?;
        let with_a = self.episode(env.as_mut(), 5, &Actions::Probe, STEPS)?;
        env.set_task(b)
            .map_err(|e| self.fail("tasks", format!("set_task({b:?}): {e}")))?;
        let first_b = self.episode(env.as_mut(), 5, &Actions::Probe, STEPS)?;
        let again_b = self.episode(env.as_mut(), 5, &Actions::Probe, STEPS)?;
        let mut fresh = self.env_with(b)?;
        let fresh_b = self.episode(fresh.as_mut(), 5, &Actions::Probe, STEPS)?;
        self.ensure(
            first_b == fresh_b && again_b == fresh_b,
            "reset keeps task",
            || "after set_task(b), resets do not reproduce a fresh instance with task b".into(),
        )?;
        self.ensure(with_a != fresh_b, "reset keeps task", || {
            format!("tasks {a:?} and {b:?} give the same trajectory: the task has no effect")
        })
    }

    fn episodes(&mut self, tasks: &[Task], policy: Policy<'_>) -> Result<(), Violation> {
        let h = self.spec.horizon;
        for (i, task) in tasks.iter().take(3).enumerate() {
            let mut env = self.env_with(task)?;
            for seed in 0..2 {
                self.episode(env.as_mut(), 100 + seed + 10 * i as u64, &Actions::Probe, h)?;
                self.episode(
                    env.as_mut(),
                    200 + seed + 10 * i as u64,
                    &Actions::Policy(policy),
                    h,
                )?;
            }
        }
        Ok(())
    }

    fn clipping(&mut self, task: &Task) -> Result<(), Violation> {
        let a = self.spec.action_dim;
        let mut e1 = self.env_with(task)?;
        let mut e2 = self.env_with(task)?;
        let mut o1 = vec![0.0; self.spec.obs_dim];
        let mut o2 = o1.clone();
        e1.reset(3, &mut o1);
        e2.reset(3, &mut o2);
        for t in 0..10 {
            let big: Vec<f64> = (0..a).map(|k| 3.0 * probe_action(t, k).signum()).collect();
            let clipped: Vec<f64> = big.iter().map(|x| x.clamp(-1.0, 1.0)).collect();
            let r1 = e1.step(&big, &mut o1);
            let r2 = e2.step(&clipped, &mut o2);
            self.report.steps += 2;
            self.ensure(o1 == o2 && r1 == r2, "clipping", || {
                format!("action {big:?} acts unlike {clipped:?} at step {t}")
            })?;
            if r1.terminated || r1.truncated {
                break;
            }
        }
        Ok(())
    }

    fn scene(&self, task: &Task) -> Result<(), Violation> {
        let mut env = self.env_with(task)?;
        let mut obs = vec![0.0; self.spec.obs_dim];
        env.reset(1, &mut obs);
        let scene = env.scene();
        let [x0, y0, x1, y1] = scene.view;
        self.ensure(
            !scene.shapes.is_empty()
                && x1 > x0
                && y1 > y0
                && scene.view.iter().all(|v| v.is_finite()),
            "scene",
            || format!("{} shapes, view {:?}", scene.shapes.len(), scene.view),
        )?;
        let finite = |p: &[f64; 2]| p[0].is_finite() && p[1].is_finite();
        for shape in &scene.shapes {
            let ok = match shape {
                Shape::Polygon { points, .. } => points.len() >= 3 && points.iter().all(finite),
                Shape::Circle { center, radius, .. } => finite(center) && *radius > 0.0,
                Shape::Capsule { a, b, radius, .. } => finite(a) && finite(b) && *radius > 0.0,
                Shape::Line { a, b, width, .. } => finite(a) && finite(b) && *width > 0.0,
            };
            self.ensure(ok, "scene", || format!("degenerate shape {shape:?}"))?;
        }
        Ok(())
    }
}
