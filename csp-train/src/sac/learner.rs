//! [`Learner`]: everything soft actor-critic trains, built from a [`TrainConfig`]: the policy
//! networks, the twin critics with their targets (`critic.` and `target.` in the one
//! [`ParamStore`], after the policy's `encoder.` and `actor.`), and the three optimizers
//! (critic, encoder, actor), whose moments checkpoints keep.

use crate::config::TrainConfig;
use crate::nets::actor::RegWeights;
use crate::nets::critic::TwinCritic;
use crate::nets::optim::Adam;
use crate::nets::params::ParamStore;
use crate::nets::policy::PolicyNets;
use crate::sac::phase_times::PhaseTimes;
use anyhow::Result;
use candle_core::Device;
use csp_envs::{EnvSpec, TaskSet};
use rand_chacha::ChaCha8Rng;

/// Everything trained: the policy networks, the twin critics with targets, and the optimizers.
#[derive(Debug)]
pub struct Learner {
    pub ps: ParamStore,
    pub policy: PolicyNets,
    pub critic: TwinCritic,
    pub opt_critic: Adam,
    pub opt_encoder: Option<Adam>,
    pub opt_actor: Adam,
    pub reg: RegWeights,
    /// Per-phase timing of the gradient steps, when set (the speed benchmark).
    pub timer: Option<PhaseTimes>,
}

impl Learner {
    pub fn new(
        cfg: &TrainConfig,
        spec: &EnvSpec,
        tasks: &TaskSet,
        device: &Device,
        rng: &mut ChaCha8Rng,
    ) -> Result<Self> {
        let mut ps = ParamStore::new(device);
        let policy = PolicyNets::new(&mut ps, cfg, spec.obs_dim, spec.action_dim, tasks, rng)?;
        let q_in = spec.obs_dim + spec.action_dim + policy.latent_dim;
        let critic = TwinCritic::new(&mut ps, q_in, &cfg.critic_hidden, rng)?;
        let lr = cfg.learning_rate;
        let opt_critic = Adam::new("adam.critic", ps.with_prefix("critic."), lr)?;
        let opt_encoder = match policy.encoder {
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
            policy,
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
