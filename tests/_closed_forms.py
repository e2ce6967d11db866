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
def coarsen_iterated(dW, I, factor):
    """Iterated Itô integrals I_(i,j) = ∫∫ dW_i dW_j (i inner) over coarse steps.

    Over a coarse step made of fine steps b = 1..f,
    I_(i,j) = Σ_b I_(i,j)(b) + Σ_{a<b} ΔW_i(a) ΔW_j(b): split ∫ (W_i(s) − W_i(T_0)) dW_j(s)
    at the fine grid points. Exact whenever the fine I are exact.

    Parameters
    ----------
    dW : ndarray, shape (K, N, m)
    I : ndarray, shape (K, N, m, m)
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
    return I.reshape(k, nc, factor, m, m).sum(axis=2) + cross
