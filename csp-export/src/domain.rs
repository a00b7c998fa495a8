//! The observation domain: where the exported formula is simplified and verified.
//!
//! A family states bounds for its observations, but some are infinite (the cart-pole's
//! velocities). Interval arithmetic needs finite boxes to prove anything, so an infinite bound
//! is replaced by what real rollouts of the task reach, widened by [`OBSERVED_MARGIN`] of the
//! observed range on each side (at least [`MIN_OBSERVED_HALF_WIDTH`]): the formula is exact
//! (clamps removed only where they cannot bind) on that box, and the box is printed with the
//! policy. Finite family bounds are used as they are.
//!
//! Rollouts run the family's environment with the context's task: half of them act with the
//! pruned formula itself (the states the policy will meet), half with uniform random actions
//! (states it may meet after a disturbance). Every state is kept for verification.

use crate::interval::Interval;
use csp_envs::{EnvError, EnvSpec, Task, TaskFamily};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// An infinite bound becomes the observed range widened by this fraction of it on each side.
pub const OBSERVED_MARGIN: f64 = 0.5;
/// The least half-width of a box side derived from observations (a constant observation
/// still gets a box of width 2e-3).
pub const MIN_OBSERVED_HALF_WIDTH: f64 = 1e-3;

/// Where one side of the box comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoundSource {
    /// The family's finite bound.
    Family,
    /// Observed in rollouts and context transitions, widened.
    Observed,
}

/// The box of observations the formula is simplified and verified on.
#[derive(Clone, Debug, PartialEq)]
pub struct Domain {
    pub ranges: Vec<Interval>,
    pub sources: Vec<BoundSource>,
}

impl Domain {
    /// The family's bounds where finite; elsewhere the range of `observed` (row-major
    /// states of `low.len()` values), widened. Fails if a dimension with an infinite bound was
    /// never observed.
    pub fn new(low: &[f64], high: &[f64], observed: &[f64]) -> Result<Domain, String> {
        let n = low.len();
        let mut ranges = Vec::with_capacity(n);
        let mut sources = Vec::with_capacity(n);
        for i in 0..n {
            if low[i].is_finite() && high[i].is_finite() {
                ranges.push(Interval::new(low[i], high[i]));
                sources.push(BoundSource::Family);
                continue;
            }
            let seen = observed
                .chunks_exact(n)
                .map(|s| s[i])
                .filter(|v| v.is_finite());
            let (lo, hi) = seen.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            });
            if lo > hi {
                return Err(format!(
                    "observation {i} has an infinite bound and no observed value to bound it"
                ));
            }
            let pad = (OBSERVED_MARGIN * (hi - lo)).max(MIN_OBSERVED_HALF_WIDTH);
            let (lo, hi) = ((lo - pad).max(low[i]), (hi + pad).min(high[i]));
            ranges.push(Interval::new(lo, hi));
            sources.push(BoundSource::Observed);
        }
        Ok(Domain { ranges, sources })
    }

    /// `n` states drawn uniformly from the box, row-major.
    pub fn sample(&self, n: usize, seed: u64) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut out = Vec::with_capacity(n * self.ranges.len());
        for _ in 0..n {
            for r in &self.ranges {
                out.push(if r.lo < r.hi {
                    rng.random_range(r.lo..=r.hi)
                } else {
                    r.lo
                });
            }
        }
        out
    }
}

/// How many rollouts to run for the domain and the verification states.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RolloutOptions {
    /// Rollouts acting with the formula.
    pub with_policy: usize,
    /// Rollouts acting uniformly at random.
    pub random: usize,
    pub seed: u64,
}

impl Default for RolloutOptions {
    fn default() -> Self {
        Self {
            with_policy: 4,
            random: 4,
            seed: 0,
        }
    }
}

/// The states of rollouts of `task` (row-major, `spec.obs_dim` values each): the first
/// observation and every next one, up to the horizon or termination. `policy(obs, action)`
/// writes the action in `[-1, 1]`-bounded units of the environment spec.
pub fn rollout_states(
    family: &dyn TaskFamily,
    task: &Task,
    policy: &dyn Fn(&[f64], &mut [f64]),
    opts: RolloutOptions,
) -> Result<Vec<f64>, EnvError> {
    let spec: EnvSpec = family.spec();
    let mut env = family.make_env()?;
    env.set_task(task)?;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed ^ 0x5eed_f0a1);
    let mut states = Vec::new();
    let mut obs = vec![0.0; spec.obs_dim];
    let mut action = vec![0.0; spec.action_dim];
    for k in 0..opts.with_policy + opts.random {
        env.reset(opts.seed.wrapping_add(k as u64), &mut obs);
        states.extend_from_slice(&obs);
        for _ in 0..spec.horizon {
            if k < opts.with_policy {
                policy(&obs, &mut action);
            } else {
                for (a, (lo, hi)) in action
                    .iter_mut()
                    .zip(spec.action_low.iter().zip(&spec.action_high))
                {
                    *a = rng.random_range(*lo..=*hi);
                }
            }
            let step = env.step(&action, &mut obs);
            if !obs.iter().all(|v| v.is_finite()) {
                break;
            }
            states.extend_from_slice(&obs);
            if step.terminated || step.truncated {
                break;
            }
        }
    }
    Ok(states)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn infinite_bounds_come_from_observations_widened() {
        let low = [-1.0, f64::NEG_INFINITY];
        let high = [1.0, f64::INFINITY];
        let observed = [0.0, -2.0, 0.5, 4.0, 0.2, 1.0];
        let d = Domain::new(&low, &high, &observed).unwrap();
        assert_eq!(d.ranges[0], Interval::new(-1.0, 1.0));
        assert_eq!(d.ranges[1], Interval::new(-5.0, 7.0));
        assert_eq!(d.sources, [BoundSource::Family, BoundSource::Observed]);
        let err = Domain::new(&low, &high, &[]).unwrap_err();
        assert!(err.contains("observation 1"), "{err}");
    }

    #[test]
    fn samples_stay_in_the_box() {
        let d = Domain::new(&[-1.0, 2.0], &[1.0, 3.0], &[]).unwrap();
        let s = d.sample(500, 3);
        assert_eq!(s.len(), 1000);
        for st in s.chunks_exact(2) {
            assert!((-1.0..=1.0).contains(&st[0]) && (2.0..=3.0).contains(&st[1]));
        }
        assert_eq!(s, d.sample(500, 3));
    }

    #[test]
    fn cartpole_rollouts_cover_policy_and_random_states() {
        let fam = csp_envs::family("cartpole-fl-ood").unwrap();
        let task = fam.sample_tasks(0).test[0].clone();
        let push_right = |_: &[f64], a: &mut [f64]| a[0] = 1.0;
        let states =
            rollout_states(fam.as_ref(), &task, &push_right, RolloutOptions::default()).unwrap();
        assert_eq!(states.len() % 4, 0);
        assert!(
            states.len() / 4 > 8,
            "at least one state per rollout plus steps"
        );
        assert!(states.iter().all(|v| v.is_finite()));
        // Pushing right for a whole episode moves the cart right.
        assert!(states.chunks_exact(4).any(|s| s[1] > 0.5));
    }
}
