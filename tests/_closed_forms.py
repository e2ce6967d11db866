"""Closed-form solutions and small numerical helpers for the discretisation tests.

Everything here is written from the mathematics (DESIGN.md §1), not from fepg's
code, so that the tests compare fepg against an independent derivation.
"""

from __future__ import annotations

import numpy as np


# -- fitting -------------------------------------------------------------------
def loglog_slope(h, err) -> float:
    """Least-squares slope of log(err) against log(h)."""
    slope, _ = np.polyfit(np.log(np.asarray(h)), np.log(np.asarray(err)), 1)
    return float(slope)


def strong_errors(h, per_path, p=1, offset=0.0, n_groups=20):
    """Strong errors (E|e|^p + offset)^(1/p) per step size, their log-log slope and its SE.

    Parameters
    ----------
    h : array_like, shape (L,)
        Step sizes.
    per_path : ndarray, shape (L, K)
        x_h − x_ref of every path at every step size (same paths at all levels).
    p : {1, 2}
        Mean absolute (p = 1) or root-mean-square (p = 2) error.
    offset : float
        Added to E|e|^p before the root (the known residual variance of a reference).
    n_groups : int
        The paths are split into this many groups for a delete-one-group jackknife
        of the slope: its Monte Carlo standard error.

    Returns
    -------
    err : ndarray, shape (L,)
    slope, slope_se : float
    """
    per_path = np.abs(np.asarray(per_path)) ** p

    def fit(rows):
        err = (per_path[:, rows].mean(axis=1) + offset) ** (1.0 / p)
        return err, loglog_slope(h, err)

    err, slope = fit(slice(None))
    groups = np.array_split(np.arange(per_path.shape[1]), n_groups)
    loo = np.array([fit(np.setdiff1d(np.arange(per_path.shape[1]), g))[1] for g in groups])
    se = np.sqrt((n_groups - 1) / n_groups * np.sum((loo - loo.mean()) ** 2))
    return err, slope, float(se)


# -- geometric Brownian motion -------------------------------------------------
def gbm_exact(x0, a, b, T, dW):
    """x_T of dx_i = a_i x_i dt + Σ_j b_ij x_i dW_j from the recorded increments.

    x_T,i = x0_i exp((a_i − ½ Σ_j b_ij²) T + Σ_j b_ij W_j(T)), with W(T) = Σ_k dW_k.

    Parameters
    ----------
    x0, a : array_like, shape (n,)
    b : array_like, shape (n, m)
    T : float
    dW : ndarray, shape (K, N, m)

    Returns
    -------
    ndarray, shape (K, n)
    """
    b = np.atleast_2d(np.asarray(b, dtype=float))
    w_T = dW.sum(axis=1)  # (K, m)
    expo = (np.asarray(a) - 0.5 * (b**2).sum(axis=1)) * T + w_T @ b.T
    return np.asarray(x0) * np.exp(expo)


# -- Ornstein–Uhlenbeck dx = −a x dt + σ dw ------------------------------------
def ou_exact_moments(x0, a, sigma, T):
    """Mean and variance of the exact x_T: x0 e^{−aT}, σ²(1 − e^{−2aT})/(2a)."""
    return x0 * np.exp(-a * T), sigma**2 * (1.0 - np.exp(-2.0 * a * T)) / (2.0 * a)


def ou_em_moments(x0, a, sigma, T, N):
    """Exact mean and variance of the Euler–Maruyama chain after N steps of h = T/N.

    x_{k+1} = r x_k + σ ΔW_k with r = 1 − a h is linear-Gaussian, so
    E x_N = x0 r^N and Var x_N = σ² h Σ_{k<N} r^{2k} = σ² h (1 − r^{2N}) / (1 − r²).
    """
    h = T / N
    r = 1.0 - a * h
    return x0 * r**N, sigma**2 * h * (1.0 - r ** (2 * N)) / (1.0 - r**2)


