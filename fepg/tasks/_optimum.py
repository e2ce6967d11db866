"""The exact optimum of a task whose noiseless cost is quadratic in θ.

A primitive task's noiseless trajectory is affine in θ (the transformation system is linear
given the phase), so with a state cost quadratic in the states (the via point, the rhythmic
tracking error) and the control cost ½ c T θᵀθ the noiseless cost is exactly

    J(θ) = J(0) + gᵀθ + ½ θᵀ H θ.

:func:`quadratic_optimum` identifies g and H from the costs of 1 + P + P(P+1)/2 parameter
vectors (one batch of :meth:`~fepg.tasks.PrimitiveTask.costs`), checks on random points that
the cost is this quadratic, and solves H θ* = −g. Where the cost is not quadratic (a coupling
term, a cost of your own that is not quadratic) it says so instead of returning a guess.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fepg.sde.checks import positive

__all__ = ["Optimum", "quadratic_optimum"]

_QUADRATIC_RTOL = 1e-7
"""Relative residual of the quadratic model on random points above which the cost is
not taken to be quadratic (round-off of a quadratic cost is ~1e-12 of its range here)."""


@dataclass(frozen=True)
class Optimum:
    """The attainable optimum of a task.

    Attributes
    ----------
    theta : ndarray, shape (P,)
        θ*, the minimiser of the noiseless cost.
    cost : float
        J* = J(θ*), the noiseless cost there.
    metric : float
        The task's noiseless metric at θ*.
    how : str
        How it was computed (for reports).
    """

    theta: NDArray[np.float64]
    cost: float
    metric: float
    how: str


def _design(p: int, scale: float) -> NDArray[np.float64]:
    """0, then scale·e_i, then scale·(e_i + e_j) for i <= j: shape (1 + P + P(P+1)/2, P)."""
    rows = [np.zeros(p)]
    eye = scale * np.eye(p)
    rows += list(eye)
    rows += [eye[i] + eye[j] for i in range(p) for j in range(i, p)]
    return np.array(rows)


def quadratic_optimum(
    costs: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    n_params: int,
    *,
    scale: float = 1.0,
    seed: int = 0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The quadratic J(θ) = c + gᵀθ + ½ θᵀHθ behind ``costs`` and its minimiser.

    Parameters
    ----------
    costs : callable
        ``costs(thetas (K, P)) -> (K,)``, deterministic: the noiseless cost of each row.
    n_params : int
        P.
    scale : float
        The size of the probing steps (the quadratic is exact at any scale; a scale of
        the order of θ*'s keeps the round-off of g and H small).
    seed : int
        For the random points of the check.

    Returns
    -------
    theta : ndarray, shape (P,)
        θ* = −H⁻¹ g.
    g : ndarray, shape (P,)
    H : ndarray, shape (P, P)

    Raises
    ------
    ValueError
        The cost is not quadratic in θ (the model misses random points by more than
        1e-7 of the cost's range), or H is not positive definite (no finite minimiser).
    """
    p, h = int(n_params), positive(scale, "scale")
    design = _design(p, h)
    values = np.asarray(costs(design), dtype=float)
    c, single = values[0], values[1 : p + 1]
    pairs = values[p + 1 :]
    hess = np.empty((p, p))
    k = 0
    for i in range(p):
        for j in range(i, p):
            if i == j:
                # J(2h e_i) = c + 2h g_i + 2h² H_ii, J(h e_i) = c + h g_i + ½h² H_ii
                hess[i, i] = (pairs[k] - 2 * single[i] + c) / h**2
            else:
                hess[i, j] = hess[j, i] = (pairs[k] - single[i] - single[j] + c) / h**2
            k += 1
    grad = (single - c) / h - 0.5 * h * np.diag(hess)

    def misfit(points: NDArray[np.float64]) -> float:
        """The quadratic model's largest miss on ``points``, relative to the cost's range."""
        got = np.asarray(costs(points), dtype=float)
        model = c + points @ grad + 0.5 * np.einsum("kp,pq,kq->k", points, hess, points)
        span = max(float(np.ptp(np.append(got, c))), np.finfo(float).tiny)
        out = float(np.abs(got - model).max()) / span
        return out if np.isfinite(out) else np.inf

    rng = np.random.default_rng(seed)
    residual = misfit(rng.normal(0.0, 2 * h, (6, p)))  # first: is it a quadratic at all?
    if residual <= _QUADRATIC_RTOL:
        lam = np.linalg.eigvalsh(hess)
        if lam.min() <= 1e-12 * max(abs(lam.max()), np.finfo(float).tiny):
            raise ValueError(
                f"the noiseless cost's Hessian is not positive definite (smallest eigenvalue "
                f"{lam.min():.3g}, largest {lam.max():.3g}): no finite minimiser"
            )
        theta = np.linalg.solve(hess, -grad)
        spread = max(float(np.abs(theta).max()), h)  # then around θ*, on its scale
        residual = misfit(np.vstack([theta, theta + rng.normal(0.0, spread, (4, p))]))
    if residual > _QUADRATIC_RTOL:
        raise ValueError(
            f"the noiseless cost is not quadratic in θ (a quadratic fit misses random points "
            f"by {residual:.2g} of the cost's range): no exact optimum"
        )
    return theta, grad, hess
