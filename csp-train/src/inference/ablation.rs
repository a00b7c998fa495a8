//! The context ablation: does a task's own z make its policy better than another task's z?
//!
//! Every test task is scored with the deployed policy under four choices of z:
//!
//! * **own**: the evaluation protocol (posterior mean after the prior trajectories in that
//!   task; with the oracle context, the task's own point);
//! * **far**: the protocol's z of the train task farthest from it in task-parameter space
//!   ([`TaskSpace::farthest`]);
//! * **shuffled**: the protocol's z of the next test task (task `k` gets task `k + 1`'s, the
//!   last gets the first's);
//! * **prior**: the prior mean, z = 0.
//!
//! If own is no better than far and shuffled, the context does not choose the policy: the
//! model is a single policy whatever it is called. Beside the returns it reports, across the
//! test tasks, how many different path sets the deployed masks have and how far the shared
//! coefficients move and whether they move with the task ([`crate::inference::probe`]), and
//! the cross-validated linear probe from the
//! train tasks' z to their parameters. PEARL's neural actor gets the same returns (it reads z
//! too); path sets and coefficients exist only for the symbolic actor.

use crate::inference::probe::{
    PROBE_FOLDS, coefficient_spread, coefficient_task_r2, coefficient_variance_ratio,
    distinct_path_sets, probe_r2,
};
use crate::nets::host::HostActor;
use crate::rollout::evaluate::{Protocol, deployed_return};
use crate::task_space::TaskSpace;
use anyhow::{Result, bail};
use csp_envs::TaskSet;
use csp_runtime::arch::is_selected;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// A selector score (`logit p`) beyond this magnitude is saturated: `p` within 0.0025 of 0
/// or 1, where the selector's range hinge (bound 6) starts to pull.
pub const SATURATED_SCORE: f32 = 6.0;

/// The four choices of z, in report order.
pub const CONDITIONS: [&str; 4] = ["own", "far", "shuffled", "prior"];

/// Mean and standard error over tasks of a per-task difference.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Gap {
    pub mean: f64,
    /// Sample standard deviation over tasks divided by sqrt(tasks).
    pub se: f64,
}

impl Gap {
    fn of(a: &[f64], b: &[f64]) -> Gap {
        let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
        Gap::over(&d)
    }

    /// Mean and standard error of `d`, one value per task.
    pub fn over(d: &[f64]) -> Gap {
        let n = d.len() as f64;
        let mean = d.iter().sum::<f64>() / n;
        let var = d.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
        Gap {
            mean,
            se: (var / n).sqrt(),
        }
    }
}

/// What [`context_ablation`] measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContextAblation {
    /// Evaluation runs per test task and condition.
    pub runs: usize,
    /// Mean return per test task (over runs) of each condition, in [`CONDITIONS`] order.
    pub per_task: [Vec<f64>; 4],
    /// Mean over test tasks of each condition.
    pub mean: [f64; 4],
    /// own - far, own - shuffled, own - prior, over test tasks.
    pub own_minus_far: Gap,
    pub own_minus_shuffled: Gap,
    pub own_minus_prior: Gap,
    /// Index of the train task whose z the far condition used, per test task.
    pub far_task: Vec<usize>,
    /// Distinct deployed masks over the test tasks (symbolic actor only).
    pub path_sets: Option<usize>,
    /// Median relative spread over test tasks of the coefficients every task keeps.
    pub coefficient_spread: Option<f64>,
    /// Median over those coefficients of the cross-validated R^2 from the test task's
    /// parameters to the coefficient: whether the spread follows the task.
    #[serde(default)]
    pub coefficient_task_r2: Option<f64>,
    /// Median over those coefficients of their between-task over within-task variance, the
    /// within-task part over each test task's context draws (one per run): whether the tasks'
    /// coefficients differ by more than a draw's noise, whatever the function of the task.
    #[serde(default)]
    pub coefficient_variance_ratio: Option<f64>,
    /// Fraction of the selector's scores beyond [`SATURATED_SCORE`] in magnitude (mean over
    /// test tasks): a saturated score gives every task the same decision on that path.
    #[serde(default)]
    pub saturated_scores: Option<f64>,
    /// Cross-validated linear-probe R^2 from the train tasks' z to their parameters.
    pub probe_r2: Option<f64>,
    /// Mean over z's dimensions of the standard deviation of own z across test tasks.
    pub z_sd_across_tasks: f64,
    /// Own z of each test task (its first run).
    pub z: Vec<Vec<f32>>,
}

