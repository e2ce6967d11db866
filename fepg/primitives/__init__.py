"""Dynamic movement primitives as controlled SDEs, linear in their parameters.

A primitive *is* a :class:`fepg.sde.JumpDiffusion`: ``simulate(primitive, primitive.reset(), t, K)``
rolls it out step by step, and ``F``, ``G`` and ``noise_matrix`` expose the linear structure
``ds = F(s) dt + G(s)(θ dt + L dW)`` to the gradient estimators. Given the phase that
structure is a linear filter, so ``primitive.rollout(t, K, seed=...)`` gives the same Euler
paths (the same recorded noise, the states to round-off) without a loop over time steps
wherever it applies (``why_not_filter``); ``simulate`` remains the reference.
"""

from ._base import MovementPrimitive
from ._basis import gaussian_basis, gaussian_features, von_mises_basis, von_mises_features
from ._coupling import CouplingTerm, ObstacleAvoidance2D, VelocityLimit
from ._limit_cycle import LimitCycle
from ._point import ALPHA_ONE_PERCENT, PointAttractor

__all__ = [
    "ALPHA_ONE_PERCENT",
    "CouplingTerm",
    "LimitCycle",
    "MovementPrimitive",
    "ObstacleAvoidance2D",
    "PointAttractor",
    "VelocityLimit",
    "gaussian_basis",
    "gaussian_features",
    "von_mises_basis",
    "von_mises_features",
]
