//! [`CspModel`]: a trained (or freshly initialised) contextual symbolic policy for inference.
//!
//! This is the contract with `csp-export`: load a run or checkpoint, infer z from a context,
//! and read the generated weights, biases and selection probabilities of every action
//! dimension in `SymbolicArch`'s flat layout, or run the deployed network (mask `p > 0.5`) in
//! f64 to verify an exported formula against.

use crate::checkpoint::{ModelFile, read_model};
use crate::config::{PolicyKind, Setting, TrainConfig, family_defaults};
use crate::nets::encoder::INPUT_NORM_PREFIX;
use crate::nets::params::ParamStore;
use crate::nets::policy::PolicyNets;
use crate::rollout::evaluate::Protocol;
use crate::transition::Transition;
use anyhow::{Result, bail};
use candle_core::{DType, Device, Tensor};
use csp_envs::{Task, TaskFamily, TaskSet};
use csp_runtime::SymbolicArch;
use csp_runtime::arch::SELECT_THRESHOLD;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};

use crate::nets::symbolic::params::ActionParams;

/// A policy loaded for inference (any actor); [`CspModel`] is the symbolic one.
#[derive(Debug)]
pub struct TrainedPolicy {
    pub config: TrainConfig,
    pub model: PolicyNets,
    pub tasks: TaskSet,
    pub iteration: usize,
    pub source: PathBuf,
}

impl TrainedPolicy {
    /// Loads the encoder and actor from a run directory, checkpoint directory or model file.
    pub fn load(path: &Path, device: &Device) -> Result<Self> {
        let f = read_model(path)?;
        Self::from_file(f, device)
    }

    fn from_file(f: ModelFile, device: &Device) -> Result<Self> {
        let mut ps = ParamStore::new(device);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let model = PolicyNets::new(
            &mut ps,
            &f.config,
            f.obs_dim,
            f.action_dim,
            &f.tasks,
            &mut rng,
        )?;
        let origin = f.path.display().to_string();
        ps.load_prefix(&f.tensors, "encoder.", &origin)?;
        ps.load_prefix(&f.tensors, INPUT_NORM_PREFIX, &origin)?;
        ps.load_prefix(&f.tensors, "actor.", &origin)?;
        Ok(Self {
            config: f.config,
            model,
            tasks: f.tasks,
            iteration: f.iteration,
            source: f.path,
        })
    }

    /// The evaluation protocol of this model on `family`, `runs` runs per task, with the run's
    /// own number of prior trajectories.
    pub fn protocol<'a>(&'a self, family: &'a dyn TaskFamily, runs: usize) -> Protocol<'a> {
        Protocol {
            model: &self.model,
            family,
            runs,
            n_prior: self.config.eval_prior_trajectories,
        }
    }
}

/// A contextual symbolic policy for inference.
#[derive(Debug)]
pub struct CspModel {
    inner: TrainedPolicy,
    arch: SymbolicArch,
}

impl CspModel {
    /// A run directory (its latest good checkpoint), a checkpoint directory, or a
    /// `model.safetensors` file.
    pub fn load(path: &Path, device: &Device) -> Result<CspModel> {
        Self::from_loaded(TrainedPolicy::load(path, device)?)
    }

    fn from_loaded(inner: TrainedPolicy) -> Result<CspModel> {
        if inner.config.policy != PolicyKind::Symbolic {
            bail!(
                "{}: this run trained PEARL's neural actor (`policy = mlp`); there is no symbolic policy to export",
                inner.source.display()
            );
        }
        let arch = inner.model.arch().expect("symbolic actor").clone();
        Ok(CspModel { inner, arch })
    }

