"""A demonstration for fitting a movement primitive: checked, derivatives filled in."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde.checks import nonnegative

__all__ = ["demonstration"]


def demonstration(
    t: ArrayLike,
    y: ArrayLike,
    yd: ArrayLike | None,
    ydd: ArrayLike | None,
    n_dofs: int,
    regularization: float,
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Validate a demonstration; differentiate numerically where derivatives are missing.

    Returns t (T,), y, ẏ, ÿ of shape (T, D).
    """
    nonnegative(regularization, "regularization")
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or t.size < 3:
        raise ValueError(f"t must be a 1-d array of at least 3 times, got shape {t.shape}")
    if np.any(np.diff(t) <= 0) or not np.all(np.isfinite(t)):
        raise ValueError("t must be finite and strictly increasing")
    if y.ndim == 1:
        y = y[:, None]
    if y.ndim != 2 or y.shape[0] != t.size:
        raise ValueError(f"y must have shape (T,) or (T, D) with T={t.size}, got {y.shape}")

    def derivative(value, of, name):
        if value is None:
            return np.gradient(of, t, axis=0, edge_order=2)
        arr = np.asarray(value, dtype=float)
        if arr.ndim == 1 and y.shape[1] == 1:
            arr = arr[:, None]
        if arr.shape != y.shape:
            raise ValueError(f"{name} must have the shape of y {y.shape}, got {arr.shape}")
        return arr

    yd = derivative(yd, y, "yd")
    ydd = derivative(ydd, yd, "ydd")
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(yd)) and np.all(np.isfinite(ydd))):
        raise ValueError("the demonstration contains NaN or inf")
    if y.shape[1] != n_dofs:
        raise ValueError(f"y has {y.shape[1]} DOFs, the primitive has {n_dofs}")
    return t, y, yd, ydd
