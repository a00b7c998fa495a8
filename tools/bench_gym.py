#!/usr/bin/env python3
"""Gymnasium's environments beside csp-envs' on this machine: microseconds per step, and ratio.

Run by hand:

    python3 -m venv /tmp/gymvenv
    /tmp/gymvenv/bin/pip install gymnasium==1.4.0 box2d==2.3.10 pygame mujoco==3.17.0
    /tmp/gymvenv/bin/python tools/bench_gym.py                 # runs the Rust bench itself
    /tmp/gymvenv/bin/python tools/bench_gym.py --mujoco        # ... with --features mujoco
    /tmp/gymvenv/bin/python tools/bench_gym.py --rust out.txt  # or reads its saved output

For each family it times Gymnasium's own environment as users call it (gym.make with its
default wrappers, env.step on a NumPy action): CartPole-v1 (discrete: action 1 when the
probe action is > 0), LunarLander-v3 continuous, Hopper-v5, Walker2d-v5, HalfCheetah-v5,
InvertedDoublePendulum-v5. The actions are those of the Rust bench (`cargo bench -p csp-envs
--bench env_speed`): a table of 1000 steps, a[t][k] = sin(0.37 t + 1.3 k), replayed cyclically,
computed before timing. An episode that ends is reset inside the timed loop, as in the Rust
bench; Gymnasium is seeded once per round and then reset without a seed (as users do: a
reseed builds a new PCG64 generator from a SeedSequence, which costs more than a CartPole
step); the Rust environments take a seed at every reset (a ChaCha8 seeding, nanoseconds).
Each figure is the median over rounds of about --round-ms.

The Rust figures come from the bench's `env_speed <family> us_per_step <x>` lines; families
the Rust build lacks (no --mujoco) are timed on the Gymnasium side and marked "not built".
Run nothing else CPU-heavy meanwhile; the two sides run one after the other.
"""

import argparse
import math
import os
import re
import statistics
import subprocess
import sys
import time

import numpy as np
import gymnasium as gym

PERIOD = 1000
# family -> (Gymnasium id, make kwargs, discrete, goal ratio Gymnasium/Rust)
FAMILIES = {
    "cartpole-fl-ood": ("CartPole-v1", {}, True, 100.0),
    "lunarlander-params": ("LunarLander-v3", {"continuous": True}, False, 2.0),
    "hopper-params": ("Hopper-v5", {}, False, 3.0),
    "walker2d-params": ("Walker2d-v5", {}, False, 3.0),
    "invdoublependulum-params": ("InvertedDoublePendulum-v5", {}, False, 3.0),
    "cheetah-vel-ood": ("HalfCheetah-v5", {}, False, 3.0),
}


def action_table(env, discrete):
    if discrete:
        return [1 if math.sin(0.37 * t) > 0 else 0 for t in range(PERIOD)]
    dim = env.action_space.shape[0]
    dtype = env.action_space.dtype
    return [
        np.array([math.sin(0.37 * t + 1.3 * k) for k in range(dim)], dtype=dtype)
        for t in range(PERIOD)
    ]


def time_gym(gym_id, kwargs, discrete, round_ms, rounds):
    env = gym.make(gym_id, **kwargs)
    table = action_table(env, discrete)

    def run(steps):
        env.reset(seed=0)
        start = time.perf_counter()
        for t in range(steps):
            _, _, terminated, truncated, _ = env.step(table[t % PERIOD])
            if terminated or truncated:
                env.reset()
        return (time.perf_counter() - start) * 1e6 / steps

    us = run(PERIOD)  # calibration and warm-up
    steps = max(PERIOD, int(round_ms * 1e3 / us))
    times = [run(steps) for _ in range(rounds)]
    env.close()
    return statistics.median(times)


def rust_figures(args):
    if args.rust:
        with open(args.rust) as f:
            text = f.read()
    else:
        cmd = ["cargo", "bench", "-p", "csp-envs", "--bench", "env_speed"]
        if args.mujoco:
            cmd += ["--features", "mujoco"]
        cmd += ["--", "--rounds", str(args.rounds), "--round-ms", str(args.round_ms)]
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        print("running:", " ".join(cmd), file=sys.stderr)
        text = subprocess.run(cmd, cwd=root, check=True, capture_output=True, text=True).stdout
    found = {}
    for line in text.splitlines():
        m = re.match(r"env_speed (\S+) us_per_step ([0-9.eE+-]+)", line)
        if m:
            found[m.group(1)] = float(m.group(2))
    if not found:
        sys.exit("no `env_speed <family> us_per_step <x>` lines in the Rust bench output")
    return found


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rust", help="saved output of `cargo bench -p csp-envs --bench env_speed`")
    p.add_argument("--mujoco", action="store_true", help="build the Rust bench with --features mujoco")
    p.add_argument("--round-ms", type=float, default=300.0, help="length of one timed round")
    p.add_argument("--rounds", type=int, default=7, help="timed rounds per family (median)")
    p.add_argument("families", nargs="*", help=f"restrict to these ({', '.join(FAMILIES)})")
    args = p.parse_args()
    for f in args.families:
        if f not in FAMILIES:
            sys.exit(f"unknown family {f!r}; valid: {', '.join(FAMILIES)}")
    rust = rust_figures(args)
    print(f"{'family':26} {'gymnasium env':26} {'gym us/step':>11} {'rust us/step':>12} {'ratio':>8} {'goal':>6}")
    for name, (gym_id, kwargs, discrete, goal) in FAMILIES.items():
        if args.families and name not in args.families:
            continue
        try:
            g = time_gym(gym_id, kwargs, discrete, args.round_ms, args.rounds)
        except Exception as e:  # a missing optional package (box2d, mujoco)
            print(f"{name:26} {gym_id:26} unavailable: {e}")
            continue
        label = f"{gym_id}" + (" continuous" if kwargs.get("continuous") else "")
        if name in rust:
            r = rust[name]
            ratio = g / r
            met = "met" if ratio >= goal else "MISSED"
            print(f"{name:26} {label:26} {g:11.3f} {r:12.4f} {ratio:7.1f}x {goal:5.0f}x {met}")
        else:
            print(f"{name:26} {label:26} {g:11.3f} {'not built':>12}")


if __name__ == "__main__":
    main()
