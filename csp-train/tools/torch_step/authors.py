"""Variant (a), "authors' style": the same gradient step written the way the CSP authors'
PyTorch code (github.com/guojm14/ESPL, `CSP/rlkit/torch/sac/{eql,agent,symbolic_sac}.py`,
on PEARL's rlkit) computes it.

What makes it the authors' style (and what the efficient variant avoids):

* z is repeated per transition (`task_z = [z.repeat(b, 1) for z in task_z]`), and the
  generated, masked weights are expanded to one copy per state and mask sample
  (`constw.unsqueeze(2).expand(..., batch, ...).reshape(-1, A, n_weights)`), so every state
  runs its own tiny `bmm` per layer and autograd reduces the copies back;
* the operators run one instance at a time on columns of the layer's pre-activations, stacked
  afterwards (`opfunc`): about 100 tiny tensor ops per pass;
* both target actions and actor actions are computed with the autograd graph on (as
  `self.agent(next_obs, context)` does); the KL term is back-propagated separately with
  `retain_graph=True`, then the critic loss through the encoder again;
* the actor loss evaluates `min(Q1, Q2)` with autograd through both critics for every row
  (critic weights frozen with `requires_grad = False`, as `disable_gradients` does);
* one `torch.optim.Adam` per network with its CPU default (a per-tensor loop), the soft
  update as a per-parameter loop (`ptu.soft_update_from_to`).

The losses, regularisers, schedules and numbers are csp-train's (spec), not the authors' code's
where they differ: penalties summed over operators and averaged over states (the authors
average per operator), the exact tanh-Gaussian log-density, no mean regulariser, the spec's
two-hidden-layer std net, gradient-norm clip 0.5.
"""
import torch

from csp_torch import (
    ARITY, DIV_MIN, EXP_MAX, EXP_MIN, LOG_MIN, LOG_STD_MAX, LOG_STD_MIN, MIN_FACTOR_VARIANCE,
    MUL_CLAMP, architecture_a, group, mlp, tanh_gaussian,
)

# The authors' regularised operators (eql.py), penalty returned as a sum (see module doc).


def mul_regu(x1, x2):
    pen = ((-MUL_CLAMP - x1).clamp(min=0) + (x1 - MUL_CLAMP).clamp(min=0)).sum() + (
        (-MUL_CLAMP - x2).clamp(min=0) + (x2 - MUL_CLAMP).clamp(min=0)
    ).sum()
    return x1.clamp(-MUL_CLAMP, MUL_CLAMP) * x2.clamp(-MUL_CLAMP, MUL_CLAMP), pen


def div_regu(x1, x2):
    out = x1 / x2.masked_fill(x2 < DIV_MIN, DIV_MIN)
    return out.masked_fill(x2 < DIV_MIN, 0.0), (DIV_MIN - x2).clamp(min=0).sum()


def log_regu(x):
    return x.clamp(min=LOG_MIN).log(), (LOG_MIN - x).clamp(min=0).sum()


def exp_regu(x):
    pen = ((EXP_MIN - x).clamp(min=0) + (x - EXP_MAX).clamp(min=0)).sum()
    return x.clamp(EXP_MIN, EXP_MAX).exp(), pen


def cond_regu(c, x1, x2):
    s = torch.sigmoid(c)
    return s * x1 + (1 - s) * x2, 0


REGU = {
    "mul": mul_regu, "div": div_regu, "log": log_regu, "exp": exp_regu,
    "sin": lambda x: (torch.sin(x), 0), "cos": lambda x: (torch.cos(x), 0),
    "id": lambda x: (x, 0), "cond": cond_regu,
}


def opfunc(hidden, ops):
    """One operator instance at a time on columns of `hidden: [rows, slots]`."""
    outs, regu, offset = [], 0, 0
    for op in ops:
        k = ARITY[op]
        out, r = REGU[op](*[hidden[:, offset + j] for j in range(k)])
        outs.append(out)
        regu = regu + r
        offset += k
    return torch.stack(outs, dim=1), regu


def ensemble_mlp(p, prefix, z):
    """eql.py's EnsembleMLP: `z: [T, L]` -> `[T, members, out]` by broadcasting matmuls."""
    x = z.unsqueeze(1).unsqueeze(-2)
    i = 0
    while f"{prefix}.l{i}.w" in p:
        if i > 0:
            x = torch.relu(x)
        x = x.matmul(p[f"{prefix}.l{i}.w"]) + p[f"{prefix}.l{i}.b"]
        i += 1
    return x.squeeze(-2)


