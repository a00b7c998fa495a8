//! Many environments of one family stepped together, across cores, into flat buffers.
//!
//! [`VecEnv`] owns `n` instances and row-major buffers: observations `n * obs_dim`, rewards,
//! terminated and truncated flags `n` each. [`VecEnv::step_all`] takes `n * action_dim`
//! actions and steps every environment once on rayon's pool (in contiguous blocks of
//! environments, four per thread; each block writes only its own rows, so no locking). There is
//! no automatic reset: the caller decides when and with which seed an episode restarts
//! ([`VecEnv::reset_one`], or [`VecEnv::step_or_reset`], which resets the marked environments
//! instead of stepping them: Gymnasium's next-step autoreset, as Python's `csp.CspVectorEnv`
//! uses it).
//!
//! Parallelism pays when a step costs microseconds (the lander, the MuJoCo families); a
//! cart-pole step costs nanoseconds, less than handing work to another thread, so a family
//! whose [`TaskFamily::cheap_step`] is true is stepped on the calling thread
//! ([`VecEnv::set_parallel`] overrides; `cargo bench -p csp-envs --bench vec_env` prints the
//! speed-up per family).

use crate::{Env, EnvError, EnvSpec, StepResult, Task, TaskFamily};
use rayon::prelude::*;

/// The result of stepping every environment once (views into the [`VecEnv`]'s buffers).
#[derive(Clone, Copy, Debug)]
pub struct StepBatch<'a> {
    /// `n * obs_dim` next observations, one row per environment.
    pub obs: &'a [f64],
    pub rewards: &'a [f64],
    pub terminated: &'a [bool],
    pub truncated: &'a [bool],
}

/// `n` environments of one family with flat observation/reward/flag buffers.
pub struct VecEnv {
    spec: EnvSpec,
    envs: Vec<Box<dyn Env>>,
    obs: Vec<f64>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    /// What each environment's last step returned (written by the workers).
    results: Vec<StepResult>,
    parallel: bool,
}

impl std::fmt::Debug for VecEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VecEnv")
            .field("family", &self.spec.name)
            .field("n", &self.envs.len())
            .field("parallel", &self.parallel)
            .finish_non_exhaustive()
    }
}

impl VecEnv {
    /// `n` fresh environments of `family` (each needs a task and a reset before stepping),
    /// stepped in parallel unless the family's step is cheap.
    pub fn new(family: &dyn TaskFamily, n: usize) -> Result<Self, EnvError> {
        let spec = family.spec();
        let envs = (0..n)
            .map(|_| family.make_env())
            .collect::<Result<Vec<_>, _>>()?;
        Ok(VecEnv {
            obs: vec![0.0; n * spec.obs_dim],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            results: vec![
                StepResult {
                    reward: 0.0,
                    terminated: false,
                    truncated: false,
                };
                n
            ],
            spec,
            envs,
            parallel: !family.cheap_step(),
        })
    }

    /// Steps on rayon's pool (`true`, the default) or on the calling thread.
    pub fn set_parallel(&mut self, parallel: bool) {
        self.parallel = parallel;
    }

    pub fn len(&self) -> usize {
        self.envs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// Environment `i` (e.g. to draw its scene).
    pub fn env(&self, i: usize) -> &dyn Env {
        self.envs[i].as_ref()
    }

    /// One task per environment (`tasks.len() == len()`).
    pub fn set_tasks(&mut self, tasks: &[Task]) -> Result<(), EnvError> {
        self.check_len("tasks", tasks.len(), self.envs.len())?;
        for (env, task) in self.envs.iter_mut().zip(tasks) {
            env.set_task(task)?;
        }
        Ok(())
    }

    pub fn set_task(&mut self, i: usize, task: &Task) -> Result<(), EnvError> {
        self.envs[i].set_task(task)
    }

    /// Resets every environment, environment `i` with `seeds[i]`; returns all observations.
    pub fn reset_all(&mut self, seeds: &[u64]) -> Result<&[f64], EnvError> {
        self.check_len("seeds", seeds.len(), self.envs.len())?;
        let d = self.spec.obs_dim;
        let block = self.block();
        let work = |(env, obs, &seed): (&mut Box<dyn Env>, &mut [f64], &u64)| {
            env.reset(seed, obs);
        };
        if self.parallel {
            self.envs
                .par_iter_mut()
                .zip(self.obs.par_chunks_mut(d))
                .zip(seeds.par_iter())
                .with_min_len(block)
                .map(|((e, o), s)| (e, o, s))
                .for_each(work);
        } else {
            self.envs
                .iter_mut()
                .zip(self.obs.chunks_mut(d))
                .zip(seeds)
                .map(|((e, o), s)| (e, o, s))
                .for_each(work);
        }
        self.terminated.iter_mut().for_each(|t| *t = false);
        self.truncated.iter_mut().for_each(|t| *t = false);
        Ok(&self.obs)
    }

    /// Resets environment `i` alone; returns its observation row.
    pub fn reset_one(&mut self, i: usize, seed: u64) -> &[f64] {
        let d = self.spec.obs_dim;
        let row = &mut self.obs[i * d..(i + 1) * d];
        self.envs[i].reset(seed, row);
        self.terminated[i] = false;
        self.truncated[i] = false;
        row
    }

    /// Steps every environment once with its row of `actions` (`len() * action_dim`).
    pub fn step_all(&mut self, actions: &[f64]) -> Result<StepBatch<'_>, EnvError> {
        self.step_where(actions, None)
    }

