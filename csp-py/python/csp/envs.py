"""The six task families as Gymnasium environments (``pip install "csp[gym]"``), registered as
``csp/<family>-v0`` (``gymnasium.make("csp/cartpole-fl-ood-v0", task={...})`` once ``csp.envs``
is imported).

Each environment is csp-envs' Rust implementation (cart-pole and lunar lander in Rust, the
MuJoCo families through MuJoCo itself), stepped through a thin ``gymnasium.Env``: float64
observations and actions, the family's bounds as ``Box`` spaces, a task given as a dict of
parameters (from ``csp.tasks``), ``render()`` to an RGB array.
"""

import json

import gymnasium as gym
import numpy as np

from . import _csp


def tasks(family, split="train", seed=0):
    """The family's seeded task set: a list of parameter dicts (``split`` "train" or "test")."""
    return [json.loads(t) for t in _csp.tasks(family, split, seed)]


class CspEnv(gym.Env):
    """One task family's environment on one task (a dict of parameters; None: the default)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, family, task=None, render_mode=None, render_width=600):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: only 'rgb_array' is supported")
        self.family = family
        self.task = None if task is None else dict(task)
        self._env = _csp.Env(family, None if task is None else json.dumps(task))
        spec = self._env.spec()
        self.obs_names = spec["obs_names"]
        self.horizon = spec["horizon"]
        self.observation_space = gym.spaces.Box(
            np.array(spec["obs_low"]), np.array(spec["obs_high"]), dtype=np.float64
        )
        self.action_space = gym.spaces.Box(
            np.array(spec["action_low"]), np.array(spec["action_high"]), dtype=np.float64
        )
        self.render_mode = render_mode
        self.render_width = render_width

    def set_task(self, task):
        """Switches to another task; it takes effect at the next ``reset``."""
        self._env.set_task(json.dumps(task))
        self.task = dict(task)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        # The Rust environment draws its start state from a 64-bit seed; this one comes from
        # Gymnasium's generator, so reset(seed=s) is reproducible.
        start = int(self.np_random.integers(0, 2**63))
        return self._env.reset(start), {"rust_seed": start}

    def step(self, action):
        action = np.ascontiguousarray(action, dtype=np.float64).reshape(-1)
        obs, reward, terminated, truncated = self._env.step(action)
        return obs, float(reward), bool(terminated), bool(truncated), {}

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self._env.render(self.render_width)


def env_id(family):
    """The Gymnasium id each family is registered under: ``csp/<family>-v0``."""
    return f"csp/{family}-v0"


for _family in _csp.FAMILIES:
    if env_id(_family) not in gym.registry:
        # No TimeLimit: each environment truncates itself at its family's horizon.
        gym.register(env_id(_family), entry_point=CspEnv, kwargs={"family": _family})


def make(family, task=None, render_mode=None, **kwargs):
    """``gymnasium.make("csp/<family>-v0", task=task, render_mode=render_mode)``: the family's
    environment on ``task`` (a dict of parameters, e.g. from ``tasks``; None: the default),
    with Gymnasium's usual wrappers."""
    if family not in _csp.FAMILIES:
        raise ValueError(f"unknown family {family!r}: one of {', '.join(_csp.FAMILIES)}")
    return gym.make(env_id(family), task=task, render_mode=render_mode, **kwargs)


class CspVectorEnv(gym.vector.VectorEnv):
    """One environment per task of one family, stepped together in Rust: one call per step for
    all of them. Follows Gymnasium's vector API with next-step autoreset (an environment that
    ended is reset by the following ``step``, whose action for it is ignored), and is seeded
    like ``SyncVectorEnv`` over ``csp.make``: ``reset(seed=s)`` gives environment ``i`` the
    generator of seed ``s + i``, each reset draws its Rust start seed from it, so both give the
    same observations, rewards and flags, step for step."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, family, task_list):
        task_list = [dict(t) for t in task_list]
        if not task_list:
            raise ValueError("task_list: at least one task is needed")
        self.family = family
        self.tasks = task_list
        self.num_envs = len(task_list)
        self._env = _csp.VecEnv(family, [json.dumps(t) for t in task_list])
        spec = self._env.spec()
        self.single_observation_space = gym.spaces.Box(
            np.array(spec["obs_low"]), np.array(spec["obs_high"]), dtype=np.float64
        )
        self.single_action_space = gym.spaces.Box(
            np.array(spec["action_low"]), np.array(spec["action_high"]), dtype=np.float64
        )
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self._action_dim = spec["action_dim"]
        self._generators = [gym.utils.seeding.np_random()[0] for _ in range(self.num_envs)]
        self._autoreset = np.zeros(self.num_envs, dtype=bool)

    def _start_seeds(self, which):
        """Rust start seeds for the environments in ``which``, drawn from their generators
        (0 for the others, which do not use one)."""
        seeds = np.zeros(self.num_envs, dtype=np.uint64)
        for i in np.flatnonzero(which):
            seeds[i] = self._generators[i].integers(0, 2**63)
        return seeds

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed: {len(seeds)} seeds for {self.num_envs} environments")
        self._generators = [gym.utils.seeding.np_random(s)[0] for s in seeds]
        everyone = np.ones(self.num_envs, dtype=bool)
        start = self._start_seeds(everyone)
        obs = self._env.reset(start)
        self._autoreset[:] = False
        return obs, {"rust_seed": start, "_rust_seed": everyone}

    def step(self, actions):
        actions = np.ascontiguousarray(actions, dtype=np.float64).reshape(self.num_envs, self._action_dim)
        resetting = self._autoreset.copy()
        start = self._start_seeds(resetting)
        obs, rewards, terminated, truncated = self._env.step(actions, resetting, start)
        self._autoreset = terminated | truncated
        infos = {"rust_seed": start, "_rust_seed": resetting} if resetting.any() else {}
        return obs, rewards, terminated, truncated, infos


def make_vec(family, task_list, vectorization_mode="native", **kwargs):
    """One environment per task, as a Gymnasium vector environment: ``CspVectorEnv`` (stepped
    in Rust, the default), or Gymnasium's ``SyncVectorEnv`` / ``AsyncVectorEnv`` over
    ``csp.make`` for ``vectorization_mode="sync"`` / ``"async"`` (which take ``make``'s
    keyword arguments, ``render_mode`` among them)."""
    if family not in _csp.FAMILIES:
        raise ValueError(f"unknown family {family!r}: one of {', '.join(_csp.FAMILIES)}")
    if vectorization_mode == "native":
        if kwargs:
            raise TypeError(f"the native vector environment takes no options ({', '.join(kwargs)})")
        return CspVectorEnv(family, task_list)
    fns = [lambda t=t: make(family, task=t, **kwargs) for t in task_list]
    if vectorization_mode == "async":
        return gym.vector.AsyncVectorEnv(fns)
    if vectorization_mode == "sync":
        return gym.vector.SyncVectorEnv(fns)
    raise ValueError(f"vectorization_mode {vectorization_mode!r}: native, sync or async")
