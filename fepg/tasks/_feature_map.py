"""What the features of a linear policy have: the protocol a user's own feature map meets."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["FeatureMap"]


@runtime_checkable
class FeatureMap(Protocol):
    """``φ(t, s)`` of a linear policy ``u = θᵀ φ(t, s)``, with the reference it tracks."""

    def __call__(self, t: ArrayLike, s: ArrayLike) -> NDArray[np.float64]:
        """t (K,), s (K, n) -> (K, d); or t float, s (n,) -> (d,).

        Parameters
        ----------
        t : float or array_like, shape (K,)
            Times, shared or one per state.
        s : array_like, shape (K, n) or (n,)
            States.

        Returns
        -------
        ndarray, shape (K, d) (or (d,) for a 1-d ``s``)
            The features φ(t, s).
        """
        ...

    def targets(self, t: ArrayLike) -> NDArray[np.float64]:
        """The reference s*(t).

        Parameters
        ----------
        t : array_like, shape (T,)
            Times.

        Returns
        -------
        ndarray, shape (T, n)
            The desired states.
        """
        ...

    def state_jacobian(self, t: ArrayLike = 0.0, s: ArrayLike | None = None) -> NDArray:
        """∂φ/∂s: (d, n), or (K, d, n) for times t (K,) and states s (K, n).

        The loops call ``state_jacobian()`` when the class attribute
        ``state_jacobian_varies`` is false or absent (a constant Jacobian), and
        ``state_jacobian(times, states)`` along a trajectory when it is true.

        Parameters
        ----------
        t : float or array_like, shape (K,)
            Times.
        s : array_like, shape (K, n), optional
            States (may be ignored by maps whose Jacobian is constant in s).

        Returns
        -------
        ndarray, shape (d, n) or (K, d, n)
        """
        ...
