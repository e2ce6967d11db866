"""Costs on the controls themselves: out of a valid range, and changing too fast (PGSD §IV-B).

The RC-car experiment of the PGSD paper penalises "any control outside a
specified valid range, and control that changes more than some amount between
two time steps (to minimize oscillations)". With ``relu(x) = max(x, 0)``, per
control component j and step t::

    c_range(u_t)  = Σ_j w_r,j [relu(u_tj − hi_j)² + relu(lo_j − u_tj)²]
    c_change(u_t) = Σ_j w_c,j relu(|u_tj − u_{t−1,j}| − δ_j)²
    c_t = c_range(u_t) + c_change(u_t)           (no change term without u_{t−1})

Both are C¹ (piecewise quadratic), zero inside the range / below the allowed
change δ. The control part of PGSD's gradient is exact because these terms
depend on u directly (no model needed):

    ∂/∂u_tj Σ_k c_k = 2 w_r,j [relu(u_tj − hi_j) − relu(lo_j − u_tj)]
                     + 2 w_c,j [h_j(Δ_t) − h_j(Δ_{t+1})],   h_j(Δ) = relu(|Δ_j| − δ_j) sign(Δ_j)

with ``Δ_t = u_t − u_{t−1}``: the change term couples u_t to its neighbours
(``h(Δ_{t+1})`` only when u_{t+1} is in the window). In the learning loops
(:func:`fepg.train.run_online`, through the task's ``control_cost``) half of this gradient is
added to ``∇_{u_t} J``, matching :func:`control_gradients`, which leaves out the
factor 2 of its quadratic terms.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["ControlCost"]


def _vector(value: Any, m: int | None, name: str, *, positive: bool = False) -> NDArray:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.ndim != 1 or (m is not None and arr.shape[0] not in (1, m)):
        want = f"({m},)" if m is not None else "(m,)"
        raise ValueError(f"{name} must be a float or have shape {want}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    if np.any(arr < 0) or (positive and np.any(arr <= 0)):
        raise ValueError(f"{name} must be {'> 0' if positive else '>= 0'}, got {value!r}")
    return arr


@dataclass(frozen=True, eq=False)  # array fields: compare by identity
class ControlCost:
    """Penalties on controls outside ``[lower, upper]`` and on changes larger than ``max_change``.

    Parameters
    ----------
    lower, upper : array_like, shape (m,)
        Valid range of each control (``lower < upper``).
    max_change : float or array_like, shape (m,)
        δ: allowed change per step (> 0).
    range_weight, change_weight : float or array_like, shape (m,)
        w_r, w_c (>= 0).

    Notes
    -----
    See the module docstring for the formulas. Methods take controls ``u`` of
    shape (T, m) and the control before them, ``previous`` (m,) (omitted: u_0
    has no change term).
    """

    lower: Any
    upper: Any
    max_change: Any
    range_weight: Any = 1.0
    change_weight: Any = 1.0

    def __post_init__(self) -> None:
        lo = np.atleast_1d(np.asarray(self.lower, dtype=float))
        hi = np.atleast_1d(np.asarray(self.upper, dtype=float))
        if lo.ndim != 1 or hi.shape != lo.shape:
            raise ValueError(
                f"lower and upper must have the same shape (m,), got {lo.shape} and {hi.shape}"
            )
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
            raise ValueError(f"need finite lower < upper, got {self.lower!r}, {self.upper!r}")
        m = lo.shape[0]
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        for name, pos in (("max_change", True), ("range_weight", False), ("change_weight", False)):
            arr = _vector(getattr(self, name), m, name, positive=pos)
            object.__setattr__(self, name, np.broadcast_to(arr, (m,)).copy())

    @classmethod
    def for_car(
        cls,
        params: Any,
        max_change: ArrayLike = (0.05, 0.02),
        range_weight: ArrayLike = 10.0,
        change_weight: ArrayLike = 10.0,
    ) -> ControlCost:
        """The car's control cost from ``CarParameters.throttle_range`` / ``steering_range``.

        Defaults: changes up to 0.05 throttle and 0.02 rad steering per step (2.5 /s
        and 1 rad/s at 50 Hz) are free; weights 10 (an excess of 0.01 costs 1e-3,
        about the PD controller's tracking cost per step).

        Parameters
        ----------
        params : CarParameters
            Anything with ``throttle_range`` and ``steering_range`` (lo, hi) pairs.
        max_change : float or array_like, shape (2,)
            δ for (throttle, steering) per step.
        range_weight, change_weight : float or array_like, shape (2,)
            w_r, w_c.

        Returns
        -------
        ControlCost
            With m = 2 controls (throttle, steering).
        """
        lo = (params.throttle_range[0], params.steering_range[0])
        hi = (params.throttle_range[1], params.steering_range[1])
        return cls(lo, hi, max_change, range_weight, change_weight)

    @property
    def n_controls(self) -> int:
        """m."""
        return self.lower.shape[0]

    def _inputs(self, u: ArrayLike, previous: ArrayLike | None) -> tuple[NDArray, NDArray]:
        ub = np.asarray(u, dtype=float)
        m = self.n_controls
        if ub.ndim != 2 or ub.shape[1] != m:
            raise ValueError(f"u must have shape (T, {m}), got shape {ub.shape}")
        if not np.all(np.isfinite(ub)):
            raise ValueError("u contains NaN or inf")
        if previous is None:
            full = ub
        else:
            prev = np.asarray(previous, dtype=float)
            if prev.shape != (m,):
                raise ValueError(f"previous must have shape ({m},), got shape {prev.shape}")
            if not np.all(np.isfinite(prev)):
                raise ValueError("previous contains NaN or inf")
            full = np.concatenate([prev[None], ub])
        return ub, np.diff(full, axis=0)  # Δ (T or T−1, m): Δ[i] ends at u[i + offset]

    def _excess(self, diff: NDArray) -> NDArray:
        """h(Δ) = relu(|Δ| − δ) sign(Δ)."""
        return np.maximum(np.abs(diff) - self.max_change, 0.0) * np.sign(diff)

    def values(self, u: ArrayLike, previous: ArrayLike | None = None) -> NDArray[np.float64]:
        """Per-step cost c_t (T,) of controls u (T, m) (u_0's change term needs ``previous``).

        Parameters
        ----------
        u : array_like, shape (T, m)
            Controls u_0 .. u_{T−1}, finite.
        previous : array_like, shape (m,), optional
            The control before u_0; without it u_0 has no change term.

        Returns
        -------
        ndarray, shape (T,)
            ``c_range(u_t) + c_change(u_t)`` per step.
        """
        ub, diff = self._inputs(u, previous)
        over = np.maximum(ub - self.upper, 0.0) ** 2 + np.maximum(self.lower - ub, 0.0) ** 2
        out = over @ self.range_weight
        change = self._excess(diff) ** 2 @ self.change_weight
        out[ub.shape[0] - change.shape[0] :] += change
        return out

    def gradient(self, u: ArrayLike, previous: ArrayLike | None = None) -> NDArray[np.float64]:
        """Exact ``∂/∂u_t Σ_k c_k`` (T, m) for controls u (T, m) (``previous`` held fixed).

        Parameters
        ----------
        u : array_like, shape (T, m)
            Controls u_0 .. u_{T−1}, finite.
        previous : array_like, shape (m,), optional
            The control before u_0 (a constant, not differentiated); without it
            u_0 has no change term.

        Returns
        -------
        ndarray, shape (T, m)
            The gradient of ``values(u, previous).sum()`` with respect to each u_t,
            factor 2 of the quadratic terms included.
        """
        ub, diff = self._inputs(u, previous)
        grad = (
            2
            * self.range_weight
            * (np.maximum(ub - self.upper, 0.0) - np.maximum(self.lower - ub, 0.0))
        )
        h = 2 * self.change_weight * self._excess(diff)  # (T or T−1, m)
        n = ub.shape[0]
        first = n - h.shape[0]  # index of the control that ends the first Δ
        grad[first:] += h  # Δ_t = u_t − u_{t−1}: +h on u_t
        if n > 1:  # and −h on u_{t−1} when u_{t−1} is in the window (not ``previous``)
            grad[: n - 1] -= h[h.shape[0] - (n - 1) :]
        return grad
