"""Batched one-step schemes; ``SCHEMES`` maps a method name to its class."""

from ._base import Scheme, StepInputs
from ._euler import Euler
from ._jump_adapted import JumpAdaptedEuler
from ._milstein import Milstein
from ._sri import SRI2

SCHEMES: dict[str, type[Scheme]] = {
    cls.name: cls for cls in (Euler, JumpAdaptedEuler, Milstein, SRI2)
}

__all__ = ["SCHEMES", "SRI2", "Euler", "JumpAdaptedEuler", "Milstein", "Scheme", "StepInputs"]
