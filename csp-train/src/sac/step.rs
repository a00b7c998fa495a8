//! One gradient step of CSP's soft actor-critic (docs/method.md, "One gradient step"; Algorithm 1 lines
//! 14-26), for a whole meta-batch at once.
//!
//! Order, as the authors' code: encode the context and sample z; compute the Bellman target
//! with the target critics and a fresh next action (Bernoulli masks); update the critics, and
//! the encoder with the critic loss plus beta * KL; soft-update the targets; then the actor
//! loss with z detached, `mask_samples` relaxed masks per task, through the *updated* critics.
//!
//! On the CPU, work that does not depend on each other runs side by side ([`join`]): the twin
//! critics everywhere; the Bellman target beside the critics' forward pass; the critic loss's
//! backward pass beside the actor's forward pass; the encoder's update beside the critics'
//! update and the actor's `dL/da`. Each computes what it would have in sequence (the noise is
//! drawn in the same order), so a seed still fixes the run.
//!
//! Gradients that cross between the hand-written critic backward and candle's autograd are
//! joined with surrogate losses: the encoder minimises `sum(z * dL_critic/dz) + beta * KL`, the
//! actor `alpha * mean(log pi) + sum(a * dL/da) + regularisers` with `dL/da = -d min(Q1,Q2)/da`
//! computed by the critics' backward. Both have exactly the gradients of the real losses.

use crate::nets::actor::MaskMode;
use crate::nets::critic::{ParamGrads, QNet, Tape, TwinCritic, join};
use crate::nets::noise::Noise;
use crate::nets::optim::{Adam, clip_grad_norm};
use crate::sac::learner::Learner;
use crate::sac::schedule::Schedule;
use anyhow::{Result, bail};
use candle_core::{DType, Tensor};

use crate::sac::phase_times::PhaseTimes;

/// Records a phase when a timer is present.
fn lap(t: &mut Option<PhaseTimes>, name: &'static str) {
    if let Some(t) = t {
        t.lap(name);
    }
}

/// A meta-batch on the device.
#[derive(Debug)]
pub struct StepBatch {
    /// `[T, B, n]`.
    pub obs: Tensor,
    /// `[T, B, A]`.
    pub actions: Tensor,
    /// `[T * B, 1]`.
    pub rewards: Tensor,
    /// `[T, B, n]`.
    pub next_obs: Tensor,
    /// `[T * B, 1]`, 1 for a true terminal.
    pub terminated: Tensor,
    /// `[T, C, width]` encoder context (`None` in single-task mode and with the oracle context).
    pub context: Option<Tensor>,
    /// Index of each row's train task.
    pub tasks: Vec<usize>,
    /// `[T, L]` z given instead of inferred (the oracle context), set by the caller.
    pub given_z: Option<Tensor>,
}

impl StepBatch {
    /// Samples a meta-batch from `buffers` with `rng`: `meta_batch` task indices (uniform,
    /// with replacement, as PEARL), `batch_size` transitions of each task's RL buffer and, when
    /// the model has an encoder (`layout`), a context drawn from its encoder buffer (`context`).
    pub fn sample(
        buffers: &crate::rollout::collect::TaskBuffers,
        meta_batch: usize,
        batch_size: usize,
        context: crate::config::ContextDraw,
        layout: Option<crate::nets::encoder::ContextLayout>,
        rng: &mut rand_chacha::ChaCha8Rng,
        device: &candle_core::Device,
    ) -> Result<StepBatch> {
        use rand::Rng;
        let n_tasks = buffers.rl.len();
        let (t, b) = (meta_batch, batch_size);
        let mut batch = crate::rollout::replay::Batch::default();
        let mut ctx = Vec::new();
        let mut tasks = Vec::with_capacity(t);
        for _ in 0..t {
            let i = rng.random_range(0..n_tasks);
            tasks.push(i);
            buffers.rl[i].sample_into(b, rng, &mut batch)?;
            if let Some(layout) = layout {
                let mut cb = crate::rollout::replay::Batch::default();
                buffers.enc[i].sample_context_into(context, rng, &mut cb)?;
                ctx.extend(crate::rollout::collect::context_rows(&cb, layout));
            }
        }
        let n = batch.obs.len() / (t * b);
        let a = batch.actions.len() / (t * b);
        let context = match layout {
            Some(l) => Some(Tensor::from_vec(ctx, (t, context.size, l.width()), device)?),
            None => None,
        };
        Ok(StepBatch {
            obs: Tensor::from_vec(batch.obs, (t, b, n), device)?,
            actions: Tensor::from_vec(batch.actions, (t, b, a), device)?,
            rewards: Tensor::from_vec(batch.rewards, (t * b, 1), device)?,
            next_obs: Tensor::from_vec(batch.next_obs, (t, b, n), device)?,
            terminated: Tensor::from_vec(batch.terminated, (t * b, 1), device)?,
            context,
            tasks,
            given_z: None,
        })
    }
}

