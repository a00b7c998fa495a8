#!/usr/bin/env python3
"""Record Gymnasium CartPole-v1 trajectories for csp-envs' cart-pole parity test.

Run by hand (the Rust tests only read the fixture this writes):

    python3 -m venv /tmp/gymvenv && /tmp/gymvenv/bin/pip install gymnasium==1.4.0
    /tmp/gymvenv/bin/python tools/gym_reference_cartpole.py \
        --out csp-envs/tests/fixtures/cartpole_gym.json

CartPole-v1 is the cart-pole of the spec with force_mag 10 and pole half-length 0.5, with
discrete actions: action 1 pushes with +force_mag, 0 with -force_mag, which are the continuous
actions +1 and -1 of csp's cart-pole. Each episode records the f64 state after reset and after
every step (`env.unwrapped.state`; Python's float repr round-trips exactly), the reward and
the termination flag. Two action sources: `probe` (1 when sin(0.37 t) > 0, the open-loop probe
of csp_envs::check) and `balance` (a PD rule on the pole, so the episode runs long).
"""

import argparse
import json
import math
import os
import tempfile

import gymnasium as gym

EPISODES = [
    {"seed": 0, "policy": "probe"},
    {"seed": 1, "policy": "balance"},
    {"seed": 2, "policy": "balance"},
    {"seed": 3, "policy": "probe"},
]
MAX_STEPS = 200


def action(policy, t, state):
    if policy == "probe":
        return 1 if math.sin(0.37 * t) > 0 else 0
    x, x_dot, theta, theta_dot = state
    return 1 if theta + 0.5 * theta_dot + 0.05 * x + 0.1 * x_dot > 0 else 0


def record(ep):
    env = gym.make("CartPole-v1")
    env.reset(seed=ep["seed"])
    state = [float(v) for v in env.unwrapped.state]
    out = {**ep, "initial_state": state, "steps": []}
    for t in range(MAX_STEPS):
        a = action(ep["policy"], t, state)
        _, reward, terminated, truncated, _ = env.step(a)
        state = [float(v) for v in env.unwrapped.state]
        out["steps"].append(
            {
                "action": 1.0 if a == 1 else -1.0,
                "state": state,
                "reward": float(reward),
                "terminated": bool(terminated),
            }
        )
        if terminated or truncated:
            break
    env.close()
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help="fixture path (JSON), written atomically")
    args = p.parse_args()
    data = {
        "source": f"gymnasium {gym.__version__} CartPole-v1 (tools/gym_reference_cartpole.py)",
        "episodes": [record(ep) for ep in EPISODES],
    }
    d = os.path.dirname(os.path.abspath(args.out))
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".cartpole_gym.")
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=None, separators=(",", ":"))
        f.write("\n")
    os.chmod(tmp, 0o644)
    os.replace(tmp, args.out)
    for ep in data["episodes"]:
        print(f"seed {ep['seed']} {ep['policy']}: {len(ep['steps'])} steps")


if __name__ == "__main__":
    main()
