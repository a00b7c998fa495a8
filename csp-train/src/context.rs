//! Context files (`ctx.json`): the transitions of one task from which `csp-export` infers z.
//!
//! `csp-train collect-context` writes one by running the evaluation protocol's prior
//! trajectories in a task (the deployed policy with z from the prior, resampled per
//! trajectory) and keeping every transition. A file may instead (or also) carry `z` itself,
//! which then wins. Loading validates sizes against the family and names the offending field,
//! e.g. `transitions[12].obs: expected 4 values, got 5`.

use crate::evaluate::prior_context;
use crate::fsutil::write_atomic;
use crate::model::CspModel;
use anyhow::{Context, Result, bail};
use csp_envs::Task;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// `format` of context files.
pub const CONTEXT_FORMAT: &str = "csp-context";
/// The version this build writes and reads.
pub const CONTEXT_VERSION: u32 = 1;

/// One transition of a context.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Transition {
    pub obs: Vec<f32>,
    pub action: Vec<f32>,
    pub reward: f32,
    pub next_obs: Vec<f32>,
    pub terminated: bool,
}

/// A context file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContextFile {
    pub format: String,
    pub version: u32,
    /// The run directory it came from, as given on the command line.
    pub run: String,
    /// Registry name of the family.
    pub family: String,
    /// The task's parameters (metadata).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<Task>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label: Option<String>,
    #[serde(default)]
    pub transitions: Vec<Transition>,
    /// z itself; wins over the transitions when present.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z: Option<Vec<f32>>,
}

/// Checks sizes and finiteness of `transitions`; errors name `where_[i].field`.
pub fn check_transitions(
    transitions: &[Transition],
    obs_dim: usize,
    action_dim: usize,
    where_: &str,
) -> Result<()> {
    for (i, t) in transitions.iter().enumerate() {
        for (name, v, want) in [
            ("obs", &t.obs, obs_dim),
            ("action", &t.action, action_dim),
            ("next_obs", &t.next_obs, obs_dim),
        ] {
            if v.len() != want {
                bail!(
                    "{where_}[{i}].{name}: expected {want} values, got {}",
                    v.len()
                );
            }
            if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                bail!("{where_}[{i}].{name}[{k}]: not a finite number ({})", v[k]);
            }
        }
        if !t.reward.is_finite() {
            bail!("{where_}[{i}].reward: not a finite number ({})", t.reward);
        }
    }
    Ok(())
}

impl ContextFile {
    /// Checks the header, and that the transitions (or z) fit `obs_dim`/`action_dim`
    /// (`latent_dim`: the length z must have, when known).
    pub fn validate(
        &self,
        obs_dim: usize,
        action_dim: usize,
        latent_dim: Option<usize>,
    ) -> Result<()> {
        if self.format != CONTEXT_FORMAT {
            bail!(
                "format: expected \"{CONTEXT_FORMAT}\", got \"{}\"",
                self.format
            );
        }
        if self.version != CONTEXT_VERSION {
            bail!(
                "version: this build reads version {CONTEXT_VERSION}, got {}",
                self.version
            );
        }
        if self.transitions.is_empty() && self.z.is_none() {
            bail!("transitions: empty, and no z given: nothing to infer the task from");
        }
        check_transitions(&self.transitions, obs_dim, action_dim, "transitions")?;
        if let Some(z) = &self.z {
            if z.is_empty() {
                bail!("z: empty");
            }
            if let Some(l) = latent_dim
                && z.len() != l
            {
                bail!("z: expected {l} values, got {}", z.len());
            }
            if let Some(k) = z.iter().position(|x| !x.is_finite()) {
                bail!("z[{k}]: not a finite number ({})", z[k]);
            }
        }
        Ok(())
    }

