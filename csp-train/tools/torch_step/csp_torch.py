"""Shared pieces of the PyTorch reference of csp-train's gradient step.

The operator set and architecture A are read from csp-runtime's Rust source
(`csp-runtime/src/ops.rs`, `csp-runtime/src/arch.rs`), the operator constants from the kernels'
(`csp-kernels/src/lib.rs`), rather than restated here, so the one definition stays there. The step's hyper-parameters come from
`csp-train show-config --setting paper` (a TOML file, see `compare.py`) or from the built-in
paper numbers below, which mirror `csp-train/src/config.rs::family_defaults`.

Parameters are plain tensors in a dict, named and laid out as csp-train's `ParamStore` names
them (`critic.q1.l0.w` is `[in, out]`, an ensemble layer is `[members, in, out]` with bias
`[members, 1, out]`), so both step variants share one set of weights and a test can hand the
same values to either.
"""
import math
import pathlib
import re
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F

REPO = pathlib.Path(__file__).resolve().parents[3]

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0  # csp-train/src/nets/actor.rs
MIN_FACTOR_VARIANCE = 1e-7  # csp-train/src/nets/encoder.rs
SCORE_INIT_BIAS = 3.0  # csp-train/src/nets/symbolic/params.rs


# ---------------------------------------------------------------------------------------------
# The operator set and architecture A, parsed from csp-runtime.


def _read(rel):
    path = REPO / rel
    try:
        return path.read_text()
    except OSError as e:
        raise SystemExit(f"cannot read {path}: {e}") from e


def runtime_ops():
    """`({name: arity}, {CONSTANT: value})`: the operator table of csp-runtime/src/ops.rs and
    the constants of csp-kernels/src/lib.rs."""
    text = _read("csp-runtime/src/ops.rs")
    kernels = _read("csp-kernels/src/lib.rs")
    consts = {k: float(v) for k, v in re.findall(r"pub const (\w+): f64 = ([-\d.e]+);", kernels)}
    # The operator table: `OpInfo { name: "mul", arity: 2, ... }` rows.
    arity = {name: int(n) for name, n in re.findall(r'name: "(\w+)",\s*arity: (\d+),', text)}
    need = {"MUL_CLAMP", "DIV_MIN_DENOMINATOR", "EXP_MIN", "EXP_MAX", "LOG_MIN"}
    if not need <= consts.keys() or len(arity) < 8:
        raise SystemExit(
            f"expected constants {sorted(need)} in csp-kernels/src/lib.rs and 8 operator arities "
            "in csp-runtime/src/ops.rs "
            "(the operator table's `name: ..., arity: ...` rows), "
            f"found {sorted(consts)} and {arity}"
        )
    return arity, consts


def runtime_arch_a():
    """The operator layers of architecture A from csp-runtime/src/arch.rs (`ARCH_A_LAYERS`)."""
    text = _read("csp-runtime/src/arch.rs")
    m = re.search(r"pub const ARCH_A_LAYERS: &\[&\[Op\]\] = &\[(.*?)\n\];", text, re.S)
    if not m:
        raise SystemExit("csp-runtime/src/arch.rs: `pub const ARCH_A_LAYERS` not found")
    layers = [
        [name.lower() for name in re.findall(r"Op::(\w+)", body)]
        for body in re.findall(r"&\[(.*?)\]", m.group(1), re.S)
    ]
    if not layers or not all(layers):
        raise SystemExit(f"csp-runtime/src/arch.rs: could not read ARCH_A_LAYERS ({layers})")
    return layers


ARITY, CONST = runtime_ops()
MUL_CLAMP = CONST["MUL_CLAMP"]
DIV_MIN = CONST["DIV_MIN_DENOMINATOR"]
EXP_MIN, EXP_MAX = CONST["EXP_MIN"], CONST["EXP_MAX"]
LOG_MIN = CONST["LOG_MIN"]


class Arch:
    """csp_runtime::SymbolicArch: dense layers, flat weight/bias layout (see arch.rs)."""

    def __init__(self, n_inputs, layers):
        self.n_inputs = n_inputs
        self.layers = layers
        # Per layer: (in_width, slots, weight_offset, bias_offset).
        self.layouts = []
        width, w_off, b_off = n_inputs, 0, 0
        for ops in layers:
            slots = sum(ARITY[op] for op in ops)
            self.layouts.append((width, slots, w_off, b_off))
            w_off += slots * width
            b_off += slots
            width += len(ops)
        self.final_width = width
        self.output_weight_offset = w_off
        self.n_weights = w_off + width
        self.n_biases = b_off + 1


