//! The learner's networks and optimizers, built from a [`TrainConfig`].
//!
//! [`PolicyModel`] is what inference needs (encoder and actor); [`Agent`] adds the critics and
//! the three optimizers (critic, encoder, actor) of spec section 5. All parameters live in one
//! [`ParamStore`] under the prefixes `encoder.`, `actor.`, `critic.` and `target.`; they are
//! created in that fixed order from one seeded RNG, so a seed fixes the initial network.

use crate::actor::{Actor, MlpActor, RegWeights, SymbolicActor};
use crate::config::{ContextSource, PolicyKind, TrainConfig};
use crate::critic::TwinCritic;
use crate::encoder::{ContextLayout, Encoder};
use crate::host::HostActor;
use crate::optim::Adam;
use crate::params::ParamStore;
use crate::task_space::TaskSpace;
use crate::transition::Transition;
use anyhow::{Result, bail};
use candle_core::{Device, Tensor};
use csp_envs::{EnvSpec, Task, TaskSet};
use csp_runtime::SymbolicArch;
use rand_chacha::ChaCha8Rng;

/// The networks a policy needs at inference: encoder (absent in single-task mode and with the
/// oracle context) and actor.
#[derive(Clone, Debug)]
pub struct PolicyModel {
    pub encoder: Option<Encoder>,
    /// With `context = "oracle"`: the task space whose points are z.
    pub oracle: Option<TaskSpace>,
    pub actor: Actor,
    pub obs_dim: usize,
    pub action_dim: usize,
    pub latent_dim: usize,
    pub device: Device,
}

impl PolicyModel {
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
            };
            Some(Encoder::new(
                ps,
                "encoder",
                layout,
                &cfg.encoder_hidden,
                latent,
                rng,
            )?)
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

/// Everything trained: the policy model, the twin critics with targets, and the optimizers.
#[derive(Debug)]
pub struct Agent {
    pub ps: ParamStore,
    pub model: PolicyModel,
    pub critic: TwinCritic,
    pub opt_critic: Adam,
    pub opt_encoder: Option<Adam>,
    pub opt_actor: Adam,
    pub reg: RegWeights,
    /// Per-phase timing of the gradient steps, when set (the speed benchmark).
    pub timer: Option<crate::phase_times::PhaseTimes>,
}

impl Agent {
    pub fn new(
        cfg: &TrainConfig,
        spec: &EnvSpec,
        tasks: &TaskSet,
        device: &Device,
        rng: &mut ChaCha8Rng,
    ) -> Result<Self> {
        let mut ps = ParamStore::new(device);
        let model = PolicyModel::new(&mut ps, cfg, spec.obs_dim, spec.action_dim, tasks, rng)?;
        let q_in = spec.obs_dim + spec.action_dim + model.latent_dim;
        let critic = TwinCritic::new(&mut ps, q_in, &cfg.critic_hidden, rng)?;
        let lr = cfg.learning_rate;
        let opt_critic = Adam::new("adam.critic", ps.with_prefix("critic."), lr)?;
        let opt_encoder = match model.encoder {
            Some(_) => Some(Adam::new("adam.encoder", ps.with_prefix("encoder."), lr)?),
            None => None,
        };
        let opt_actor = Adam::new("adam.actor", ps.with_prefix("actor."), lr)?;
        let reg = RegWeights {
            penalty: cfg.penalty_weight,
            select: cfg.select_weight,
            score_hinge: cfg.score_hinge_weight,
            score_bound: cfg.score_bound,
            weight_l1: cfg.weight_l1,
            mlp_mean: cfg.mlp_mean_reg,
            mlp_log_std: cfg.mlp_log_std_reg,
            log_prob_jacobian_eps: cfg.log_prob_jacobian_eps,
        };
        Ok(Self {
            ps,
            model,
            critic,
            opt_critic,
            opt_encoder,
            opt_actor,
            reg,
            timer: None,
        })
    }

    /// The optimizers, for checkpoints.
    pub fn optimizers(&self) -> Vec<&Adam> {
        let mut v = vec![&self.opt_critic, &self.opt_actor];
        if let Some(e) = &self.opt_encoder {
            v.push(e);
        }
        v
    }

    pub fn optimizers_mut(&mut self) -> Vec<&mut Adam> {
        let mut v = vec![&mut self.opt_critic, &mut self.opt_actor];
        if let Some(e) = &mut self.opt_encoder {
            v.push(e);
        }
        v
    }
}
