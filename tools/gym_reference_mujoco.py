#!/usr/bin/env python3
"""Reference trajectories of csp-envs' four MuJoCo families, recorded with Gymnasium.

Run by hand (the Rust tests only read the JSON files this writes; they never need Python):

    python3 -m venv /tmp/mjvenv
    /tmp/mjvenv/bin/pip install "gymnasium[mujoco]==1.4.0" mujoco==3.17.0
    /tmp/mjvenv/bin/python tools/gym_reference_mujoco.py            # writes the fixtures
    /tmp/mjvenv/bin/python tools/gym_reference_mujoco.py --check    # only the model check

What it does, per family:

1. Model check: compiles csp-envs/models/<file>.xml and Gymnasium's own asset of the same robot
   and compares every array and size of the two mjModels. Only fields that cannot touch the
   physics may differ (cameras, lights, materials, textures, names, arena size, user numbers),
   plus the timestep where the spec changes it (Hopper, Walker2d: 0.004). Anything else fails.
2. Trajectories: builds Gymnasium's v5 environment class with `xml_file=` our model file and the
   spec's frame_skip, sets the task's parameters on `env.unwrapped.model` exactly as
   rand_param_envs does (per-element multipliers on body_mass, body_inertia, dof_damping,
   geom_friction) followed by `mujoco.mj_setConst`, resets with a seed, then steps fixed
   pseudo-random actions in [-1, 1] for 100 steps (on through a termination: the physics goes
   on, which puts falls and ground contacts into the record) and records per step the full qpos/qvel, the spec's
   observation and reward (computed here from the same Gymnasium env, with Gymnasium's own
   expressions where the spec agrees with them) and Gymnasium's own reward.

   Where the spec and Gymnasium v5 differ, the spec wins and this script says so by assertion:
   - Hopper, Walker2d, InvertedDoublePendulum: v5 drops the alive bonus on the terminating step;
     the spec (rand_param_envs, Gym v2/v4) keeps it. The recorded `gym_reward` equals the spec's
     reward on every other step.
   - InvertedDoublePendulum: v5 observes qfrc_constraint[:1] (9 numbers); the spec all three (11).
   - HalfCheetah: the spec appends the torso's body-frame position (xpos) to v5's 17 numbers and
     rewards -|v_x - v_goal| - 0.05 |a|^2 (PEARL's HalfCheetahVelEnv).

Floats are written as Python's repr strings (shortest round trip), so a Rust `str::parse::<f64>`
gets the exact same bits back.
"""

import argparse
import json
import os
import sys
import tempfile

import gymnasium
import mujoco
import numpy as np
from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv
from gymnasium.envs.mujoco.hopper_v5 import HopperEnv
from gymnasium.envs.mujoco.inverted_double_pendulum_v5 import InvertedDoublePendulumEnv
from gymnasium.envs.mujoco.walker2d_v5 import Walker2dEnv

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MODELS = os.path.join(ROOT, "csp-envs", "models")
GYM_ASSETS = os.path.join(os.path.dirname(gymnasium.__file__), "envs", "mujoco", "assets")

# Fields allowed to differ between our model file and Gymnasium's: none of them enters mj_step.
NON_PHYSICS_PREFIXES = ("cam_", "light_", "mat_", "tex_", "name_", "numeric_")
NON_PHYSICS_FIELDS = {
    "names_map", "nnames", "nnames_map", "nbuffer", "signature", "ncam", "nlight", "nmat",
    "ntex", "ntexdata", "narena", "geom_matid", "geom_user", "nuser_geom", "nnumeric",
    "nnumericdata",
}

FAMILIES = {
    "hopper-params": dict(
        cls=HopperEnv, xml="hopper.xml", gym_xml="hopper.xml", frame_skip=4,
        timestep_changed=True, params=True, fixture="mujoco_hopper.json",
    ),
    "walker2d-params": dict(
        cls=Walker2dEnv, xml="walker2d.xml", gym_xml="walker2d.xml", frame_skip=4,
        timestep_changed=True, params=True, fixture="mujoco_walker2d.json",
    ),
    "invdoublependulum-params": dict(
        cls=InvertedDoublePendulumEnv, xml="inverted_double_pendulum.xml",
        gym_xml="inverted_double_pendulum.xml", frame_skip=5, timestep_changed=False,
        params=True, fixture="mujoco_inverted_double_pendulum.json",
    ),
    "cheetah-vel-ood": dict(
        cls=HalfCheetahEnv, xml="half_cheetah.xml", gym_xml="half_cheetah.xml", frame_skip=5,
        timestep_changed=False, params=False, fixture="mujoco_half_cheetah.json",
    ),
}


