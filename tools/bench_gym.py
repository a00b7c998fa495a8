#!/usr/bin/env python3
"""Gymnasium's environments beside csp-envs' on this machine: microseconds per step, and ratio.

Run by hand:

    python3 -m venv /tmp/gymvenv
    /tmp/gymvenv/bin/pip install "gymnasium[mujoco]==1.4.0" mujoco==3.17.0 box2d==2.3.10 pygame
    /tmp/gymvenv/bin/python tools/bench_gym.py                 # runs the Rust bench itself
    /tmp/gymvenv/bin/python tools/bench_gym.py --mujoco        # ... with --features mujoco
    /tmp/gymvenv/bin/python tools/bench_gym.py --rust out.txt  # or reads its saved output
    /tmp/gymvenv/bin/python tools/bench_gym.py lunarlander-params   # some families only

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
On a shared machine the load changes from minute to minute, so by default each family is
measured --repeat times, the Rust bench binary (built once beforehand) and Gymnasium right
after each other, and the table gives the medians of both sides and of the per-repeat ratios.
"""

import argparse
import json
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


def time_engine_inside(env):
    """For a MuJoCo environment, makes `env` add the seconds spent in `mj_step` to the returned
    one-element list; None for the others.

    Gymnasium's `MujocoEnv._step_mujoco_simulation` writes `ctrl`, calls `mujoco.mj_step(model,
    data, nstep=frame_skip)` and then `mj_rnePostConstraint`; the replacement does exactly the
    same with a clock around `mj_step`. That time is the floor of any environment built on the
    same libmujoco with the same model and frame skip (csp-envs performs those very calls), so
    gym_us / engine_us is the largest speed-up over Gymnasium that such an environment can reach.
    """
    u = env.unwrapped
    if not hasattr(u, "_step_mujoco_simulation"):
        return None
    import mujoco

    spent = [0.0]

    def stepped(ctrl, n_frames):
        u.data.ctrl[:] = ctrl
        start = time.perf_counter()
        mujoco.mj_step(u.model, u.data, nstep=n_frames)
        spent[0] += time.perf_counter() - start
        mujoco.mj_rnePostConstraint(u.model, u.data)

    u._step_mujoco_simulation = stepped
    return spent


def time_gym(gym_id, kwargs, discrete, round_ms, rounds):
    """Median microseconds per `env.step` and, for MuJoCo, median microseconds of it inside
    `mj_step` (else None)."""
    env = gym.make(gym_id, **kwargs)
    table = action_table(env, discrete)
    engine = time_engine_inside(env)

    def run(steps):
        env.reset(seed=0)
        if engine is not None:
            engine[0] = 0.0
        start = time.perf_counter()
        for t in range(steps):
            _, _, terminated, truncated, _ = env.step(table[t % PERIOD])
            if terminated or truncated:
                env.reset()
        total = (time.perf_counter() - start) * 1e6 / steps
        return total, (engine[0] * 1e6 / steps if engine is not None else None)

    us, _ = run(PERIOD)  # calibration and warm-up
    steps = max(PERIOD, int(round_ms * 1e3 / us))
    times = [run(steps) for _ in range(rounds)]
    env.close()
    inside = None if engine is None else statistics.median(e for _, e in times)
    return statistics.median(t for t, _ in times), inside


def parse_rust(text):
    found = {}
    for line in text.splitlines():
        m = re.match(r"env_speed (\S+) us_per_step ([0-9.eE+-]+)", line)
        if m:
            found[m.group(1)] = float(m.group(2))
    return found


def build_rust(args):
    """Builds the Rust bench once (cargo bench --no-run); returns the path of its binary."""
    cmd = ["cargo", "bench", "-p", "csp-envs", "--bench", "env_speed", "--no-run", "--message-format=json"]
    if args.mujoco:
        cmd += ["--features", "mujoco"]
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    print("building:", " ".join(cmd), file=sys.stderr)
    done = subprocess.run(cmd, cwd=root, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"building the Rust bench failed:\n{done.stderr}")
    for line in done.stdout.splitlines():
        msg = json.loads(line)
        if msg.get("reason") == "compiler-artifact" and msg["target"]["name"] == "env_speed" and msg.get("executable"):
            return msg["executable"]
    sys.exit("cargo built no env_speed executable")


def run_rust(args, binary, families):
    """Runs the Rust bench binary on `families`; returns {family: us/step} for those it has."""
    cmd = [binary, "--rounds", str(args.rounds), "--round-ms", str(args.round_ms), *families]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"the Rust bench failed:\n{done.stderr}")
    return parse_rust(done.stdout)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rust", help="saved output of `cargo bench -p csp-envs --bench env_speed`")
    p.add_argument("--mujoco", action="store_true", help="build the Rust bench with --features mujoco")
    p.add_argument("--round-ms", type=float, default=300.0, help="length of one timed round")
    p.add_argument("--rounds", type=int, default=7, help="timed rounds per measurement (median)")
    p.add_argument("--repeat", type=int, default=3, help="Rust-then-Gymnasium measurements per family")
    p.add_argument("families", nargs="*", help=f"restrict to these ({', '.join(FAMILIES)})")
    args = p.parse_args()
    for f in args.families:
        if f not in FAMILIES:
            sys.exit(f"unknown family {f!r}; valid: {', '.join(FAMILIES)}")
    saved, binary = None, None
    if args.rust:
        with open(args.rust) as f:
            saved = parse_rust(f.read())
        if not saved:
            sys.exit(f"no `env_speed <family> us_per_step <x>` lines in {args.rust}")
    else:
        binary = build_rust(args)
    rows = []
    for name, (gym_id, kwargs, discrete, goal) in FAMILIES.items():
        if args.families and name not in args.families:
            continue
        label = gym_id + (" continuous" if kwargs.get("continuous") else "")
        gs, es, rs = [], [], []
        for _ in range(1 if saved else args.repeat):
            r = saved.get(name) if saved else run_rust(args, binary, [name]).get(name)
            try:
                g, e = time_gym(gym_id, kwargs, discrete, args.round_ms, args.rounds)
            except Exception as e:  # a missing optional package (box2d, mujoco)
                gs = f"unavailable: {e}"
                break
            gs.append(g)
            if e is not None:
                es.append(e)
            if r is not None:
                rs.append(r)
        rows.append((name, label, gs, es, rs, goal))
    print(
        f"{'family':26} {'gymnasium env':26} {'gym us/step':>11} {'rust us/step':>12} {'ratio':>8} {'goal':>6}"
        f"      {'mj_step us':>10} {'ratio cap':>9}"
    )
    for name, label, gs, es, rs, goal in rows:
        if isinstance(gs, str):
            print(f"{name:26} {label:26} {gs}")
            continue
        # MuJoCo only: Gymnasium's time inside mj_step, and gym/that (the best ratio possible).
        engine = f"{statistics.median(es):10.3f} {statistics.median(g / e for g, e in zip(gs, es)):8.1f}x" if es else ""
        if not rs:
            print(f"{name:26} {label:26} {statistics.median(gs):11.3f} {'not built':>12} {'':>23} {engine}")
        else:
            ratio = statistics.median(g / r for g, r in zip(gs, rs))
            met = "met" if ratio >= goal else "MISSED"
            print(
                f"{name:26} {label:26} {statistics.median(gs):11.3f} {statistics.median(rs):12.4f} "
                f"{ratio:7.1f}x {goal:5.0f}x {met:6} {engine}"
            )


if __name__ == "__main__":
    main()