def architecture_a(n):
    return Arch(n, runtime_arch_a())


# The spec's size check (section 2): n = 11, architecture A -> 808 weights and 39 biases.
_check = architecture_a(11)
if (_check.n_weights, _check.n_biases) != (808, 39):
    raise SystemExit(f"architecture A parsed wrongly: {_check.n_weights} weights, {_check.n_biases} biases")


# ---------------------------------------------------------------------------------------------
# Configuration of one step.


@dataclass
class StepConfig:
    """What one gradient step needs; defaults are csp-train's paper setting (config.rs)."""

    obs_dim: int
    action_dim: int
    meta_batch: int = 10
    batch_size: int = 256
    context_size: int = 100
    latent_dim: int = 5
    critic_hidden: list = field(default_factory=lambda: [300, 300, 300])
    encoder_hidden: list = field(default_factory=lambda: [200, 200, 200])
    generator_hidden: list = field(default_factory=lambda: [64, 64])
    std_hidden: list = field(default_factory=lambda: [64, 64])
    context_next_obs: bool = True
    discount: float = 0.99
    reward_scale: float = 5.0
    sac_alpha: float = 0.2
    target_tau: float = 0.005
    learning_rate: float = 3e-4
    actor_grad_clip: float = 0.5
    kl_weight: float = 1.0
    mask_samples: int = 2
    temperature_target: float = 0.2
    schedule_iterations: int = 25
    l0_target_ratio: float = 0.002
    select_weight: float = 0.25
    penalty_weight: float = 1.0
    score_hinge_weight: float = 0.001
    score_bound: float = 6.0
    weight_l1: float = 0.01

    KEYS = (
        "meta_batch batch_size context_size latent_dim critic_hidden encoder_hidden "
        "generator_hidden std_hidden context_next_obs discount reward_scale sac_alpha target_tau "
        "learning_rate actor_grad_clip kl_weight mask_samples temperature_target "
        "schedule_iterations l0_target_ratio select_weight penalty_weight score_hinge_weight "
        "score_bound weight_l1"
    ).split()

    @classmethod
    def from_toml(cls, path, obs_dim, action_dim):
        """Reads the fields above from `csp-train show-config` output; others are ignored."""
        import tomllib

        try:
            with open(path, "rb") as f:
                t = tomllib.load(f)
        except (OSError, tomllib.TOMLDecodeError) as e:
            raise SystemExit(f"{path}: {e}") from e
        if t.get("architecture", "a") != "a" or t.get("policy", "symbolic") != "symbolic":
            raise SystemExit(f"{path}: only the symbolic policy with architecture A is modelled")
        missing = [k for k in cls.KEYS if k not in t]
        if missing:
            raise SystemExit(f"{path}: missing fields {missing} (expected csp-train show-config output)")
        return cls(obs_dim=obs_dim, action_dim=action_dim, **{k: t[k] for k in cls.KEYS})

    @property
    def context_width(self):
        n, a = self.obs_dim, self.action_dim
        return n + a + 1 + (n if self.context_next_obs else 0)

    @property
    def critic_input(self):
        return self.obs_dim + self.action_dim + self.latent_dim

    def schedule(self, iteration):
        """csp-train/src/sac/schedule.rs: (temperature, l0_target) at `iteration`."""
        t_e = max(self.schedule_iterations, 1)
        progress = 1.0 - min(iteration, self.schedule_iterations) / t_e
        tau = (1.0 - self.temperature_target) * progress + self.temperature_target
        l_e = self.l0_target_ratio
        return tau, l_e + (1.0 - l_e) * progress * progress


# The cases at the CPU setting (csp-train/benches/step.rs' "<family>, CPU setting, CSP"): their
# observation and action sizes; everything else comes from `csp-train show-config --env FAMILY`.
CPU_CASES = {"cartpole-cpu": (4, 1), "lunarlander-cpu": (8, 2), "hopper-cpu": (11, 3)}


