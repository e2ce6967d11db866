"""Task (b) of the free-energy paper: a limit cycle learns a sinusoid."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fepg.primitives import LimitCycle
from fepg.sde import Paths
from fepg.sde.checks import count, positive

from ._primitive_task import PrimitiveTask

__all__ = ["rhythmic_task"]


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
        Duration of a rollout in periods.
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

    Returns
    -------
    PrimitiveTask
    """
    frequency, periods = positive(frequency, "frequency"), positive(periods, "periods")
    count(steps_per_period, "steps_per_period")
    omega = 2 * np.pi * frequency
    n = round(periods * steps_per_period)
    if n < 1:
        raise ValueError(
            f"periods * steps_per_period must give at least one step, got periods={periods!r} "
            f"and steps_per_period={steps_per_period!r}"
        )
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

    def step_cost(paths: Paths) -> NDArray[np.float64]:
        # the trapezoid rule step by step: step k is charged ½ (e_k² + e_{k+1}²) Δt_k
        err2 = (paths.x[:, :, y_index] - target) ** 2
        return 0.5 * (err2[:, :-1] + err2[:, 1:]) * np.diff(t)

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
        step_cost=step_cost,
        settings={"frequency": frequency, "periods": periods,
                  "steps_per_period": steps_per_period, "n_basis": n_basis,
                  "exploration": exploration},
    )  # fmt: skip
