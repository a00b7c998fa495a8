//! Measures of how much the task context z carries and how much of it reaches the formula.
//!
//! A contextual policy is only contextual if different tasks get different z *and* different
//! z give different formulas. These functions measure both halves, on numbers the caller
//! gathers (the trainer per iteration, [`crate::inference::ablation`] on a trained model):
//!
//! * [`variance_ratio`]: between-task over within-task variance of z. Near 0 (or at most 1)
//!   means the encoder gives every task the same z up to the noise of its context draw.
//! * [`probe_r2`]: a cross-validated linear probe from z to the task's point in
//!   [`crate::task_space::TaskSpace`]: near 1 when z encodes the parameters linearly, near or
//!   below 0 when it carries nothing about them.
//! * [`distinct_path_sets`] and [`coefficient_spread`]: whether the deployed formulas of
//!   different tasks use different paths, and how far their shared coefficients move.
//! * [`coefficient_task_r2`] and [`coefficient_variance_ratio`]: whether that movement follows
//!   the task (a linear function of its parameters; or, whatever the function, larger between
//!   tasks than between context draws of one task) or is jitter.

use crate::support::stats::median;
use nalgebra::DMatrix;

/// Between-task over within-task variance of z: `groups[task][draw][dim]`.
///
/// Between: the variance over tasks of each task's mean z; within: the mean over tasks of the
/// variance over its draws (unbiased); both summed over z's dimensions. `None` with fewer than
/// two tasks or two draws per task, infinite when every draw of a task is the same.
pub fn variance_ratio(groups: &[Vec<Vec<f32>>]) -> Option<f64> {
    if groups.len() < 2 || groups.iter().any(|g| g.len() < 2) {
        return None;
    }
    let dim = groups[0][0].len();
    let means: Vec<Vec<f64>> = groups.iter().map(|g| mean_rows(g)).collect();
    let grand = mean_rows(&means);
    let mut between = 0.0;
    let mut within = 0.0;
    for (g, m) in groups.iter().zip(&means) {
        for d in 0..dim {
            between += (m[d] - grand[d]).powi(2);
            let ss: f64 = g.iter().map(|z| (z[d] as f64 - m[d]).powi(2)).sum();
            within += ss / (g.len() - 1) as f64;
        }
    }
    let t = groups.len() as f64;
    Some((between / (t - 1.0)) / (within / t))
}

fn mean_rows<T: Copy + Into<f64>>(rows: &[Vec<T>]) -> Vec<f64> {
    let mut m = vec![0.0; rows[0].len()];
    for r in rows {
        for (a, &b) in m.iter_mut().zip(r) {
            *a += b.into();
        }
    }
    m.iter_mut().for_each(|v| *v /= rows.len() as f64);
    m
}

/// Folds of [`probe_r2`].
pub const PROBE_FOLDS: usize = 5;
/// Ridge term of the probe, relative to the mean variance of z's dimensions.
const PROBE_RIDGE: f64 = 1e-3;

/// Cross-validated R^2 of a linear map (ridge, with intercept) from `z[i]` to `y[i]`.
///
/// Task `i` is held out in fold `i % folds`; the map is fitted on the other folds and predicts
/// the held-out tasks. Per coordinate of y, `R^2 = 1 - SSE / SST` over all held-out
/// predictions (SST about the mean of all `y`), then the mean over coordinates. 1: z
/// determines the parameters linearly; 0: no better than their mean; below 0: worse. `None`
/// with fewer tasks than `2 * folds`.
pub fn probe_r2(z: &[Vec<f32>], y: &[Vec<f64>], folds: usize) -> Option<f64> {
    let r2 = probe_r2_per_coordinate(z, y, folds)?;
    Some(r2.iter().sum::<f64>() / r2.len() as f64)
}

