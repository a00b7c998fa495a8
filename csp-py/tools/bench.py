#!/usr/bin/env python3
"""csp from Python beside the alternatives, on this machine: medians of interleaved rounds.

1. Environments: microseconds per `env.step` of `csp.make(family)` against Gymnasium's own
   environment for the same family (the ids and action tables of tools/bench_gym.py, which
   compares the Rust environments without Python), both called from Python with NumPy actions,
   episodes reset inside the timed loop.
2. Vector environments: microseconds per step of 16 environments, `csp.make_vec`'s native one
   (stepped in Rust) against Gymnasium's SyncVectorEnv over `csp.make`.
3. Policies: `Policy.act` on a batch of states (a shipped cart-pole policy, the benchmark's
   Hopper policy) against PEARL's actor MLP, (obs + 5 latent) -> 300 -> 300 -> 300 -> 2A with
   ReLU, in NumPy float32 and (when it is installed) in PyTorch float32 under
   `torch.inference_mode()`, both on the same batch and on one thread, as `act` runs.

    target/py/venv/bin/pip install "gymnasium[mujoco]==1.4.0" mujoco==3.17.0 box2d==2.3.10 torch
    target/py/venv/bin/python csp-py/tools/bench.py [--rounds 7] [--round-ms 300] [--only vector]

(`bash csp-py/tools/test.sh` makes target/py/venv with csp installed.) Families whose Gymnasium
environment cannot be made (a missing extra) are reported as such.
"""

import argparse
import pathlib
import statistics
import sys
import time

import numpy as np

import csp

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))
from bench_gym import FAMILIES, PERIOD, action_table  # noqa: E402

import gymnasium as gym  # noqa: E402

try:
    import torch
except ImportError:  # the PyTorch columns are left out
    torch = None


def us_per_step(env, table, steps):
    env.reset(seed=0)
    start = time.perf_counter()
    for t in range(steps):
        _, _, terminated, truncated, _ = env.step(table[t % PERIOD])
        if terminated or truncated:
            env.reset()
    return (time.perf_counter() - start) * 1e6 / steps


def bench_envs(args):
    print("| family | Gymnasium (us/step) | csp.make (us/step) | Gymnasium / csp |")
    print("|---|---|---|---|")
    for family, (gym_id, kwargs, discrete, _) in FAMILIES.items():
        ours = csp.make(family)
        ours_table = action_table(ours, False)
        try:
            theirs = gym.make(gym_id, **kwargs)
        except Exception as e:  # a missing extra (mujoco, box2d)
            print(f"| {family} | not available ({type(e).__name__}) | | |")
            continue
        theirs_table = action_table(theirs, discrete)
        steps = max(PERIOD, int(args.round_ms * 1e3 / us_per_step(theirs, theirs_table, PERIOD)))
        g, c = [], []
        for _ in range(args.rounds):
            g.append(us_per_step(theirs, theirs_table, steps))
            c.append(us_per_step(ours, ours_table, steps))
        g, c = statistics.median(g), statistics.median(c)
        print(f"| {family} ({gym_id}) | {g:.2f} | {c:.2f} | {g / c:.2f} |")


def bench_vector(args):
    """Microseconds per step of 16 environments: csp's native vector environment against
    Gymnasium's SyncVectorEnv over `csp.make`, the same tasks and actions."""
    print()
    print("| family | SyncVectorEnv of csp.make, 16 envs (us/step) | native (us/step) | sync / native |")
    print("|---|---|---|---|")
    for family in ("cartpole-fl-ood", "hopper-params"):
        try:
            tasks = csp.tasks(family, "train", seed=0)[:16]
            envs = {m: csp.make_vec(family, tasks, vectorization_mode=m) for m in ("sync", "native")}
        except Exception as e:  # a family whose library is missing
            print(f"| {family} | not available ({type(e).__name__}) | | |")
            continue
        rng = np.random.default_rng(0)
        acts = rng.uniform(-1, 1, (64,) + envs["native"].action_space.shape)
        times = {m: [] for m in envs}
        for env in envs.values():
            env.reset(seed=0)
        for _ in range(args.rounds):
            for m, env in envs.items():
                steps, start = 0, time.perf_counter()
                while time.perf_counter() - start < args.round_ms / 1e3:
                    env.step(acts[steps % 64])
                    steps += 1
                times[m].append((time.perf_counter() - start) * 1e6 / steps)
        sync, native = (statistics.median(times[m]) for m in ("sync", "native"))
        print(f"| {family} | {sync:.1f} | {native:.1f} | {sync / native:.1f} |")


