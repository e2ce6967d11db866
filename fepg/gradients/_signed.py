"""Policy Gradient with the Signed Derivative (PGSD) and its validation (DESIGN.md §6).

PGSD (Kolter & Ng, RSS 2009, Algorithm 1) learns a linear policy
``u_t = θᵀ φ(s_t, t)`` for quadratic costs
``C_t = (s_t − s*_t)ᵀ Q (s_t − s*_t) + u_tᵀ R u_t`` by replacing every Jacobian
``∂s_{t'}/∂u_t`` of the policy gradient by one sign matrix S (n × m, one ±1 per
row)::

    ∇_{u_t} J ≈ Σ_{t'=t+1}^{t+H} Sᵀ Q (s_{t'} − s*_{t'}) + R u_t
    θ ← θ − (α/H) Σ_t φ(s_t, t) (∇_{u_t} J)ᵀ

This module provides

- :func:`validate_sign_matrix`: Theorem 1's decomposition
  ``∂s_{t+h+1}/∂u_t = D (S + E_{t,h})`` fitted to exact (CasADi) Jacobians, with
  ε = max ‖E‖₂, the fraction of dominant entries that S gets right and the fraction of
  S's own entries whose sign the exact Jacobian shares;
- :func:`control_gradients` / :func:`policy_gradient` (pure functions) and the
  estimators :class:`SignedDerivative` (PGSD) and :class:`ModelGradient`
  (the same formula with the exact Jacobians: the true policy gradient);
- :class:`ArmFeatures`, the 14-parameter feature map of the arm experiment
  (paper §IV-A) with a PD initialisation;
- :func:`run_online` (receding-horizon updates along one ongoing trajectory) and
  :func:`run_episodic` (full trajectory, then one update).

The pure functions need only numpy; the loops use a system with the
:class:`fepg.systems.DiscreteSystem` interface (``step``, ``jacobians``,
``n_noise``, ``dt``) and :func:`fepg.systems.multi_step_jacobians`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._estimators import GradientEstimate

# == input checks ========================================================================


def _horizon(horizon: Any, name: str = "horizon") -> int:
    """A count >= 1 (horizon, steps, episodes); ``name`` is the argument's name in errors."""
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ValueError(f"{name} must be an int >= 1, got {horizon!r}")
    return int(horizon)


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


def _square(mat: ArrayLike, size: int, name: str) -> NDArray[np.float64]:
    """A weight matrix given as (size, size) or as its diagonal (size,)."""
    a = np.asarray(mat, dtype=float)
    if a.shape == (size,):
        a = np.diag(a)
    if a.shape != (size, size):
        raise ValueError(f"{name} must have shape ({size}, {size}) or ({size},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf")
    return a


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


def check_mask(mask: ArrayLike | None, shape: tuple[int, int]) -> NDArray[np.bool_] | None:
    """Check a parameter mask: boolean, shape of θ; ``False`` marks entries fixed at zero."""
    if mask is None:
        return None
    mk = np.asarray(mask)
    if mk.dtype != bool:
        raise ValueError(f"mask must be a boolean array, got dtype {mk.dtype}")
    if mk.shape != shape:
        raise ValueError(f"mask must have the shape of theta {shape}, got {mk.shape}")
    return mk


def apply_mask(theta: ArrayLike, mask: ArrayLike | None) -> NDArray[np.float64]:
    """θ with the masked (``mask == False``) entries set to exactly zero.

    Parameters
    ----------
    theta : array_like, shape (d, m)
    mask : array_like of bool, shape (d, m), optional
        ``True``: free parameter; ``False``: fixed at zero.

    Returns
    -------
    ndarray, shape (d, m)
    """
    th = np.array(theta, dtype=float)
    mk = check_mask(mask, th.shape)
    if mk is not None:
        th[~mk] = 0.0
    return th


# == sign-matrix validation (Theorem 1) ====================================================


