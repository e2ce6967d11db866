"""The Girsanov (Radon–Nikodym) score of a path: Lemma 1 of the free-energy paper.

For dx = F(x, u(θ), t) dt + C dw (+ jumps whose rates and sizes do not depend on θ),

    s(θ) = Σ_k (J_θF_k)ᵀ (C_k C_kᵀ)⁺ C_k Δw_k = Σ_k (C_k⁺ J_θF_k)ᵀ Δw_k

(using (C Cᵀ)⁺ C = (C⁺)ᵀ). Under Euler–Maruyama this is exactly the score of the
discrete transition density, so estimators built on it are unbiased for the
discretised system. It exists only when every column of J_θF lies in the range
of C; otherwise the path measures are mutually singular and a
:class:`SingularMeasureError` is raised.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from fepg.sde import JumpDiffusion, Paths, Step

__all__ = [
    "RANGE_TOL",
    "SingularMeasureError",
    "ThetaJacobian",
    "casadi_theta_jacobian",
    "girsanov_score",
    "linear_policy_jacobian",
    "score_accumulator",
]

ThetaJacobian = Callable[[float, NDArray[np.float64], NDArray[np.float64] | None], np.ndarray]

RANGE_TOL = 1e-8
"""Relative size of the part of J_θF outside the range of C that counts as singular."""


class SingularMeasureError(ValueError):
    """J_θF has a column outside the range of C: the two path measures are singular."""


def _resolve_jacobian(model: JumpDiffusion, jacobian: ThetaJacobian | None) -> ThetaJacobian:
    """The θ-Jacobian of the drift: the user's, else the model's declared ``theta_jacobian``."""
    if not isinstance(model, JumpDiffusion):
        raise TypeError(f"model must be a JumpDiffusion, got {type(model).__name__}")
    if jacobian is not None:
        if not callable(jacobian):
            raise TypeError(f"jacobian must be callable (t, x, u) -> (K, n, P), got {jacobian!r}")
        return jacobian
    declared = getattr(model, "theta_jacobian", None)
    if declared is None:
        raise TypeError(
            f"{model.name} declares no theta_jacobian; pass jacobian=(t, x, u) -> (K, n, P), "
            "e.g. fepg.gradients.linear_policy_jacobian(...) or casadi_theta_jacobian(...)"
        )
    return declared


def _constant_pinv(model: JumpDiffusion):
    """(C, C⁺) for a constant additive C, computed once; None otherwise."""
    c = model.constant_diffusion
    if c is None:
        return None
    return c, np.linalg.pinv(c)


def _step_score(
    model: JumpDiffusion,
    jacobian: ThetaJacobian,
    t: float,
    x: NDArray[np.float64],
    u: NDArray[np.float64] | None,
    dw: NDArray[np.float64],
    *,
    check: bool = True,
    constant: tuple[NDArray, NDArray] | None = None,
    first: bool = False,
) -> NDArray[np.float64]:
    """Score increment (C⁺ J_θF)ᵀ Δw of one step, shape (K, P).

    Parameters
    ----------
    model : JumpDiffusion
    jacobian : callable
        ``(t, x, u) -> (K, n, P)``.
    t : float
    x : ndarray, shape (K, n)
    u : ndarray, shape (K, p), or None
    dw : ndarray, shape (K, m)
    check : bool
        Verify that J_θF lies in the range of C (raises SingularMeasureError).
    constant : (C, C⁺), optional
        Precomputed constant noise matrix and pseudo-inverse (additive noise).
    first : bool
        The first step of a run: also check the Jacobian finite (once per run).
    """
    jac = np.asarray(jacobian(t, x, u), dtype=float)
    k, n = x.shape
    if jac.ndim != 3 or jac.shape[:2] != (k, n):
        raise ValueError(f"jacobian must return shape ({k}, {n}, P), got {jac.shape}")
    if first and not np.all(np.isfinite(jac)):
        raise ValueError(f"jacobian (J_θF of {model.name}) returned NaN or inf at t = {t:.6g}")
    if constant is not None:
        c, c_pinv = constant
    else:
        c = model.diffusion_matrix(t, x)
        c_pinv = None
    if c.shape[-1] == 0:
        raise SingularMeasureError(
            f"{model.name} has no noise (m = 0): the Girsanov score does not exist; "
            "give the model exploration noise"
        )
    if c_pinv is None:
        c_pinv = np.linalg.pinv(c)  # (K, m, n)
    proj = c_pinv @ jac  # (K, m, P)
    if check:
        residual = jac - c @ proj
        scale = np.abs(jac).max() or 1.0
        bad = np.abs(residual).max(axis=(0, 1)) > RANGE_TOL * scale
        if bad.any():
            raise SingularMeasureError(
                f"columns {np.flatnonzero(bad).tolist()} of J_θF are not in the range of the "
                f"noise matrix C at t = {t:.6g}: θ moves the drift in a direction the noise "
                "does not reach, so the path measures are singular and no likelihood-ratio "
                "gradient exists (add noise in that direction, or differentiate pathwise)"
            )
    return np.einsum("kmp,km->kp", proj, dw)


def girsanov_score(
    model: JumpDiffusion,
    paths: Paths,
    *,
    jacobian: ThetaJacobian | None = None,
    until: int | None = None,
    per_step: bool = False,
) -> NDArray[np.float64]:
    """The Girsanov score of each path, Σ_k (J_θF_k)ᵀ (C_k C_kᵀ)⁺ C_k Δw_k.

    Parameters
    ----------
    model : JumpDiffusion
        The model the paths were simulated with (θ as when simulated).
    paths : Paths
        Simulated with ``save_at="all"`` and recorded noise.
    jacobian : callable, optional
        ``(t, x, u) -> (K, n, P)``; default the model's ``theta_jacobian``
        (declared linear structure, e.g. a movement primitive's G).
    until : int, optional
        Sum only the steps k < until (the causal score of a cost that depends on
        the path up to grid index ``until``).
    per_step : bool
        Return the increments, shape (K, N', P), instead of their sum.

    Returns
    -------
    ndarray, shape (K, P) (or (K, N', P) with ``per_step``)

    Notes
    -----
    Jumps: when jump rates and amplitudes do not depend on θ the jump part of the
    Radon–Nikodym derivative is 1, so the same score applies to jump diffusions
    (free-energy paper, Section V).
    """
    jac = _resolve_jacobian(model, jacobian)
    if not isinstance(paths, Paths):
        raise TypeError(
            f"paths must be a Paths (from fepg.sde.simulate), got {type(paths).__name__}"
        )
    if paths.noise is None:
        raise ValueError("paths must carry recorded noise (simulate with record_noise=True)")
    if paths.method != "euler":
        raise ValueError(
            f"the Girsanov score here is the score of the Euler–Maruyama transition density; "
            f"these paths were simulated with method={paths.method!r}, whose transitions "
            "differ (sub-steps, stages), so the estimator would be biased: simulate with "
            "method='euler'"
        )
    n_steps = paths.grid.size - 1
    if paths.x.shape[1] != n_steps + 1:
        raise ValueError("paths must store every time point (simulate with save_at='all')")
    if paths.u is None and model.takes_control:
        raise ValueError("the model takes a control but the paths have no recorded u")
    if until is not None and (isinstance(until, bool) or not isinstance(until, (int, np.integer))):
        raise TypeError(f"until must be an int grid index, got {until!r}")
    stop = n_steps if until is None else int(until)
    if not 0 <= stop <= n_steps:
        raise ValueError(f"until must lie in [0, {n_steps}], got {until!r}")
    n_params = _check_paths_fit(model, jac, paths)
    constant = _constant_pinv(model)
    increments = []
    for k in range(stop):
        u = None if paths.u is None else paths.u[:, k]
        increments.append(
            _step_score(
                model, jac, paths.grid[k], paths.x[:, k], u, paths.dW[:, k],
                constant=constant, first=k == 0,
            )
        )  # fmt: skip
    if not increments:
        increments = [np.zeros((paths.n_paths, n_params))]
    out = np.stack(increments, axis=1)
    if not np.all(np.isfinite(out)):
        raise ValueError(
            f"the Girsanov score of {model.name} is NaN or inf: jacobian (J_θF) or the noise "
            "matrix C returned NaN or inf along the paths"
        )
    return out if per_step else out.sum(axis=1)


def _check_paths_fit(model: JumpDiffusion, jac: ThetaJacobian, paths: Paths) -> int:
    """Refuse paths of another model, naming both; return the number of parameters P.

    The Jacobian and the model's coefficients are evaluated once, on the first states.
    """
    x0 = paths.x[:, 0]
    u0 = None if paths.u is None else paths.u[:, 0]
    n, m, q = x0.shape[1], paths.dW.shape[2], paths.dN.shape[2]
    p = 0 if u0 is None else u0.shape[1]
    held = (
        f"paths with n = {n} states, m = {m} Brownian motions, p = {p} controls, q = {q} counters"
    )
    try:  # a shape mismatch is the paths' fault; a TypeError is a bug of the Jacobian
        j0 = jac(paths.grid[0], x0, u0)
    except (ValueError, IndexError) as exc:
        raise ValueError(f"{held} do not fit the model {model.name}: {exc}") from None
    try:
        dims = model.probe(paths.grid[0], x0, u0 if model.takes_control else None)
    except (ValueError, TypeError, IndexError) as exc:
        raise ValueError(f"{held} do not fit the model {model.name}: {exc}") from None
    j0 = np.asarray(j0, dtype=float)
    if j0.ndim != 3 or j0.shape[:2] != x0.shape:
        raise ValueError(f"jacobian must return shape ({x0.shape[0]}, {n}, P), got {j0.shape}")
    if (dims.m, dims.q) != (m, q):
        raise ValueError(
            f"{held} do not fit the model {model.name}, which has m = {dims.m} Brownian motions "
            f"and q = {dims.q} counters: were the paths simulated with another model?"
        )
    return j0.shape[2]


def score_accumulator(
    model: JumpDiffusion, jacobian: ThetaJacobian | None = None
) -> Callable[[Step], NDArray[np.float64]]:
    """An ``accumulate`` function for :func:`fepg.sde.simulate` that sums the score on the fly.

    ``simulate(..., accumulate={"score": score_accumulator(model)})`` gives the
    score in ``paths.totals["score"]`` without storing the paths. Use it with
    ``method="euler"`` only: the score is that of the Euler transition density
    (nothing here checks the method, unlike :func:`girsanov_score`).

    Parameters
    ----------
    model : JumpDiffusion
        The model that will be simulated (θ as when simulated).
    jacobian : callable, optional
        ``(t, x, u) -> (K, n, P)``; default the model's ``theta_jacobian``.

    Returns
    -------
    callable
        ``accumulate(step: Step) -> ndarray (K, P)``: the step's score increment
        ``(C⁺ J_θF)ᵀ Δw``; it raises :class:`SingularMeasureError` when J_θF
        leaves the range of C (or the model has no noise).

    Raises
    ------
    TypeError
        If no ``jacobian`` is given and the model declares no ``theta_jacobian``.
    """
    jac = _resolve_jacobian(model, jacobian)
    constant = _constant_pinv(model)

    def accumulate(step: Step) -> NDArray[np.float64]:
        return _step_score(
            model, jac, step.t, step.x, step.u, step.dW, constant=constant, first=step.k == 0
        )

    return accumulate


def linear_policy_jacobian(
    control_jacobian: Callable[[float, NDArray, NDArray], np.ndarray],
    features: Callable[[float, NDArray], np.ndarray],
) -> ThetaJacobian:
    """J_θF = (∂F/∂u) Φ for a control-affine drift with a linear policy u = Φ(t, x) θ.

    Parameters
    ----------
    control_jacobian : callable
        ``(t, x, u) -> (K, n, p)``, ∂F/∂u (B(x, t) for a control-affine drift).
    features : callable
        ``(t, x) -> (K, p, P)``, Φ with u = Φ θ.

    Returns
    -------
    callable
        ``theta_jacobian(t, x, u) -> (K, n, P)``, J_θF = (∂F/∂u) Φ, for
        :func:`girsanov_score`.
    """

    def jacobian(t, x, u):
        b = np.asarray(control_jacobian(t, x, u), dtype=float)
        phi = np.asarray(features(t, x), dtype=float)
        k, n = x.shape
        if b.ndim != 3 or b.shape[:2] != (k, n):  # O(1) checks: called on every step
            raise ValueError(f"control_jacobian must return shape ({k}, {n}, p), got {b.shape}")
        if phi.ndim != 3 or phi.shape[:2] != (k, b.shape[2]):
            raise ValueError(f"features must return shape ({k}, {b.shape[2]}, P), got {phi.shape}")
        return b @ phi

    return jacobian


def casadi_theta_jacobian(fun, theta: NDArray[np.float64]) -> ThetaJacobian:
    """θ-Jacobian of a drift written with CasADi, by symbolic differentiation.

    Parameters
    ----------
    fun : casadi.Function
        ``fun(t, x, u, theta) -> F`` with x (n,), u (p,) (may be empty, p = 0),
        theta (P,) and F (n,), scalar t. Called with ``u=None`` (no policy) the
        Jacobian is evaluated at u = 0.
    theta : ndarray, shape (P,)
        The parameters at which to differentiate.

    Returns
    -------
    callable
        ``(t, x, u) -> (K, n, P)``, evaluated for all K paths in one mapped call.
    """
    import casadi as ca

    if not isinstance(fun, ca.Function) or fun.n_in() != 4:
        raise TypeError("fun must be a casadi.Function of (t, x, u, theta)")
    theta = np.asarray(theta, dtype=float).ravel()
    if theta.size != fun.size1_in(3):
        raise ValueError(
            f"theta has {theta.size} entries but fun's theta input has {fun.size1_in(3)}"
        )
    t_sym = ca.SX.sym("t")
    x_sym = ca.SX.sym("x", fun.size1_in(1))
    u_sym = ca.SX.sym("u", fun.size1_in(2))
    th_sym = ca.SX.sym("theta", fun.size1_in(3))
    jac = ca.jacobian(fun(t_sym, x_sym, u_sym, th_sym), th_sym)
    jac_fun = ca.Function("jac_theta", [t_sym, x_sym, u_sym, th_sym], [jac])
    n, n_params = fun.size1_in(1), fun.size1_in(3)
    cache: dict[int, object] = {}

    def jacobian(t, x, u):
        k = x.shape[0]
        if k not in cache:
            cache[k] = jac_fun.map(k)
        uu = np.zeros((k, fun.size1_in(2))) if u is None else u
        out = cache[k](t, x.T, uu.T, np.repeat(theta[:, None], k, axis=1))
        # mapped outputs are stacked column-wise: (n, P * K)
        return np.asarray(out).reshape(n, k, n_params).transpose(1, 0, 2)

    return jacobian