/// Runs the ablation on `tasks.test`, the protocol's `runs` times per task and condition; the
/// far condition and the probe use `tasks.train`.
pub fn context_ablation(
    protocol: &Protocol,
    tasks: &TaskSet,
    rng: &mut ChaCha8Rng,
) -> Result<ContextAblation> {
    let (model, runs) = (protocol.model, protocol.runs);
    if !model.is_contextual() {
        bail!("a single-task model takes no context: there is nothing to ablate");
    }
    if tasks.test.len() < 2 || runs == 0 {
        bail!(
            "the context ablation needs at least two test tasks and one run ({} tasks, {runs} runs)",
            tasks.test.len()
        );
    }
    let space = TaskSpace::fit(&tasks.train)?;
    let mut env = protocol.family.make_env()?;
    let z_of = |z: Option<Vec<f32>>| z.expect("contextual model");

    // The protocol's z of every train task (the far condition's pool and the probe's data).
    let mut z_train = Vec::with_capacity(tasks.train.len());
    for task in &tasks.train {
        env.set_task(task)?;
        z_train.push(z_of(protocol.z(env.as_mut(), task, rng)?.0));
    }
    let points: Vec<Vec<f64>> = tasks
        .train
        .iter()
        .map(|t| space.point(t))
        .collect::<Result<_>>()?;
    let probe = probe_r2(&z_train, &points, PROBE_FOLDS);

    let n = tasks.test.len();
    let mut per_task: [Vec<f64>; 4] = Default::default();
    let mut z_own: Vec<Vec<Vec<f32>>> = Vec::with_capacity(n);
    for task in &tasks.test {
        env.set_task(task)?;
        let mut sum = 0.0;
        let mut zs = Vec::with_capacity(runs);
        for _ in 0..runs {
            let e = protocol.run(env.as_mut(), task, rng)?;
            sum += e.final_return;
            zs.push(e.z);
        }
        per_task[0].push(sum / runs as f64);
        z_own.push(zs);
    }
    let far_task: Vec<usize> = tasks
        .test
        .iter()
        .map(|t| space.farthest(t, &tasks.train))
        .collect::<Result<_>>()?;
    let zero = vec![0.0f32; model.latent_dim];
    for (k, task) in tasks.test.iter().enumerate() {
        env.set_task(task)?;
        for (c, slot) in per_task.iter_mut().enumerate().skip(1) {
            let mut sum = 0.0;
            for shuffled in &z_own[(k + 1) % n] {
                let z: &[f32] = match c {
                    1 => &z_train[far_task[k]],
                    2 => shuffled,
                    _ => &zero,
                };
                sum += deployed_return(model, env.as_mut(), Some(z), rng)?.0;
            }
            slot.push(sum / runs as f64);
        }
    }

    let z: Vec<Vec<f32>> = z_own.iter().map(|zs| zs[0].clone()).collect();
    let test_points: Vec<Vec<f64>> = tasks
        .test
        .iter()
        .map(|t| space.point(t))
        .collect::<Result<_>>()?;
    let (
        path_sets,
        coefficient_spread,
        coefficient_task_r2,
        coefficient_variance_ratio,
        saturated_scores,
    ) = match model.arch() {
        Some(_) => {
            let (mut weights, mut masks) = (Vec::new(), Vec::new());
            let (mut saturated, mut scores) = (0usize, 0usize);
            // Every run's draw of each test task: the variance ratio's within-task part.
            let mut draws: Vec<Vec<Vec<f32>>> = Vec::with_capacity(n);
            for zs in &z_own {
                let mut task_draws = Vec::with_capacity(zs.len());
                for (r, zk) in zs.iter().enumerate() {
                    let HostActor::Symbolic { actions, .. } = model.host_actor(Some(zk))? else {
                        unreachable!("a symbolic architecture has a symbolic actor")
                    };
                    let w: Vec<f32> = actions.iter().flat_map(|a| a.weights.clone()).collect();
                    task_draws.push(w.clone());
                    if r > 0 {
                        continue;
                    }
                    // The first run's draw is the task's formula for spread, R^2, masks.
                    weights.push(w);
                    for p in actions.iter().flat_map(|a| &a.probs) {
                        saturated += ((p / (1.0 - p)).ln().abs() > SATURATED_SCORE) as usize;
                        scores += 1;
                    }
                    masks.push(
                        actions
                            .iter()
                            .flat_map(|a| a.probs.iter().map(|&p| is_selected(p)))
                            .collect(),
                    );
                }
                draws.push(task_draws);
            }
            (
                Some(distinct_path_sets(&masks)),
                coefficient_spread(&weights, &masks),
                coefficient_task_r2(&test_points, &weights, &masks),
                coefficient_variance_ratio(&draws, &masks),
                Some(saturated as f64 / scores.max(1) as f64),
            )
        }
        None => (None, None, None, None, None),
    };
    let mean = per_task
        .clone()
        .map(|v| v.iter().sum::<f64>() / v.len() as f64);
    Ok(ContextAblation {
        runs,
        own_minus_far: Gap::of(&per_task[0], &per_task[1]),
        own_minus_shuffled: Gap::of(&per_task[0], &per_task[2]),
        own_minus_prior: Gap::of(&per_task[0], &per_task[3]),
        per_task,
        mean,
        far_task,
        path_sets,
        coefficient_spread,
        coefficient_task_r2,
        coefficient_variance_ratio,
        saturated_scores,
        probe_r2: probe,
        z_sd_across_tasks: z_sd(&z),
        z,
    })
}