@dataclass(frozen=True)
class SignValidation:
    """Theorem 1's decomposition ``J_{t,h} = D (S + E_{t,h})`` of exact Jacobians.

    Attributes
    ----------
    scale : ndarray, shape (n,) or (H, n)
        The positive diagonal D (one per horizon step with ``per_horizon=True``).
    error : ndarray, shape (T, H, n, m)
        ``E_{t,h} = D⁻¹ J_{t,h} − S`` (NaN where J is undefined).
    norms : ndarray, shape (T, H)
        ``‖E_{t,h}‖₂`` (largest singular value; NaN where undefined).
    epsilon : float
        ``max ‖E_{t,h}‖₂``: the ε of Theorem 1.
    median : float
        Median of ``‖E_{t,h}‖₂``.
    sign_fraction : float
        Fraction of the dominant entries (per row of each J_{t,h}, the entry of
        largest magnitude; all-zero rows skipped) whose column and sign S gets right.
    row_fraction : ndarray, shape (n,)
        The same per state row (NaN for a row that is zero everywhere).
    support_sign_fraction : float
        Fraction of the entries of J at S's non-zero positions (one per row of
        each J_{t,h}; zero entries skipped) whose sign is S's: whether the
        control S names moves its state the way S says, whether or not another
        control moves that state more.
    support_row_fraction : ndarray, shape (n,)
        The same per state row.
    relative_error : float
        ``‖J − D S‖_F / ‖J‖_F`` over all (t, h).
    """

    scale: NDArray[np.float64]
    error: NDArray[np.float64]
    norms: NDArray[np.float64]
    epsilon: float
    median: float
    sign_fraction: float
    row_fraction: NDArray[np.float64]
    support_sign_fraction: float
    support_row_fraction: NDArray[np.float64]
    relative_error: float


def _jacobian_stack(jacobians: ArrayLike) -> NDArray[np.float64]:
    j = np.asarray(jacobians, dtype=float)
    if j.ndim != 4:
        raise ValueError(
            f"jacobians must have shape (T, H, n, m) (from multi_step_jacobians), got {j.shape}"
        )
    return j


def validate_sign_matrix(
    jacobians: ArrayLike,
    sign: ArrayLike,
    *,
    per_horizon: bool = False,
    min_scale: float = 1e-12,
) -> SignValidation:
    """Fit ``∂s_{t+h+1}/∂u_t = D (S + E_{t,h})`` and measure ε = max ‖E‖₂.

    For each state row i, ``d_i = argmin Σ_{t,h} ‖J_i − d_i S_i‖² = mean_{t,h} J_i · S_i``
    (S_i has one ±1), clipped to ``>= min_scale``; then ``E = D⁻¹ J − S``.

    Parameters
    ----------
    jacobians : array_like, shape (T, H, n, m)
        ``J[t, h] = ∂s_{t+h+1}/∂u_t``, e.g. :func:`fepg.systems.multi_step_jacobians`.
        NaN entries (beyond the trajectory's end) are ignored.
    sign : array_like, shape (n, m)
        The signed derivative S (one ±1 per row).
    per_horizon : bool
        Fit one D per horizon step h (absorbing the growth of the position rows
        with h, which a single D leaves in E).
    min_scale : float
        Lower clip of the fitted d_i (a wrong sign gives d_i <= 0).

    Returns
    -------
    SignValidation
    """
    j = _jacobian_stack(jacobians)
    n, m = j.shape[-2:]
    s = check_sign_matrix(sign, n, m)
    valid = np.all(np.isfinite(j), axis=(-2, -1))  # (T, H)
    if not np.any(valid):
        raise ValueError("jacobians has no finite (t, h) entry")
    jz = np.where(valid[..., None, None], j, 0.0)
    proj = np.einsum("thij,ij->thi", jz, s)  # J_i · S_i
    if per_horizon:
        count = np.maximum(valid.sum(0), 1)[:, None]  # (H, 1)
        d = np.maximum(proj.sum(0) / count, min_scale)  # (H, n)
        d_full = d[None, :, :, None]
    else:
        d = np.maximum(proj[valid].mean(0), min_scale)  # (n,)
        d_full = d[None, None, :, None]
    err = j / d_full - s
    err[~valid] = np.nan
    norms = np.full(valid.shape, np.nan)
    norms[valid] = np.linalg.norm(err[valid], ord=2, axis=(-2, -1))
    resid = np.where(valid[..., None, None], jz - d_full * s, 0.0)
    rel = float(np.linalg.norm(resid) / max(np.linalg.norm(jz), 1e-300))
    # dominant entries
    jv = j[valid]  # (N, n, m)
    mag = np.abs(jv)
    col = np.argmax(mag, axis=-1)  # (N, n)
    dom = np.take_along_axis(jv, col[..., None], axis=-1)[..., 0]
    nonzero = np.take_along_axis(mag, col[..., None], axis=-1)[..., 0] > 0
    s_col = np.argmax(np.abs(s), axis=1)  # (n,)
    s_sign = s[np.arange(n), s_col]
    right = (col == s_col) & (np.sign(dom) == s_sign)
    counted = nonzero.sum(0)
    with np.errstate(invalid="ignore", divide="ignore"):
        row_frac = np.where(counted > 0, (right & nonzero).sum(0) / counted, np.nan)
    frac = float((right & nonzero).sum() / max(nonzero.sum(), 1))
    on_support = jv[:, np.arange(n), s_col]  # (N, n): J at S's non-zero entry
    support_counted = on_support != 0
    support_right = support_counted & (np.sign(on_support) == s_sign)
    n_support = support_counted.sum(0)
    with np.errstate(invalid="ignore", divide="ignore"):
        support_rows = np.where(n_support > 0, support_right.sum(0) / n_support, np.nan)
    support_frac = float(support_right.sum() / max(support_counted.sum(), 1))
    return SignValidation(
        scale=d,
        error=err,
        norms=norms,
        epsilon=float(np.nanmax(norms)),
        median=float(np.nanmedian(norms)),
        sign_fraction=frac,
        row_fraction=row_frac,
        support_sign_fraction=support_frac,
        support_row_fraction=support_rows,
        relative_error=rel,
    )


