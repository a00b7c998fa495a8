"""The sympy form of a policy: csp-runtime's regularized operators written out.

The constants come from csp-runtime (``OPERATOR_CONSTANTS``); the semantics are those of
``csp_runtime::ops``: ``mul`` clamps each factor to [-MUL_CLAMP, MUL_CLAMP], ``div`` is 0 below
DIV_MIN_DENOMINATOR, ``exp`` clamps its exponent to [EXP_MIN, EXP_MAX], ``log`` reads
max(x, LOG_MIN), ``cond(a, b, c)`` is sigmoid(a) b + (1 - sigmoid(a)) c. The action is
``low + (tanh(f) + 1) / 2 (high - low)``, or ``tanh(f)`` for bounds [-1, 1].
"""

import sympy as sp

from ._csp import OPERATOR_CONSTANTS as K


def _number(v):
    # 17 significant digits: the float's value, as sympy's default 15 would not be.
    return sp.Float(v, 17)


def _clip(x, lo, hi):
    return sp.Max(_number(lo), sp.Min(_number(hi), x))


def _call(name, args):
    if name == "mul":
        c = K["MUL_CLAMP"]
        return _clip(args[0], -c, c) * _clip(args[1], -c, c)
    if name == "div":
        a, b = args
        return sp.Piecewise((sp.Integer(0), b < _number(K["DIV_MIN_DENOMINATOR"])), (a / b, True))
    if name == "exp":
        return sp.exp(_clip(args[0], K["EXP_MIN"], K["EXP_MAX"]))
    if name == "log":
        return sp.log(sp.Max(args[0], _number(K["LOG_MIN"])))
    if name == "sin":
        return sp.sin(args[0])
    if name == "cos":
        return sp.cos(args[0])
    if name == "id":
        return args[0]
    if name == "cond":
        a, b, c = args
        s = 1 / (1 + sp.exp(-a))
        return s * b + (1 - s) * c
    raise ValueError(f"unknown operator {name!r}")


def _expr(node, symbols):
    kind = node[0]
    if kind == "const":
        return _number(node[1])
    if kind == "var":
        return symbols[node[1]]
    if kind == "linear":
        return _number(node[2]) + sp.Add(*[_number(w) * _expr(t, symbols) for w, t in node[1]])
    if kind == "call":
        return _call(node[1], [_expr(a, symbols) for a in node[2]])
    if kind == "product":
        return _expr(node[1], symbols) * _expr(node[2], symbols)
    if kind == "quotient":
        return _expr(node[1], symbols) / _expr(node[2], symbols)
    raise ValueError(f"unknown node {kind!r}")


def to_sympy(policy):
    """One sympy expression per action, over ``sympy.Symbol(name)`` for each observation."""
    symbols = [sp.Symbol(n) for n in policy.obs_names]
    out = []
    for i, (low, high) in enumerate(policy.action_bounds):
        t = sp.tanh(_expr(policy._tree(i), symbols))
        if (low, high) != (-1.0, 1.0):
            t = _number(low) + (t + 1) / 2 * (_number(high) - _number(low))
        out.append(t)
    return out


def latex(policy):
    """sympy's LaTeX of each action's expression."""
    return [sp.latex(e) for e in to_sympy(policy)]