/// Mean over dimensions of the standard deviation across rows.
fn z_sd(z: &[Vec<f32>]) -> f64 {
    let n = z.len() as f64;
    let d = z[0].len();
    (0..d)
        .map(|j| {
            let m = z.iter().map(|r| r[j] as f64).sum::<f64>() / n;
            (z.iter().map(|r| (r[j] as f64 - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        })
        .sum::<f64>()
        / d.max(1) as f64
}

impl ContextAblation {
    /// A plain-text report, one line per test task and the summary.
    pub fn report(&self) -> String {
        let mut s = format!(
            "context ablation, {} run(s) per test task and condition (deployed policy)\n  task  {:>10} {:>10} {:>10} {:>10}  far train task\n",
            self.runs, CONDITIONS[0], CONDITIONS[1], CONDITIONS[2], CONDITIONS[3]
        );
        for k in 0..self.per_task[0].len() {
            s += &format!(
                "  {k:4}  {:10.2} {:10.2} {:10.2} {:10.2}  {}\n",
                self.per_task[0][k],
                self.per_task[1][k],
                self.per_task[2][k],
                self.per_task[3][k],
                self.far_task[k]
            );
        }
        s += &format!(
            "  mean  {:10.2} {:10.2} {:10.2} {:10.2}\n",
            self.mean[0], self.mean[1], self.mean[2], self.mean[3]
        );
        let gap = |g: &Gap| format!("{:+.2} ± {:.2}", g.mean, g.se);
        s += &format!(
            "  own - far {}, own - shuffled {}, own - prior {} (mean ± s.e. over tasks)\n",
            gap(&self.own_minus_far),
            gap(&self.own_minus_shuffled),
            gap(&self.own_minus_prior)
        );
        let opt = |v: Option<f64>, p: usize| v.map_or("-".into(), |x| format!("{x:.p$}"));
        s += &format!(
            "  path sets {}, coefficient spread {} (R^2 from the task {}, between/within-task variance {}), saturated scores {}, probe R^2 (train tasks) {}, sd of z across test tasks {:.4}\n",
            self.path_sets.map_or("-".into(), |v| v.to_string()),
            self.coefficient_spread
                .map_or("-".into(), |v| format!("{:.1} %", 100.0 * v)),
            opt(self.coefficient_task_r2, 2),
            opt(self.coefficient_variance_ratio, 1),
            self.saturated_scores
                .map_or("-".into(), |v| format!("{:.1} %", 100.0 * v)),
            opt(self.probe_r2, 3),
            self.z_sd_across_tasks
        );
        s
    }
}
