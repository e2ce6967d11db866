"""What the tasks that roll a model out on one time grid share: N and T of the grid, the check
of θ, and the noiseless cost and metric of θ from one deterministic rollout."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde.checks import parameters

__all__ = ["GridTask"]


class GridTask:
    """Base of :class:`PrimitiveTask` and :class:`SDETask`.

    A subclass has ``t`` (the grid, shape (N+1,)) and ``n_params``, and three hooks on a θ
    already checked: ``_noiseless_rollout(theta)`` (the deterministic rollout),
    ``_rollout_cost(rollout, theta)`` and ``_rollout_metric(rollout)`` (floats).
    """

    t: NDArray[np.float64]
    n_params: int

    @property
    def n_steps(self) -> int:
        """N, the time steps of one rollout (the grid has N + 1 points)."""
        return int(self.t.size - 1)

    @property
    def duration(self) -> float:
        """T = t_N − t_0 in seconds."""
        return float(self.t[-1] - self.t[0])

    def check_theta(self, theta: ArrayLike, name: str = "theta") -> NDArray[np.float64]:
        """θ as a new float array of shape (P,), checked finite.

        Parameters
        ----------
        theta : array_like, shape (P,)
            The parameters given.
        name : str
            The argument's name, for the error message.

        Returns
        -------
        ndarray, shape (P,)
            A copy of ``theta`` as floats.

        Raises
        ------
        ValueError
            If the shape is not (P,) or an entry is NaN or inf.
        """
        return parameters(theta, (self.n_params,), name)

    def _noiseless_rollout(self, theta: NDArray[np.float64]) -> Any:
        raise NotImplementedError

    def _rollout_cost(self, rollout: Any, theta: NDArray[np.float64]) -> float:
        raise NotImplementedError

    def _rollout_metric(self, rollout: Any) -> float:
        raise NotImplementedError

    def noiseless_cost(self, theta: ArrayLike) -> float:
        """The cost of the deterministic rollout at θ (state cost plus control cost).

        Parameters
        ----------
        theta : array_like, shape (P,)
            The parameters θ.

        Returns
        -------
        float
        """
        theta = self.check_theta(theta)
        return self._rollout_cost(self._noiseless_rollout(theta), theta)

    def noiseless_metric(self, theta: ArrayLike) -> float:
        """The task metric of the deterministic rollout at θ.

        Parameters
        ----------
        theta : array_like, shape (P,)
            The parameters θ.

        Returns
        -------
        float
        """
        return self._rollout_metric(self._noiseless_rollout(self.check_theta(theta)))

    def noiseless_summary(self, theta: ArrayLike) -> tuple[float, float]:
        """:meth:`noiseless_cost` and :meth:`noiseless_metric` of θ from one rollout.

        Parameters
        ----------
        theta : array_like, shape (P,)
            The parameters θ.

        Returns
        -------
        cost : float
        metric : float
        """
        theta = self.check_theta(theta)
        rollout = self._noiseless_rollout(theta)
        return self._rollout_cost(rollout, theta), self._rollout_metric(rollout)