def ou_exact_given_increments(x0, a, sigma, t, dW):
    """E[x_T | the increments dW on grid t] for the exact OU solution, and the residual sd.

    x_T = x0 e^{−aT} + σ ∫ g(s) dW(s) with g(s) = e^{−a(T−s)}. Given the increment
    ΔW_k of step [t_k, t_{k+1}], the integral over the step has conditional mean
    ḡ_k ΔW_k with ḡ_k the average of g over the step; the remainder is a centred
    Gaussian independent of *all* the increments, with variance
    σ² Σ_k ∫ (g − ḡ_k)² ds. Hence for any scheme driven by these increments,
    E|scheme − x_T|² = E|scheme − ref|² + resid_sd², exactly.

    Parameters
    ----------
    x0, a, sigma : float
    t : ndarray, shape (N+1,)
    dW : ndarray, shape (K, N, 1)

    Returns
    -------
    ref : ndarray, shape (K,)
    resid_sd : float
    """
    T = t[-1] - t[0]
    lo, hi = t[:-1] - t[0], t[1:] - t[0]
    h = hi - lo
    # ∫_lo^hi e^{−a(T−s)} ds and ∫_lo^hi e^{−2a(T−s)} ds
    int_g = (np.exp(-a * (T - hi)) - np.exp(-a * (T - lo))) / a
    int_g2 = (np.exp(-2 * a * (T - hi)) - np.exp(-2 * a * (T - lo))) / (2 * a)
    g_bar = int_g / h
    ref = x0 * np.exp(-a * T) + sigma * dW[:, :, 0] @ g_bar
    resid_var = sigma**2 * np.sum(int_g2 - g_bar**2 * h)
    return ref, float(np.sqrt(max(resid_var, 0.0)))


# -- Merton jump diffusion -----------------------------------------------------
def merton_exact(x0, a, b, T, dW, events, n_paths):
    """x_T = x0 exp((a − b²/2)T + b W_T) Π_j Y_j from the recorded path and marks.

    Parameters
    ----------
    x0, a, b, T : float
    dW : ndarray, shape (K, N, 1)
    events : JumpEvents
        ``path`` and ``mark`` of every jump (a jump multiplies x by its mark Y).
    n_paths : int

    Returns
    -------
    ndarray, shape (K,)
    """
    log_jumps = np.bincount(events.path, weights=np.log(events.mark), minlength=n_paths)
    return x0 * np.exp((a - 0.5 * b**2) * T + b * dW[:, :, 0].sum(axis=1) + log_jumps)


def merton_mean(x0, a, lam, T, mu, delta):
    """E x_T = x0 exp(aT + λT(E[Y] − 1)) with Y ~ LogNormal(μ, δ²), E[Y] = e^{μ + δ²/2}."""
    return x0 * np.exp(a * T + lam * T * (np.exp(mu + 0.5 * delta**2) - 1.0))


# -- iterated Itô integrals on a coarser grid ---------------------------------
def coarsen_iterated(dW, iterated, factor):
    """Iterated Itô integrals I_(i,j) = ∫∫ dW_i dW_j (i inner) over coarse steps.

    Over a coarse step made of fine steps b = 1..f,
    I_(i,j) = Σ_b I_(i,j)(b) + Σ_{a<b} ΔW_i(a) ΔW_j(b): split ∫ (W_i(s) − W_i(T_0)) dW_j(s)
    at the fine grid points. Exact whenever the fine I are exact.

    Parameters
    ----------
    dW : ndarray, shape (K, N, m)
    iterated : ndarray, shape (K, N, m, m)
        The fine I_(i,j).
    factor : int, divides N

    Returns
    -------
    ndarray, shape (K, N // factor, m, m)
    """
    k, n_steps, m = dW.shape
    nc = n_steps // factor
    dw = dW.reshape(k, nc, factor, m)
    before = np.cumsum(dw, axis=2) - dw  # Σ_{a<b} ΔW(a) inside the coarse step
    cross = np.einsum("kcbi,kcbj->kcij", before, dw)
    return iterated.reshape(k, nc, factor, m, m).sum(axis=2) + cross


