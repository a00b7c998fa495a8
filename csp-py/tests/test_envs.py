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


@pytest.mark.parametrize("mode", ["native", "sync"])
def test_vector_env_follows_gymnasiums_vector_api(mode):
    tasks = csp.tasks("cartpole-fl-ood", "train", seed=0)[:4]
    venv = csp.make_vec("cartpole-fl-ood", tasks, vectorization_mode=mode)
    obs, info = venv.reset(seed=0)
    assert obs.shape == (4, 4) and venv.observation_space.contains(obs)
    obs, rewards, terminated, truncated, info = venv.step(venv.action_space.sample())
    assert obs.shape == (4, 4) and rewards.shape == (4,)
    assert terminated.dtype == truncated.dtype == np.bool_
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    venv.close()


@pytest.mark.parametrize("family", csp.FAMILIES)
def test_the_native_vector_env_steps_like_gymnasiums_sync_one(family):
    # Random actions over more than one episode (every horizon is at most 1000 steps, and
    # random cart-poles fall within a few dozen), so autoresets happen on the way.
    tasks = csp.tasks(family, "train", seed=3)[:3]
    native = csp.make_vec(family, tasks)
    sync = csp.make_vec(family, tasks, vectorization_mode="sync")
    steps = 1100 if family == "lunarlander-params" else 230
    rng = np.random.default_rng(7)
    a, infos_a = native.reset(seed=11)
    b, infos_b = sync.reset(seed=11)
    assert np.array_equal(a, b)
    assert np.array_equal(infos_a["rust_seed"], infos_b["rust_seed"])
    resets = 0
    for _ in range(steps):
        act = rng.uniform(-1, 1, native.action_space.shape)
        a, ra, ta, ua, infos_a = native.step(act)
        b, rb, tb, ub, infos_b = sync.step(act)
        assert np.array_equal(a, b) and np.array_equal(ra, rb)
        assert np.array_equal(ta, tb) and np.array_equal(ua, ub)
        assert set(infos_a) == set(infos_b)
        if infos_a:
            resets += int(infos_a["_rust_seed"].sum())
            assert np.array_equal(infos_a["_rust_seed"], infos_b["_rust_seed"])
            mask = infos_a["_rust_seed"]
            assert np.array_equal(infos_a["rust_seed"][mask], infos_b["rust_seed"][mask])
    assert resets > 0
    native.close()
    sync.close()


def test_vector_env_errors():
    tasks = csp.tasks("cartpole-fl-ood", "train", seed=0)[:2]
    venv = csp.make_vec("cartpole-fl-ood", tasks)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="expected \\(2, 1\\)"):
        venv._env.step(np.zeros((3, 1)), np.zeros(2, bool), np.zeros(2, np.uint64))
    with pytest.raises(ValueError, match="one per environment"):
        venv._env.reset(np.zeros(5, np.uint64))
    with pytest.raises(ValueError, match="native, sync or async"):
        csp.make_vec("cartpole-fl-ood", tasks, vectorization_mode="threads")
    with pytest.raises(TypeError, match="render_mode"):
        csp.make_vec("cartpole-fl-ood", tasks, render_mode="rgb_array")
    with pytest.raises(ValueError, match="at least one task"):
        csp.make_vec("cartpole-fl-ood", [])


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
