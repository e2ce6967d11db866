"""A demonstration for fitting a movement primitive: checked, derivatives filled in."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde.checks import nonnegative

__all__ = ["demonstration", "fit_forcing"]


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


def fit_forcing(
    prim,
    canonical: NDArray[np.float64],
    y: NDArray[np.float64],
    yd: NDArray[np.float64],
    ydd: NDArray[np.float64],
    regularization: float,
) -> None:
    """Ridge regression of θ on the forcing target f = τ²ÿ − α_z(β_z(g − y) − τẏ)."""
    prim.start_velocity = yd[0].copy()
    tau = prim._tau
    target = tau**2 * ydd - prim.alpha_z * (prim.beta_z * (prim._goal - y) - tau * yd)
    phi = prim.features(canonical)  # (T, B)
    scale = prim.forcing_scale()
    if np.any(scale == 0):
        raise ValueError(
            f"cannot fit: the forcing scale is 0 for DOF(s) {np.flatnonzero(scale == 0)} "
            "(goal == start with scaling='goal'); use scaling='none' or an amplitude"
        )
    gram = phi.T @ phi
    lam = regularization * max(np.trace(gram) / prim.n_basis, np.finfo(float).tiny)
    theta = np.linalg.solve(gram + lam * np.eye(prim.n_basis), phi.T @ target) / scale
    prim._theta = theta.T.copy()
