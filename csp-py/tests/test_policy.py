"""csp.Policy: parsing, the runtime's actions from Python, the sympy form, errors."""

import json
import math
import pathlib

import numpy as np
import pytest

import csp

ROOT = pathlib.Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / "examples/policies/cartpole").glob("test-task-*.txt"))

# Every operator, exact products and quotients, and scaled action bounds.
EVERY_OPERATOR = """version: 1
obs x0: pos in [-2, 2]
obs x1: vel in [-3, 3]
obs x2: angle in [-0.5, 0.5]
action a0: in [-2, 0.5]
action a1: in [-1, 1]
a0 = tanh(0.8*mul(x0, 30*x1) - 0.3*div(x1, x2) + exp(4*x0) - log(x2 + 0.2) + cond(x0, x1, -x2))
a1 = tanh(sin(1.5*x0) * cos(x1) / (2 + x2*x2) - 0.25)
"""


def box_states(policy, n, seed=0):
    """States uniform in the observation box (unbounded sides read as [-5, 5])."""
    rng = np.random.default_rng(seed)
    lo = np.array([max(lo, -5.0) for lo, _ in policy.obs_bounds])
    hi = np.array([min(hi, 5.0) for _, hi in policy.obs_bounds])
    return lo + rng.random((n, policy.obs_dim)) * (hi - lo)


def test_shipped_policies_load_in_both_formats_with_their_metadata():
    assert len(SHIPPED) == 10
    for path in SHIPPED:
        text = csp.Policy.load(path)
        js = csp.Policy.load(path.with_suffix(".json"))
        assert text.family == js.family == "cartpole-fl-ood"
        assert (text.obs_dim, text.action_dim) == (4, 1)
        assert text.obs_names == ["x", "x_dot", "theta", "theta_dot"]
        assert text.obs_bounds[0] == (-4.8, 4.8) and text.obs_bounds[1] == (-math.inf, math.inf)
        assert set(text.task) == {"force_mag", "length"} and text.task == js.task
        assert text.formulas()[0].startswith("tanh(")
        # The text file rounds constants to 9 significant digits, the JSON keeps every bit.
        states = box_states(text, 200)
        assert np.max(np.abs(text.act(states) - js.act(states))) < 1e-6
        assert csp.Policy.from_text(text.to_text()).to_text() == text.to_text()
        assert json.loads(js.to_json())["family"] == "cartpole-fl-ood"


@pytest.mark.parametrize("source", [EVERY_OPERATOR] + [p.read_text() for p in SHIPPED[:3]])
def test_actions_are_the_runtimes_bits(source):
    policy = csp.Policy.from_text(source)
    states = box_states(policy, 500, seed=1)
    batch = policy.act(states)
    assert batch.shape == (500, policy.action_dim) and batch.dtype == np.float64
    for row, obs in zip(batch, states):
        single = policy.act(obs)
        assert single.shape == (policy.action_dim,)
        # The batch, one state at a time and the tree evaluator: the same bits.
        assert single.tobytes() == row.tobytes()
        assert np.array(policy.act_reference(list(obs))).tobytes() == row.tobytes()
    for j, (lo, hi) in enumerate(policy.action_bounds):
        assert np.all((batch[:, j] >= lo) & (batch[:, j] <= hi))


def test_float32_input_is_evaluated_in_float32():
    policy = csp.Policy.from_text(EVERY_OPERATOR)
    states = box_states(policy, 64, seed=2).astype(np.float32)
    out = policy.act(states)
    assert out.dtype == np.float32
    for row, obs in zip(out, states):
        assert policy.act(obs).tobytes() == row.tobytes()
    wide = np.abs(out - policy.act(states.astype(np.float64)))
    assert wide.max() < 1e-4
    # Lists and integer arrays are read as float64.
    assert policy.act([0, 0, 0]).dtype == np.float64
    assert np.array_equal(policy.act(np.zeros(3, dtype=np.int32)), policy.act(np.zeros(3)))
    # Non-contiguous input is copied, not misread.
    strided = box_states(policy, 20, seed=3)[::2]
    assert np.array_equal(policy.act(strided), policy.act(np.ascontiguousarray(strided)))


def test_constants_beyond_float32_refuse_float32_only():
    policy = csp.Policy.from_text("version: 1\nobs x0\na0 = tanh(sin(1e39*x0))\n")
    assert policy.act(np.array([0.3])).dtype == np.float64
    with pytest.raises(ValueError, match="float32"):
        policy.act(np.array([0.3], dtype=np.float32))


@pytest.mark.parametrize("source", [EVERY_OPERATOR] + [p.read_text() for p in SHIPPED])
def test_sympy_form_agrees_within_1e_12_on_the_observation_box(source):
    sympy = pytest.importorskip("sympy")
    policy = csp.Policy.from_text(source)
    exprs = policy.to_sympy()
    symbols = [sympy.Symbol(n) for n in policy.obs_names]
    states = box_states(policy, 400, seed=4)
    want = policy.act(states)
    for j, e in enumerate(exprs):
        assert e.free_symbols <= set(symbols)
        f = sympy.lambdify(symbols, e, modules="numpy")
        got = np.broadcast_to(f(*states.T), (len(states),))
        assert np.max(np.abs(got - want[:, j])) <= 1e-12, policy.formulas()[j]
    assert all(isinstance(s, str) and s for s in policy.latex())


def test_errors_are_exceptions_with_their_position():
    with pytest.raises(csp.PolicyError) as e:
        csp.Policy.from_text("version: 1\nobs x0\na0 = tanh(x0 +* 2)\n")
    assert (e.value.line, e.value.column) == (3, 15)
    assert str(e.value).startswith("line 3, column 15: ")
    assert isinstance(e.value, ValueError)
    with pytest.raises(csp.PolicyError) as e:
        csp.Policy.from_json('{"version": 1,\n "actions": [}')
    assert (e.value.line, e.value.column) == (2, 14)
    with pytest.raises(csp.PolicyError) as e:
        csp.Policy.from_json('{"version": 1, "observations": [{}], "actions": [{"var": 3}]}')
    assert e.value.line is None and e.value.path == "actions[0].var"
    with pytest.raises(OSError, match="no-such-file"):
        csp.Policy.load("no-such-file.txt")
    policy = csp.Policy.load(SHIPPED[0])
    with pytest.raises(ValueError, match=r"expected \(4,\) or \(N, 4\)"):
        policy.act(np.zeros(3))
    with pytest.raises(ValueError):
        policy.act(np.zeros((2, 2, 4)))


def test_load_names_the_file_in_errors(tmp_path):
    bad = tmp_path / "bad.txt"
    bad.write_text("version: 1\nobs x0\na0 = tanh(x0 +)\n")
    with pytest.raises(csp.PolicyError) as e:
        csp.Policy.load(bad)
    assert str(e.value).startswith(f"{bad}: line 3, column 15")
    assert (e.value.line, e.value.column) == (3, 15)


def test_operator_constants_are_the_runtimes():
    assert csp.OPERATOR_CONSTANTS == {
        "MUL_CLAMP": 100.0,
        "DIV_MIN_DENOMINATOR": 0.01,
        "EXP_MIN": -10.0,
        "EXP_MAX": 4.0,
        "LOG_MIN": 0.001,
    }
