#!/usr/bin/env python3
"""Record Gymnasium LunarLander (continuous) trajectories for csp-envs' parity test.

Run by hand (the Rust tests only read the fixture this writes):

    python3 -m venv /tmp/gymvenv && /tmp/gymvenv/bin/pip install gymnasium==1.4.0 box2d==2.3.10
    /tmp/gymvenv/bin/python tools/gym_reference_box2d.py \
        --out csp-envs/tests/fixtures/lunar_lander_gym.json

Each episode runs gym.make("LunarLander-v3", continuous=True, gravity=g) from reset(seed).
Gymnasium draws the terrain heights, the initial force and two dispersion numbers per step
from its PCG64 generator; this script replays the same draws on a twin generator (the same
seeding as gymnasium.utils.seeding.np_random) and records them, so the Rust environment can
be reset to the very terrain and force Gymnasium used (LunarLander::reset_to) and stepped with
the very dispersions (LunarLander::step_with_dispersion). At the end of each episode the twin's
state must equal the environment's, which proves no draw was missed.

Recorded per step: action, raw dispersion (U(-1, 1), before the 1/SCALE), the observation
(Gymnasium's float32), the reward, terminated, and both legs' poses (x, y, angle). Policies:
`heuristic` (Gymnasium's own lander controller: flies down, touches, sleeps) and `probe` (the
open-loop sin(0.37 t + 1.3 k) of csp_envs::check, which fires every engine).
"""

import argparse
import json
import math
import os
import tempfile

import numpy as np
import gymnasium as gym
from gymnasium.envs.box2d import lunar_lander as ll

EPISODES = [
    {"gravity": -10.0, "seed": 0, "policy": "heuristic"},
    {"gravity": -5.5, "seed": 1, "policy": "heuristic"},
    {"gravity": -11.5, "seed": 2, "policy": "probe"},
    {"gravity": -7.25, "seed": 3, "policy": "probe"},
]
MAX_STEPS = 400
CHUNKS = 11  # lunar_lander.py's terrain chunks (a local of its reset)
H = ll.VIEWPORT_H / ll.SCALE
W = ll.VIEWPORT_W / ll.SCALE


def f32(x):
    """Shortest decimal of the float32 value (Box2D's own precision)."""
    return float(repr(np.float32(x)).removeprefix("np.float32(").removesuffix(")"))


def record(ep):
    env = gym.make("LunarLander-v3", continuous=True, gravity=ep["gravity"])
    twin = np.random.default_rng(ep["seed"])
    obs, _ = env.reset(seed=ep["seed"])
    u = env.unwrapped
    heights = twin.uniform(0, H / 2, size=(CHUNKS + 1,))
    force = [float(twin.uniform(-ll.INITIAL_RANDOM, ll.INITIAL_RANDOM)) for _ in range(2)]
    reset_dispersion = [float(twin.uniform(-1.0, 1.0)) for _ in range(2)]
    check_terrain(u, heights)

    def legs():
        return [[f32(l.position[0]), f32(l.position[1]), f32(l.angle)] for l in u.legs]

    out = {
        **ep,
        "heights": [float(h) for h in heights],
        "force": force,
        "reset_dispersion": reset_dispersion,
        "reset_obs": [float(x) for x in obs],
        "reset_legs": legs(),
        "steps": [],
    }
    for t in range(MAX_STEPS):
        if ep["policy"] == "heuristic":
            a = ll.heuristic(u, obs)
        else:
            a = np.array([math.sin(0.37 * t + 1.3 * k) for k in range(2)])
        a = [float(x) for x in a]
        dispersion = [float(twin.uniform(-1.0, 1.0)) for _ in range(2)]
        obs, reward, terminated, truncated, _ = env.step(np.array(a))
        out["steps"].append(
            {
                "action": a,
                "dispersion": dispersion,
                "obs": [float(x) for x in obs],
                "reward": float(reward),
                "terminated": bool(terminated),
                "legs": legs(),
            }
        )
        if terminated or truncated:
            break
    assert twin.bit_generator.state == u.np_random.bit_generator.state, "missed a draw"
    env.close()
    return out


def check_terrain(u, heights):
    """The twin's heights give the terrain Gymnasium built (its sky polygons' lower edge)."""
    chunks = CHUNKS
    h = heights.copy()
    for i in range(chunks // 2 - 2, chunks // 2 + 3):
        h[i] = H / 4
    smooth = [0.33 * (h[i - 1] + h[i + 0] + h[i + 1]) for i in range(chunks)]
    for i, poly in enumerate(u.sky_polys):
        assert poly[0][1] == smooth[i] and poly[1][1] == smooth[i + 1], "terrain mismatch"


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help="fixture path (JSON), written atomically")
    args = p.parse_args()
    import Box2D

    data = {
        "source": (
            f"gymnasium {gym.__version__} LunarLander-v3 continuous, Box2D {Box2D.__version__} "
            "(tools/gym_reference_box2d.py)"
        ),
        "episodes": [record(ep) for ep in EPISODES],
    }
    d = os.path.dirname(os.path.abspath(args.out))
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".lunar_lander_gym.")
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=None, separators=(",", ":"))
        f.write("\n")
    os.chmod(tmp, 0o644)
    os.replace(tmp, args.out)
    for ep in data["episodes"]:
        last = ep["steps"][-1]
        print(
            f"g {ep['gravity']} seed {ep['seed']} {ep['policy']}: {len(ep['steps'])} steps, "
            f"terminated {last['terminated']}, last reward {last['reward']:.3f}"
        )


if __name__ == "__main__":
    main()