    /// A randomly initialised model of `family` with its CPU-setting shapes (for integrating
    /// before a trained model exists). Task sets come from `seed`.
    pub fn new_untrained(family: &str, seed: u64, device: &Device) -> Result<CspModel> {
        let fam = csp_envs::family(family)?;
        let spec = fam.spec();
        let mut config = family_defaults(family, Setting::Cpu)?;
        config.seed = seed;
        let mut ps = ParamStore::new(device);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let tasks = fam.sample_tasks(seed);
        let model = PolicyNets::new(
            &mut ps,
            &config,
            spec.obs_dim,
            spec.action_dim,
            &tasks,
            &mut rng,
        )?;
        Self::from_loaded(TrainedPolicy {
            tasks,
            config,
            model,
            iteration: 0,
            source: PathBuf::from("<untrained>"),
        })
    }

    /// [`TrainedPolicy::protocol`].
    pub fn protocol<'a>(&'a self, family: &'a dyn TaskFamily, runs: usize) -> Protocol<'a> {
        self.inner.protocol(family, runs)
    }

    /// Registry name of the family, e.g. `cartpole-fl-ood`.
    pub fn family(&self) -> &str {
        &self.inner.config.env
    }

    /// The architecture of every action dimension's network.
    pub fn arch(&self) -> &SymbolicArch {
        &self.arch
    }

    pub fn obs_dim(&self) -> usize {
        self.inner.model.obs_dim
    }

    pub fn action_dim(&self) -> usize {
        self.inner.model.action_dim
    }

    /// Dimension of z (5 by default; 0 in single-task mode).
    pub fn latent_dim(&self) -> usize {
        self.inner.model.latent_dim
    }

    pub fn is_single_task(&self) -> bool {
        self.inner.config.single_task
    }

    /// The run's resolved configuration.
    pub fn config(&self) -> &TrainConfig {
        &self.inner.config
    }

    /// The file the model was read from (`<untrained>` for [`CspModel::new_untrained`]).
    pub fn source(&self) -> &Path {
        &self.inner.source
    }

    /// Completed training iterations of the checkpoint.
    pub fn iteration(&self) -> usize {
        self.inner.iteration
    }

    /// The encoder and actor, for the evaluation protocol.
    pub fn policy(&self) -> &PolicyNets {
        &self.inner.model
    }

    /// Posterior mean of z given context transitions (as the evaluation protocol infers it).
    /// Empty in single-task mode.
    pub fn posterior_mean(&self, context: &[Transition]) -> Result<Vec<f32>> {
        if self.is_single_task() {
            return Ok(Vec::new());
        }
        if context.is_empty() {
            bail!("posterior_mean: the context has no transitions");
        }
        crate::transition::check_transitions(
            context,
            self.obs_dim(),
            self.action_dim(),
            "context",
        )?;
        let rows = self.inner.model.transition_rows(context);
        Ok(self.inner.model.posterior(&rows)?.0)
    }

    fn check_z(&self, z: &[f32]) -> Result<()> {
        if self.is_single_task() {
            return Ok(());
        }
        if z.len() != self.latent_dim() {
            bail!(
                "z has {} values, the model's latent dimension is {}",
                z.len(),
                self.latent_dim()
            );
        }
        if let Some(i) = z.iter().position(|v| !v.is_finite()) {
            bail!("z[{i}] is not finite ({})", z[i]);
        }
        Ok(())
    }

    fn path_params(&self, z: &[f32]) -> Result<crate::nets::symbolic::params::PathParams> {
        self.check_z(z)?;
        let crate::nets::actor::Actor::Symbolic(sym) = &self.inner.model.actor else {
            unreachable!("checked at load")
        };
        let dev = &self.inner.model.device;
        let zt = if self.is_single_task() {
            None
        } else {
            Some(Tensor::from_slice(z, (1, z.len()), dev)?)
        };
        sym.params.params(zt.as_ref(), 1, false)
    }

    /// Generated weights, biases and path-selection probabilities for `z` (ignored in
    /// single-task mode), one entry per action dimension, in `SymbolicArch`'s flat layout.
    pub fn symbolic_params(&self, z: &[f32]) -> Result<Vec<ActionParams>> {
        crate::nets::actor::action_params(&self.path_params(z)?)
    }