/// [`probe_r2`] before the mean: one cross-validated R^2 per coordinate of `y` (0 for a
/// coordinate that does not vary).
fn probe_r2_per_coordinate(z: &[Vec<f32>], y: &[Vec<f64>], folds: usize) -> Option<Vec<f64>> {
    let m = z.len();
    if m != y.len() || folds < 2 || m < 2 * folds || z[0].is_empty() || y[0].is_empty() {
        return None;
    }
    let (d, p) = (z[0].len(), y[0].len());
    let mut pred = vec![vec![0.0; p]; m];
    for f in 0..folds {
        let train: Vec<usize> = (0..m).filter(|i| i % folds != f).collect();
        let zm = mean_rows(&train.iter().map(|&i| z[i].clone()).collect::<Vec<_>>());
        let ym = mean_rows(&train.iter().map(|&i| y[i].clone()).collect::<Vec<_>>());
        let x = DMatrix::from_fn(train.len(), d, |r, c| z[train[r]][c] as f64 - zm[c]);
        let t = DMatrix::from_fn(train.len(), p, |r, c| y[train[r]][c] - ym[c]);
        let mut xtx = x.transpose() * &x;
        let scale = xtx.trace() / (d * train.len()) as f64;
        let lambda = PROBE_RIDGE * scale.max(1e-12) * train.len() as f64;
        for i in 0..d {
            xtx[(i, i)] += lambda;
        }
        let beta = xtx.cholesky()?.solve(&(x.transpose() * t));
        for i in (0..m).filter(|i| i % folds == f) {
            for c in 0..p {
                let dot: f64 = (0..d)
                    .map(|k| (z[i][k] as f64 - zm[k]) * beta[(k, c)])
                    .sum();
                pred[i][c] = ym[c] + dot;
            }
        }
    }
    let yall = mean_rows(y);
    Some(
        (0..p)
            .map(|c| {
                let sse: f64 = (0..m).map(|i| (y[i][c] - pred[i][c]).powi(2)).sum();
                let sst: f64 = (0..m).map(|i| (y[i][c] - yall[c]).powi(2)).sum();
                if sst > 0.0 { 1.0 - sse / sst } else { 0.0 }
            })
            .collect(),
    )
}

/// Whether the coefficients follow the task: for each coefficient every task keeps, the
/// cross-validated R^2 ([`probe_r2`]'s probe, the other way round) of a linear map from the
/// task's parameters `points[task]` to the coefficient; the median over coefficients.
///
/// Near 1: the coefficients are a function of the task, however small their spread; near or
/// below 0: they move with the noise of each task's context draw, not with the task. `None`
/// when no coefficient is kept by every task or there are fewer than `2 * PROBE_FOLDS` tasks.
pub fn coefficient_task_r2(
    points: &[Vec<f64>],
    weights: &[Vec<f32>],
    masks: &[Vec<bool>],
) -> Option<f64> {
    if weights.is_empty() || weights.len() != masks.len() || points.len() != weights.len() {
        return None;
    }
    let kept: Vec<usize> = (0..weights[0].len())
        .filter(|&i| masks.iter().all(|m| m[i]))
        .collect();
    if kept.is_empty() {
        return None;
    }
    let x: Vec<Vec<f32>> = points
        .iter()
        .map(|p| p.iter().map(|&v| v as f32).collect())
        .collect();
    let y: Vec<Vec<f64>> = weights
        .iter()
        .map(|w| kept.iter().map(|&i| w[i] as f64).collect())
        .collect();
    let mut r2 = probe_r2_per_coordinate(&x, &y, PROBE_FOLDS)?;
    Some(median(&mut r2))
}

/// Whether the coefficients differ between tasks more than between context draws of one task:
/// `weights[task][draw]` are the generated weights of each draw of z, `masks[task]` each task's
/// deployed mask. For each weight kept by every task, [`variance_ratio`] over tasks and draws;
/// the median of these. Unlike [`coefficient_task_r2`] it assumes no form for how the task sets
/// a coefficient: well above 1 when each task gets coefficients of its own, about 1 or below
/// when the spread between tasks is the draws' noise. `None` when no weight is kept by every
/// task, or with fewer than two tasks or two draws per task.
pub fn coefficient_variance_ratio(weights: &[Vec<Vec<f32>>], masks: &[Vec<bool>]) -> Option<f64> {
    if weights.len() < 2 || weights.len() != masks.len() || weights.iter().any(|w| w.len() < 2) {
        return None;
    }
    let mut ratios: Vec<f64> = (0..weights[0][0].len())
        .filter(|&i| masks.iter().all(|m| m[i]))
        .filter_map(|i| {
            let groups: Vec<Vec<Vec<f32>>> = weights
                .iter()
                .map(|draws| draws.iter().map(|w| vec![w[i]]).collect())
                .collect();
            variance_ratio(&groups).filter(|r| r.is_finite())
        })
        .collect();
    (!ratios.is_empty()).then(|| median(&mut ratios))
}