def f(x):
    return repr(float(x))


def fl(a):
    return [f(x) for x in np.asarray(a).ravel()]


def check_model(name, cfg):
    ours = mujoco.MjModel.from_xml_path(os.path.join(MODELS, cfg["xml"]))
    theirs = mujoco.MjModel.from_xml_path(os.path.join(GYM_ASSETS, cfg["gym_xml"]))
    bad = []
    for field in dir(ours):
        if field.startswith("_"):
            continue
        try:
            a, b = getattr(ours, field), getattr(theirs, field)
        except Exception:
            continue
        if callable(a):
            continue
        if isinstance(a, np.ndarray):
            same = a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
        elif isinstance(a, (int, float)):
            same = a == b
        else:
            continue
        allowed = field in NON_PHYSICS_FIELDS or field.startswith(NON_PHYSICS_PREFIXES)
        if not same and not allowed:
            bad.append(field)
    for field in dir(ours.opt):
        if field.startswith("_") or callable(getattr(ours.opt, field)):
            continue
        a, b = getattr(ours.opt, field), getattr(theirs.opt, field)
        same = np.array_equal(a, b) if isinstance(a, np.ndarray) else a == b
        if field == "timestep" and cfg["timestep_changed"]:
            if a != 0.004:
                bad.append("opt.timestep (spec: 0.004)")
            continue
        if not same:
            bad.append("opt." + field)
    if bad:
        sys.exit(f"{name}: {cfg['xml']} differs from Gymnasium's {cfg['gym_xml']} in {bad}")
    print(f"{name}: {cfg['xml']} compiles to Gymnasium's {cfg['gym_xml']} (physics fields)")


def make_env(cfg):
    env = cfg["cls"](xml_file=os.path.join(MODELS, cfg["xml"]), frame_skip=cfg["frame_skip"])
    return env, env.unwrapped


def multipliers(model, rng, nominal):
    """rand_param_envs' per-element multipliers (all ones for the nominal task)."""
    def draw(base, shape):
        if nominal:
            return np.ones(shape)
        return np.array(base) ** rng.uniform(-3.0, 3.0, size=shape)

    return {
        "body_mass": draw(1.5, model.body_mass.shape),
        "body_inertia": draw(1.5, model.body_inertia.shape),
        "dof_damping": draw(1.3, model.dof_damping.shape),
        "geom_friction": draw(1.5, model.geom_friction.shape),
    }


def apply_params(u, base, mult):
    m = u.model
    m.body_mass[:] = base["body_mass"] * mult["body_mass"]
    m.body_inertia[:] = base["body_inertia"] * mult["body_inertia"]
    m.dof_damping[:] = base["dof_damping"] * mult["dof_damping"]
    m.geom_friction[:] = base["geom_friction"] * mult["geom_friction"]
    mujoco.mj_setConst(m, u.data)


def spec_obs(name, u):
    d = u.data
    if name in ("hopper-params", "walker2d-params"):
        return np.concatenate((d.qpos.flat[1:], np.clip(d.qvel.flat, -10, 10)))
    if name == "invdoublependulum-params":
        return np.concatenate(
            [
                d.qpos[:1],
                np.sin(d.qpos[1:]),
                np.cos(d.qpos[1:]),
                np.clip(d.qvel, -10, 10),
                np.clip(d.qfrc_constraint, -10, 10),
            ]
        )
    return np.concatenate((d.qpos.flat[1:], d.qvel.flat, u.get_body_com("torso").flat))


def spec_reward(name, u, info, action, goal_vel):
    if name in ("hopper-params", "walker2d-params"):
        # Gymnasium's own expression with the alive bonus on every step.
        forward = 1.0 * info["x_velocity"]
        return (forward + 1.0) - 1e-3 * np.sum(np.square(action))
    if name == "invdoublependulum-params":
        x, _, y = u.data.site_xpos[0]
        v1, v2 = u.data.qvel[1:3]
        dist_penalty = 0.01 * x**2 + (y - 2) ** 2
        vel_penalty = 1e-3 * v1**2 + 5e-3 * v2**2
        return 10.0 - dist_penalty - vel_penalty
    forward = -1.0 * abs(info["x_velocity"] - goal_vel)
    return forward - 0.5 * 1e-1 * np.sum(np.square(action))


