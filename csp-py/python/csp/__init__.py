"""csp: contextual symbolic policies.

A policy exported by ``csp-export`` is one closed-form formula per action. This package parses
such a policy (text or JSON) and evaluates it with csp-runtime, the Rust runtime that
controllers link, so the actions are the runtime's to the bit::

    import csp, numpy as np
    policy = csp.Policy.load("examples/policies/cartpole/test-task-00.txt")
    policy.act(np.zeros(4))          # one state; a (N, 4) array gives (N, 1)

``csp.export(model, context)`` runs the exporter itself: a trained model and a task's context
(a context file, or a test task's index) in, that task's verified policy out.
``policy.to_sympy()`` gives the formulas as sympy expressions (``pip install "csp[sympy]"``),
and ``csp.make(family, task=...)`` the task families as Gymnasium environments
(``pip install "csp[gym]"``).
"""

from ._csp import FAMILIES, OPERATOR_CONSTANTS, ExportError, Policy, PolicyError, __version__, export

__all__ = ["Policy", "PolicyError", "export", "ExportError", "OPERATOR_CONSTANTS", "FAMILIES", "make", "make_vec", "tasks", "__version__"]


def __getattr__(name):
    # The environments need gymnasium, an optional dependency: imported on first use.
    if name in ("make", "make_vec", "tasks", "CspEnv", "CspVectorEnv"):
        from . import envs

        return getattr(envs, name)
    raise AttributeError(f"module 'csp' has no attribute {name!r}")