/// Hyperparameters of the step that are not network shapes.
#[derive(Clone, Copy, Debug)]
pub struct StepParams {
    pub discount: f64,
    pub reward_scale: f64,
    pub alpha: f64,
    pub target_tau: f64,
    pub kl_weight: f64,
    pub mask_samples: usize,
    pub grad_clip: f64,
    /// The actor loss also trains the encoder through z.
    pub actor_z_grad: bool,
}

impl StepParams {
    pub fn from_config(c: &crate::config::TrainConfig) -> Self {
        Self {
            discount: c.discount,
            reward_scale: c.reward_scale,
            alpha: c.sac_alpha,
            target_tau: c.target_tau,
            kl_weight: c.kl_weight,
            mask_samples: c.mask_samples,
            grad_clip: c.actor_grad_clip,
            actor_z_grad: c.actor_z_grad && c.has_encoder(),
        }
    }
}

/// Scalar results of one step, for the metrics.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepStats {
    pub q_loss: f64,
    /// The SAC part of the actor loss, `mean(alpha log pi - min Q)`.
    pub actor_loss: f64,
    pub kl: f64,
    pub penalty: f64,
    pub select: f64,
    pub expected_l0: f64,
    pub log_pi: f64,
    pub q_mean: f64,
    pub actor_grad_norm: f64,
}

impl StepStats {
    pub const NAMES: [&'static str; 9] = [
        "q_loss",
        "actor_loss",
        "kl",
        "penalty",
        "select_loss",
        "expected_l0",
        "log_pi",
        "q_mean",
        "actor_grad_norm",
    ];

    pub fn values(&self) -> [f64; 9] {
        [
            self.q_loss,
            self.actor_loss,
            self.kl,
            self.penalty,
            self.select,
            self.expected_l0,
            self.log_pi,
            self.q_mean,
            self.actor_grad_norm,
        ]
    }

    /// The first non-finite value's name, if any.
    pub fn non_finite(&self) -> Option<&'static str> {
        Self::NAMES
            .iter()
            .zip(self.values())
            .find(|(_, v)| !v.is_finite())
            .map(|(n, _)| *n)
    }
}

/// `[S * T * B, n + A + L]` critic inputs: `obs: [S*T*B, n]`, `actions: [S*T*B, A]`, `z: [T, L]`
/// repeated over the `S` samples and `B` states.
fn critic_input(
    obs: &Tensor,
    actions: &Tensor,
    z: Option<&Tensor>,
    samples: usize,
    per_task: usize,
) -> Result<Tensor> {
    match z {
        None => Ok(Tensor::cat(&[obs, actions], 1)?),
        Some(z) => {
            let (t, l) = z.dims2()?;
            let zr = z
                .unsqueeze(0)?
                .unsqueeze(2)?
                .broadcast_as((samples, t, per_task, l))?
                .reshape((samples * t * per_task, l))?;
            Ok(Tensor::cat(&[obs, actions, &zr], 1)?)
        }
    }
}

/// The critic loss `mean (Q1 - y)^2 + mean (Q2 - y)^2` and what its backward pass gives.
struct CriticFit {
    loss: Tensor,
    /// `mean Q1(x)`, for the metrics.
    q1_mean: Tensor,
    /// Both critics' parameter gradients, Q1's then Q2's.
    grads: [ParamGrads; 2],
    /// `dL/dx` summed over both critics, when asked for (its `z` columns train the encoder).
    dx: Option<Tensor>,
}

/// `Q1(x)`, `Q2(x)` and their tapes, side by side.
fn critic_forward(critic: &TwinCritic, x: &Tensor) -> Result<[(Tensor, Tape); 2]> {
    let (f1, f2) = join(
        x.device(),
        || critic.q1.forward_taped(x),
        || critic.q2.forward_taped(x),
    )?;
    Ok([f1, f2])
}

