"""Variant (b), "efficient": csp-train's gradient step with the same tricks its Rust code uses.

Mirrors `csp-train/src/sac/step.rs::train_step` line by line:

* the generator runs once per task (`[A, T, latent]` batched products), never per state;
* all symbolic networks of a pass (mask samples x tasks x action dimensions) are one batched
  product per layer, `[G, slots, width] @ [G, width, B]`; the generated weights are shared by a
  task's states through the product and never copied per state; the weight rows are reordered
  once so a run of equal operators (`mul, mul, mul`) is one tensor call per argument
  (`symbolic/network.rs`);
* the critic loss goes through autograd (weight gradients plus the z columns' input gradient,
  which is what the Rust hand-written backward computes too);
* the actor loss never touches the critics' weights: the critics run forward with their
  activations kept, and `dL/da` of `-mean(min(Q1, Q2))` is back-propagated by hand, each state
  through the smaller critic only (`nets/critic.rs::input_grad_rows`); the actor then minimises the
  surrogate `alpha mean(log pi) + sum(a * dL/da) + regularisers`, whose gradient is the real
  loss's (`csp-train/src/sac/step.rs`).
* Adam over each group with `foreach=True`; the soft target update as one `_foreach_lerp_`.
"""
import torch

from csp_torch import (
    ARITY, DIV_MIN, EXP_MAX, EXP_MIN, LOG_MIN, LOG_STD_MAX, LOG_STD_MIN, MIN_FACTOR_VARIANCE,
    MUL_CLAMP, architecture_a, group, mlp, tanh_gaussian,
)


def apply_op(op, args):
    """csp-train/src/nets/symbolic/ops.rs::apply."""
    if op == "mul":
        return args[0].clamp(-MUL_CLAMP, MUL_CLAMP) * args[1].clamp(-MUL_CLAMP, MUL_CLAMP)
    if op == "div":
        a, b = args
        return a * (b >= DIV_MIN).to(a.dtype) / b.clamp_min(DIV_MIN)
    if op == "sin":
        return args[0].sin()
    if op == "cos":
        return args[0].cos()
    if op == "exp":
        return args[0].clamp(EXP_MIN, EXP_MAX).exp()
    if op == "log":
        return args[0].clamp_min(LOG_MIN).log()
    if op == "id":
        return args[0]
    if op == "cond":
        s = torch.sigmoid(args[0])
        return s * args[1] + (1.0 - s) * args[2]
    raise ValueError(op)


def penalty_sum(op, args):
    """csp-train/src/nets/symbolic/ops.rs::penalty_sum (None for operators without a penalty)."""
    if op == "mul":
        return (args[0].abs() - MUL_CLAMP).relu().sum() + (args[1].abs() - MUL_CLAMP).relu().sum()
    if op == "div":
        return (DIV_MIN - args[1]).relu().sum()
    if op == "exp":
        return (args[0] - EXP_MAX).relu().sum() + (EXP_MIN - args[0]).relu().sum()
    if op == "log":
        return (LOG_MIN - args[0]).relu().sum()
    return None


class BatchedSymbolicNet:
    """csp-train/src/nets/symbolic/network.rs: `G` networks, each on its own `B` inputs."""

    def __init__(self, arch):
        self.arch = arch
        w_order, b_order, self.plans = [], [], []
        for ops, (in_w, slots, w_off, b_off) in zip(arch.layers, arch.layouts):
            first_slot, s = [], 0
            for op in ops:
                first_slot.append(s)
                s += ARITY[op]
            runs, rows, k = [], [], 0
            while k < len(ops):
                end = k
                while end < len(ops) and ops[end] == ops[k]:
                    end += 1
                runs.append((ops[k], end - k, len(rows)))
                for arg in range(ARITY[ops[k]]):
                    rows.extend(fs + arg for fs in first_slot[k:end])
                k = end
            for orig in rows:
                w_order.extend(w_off + orig * in_w + c for c in range(in_w))
                b_order.append(b_off + orig)
            self.plans.append((in_w, slots, w_off, b_off, runs))
        w_order.extend(range(arch.output_weight_offset, arch.n_weights))
        b_order.append(arch.n_biases - 1)
        self.w_order = torch.tensor(w_order)
        self.b_order = torch.tensor(b_order)

    def forward(self, weights, biases, x0, with_penalty):
        """`weights: [G, n_weights]` (masked), `biases: [G, n_biases]`, `x0: [G, n, B]` ->
        (`f: [G, B]`, summed penalty or None)."""
        g = weights.shape[0]
        w = weights.index_select(1, self.w_order)
        b = biases.index_select(1, self.b_order)
        x, penalty = x0, None
        for in_w, slots, w_off, b_off, runs in self.plans:
            wl = w[:, w_off:w_off + slots * in_w].reshape(g, slots, in_w)
            bl = b[:, b_off:b_off + slots].unsqueeze(2)
            h = torch.baddbmm(bl, wl, x)
            parts = [x]
            for op, count, first in runs:
                args = [h[:, first + a * count:first + (a + 1) * count] for a in range(ARITY[op])]
                parts.append(apply_op(op, args))
                if with_penalty:
                    p = penalty_sum(op, args)
                    if p is not None:
                        penalty = p if penalty is None else penalty + p
            x = torch.cat(parts, 1)
        off = self.arch.output_weight_offset
        f = torch.baddbmm(b[:, -1:].unsqueeze(2), w[:, off:].unsqueeze(1), x).squeeze(1)
        if with_penalty and penalty is None:
            penalty = f.new_zeros(())
        return f, penalty