# -- OU with multiplicative jumps: dx = −a x dt + σ dw + x (Y − 1) dP ------------
def ou_jumps_exact_given_noise(x0, a, sigma, noise):
    """E[x_T | recorded noise] and the conditional residual variance, per path.

    Between jumps x is OU, a jump maps x(τ−) to Y x(τ−), so
    x_T = x0 e^{−aT} P(0) + σ ∫ g(s) dW(s),  g(s) = e^{−a(T−s)} P(s),
    with P(s) the product of the marks of the jumps after s. Split [0, T] at the
    grid points and the jump times: on each piece [u, v] P is constant and the
    Brownian increment is recorded (``dW`` and the events' ``w_offset``). Given
    these increments the integral over a piece has mean ḡ ΔW (ḡ the average of
    g over the piece) and an independent Gaussian remainder of variance
    ∫ (g − ḡ)² ds. So E|scheme − x_T|² = E|scheme − ref|² + E[resid_var] for
    any scheme that uses only the recorded noise.

    Parameters
    ----------
    x0, a, sigma : float
    noise : Noise
        With ``dW`` (K, N, 1) and jump ``events`` (marks are the factors Y).

    Returns
    -------
    ref, resid_var : ndarray, shape (K,)
    """
    t = noise.t
    T = t[-1] - t[0]
    dW = noise.dW[:, :, 0]
    k_paths, n_steps = dW.shape
    ev = noise.events
    order = np.lexsort((ev.time, ev.step, ev.path))
    path, step, time = ev.path[order], ev.step[order], ev.time[order] - t[0]
    log_y, w_off = np.log(ev.mark[order]), ev.w_offset[order, 0]

    def piece(lo, hi):  # ∫ g/P and ∫ (g/P)² over [lo, hi] (times from t[0])
        ig = (np.exp(-a * (T - hi)) - np.exp(-a * (T - lo))) / a
        ig2 = (np.exp(-2 * a * (T - hi)) - np.exp(-2 * a * (T - lo))) / (2 * a)
        return ig, ig2

    # log P on each step from jumps in *later* steps
    per_step = np.zeros((k_paths, n_steps))
    np.add.at(per_step, (path, step), log_y)
    later = np.cumsum(per_step[:, ::-1], axis=1)[:, ::-1] - per_step
    # whole steps: treat every step as one piece with P from later steps, then
    # correct the steps that contain jumps piece by piece
    lo, hi = t[:-1] - t[0], t[1:] - t[0]
    ig, ig2 = piece(lo, hi)
    p_step = np.exp(later)
    mean_terms = p_step * (ig / (hi - lo)) * dW
    var_terms = p_step**2 * (ig2 - ig**2 / (hi - lo))
    has = np.zeros((k_paths, n_steps), dtype=bool)
    has[path, step] = True
    mean_terms[has] = 0.0
    var_terms[has] = 0.0
    ref = x0 * np.exp(-a * T + later[:, 0] + per_step[:, 0]) + sigma * mean_terms.sum(axis=1)
    resid = sigma**2 * var_terms.sum(axis=1)
    if len(ev) == 0:
        return ref, resid
    # pieces of the steps with jumps: one piece ends at each event, one at the step's end
    new = np.ones(path.size, dtype=bool)
    new[1:] = (path[1:] != path[:-1]) | (step[1:] != step[:-1])
    last = np.append(new[1:], True)
    # Σ log Y over the events at or after this one in the same step
    incl = np.cumsum(log_y[::-1])[::-1]
    after_step = np.append(incl[1:], 0.0)[last]  # Σ log Y after each step's last event
    suffix = incl - np.repeat(after_step, np.diff(np.append(np.flatnonzero(new), path.size)))
    lo_e = np.where(new, lo[step], np.append(0.0, time[:-1]))
    w_prev = np.where(new, 0.0, np.append(0.0, w_off[:-1]))
    pieces = (
        (path, lo_e, time, w_off - w_prev, np.exp(later[path, step] + suffix)),
        # the final piece [last event, t_{k+1}] of each step with jumps
        (
            path[last],
            time[last],
            hi[step[last]],
            dW[path[last], step[last]] - w_off[last],
            np.exp(later[path[last], step[last]]),
        ),
    )
    for rows, u, v, dw_piece, p in pieces:
        ig, ig2 = piece(u, v)
        length = v - u
        safe = np.where(length > 0, length, 1.0)  # an empty piece has ig = ig2 = ΔW = 0
        ref += np.bincount(rows, sigma * p * ig / safe * dw_piece, k_paths)
        resid += np.bincount(rows, sigma**2 * p**2 * np.maximum(ig2 - ig**2 / safe, 0.0), k_paths)
    return ref, resid
