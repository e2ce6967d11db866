"""Validation of a sign matrix S against exact Jacobians (PGSD paper, Theorem 1).

:func:`validate_sign_matrix` fits the decomposition ``∂s_{t+h+1}/∂u_t = D (S + E_{t,h})``
to exact (e.g. CasADi) multi-step Jacobians and reports ε = max ‖E‖₂, the fraction of
dominant entries that S gets right and the fraction of S's own entries whose sign the
exact Jacobian shares; :meth:`SignValidation.summary` says whether ε is small enough for
Theorem 1's bound to certify PGSD's direction. :func:`dominant_sign_matrix` reads the
majority sign matrix off the Jacobians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde.checks import flag, positive

from ._signed import check_sign_matrix

__all__ = ["SignValidation", "dominant_sign_matrix", "validate_sign_matrix"]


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
    sign : ndarray, shape (n, m), optional
        The S that was validated (gives :attr:`acceptable_epsilon` and
        :attr:`uncertified_epsilon`); None for a result built without it.

    Notes
    -----
    ``str(validation)`` is :meth:`summary`; what ε means and which values are
    acceptable is explained in :func:`validate_sign_matrix`.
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
    sign: NDArray[np.float64] | None = None

    @property
    def per_horizon(self) -> bool:
        """Whether D was fitted per horizon step (``scale`` of shape (H, n))."""
        return np.ndim(self.scale) == 2

    @property
    def acceptable_epsilon(self) -> float:
        """``√(min_j c_j)``, c_j the number of states S assigns to control j (controls used).

        The smallest non-zero singular value of S: below it, Theorem 1's bound makes
        PGSD's direction a descent direction for every tracking error in the range of
        S (every error when each control has one state); see
        :func:`validate_sign_matrix`. NaN without ``sign``.
        """
        if self.sign is None:
            return float("nan")
        c = np.count_nonzero(self.sign, axis=0)
        return float(np.sqrt(c[c > 0].min()))

    @property
    def uncertified_epsilon(self) -> float:
        """``‖S‖₂ = √(max_j c_j)``: from it on, the bound certifies no error at all.

        NaN without ``sign``.
        """
        if self.sign is None:
            return float("nan")
        return float(np.sqrt(np.count_nonzero(self.sign, axis=0).max()))

    @property
    def acceptable(self) -> bool | None:
        """``ε < acceptable_epsilon`` with one D for all h; None when that test does not apply.

        None with ``per_horizon`` scales (no single re-weighted cost exists, so Theorem 1
        says nothing of that ε) and without ``sign``.
        """
        if self.sign is None or self.per_horizon:
            return None
        return bool(self.epsilon < self.acceptable_epsilon)

    def summary(self) -> str:
        """A few lines: ε with its thresholds and verdict, the median, the sign fractions.

        Returns
        -------
        str
            The verdict is "acceptable" when ``ε < acceptable_epsilon``, "partly
            certified" when ``acceptable_epsilon <= ε < uncertified_epsilon``, and "not
            certified" from ``uncertified_epsilon`` on (the criterion of
            :func:`validate_sign_matrix`).
        """
        n_steps, horizon, n, m = self.error.shape
        lines = [
            f"sign matrix validation: n = {n} states, m = {m} controls, T = {n_steps} "
            f"steps, H = {horizon}" + (", D per horizon step" if self.per_horizon else ""),
            f"  ε = max ‖E_t,h‖₂ = {self.epsilon:.3g} (median {self.median:.3g}, "
            f"‖J − DS‖_F/‖J‖_F = {self.relative_error:.3g})",
        ]
        if self.sign is None:
            lines.append("  verdict: unknown (S not recorded)")
        elif self.per_horizon:
            lines.append(
                "  verdict: none (with D per horizon step no single re-weighted cost exists, "
                "so Theorem 1 does not apply; validate with per_horizon=False)"
            )
        else:
            lo, hi = self.acceptable_epsilon, self.uncertified_epsilon
            one_each = bool(np.all(np.count_nonzero(self.sign, axis=0) == 1))
            if self.epsilon < lo:
                verdict = (
                    f"acceptable: ε < {lo:.3g} = √(min states per control); PGSD's direction "
                    "is a descent direction of the re-weighted cost for every tracking error "
                    "in the range of S"
                    + (" (every error: one state per control)" if one_each else "")
                )
            elif self.epsilon < hi:
                verdict = (
                    f"partly certified: {lo:.3g} <= ε < ‖S‖₂ = {hi:.3g}; only some errors in "
                    "the range of S are certified"
                )
            else:
                verdict = (
                    f"not certified: ε >= ‖S‖₂ = {hi:.3g}; Theorem 1's bound certifies the "
                    "direction for no tracking error (PGSD may still work: the bound is a "
                    "worst case over (t, h))"
                )
            lines.append(f"  verdict: {verdict}")
        lines.append(
            f"  dominant entries on S: {100 * self.sign_fraction:.1f} %; S's entries with "
            f"the Jacobian's sign: {100 * self.support_sign_fraction:.1f} %"
        )
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()


def _jacobian_stack(jacobians: ArrayLike) -> NDArray[np.float64]:
    j = np.asarray(jacobians, dtype=float)
    if j.ndim != 4:
        raise ValueError(
            f"jacobians must have shape (T, H, n, m) (from multi_step_jacobians), got {j.shape}"
        )
    if not np.any(np.all(np.isfinite(j), axis=(-2, -1))):
        raise ValueError("jacobians has no finite (t, h) entry")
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

    **What ε measures.** ``E_{t,h}`` is the part of the exact Jacobian that S does not
    describe once each state's scale d_i is divided out: the other controls' influence
    on a state, and the change of the scale over t and h. Its size is relative to S,
    whose entries are ±1: ``‖E_{t,h}‖₂ = 1`` is an error as large as S's own entries.
    ε is its largest value over the trajectory and the horizon, Theorem 1's
    ``‖E_{t,t'}‖₂ <= ε``.

    **Why it matters.** With ``w_{t'} = Q (s_{t'} − s*_{t'})``, PGSD's gradient for
    u_t is ``g_t = Σ_{t'} Sᵀ w_{t'} + R u_t``, and the exact gradient of the cost with Q
    replaced by ``D⁻¹Q`` (Q diagonal; Theorem 1's re-weighted cost J̃) is
    ``Σ_{t'} (S + E_{t,t'})ᵀ w_{t'} + R u_t = g_t + Σ_{t'} E_{t,t'}ᵀ w_{t'}``. Their
    difference is at most ``ε Σ_{t'} ‖w_{t'}‖``, hence Theorem 1's ``‖∇J̃‖ <= O(ε)`` at
    the point PGSD converges to; and g_t is a descent direction of J̃ (positive inner
    product with ∇J̃) whenever ``ε Σ_{t'} ‖w_{t'}‖ < ‖g_t‖``. For a tracking error that
    keeps its direction w over the horizon, and leaving out the R term, that is
    ``ε < ‖Sᵀw‖ / ‖w‖``. With c_j the number of states S assigns to control j, this
    ratio lies in ``[√(min_j c_j), √(max_j c_j)]`` for w in the range of S (errors that
    agree, with S's signs, on the states of each control), and in
    ``[0, √(max_j c_j)]`` for all w (it is 0 for errors whose terms cancel in Sᵀw).

    **Which values to accept.** ``ε < √(min_j c_j)`` (``acceptable_epsilon``; 1 when each
    control has one state, then for every error): acceptable, the bound certifies
    every error in the range of S. From ``‖S‖₂ = √(max_j c_j)`` on
    (``uncertified_epsilon``) it certifies none. The bound is a worst case over (t, h),
    so PGSD can still work above it; ``median`` and ``support_sign_fraction`` then say
    whether the violation is rare and whether S at least gets the signs right.
    :meth:`SignValidation.summary` prints this verdict.

    **Values ε cannot go below.** A state that u_t does not move by step t + h + 1 has a
    zero row in ``J_{t,h}``, so that row of E is ``−S_i`` and ``‖E_{t,h}‖₂ >= 1``. Under
    the explicit Euler step a position row of ``∂s_{t+1}/∂u_t`` is zero (the control
    reaches a position through its velocity, one step later), so ε >= 1 for any S that
    assigns a position to a control, e.g. ε = 1 exactly for a pendulum of constant
    inertia with S = (1, 1)ᵀ and H = 1; the
    semi-implicit step has no such zero row.

    ``per_horizon=True`` fits one D per h, which absorbs the growth of the position rows
    with h; no single re-weighted cost corresponds to it, so its ε describes the fit of
    S and not Theorem 1's condition (``acceptable`` is None).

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
        Its :meth:`~SignValidation.summary` (also ``str(result)``) gives ε with the
        thresholds above and the verdict.
    """
    j = _jacobian_stack(jacobians)
    n, m = j.shape[-2:]
    s = check_sign_matrix(sign, n, m)
    min_scale, per_horizon = positive(min_scale, "min_scale"), flag(per_horizon, "per_horizon")
    valid = np.all(np.isfinite(j), axis=(-2, -1))  # (T, H)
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
        sign=s,
    )


def dominant_sign_matrix(jacobians: ArrayLike) -> NDArray[np.float64]:
    """The sign matrix of the dominant entries, by majority over (t, h).

    Row i gets ±1 in the column that is most often the largest-``|·|`` entry of row i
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