def ensemble(p, prefix, x):
    """`[members, N, in]` through the per-member MLP `prefix` (nn.rs::EnsembleMlp)."""
    i = 0
    while f"{prefix}.l{i}.w" in p:
        if i > 0:
            x = torch.relu(x)
        x = torch.baddbmm(p[f"{prefix}.l{i}.b"], x, p[f"{prefix}.l{i}.w"])
        i += 1
    return x


def rep(z, samples, per_task):
    """`[T, L]` -> `[S * T * B, L]`, ordered (sample, task, state)."""
    t, lat = z.shape
    return z[None, :, None].expand(samples, t, per_task, lat).reshape(samples * t * per_task, lat)


class QTape:
    """The input of every layer of one critic forward pass (critic.rs::Tape)."""

    def __init__(self, p, prefix, x):
        self.p, self.prefix, self.inputs = p, prefix, []
        last = sum(1 for k in p if k.startswith(prefix + ".l") and k.endswith(".w")) - 1
        for i in range(last + 1):
            self.inputs.append(x)
            x = torch.addmm(p[f"{prefix}.l{i}.b"], x, p[f"{prefix}.l{i}.w"])
            if i < last:
                x = x.relu()
        self.out = x

    def input_grad_rows(self, rows, d_out):
        """`dL/dx` for the rows `rows` only, given `d_out = dL/dQ` of those rows."""
        g = d_out
        for i in range(len(self.inputs) - 1, -1, -1):
            w = self.p[f"{self.prefix}.l{i}.w"]
            g = g @ w.t()
            if i > 0:
                g = g * (self.inputs[i].index_select(0, rows) > 0).to(g.dtype)
        return g