    /// The deterministic network in candle, evaluated in f64: mask `p > 0.5`; returns the
    /// pre-tanh outputs `f_i(s)` row-major `[n_states][action_dim]`. `obs` is row-major
    /// `[n_states][obs_dim]`.
    pub fn deterministic_forward_f64(
        &self,
        z: &[f32],
        obs: &[f64],
        n_states: usize,
    ) -> Result<Vec<f64>> {
        let n = self.obs_dim();
        if obs.len() != n_states * n {
            bail!(
                "deterministic_forward_f64: {} observation values for {n_states} states of {n}",
                obs.len()
            );
        }
        if n_states == 0 {
            return Ok(Vec::new());
        }
        let pp = self.path_params(z)?;
        let a = self.action_dim();
        let mask = pp
            .probs
            .gt(f64::from(SELECT_THRESHOLD))?
            .to_dtype(DType::F64)?;
        let w = (pp.weights.to_dtype(DType::F64)? * mask)?.get(0)?; // [A, n_w]
        let b = pp.biases.to_dtype(DType::F64)?.get(0)?; // [A, n_b]
        let dev = &self.inner.model.device;
        let x = Tensor::from_slice(obs, (n_states, n), dev)?
            .t()?
            .unsqueeze(0)?
            .broadcast_as((a, n, n_states))?
            .contiguous()?;
        let crate::nets::actor::Actor::Symbolic(sym) = &self.inner.model.actor else {
            unreachable!("checked at load")
        };
        let f = sym.net.forward(&w, &b, &x, false)?.f; // [A, n_states]
        Ok(f.t()?.contiguous()?.flatten_all()?.to_vec1::<f64>()?)
    }

    /// The run's test tasks (deterministic from its seed; the one task in single-task mode).
    pub fn test_tasks(&self) -> Vec<Task> {
        self.inner.tasks.test.clone()
    }

    /// The run's train tasks.
    pub fn train_tasks(&self) -> Vec<Task> {
        self.inner.tasks.train.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use csp_runtime::arch::is_selected;

    #[test]
    fn untrained_model_has_the_contract_shapes() {
        let m = CspModel::new_untrained("cartpole-fl-ood", 1, &Device::Cpu).unwrap();
        assert_eq!(
            (m.family(), m.obs_dim(), m.action_dim(), m.latent_dim()),
            ("cartpole-fl-ood", 4, 1, 5)
        );
        assert!(!m.is_single_task());
        assert_eq!(m.test_tasks().len(), 10);
        let z = [0.1f32, -0.2, 0.3, 0.0, 0.5];
        let p = m.symbolic_params(&z).unwrap();
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].weights.len(), m.arch().n_weights());
        assert_eq!(p[0].biases.len(), m.arch().n_biases());
        // The selector starts with nearly every path active.
        assert!(p[0].probs.iter().all(|&q| q > 0.85));
        assert!(
            m.symbolic_params(&z[..3])
                .unwrap_err()
                .to_string()
                .contains("latent dimension")
        );
    }

    #[test]
    fn deterministic_forward_equals_the_runtime_reference() {
        let m = CspModel::new_untrained("cartpole-fl-ood", 2, &Device::Cpu).unwrap();
        let z = [0.3f32, 0.1, -0.4, 0.2, 0.0];
        let p = &m.symbolic_params(&z).unwrap()[0];
        let obs = [0.01, -0.2, 0.03, 0.4, -0.5, 0.1, 0.02, -0.3];
        let f = m.deterministic_forward_f64(&z, &obs, 2).unwrap();
        let w: Vec<f64> = p.weights.iter().map(|&v| v as f64).collect();
        let mask: Vec<f64> = p
            .probs
            .iter()
            .map(|&q| if is_selected(q) { 1.0 } else { 0.0 })
            .collect();
        let b: Vec<f64> = p.biases.iter().map(|&v| v as f64).collect();
        for s in 0..2 {
            let want = m.arch().forward(&w, &mask, &b, &obs[s * 4..(s + 1) * 4]);
            assert!(
                (f[s] - want).abs() < 1e-12 * want.abs().max(1.0),
                "{} vs {want}",
                f[s]
            );
        }
    }
}
