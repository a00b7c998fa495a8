"""csp.make: the six task families as Gymnasium environments."""

import json

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

import csp  # noqa: E402


@pytest.mark.parametrize("family", csp.FAMILIES)
def test_every_family_passes_gymnasiums_env_checker(family):
    for split in ("train", "test"):
        tasks = csp.tasks(family, split=split, seed=0)
        assert tasks and all(isinstance(t, dict) for t in tasks)
    env = csp.make(family, task=csp.tasks(family, "test", seed=0)[0], render_mode="rgb_array")
    assert env.spec.id == f"csp/{family}-v0"
    check_env(env.unwrapped, skip_render_check=False)
    obs, info = env.reset(seed=3)
    assert obs.shape == env.observation_space.shape and obs.dtype == np.float64
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[1] == 600 and frame.std() > 0, "a drawn scene, not a blank image"


@pytest.mark.parametrize("family", csp.FAMILIES)
def test_a_rollout_equals_the_rust_environments_step_for_step(family):
    task = csp.tasks(family, "train", seed=1)[2]
    env = csp.make(family, task=task)
    rng = np.random.default_rng(0)
    actions = rng.uniform(env.action_space.low, env.action_space.high, (60, env.action_space.shape[0]))
    obs, info = env.reset(seed=5)
    assert env.reset(seed=5)[1] == info, "reset(seed=) is reproducible"
    want_obs, want_rewards = csp._csp.rollout(family, json.dumps(task), info["rust_seed"], actions)
    got = [obs]
    rewards = []
    for a in actions:
        obs, r, terminated, truncated, _ = env.step(a)
        got.append(obs)
        rewards.append(r)
        if terminated or truncated:
            break
    assert np.array(got).tobytes() == want_obs.tobytes()
    assert rewards == want_rewards


def test_tasks_are_seeded_and_split():
    assert csp.tasks("cartpole-fl-ood", "train", seed=0) == csp.tasks("cartpole-fl-ood", "train", seed=0)
    assert csp.tasks("cartpole-fl-ood", "train", seed=0) != csp.tasks("cartpole-fl-ood", "train", seed=1)
    test = csp.tasks("cartpole-fl-ood", "test", seed=0)
    assert all(not (7.5 <= t["force_mag"] <= 12.5) for t in test), "test tasks are out of distribution"
    with pytest.raises(ValueError, match="split"):
        csp.tasks("cartpole-fl-ood", "valid")
    with pytest.raises(ValueError, match="unknown family"):
        csp.make("pendulum")


def test_vector_env_follows_gymnasiums_vector_api():
    tasks = csp.tasks("cartpole-fl-ood", "train", seed=0)[:4]
    venv = csp.make_vec("cartpole-fl-ood", tasks)
    obs, info = venv.reset(seed=0)
    assert obs.shape == (4, 4)
    obs, rewards, terminated, truncated, info = venv.step(venv.action_space.sample())
    assert obs.shape == (4, 4) and rewards.shape == (4,)
    venv.close()


def test_a_shipped_policy_balances_its_task_through_gymnasium():
    import pathlib

    root = pathlib.Path(__file__).resolve().parents[2]
    policy = csp.Policy.load(root / "examples/policies/cartpole/test-task-00.json")
    env = csp.make("cartpole-fl-ood", task=policy.task)
    obs, _ = env.reset(seed=0)
    total, done = 0.0, False
    while not done:
        obs, r, terminated, truncated, _ = env.step(policy.act(obs))
        total += r
        done = terminated or truncated
    assert total == 200.0