/// The critic loss against `y` and its backward pass from [`critic_forward`]'s result, the
/// two critics side by side.
fn critic_loss(
    critic: &TwinCritic,
    forward: [(Tensor, Tape); 2],
    y: &Tensor,
    want_dx: bool,
) -> Result<CriticFit> {
    let [(q1, tape1), (q2, tape2)] = forward;
    let scale = 2.0 / q1.dim(0)? as f64;
    let fit = |net: &QNet, q: &Tensor, tape: Tape| -> Result<_> {
        let e = (q - y)?;
        let (grads, dx) = net.backward(&tape, &(&e * scale)?, true, want_dx)?;
        Ok((e.sqr()?.mean_all()?, grads.expect("asked for"), dx))
    };
    let ((loss1, g1, dx1), (loss2, g2, dx2)) = join(
        y.device(),
        || fit(&critic.q1, &q1, tape1),
        || fit(&critic.q2, &q2, tape2),
    )?;
    let dx = match (dx1, dx2) {
        (Some(d1), Some(d2)) => Some((d1 + d2)?),
        _ => None,
    };
    Ok(CriticFit {
        loss: (loss1 + loss2)?,
        q1_mean: q1.mean_all()?,
        grads: [g1, g2],
        dx,
    })
}

/// One Adam step of both critics with `grads` (Q1's, Q2's), then the targets' soft update.
fn update_critics(
    critic: &TwinCritic,
    opt: &mut Adam,
    grads: [ParamGrads; 2],
    tau: f64,
) -> Result<()> {
    // Pair each gradient with its parameter by identity, not by position.
    let mut by_id: std::collections::HashMap<_, Tensor> = std::collections::HashMap::new();
    for (net, grads) in [&critic.q1, &critic.q2].into_iter().zip(grads) {
        let flat = grads.into_iter().flat_map(|(w, b)| [w, b]);
        for (var, g) in net.vars().iter().zip(flat) {
            by_id.insert(var.as_tensor().id(), g);
        }
    }
    let ordered: Vec<Option<Tensor>> = opt
        .params()
        .iter()
        .map(|(_, v)| by_id.remove(&v.as_tensor().id()))
        .collect();
    if !by_id.is_empty() {
        bail!(
            "train step: {} critic gradients have no optimizer parameter",
            by_id.len()
        );
    }
    opt.step(&ordered)?;
    critic.soft_update(tau)
}

/// `min(Q1, Q2)(xa)` and `dL/da` of the actor's loss `L = -mean(min(Q1, Q2))` (`[M, A]`, the
/// action columns `n..n + a` of `xa`): each row goes back through the critic that is smaller
/// there, the two critics side by side.
fn action_grad(critic: &TwinCritic, xa: &Tensor, n: usize, a: usize) -> Result<(Tensor, Tensor)> {
    let dev = xa.device();
    let m = xa.dim(0)?;
    let [(qa1, ta1), (qa2, ta2)] = critic_forward(critic, xa)?;
    let q1v = qa1.flatten_all()?.to_vec1::<f32>()?;
    let q2v = qa2.flatten_all()?.to_vec1::<f32>()?;
    let (mut rows1, mut rows2) = (Vec::new(), Vec::new());
    for (i, (x, y)) in q1v.iter().zip(&q2v).enumerate() {
        if x <= y {
            rows1.push(i as u32)
        } else {
            rows2.push(i as u32)
        }
    }
    let k = -1.0 / m as f64;
    // `(rows, dL/da on those rows)` through one critic, `None` when it is nowhere smaller.
    let via = |net: &QNet, tape: &Tape, rows: Vec<u32>| -> Result<_> {
        if rows.is_empty() {
            return Ok(None);
        }
        let len = rows.len();
        let idx = Tensor::from_vec(rows, len, dev)?;
        let d_out = Tensor::full(k as f32, (len, 1), dev)?;
        let dx = net
            .input_grad_rows(tape, &idx, &d_out)?
            .narrow(1, n, a)?
            .contiguous()?;
        Ok(Some((idx, dx)))
    };
    let (via1, via2) = join(
        dev,
        || via(&critic.q1, &ta1, rows1),
        || via(&critic.q2, &ta2, rows2),
    )?;
    let d_actions = match (via1, via2) {
        // One critic is the smaller everywhere: its rows are all rows, in order.
        (Some((_, dx)), None) | (None, Some((_, dx))) => dx,
        (Some((idx1, dx1)), Some((idx2, dx2))) => Tensor::zeros((m, a), DType::F32, dev)?
            .index_add(&idx1, &dx1, 0)?
            .index_add(&idx2, &dx2, 0)?,
        (None, None) => bail!("train step: the actor loss has no rows"),
    };
    Ok((qa1.minimum(&qa2)?, d_actions))
}

