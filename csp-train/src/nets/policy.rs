//! [`PolicyNets`]: the networks a policy needs at inference (encoder and actor), built from a
//! [`TrainConfig`]. The learner ([`crate::sac::learner::Learner`]) adds the critics and the
//! optimizers. Every parameter lives in one [`ParamStore`] under the prefixes `encoder.` and
//! `actor.` (the learner adds `critic.` and `target.`), created in that fixed order from one
//! seeded RNG, so a seed fixes the initial network.

use crate::config::{ContextSource, PolicyKind, TrainConfig};
use crate::nets::actor::{Actor, MlpActor, SymbolicActor};
use crate::nets::encoder::{ContextLayout, Encoder};
use crate::nets::host::HostActor;
use crate::nets::params::ParamStore;
use crate::task_space::TaskSpace;
use crate::transition::Transition;
use anyhow::{Result, bail};
use candle_core::{Device, Tensor};
use csp_envs::{Task, TaskSet};
use csp_runtime::SymbolicArch;
use rand_chacha::ChaCha8Rng;

/// The networks a policy needs at inference: encoder (absent in single-task mode and with the
/// oracle context) and actor.
#[derive(Clone, Debug)]
pub struct PolicyNets {
    pub encoder: Option<Encoder>,
    /// With `context = "oracle"`: the task space whose points are z.
    pub oracle: Option<TaskSpace>,
    pub actor: Actor,
    pub obs_dim: usize,
    pub action_dim: usize,
    pub latent_dim: usize,
    pub device: Device,
}

impl PolicyNets {
    /// Creates the encoder (`encoder.`) and the actor (`actor.`) in `ps`. `tasks` is the run's
    /// task set (the oracle context is fitted on its train tasks).
    pub fn new(
        ps: &mut ParamStore,
        cfg: &TrainConfig,
        obs_dim: usize,
        action_dim: usize,
        tasks: &TaskSet,
        rng: &mut ChaCha8Rng,
    ) -> Result<Self> {
        let (n, a) = (obs_dim, action_dim);
        let oracle = match (cfg.single_task, cfg.context) {
            (false, ContextSource::Oracle) => Some(TaskSpace::fit(&tasks.train)?),
            _ => None,
        };
        let latent = oracle
            .as_ref()
            .map_or(cfg.effective_latent(), TaskSpace::dim);
        let encoder = if latent > 0 && oracle.is_none() {
            let layout = ContextLayout {
                obs_dim: n,
                action_dim: a,
                use_next_obs: cfg.context_next_obs,
                delta: cfg.context_delta,
            };
            Some(
                Encoder::new(ps, "encoder", layout, &cfg.encoder_hidden, latent, rng)?
                    .with_aggregate(cfg.context_aggregate),
            )
        } else {
            None
        };
        let actor = match cfg.policy {
            PolicyKind::Symbolic => Actor::Symbolic(SymbolicActor::new(
                ps,
                &cfg.architecture.build(n),
                a,
                latent,
                &cfg.generator_hidden,
                &cfg.std_hidden,
                rng,
            )?),
            PolicyKind::Mlp => Actor::Mlp(MlpActor::new(ps, n, a, latent, &cfg.mlp_hidden, rng)?),
        };
        Ok(Self {
            encoder,
            oracle,
            actor,
            obs_dim: n,
            action_dim: a,
            latent_dim: latent,
            device: ps.device().clone(),
        })
    }

    /// The symbolic architecture (`None` for the neural actor).
    pub fn arch(&self) -> Option<&SymbolicArch> {
        match &self.actor {
            Actor::Symbolic(s) => Some(s.net.arch()),
            Actor::Mlp(_) => None,
        }
    }

    /// Whether the policy takes a z at all (false in single-task mode).
    pub fn is_contextual(&self) -> bool {
        self.latent_dim > 0
    }

    /// The oracle context's z of `task` (`None` unless `context = "oracle"`).
    pub fn oracle_z(&self, task: &Task) -> Result<Option<Vec<f32>>> {
        self.oracle.as_ref().map(|s| s.z(task)).transpose()
    }

    /// The encoder's input rows for `context` (empty without an encoder).
    pub fn transition_rows(&self, context: &[Transition]) -> Vec<f32> {
        let Some(enc) = &self.encoder else {
            return Vec::new();
        };
        let layout = enc.layout();
        let mut rows = Vec::with_capacity(context.len() * layout.width());
        for t in context {
            layout.push_row(&t.obs, &t.action, t.reward, &t.next_obs, &mut rows);
        }
        rows
    }

    /// Posterior `(mean, var)` of z given context rows (`rows x layout.width()` values).
    pub fn posterior(&self, rows: &[f32]) -> Result<(Vec<f32>, Vec<f32>)> {
        let Some(enc) = &self.encoder else {
            return Ok((Vec::new(), Vec::new()));
        };
        let w = enc.layout().width();
        if rows.is_empty() || !rows.len().is_multiple_of(w) {
            bail!(
                "context of {} values is not a whole number of {w}-value rows",
                rows.len()
            );
        }
        let c = rows.len() / w;
        let ctx = Tensor::from_slice(rows, (1, c, w), &self.device)?;
        let post = enc.posterior(&ctx, false)?;
        Ok((
            post.mean.get(0)?.to_vec1::<f32>()?,
            post.var.get(0)?.to_vec1::<f32>()?,
        ))
    }

    /// The actor's policy for `z` (`None` in single-task mode), on the host.
    pub fn host_actor(&self, z: Option<&[f32]>) -> Result<HostActor> {
        self.actor.host(z, &self.device)
    }
}