def paper_config(case):
    """The paper setting of the two paper-size bench cases (csp-train/benches/step.rs); for a
    CPU-setting case (`CPU_CASES`) only its sizes, the rest to be read from its TOML."""
    if case == "cartpole":
        return StepConfig(obs_dim=4, action_dim=1, schedule_iterations=25, l0_target_ratio=0.002)
    if case == "hopper":
        return StepConfig(obs_dim=11, action_dim=3, schedule_iterations=300, l0_target_ratio=0.01)
    if case in CPU_CASES:
        n, a = CPU_CASES[case]
        return StepConfig(obs_dim=n, action_dim=a)
    raise SystemExit(f"unknown case {case!r} (expected cartpole, hopper or one of {sorted(CPU_CASES)})")


# ---------------------------------------------------------------------------------------------
# Parameters (csp-train's names, shapes and initialisations; the random streams differ).


def _uniform(shape, bound, gen, dtype):
    return (torch.rand(shape, generator=gen, dtype=dtype) * 2.0 - 1.0) * bound


def _linear(p, name, fan_in, fan_out, init, gen, dtype):
    k = 1.0 / math.sqrt(fan_in)
    if init == "fan_in_bias01":  # rlkit hidden layers
        p[f"{name}.w"] = _uniform((fan_in, fan_out), k, gen, dtype)
        p[f"{name}.b"] = torch.full((fan_out,), 0.1, dtype=dtype)
    elif init == "torch":  # nn.Linear's default
        p[f"{name}.w"] = _uniform((fan_in, fan_out), k, gen, dtype)
        p[f"{name}.b"] = _uniform((fan_out,), k, gen, dtype)
    else:  # ("uniform", bound): rlkit output layers
        p[f"{name}.w"] = _uniform((fan_in, fan_out), init[1], gen, dtype)
        p[f"{name}.b"] = _uniform((fan_out,), init[1], gen, dtype)


def _mlp_params(p, name, sizes, hidden_init, out_init, gen, dtype):
    for i, (a, b) in enumerate(zip(sizes, sizes[1:])):
        last = i == len(sizes) - 2
        _linear(p, f"{name}.l{i}", a, b, out_init if last else hidden_init, gen, dtype)


def _ensemble_params(p, name, members, sizes, out_bias, gen, dtype):
    for i, (a, b) in enumerate(zip(sizes, sizes[1:])):
        k = 1.0 / math.sqrt(a)
        p[f"{name}.l{i}.w"] = _uniform((members, a, b), k, gen, dtype)
        if out_bias is not None and i == len(sizes) - 2:
            p[f"{name}.l{i}.b"] = torch.full((members, 1, b), out_bias, dtype=dtype)
        else:
            p[f"{name}.l{i}.b"] = _uniform((members, 1, b), k, gen, dtype)


def init_params(cfg, seed=0, dtype=torch.float32):
    """Every parameter of csp-train's `Learner` for `cfg`, in its layout."""
    gen = torch.Generator().manual_seed(seed)
    arch = architecture_a(cfg.obs_dim)
    n, a, lat = cfg.obs_dim, cfg.action_dim, cfg.latent_dim
    p = {}
    _mlp_params(
        p, "encoder", [cfg.context_width, *cfg.encoder_hidden, 2 * lat],
        "fan_in_bias01", ("uniform", 3e-3), gen, dtype,
    )
    g = [lat, *cfg.generator_hidden]
    _ensemble_params(p, "actor.gen.weights", a, [*g, arch.n_weights], None, gen, dtype)
    _ensemble_params(p, "actor.gen.biases", a, [*g, arch.n_biases], None, gen, dtype)
    _ensemble_params(p, "actor.gen.scores", a, [*g, arch.n_weights], SCORE_INIT_BIAS, gen, dtype)
    _mlp_params(p, "actor.std", [n + lat, *cfg.std_hidden, a], "torch", "torch", gen, dtype)
    q = [cfg.critic_input, *cfg.critic_hidden, 1]
    for net in ("q1", "q2"):
        _mlp_params(p, f"critic.{net}", q, "fan_in_bias01", ("uniform", 3e-3), gen, dtype)
    for net in ("q1", "q2"):  # targets start as copies
        for k in [k for k in p if k.startswith(f"critic.{net}.")]:
            p[k.replace("critic.", "target.", 1)] = p[k].clone()
    for k, v in p.items():
        v.requires_grad_(not k.startswith("target."))
    return p


