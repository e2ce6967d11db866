"""Ready-made learning problems: the free-energy paper's two movement-primitive tasks.

A task bundles a primitive (with its exploration noise), a time grid, a path
cost and the number of rollouts per update. :meth:`PrimitiveTask.rollouts` turns
θ and a seed into a :class:`Batch` (costs, Girsanov scores, ∇_θL) that any
estimator of :mod:`fepg.gradients` takes; :meth:`PrimitiveTask.noiseless_cost`
is the deterministic rollout's cost that line searches and learning curves use.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.gradients import girsanov_score
from fepg.primitives import LimitCycle, MovementPrimitive, PointAttractor
from fepg.sde import Paths, simulate


@dataclass(frozen=True)
class Batch:
    """K rollouts at one θ.

    Attributes
    ----------
    cost : ndarray, shape (K,)
    score : ndarray, shape (K, P)
        Girsanov score of each rollout (causal: truncated at ``until``).
    cost_grad : ndarray, shape (K, P)
        Explicit ∇_θL (the control cost).
    paths : Paths
    """

    cost: NDArray[np.float64]
    score: NDArray[np.float64]
    cost_grad: NDArray[np.float64]
    paths: Paths


@dataclass
class PrimitiveTask:
    """A movement primitive to train with rollouts.

    Parameters
    ----------
    primitive : MovementPrimitive
        Its ``exploration`` is the rollouts' parameter noise (must be set).
    t : ndarray, shape (N+1,)
        Time grid of every rollout.
    state_cost : callable
        ``state_cost(paths) -> (K,)``: the cost of the paths, without the control cost.
    control_weight : float
        Weight c of the control cost c · ½ θᵀθ · Δt summed over the N steps.
    n_rollouts : int
        Rollouts per update K.
    until : int, optional
        The cost depends on the path only up to this grid index: the score is
        truncated there (the causal estimator); None uses the whole path.
    metric : callable, optional
        ``metric(paths) -> (K,)`` a task-specific error for reports (e.g. the via
        point error); defaults to the state cost.
    name : str
    settings : dict
        The factory's arguments (recorded in checkpoints, so that a checkpoint
        is only resumed with the same task).
    """

    primitive: MovementPrimitive
    t: NDArray[np.float64]
    state_cost: Callable[[Paths], NDArray[np.float64]]
    control_weight: float = 0.0
    n_rollouts: int = 10
    until: int | None = None
    metric: Callable[[Paths], NDArray[np.float64]] | None = None
    name: str = "task"
    settings: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float)
        if self.primitive.exploration is None:
            raise ValueError(f"{self.name}: the primitive needs exploration noise to learn")
        if self.n_rollouts < 2:
            raise ValueError(f"n_rollouts must be >= 2, got {self.n_rollouts!r}")

    @property
    def n_params(self) -> int:
        """P, the number of parameters."""
        return self.primitive.n_params

    @property
    def horizon(self) -> float:
        """T = t_N − t_0."""
        return float(self.t[-1] - self.t[0])

    def control_cost(self, theta: NDArray[np.float64]) -> float:
        """c · ½ θᵀθ · T (½ θᵀθ Δt summed over the steps)."""
        return 0.5 * self.control_weight * float(theta @ theta) * self.horizon

    def _check_theta(self, theta: ArrayLike) -> NDArray[np.float64]:
        arr = np.asarray(theta, dtype=float)
        if arr.shape != (self.n_params,):
            raise ValueError(f"theta must have shape ({self.n_params},), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError("theta contains NaN or inf")
        return arr

    def fingerprint(self) -> dict:
        """What identifies this task in a checkpoint."""
        prim = self.primitive
        return {
            "name": self.name,
            "settings": {k: repr(v) for k, v in sorted(self.settings.items())},
            "primitive": type(prim).__name__,
            "n_basis": prim.n_basis,
            "n_dofs": prim.n_dofs,
            "tau": prim.tau,
            "goal": prim.goal.tolist(),
            "start": prim.start.tolist(),
            "grid": [float(self.t[0]), float(self.t[-1]), int(self.t.size)],
            "control_weight": self.control_weight,
            "n_rollouts": self.n_rollouts,
            "until": self.until,
        }

    def _state_cost(self, paths: Paths, k: int) -> NDArray[np.float64]:
        cost = np.asarray(self.state_cost(paths), dtype=float)
        if cost.shape != (k,):
            raise ValueError(f"{self.name}: state_cost must return shape ({k},), got {cost.shape}")
        if not np.all(np.isfinite(cost)):
            raise ValueError(f"{self.name}: state_cost returned NaN or inf")
        return cost

    def rollouts(self, theta: ArrayLike, seed, n_rollouts: int | None = None) -> Batch:
        """K noisy rollouts at θ with their costs, scores and ∇_θL."""
        theta = self._check_theta(theta)
        k = self.n_rollouts if n_rollouts is None else n_rollouts
        self.primitive.set_params(theta)
        paths = simulate(self.primitive, self.primitive.reset(), self.t, k, seed=seed)
        cost = self._state_cost(paths, k) + self.control_cost(theta)
        score = girsanov_score(self.primitive, paths, until=self.until)
        grad = np.broadcast_to(self.control_weight * self.horizon * theta, score.shape)
        return Batch(cost=cost, score=score, cost_grad=np.array(grad), paths=paths)

    def noiseless_paths(self, theta: ArrayLike) -> Paths:
        """One deterministic (Euler, exploration off) rollout at θ, as Paths with K = 1.

        Uses :meth:`MovementPrimitive.deterministic_states` (the same recursion as
        ``simulate`` without noise, up to round-off, with the phase cached).
        """
        theta = self._check_theta(theta)
        self.primitive.set_params(theta)
        x = self.primitive.deterministic_states(self.t)[None]
        return Paths(t=self.t, x=x, u=None, noise=None, grid=self.t, method="euler")

    def noiseless_cost(self, theta: ArrayLike) -> float:
        """Cost of the deterministic rollout at θ (state cost + control cost)."""
        theta = self._check_theta(theta)
        paths = self.noiseless_paths(theta)
        return float(self._state_cost(paths, 1)[0]) + self.control_cost(theta)

    def noiseless_metric(self, theta: ArrayLike) -> float:
        """The task metric of the deterministic rollout at θ."""
        paths = self.noiseless_paths(theta)
        if self.metric is None:
            return float(self._state_cost(paths, 1)[0])
        return float(np.asarray(self.metric(paths), dtype=float).ravel()[0])


def via_point_task(
    *,
    p_star: float = 0.2,
    t_star: float = 0.3,
    dt: float = 0.01,
    horizon: float = 1.0,
    n_basis: int = 10,
    via_weight: float = 1e4,
    control_weight: float = 1e-7,
    exploration: float = 50.0,
    n_rollouts: int = 10,
    causal: bool = True,
) -> PrimitiveTask:
    """Task (a) of the free-energy paper: a point attractor passes through p* at t*.

    L = w_via (y(t*) − p*)² + c · ½ θᵀθ Δt summed over the steps. The paper's t* is
    "time index 30"; with the default dt = 0.01 s that is t* = 0.3 s. Its weights
    (1 and 1) are not usable as printed: reaching 0.2 at 0.3 s from a movement
    0 → 1 needs θ of order 10³, so ½θᵀθ would dominate; the via term is weighted
    1e4 and the control term 1e-7 instead.

    Parameters
    ----------
    p_star, t_star : float
        Via point and its time (t* must be a grid time).
    dt, horizon : float
        Grid step and length.
    n_basis : int
        Kernels of the point attractor (start 0, goal 1, τ = horizon).
    via_weight, control_weight : float
        w_via and c.
    exploration : float
        Std σ of the parameter-space noise per unit time.
    n_rollouts : int
        K per update.
    causal : bool
        Truncate the score at t* (noise after t* cannot affect the cost).
    """
    t = np.arange(round(horizon / dt) + 1) * dt
    index = round(t_star / dt)
    if not np.isclose(t[index], t_star):
        raise ValueError(f"t_star={t_star} is not on the grid of step {dt}")
    primitive = PointAttractor(n_basis, tau=horizon, goal=1.0, start=0.0, exploration=exploration)
    y_index = primitive.y_index.start

    def via_error(paths: Paths) -> NDArray[np.float64]:
        return np.abs(paths.x[:, index, y_index] - p_star)

    def state_cost(paths: Paths) -> NDArray[np.float64]:
        return via_weight * via_error(paths) ** 2

    return PrimitiveTask(
        primitive,
        t,
        state_cost,
        control_weight,
        n_rollouts,
        until=index if causal else None,
        metric=via_error,
        name="via point",
        settings={"p_star": p_star, "t_star": t_star, "dt": dt, "horizon": horizon,
                  "n_basis": n_basis, "via_weight": via_weight, "exploration": exploration,
                  "causal": causal},
    )  # fmt: skip


def rhythmic_task(
    *,
    frequency: float = 1.0,
    periods: float = 2.0,
    steps_per_period: int = 100,
    n_basis: int = 20,
    exploration: float = 5.0,
    control_weight: float = 0.0,
    n_rollouts: int = 10,
) -> PrimitiveTask:
    """Task (b) of the free-energy paper: a limit cycle learns y(t) = cos(ωt).

    L = ∫ (y − cos ωt)² dt (trapezoid rule on the grid), ω = 2π · frequency; the
    limit cycle has τ = 1/ω, anchor 0, amplitude 1 and starts at y = 1.

    Parameters
    ----------
    frequency : float
        Hz of the target sinusoid.
    periods : float
        Horizon in periods.
    steps_per_period : int
        Grid resolution.
    n_basis : int
        von Mises kernels.
    exploration : float
        Std σ of the parameter-space noise per unit time.
    control_weight : float
        Weight of ½ θᵀθ Δt summed (0 as in the paper).
    n_rollouts : int
        K per update.
    """
    omega = 2 * np.pi * frequency
    n = round(periods * steps_per_period)
    t = np.linspace(0.0, periods / frequency, n + 1)
    primitive = LimitCycle(
        n_basis, tau=1.0 / omega, goal=0.0, start=1.0, amplitude=1.0, exploration=exploration
    )
    y_index = primitive.y_index.start
    target = np.cos(omega * t)
    last = t >= t[-1] - 1.0 / frequency

    def state_cost(paths: Paths) -> NDArray[np.float64]:
        err2 = (paths.x[:, :, y_index] - target) ** 2
        return np.trapezoid(err2, t, axis=1)

    def rms_last_period(paths: Paths) -> NDArray[np.float64]:
        err = paths.x[:, last, y_index] - target[last]
        return np.sqrt((err**2).mean(axis=1))

    return PrimitiveTask(
        primitive,
        t,
        state_cost,
        control_weight,
        n_rollouts,
        metric=rms_last_period,
        name="rhythmic",
        settings={"frequency": frequency, "periods": periods,
                  "steps_per_period": steps_per_period, "n_basis": n_basis,
                  "exploration": exploration},
    )  # fmt: skip