impl Learner {
    /// One gradient step on `batch` under the schedule's temperature and L0 target.
    pub fn train_step(
        &mut self,
        batch: &StepBatch,
        p: &StepParams,
        sched: Schedule,
        noise: &mut Noise,
    ) -> Result<StepStats> {
        let mut timer = self.timer.take();
        if let Some(t) = &mut timer {
            t.start();
        }
        let out = self.train_step_timed(batch, p, sched, noise, &mut timer);
        self.timer = timer;
        out
    }

    fn train_step_timed(
        &mut self,
        batch: &StepBatch,
        p: &StepParams,
        sched: Schedule,
        noise: &mut Noise,
        timer: &mut Option<PhaseTimes>,
    ) -> Result<StepStats> {
        let (t, b, n) = batch.obs.dims3()?;
        let a = self.policy.action_dim;
        let rows = t * b;
        let obs = batch.obs.reshape((rows, n))?;
        let actions = batch.actions.reshape((rows, a))?;
        let next_obs_flat = batch.next_obs.reshape((rows, n))?;

        // Context -> posterior -> z (tracked for the encoder's gradient).
        let (z, kl) = match (&self.policy.encoder, &batch.context) {
            (Some(enc), Some(ctx)) => {
                let post = enc.posterior(ctx, true)?;
                let eps = noise.normal(&[t, enc.latent_dim()])?;
                (Some(post.sample(&eps)?), Some(post.kl_sum()?))
            }
            (None, None) if self.policy.oracle.is_some() => match &batch.given_z {
                Some(z) => (Some(z.clone()), None),
                None => bail!("train step: the oracle context needs the batch's z (given_z)"),
            },
            (None, None) => (None, None),
            _ => bail!(
                "train step: context given = {}, encoder present = {}",
                batch.context.is_some(),
                self.policy.encoder.is_some()
            ),
        };
        let z_d = z.as_ref().map(Tensor::detach);
        lap(timer, "encoder forward");

        // Bellman target, no gradients anywhere, and beside it the critics' forward pass of
        // the critic loss.
        let dev = batch.obs.device();
        let x = critic_input(&obs, &actions, z_d.as_ref(), 1, b)?;
        let target = || -> Result<Tensor> {
            let next = self.policy.actor.sample(
                &batch.next_obs,
                z_d.as_ref(),
                MaskMode::Sampled,
                noise,
                false,
                &self.reg,
                sched.l0_target,
            )?;
            let x_next = critic_input(&next_obs_flat, &next.actions, z_d.as_ref(), 1, b)?;
            let soft_next =
                (self.critic.target_min(&x_next)? - (next.log_pi.unsqueeze(1)? * p.alpha)?)?;
            let not_done = batch.terminated.affine(-1.0, 1.0)?;
            Ok(((&batch.rewards * p.reward_scale)? + ((not_done * soft_next)? * p.discount)?)?)
        };
        let (y, q_forward) = join(dev, target, || critic_forward(&self.critic, &x))?;
        lap(timer, "target | critic forward");

        // The critic loss's backward pass, and beside it the actor's forward pass, which reads
        // neither the critics nor the encoder (and is the only one of the two to draw noise).
        let mode = match self.policy.actor {
            crate::nets::actor::Actor::Symbolic(_) => MaskMode::Relaxed {
                samples: p.mask_samples,
                tau: sched.temperature,
            },
            crate::nets::actor::Actor::Mlp(_) => MaskMode::Sampled,
        };
        let z_actor = if p.actor_z_grad { &z } else { &z_d };
        let (fit, out) = join(
            dev,
            || critic_loss(&self.critic, q_forward, &y, kl.is_some()),
            || {
                self.policy.actor.sample(
                    &batch.obs,
                    z_actor.as_ref(),
                    mode,
                    noise,
                    true,
                    &self.reg,
                    sched.l0_target,
                )
            },
        )?;
        lap(timer, "critic backward | actor forward");

        // The critics' update, then the actor loss's dL/da through the updated critics, z
        // detached (the twin critics side by side inside).
        let s = out.samples;
        let m = s * rows;
        let obs_rep = obs
            .unsqueeze(0)?
            .broadcast_as((s, rows, n))?
            .reshape((m, n))?;
        let xa = critic_input(&obs_rep, &out.actions.detach(), z_d.as_ref(), s, b)?;
        update_critics(&self.critic, &mut self.opt_critic, fit.grads, p.target_tau)?;
        lap(timer, "critic adam+target update");
        let (min_q, d_actions) = action_grad(&self.critic, &xa, n, a)?;
        lap(timer, "dQ/da");

        // The actor's backward pass beside the encoder's update (critic loss through z, plus
        // beta * KL): the actor's graph has z detached, and neither reads the other's
        // parameters.
        let log_pi_mean = out.log_pi.mean_all()?;
        let sac_loss = ((&log_pi_mean * p.alpha)? - min_q.mean_all()?)?;
        let reg = out.reg.expect("tracked forward");
        let surrogate =
            (((&log_pi_mean * p.alpha)? + (&out.actions * d_actions)?.sum_all()?)? + &reg.total)?;
        // The encoder's loss: the critic loss through z (its gradient `dz` from the critics'
        // backward) plus beta * KL.
        let encoder_surrogate = || -> Result<Option<Tensor>> {
            let (Some(z), Some(kl), Some(dx)) = (&z, &kl, &fit.dx) else {
                return Ok(None);
            };
            let l = z.dim(1)?;
            let dz = dx.narrow(1, n + a, l)?.reshape((t, b, l))?.sum(1)?;
            Ok(Some(((z * dz)?.sum_all()? + (kl * p.kl_weight)?)?))
        };
        let grads = if p.actor_z_grad {
            // The actor's graph reaches the encoder through z: one backward pass of both
            // losses, each optimizer taking its own parameters' gradients from it.
            let both = match encoder_surrogate()? {
                Some(e) => (&surrogate + e)?,
                None => surrogate.clone(),
            };
            let grads = both.backward()?;
            if let Some(opt) = &mut self.opt_encoder {
                opt.step_store(&grads)?;
            }
            grads
        } else {
            let encoder_update = || -> Result<()> {
                if let (Some(s), Some(opt)) = (encoder_surrogate()?, &mut self.opt_encoder) {
                    opt.step_store(&s.backward()?)?;
                }
                Ok(())
            };
            join(dev, || Ok(surrogate.backward()?), encoder_update)?.0
        };
        lap(timer, "actor backward | encoder backward+adam");
        let mut actor_grads: Vec<Option<Tensor>> = self
            .opt_actor
            .params()
            .iter()
            .map(|(_, v)| grads.get(v.as_tensor()).cloned())
            .collect();
        let grad_norm = clip_grad_norm(&mut actor_grads, p.grad_clip)?;
        self.opt_actor.step(&actor_grads)?;
        if let crate::nets::actor::Actor::Symbolic(sym) = &self.policy.actor {
            sym.params.project()?;
        }
        lap(timer, "actor adam");

        let zero = || Tensor::zeros((), DType::F32, batch.obs.device());
        let kl_v = match &kl {
            Some(k) => k.clone(),
            None => zero()?,
        };
        let scalars = Tensor::stack(
            &[
                fit.loss,
                sac_loss,
                kl_v,
                reg.penalty,
                reg.select,
                reg.expected_l0,
                log_pi_mean,
                fit.q1_mean,
            ],
            0,
        )?
        .to_dtype(DType::F64)?
        .to_vec1::<f64>()?;
        lap(timer, "statistics");
        Ok(StepStats {
            q_loss: scalars[0],
            actor_loss: scalars[1],
            kl: scalars[2],
            penalty: scalars[3],
            select: scalars[4],
            expected_l0: scalars[5],
            log_pi: scalars[6],
            q_mean: scalars[7],
            actor_grad_norm: grad_norm,
        })
    }
}
