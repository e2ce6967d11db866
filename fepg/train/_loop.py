"""``train``: the gradient methods' short form of :func:`fepg.train.optimize`."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Executor
from os import PathLike
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fepg.gradients import GradientEstimate
from fepg.sde import SeedLike

from ._gradient_descent import GradientDescent
from ._optimize import Callback, optimize
from ._result import LearningResult

__all__ = ["train"]


def train(
    estimator: Callable[..., GradientEstimate],
    task: Any,
    theta0: ArrayLike,
    *,
    max_rollouts: int,
    n_rollouts: int | None = None,
    step: Any = None,
    seed: SeedLike = None,
    callback: Callback | None = None,
    checkpoint: str | PathLike | None = None,
    progress: bool | None = None,
    executor: Executor | None = None,
    monitor: bool = True,
) -> LearningResult:
    """``optimize(GradientDescent(estimator, theta0, n_rollouts=K, step=step), task, ...)``.

    Parameters
    ----------
    estimator : callable
        ``estimator(cost, score, cost_grad) -> GradientEstimate`` (e.g.
        ``FreeEnergy(rho=...)``, ``LikelihoodRatio()``).
    task : object
        A task that answers :class:`fepg.tasks.NoisyRollouts` (and
        :class:`~fepg.tasks.NoiselessCosts` for a line search), e.g.
        :func:`fepg.tasks.via_point_task`.
    theta0 : array_like, shape (P,)
        The start.
    max_rollouts : int
        The budget: every rollout counted, a line search's evaluations among them.
    n_rollouts : int, optional
        K noisy rollouts per update; the task's ``n_rollouts`` by default.
    step : FixedStep or LineSearch, optional
        Default ``LineSearch()``.
    seed : int, Generator, SeedSequence or None
        As :func:`optimize`.
    callback : callable, optional
        As :func:`optimize`.
    checkpoint : path, optional
        As :func:`optimize`.
    progress : bool or None
        As :func:`optimize`.
    executor : concurrent.futures.Executor, optional
        As :func:`optimize`.
    monitor : bool
        As :func:`optimize`.

    Returns
    -------
    LearningResult
        As :func:`optimize`, with the estimator's ``"objective"``, ``"grad_norm"``,
        ``"ess"`` and ``"step_size"`` per update.
    """
    k = getattr(task, "n_rollouts", None) if n_rollouts is None else n_rollouts
    if k is None:
        raise ValueError(f"n_rollouts: the {type(task).__name__} task has no default K; give one")
    n_params = getattr(task, "n_params", None)
    if isinstance(n_params, int) and np.shape(theta0) != (n_params,):
        raise ValueError(
            f"theta0 must have shape ({n_params},) (P of the task), got shape {np.shape(theta0)}"
        )
    method = GradientDescent(estimator, theta0, n_rollouts=k, step=step)
    return optimize(method, task, max_rollouts=max_rollouts, seed=seed, callback=callback,
                    checkpoint=checkpoint, progress=progress, executor=executor,
                    monitor=monitor)  # fmt: skip