class AuthorsStep:
    def __init__(self, cfg, params):
        self.cfg, self.p = cfg, params
        self.arch = architecture_a(cfg.obs_dim)
        lr = cfg.learning_rate
        self.policy_params = group(params, "actor.")
        self.qf1_params = group(params, "critic.q1.")
        self.qf2_params = group(params, "critic.q2.")
        self.policy_optimizer = torch.optim.Adam(self.policy_params, lr=lr)
        self.qf1_optimizer = torch.optim.Adam(self.qf1_params, lr=lr)
        self.qf2_optimizer = torch.optim.Adam(self.qf2_params, lr=lr)
        self.context_optimizer = torch.optim.Adam(group(params, "encoder."), lr=lr)
        self.pairs = [
            (params[k.replace("critic.", "target.", 1)], v) for k, v in params.items() if k.startswith("critic.")
        ]

    def symbolic(self, x, constw, constb, samples, per_task):
        """eql.py's EQL.forward: `x: [N, n]` states, `constw: [S, T, A, nw]` masked weights,
        `constb: [T, A, nb]` -> (`mean: [S * N, A]`, summed penalty)."""
        arch, a = self.arch, self.cfg.action_dim
        s = samples
        constw = constw.unsqueeze(2).expand(-1, -1, per_task, -1, -1).reshape(-1, a, arch.n_weights)
        constb = constb.unsqueeze(0).unsqueeze(2).expand(s, -1, per_task, -1, -1).reshape(-1, a, arch.n_biases)
        rows = constw.shape[0]
        x = x.unsqueeze(0).unsqueeze(2).expand(s, -1, a, -1).reshape(rows * a, arch.n_inputs)
        regu = 0
        for ops, (in_w, slots, w_off, b_off) in zip(arch.layers, arch.layouts):
            w = constw[:, :, w_off:w_off + slots * in_w].reshape(rows * a, slots, in_w)
            b = constb[:, :, b_off:b_off + slots].reshape(rows * a, slots)
            hidden = torch.bmm(w, x.unsqueeze(2)).squeeze(-1) + b
            op_hidden, r = opfunc(hidden, ops)
            x = torch.cat([x, op_hidden], dim=-1)
            regu = regu + r
        off = arch.output_weight_offset
        w = constw[:, :, off:].reshape(rows * a, 1, arch.final_width)
        b = constb[:, :, -1:].reshape(rows * a, 1)
        out = torch.bmm(w, x.unsqueeze(2)).squeeze(-1) + b
        return out.reshape(rows, a), regu

    def policy(self, obs, task_z, constw, constb, samples, per_task, eps):
        """TanhGaussianSymbolic.forward on `cat(obs, task_z)` rows."""
        mean, regu = self.symbolic(obs, constw, constb, samples, per_task)
        log_std = mlp(self.p, "actor.std", torch.cat([obs, task_z], dim=1))
        if samples > 1:
            log_std = log_std.unsqueeze(0).expand(samples, -1, -1).reshape(-1, self.cfg.action_dim)
        log_std = torch.clamp(log_std, LOG_STD_MIN, LOG_STD_MAX)
        actions, log_pi = tanh_gaussian(mean, log_std, eps)
        return actions, log_pi.unsqueeze(1), regu

    def step(self, batch, noise, tau, l0_target):
        cfg, p, arch = self.cfg, self.p, self.arch
        t, b, n = batch["obs"].shape
        a, lat, s = cfg.action_dim, cfg.latent_dim, cfg.mask_samples

        # agent.infer_posterior + sample_z (per task, as the authors' code).
        params = mlp(p, "encoder", batch["context"]).view(t, -1, 2 * lat)
        mu = params[..., :lat]
        sigma_squared = torch.nn.functional.softplus(params[..., lat:])
        z_means, z_vars = [], []
        for m_, s_ in zip(torch.unbind(mu), torch.unbind(sigma_squared)):
            s_ = torch.clamp(s_, min=MIN_FACTOR_VARIANCE)
            var = 1.0 / torch.sum(torch.reciprocal(s_), dim=0)
            z_vars.append(var)
            z_means.append(var * torch.sum(m_ / s_, dim=0))
        z_means, z_vars = torch.stack(z_means), torch.stack(z_vars)
        z = torch.stack([m_ + torch.sqrt(v_) * e_ for m_, v_, e_ in zip(z_means, z_vars, noise["z"])])

        # symbolic.update_const: the generator on z, once, with the Bernoulli mask for mode 0.
        zd = z.detach()
        constw_base = ensemble_mlp(p, "actor.gen.weights", zd)
        constb = ensemble_mlp(p, "actor.gen.biases", zd)
        scores = ensemble_mlp(p, "actor.gen.scores", zd)
        clamped = torch.sigmoid(scores)
        mask0 = (noise["mask_uniform"][0] < clamped).float().to(constw_base.dtype)
        constw0 = (constw_base * mask0).unsqueeze(0)

        task_z = torch.cat([z_.repeat(b, 1) for z_ in z], dim=0)
        obs = batch["obs"].view(t * b, -1)
        actions = batch["actions"].view(t * b, -1)
        next_obs = batch["next_obs"].view(t * b, -1)

        # Target actions (mode 0), graph on, as `self.agent(next_obs, context)`.
        next_actions, next_log_pi, _ = self.policy(
            next_obs, task_z.detach(), constw0, constb, 1, b, noise["eps_next"])

        # Actor actions (mode 1): `sample_num` relaxed masks per task.
        eps = 1e-20
        sc = scores.unsqueeze(0).expand(s, -1, -1, -1)
        ps = torch.sigmoid(sc)
        mask = torch.sigmoid(
            (torch.log(ps + eps) - torch.log(1.0 - ps + eps) + noise["logistic"]) * (1.0 / tau))
        new_actions, log_pi, regu = self.policy(
            obs, task_z.detach(), constw_base.unsqueeze(0) * mask, constb, s, b, noise["eps_actor"])
        penalty = regu / (s * t * b)
        total_w = arch.n_weights * a
        sum_p = clamped.sum(-1).sum(-1)
        sparse_loss = torch.clamp(sum_p - l0_target * total_w, min=0).mean() / a
        constrain_loss = (torch.clamp(scores - cfg.score_bound, min=0).sum(-1).sum(-1).mean()
                          + torch.clamp(-cfg.score_bound - scores, min=0).sum(-1).sum(-1).mean())
        l0_loss = torch.abs(constw_base).mean()

        # KL first (retain_graph), then the critic loss through the encoder again.
        self.context_optimizer.zero_grad()
        prior = torch.distributions.Normal(torch.zeros(lat, dtype=z.dtype), torch.ones(lat, dtype=z.dtype))
        posteriors = [torch.distributions.Normal(m_, torch.sqrt(v_)) for m_, v_ in
                      zip(torch.unbind(z_means), torch.unbind(z_vars))]
        kl_div = torch.sum(torch.stack([torch.distributions.kl.kl_divergence(q, prior) for q in posteriors]))
        (cfg.kl_weight * kl_div).backward(retain_graph=True)
        with torch.no_grad():
            rewards_flat = batch["rewards"] * cfg.reward_scale
            x_next = torch.cat([next_obs, next_actions, task_z], dim=1)
            min_target = torch.min(mlp(p, "target.q1", x_next), mlp(p, "target.q2", x_next)) \
                - cfg.sac_alpha * next_log_pi
            q_target = rewards_flat + (1.0 - batch["terminated"]) * cfg.discount * min_target
        x = torch.cat([obs, actions.detach(), task_z], dim=1)
        q1_pred = mlp(p, "critic.q1", x)
        q2_pred = mlp(p, "critic.q2", x)
        self.qf1_optimizer.zero_grad()
        self.qf2_optimizer.zero_grad()
        qf_loss = torch.mean((q1_pred - q_target) ** 2) + torch.mean((q2_pred - q_target) ** 2)
        qf_loss.backward()
        self.qf1_optimizer.step()
        self.qf2_optimizer.step()
        self.context_optimizer.step()
        with torch.no_grad():
            for target_param, param in self.pairs:
                target_param.data.copy_(target_param.data * (1.0 - cfg.target_tau) + param.data * cfg.target_tau)

        # Actor loss: autograd through both (frozen) critics.
        for v in self.qf1_params + self.qf2_params:
            v.requires_grad = False
        obs_s = obs.unsqueeze(0).expand(s, -1, -1).reshape(s * t * b, -1)
        task_z_s = task_z.unsqueeze(0).expand(s, -1, -1).reshape(s * t * b, -1)
        xa = torch.cat([obs_s, new_actions, task_z_s.detach()], dim=1)
        log_policy_target = torch.min(mlp(p, "critic.q1", xa), mlp(p, "critic.q2", xa))
        sac_loss = cfg.sac_alpha * log_pi.mean() - log_policy_target.mean()
        policy_loss = (sac_loss + cfg.select_weight * sparse_loss + cfg.score_hinge_weight * constrain_loss
                       + cfg.penalty_weight * penalty + cfg.weight_l1 * l0_loss)
        self.policy_optimizer.zero_grad(set_to_none=True)
        policy_loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(self.policy_params, max_norm=cfg.actor_grad_clip)
        self.policy_optimizer.step()
        for v in self.qf1_params + self.qf2_params:
            v.requires_grad = True
        self.context_optimizer.zero_grad(set_to_none=True)

        return {
            "q_loss": qf_loss.item(), "actor_loss": sac_loss.item(), "kl": kl_div.item(),
            "penalty": float(penalty.detach()), "select_loss": sparse_loss.item(),
            "expected_l0": (sum_p.mean() / total_w).item(), "log_pi": log_pi.mean().item(),
            "q_mean": q1_pred.mean().item(), "actor_grad_norm": grad_norm.item(),
        }
