r"""The ask/tell loop: any parameter-space method (:class:`AskTell`) on any cost task.

Each update asks the method for K parameter vectors, has the task evaluate one noisy
rollout per vector (``task.costs(thetas, seed)``, the seed the child ``i`` of
``root_seed(seed)`` for update i, as :func:`fepg.train.train`), and tells the method
the costs. The methods see only their own noisy rollouts; the monitoring cost of the
mean (``task.noiseless_cost(method.mean)``, a closed form or a noiseless rollout) does
not influence learning and is not counted.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde import SeedLike, root_seed
from fepg.sde.checks import count, flag

from ._ask_tell import AskTell
from ._result import History, LearningResult

__all__ = ["CostTask", "optimize"]

_FIXED = ("update", "rollouts", "steps", "cost", "mean_cost", "grad_norm", "step_size", "seconds")


@runtime_checkable
class CostTask(Protocol):
    """A task that returns the total cost of one noisy rollout per parameter vector,
    e.g. :class:`fepg.tasks.LinearQuadraticTask`; ``noiseless_cost(theta)`` is optional."""

    def costs(self, thetas: ArrayLike, seed: Any) -> NDArray[np.float64]:
        """One rollout per row of ``thetas``, each with its own noise.

        Parameters
        ----------
        thetas : array_like, shape (K, P)
            One parameter vector per rollout.
        seed : int, Generator, SeedSequence or None
            The noise of the rollouts.

        Returns
        -------
        ndarray, shape (K,)
            The total cost of each rollout.
        """
        ...


def optimize(
    method: AskTell,
    task: CostTask,
    *,
    max_rollouts: int,
    seed: SeedLike = None,
    monitor: bool = True,
) -> LearningResult:
    """Run a parameter-space method on a task until the rollout budget is spent.

    Parameters
    ----------
    method : AskTell
        :class:`CEM`, :class:`PIBB`, :class:`EpisodicREPS`, :class:`CMAES`,
        :class:`ParameterGradient` (its own ``seed`` draws the samples).
    task : CostTask
        ``task.costs(thetas (K, P), seed) -> (K,)``; ``task.noiseless_cost(theta)`` and
        ``task.n_steps`` (time steps per rollout) are used when present.
    max_rollouts : int
        >= 0; stop before an update would exceed this many rollouts.
    seed : int, Generator, SeedSequence or None
        The task's noise: update i uses the child ``i`` of ``root_seed(seed)``.
    monitor : bool
        Record ``task.noiseless_cost(method.mean)`` after each update (not counted).

    Returns
    -------
    LearningResult
        ``thetas`` (U+1, P): the method's mean before the first update and after each;
        ``costs`` (U,): the noiseless cost of the mean after each update (NaN without
        ``monitor`` or ``task.noiseless_cost``). ``history`` holds ``"update"``,
        ``"rollouts"``, ``"steps"`` (rollouts × ``task.n_steps``, 0 when unknown),
        ``"cost"`` (= ``costs``), ``"mean_cost"`` (the batch mean of the costs told),
        ``"grad_norm"`` and ``"step_size"`` (NaN unless the method reports them),
        ``"seconds"`` and every other diagnostic the method's ``tell`` returns.
    """
    if not isinstance(method, AskTell):
        raise TypeError(
            f"method must have ask(), tell(thetas, costs), mean and n_rollouts (e.g. "
            f"fepg.train.CEM), got {type(method).__name__}"
        )
    if not callable(getattr(task, "costs", None)):
        raise TypeError(
            f"task must have costs(thetas, seed) (e.g. fepg.tasks.linear_quadratic_task()), "
            f"got {type(task).__name__}"
        )
    budget = count(max_rollouts, "max_rollouts", minimum=0)
    monitor = flag(monitor, "monitor")
    noiseless = getattr(task, "noiseless_cost", None) if monitor else None
    steps_per_rollout = int(getattr(task, "n_steps", 0))
    root = root_seed(seed)
    history = History(*_FIXED)
    thetas = [method.mean]
    keys: tuple[str, ...] | None = None
    used, update = 0, 0
    while used + method.n_rollouts <= budget:
        asked = np.asarray(method.ask(), dtype=float)
        seq = np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, update))
        costs = np.asarray(task.costs(asked, seq), dtype=float)
        if costs.shape != (asked.shape[0],) or not np.all(np.isfinite(costs)):
            raise ValueError(
                f"task.costs returned shape {costs.shape}"
                f"{' holding NaN or inf' if costs.shape == (asked.shape[0],) else ''}; "
                f"expected ({asked.shape[0]},) finite costs"
            )
        info = dict(method.tell(asked, costs) or {})
        if keys is None:
            keys = tuple(sorted(info))
        elif tuple(sorted(info)) != keys:
            raise ValueError(f"method.tell returned the keys {sorted(info)}, before {list(keys)}")
        used += asked.shape[0]
        mean = method.mean
        record = {
            "update": update,
            "rollouts": used,
            "steps": used * steps_per_rollout,
            "cost": float(noiseless(mean)) if noiseless is not None else np.nan,
            "mean_cost": float(costs.mean()),
            "grad_norm": np.nan,
            "step_size": np.nan,
        }
        record.update({k: float(v) for k, v in info.items()})
        history.append(**record)
        thetas.append(mean)
        update += 1
    arrays = history.arrays()
    return LearningResult(np.array(thetas), arrays["cost"], arrays)
