"""Time-varying LQR about a reference: the model-based baseline of PGSD (DESIGN.md §6).

Linearising ``s_{k+1} = T(s_k, u_k)`` about a reference ``(s*_k, u*_k)``
(``A_k = ∂T/∂s``, ``B_k = ∂T/∂u`` from CasADi) gives the deviation dynamics
``δs_{k+1} ≈ A_k δs_k + B_k δu_k``. For the cost ``Σ δs_kᵀ Q δs_k + δu_kᵀ R δu_k``
(+ ``δs_Tᵀ Q_T δs_T``) the backward Riccati recursion::

    P_T = Q_T
    K_k = (R + B_kᵀ P_{k+1} B_k)⁻¹ B_kᵀ P_{k+1} A_k
    P_k = Q + A_kᵀ P_{k+1} (A_k − B_k K_k)

gives the optimal time-varying feedback ``u_k = u*_k − K_k (s_k − s*_k)`` (the
paper's LQR: one gain per operating point, T·m·n parameters). R weighs the
deviation from the feedforward u*, not the full torque.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray


def _weight(mat: ArrayLike, size: int, name: str) -> NDArray[np.float64]:
    a = np.asarray(mat, dtype=float)
    if a.shape == (size,):
        a = np.diag(a)
    if a.shape != (size, size) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite with shape ({size}, {size}) or ({size},)")
    return a


def riccati_gains(
    A: ArrayLike,
    B: ArrayLike,
    Q: ArrayLike,
    R: ArrayLike,
    Q_final: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Backward Riccati recursion of the finite-horizon, time-varying LQR.

    Parameters
    ----------
    A : array_like, shape (T, n, n)
    B : array_like, shape (T, n, m)
    Q : array_like, shape (n, n) or (n,)
        State weight of steps 0 .. T−1.
    R : array_like, shape (m, m) or (m,)
        Control weight (positive definite).
    Q_final : array_like, shape (n, n) or (n,), optional
        Terminal weight Q_T; Q by default.

    Returns
    -------
    K : ndarray, shape (T, m, n)
        Gains, ``δu_k = −K_k δs_k``.
    P : ndarray, shape (T+1, n, n)
        Cost-to-go matrices.
    """
    a = np.asarray(A, dtype=float)
    b = np.asarray(B, dtype=float)
    if a.ndim != 3 or a.shape[1] != a.shape[2]:
        raise ValueError(f"A must have shape (T, n, n), got shape {a.shape}")
    n_steps, n = a.shape[:2]
    if b.ndim != 3 or b.shape[:2] != (n_steps, n):
        raise ValueError(f"B must have shape ({n_steps}, {n}, m), got shape {b.shape}")
    m = b.shape[2]
    q = _weight(Q, n, "Q")
    r = _weight(R, m, "R")
    if np.any(np.linalg.eigvalsh((r + r.T) / 2) <= 0):
        raise ValueError("R must be positive definite")
    p = np.empty((n_steps + 1, n, n))
    k_gain = np.empty((n_steps, m, n))
    p[-1] = q if Q_final is None else _weight(Q_final, n, "Q_final")
    for k in range(n_steps - 1, -1, -1):
        pb = p[k + 1] @ b[k]
        k_gain[k] = np.linalg.solve(r + b[k].T @ pb, pb.T @ a[k])
        pk = q + a[k].T @ p[k + 1] @ (a[k] - b[k] @ k_gain[k])
        p[k] = (pk + pk.T) / 2
    return k_gain, p


@dataclass(frozen=True)
class TrackingLQR:
    """Time-varying LQR tracking controller ``u_k = u*_k − K_k (s_k − s*_k)``.

    Attributes
    ----------
    gains : ndarray, shape (T, m, n)
    states : ndarray, shape (T+1, n)
        Reference states s*_0 .. s*_T.
    feedforward : ndarray, shape (T, m)
        Reference controls u*_k.
    """

    gains: NDArray[np.float64]
    states: NDArray[np.float64]
    feedforward: NDArray[np.float64]

    @property
    def n_steps(self) -> int:
        """T."""
        return self.gains.shape[0]

    def __call__(self, k: int, s: ArrayLike) -> NDArray[np.float64]:
        """Control at step k (0 <= k < T) for state s (n,) -> (m,)."""
        if not 0 <= k < self.n_steps:
            raise IndexError(f"step {k} outside the controller's horizon 0 .. {self.n_steps - 1}")
        return self.feedforward[k] - self.gains[k] @ (np.asarray(s, dtype=float) - self.states[k])


def tracking_lqr(
    system: Any,
    states: ArrayLike,
    feedforward: ArrayLike,
    Q: ArrayLike,
    R: ArrayLike,
    *,
    Q_final: ArrayLike | None = None,
    t0: float = 0.0,
) -> TrackingLQR:
    """TV-LQR about a reference, linearised with the system's exact Jacobians.

    Parameters
    ----------
    system : DiscreteSystem
        Provides ``jacobians(states, controls, xi, t)`` (noise-free linearisation).
    states : array_like, shape (T+1, n)
        Reference states s*_0 .. s*_T.
    feedforward : array_like, shape (T, m)
        Reference controls, e.g. ``arm.inverse_dynamics(q*, q̇*, q̈*)``.
    Q, R, Q_final
        As :func:`riccati_gains`.
    t0 : float
        Time of step 0.

    Returns
    -------
    TrackingLQR
    """
    ref = np.asarray(states, dtype=float)
    ff = np.asarray(feedforward, dtype=float)
    if ref.ndim != 2 or ref.shape[0] < 2:
        raise ValueError(f"states must have shape (T+1, n), got shape {ref.shape}")
    if ff.ndim != 2 or ff.shape[0] != ref.shape[0] - 1:
        raise ValueError(f"feedforward must have shape ({ref.shape[0] - 1}, m), got {ff.shape}")
    a, b = system.jacobians(ref[:-1], ff, None, t0)
    gains, _ = riccati_gains(a, b, Q, R, Q_final)
    return TrackingLQR(gains=gains, states=ref, feedforward=ff)


def closed_loop_rollout(
    system: Any,
    policy: Callable[[int, NDArray[np.float64]], NDArray[np.float64]],
    s0: ArrayLike,
    n_steps: int,
    *,
    seed: int | np.random.Generator | None = None,
    t0: float = 0.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Roll out a feedback policy ``u_k = policy(k, s_k)`` with numpy noise ξ_k ~ N(0, I).

    One standard normal ξ_k of size ``system.n_noise`` is drawn per step, the
    same stream as :func:`fepg.gradients.run_online` without exploration, so a
    shared seed gives common random numbers.

    Parameters
    ----------
    system : DiscreteSystem
    policy : callable
        ``(k, s (n,)) -> u (m,)``.
    s0 : array_like, shape (n,)
    n_steps : int
    seed : int or numpy Generator, optional
    t0 : float

    Returns
    -------
    states : ndarray, shape (n_steps+1, n)
    controls : ndarray, shape (n_steps, m)
    """
    rng = np.random.default_rng(seed)
    s = np.asarray(s0, dtype=float)
    if s.shape != (system.n_states,):
        raise ValueError(f"s0 must have shape ({system.n_states},), got shape {s.shape}")
    states = np.empty((n_steps + 1, system.n_states))
    controls = np.empty((n_steps, system.n_controls))
    states[0] = s
    for k in range(n_steps):
        controls[k] = policy(k, states[k])
        xi = rng.standard_normal(system.n_noise)
        states[k + 1] = system.step(states[k], controls[k], xi[None], t0 + k * system.dt)
    return states, controls