def dominant_sign_matrix(jacobians: ArrayLike) -> NDArray[np.float64]:
    """The sign matrix of the dominant entries, by majority over (t, h).

    Row i gets ±1 in the column that is most often the largest-|·| entry of row i
    of ``J[t, h]``, with the sign of the sum of that column's entries.

    Parameters
    ----------
    jacobians : array_like, shape (T, H, n, m)

    Returns
    -------
    ndarray, shape (n, m)
    """
    j = _jacobian_stack(jacobians)
    n, m = j.shape[-2:]
    jv = j[np.all(np.isfinite(j), axis=(-2, -1))]
    mag = np.abs(jv)
    col = np.argmax(mag, axis=-1)
    nonzero = np.max(mag, axis=-1) > 0
    out = np.zeros((n, m))
    for i in range(n):
        votes = np.bincount(col[nonzero[:, i], i], minlength=m)
        c = int(np.argmax(votes))
        out[i, c] = 1.0 if jv[:, i, c].sum() >= 0 else -1.0
    return out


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
    h = _horizon(horizon)
    n_steps, n = s.shape[0] - 1, s.shape[1]
    m = u.shape[1]
    q = _square(Q, n, "Q")
    r = _square(R, m, "R")
    w = (s - ref) @ q.T  # (T+1, n): Q e_{t'}
    sens = np.asarray(sensitivity, dtype=float)
    grad = u @ r.T
    if sens.ndim == 2:
        sign = check_sign_matrix(sens, n, m)
        csum = np.concatenate([np.zeros((1, n)), np.cumsum(w, axis=0)])  # csum[k] = Σ_{j<k} w_j
        t = np.arange(n_steps)
        hi = np.minimum(t + h, n_steps) + 1
        window = csum[hi] - csum[t + 1]  # Σ_{t'=t+1}^{min(t+H,T)} w_{t'}
        return grad + window @ sign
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
    """``G = (1/H) Σ_t φ(s_t, t) (∇_{u_t} J)ᵀ``, so that ``θ ← θ − α G``.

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
    phi = np.asarray(features, dtype=float)
    g = np.asarray(control_grads, dtype=float)
    if phi.ndim != 2:
        raise ValueError(f"features must have shape (T, d), got shape {phi.shape}")
    if g.ndim != 2 or g.shape[0] != phi.shape[0]:
        raise ValueError(f"control_grads must have shape ({phi.shape[0]}, m), got {g.shape}")
    if not np.all(np.isfinite(phi)):
        raise ValueError("features contains NaN or inf")
    out = phi.T @ g / _horizon(horizon)
    return apply_mask(out, mask)


def _estimate(states, controls, targets, features, sens, Q, R, horizon, mask):
    s, u, ref = _trajectory(states, controls, targets)
    phi = np.asarray(features, dtype=float)
    if phi.ndim != 2 or phi.shape[0] != u.shape[0]:
        raise ValueError(f"features must have shape ({u.shape[0]}, d), got shape {phi.shape}")
    g = control_gradients(s, u, ref, sens, Q, R, horizon)
    h = _horizon(horizon)
    mk = check_mask(mask, (phi.shape[1], u.shape[1]))
    terms = np.einsum("td,tm->tdm", phi, g) / h
    if mk is not None:
        terms[:, ~mk] = 0.0
    terms = terms.reshape(phi.shape[0], -1)
    n_steps = terms.shape[0]
    cost = step_costs(s[:-1], u, ref[:-1], Q, R)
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


def step_costs(
    states: ArrayLike, controls: ArrayLike, targets: ArrayLike, Q: ArrayLike, R: ArrayLike
) -> NDArray[np.float64]:
    """Step costs ``C_t = (s_t − s*_t)ᵀ Q (s_t − s*_t) + u_tᵀ R u_t``.

    Parameters
    ----------
    states, targets : array_like, shape (T, n)
    controls : array_like, shape (T, m)
    Q : array_like, shape (n, n) or (n,)
    R : array_like, shape (m, m) or (m,)

    Returns
    -------
    ndarray, shape (T,)
    """
    s = np.atleast_2d(np.asarray(states, dtype=float))
    u = np.atleast_2d(np.asarray(controls, dtype=float))
    e = s - np.atleast_2d(np.asarray(targets, dtype=float))
    q = _square(Q, s.shape[1], "Q")
    r = _square(R, u.shape[1], "R")
    return np.einsum("ti,ij,tj->t", e, q, e) + np.einsum("ti,ij,tj->t", u, r, u)


@dataclass(frozen=True)
class SignedDerivative:
    """PGSD gradient of one trajectory window (Algorithm 1, steps 2–3).

    Parameters
    ----------
    sign : array_like, shape (n, m)
        Signed derivative S.
    Q : array_like, shape (n, n) or (n,)
    R : array_like, shape (m, m) or (m,)
    horizon : int
        H.

    Notes
    -----
    ``__call__`` returns a :class:`GradientEstimate` whose ``gradient`` is
    ``vec(G)`` (row-major θ of shape (d, m)), ``per_sample`` the per-step terms
    ``vec(φ_t g_tᵀ)/H`` (T, d m) with unit ``weights`` (G is their sum),
    ``stderr`` ``√T`` times their spread (a rough scale: the terms are
    correlated), and ``value`` the window's cost Σ_{t<T} C_t.
    """

    sign: Any
    Q: Any
    R: Any
    horizon: int = 5

    def __post_init__(self) -> None:
        s = check_sign_matrix(self.sign)
        _square(self.Q, s.shape[0], "Q")
        _square(self.R, s.shape[1], "R")
        _horizon(self.horizon)

    def __call__(
        self,
        states: ArrayLike,
        controls: ArrayLike,
        targets: ArrayLike,
        features: ArrayLike,
        mask: ArrayLike | None = None,
    ) -> GradientEstimate:
        """Gradient from states (T+1, n), controls (T, m), targets (T+1, n), features (T, d)."""
        return _estimate(
            states, controls, targets, features, self.sign, self.Q, self.R, self.horizon, mask
        )


@dataclass(frozen=True)
class ModelGradient:
    """True (model-based) policy gradient: PGSD's formula with exact Jacobians for S.

    Parameters
    ----------
    Q, R, horizon
        As :class:`SignedDerivative`.
    closed_loop : bool
        Used by :func:`run_online` / :func:`run_episodic`: chain the closed-loop
        one-step Jacobians ``A_k + B_k θᵀ ∂φ/∂s`` (the sensitivity when the
        policy is followed) instead of the open-loop ``A_k``. The default is the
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
        _horizon(self.horizon)

    def __call__(
        self,
        states: ArrayLike,
        controls: ArrayLike,
        targets: ArrayLike,
        features: ArrayLike,
        jacobians: ArrayLike,
        mask: ArrayLike | None = None,
    ) -> GradientEstimate:
        """As :meth:`SignedDerivative.__call__` with ``jacobians`` (T, H, n, m) for S."""
        return _estimate(
            states, controls, targets, features, jacobians, self.Q, self.R, self.horizon, mask
        )
