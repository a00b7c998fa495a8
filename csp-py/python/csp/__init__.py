"""csp: contextual symbolic policies.

A policy exported by ``csp-export`` is one closed-form formula per action. This package parses
such a policy (text or JSON) and evaluates it with csp-runtime, the Rust runtime that
controllers link, so the actions are the runtime's to the bit::

    import csp, numpy as np
    policy = csp.Policy.load("examples/policies/cartpole/test-task-00.txt")
    policy.act(np.zeros(4))          # one state; a (N, 4) array gives (N, 1)

``policy.to_sympy()`` gives the formulas as sympy expressions (``pip install "csp[sympy]"``).
"""

from ._csp import OPERATOR_CONSTANTS, Policy, PolicyError, __version__

__all__ = ["Policy", "PolicyError", "OPERATOR_CONSTANTS", "__version__"]
