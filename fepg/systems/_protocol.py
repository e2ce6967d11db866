"""What a discrete-time system of fepg has: the protocol a user's own system meets."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["System"]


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
        """``s_{k+1}`` from t, s (K, n), u (K, m), ξ (K, n_noise).

        Parameters
        ----------
        t : float or array_like, shape (K,)
            Time of the step (used by time-varying systems only).
        s : array_like, shape (K, n) or (n,)
            States.
        u : array_like, shape (K, m) or (m,)
            Controls, one row per state.
        xi : array_like, shape (K, n_noise), optional
            Standard normal step noise; zero when omitted.

        Returns
        -------
        ndarray, shape (K, n) (or (n,) for a 1-d ``s``)
            The next states.
        """
        ...

    def jacobians(
        self, states: ArrayLike, controls: ArrayLike, xi: ArrayLike | None = None, t0: float = 0.0
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """One-step Jacobians A (T, n, n) and B (T, n, m) along a trajectory.

        Parameters
        ----------
        states : array_like, shape (T, n)
            ``s_0 .. s_{T-1}`` (a rollout without its final state).
        controls : array_like, shape (T, m)
            ``u_0 .. u_{T-1}``.
        xi : array_like, shape (T, n_noise), optional
            The noise of each step; zero when omitted.
        t0 : float
            Time of step 0 (step k at ``t0 + k dt``); the loops pass it positionally.

        Returns
        -------
        A : ndarray, shape (T, n, n)
            ``∂s_{k+1}/∂s_k``.
        B : ndarray, shape (T, n, m)
            ``∂s_{k+1}/∂u_k``.
        """
        ...
