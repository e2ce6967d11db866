"""Task (a) of the free-energy paper: a point attractor passes through a via point."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fepg.primitives import PointAttractor
from fepg.sde import Paths
from fepg.sde.checks import count, finite, flag, nonnegative, positive

from ._primitive_task import PrimitiveTask

__all__ = ["via_point_task"]


def via_point_task(
    *,
    p_star: float = 0.2,
    t_star: float = 0.3,
    dt: float = 0.01,
    duration: float = 1.0,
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
    dt : float
        Grid step (s).
    duration : float
        Length T of a rollout (s).
    n_basis : int
        Kernels of the point attractor (start 0, goal 1, τ = duration).
    via_weight, control_weight : float
        w_via and c.
    exploration : float
        Std σ of the parameter-space noise per unit time.
    n_rollouts : int
        K per update.
    causal : bool
        Truncate the score at t* (noise after t* cannot affect the cost).

    Returns
    -------
    PrimitiveTask
    """
    dt, duration = positive(dt, "dt"), positive(duration, "duration")
    p_star, t_star = finite(p_star, "p_star"), finite(t_star, "t_star")
    via_weight = positive(via_weight, "via_weight")
    nonnegative(control_weight, "control_weight")
    causal = flag(causal, "causal")
    count(n_basis, "n_basis")
    if duration < dt:
        raise ValueError(f"duration must be >= dt = {dt}, got {duration!r}")
    t = np.arange(round(duration / dt) + 1) * dt
    index = round(t_star / dt)
    if not (0 <= index < t.size and np.isclose(t[index], t_star)):
        raise ValueError(f"t_star={t_star} is not on the grid of step {dt}")
    primitive = PointAttractor(n_basis, tau=duration, goal=1.0, start=0.0, exploration=exploration)
    y_index = primitive.y_index.start

    def via_error(paths: Paths) -> NDArray[np.float64]:
        return np.abs(paths.x[:, index, y_index] - p_star)

    def state_cost(paths: Paths) -> NDArray[np.float64]:
        return via_weight * via_error(paths) ** 2

    def step_cost(paths: Paths) -> NDArray[np.float64]:
        # the via cost charged to the last step before t* (the control that reaches it)
        out = np.zeros((paths.x.shape[0], t.size - 1))
        if index > 0:
            out[:, index - 1] = state_cost(paths)
        return out

    return PrimitiveTask(
        primitive,
        t,
        state_cost,
        control_weight,
        n_rollouts,
        until=index if causal else None,
        metric=via_error,
        name="via point",
        step_cost=step_cost,
        settings={"p_star": p_star, "t_star": t_star, "dt": dt, "duration": duration,
                  "n_basis": n_basis, "via_weight": via_weight, "exploration": exploration,
                  "causal": causal},
    )  # fmt: skip
