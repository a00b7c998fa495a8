"""csp.export: the exporter from Python gives the policies csp-export ships, and clear errors."""

import json
import pathlib

import numpy as np
import pytest

import csp

ROOT = pathlib.Path(__file__).resolve().parents[2]
POLICIES = ROOT / "examples/policies/cartpole"
MODEL = ROOT / "examples/models/cartpole"


def states(policy, n=256, seed=0):
    rng = np.random.default_rng(seed)
    lo = np.array([max(lo, -5.0) for lo, _ in policy.obs_bounds])
    hi = np.array([min(hi, 5.0) for _, hi in policy.obs_bounds])
    return lo + rng.random((n, policy.obs_dim)) * (hi - lo)


def assert_same_policy(got, want):
    assert got.to_json() == want.to_json()
    x = states(want)
    assert np.array_equal(got.act(x), want.act(x))


@pytest.mark.parametrize("k", [0, 7])
def test_a_context_file_exports_the_shipped_policy(k):
    # The context names its model (relative to the context file), as for `csp-export --task`.
    got = csp.export(None, POLICIES / f"test-task-{k:02}.ctx.json")
    assert_same_policy(got, csp.Policy.load(POLICIES / f"test-task-{k:02}.json"))
    assert got.family == "cartpole-fl-ood"
    assert set(got.task) == {"force_mag", "length"}


def test_a_test_task_index_collects_the_context_the_shipped_files_hold():
    got = csp.export(MODEL, 3)
    assert_same_policy(got, csp.Policy.load(POLICIES / "test-task-03.json"))
    ctx = json.loads((POLICIES / "test-task-03.ctx.json").read_text())
    assert got.task == pytest.approx(ctx["task"], rel=0, abs=0)


def test_auto_digits_give_the_shipped_readable_formulas():
    got = csp.export(str(MODEL), POLICIES / "test-task-05.ctx.json", digits="auto")
    assert got.formulas() == csp.Policy.load(POLICIES / "test-task-05.txt").formulas()
    exact = csp.export(MODEL, POLICIES / "test-task-05.ctx.json")
    x = states(exact)
    # Rounded constants move the actions by at most the exporter's budget.
    assert np.max(np.abs(got.act(x) - exact.act(x))) < 1e-5
    # Three digits move them further than the tolerance allows: the rounded formula is what is
    # verified, so the export refuses.
    with pytest.raises(csp.ExportError, match="verification failed.*tolerance 1e-5"):
        csp.export(MODEL, POLICIES / "test-task-05.ctx.json", digits=3)


def test_errors_name_the_file_and_what_was_expected(tmp_path):
    with pytest.raises(csp.ExportError, match="no-such.ctx.json"):
        csp.export(MODEL, tmp_path / "no-such.ctx.json")
    ctx = json.loads((POLICIES / "test-task-00.ctx.json").read_text())
    ctx["family"] = "hopper-params"
    wrong = tmp_path / "hopper.ctx.json"
    wrong.write_text(json.dumps(ctx))
    with pytest.raises(csp.ExportError, match=r"hopper.ctx.json: transitions\[0\].obs: expected 11"):
        csp.export(MODEL, wrong)
    with pytest.raises(csp.ExportError, match="needs the model"):
        csp.export(None, 0)
    with pytest.raises(csp.ExportError, match="test task 99"):
        csp.export(MODEL, 99)
    with pytest.raises(csp.ExportError, match="no-model"):
        csp.export(tmp_path / "no-model", 0)
    with pytest.raises(ValueError, match="digits"):
        csp.export(MODEL, 0, digits="many")
    with pytest.raises(ValueError, match="1 to 17"):
        csp.export(MODEL, 0, digits=40)
    with pytest.raises(TypeError, match="context"):
        csp.export(MODEL, 1.5)
