"""The transformation system as a linear filter: whole batches of Euler rollouts at once.

Given the phase (deterministic, independent of θ and of the transformation system),
the explicit Euler step of one DOF's transformation system,

    z_{k+1} = z_k + h_k (α_z β_z (g − y_k) − α_z z_k + f_k) + n_k,     h_k = Δt_k / τ,
    y_{k+1} = y_k + h_k z_k,

is the linear recursion s_{k+1} = M_k s_k + e₁ w_k of s = (z, y) with

    M_k = [[1 − h_k α_z, −h_k α_z β_z], [h_k, 1]],     w_k = h_k (α_z β_z g + f_k) + n_k

(f_k the forcing, n_k the exploration noise (C ΔW_k)_z). On a uniform grid M is
constant: a linear time-invariant filter, run here by :func:`scipy.signal.lfilter`
along the time axis for every path and DOF at once. The filter is realised in the
Schur coordinates of M (M = U T Uᴴ, T upper triangular): two first-order sections,
r₂ ← T₂₂ r₂ + b₂ w and r₁ ← T₁₁ r₁ + T₁₂ r₂ + b₁ w with b = Uᴴ e₁, then s = U r. A
unitary change of coordinates keeps the round-off of the step-by-step recursion
(about ε / (h α_z) relative, ε the machine epsilon), whereas the direct form of the
same second-order filter, whose poles approach 1 as h → 0, loses a factor h α_z more.
On a non-uniform grid M_k varies and the recursion runs step by step, vectorised over
paths and DOFs.
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.linalg
import scipy.signal
from numpy.typing import NDArray

__all__ = ["is_uniform", "transformation_response"]

UNIFORM_TOL = 1e-12
"""A grid is uniform when max Δt − min Δt <= UNIFORM_TOL · Δt₀ (as ``fepg.sde`` decides
whether to draw every increment with the same standard deviation)."""


def is_uniform(dt: NDArray[np.float64]) -> bool:
    """Whether the steps dt, shape (N,), are equal up to the rounding of the grid points."""
    return bool(np.ptp(dt) <= UNIFORM_TOL * dt[0])


@functools.lru_cache(maxsize=64)
def _schur(h: float, alpha_z: float, beta_z: float):
    """(T, U, b) with M = U T Uᴴ upper triangular and b = Uᴴ e₁ (complex when M rotates)."""
    m = np.array([[1.0 - h * alpha_z, -h * alpha_z * beta_z], [h, 1.0]])
    t, u = scipy.linalg.schur(m, output="real")
    if t[1, 0] != 0.0:  # complex poles (under-damped): a 2x2 block, triangularise fully
        t, u = scipy.linalg.schur(m, output="complex")
    return t, u, u[0].conj()


def transformation_response(
    h: NDArray[np.float64],
    alpha_z: float,
    beta_z: float,
    drive: NDArray[np.float64],
    z0: NDArray[np.float64] | None = None,
    y0: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Euler states z, y of the transformation system for a batch of inputs w_k.

    Runs s_{k+1} = M_k s_k + e₁ w_k (module docstring) for every column of ``drive``:
    one :func:`scipy.signal.lfilter` per Schur section when the grid is uniform, else
    the step-by-step recursion.

    Parameters
    ----------
    h : ndarray, shape (N,)
        Steps in units of τ, h_k = Δt_k / τ.
    alpha_z, beta_z : float
        Spring-damper gains.
    drive : ndarray, shape (N, K, D)
        Input w_k of every path and DOF, time-major.
    z0, y0 : ndarray, shape (K, D) or broadcastable, optional
        Initial state (zero when omitted).

    Returns
    -------
    z, y : ndarray, shape (N+1, K, D)
        Time-major states, the initial state first.
    """
    _, k, d = drive.shape
    s0 = np.zeros((2, k, d))
    if z0 is not None:
        s0[0] = z0
    if y0 is not None:
        s0[1] = y0
    if not is_uniform(h):
        return _steps(h, alpha_z, beta_z, drive, s0)
    t, u, b = _schur(float(h.mean()), float(alpha_z), float(beta_z))
    uh = u.conj().T
    r0 = np.tensordot(uh, s0, axes=1)  # (2, K, D), Schur coordinates of s₀
    r2 = _first_order(t[1, 1], b[1] * drive, r0[1])
    r1 = _first_order(t[0, 0], b[0] * drive + t[0, 1] * r2[:-1], r0[0])
    z = u[0, 0] * r1 + u[0, 1] * r2
    y = u[1, 0] * r1 + u[1, 1] * r2
    if np.iscomplexobj(z):
        z, y = z.real.copy(), y.real.copy()
    z[0], y[0] = s0  # exactly, not through the Schur coordinates
    return z, y


def _first_order(lam, u: NDArray, r0: NDArray) -> NDArray:
    """r_{k+1} = λ r_k + u_k for k < N along axis 0, with r_0 given: shape (N+1, ...)."""
    out = np.empty((u.shape[0] + 1, *u.shape[1:]), dtype=np.result_type(lam, u, r0))
    out[0] = r0
    out[1:], _ = scipy.signal.lfilter([1.0], [1.0, -lam], u, axis=0, zi=(lam * r0)[None])
    return out


def _steps(h, alpha_z, beta_z, drive, s0):
    """The recursion step by step (time-varying M_k), vectorised over paths and DOFs."""
    n_steps = drive.shape[0]
    z = np.empty((n_steps + 1, *drive.shape[1:]))
    y = np.empty_like(z)
    z[0], y[0] = s0
    azbz = alpha_z * beta_z
    for i in range(n_steps):  # a loop over time steps, none over paths
        z[i + 1] = z[i] - h[i] * (alpha_z * z[i] + azbz * y[i]) + drive[i]
        y[i + 1] = y[i] + h[i] * z[i]
    return z, y
