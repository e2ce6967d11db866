"""The one result type of every learning loop in :mod:`fepg.train`."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ["STOP_REASONS", "DivergedError", "LearningResult"]

STOP_REASONS: tuple[str, ...] = ("budget", "method", "callback", "interrupted", "diverged")
"""Why a run ended: the first word of :attr:`LearningResult.stopped`."""


@dataclass(frozen=True)
class LearningResult:
    """What a learning run produced: θ, the learning curve and the per-update history.

    Attributes
    ----------
    thetas : ndarray, shape (U+1,) + theta_shape
        θ before the first update and after each (:attr:`n_updates` = U).
    costs : ndarray, shape (U,)
        A cost per update, in every loop: :func:`optimize` the noiseless cost of θ after
        it; a learner of :func:`run_online` the cost of the experience the update used
        (the step cost C_k of its step, the mean step cost of its episodes, a jump's
        failure).
    history : dict of str to ndarray
        One entry per update, each of shape (U, ...). Every loop records
        ``"rollouts"`` (rollouts used so far, every evaluation counted), ``"steps"``
        (system or SDE time steps simulated so far), ``"grad_norm"``, ``"step_size"``
        and ``"seconds"`` (wall time so far); loops add their own (documented there). A
        learner along one trajectory adds its per-step curves, ``"step_costs"`` (N,),
        ``"step_tracking"`` (N,) and (:class:`RecedingHorizon`) ``"step_thetas"``
        (N+1, ...): θ before each step and after the last.
    tracking : ndarray, shape (U,), optional
        The state part ``e_kᵀ Q e_k`` of the costs, for tracking tasks.
    states : ndarray, shape (N+1, n), optional
        The trajectory (the whole ongoing one, or the last episode's).
    controls : ndarray, shape (N, m), optional
        The controls applied along ``states``.
    stopped : str
        Why the run ended: ``"budget"`` (the rollouts or steps given were spent),
        ``"method: <reason>"`` (the method's own stop criterion), ``"callback"`` (the
        callback returned True), ``"interrupted"`` (KeyboardInterrupt; the checkpoint,
        if any, holds the last update) or ``"diverged: <what>"`` (the result of a
        :class:`DivergedError`).
    """

    thetas: NDArray[np.float64]
    costs: NDArray[np.float64]
    history: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    tracking: NDArray[np.float64] | None = None
    states: NDArray[np.float64] | None = None
    controls: NDArray[np.float64] | None = None
    stopped: str = "budget"

    @property
    def theta(self) -> NDArray[np.float64]:
        """The final θ."""
        return self.thetas[-1]

    @property
    def n_updates(self) -> int:
        """U, the number of updates made (one history entry each)."""
        return len(self.history.get("rollouts", ()))

    @property
    def rollouts(self) -> int:
        """Rollouts used in all (0 before the first update)."""
        r = self.history.get("rollouts")
        return int(r[-1]) if r is not None and len(r) else 0

    @property
    def steps(self) -> int:
        """Time steps simulated in all (system or SDE steps; 0 before the first update)."""
        s = self.history.get("steps")
        return int(s[-1]) if s is not None and len(s) else 0

    @property
    def seconds(self) -> float:
        """Wall time of the run (0 before the first update)."""
        s = self.history.get("seconds")
        return float(s[-1]) if s is not None and len(s) else 0.0


class DivergedError(FloatingPointError):
    """A learning run diverged (a rollout or the state became NaN or inf).

    Parameters
    ----------
    message : str
        Where it happened and what to change.
    result : LearningResult
        The run up to its last good update, with ``stopped = "diverged: ..."``.
    """

    def __init__(self, message: str, result: LearningResult) -> None:
        super().__init__(message)
        self.result = result


class Halt(Exception):  # noqa: N818 (a request, not an error)
    """Raised inside a learner when the loop asks it to stop (a callback returned True)."""


class History:
    """Per-update records of a loop, appended as it runs and frozen into arrays at the end."""

    def __init__(self, *names: str) -> None:
        self._lists: dict[str, list] = {name: [] for name in names}
        self._start = time.perf_counter()

    def append(self, **record: object) -> None:
        """One update's record; ``seconds`` (wall time so far) is added if not given."""
        record.setdefault("seconds", time.perf_counter() - self._start)
        for name, value in record.items():
            self._lists.setdefault(name, []).append(value)

    @property
    def n(self) -> int:
        """The number of records so far."""
        return len(self._lists["seconds"]) if "seconds" in self._lists else 0

    def restore(self, columns: dict[str, NDArray[np.float64]]) -> None:
        """Append a checkpoint's records (each column (U,), ``seconds`` among them) and
        continue the clock from the last record's wall time."""
        n = len(columns["seconds"])
        for i in range(n):
            self.append(**{name: float(values[i]) for name, values in columns.items()})
        self._start = time.perf_counter() - (float(columns["seconds"][-1]) if n else 0.0)

    def arrays(self) -> dict[str, NDArray[np.float64]]:
        """The records as arrays, one entry per update."""
        return {name: np.array(values, dtype=float) for name, values in self._lists.items()}