/// Number of different masks among `masks` (one per task, every action dimension's paths).
pub fn distinct_path_sets(masks: &[Vec<bool>]) -> usize {
    let mut seen: Vec<&Vec<bool>> = Vec::new();
    for m in masks {
        if !seen.contains(&m) {
            seen.push(m);
        }
    }
    seen.len()
}

/// Median relative spread of the coefficients that every task keeps.
///
/// `weights[task]` and `masks[task]` are the generated weights and deployed masks of each task
/// (all action dimensions, one flat layout). For each weight kept by every task:
/// `sd over tasks / mean over tasks of |w|`; the median of these. `None` when no weight is
/// kept by every task or there are fewer than two tasks.
pub fn coefficient_spread(weights: &[Vec<f32>], masks: &[Vec<bool>]) -> Option<f64> {
    if weights.len() < 2 || weights.len() != masks.len() {
        return None;
    }
    let t = weights.len() as f64;
    let mut spreads: Vec<f64> = (0..weights[0].len())
        .filter(|&i| masks.iter().all(|m| m[i]))
        .filter_map(|i| {
            let w: Vec<f64> = weights.iter().map(|w| w[i] as f64).collect();
            let mean = w.iter().sum::<f64>() / t;
            let sd = (w.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (t - 1.0)).sqrt();
            let scale = w.iter().map(|v| v.abs()).sum::<f64>() / t;
            (scale > 0.0).then(|| sd / scale)
        })
        .collect();
    if spreads.is_empty() {
        return None;
    }
    Some(median(&mut spreads))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Forty tasks with one parameter each, and z from an `encoder` of that parameter.
    fn tasks_and_z(
        encoder: impl Fn(f64, &mut ChaCha8Rng) -> Vec<f32>,
    ) -> (Vec<Vec<f32>>, Vec<Vec<f64>>) {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let y: Vec<Vec<f64>> = (0..40).map(|_| vec![rng.random_range(-1.0..1.0)]).collect();
        let z = y.iter().map(|p| encoder(p[0], &mut rng)).collect();
        (z, y)
    }

    #[test]
    fn a_probe_reads_a_linear_code_and_nothing_from_a_collapsed_one() {
        let (z, y) = tasks_and_z(|g, r| {
            vec![
                (2.0 * g + 0.01 * r.random::<f64>()) as f32,
                r.random::<f32>(),
                0.5,
            ]
        });
        let r2 = probe_r2(&z, &y, PROBE_FOLDS).unwrap();
        assert!(r2 > 0.99, "{r2}");
        // A collapsed encoder: every task's z is one point plus noise unrelated to the task.
        let (z, y) = tasks_and_z(|_, r| (0..5).map(|_| 0.3 + 0.01 * r.random::<f32>()).collect());
        let r2 = probe_r2(&z, &y, PROBE_FOLDS).unwrap();
        assert!(r2 < 0.05, "{r2}");
        assert_eq!(probe_r2(&z[..9], &y[..9], PROBE_FOLDS), None);
    }

    #[test]
    fn coefficients_that_follow_the_task_score_near_one_and_jitter_near_zero() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let points: Vec<Vec<f64>> = (0..20).map(|_| vec![rng.random_range(-1.0..1.0)]).collect();
        let masks = vec![vec![true, true, false]; 20];
        // Coefficient 0 moves 2 % with the task, coefficient 1 is 1.5 + 0.03 * task; the third
        // is not kept. Small spreads, but set by the task.
        let follows: Vec<Vec<f32>> = points
            .iter()
            .map(|p| vec![(1.0 + 0.02 * p[0]) as f32, (1.5 + 0.03 * p[0]) as f32, 9.0])
            .collect();
        let r2 = coefficient_task_r2(&points, &follows, &masks).unwrap();
        assert!(r2 > 0.99, "{r2}");
        // The same spread drawn independently of the task.
        let jitter: Vec<Vec<f32>> = (0..20)
            .map(|_| {
                let mut w = || 1.0 + 0.02 * rng.random_range(-1.0f32..1.0);
                vec![w(), w(), 9.0]
            })
            .collect();
        let r2 = coefficient_task_r2(&points, &jitter, &masks).unwrap();
        assert!(r2 < 0.2, "{r2}");
        assert_eq!(
            coefficient_task_r2(&points, &follows, &vec![vec![false; 3]; 20]),
            None
        );
        assert_eq!(
            coefficient_task_r2(&points[..9], &follows[..9], &masks[..9]),
            None
        );
    }

    #[test]
    fn the_coefficient_variance_ratio_tells_task_coefficients_from_draw_noise() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let masks = vec![vec![true, true, false]; 8];
        // Eight tasks, four draws each: coefficients 0 and 1 set by the task (any function of
        // it, here a square), plus draw noise ten times smaller.
        let by_task: Vec<Vec<Vec<f32>>> = (0..8)
            .map(|k| {
                let c = (k as f32 * 0.3 - 1.0).powi(2);
                (0..4)
                    .map(|_| {
                        let mut n = || 0.01 * rng.random_range(-1.0f32..1.0);
                        vec![1.0 + 0.1 * c + n(), 2.0 - 0.1 * c + n(), 5.0]
                    })
                    .collect()
            })
            .collect();
        let r = coefficient_variance_ratio(&by_task, &masks).unwrap();
        assert!(r > 20.0, "{r}");
        // The same noise and no task effect.
        let noise: Vec<Vec<Vec<f32>>> = (0..8)
            .map(|_| {
                (0..4)
                    .map(|_| {
                        let mut n = || 0.01 * rng.random_range(-1.0f32..1.0);
                        vec![1.0 + n(), 2.0 + n(), 5.0]
                    })
                    .collect()
            })
            .collect();
        let r = coefficient_variance_ratio(&noise, &masks).unwrap();
        assert!(r < 3.0, "{r}");
        assert_eq!(coefficient_variance_ratio(&noise[..1], &masks[..1]), None);
        assert_eq!(
            coefficient_variance_ratio(&noise, &vec![vec![false; 3]; 8]),
            None
        );
    }

    #[test]
    fn the_variance_ratio_separates_task_codes_from_noise() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let draws = |centre: f32, noise: f32, rng: &mut ChaCha8Rng| -> Vec<Vec<f32>> {
            (0..4)
                .map(|_| vec![centre + noise * rng.random_range(-1.0f32..1.0)])
                .collect()
        };
        let coded: Vec<_> = (0..10).map(|k| draws(k as f32, 0.1, &mut rng)).collect();
        assert!(variance_ratio(&coded).unwrap() > 100.0);
        let collapsed: Vec<_> = (0..10).map(|_| draws(0.0, 0.1, &mut rng)).collect();
        let r = variance_ratio(&collapsed).unwrap();
        assert!(r < 3.0, "{r}");
        assert_eq!(variance_ratio(&coded[..1]), None);
    }

    #[test]
    fn path_sets_and_spread_count_what_differs() {
        let m = vec![
            vec![true, false, true],
            vec![true, false, true],
            vec![true, true, true],
        ];
        assert_eq!(distinct_path_sets(&m), 2);
        let w = vec![
            vec![1.0, 5.0, -2.0],
            vec![1.0, 6.0, -2.0],
            vec![1.0, 7.0, -2.0],
        ];
        // Weights 0 and 2 are kept everywhere and do not move; weight 1 is not always kept.
        assert_eq!(coefficient_spread(&w, &m), Some(0.0));
        let w2 = vec![
            vec![1.0, 0.0, -1.0],
            vec![3.0, 0.0, -3.0],
            vec![2.0, 0.0, -2.0],
        ];
        let s = coefficient_spread(&w2, &m).unwrap();
        assert!((s - 0.5).abs() < 1e-12, "{s}");
        assert_eq!(
            coefficient_spread(&w2, &[vec![false; 3], m[1].clone(), m[2].clone()]),
            None
        );
    }
}
