//! The cross matrix: every task of a set (the test tasks, or the train tasks) scored with every
//! task's z.
//!
//! Cell `(i, j)` is the mean return on task `i` of the deployed policy with the z that the
//! protocol infers on task `j` (run `r` uses task `j`'s `r`-th draw). The diagonal is
//! each task's own formula. Two things move a cell besides the context: how hard task `i` is
//! (a row effect) and how good formula `j` is on every task (a column effect). A context that
//! chooses the formula shows as what is left on the diagonal after both: the additive two-way
//! fit `M_ij ~ m + a_i + b_j` leaves the residual
//!
//! ```text
//! r_kk = M_kk - mean_j M_kj - mean_i M_ik + mean_ij M_ij
//! ```
//!
//! and a formula that is worth `delta` more on its own task than on others (the same for every
//! task) gives `r_kk = delta (1 - 1/n)` with `n` tasks, so [`CrossMatrix::own_gain`] reports
//! `r_kk * n / (n - 1)`: an estimate of `delta` per task, whose mean over tasks is zero when
//! the context does not choose the formula. The ablation's own - shuffled is this comparison
//! with one foreign formula per task; the matrix uses all `n - 1`.

use crate::inference::ablation::Gap;
use crate::rollout::evaluate::{Protocol, deployed_return};
use anyhow::{Result, bail};
use csp_envs::Task;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// What [`cross_matrix`] measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CrossMatrix {
    /// Evaluation runs per cell.
    pub runs: usize,
    /// `returns[i][j]`: mean return on task `i` with task `j`'s z.
    pub returns: Vec<Vec<f64>>,
    /// Per task, the diagonal's residual of the additive fit scaled by `n / (n - 1)`
    /// (the module's doc): how much better a task's own formula does on it than the row and
    /// column effects predict.
    pub own_gain: Vec<f64>,
    /// Mean and standard error over tasks of [`Self::own_gain`].
    pub own_gain_mean: Gap,
    /// Per task, the best other task's formula on it minus its own (the largest
    /// off-diagonal cell of its row minus the diagonal; biased upward by the noise of the
    /// maximum): how much a better choice of formula from this set could gain.
    pub best_other_minus_own: Vec<f64>,
}

/// Scores each of `tasks` with each one's protocol z, the protocol's `runs` times per cell.
pub fn cross_matrix(
    protocol: &Protocol,
    tasks: &[Task],
    rng: &mut ChaCha8Rng,
) -> Result<CrossMatrix> {
    let (model, runs) = (protocol.model, protocol.runs);
    if !model.is_contextual() {
        bail!("a single-task model takes no context: there is no matrix of contexts to score");
    }
    let n = tasks.len();
    if n < 3 || runs == 0 {
        bail!("the cross matrix needs at least three tasks and one run ({n} tasks, {runs} runs)");
    }
    let mut env = protocol.family.make_env()?;
    // Every task's `runs` draws of z, the columns' contexts.
    let mut draws: Vec<Vec<Vec<f32>>> = Vec::with_capacity(n);
    for task in tasks {
        env.set_task(task)?;
        let mut zs = Vec::with_capacity(runs);
        for _ in 0..runs {
            let (z, _) = protocol.z(env.as_mut(), task, rng)?;
            zs.push(z.expect("a contextual model infers z"));
        }
        draws.push(zs);
    }
    let mut returns = vec![vec![0.0; n]; n];
    for (i, task) in tasks.iter().enumerate() {
        env.set_task(task)?;
        for (j, zs) in draws.iter().enumerate() {
            let mut sum = 0.0;
            for z in zs {
                sum += deployed_return(model, env.as_mut(), Some(z), rng)?.0;
            }
            returns[i][j] = sum / runs as f64;
        }
    }
    let own_gain = diagonal_gain(&returns);
    let best_other_minus_own = (0..n)
        .map(|i| {
            let best = (0..n)
                .filter(|&j| j != i)
                .map(|j| returns[i][j])
                .fold(f64::NEG_INFINITY, f64::max);
            best - returns[i][i]
        })
        .collect();
    Ok(CrossMatrix {
        runs,
        own_gain_mean: Gap::over(&own_gain),
        own_gain,
        returns,
        best_other_minus_own,
    })
}

/// The diagonal residuals of the additive two-way fit of `m` (square), times `n / (n - 1)`.
pub fn diagonal_gain(m: &[Vec<f64>]) -> Vec<f64> {
    let n = m.len();
    let nf = n as f64;
    let row: Vec<f64> = m.iter().map(|r| r.iter().sum::<f64>() / nf).collect();
    let col: Vec<f64> = (0..n)
        .map(|j| m.iter().map(|r| r[j]).sum::<f64>() / nf)
        .collect();
    let grand = row.iter().sum::<f64>() / nf;
    (0..n)
        .map(|k| (m[k][k] - row[k] - col[k] + grand) * nf / (nf - 1.0))
        .collect()
}

impl CrossMatrix {
    /// A plain-text report: the matrix (rows: the task played, columns: whose z) and summary.
    pub fn report(&self) -> String {
        let n = self.returns.len();
        let mut s = format!(
            "cross matrix, {} run(s) per cell (deployed policy): row = task played, column = task whose z\n  task ",
            self.runs
        );
        for j in 0..n {
            s += &format!(" {j:>8}");
        }
        s += "  own gain  best other - own\n";
        for (i, row) in self.returns.iter().enumerate() {
            s += &format!("  {i:4} ");
            for (j, v) in row.iter().enumerate() {
                let mark = if i == j { '*' } else { ' ' };
                s += &format!(" {v:7.1}{mark}");
            }
            s += &format!(
                "  {:+8.2}  {:+8.2}\n",
                self.own_gain[i], self.best_other_minus_own[i]
            );
        }
        s += &format!(
            "  own gain (the diagonal beyond task and formula effects) {:+.2} ± {:.2} (mean ± s.e. over tasks); best other - own {:+.2} (mean)\n",
            self.own_gain_mean.mean,
            self.own_gain_mean.se,
            self.best_other_minus_own.iter().sum::<f64>() / n as f64
        );
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Row and column effects alone leave nothing on the diagonal; a diagonal bonus `delta`
    /// is recovered exactly, whatever the effects.
    #[test]
    fn the_diagonal_gain_removes_task_and_formula_effects_and_recovers_a_bonus() {
        let n = 5;
        let (a, b) = ([3.0, -1.0, 7.0, 0.5, 2.0], [10.0, -4.0, 0.0, 1.5, 6.0]);
        for delta in [0.0, 2.5] {
            let m: Vec<Vec<f64>> = (0..n)
                .map(|i| {
                    (0..n)
                        .map(|j| 100.0 + a[i] + b[j] + if i == j { delta } else { 0.0 })
                        .collect()
                })
                .collect();
            for g in diagonal_gain(&m) {
                assert!((g - delta).abs() < 1e-9, "gain {g}, bonus {delta}");
            }
        }
    }

    /// A good formula (a high column) does not read as its task's gain: own - far and
    /// own - mean-of-row would.
    #[test]
    fn a_formula_that_is_better_everywhere_is_no_gain() {
        let m = vec![
            vec![10.0, 50.0, 10.0],
            vec![12.0, 52.0, 12.0],
            vec![8.0, 48.0, 8.0],
        ];
        for g in diagonal_gain(&m) {
            assert!(g.abs() < 1e-9, "gain {g}");
        }
    }
}
