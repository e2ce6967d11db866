"""What the learning loops accept, as typed protocols (structural: no base class needed)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Estimator", "FeatureMap", "RolloutTask", "StepRule", "System"]


@runtime_checkable
class System(Protocol):
    """A discrete-time controlled system, e.g. :class:`fepg.systems.TwoLinkArm`."""

    dt: float
    n_states: int
    n_controls: int
    n_noise: int

    def step(
        self, t: ArrayLike, s: ArrayLike, u: ArrayLike, xi: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """``s_{k+1}`` from t, s (K, n), u (K, m), ξ (K, n_noise)."""
        ...

    def jacobians(
        self, states: ArrayLike, controls: ArrayLike, xi: ArrayLike | None = None, t0: float = 0.0
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """One-step Jacobians A (T, n, n) and B (T, n, m) along a trajectory."""
        ...


@runtime_checkable
class FeatureMap(Protocol):
    """``φ(t, s)`` of a linear policy ``u = θᵀ φ(t, s)``, with the reference it tracks."""

    def __call__(self, t: ArrayLike, s: ArrayLike) -> NDArray[np.float64]:
        """t (K,), s (K, n) -> (K, d); or t float, s (n,) -> (d,)."""
        ...

    def targets(self, t: ArrayLike) -> NDArray[np.float64]:
        """The reference s*(t): t (T,) -> (T, n)."""
        ...

    def state_jacobian(self, t: ArrayLike = 0.0, s: ArrayLike | None = None) -> NDArray:
        """∂φ/∂s: (d, n), or (K, d, n) for times t (K,) and states s (K, n)."""
        ...


@runtime_checkable
class RolloutTask(Protocol):
    """A task trained from batches of noisy rollouts, e.g. :class:`fepg.tasks.PrimitiveTask`."""

    n_rollouts: int
    n_params: int

    def rollouts(self, theta: ArrayLike, seed: Any, n_rollouts: int | None = None) -> Any:
        """K rollouts at θ: a :class:`fepg.tasks.Batch` (cost, score, cost_grad, paths)."""
        ...

    def noiseless_cost(self, theta: ArrayLike) -> float:
        """Cost of the deterministic rollout at θ."""
        ...

    def noiseless_metric(self, theta: ArrayLike) -> float:
        """The task's error measure of the deterministic rollout at θ."""
        ...

    def check_theta(self, theta: ArrayLike, name: str = "theta") -> NDArray[np.float64]:
        """θ (P,) checked."""
        ...

    def fingerprint(self) -> dict:
        """What identifies the task in a checkpoint."""
        ...


Estimator = Callable[..., Any]
"""``estimator(cost (K,), score (K, P), cost_grad (K, P)) -> GradientEstimate``."""


@runtime_checkable
class StepRule(Protocol):
    """Turns a gradient into a new θ: :class:`FixedStep`, :class:`LineSearch`."""

    uses_noiseless_cost: bool

    def init(self) -> dict[str, float]:
        """The rule's state before the first update (a flat dict of floats)."""
        ...

    def update(
        self,
        state: dict[str, float],
        theta: NDArray[np.float64],
        gradient: NDArray[np.float64],
        cost_at_theta: float,
        evaluate: Callable[[NDArray[np.float64]], float],
    ) -> tuple[NDArray[np.float64], dict[str, float], float, float | None]:
        """New θ, new state, the step taken and the cost at the new θ (None: unknown)."""
        ...