def group(p, prefix):
    return [v for k, v in p.items() if k.startswith(prefix)]


def n_layers(p, prefix):
    return sum(1 for k in p if k.startswith(prefix + ".l") and k.endswith(".w"))


def mlp(p, prefix, x):
    """ReLU MLP `x @ w + b` over the layers `prefix.l{i}` (one `addmm` per layer for 2-d `x`)."""
    last = n_layers(p, prefix) - 1
    for i in range(last + 1):
        w, b = p[f"{prefix}.l{i}.w"], p[f"{prefix}.l{i}.b"]
        x = torch.addmm(b, x, w) if x.dim() == 2 else x @ w + b
        if i < last:
            x = torch.relu(x)
    return x


def tanh_gaussian(mean, log_std, eps):
    """csp-train/src/nets/actor.rs::tanh_gaussian: `a = tanh(mean + std eps)` and its log-density,
    with `ln(1 - tanh(u)^2) = 2 (ln 2 - u - softplus(-2u))`."""
    u = mean + log_std.exp() * eps
    log_jac = 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))
    per_dim = -0.5 * eps * eps - 0.5 * math.log(2.0 * math.pi) - log_std - log_jac
    return torch.tanh(u), per_dim.sum(1)


# ---------------------------------------------------------------------------------------------
# Random replay data and per-step noise, as csp-train/benches/step.rs draws them.


def random_buffers(cfg, gen, tasks=10, size=1000, dtype=torch.float32):
    """`tasks` replay buffers of `size` random transitions (bench: uniform in [-1, 1),
    terminated with probability 0.05)."""
    n, a = cfg.obs_dim, cfg.action_dim
    u = lambda *s: torch.rand(s, generator=gen, dtype=dtype) * 2.0 - 1.0  # noqa: E731
    return {
        "obs": u(tasks, size, n),
        "actions": u(tasks, size, a),
        "rewards": u(tasks, size),
        "next_obs": u(tasks, size, n),
        "terminated": (torch.rand((tasks, size), generator=gen) < 0.05).to(dtype),
    }


def sample_batch(buf, cfg, gen):
    """A meta-batch as `StepBatch::sample`: tasks uniform with replacement, transitions uniform
    with replacement, the context from the same task's (encoder) buffer."""
    tasks, size = buf["rewards"].shape
    t, b, c = cfg.meta_batch, cfg.batch_size, cfg.context_size
    ti = torch.randint(tasks, (t,), generator=gen)
    rows = torch.randint(size, (t, b), generator=gen)
    crow = torch.randint(size, (t, c), generator=gen)
    pick = lambda k, r: buf[k][ti[:, None], r]  # noqa: E731
    parts = [pick("obs", crow), pick("actions", crow), pick("rewards", crow)[..., None]]
    if cfg.context_next_obs:
        parts.append(pick("next_obs", crow))
    return {
        "obs": pick("obs", rows),
        "actions": pick("actions", rows),
        "rewards": pick("rewards", rows).reshape(t * b, 1),
        "next_obs": pick("next_obs", rows),
        "terminated": pick("terminated", rows).reshape(t * b, 1),
        "context": torch.cat(parts, dim=2),
    }


def draw_noise(cfg, gen, dtype):
    """Every random tensor one step uses (csp-train draws them on the host too): z
    reparameterisation, the target action's Bernoulli mask and Gaussian noise, the actor loss's
    logistic mask noise and Gaussian noise."""
    t, b, a, s, lat = cfg.meta_batch, cfg.batch_size, cfg.action_dim, cfg.mask_samples, cfg.latent_dim
    nw = architecture_a(cfg.obs_dim).n_weights
    u = torch.rand((s, t, a, nw), generator=gen, dtype=dtype).clamp(1e-12, 1 - 1e-7)
    return {
        "z": torch.randn((t, lat), generator=gen, dtype=dtype),
        "mask_uniform": torch.rand((1, t, a, nw), generator=gen, dtype=dtype),
        "eps_next": torch.randn((t * b, a), generator=gen, dtype=dtype),
        "logistic": u.log() - (1.0 - u).log(),
        "eps_actor": torch.randn((s * t * b, a), generator=gen, dtype=dtype),
    }
