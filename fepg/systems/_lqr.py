"""Time-varying LQR about a reference: the model-based baseline of the PGSD paper.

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

That needs ``(s*, u*)`` to be a trajectory of the system. When it is not (the RC
car's reference under the kinematic feedforward ignores tyre slip),
:func:`iterative_lqr` first finds a feasible noise-free nominal ``(s̄, ū)``
minimising the same tracking cost, by Gauss–Newton iterations (iLQR without the
second derivatives of the dynamics), and returns the TV-LQR about it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde.checks import count, finite, finite_array, nonnegative, weight_matrix

__all__ = ["IterativeLQR", "TrackingLQR", "iterative_lqr", "riccati_gains", "tracking_lqr"]


def _control_weight(R: ArrayLike, m: int) -> NDArray[np.float64]:
    """R as (m, m), checked positive definite (the LQ subproblems need R ≻ 0)."""
    r = weight_matrix(R, m, "R")
    if np.any(np.linalg.eigvalsh((r + r.T) / 2) <= 0):
        raise ValueError("R must be positive definite")
    return r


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
    a = finite_array(A, "A")
    b = finite_array(B, "B")
    if a.ndim != 3 or a.shape[1] != a.shape[2]:
        raise ValueError(f"A must have shape (T, n, n), got shape {a.shape}")
    n_steps, n = a.shape[:2]
    if b.ndim != 3 or b.shape[:2] != (n_steps, n):
        raise ValueError(f"B must have shape ({n_steps}, {n}, m), got shape {b.shape}")
    m = b.shape[2]
    q = weight_matrix(Q, n, "Q")
    r = _control_weight(R, m)
    p = np.empty((n_steps + 1, n, n))
    k_gain = np.empty((n_steps, m, n))
    p[-1] = q if Q_final is None else weight_matrix(Q_final, n, "Q_final")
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
        K_k, one feedback gain per step.
    states : ndarray, shape (T+1, n)
        Reference states s*_0 .. s*_T.
    feedforward : ndarray, shape (T, m)
        Reference controls u*_k.
    dt : float
        Step of the system; the controller is a policy ``u = lqr(t, s)`` of time
        ``t = t0 + k dt`` (for :func:`closed_loop_rollout`).
    t0 : float
        Time of step 0.
    """

    gains: NDArray[np.float64]
    states: NDArray[np.float64]
    feedforward: NDArray[np.float64]
    dt: float
    t0: float

    @property
    def n_steps(self) -> int:
        """T."""
        return self.gains.shape[0]

    def __call__(self, t: float, s: ArrayLike) -> NDArray[np.float64]:
        """Control at time t (step ``k = round((t − t0)/dt)``, 0 <= k < T).

        Parameters
        ----------
        t : float
        s : array_like, shape (n,) or (K, n)

        Returns
        -------
        ndarray, shape (m,) or (K, m)
        """
        k = round((finite(t, "t") - self.t0) / self.dt)
        if not 0 <= k < self.n_steps:
            raise IndexError(
                f"t = {t} is step {k}, outside the controller's horizon 0 .. {self.n_steps - 1}"
            )
        n = self.states.shape[1]
        if np.shape(s)[-1:] != (n,) or np.ndim(s) > 2:
            raise ValueError(f"s must have shape ({n},) or (K, {n}), got shape {np.shape(s)}")
        e = np.asarray(s, dtype=float) - self.states[k]
        return self.feedforward[k] - e @ self.gains[k].T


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
    Q : array_like, shape (n, n) or (n,)
        As :func:`riccati_gains`.
    R : array_like, shape (m, m) or (m,)
        As :func:`riccati_gains`.
    Q_final : array_like, shape (n, n) or (n,), optional
        As :func:`riccati_gains`.
    t0 : float
        Time of step 0.

    Returns
    -------
    TrackingLQR
    """
    ref = finite_array(states, "states")
    ff = finite_array(feedforward, "feedforward")
    t0 = finite(t0, "t0")
    if ref.ndim != 2 or ref.shape[0] < 2:
        raise ValueError(f"states must have shape (T+1, n), got shape {ref.shape}")
    if ff.ndim != 2 or ff.shape[0] != ref.shape[0] - 1:
        raise ValueError(f"feedforward must have shape ({ref.shape[0] - 1}, m), got {ff.shape}")
    a, b = system.jacobians(ref[:-1], ff, None, t0)
    gains, _ = riccati_gains(a, b, Q, R, Q_final)
    return TrackingLQR(gains=gains, states=ref, feedforward=ff, dt=system.dt, t0=float(t0))


@dataclass(frozen=True)
class IterativeLQR(TrackingLQR):
    """A :class:`TrackingLQR` about an optimised nominal, with the optimisation's record.

    Attributes
    ----------
    gains : ndarray, shape (T, m, n)
        K_k of ``u_k = ū_k − K_k (s_k − s̄_k)`` about the nominal (the gains of
        the last accepted iteration; zero when none was accepted).
    states : ndarray, shape (T+1, n)
        The nominal states s̄_0 .. s̄_T (noise-free rollout of ``feedforward``).
    feedforward : ndarray, shape (T, m)
        The nominal controls ū_k.
    dt, t0 : float
        As :class:`TrackingLQR`: step of the system and time of step 0.
    costs : ndarray, shape (I+1,)
        The nominal's cost before the first iteration and after each accepted one.
    converged : bool
        The last iteration lowered J by less than ``tol · J``, or no step length
        lowered J at all.
    """

    costs: NDArray[np.float64]
    converged: bool


def iterative_lqr(
    system: Any,
    s0: ArrayLike,
    targets: ArrayLike,
    controls: ArrayLike,
    Q: ArrayLike,
    R: ArrayLike,
    *,
    u_ref: ArrayLike | None = None,
    Q_final: ArrayLike | None = None,
    n_iter: int = 20,
    tol: float = 1e-6,
    t0: float = 0.0,
) -> IterativeLQR:
    """Noise-free tracking by iLQR (Gauss–Newton), then the TV-LQR about the result.

    Minimises, over the controls of the noise-free system from ``s0``::

        J = Σ_{k<T} [(s_k − s*_k)ᵀ Q (s_k − s*_k) + (u_k − u^r_k)ᵀ R (u_k − u^r_k)]
            + (s_T − s*_T)ᵀ Q_T (s_T − s*_T)

    Each iteration linearises about the current nominal with the exact Jacobians
    (``system.jacobians``), solves the LQ subproblem by a backward pass (feedforward
    k_k, gains K_k) and rolls out ``u_k = ū_k + a k_k + K_k (s_k − s̄_k)`` for the
    step lengths a ∈ {1, 1/2, 1/4, 1/10, 1/30} in one batched pass, keeping the
    best one that lowers J. For linear dynamics the first iteration (a = 1) is
    exact.

    Parameters
    ----------
    system : DiscreteSystem
        ``step(t, s (K, n), u (K, m))`` and ``jacobians(states, controls, None, t0)``.
    s0 : array_like, shape (n,)
    targets : array_like, shape (T+1, n)
        s*_0 .. s*_T (need not be a trajectory of the system).
    controls : array_like, shape (T, m)
        Initial controls ū (e.g. a feedforward).
    Q : array_like, shape (n, n) or (n,)
        As :func:`riccati_gains`.
    R : array_like, shape (m, m) or (m,)
        As :func:`riccati_gains` (positive definite).
    u_ref : array_like, shape (T, m), optional
        u^r, what R pulls the controls towards; ``controls`` by default.
    Q_final : array_like, shape (n, n) or (n,), optional
        As :func:`riccati_gains`.
    n_iter : int
        At most this many iterations.
    tol : float
        Stop when an iteration lowers J by less than ``tol · J``.
    t0 : float
        Time of step 0.

    Returns
    -------
    IterativeLQR
        The gains about the final nominal (use with :func:`closed_loop_rollout`).

    Raises
    ------
    FloatingPointError
        If the initial rollout is not finite.
    """
    ref = finite_array(targets, "targets")
    u_bar = finite_array(controls, "controls")
    n = system.n_states
    if ref.ndim != 2 or ref.shape[1] != n or ref.shape[0] < 2:
        raise ValueError(f"targets must have shape (T+1, {n}), got shape {ref.shape}")
    n_steps, m = ref.shape[0] - 1, system.n_controls
    if u_bar.shape != (n_steps, m):
        raise ValueError(f"controls must have shape ({n_steps}, {m}), got shape {u_bar.shape}")
    u_r = u_bar.copy() if u_ref is None else finite_array(u_ref, "u_ref")
    if u_r.shape != (n_steps, m):
        raise ValueError(f"u_ref must have shape ({n_steps}, {m}), got shape {u_r.shape}")
    x0 = np.asarray(s0, dtype=float)
    if x0.shape != (n,):
        raise ValueError(f"s0 must have shape ({n},), got shape {x0.shape}")
    q, r = weight_matrix(Q, n, "Q"), _control_weight(R, m)
    q_final = q if Q_final is None else weight_matrix(Q_final, n, "Q_final")
    count(n_iter, "n_iter")
    tol, t0 = nonnegative(tol, "tol"), finite(t0, "t0")
    steps = np.array([1.0, 0.5, 0.25, 0.1, 1 / 30])
    times = t0 + system.dt * np.arange(n_steps)

    def cost(s: NDArray, u: NDArray) -> NDArray:  # s (L, T+1, n), u (L, T, m) -> (L,)
        e, du = s - ref, u - u_r
        run = np.einsum("ltj,ij,lti->l", e[:, :-1], q, e[:, :-1])
        return (
            run
            + np.einsum("ltj,ij,lti->l", du, r, du)
            + np.einsum("lj,ij,li->l", e[:, -1], q_final, e[:, -1])
        )

    def rollout(k_ff: NDArray, k_fb: NDArray) -> tuple[NDArray, NDArray]:
        s = np.empty((steps.size, n_steps + 1, n))
        u = np.empty((steps.size, n_steps, m))
        s[:, 0] = x0
        for k in range(n_steps):
            u[:, k] = u_bar[k] + steps[:, None] * k_ff[k] + (s[:, k] - s_bar[k]) @ k_fb[k].T
            s[:, k + 1] = system.step(times[k], s[:, k], u[:, k])
        return s, u

    s_bar = system.rollout(x0, u_bar, None, t0)
    if not np.all(np.isfinite(s_bar)):
        raise FloatingPointError("the rollout of the initial controls is not finite")
    history = [float(cost(s_bar[None], u_bar[None])[0])]
    k_fb = np.zeros((n_steps, m, n))
    converged = False
    for _ in range(int(n_iter)):
        a, b = system.jacobians(s_bar[:-1], u_bar, None, t0)
        v_x, v_xx = 2 * q_final @ (s_bar[-1] - ref[-1]), 2 * q_final
        k_ff, k_new = np.empty((n_steps, m)), np.empty((n_steps, m, n))
        for k in range(n_steps - 1, -1, -1):
            qx = 2 * q @ (s_bar[k] - ref[k]) + a[k].T @ v_x
            qu = 2 * r @ (u_bar[k] - u_r[k]) + b[k].T @ v_x
            vb = v_xx @ b[k]
            quu, qux = 2 * r + b[k].T @ vb, vb.T @ a[k]
            k_ff[k] = -np.linalg.solve(quu, qu)
            k_new[k] = -np.linalg.solve(quu, qux)
            v_x = qx + qux.T @ k_ff[k]
            v_xx = 2 * q + a[k].T @ v_xx @ a[k] + qux.T @ k_new[k]
            v_xx = (v_xx + v_xx.T) / 2
        with np.errstate(all="ignore"):
            s_try, u_try = rollout(k_ff, k_new)
            c_try = cost(s_try, u_try)
        c_try[~np.isfinite(c_try)] = np.inf
        best = int(np.argmin(c_try))
        if not c_try[best] < history[-1]:
            converged = True  # no step lowers J: a (local) minimum to round-off
            break
        decrease = history[-1] - c_try[best]
        s_bar, u_bar, k_fb = s_try[best], u_try[best], k_new
        history.append(float(c_try[best]))
        if decrease < tol * history[-2]:
            converged = True
            break
    return IterativeLQR(
        gains=-k_fb, states=s_bar, feedforward=u_bar, dt=system.dt, t0=float(t0),
        costs=np.array(history), converged=converged,
    )  # fmt: skip
