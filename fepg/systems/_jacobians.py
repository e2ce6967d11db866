"""Multi-step Jacobians ∂s_{t'}/∂u_t from one-step Jacobians.

For ``s_{k+1} = T(s_k, u_k)`` with ``A_k = ∂s_{k+1}/∂s_k`` and
``B_k = ∂s_{k+1}/∂u_k``, the chain rule gives, for t < t' <= t + H::

    ∂s_{t'}/∂u_t = A_{t'−1} A_{t'−2} ⋯ A_{t+1} B_t

These are the model-dependent terms of the policy gradient that PGSD replaces
by a sign matrix S (PGSD paper, eq. (1)); the exact ones validate S and give
the true gradient. Products are built by the recursion
``P_{t,h} = A_{t+h} P_{t,h−1}``, ``P_{t,0} = B_t``, one batched ``matmul``
over all t per horizon step.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde.checks import count, finite_array

__all__ = ["multi_step_jacobians"]


def multi_step_jacobians(
    A: ArrayLike, B: ArrayLike, horizon: int, *, fill: float = np.nan
) -> NDArray[np.float64]:
    """All products ``∂s_{t+h+1}/∂u_t = A_{t+h} ⋯ A_{t+1} B_t`` for h = 0 .. H−1.

    Parameters
    ----------
    A : array_like, shape (..., T, n, n)
        One-step state Jacobians ``∂s_{k+1}/∂s_k`` along a trajectory (leading
        batch dimensions, e.g. paths, are allowed). For the closed-loop
        sensitivity of a linear policy ``u = K_k s`` pass ``A_k + B_k K_k``.
    B : array_like, shape (..., T, n, m)
        One-step control Jacobians ``∂s_{k+1}/∂u_k``.
    horizon : int
        H >= 1.
    fill : float
        Value of the entries whose target time ``t + h + 1`` lies beyond the
        trajectory's last state s_T (NaN by default, so they cannot be used by
        accident).

    Returns
    -------
    ndarray, shape (..., T, H, n, m)
        ``P[..., t, h] = ∂s_{t+h+1}/∂u_t``; defined for ``t + h + 1 <= T``.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.tile(2 * np.eye(1), (4, 1, 1)); B = np.ones((4, 1, 1))
    >>> multi_step_jacobians(A, B, 2)[0, :, 0, 0]
    array([1., 2.])
    """
    a = finite_array(A, "A")
    b = finite_array(B, "B")
    if a.ndim < 3 or a.shape[-1] != a.shape[-2]:
        raise ValueError(f"A must have shape (..., T, n, n), got shape {a.shape}")
    if b.ndim != a.ndim or b.shape[:-1] != a.shape[:-1]:
        raise ValueError(
            f"B must have shape (..., T, n, m) = {(*a.shape[:-1], 'm')} to match A of shape "
            f"{a.shape}, got shape {b.shape}"
        )
    horizon = count(horizon, "horizon")
    n_steps = a.shape[-3]
    out = np.full((*b.shape[:-2], horizon, *b.shape[-2:]), fill, dtype=float)
    out[..., 0, :, :] = b
    for h in range(1, min(horizon, n_steps)):
        # P[t, h] = A[t + h] @ P[t, h - 1] for t = 0 .. T - 1 - h
        np.matmul(
            a[..., h:, :, :],
            out[..., : n_steps - h, h - 1, :, :],
            out=out[..., : n_steps - h, h, :, :],
        )
    return out