    /// One call for every environment: environment `i` is reset with `seeds[i]` where
    /// `reset[i]` is set (reward 0, neither flag), and stepped with its row of `actions`
    /// otherwise. With `reset` the flags of the previous step, this is Gymnasium's next-step
    /// autoreset.
    pub fn step_or_reset(
        &mut self,
        actions: &[f64],
        reset: &[bool],
        seeds: &[u64],
    ) -> Result<StepBatch<'_>, EnvError> {
        self.check_len("reset", reset.len(), self.envs.len())?;
        self.check_len("seeds", seeds.len(), self.envs.len())?;
        self.step_where(actions, Some((reset, seeds)))
    }

    fn step_where(
        &mut self,
        actions: &[f64],
        resets: Option<(&[bool], &[u64])>,
    ) -> Result<StepBatch<'_>, EnvError> {
        let (d, a) = (self.spec.obs_dim, self.spec.action_dim);
        self.check_len("actions", actions.len(), self.envs.len() * a)?;
        let block = self.block();
        let work = |i: usize, env: &mut Box<dyn Env>, obs: &mut [f64], act: &[f64]| match resets {
            Some((reset, seeds)) if reset[i] => {
                env.reset(seeds[i], obs);
                StepResult {
                    reward: 0.0,
                    terminated: false,
                    truncated: false,
                }
            }
            _ => env.step(act, obs),
        };
        let results = &mut self.results;
        if self.parallel {
            self.envs
                .par_iter_mut()
                .zip(self.obs.par_chunks_mut(d))
                .zip(actions.par_chunks(a))
                .enumerate()
                .zip(results.par_iter_mut())
                .with_min_len(block)
                .for_each(|((i, ((env, obs), act)), r)| *r = work(i, env, obs, act));
        } else {
            self.envs
                .iter_mut()
                .zip(self.obs.chunks_mut(d))
                .zip(actions.chunks(a))
                .enumerate()
                .zip(results.iter_mut())
                .for_each(|((i, ((env, obs), act)), r)| *r = work(i, env, obs, act));
        }
        for (i, r) in self.results.iter().enumerate() {
            self.rewards[i] = r.reward;
            self.terminated[i] = r.terminated;
            self.truncated[i] = r.truncated;
        }
        Ok(self.batch())
    }

    /// The buffers as they stand (after the last reset or step).
    pub fn batch(&self) -> StepBatch<'_> {
        StepBatch {
            obs: &self.obs,
            rewards: &self.rewards,
            terminated: &self.terminated,
            truncated: &self.truncated,
        }
    }

    /// Environments per rayon task: four contiguous blocks per thread, so a step costs a few
    /// hand-offs per thread rather than one per environment, and a thread that finishes its
    /// blocks early can still take over another's.
    fn block(&self) -> usize {
        self.envs
            .len()
            .div_ceil(4 * rayon::current_num_threads())
            .max(1)
    }

    fn check_len(&self, what: &'static str, got: usize, want: usize) -> Result<(), EnvError> {
        if got == want {
            Ok(())
        } else {
            Err(EnvError::WrongLength {
                context: format!("VecEnv of {} x {}", self.envs.len(), self.spec.name),
                what,
                expected: want,
                got,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::family;

    /// Parallel and serial stepping give identical buffers, equal to stepping each env alone.
    #[test]
    fn parallel_equals_serial_equals_single() {
        for name in ["cartpole-fl-ood", "lunarlander-params"] {
            let fam = family(name).unwrap();
            let tasks = fam.sample_tasks(3).train;
            let n = 5;
            let spec = fam.spec();
            let mut runs = Vec::new();
            for parallel in [true, false] {
                let mut v = VecEnv::new(fam.as_ref(), n).unwrap();
                v.set_parallel(parallel);
                v.set_tasks(&tasks[..n]).unwrap();
                let seeds: Vec<u64> = (0..n as u64).map(|i| 100 + i).collect();
                let mut trace = v.reset_all(&seeds).unwrap().to_vec();
                for t in 0..30 {
                    let actions: Vec<f64> = (0..n * spec.action_dim)
                        .map(|k| (0.37 * t as f64 + 1.3 * k as f64).sin())
                        .collect();
                    let b = v.step_all(&actions).unwrap();
                    trace.extend_from_slice(b.obs);
                    trace.extend_from_slice(b.rewards);
                }
                runs.push(trace);
            }
            assert_eq!(runs[0], runs[1], "{name}");
            // Environment 2 stepped alone matches its row.
            let mut env = fam.make_env().unwrap();
            env.set_task(&tasks[2]).unwrap();
            let mut obs = vec![0.0; spec.obs_dim];
            env.reset(102, &mut obs);
            let d = spec.obs_dim;
            assert_eq!(&runs[0][2 * d..3 * d], &obs[..]);
        }
    }

    /// `step_or_reset` resets exactly the marked environments (as `reset_one` would, reward
    /// 0 and no flags) and steps the others as `step_all` does, in parallel and serially.
    #[test]
    fn step_or_reset_resets_the_marked_and_steps_the_rest() {
        let fam = family("lunarlander-params").unwrap();
        let tasks = fam.sample_tasks(1).train;
        let (n, a) = (4, fam.spec().action_dim);
        let actions: Vec<f64> = (0..n * a).map(|k| 0.3 * k as f64 - 0.5).collect();
        let reset = [false, true, false, true];
        let seeds = [7, 8, 9, 10];
        let mut outs = Vec::new();
        for parallel in [true, false] {
            let mut v = VecEnv::new(fam.as_ref(), n).unwrap();
            v.set_parallel(parallel);
            v.set_tasks(&tasks[..n]).unwrap();
            v.reset_all(&[1, 2, 3, 4]).unwrap();
            let mut plain = VecEnv::new(fam.as_ref(), n).unwrap();
            plain.set_tasks(&tasks[..n]).unwrap();
            plain.reset_all(&[1, 2, 3, 4]).unwrap();
            let stepped = plain.step_all(&actions).unwrap().obs.to_vec();
            let b = v.step_or_reset(&actions, &reset, &seeds).unwrap();
            let d = fam.spec().obs_dim;
            for i in 0..n {
                let row = &b.obs[i * d..(i + 1) * d];
                if reset[i] {
                    let mut fresh = fam.make_env().unwrap();
                    fresh.set_task(&tasks[i]).unwrap();
                    let mut obs = vec![0.0; d];
                    fresh.reset(seeds[i], &mut obs);
                    assert_eq!(row, &obs[..], "env {i}");
                    assert_eq!(b.rewards[i], 0.0);
                    assert!(!b.terminated[i] && !b.truncated[i]);
                } else {
                    assert_eq!(row, &stepped[i * d..(i + 1) * d], "env {i}");
                    assert_ne!(b.rewards[i], 0.0);
                }
            }
            outs.push(b.obs.to_vec());
        }
        assert_eq!(outs[0], outs[1]);
    }

    #[test]
    fn wrong_buffer_lengths_are_errors() {
        let fam = family("cartpole-fl-ood").unwrap();
        let mut v = VecEnv::new(fam.as_ref(), 3).unwrap();
        let err = v.reset_all(&[1, 2]).unwrap_err().to_string();
        assert!(err.contains("expected 3 seeds, got 2"), "{err}");
        v.reset_all(&[1, 2, 3]).unwrap();
        assert!(v.step_all(&[0.0; 4]).is_err());
        assert!(v.set_tasks(&fam.sample_tasks(0).train).is_err());
    }

    #[test]
    fn reset_one_clears_that_env_flags() {
        let fam = family("cartpole-fl-ood").unwrap();
        let mut v = VecEnv::new(fam.as_ref(), 2).unwrap();
        v.reset_all(&[1, 2]).unwrap();
        // Push both carts one way until both episodes end.
        for _ in 0..200 {
            let b = v.step_all(&[1.0, 1.0]).unwrap();
            if b.terminated.iter().all(|&t| t) {
                break;
            }
        }
        assert!(v.batch().terminated.iter().all(|&t| t));
        let row = v.reset_one(1, 9).to_vec();
        assert_eq!(v.batch().terminated, &[true, false]);
        assert_eq!(&v.batch().obs[4..], &row[..]);
    }
}
