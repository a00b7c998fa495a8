"""Type stubs of the native module (csp-runtime through PyO3)."""

from os import PathLike
from typing import Any, Dict, List, Optional, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str
OPERATOR_CONSTANTS: Dict[str, float]

class PolicyError(ValueError):
    """A policy that does not parse or is invalid."""

    line: Optional[int]
    column: Optional[int]
    path: Optional[str]

class ExportError(ValueError):
    """An export that could not be done (missing or unfitting file, failed verification)."""

def export(
    model: Optional[Union[str, "PathLike[str]"]],
    context: Union[int, str, "PathLike[str]"],
    *,
    digits: Optional[Union[int, str]] = None,
    seed: int = 0,
) -> "Policy":
    """One task's pruned, verified policy: csp-export's pipeline, as `csp-export --task`.

    ``model``: a run directory, checkpoint or ``model.safetensors`` (None: the one the context
    file names). ``context``: a context file (``csp-train collect-context``), or a test task's
    index (its context collected as ``csp-export --all-test-tasks`` does, seeded by ``seed``).
    ``digits``: ``"exact"`` (default), ``"auto"`` (fewest digits within 1e-7) or 1-17.
    """

class Policy:
    """A closed-form policy: one formula per action, evaluated by csp-runtime."""

    @staticmethod
    def from_text(text: str) -> "Policy": ...
    @staticmethod
    def from_json(json: str) -> "Policy": ...
    @staticmethod
    def load(path: Union[str, "PathLike[str]"]) -> "Policy": ...
    def act(self, obs: npt.ArrayLike) -> np.ndarray:
        """(obs_dim,) -> (action_dim,), (N, obs_dim) -> (N, action_dim); float32 stays float32."""
    def act_reference(self, obs: List[float]) -> List[float]: ...
    @property
    def obs_dim(self) -> int: ...
    @property
    def action_dim(self) -> int: ...
    @property
    def obs_names(self) -> List[str]: ...
    @property
    def obs_bounds(self) -> List[Tuple[float, float]]: ...
    @property
    def action_bounds(self) -> List[Tuple[float, float]]: ...
    @property
    def family(self) -> Optional[str]: ...
    @property
    def task(self) -> Dict[str, float]: ...
    @property
    def z(self) -> Optional[List[float]]: ...
    def formulas(self) -> List[str]: ...
    def to_sympy(self) -> List[Any]: ...
    def latex(self) -> List[str]: ...
    def to_text(self) -> str: ...
    def to_json(self) -> str: ...
    def _tree(self, index: int) -> Tuple[Any, ...]: ...