def record_episode(name, cfg, task_kind, task_rng, action_rng, reset_seed, goal_vel, max_steps):
    env, u = make_env(cfg)
    task = {}
    if cfg["params"]:
        base = {
            "body_mass": u.model.body_mass.copy(),
            "body_inertia": u.model.body_inertia.copy(),
            "dof_damping": u.model.dof_damping.copy(),
            "geom_friction": u.model.geom_friction.copy(),
        }
        mult = multipliers(u.model, task_rng, nominal=task_kind == "nominal")
        apply_params(u, base, mult)
        task = {
            "body_mass": fl(mult["body_mass"]),
            "body_inertia": [fl(r) for r in mult["body_inertia"]],
            "dof_damping": fl(mult["dof_damping"]),
            "geom_friction": [fl(r) for r in mult["geom_friction"]],
        }
    else:
        task = {"goal_vel": f(goal_vel)}
    gym_obs0, _ = env.reset(seed=reset_seed)
    obs0 = spec_obs(name, u)
    assert np.array_equal(gym_obs0, obs0[: len(gym_obs0)]), name
    episode = {
        "task_kind": task_kind,
        "task": task,
        "reset_seed": reset_seed,
        "qpos": fl(u.data.qpos),
        "qvel": fl(u.data.qvel),
        "obs": fl(obs0),
        "steps": [],
    }
    nu = u.model.nu
    for _ in range(max_steps):
        action = action_rng.uniform(-1.0, 1.0, size=nu)  # float64, inside the ctrl range
        gym_obs, gym_reward, terminated, truncated, info = env.step(action)
        obs = spec_obs(name, u)
        assert np.array_equal(gym_obs, obs[: len(gym_obs)]), name
        reward = spec_reward(name, u, info, action, goal_vel)
        if cfg["params"] and not terminated:
            assert reward == gym_reward, (name, reward, gym_reward)
        episode["steps"].append(
            {
                "action": fl(action),
                "qpos": fl(u.data.qpos),
                "qvel": fl(u.data.qvel),
                "obs": fl(obs),
                "reward": f(reward),
                "gym_reward": f(gym_reward),
                "terminated": bool(terminated),
            }
        )
    env.close()
    return episode


def record(name, cfg, out_dir):
    rng = np.random.default_rng(20240501)
    episodes = []
    if cfg["params"]:
        plan = [("nominal", 0), ("random", 1), ("random", 2)]
        for kind, seed in plan:
            episodes.append(
                record_episode(name, cfg, kind, rng, rng, reset_seed=seed, goal_vel=None,
                               max_steps=100)
            )
    else:
        for seed, goal in [(0, 0.0), (1, 1.3), (2, 2.7)]:
            episodes.append(
                record_episode(name, cfg, "goal", rng, rng, reset_seed=seed, goal_vel=goal,
                               max_steps=100)
            )
    doc = {
        "about": "reference trajectories recorded by tools/gym_reference_mujoco.py; "
                 "floats are repr strings (exact)",
        "family": name,
        "gymnasium": gymnasium.__version__,
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "model_file": "csp-envs/models/" + cfg["xml"],
        "frame_skip": cfg["frame_skip"],
        "episodes": episodes,
    }
    path = os.path.join(out_dir, cfg["fixture"])
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(doc, fh, separators=(",", ":"))
        fh.write("\n")
    os.replace(tmp, path)
    lengths = [len(e["steps"]) for e in episodes]
    print(f"{name}: wrote {os.path.relpath(path, ROOT)} (episode lengths {lengths})")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "csp-envs", "tests", "fixtures"),
                    type=os.path.abspath,
                    help="fixture directory (default: csp-envs/tests/fixtures)")
    ap.add_argument("--check", action="store_true", help="only compare the model files")
    args = ap.parse_args()
    if mujoco.__version__ != "3.17.0" or gymnasium.__version__ != "1.4.0":
        sys.exit(f"need mujoco 3.17.0 and gymnasium 1.4.0, found {mujoco.__version__} and "
                 f"{gymnasium.__version__}")
    os.makedirs(args.out, exist_ok=True)
    # MuJoCo appends its warnings (Gymnasium's half_cheetah.xml uses the deprecated
    # settotalmass) to MUJOCO_LOG.TXT in the working directory: keep that out of the repo.
    os.chdir(tempfile.mkdtemp(prefix="gym_reference_mujoco-"))
    for name, cfg in FAMILIES.items():
        check_model(name, cfg)
        if not args.check:
            record(name, cfg, args.out)


if __name__ == "__main__":
    main()