    /// Reads and validates a context file against its family's sizes.
    pub fn load(path: &Path) -> Result<ContextFile> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let f: ContextFile =
            serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let spec = csp_envs::family(&f.family)
            .map_err(|e| anyhow::anyhow!("{}: family: {e}", path.display()))?
            .spec();
        f.validate(spec.obs_dim, spec.action_dim, None)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        Ok(f)
    }

    /// Writes the file atomically (pretty JSON).
    pub fn save(&self, path: &Path) -> Result<()> {
        write_atomic(path, serde_json::to_string_pretty(self)?.as_bytes())
    }
}

/// The evaluation protocol's prior trajectories in `task` (deployed policy, z from the prior
/// resampled per trajectory, as many trajectories as the run's `eval_prior_trajectories`),
/// accumulated as a context. RNG streams come from `seed`. In single-task mode the context is
/// one trajectory of the deployed policy (the model ignores it).
pub fn collect_context(model: &CspModel, task: &Task, seed: u64) -> Result<ContextFile> {
    let fam = csp_envs::family(model.family())?;
    let mut env = fam.make_env()?;
    env.set_task(task)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n_prior = model.config().eval_prior_trajectories.max(1);
    let transitions = if model.is_single_task() {
        let policy = model
            .policy()
            .host_actor(None)?
            .policy(crate::host::ActMode::Deterministic, &mut rng);
        let mut out = Vec::new();
        crate::collect::rollout(
            env.as_mut(),
            &policy,
            rand::RngCore::next_u64(&mut rng),
            &mut rng,
            |s| {
                out.push(Transition {
                    obs: s.obs.to_vec(),
                    action: s.action.to_vec(),
                    reward: s.reward,
                    next_obs: s.next_obs.to_vec(),
                    terminated: s.terminated,
                })
            },
        );
        out
    } else {
        prior_context(model.policy(), env.as_mut(), n_prior, &mut rng)?.0
    };
    Ok(ContextFile {
        format: CONTEXT_FORMAT.into(),
        version: CONTEXT_VERSION,
        run: model.source().display().to_string(),
        family: model.family().to_string(),
        task: Some(task.clone()),
        label: None,
        transitions,
        // With the oracle context z is the task's own point, not inferred from transitions.
        z: model.policy().oracle_z(task)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn collected_context_validates_and_round_trips() {
        let m = CspModel::new_untrained("cartpole-fl-ood", 0, &Device::Cpu).unwrap();
        let task = m.test_tasks()[3].clone();
        let ctx = collect_context(&m, &task, 7).unwrap();
        assert!(!ctx.transitions.is_empty());
        assert_eq!(
            ctx,
            collect_context(&m, &task, 7).unwrap(),
            "same seed, same context"
        );
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("ctx.json");
        ctx.save(&p).unwrap();
        assert_eq!(ContextFile::load(&p).unwrap(), ctx);
        let z = m.posterior_mean(&ctx.transitions).unwrap();
        assert_eq!(z.len(), 5);
    }

    #[test]
    fn errors_name_the_field_and_index() {
        let t = Transition {
            obs: vec![0.0; 4],
            action: vec![0.0],
            reward: 1.0,
            next_obs: vec![0.0; 4],
            terminated: false,
        };
        let mut bad = t.clone();
        bad.obs.push(1.0);
        let mut f = ContextFile {
            format: CONTEXT_FORMAT.into(),
            version: 1,
            run: "runs/cp".into(),
            family: "cartpole-fl-ood".into(),
            task: None,
            label: None,
            transitions: vec![t.clone(); 12],
            z: None,
        };
        f.transitions.push(bad);
        let err = f.validate(4, 1, None).unwrap_err().to_string();
        assert_eq!(err, "transitions[12].obs: expected 4 values, got 5");
        f.transitions.clear();
        assert!(
            f.validate(4, 1, None)
                .unwrap_err()
                .to_string()
                .contains("nothing to infer")
        );
        f.z = Some(vec![0.0, f32::NAN]);
        assert!(
            f.validate(4, 1, None)
                .unwrap_err()
                .to_string()
                .contains("z[1]")
        );
        f.z = Some(vec![0.0; 3]);
        assert!(
            f.validate(4, 1, Some(5))
                .unwrap_err()
                .to_string()
                .contains("expected 5")
        );
    }
}