def pearl_actor(obs_dim, action_dim, rng):
    sizes = [obs_dim + 5, 300, 300, 300, 2 * action_dim]
    return [
        (rng.standard_normal((m, n)).astype(np.float32) / np.sqrt(m), np.zeros(n, np.float32))
        for m, n in zip(sizes, sizes[1:])
    ]


def mlp(layers, x):
    for i, (w, b) in enumerate(layers):
        x = x @ w + b
        if i < len(layers) - 1:
            np.maximum(x, 0, out=x)
    return x


def torch_actor(layers):
    """The same MLP (the same weights) as a PyTorch module, float32."""
    mods = []
    for i, (w, b) in enumerate(layers):
        lin = torch.nn.Linear(*w.shape)
        with torch.no_grad():
            lin.weight.copy_(torch.from_numpy(w.T.copy()))
            lin.bias.copy_(torch.from_numpy(b))
        mods.append(lin)
        if i < len(layers) - 1:
            mods.append(torch.nn.ReLU())
    return torch.nn.Sequential(*mods).eval()


def median_us(f, rounds):
    f()
    times = []
    for _ in range(rounds):
        start = time.perf_counter()
        f()
        times.append((time.perf_counter() - start) * 1e6)
    return statistics.median(times)


def bench_policies(args):
    rng = np.random.default_rng(0)
    policies = {
        "cartpole (test task 0)": csp.Policy.load(ROOT / "examples/policies/cartpole/test-task-00.json"),
        "hopper (benchmark)": csp.Policy.load(ROOT / "csp-runtime/benches/policies/hopper.csp"),
    }
    if torch is not None:
        torch.set_num_threads(1)
        print(f"\nPyTorch {torch.__version__}, 1 thread")
    print()
    head = "| policy | batch | Policy.act f32 (us) | Policy.act f64 (us) | NumPy PEARL MLP f32 (us) | NumPy / act f32 |"
    if torch is not None:
        head += " PyTorch PEARL MLP f32 (us) | PyTorch / act f32 |"
    print(head)
    print("|---" * (head.count("|") - 1) + "|")
    for name, policy in policies.items():
        layers = pearl_actor(policy.obs_dim, policy.action_dim, rng)
        net = torch_actor(layers) if torch is not None else None
        for batch in (1, 256):
            x64 = rng.uniform(-1, 1, (batch, policy.obs_dim))
            x32 = x64.astype(np.float32)
            z = np.concatenate([x32, np.zeros((batch, 5), np.float32)], axis=1)
            cases = {
                "a32": lambda: policy.act(x32),
                "a64": lambda: policy.act(x64),
                "numpy": lambda: mlp(layers, z),
            }
            if net is not None:
                cases["torch"] = lambda: torch_forward(net, z)
                expected = mlp(layers, z)
                assert np.allclose(torch_forward(net, z), expected, rtol=1e-4, atol=1e-4)
            times = {k: [] for k in cases}
            for _ in range(args.rounds):
                for k, f in cases.items():
                    times[k].append(median_us(f, 50))
            t = {k: statistics.median(v) for k, v in times.items()}
            row = f"| {name} | {batch} | {t['a32']:.2f} | {t['a64']:.2f} | {t['numpy']:.2f} | {t['numpy'] / t['a32']:.1f} |"
            if net is not None:
                row += f" {t['torch']:.2f} | {t['torch'] / t['a32']:.1f} |"
            print(row)


def torch_forward(net, x):
    """The module on a NumPy batch and back, as a caller holding NumPy states does it."""
    with torch.inference_mode():
        return net(torch.from_numpy(x)).numpy()


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--rounds", type=int, default=7)
    p.add_argument("--round-ms", type=float, default=300.0)
    p.add_argument(
        "--only",
        choices=["envs", "vector", "policies"],
        help="run one section (default: all three)",
    )
    args = p.parse_args()
    sections = {"envs": bench_envs, "vector": bench_vector, "policies": bench_policies}
    for name, bench in sections.items():
        if args.only in (None, name):
            bench(args)


if __name__ == "__main__":
    main()