class EfficientStep:
    def __init__(self, cfg, params):
        self.cfg, self.p = cfg, params
        self.arch = architecture_a(cfg.obs_dim)
        self.net = BatchedSymbolicNet(self.arch)
        lr = cfg.learning_rate
        self.opt_critic = torch.optim.Adam(group(params, "critic."), lr=lr, foreach=True)
        self.opt_encoder = torch.optim.Adam(group(params, "encoder."), lr=lr, foreach=True)
        self.opt_actor = torch.optim.Adam(group(params, "actor."), lr=lr, foreach=True)
        self.online = group(params, "critic.")
        self.target = [params[k.replace("critic.", "target.", 1)] for k in params if k.startswith("critic.")]

    def actor(self, obs, z, relaxed, noise, track, tau=1.0, l0_target=1.0):
        """actor.rs::SymbolicActor::sample for `obs: [T, B, n]`, `z: [T, L]` (detached)."""
        cfg, arch, p = self.cfg, self.arch, self.p
        t, b, n = obs.shape
        a = cfg.action_dim
        nw, nb = arch.n_weights, arch.n_biases
        zb = z.unsqueeze(0).expand(a, t, z.shape[1])
        weights = ensemble(p, "actor.gen.weights", zb).transpose(0, 1)  # [T, A, nw]
        biases = ensemble(p, "actor.gen.biases", zb).transpose(0, 1)
        scores = ensemble(p, "actor.gen.scores", zb).transpose(0, 1)
        probs = torch.sigmoid(scores)
        if relaxed:
            s = cfg.mask_samples
            masks = torch.sigmoid((scores.unsqueeze(0) + noise["logistic"]) / tau)
            eps = noise["eps_actor"]
        else:
            s = 1
            masks = (noise["mask_uniform"] < probs.detach().unsqueeze(0)).to(weights.dtype)
            eps = noise["eps_next"]
        g = s * t * a
        wm = (masks * weights.unsqueeze(0)).reshape(g, nw)
        bm = biases.unsqueeze(0).expand(s, t, a, nb).reshape(g, nb)
        x0 = obs.transpose(1, 2)[None, :, None].expand(s, t, a, n, b).reshape(g, n, b)
        f, pen = self.net.forward(wm, bm, x0, track)
        mean = f.reshape(s, t, a, b).permute(0, 1, 3, 2).reshape(s * t * b, a)
        obs_z = torch.cat([obs.reshape(t * b, n), rep(z, 1, b)], 1)
        log_std = mlp(p, "actor.std", obs_z).clamp(LOG_STD_MIN, LOG_STD_MAX)
        log_std = log_std.unsqueeze(0).expand(s, t * b, a).reshape(s * t * b, a)
        actions, log_pi = tanh_gaussian(mean, log_std, eps)
        reg = None
        if track:
            penalty = pen / (s * t * b)
            total_w = a * nw
            sum_p = probs.sum((1, 2))
            select = (sum_p - l0_target * total_w).relu().mean() / a
            hinge = (scores.abs() - cfg.score_bound).relu().sum((1, 2)).mean()
            l1 = weights.abs().mean()
            total = (penalty * cfg.penalty_weight + select * cfg.select_weight
                     + l1 * cfg.weight_l1 + hinge * cfg.score_hinge_weight)
            reg = {"total": total, "penalty": penalty, "select": select,
                   "expected_l0": sum_p.mean() / total_w}
        return actions, log_pi, s, reg

    def step(self, batch, noise, tau, l0_target):
        cfg, p = self.cfg, self.p
        t, b, n = batch["obs"].shape
        a = cfg.action_dim
        rows = t * b
        obs = batch["obs"].reshape(rows, n)
        actions = batch["actions"].reshape(rows, a)
        next_obs = batch["next_obs"].reshape(rows, n)

        # Encoder: product of Gaussians, reparameterised z, KL summed over tasks.
        ctx = batch["context"]
        c = ctx.shape[1]
        lat = cfg.latent_dim
        out = mlp(p, "encoder", ctx.reshape(t * c, -1)).reshape(t, c, 2 * lat)
        var = torch.nn.functional.softplus(out[..., lat:]).clamp_min(MIN_FACTOR_VARIANCE)
        inv = var.reciprocal()
        post_var = inv.sum(1).reciprocal()
        post_mean = post_var * (out[..., :lat] * inv).sum(1)
        z = post_mean + post_var.sqrt() * noise["z"]
        kl = 0.5 * (post_var + post_mean.square() - 1.0 - post_var.log()).sum()
        z_d = z.detach()

        # Bellman target, no gradients.
        with torch.no_grad():
            next_a, next_log_pi, _, _ = self.actor(batch["next_obs"], z_d, False, noise, False)
            x_next = torch.cat([next_obs, next_a, rep(z_d, 1, b)], 1)
            q_next = torch.minimum(mlp(p, "target.q1", x_next), mlp(p, "target.q2", x_next))
            soft_next = q_next - cfg.sac_alpha * next_log_pi.unsqueeze(1)
            y = cfg.reward_scale * batch["rewards"] + (1.0 - batch["terminated"]) * cfg.discount * soft_next

        # Critic loss (weight gradients, and z's input gradient for the encoder) + beta KL.
        x = torch.cat([obs, actions, rep(z, 1, b)], 1)
        q1 = mlp(p, "critic.q1", x)
        q2 = mlp(p, "critic.q2", x)
        q_loss = (q1 - y).square().mean() + (q2 - y).square().mean()
        (q_loss + cfg.kl_weight * kl).backward()
        self.opt_encoder.step()
        self.opt_critic.step()
        self.opt_encoder.zero_grad(set_to_none=True)
        self.opt_critic.zero_grad(set_to_none=True)
        with torch.no_grad():
            torch._foreach_lerp_(self.target, self.online, cfg.target_tau)

        # Actor loss through the updated critics, z detached, gradient w.r.t. the actions only.
        act, log_pi, s, reg = self.actor(batch["obs"], z_d, True, noise, True, tau, l0_target)
        m = s * rows
        with torch.no_grad():
            obs_rep = obs.unsqueeze(0).expand(s, rows, n).reshape(m, n)
            xa = torch.cat([obs_rep, act.detach(), rep(z_d, s, b)], 1)
            t1, t2 = QTape(p, "critic.q1", xa), QTape(p, "critic.q2", xa)
            min_q = torch.minimum(t1.out, t2.out)
            pick1 = (t1.out <= t2.out).squeeze(1)
            d_actions = torch.zeros(m, a, dtype=xa.dtype)
            for tape, sel in ((t1, pick1), (t2, ~pick1)):
                idx = sel.nonzero().squeeze(1)
                if idx.numel() == 0:
                    continue
                d_out = torch.full((idx.numel(), 1), -1.0 / m, dtype=xa.dtype)
                dx = tape.input_grad_rows(idx, d_out)[:, n:n + a]
                d_actions.index_add_(0, idx, dx)
        log_pi_mean = log_pi.mean()
        surrogate = cfg.sac_alpha * log_pi_mean + (act * d_actions).sum() + reg["total"]
        surrogate.backward()
        actor_params = self.opt_actor.param_groups[0]["params"]
        grad_norm = torch.nn.utils.clip_grad_norm_(actor_params, cfg.actor_grad_clip, foreach=True)
        self.opt_actor.step()
        self.opt_actor.zero_grad(set_to_none=True)

        with torch.no_grad():
            sac = cfg.sac_alpha * log_pi_mean - min_q.mean()
        return {
            "q_loss": q_loss.item(), "actor_loss": sac.item(), "kl": kl.item(),
            "penalty": reg["penalty"].item(), "select_loss": reg["select"].item(),
            "expected_l0": reg["expected_l0"].item(), "log_pi": log_pi_mean.item(),
            "q_mean": q1.mean().item(), "actor_grad_norm": grad_norm.item(),
        }
