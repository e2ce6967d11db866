"""Policy Gradient with the Signed Derivative (PGSD) and the true (model) gradient.

PGSD (Kolter & Ng, RSS 2009, Algorithm 1) learns a linear policy
``u_t = θᵀ φ(t, s_t)`` for quadratic costs
``C_t = (s_t − s*_t)ᵀ Q (s_t − s*_t) + u_tᵀ R u_t`` by replacing every Jacobian
``∂s_{t'}/∂u_t`` of the policy gradient by one sign matrix S (n × m, one ±1 per
row)::

    ∇_{u_t} J ≈ Σ_{t'=t+1}^{t+H} Sᵀ Q (s_{t'} − s*_{t'}) + R u_t
    θ ← θ − (α/H) Σ_t φ(t, s_t) (∇_{u_t} J)ᵀ

This module holds the estimators only (data in, a :class:`GradientEstimate` out):
:func:`control_gradients` / :func:`policy_gradient` (pure functions), and
:class:`SignedDerivative` (PGSD) and :class:`ModelGradient` (the same formula with
exact Jacobians: the true policy gradient). The loops that move θ are in
:mod:`fepg.train`; the validation of S against exact Jacobians is
:mod:`fepg.gradients` ``validate_sign_matrix``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde.checks import boolean_mask, count, finite_array, flag, weight_matrix

from ._estimators import GradientEstimate

__all__ = [
    "ModelGradient",
    "SignedDerivative",
    "check_sign_matrix",
    "control_gradients",
    "policy_gradient",
    "step_costs",
]

# == input checks ========================================================================


def check_sign_matrix(sign: ArrayLike, n: int | None = None, m: int | None = None) -> NDArray:
    """Check a signed-derivative matrix: shape (n, m), entries in {−1, 0, 1}, one non-zero per row.

    Parameters
    ----------
    sign : array_like, shape (n, m)
    n, m : int, optional
        Expected numbers of states and controls.

    Returns
    -------
    ndarray, shape (n, m), float

    Raises
    ------
    ValueError
        On a wrong shape, an entry other than −1, 0, 1, or a row without exactly
        one non-zero entry.
    """
    s = np.asarray(sign, dtype=float)
    if s.ndim != 2:
        raise ValueError(f"sign matrix S must be 2-d (n, m), got shape {s.shape}")
    if (n is not None and s.shape[0] != n) or (m is not None and s.shape[1] != m):
        want = (n if n is not None else "n", m if m is not None else "m")
        raise ValueError(f"sign matrix S must have shape {want}, got shape {s.shape}")
    if not np.all(np.isin(s, (-1.0, 0.0, 1.0))):
        raise ValueError("sign matrix S must hold only -1, 0 and +1")
    per_row = np.count_nonzero(s, axis=1)
    if np.any(per_row != 1):
        bad = np.flatnonzero(per_row != 1).tolist()
        raise ValueError(
            f"sign matrix S needs exactly one non-zero entry per row; rows {bad} don't"
        )
    return s


def _trajectory(states, controls, targets):
    s = np.asarray(states, dtype=float)
    u = np.asarray(controls, dtype=float)
    if s.ndim != 2 or s.shape[0] < 2:
        raise ValueError(f"states must have shape (T+1, n) with T >= 1, got shape {s.shape}")
    n_steps = s.shape[0] - 1
    if u.ndim != 2 or u.shape[0] != n_steps:
        raise ValueError(
            f"controls must have shape ({n_steps}, m) for {n_steps + 1} states, got {u.shape}"
        )
    ref = np.asarray(targets, dtype=float)
    if ref.shape != s.shape:
        raise ValueError(f"targets must have the shape of states {s.shape}, got {ref.shape}")
    for arr, name in ((s, "states"), (u, "controls"), (ref, "targets")):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contains NaN or inf")
    return s, u, ref


def _apply_mask(theta: NDArray[np.float64], mask: NDArray[np.bool_] | None) -> NDArray:
    """θ (d, m) with the masked (``mask == False``) entries set to exactly zero (a copy)."""
    th = np.array(theta, dtype=float)
    if mask is not None:
        th[~mask] = 0.0
    return th


# == gradients of the cost w.r.t. the controls and θ ======================================


def control_gradients(
    states: ArrayLike,
    controls: ArrayLike,
    targets: ArrayLike,
    sensitivity: ArrayLike,
    Q: ArrayLike,
    R: ArrayLike,
    horizon: int,
) -> NDArray[np.float64]:
    """``∇_{u_t} J = Σ_{t'=t+1}^{min(t+H, T)} M_{t,t'}ᵀ Q (s_{t'} − s*_{t'}) + R u_t``.

    Parameters
    ----------
    states : array_like, shape (T+1, n)
        ``s_0 .. s_T``.
    controls : array_like, shape (T, m)
        ``u_0 .. u_{T-1}``.
    targets : array_like, shape (T+1, n)
        ``s*_0 .. s*_T``.
    sensitivity : array_like, shape (n, m) or (T, H', n, m)
        A sign matrix S (PGSD: ``M_{t,t'} = S``), or exact Jacobians
        ``J[t, h] = ∂s_{t+h+1}/∂u_t`` with H' >= H (true gradient:
        ``M_{t,t'} = J[t, t'−t−1]``).
    Q : array_like, shape (n, n) or (n,)
    R : array_like, shape (m, m) or (m,)
    horizon : int
        H >= 1; sums are truncated at the last state s_T.

    Returns
    -------
    ndarray, shape (T, m)

    Notes
    -----
    As in the paper, the factor 2 of ``∂(eᵀQe)/∂e`` and ``∂(uᵀRu)/∂u`` is
    left out (absorbed in α): with exact open-loop Jacobians and H >= T the
    result is half of the derivative w.r.t. u_t of
    ``Σ_{t'=1}^{T} e_{t'}ᵀ Q e_{t'} + Σ_{k=0}^{T−1} u_kᵀ R u_k``.
    """
    s, u, ref = _trajectory(states, controls, targets)
    n, m = s.shape[1], u.shape[1]
    sens = np.asarray(sensitivity, dtype=float)
    if sens.ndim == 2:
        sens = check_sign_matrix(sens, n, m)
    q, r = weight_matrix(Q, n, "Q"), weight_matrix(R, m, "R")
    return _control_gradients(s, u, ref, sens, q, r, count(horizon, "horizon"))


def _control_gradients(s, u, ref, sens, q, r, h):
    """:func:`control_gradients` on checked arrays (q (n, n), r (m, m), a checked S)."""
    n_steps, n = s.shape[0] - 1, s.shape[1]
    m = u.shape[1]
    w = (s - ref) @ q.T  # (T+1, n): Q e_{t'}
    grad = u @ r.T
    if sens.ndim == 2:
        if sens.shape != (n, m):
            raise ValueError(f"sign matrix S has shape {sens.shape}, the window has ({n}, {m})")
        csum = np.concatenate([np.zeros((1, n)), np.cumsum(w, axis=0)])  # csum[k] = Σ_{j<k} w_j
        t = np.arange(n_steps)
        hi = np.minimum(t + h, n_steps) + 1
        window = csum[hi] - csum[t + 1]  # Σ_{t'=t+1}^{min(t+H,T)} w_{t'}
        return grad + window @ sens
    if sens.ndim != 4 or sens.shape[0] != n_steps or sens.shape[2:] != (n, m):
        raise ValueError(
            f"sensitivity must be a sign matrix ({n}, {m}) or Jacobians ({n_steps}, H, {n}, {m}),"
            f" got shape {sens.shape}"
        )
    if sens.shape[1] < h:
        raise ValueError(f"Jacobians hold {sens.shape[1]} horizon steps, horizon is {h}")
    for k in range(h):
        rows = n_steps - k  # t + k + 1 <= T
        if rows <= 0:
            break
        jk = sens[:rows, k]
        if not np.all(np.isfinite(jk)):
            raise ValueError(f"Jacobians at horizon step {k} contain NaN or inf inside the window")
        grad[:rows] += np.einsum("tij,ti->tj", jk, w[k + 1 : k + 1 + rows])
    return grad


def policy_gradient(
    features: ArrayLike,
    control_grads: ArrayLike,
    horizon: int,
    mask: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """``G = (1/H) Σ_t φ(t, s_t) (∇_{u_t} J)ᵀ``, so that ``θ ← θ − α G``.

    Parameters
    ----------
    features : array_like, shape (T, d)
    control_grads : array_like, shape (T, m)
        From :func:`control_gradients`.
    horizon : int
    mask : array_like of bool, shape (d, m), optional
        ``False`` entries of θ are fixed at zero; their gradient is set to zero.

    Returns
    -------
    ndarray, shape (d, m)
    """
    phi = finite_array(features, "features")
    g = finite_array(control_grads, "control_grads")
    if phi.ndim != 2:
        raise ValueError(f"features must have shape (T, d), got shape {phi.shape}")
    if g.ndim != 2 or g.shape[0] != phi.shape[0]:
        raise ValueError(f"control_grads must have shape ({phi.shape[0]}, m), got {g.shape}")
    out = phi.T @ g / count(horizon, "horizon")
    return _apply_mask(out, boolean_mask(mask, out.shape))


def step_costs(
    states: ArrayLike, controls: ArrayLike, targets: ArrayLike, Q: ArrayLike, R: ArrayLike
) -> NDArray[np.float64]:
    """Step costs ``C_t = (s_t − s*_t)ᵀ Q (s_t − s*_t) + u_tᵀ R u_t``.

    Parameters
    ----------
    states : array_like, shape (T, n)
    controls : array_like, shape (T, m)
    targets : array_like, shape (T, n) or (n,)
        The reference s*_t (one state: the same target at every step).
    Q : array_like, shape (n, n) or (n,)
    R : array_like, shape (m, m) or (m,)

    Returns
    -------
    ndarray, shape (T,)
    """
    s = np.atleast_2d(finite_array(states, "states"))
    u = np.atleast_2d(finite_array(controls, "controls"))
    ref = np.atleast_2d(finite_array(targets, "targets"))
    if s.ndim != 2:
        raise ValueError(f"states must have shape (T, n), got shape {s.shape}")
    if u.ndim != 2 or u.shape[0] != s.shape[0]:
        raise ValueError(f"controls must have shape ({s.shape[0]}, m) like states, got {u.shape}")
    if ref.shape not in (s.shape, (1, s.shape[1])):
        raise ValueError(
            f"targets must have the shape of states {s.shape} (or be one state "
            f"({s.shape[1]},)), got {ref.shape}"
        )
    q = weight_matrix(Q, s.shape[1], "Q")
    r = weight_matrix(R, u.shape[1], "R")
    return _step_costs(s, u, ref, q, r)


def _step_costs(s, u, ref, q, r):
    e = s - ref
    return np.einsum("ti,ij,tj->t", e, q, e) + np.einsum("ti,ij,tj->t", u, r, u)


def _weights(mat: ArrayLike, name: str) -> NDArray[np.float64]:
    """Q or R given as a square matrix or its diagonal, as a checked square matrix."""
    a = np.asarray(mat, dtype=float)
    if a.ndim not in (1, 2):
        raise ValueError(
            f"{name} must be a matrix (n, n) or its diagonal (n,), got shape {a.shape}"
        )
    return weight_matrix(a, a.shape[0], name)


class _WindowEstimator:
    """What :class:`SignedDerivative` and :class:`ModelGradient` share: Q, R, H checked once."""

    Q: NDArray[np.float64]
    R: NDArray[np.float64]
    horizon: int

    def _check_weights(self) -> None:
        object.__setattr__(self, "Q", _weights(self.Q, "Q"))
        object.__setattr__(self, "R", _weights(self.R, "R"))
        object.__setattr__(self, "horizon", count(self.horizon, "horizon"))

    @property
    def n_states(self) -> int:
        """n, the size of Q."""
        return self.Q.shape[0]

    @property
    def n_controls(self) -> int:
        """m, the size of R."""
        return self.R.shape[0]

    def _estimate(self, states, controls, targets, features, sens, mask) -> GradientEstimate:
        s, u, ref = _trajectory(states, controls, targets)
        if s.shape[1] != self.n_states or u.shape[1] != self.n_controls:
            raise ValueError(
                f"states (T+1, {s.shape[1]}) and controls (T, {u.shape[1]}) do not match Q "
                f"{self.Q.shape} and R {self.R.shape}"
            )
        phi = finite_array(features, "features")
        if phi.ndim != 2 or phi.shape[0] != u.shape[0]:
            raise ValueError(f"features must have shape ({u.shape[0]}, d), got shape {phi.shape}")
        g = _control_gradients(s, u, ref, sens, self.Q, self.R, self.horizon)
        mk = boolean_mask(mask, (phi.shape[1], u.shape[1]))
        terms = np.einsum("td,tm->tdm", phi, g) / self.horizon
        if mk is not None:
            terms[:, ~mk] = 0.0
        terms = terms.reshape(phi.shape[0], -1)
        n_steps = terms.shape[0]
        cost = _step_costs(s[:-1], u, ref[:-1], self.Q, self.R)
        spread = terms.std(0, ddof=1) if n_steps > 1 else np.zeros(terms.shape[1])
        return GradientEstimate(
            gradient=terms.sum(0),
            stderr=spread * np.sqrt(n_steps),
            value=float(cost.sum()),
            value_stderr=float("nan"),
            ess=float(n_steps),
            n_paths=1,
            per_sample=terms,
            weights=np.ones(n_steps),
        )


@dataclass(frozen=True)
class SignedDerivative(_WindowEstimator):
    """PGSD gradient of one trajectory window (Algorithm 1, steps 2–3).

    Parameters
    ----------
    sign : array_like, shape (n, m)
        Signed derivative S.
    Q : array_like, shape (n, n) or (n,)
        State weight; stored as the (n, n) matrix.
    R : array_like, shape (m, m) or (m,)
        Control weight; stored as the (m, m) matrix.
    horizon : int
        H >= 1, the number of steps ahead each control is charged for.

    Notes
    -----
    S, Q, R and H are checked and converted once, at construction. ``__call__``
    returns a :class:`GradientEstimate` whose ``gradient`` is ``vec(G)`` (row-major θ
    of shape (d, m)), ``per_sample`` the per-step terms ``vec(φ_t g_tᵀ)/H`` (T, d m)
    with unit ``weights`` (G is their sum), ``stderr`` ``√T`` times their spread (a
    rough scale: the terms are correlated), and ``value`` the window's cost Σ_{t<T} C_t.
    """

    sign: Any
    Q: Any
    R: Any
    horizon: int = 5

    def __post_init__(self) -> None:
        sign = check_sign_matrix(self.sign)  # S fixes n and m; Q and R are checked against it
        object.__setattr__(self, "sign", sign)
        object.__setattr__(self, "Q", weight_matrix(self.Q, sign.shape[0], "Q"))
        object.__setattr__(self, "R", weight_matrix(self.R, sign.shape[1], "R"))
        object.__setattr__(self, "horizon", count(self.horizon, "horizon"))

    def __call__(
        self,
        states: ArrayLike,
        controls: ArrayLike,
        targets: ArrayLike,
        features: ArrayLike,
        mask: ArrayLike | None = None,
    ) -> GradientEstimate:
        """Gradient of one window.

        Parameters
        ----------
        states : array_like, shape (T+1, n)
        controls : array_like, shape (T, m)
        targets : array_like, shape (T+1, n)
            The reference s* at the same times as ``states``.
        features : array_like, shape (T, d)
            φ(t_k, s_k) of each control.
        mask : array_like of bool, shape (d, m), optional
            ``False``: θ entry fixed at zero (its gradient is zero).

        Returns
        -------
        GradientEstimate
        """
        return self._estimate(states, controls, targets, features, self.sign, mask)


@dataclass(frozen=True)
class ModelGradient(_WindowEstimator):
    """True (model-based) policy gradient: PGSD's formula with exact Jacobians for S.

    Parameters
    ----------
    Q : array_like, shape (n, n) or (n,)
    R : array_like, shape (m, m) or (m,)
    horizon : int
        As :class:`SignedDerivative`.
    closed_loop : bool
        Used by the learners of :func:`fepg.train.run_online`: chain
        the closed-loop one-step Jacobians ``A_k + B_k θᵀ ∂φ/∂s`` (the sensitivity when
        the policy is followed) instead of the open-loop ``A_k``. The default is the
        paper's true gradient: its Jacobians ∂s_{t'}/∂u_t are taken "assuming we
        are following the policy θ" (PGSD §II-B), and with them, for R = 0 and
        no control cost, the formula is the exact derivative of the windowed cost
        (with R ≠ 0 it keeps only the direct ``R u_t`` term, as PGSD does, not
        the change of later controls through the state). ``closed_loop=False`` is the
        literal "PGSD with exact Jacobians for S": the open-loop ∂s_{t'}/∂u_t.
    """

    Q: Any
    R: Any
    horizon: int = 5
    closed_loop: bool = True

    def __post_init__(self) -> None:
        self._check_weights()
        flag(self.closed_loop, "closed_loop")

    def __call__(
        self,
        states: ArrayLike,
        controls: ArrayLike,
        targets: ArrayLike,
        features: ArrayLike,
        jacobians: ArrayLike,
        mask: ArrayLike | None = None,
    ) -> GradientEstimate:
        """Gradient of one window with exact Jacobians for S.

        Parameters
        ----------
        states, controls, targets, features : array_like
            As :meth:`SignedDerivative.__call__`.
        jacobians : array_like, shape (T, H', n, m)
            ``J[t, h] = ∂s_{t+h+1}/∂u_t`` with H' >= H
            (:func:`fepg.systems.multi_step_jacobians`).
        mask : array_like, optional
            As :meth:`SignedDerivative.__call__`.

        Returns
        -------
        GradientEstimate
        """
        jac = np.asarray(jacobians, dtype=float)
        return self._estimate(states, controls, targets, features, jac, mask)
