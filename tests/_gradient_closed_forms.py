"""Closed forms for the gradient tests, derived here from the mathematics, not from fepg.

Every function states its derivation. The tests compare fepg's Monte Carlo
estimators (:mod:`fepg.gradients`) against these numbers, and the
self-consistency test in ``test_gradients_closed_form.py`` checks the
derivations against finite differences and numerical quadrature.

A. Gaussian quadratic moment generating function
------------------------------------------------
For x ~ N(m, s²) and a real c with 1 − c s² > 0,

    E[exp(c x²/2)] = ∫ exp(c x²/2 − (x − m)²/(2 s²)) dx / √(2π s²).

Complete the square: the exponent is −(1 − c s²)/(2 s²) · (x − m/(1 − c s²))²
+ c m²/(2 (1 − c s²)), so the integral is (1 − c s²)^{−1/2} exp(c m²/(2(1 − c s²))),
and it is +∞ when 1 − c s² ≤ 0. Hence

    log E[exp(c x²/2)] = −½ log(1 − c s²) + c m²/(2 (1 − c s²)),
    ∂/∂m of it          =  c m / (1 − c s²).

With L = ½ q x_T² and x_T ~ N(m(θ), s²) (s² not depending on θ):

- risk seeking, c = −ρ q:  log E[e^{−ρL}] = −½ log(1 + ρ q s²) − ρ q m²/(2(1 + ρ q s²)),
  ξ = −(1/ρ) log E[e^{−ρL}],  ∇ξ = q m m′ / (1 + ρ q s²);
- risk averse, c = +ρ q (exists while 1 − ρ q s² > 0):
  ξ⁺ = (1/ρ) log E[e^{ρL}] = −log(1 − ρ q s²)/(2ρ) + q m²/(2(1 − ρ q s²)),
  ∇ξ⁺ = q m m′ / (1 − ρ q s²);
- expected cost: E[L] = ½ q (m² + s²),  ∇E[L] = q m m′ (the ρ → 0 limit of both).

(The self-normalised estimator of ξ⁺ has finite variance only while
E[e^{2ρL}] < ∞, i.e. 2 ρ q s² < 1; its delta-method standard error needs
E[e^{4ρL}] < ∞, i.e. 4 ρ q s² < 1. The tests stay inside that region.)

B. Ornstein–Uhlenbeck with a constant control θ
-----------------------------------------------
dx = (−a x + θ) dt + σ dw, x(0) = x0.

Continuous: x_T = x0 e^{−aT} + θ (1 − e^{−aT})/a + σ ∫ e^{−a(T−t)} dw, so
m = x0 e^{−aT} + θ (1 − e^{−aT})/a, m′(θ) = (1 − e^{−aT})/a,
s² = σ² (1 − e^{−2aT})/(2a).

Euler–Maruyama with h = T/N, α = 1 − a h:  x_{k+1} = α x_k + θ h + σ Δw_k, so
x_N = α^N x0 + θ h Σ_{j<N} α^j + σ Σ_k α^{N−1−k} Δw_k is Gaussian with
m_N = α^N x0 + θ h Σ_{j<N} α^j,  m_N′ = h Σ_{j<N} α^j,  s_N² = σ² h Σ_{j<N} α^{2j}.
(Both reduce to m = x0 + θT, s² = σ²T at a = 0.) Each transition is
N(α x_k + θ h, σ² h), whose θ-score is (x_{k+1} − α x_k − θ h) h/(σ² h) = Δw_k/σ:
the discrete Girsanov score Σ_k Δw_k/σ is the exact score of the chain, so the
estimators are unbiased (likelihood ratio) or consistent (free energy) for m_N, s_N²,
and the gap to the continuous values is pure discretisation error, O(h)
(α^N = e^{−aT}(1 + O(h))).

C. Compound Poisson jumps not depending on θ (no −a x term)
-----------------------------------------------------------
dx = θ dt + σ dw + J dP, P Poisson with rate λ, jump sizes J_i ~ N(μ_J, σ_J²)
i.i.d. (σ_J = 0: constant jumps). Since neither drift nor jumps depend on x,
Euler–Maruyama is exact: x_T = x0 + θ T + σ W_T + Σ_{i ≤ n} J_i with n ~ Pois(λT).
Given n, x_T ~ N(m_n, s_n²), m_n = x0 + θT + n μ_J, s_n² = σ²T + n σ_J², m_n′ = T.
Conditioning on n (the jumps are independent of W),

    E[e^{−ρL}] = Σ_n π_n Z_n,   π_n = Pois(n; λT),   Z_n = E[e^{−ρL} | n] from A,
    ∇ξ = −(1/ρ) Σ_n π_n ∂Z_n / Σ_n π_n Z_n = Σ_n p_n q m_n T/(1 + ρ q s_n²),
    p_n = π_n Z_n / Σ_j π_j Z_j   (the posterior of n under Q).

Risk averse: replace −ρ by +ρ. Then Z_n⁺ = E[e^{ρL} | n] needs 1 − ρ q s_n² > 0, false
for large n when σ_J > 0; and for constant jumps (σ_J = 0, μ_J ≠ 0) Z_n⁺ grows like
exp(ρ q μ_J² n² / (2(1 − ρ q σ² T))) while π_n decays only like 1/n!, so the series
diverges. Hence ξ⁺ = +∞ for any non-trivial compound Poisson jumps with a quadratic
cost (a truncated sum would give a meaningless finite number).
Expected cost: E[x_T] = x0 + θT + λTμ_J, Var[x_T] = σ²T + λT(μ_J² + σ_J²),
E[L] = ½ q (E[x_T]² + Var[x_T]), ∇E[L] = q T E[x_T]. The jump part of the
Radon–Nikodym derivative is 1 (rates and sizes do not depend on θ), so the score
is Σ_k Δw_k/σ as without jumps.

D. Feedback gain of a scalar LQ problem
---------------------------------------
dx = (a x + b u) dt + σ dw, u = k x (θ = k), cost
L = Σ_{j<N} (q x_j² + r u_j²) h + ½ q_T x_N²  (continuous: ∫ (q x² + r u²) dt + ½ q_T x_T²).

The drift depends on k through u, J_kF = ∂F/∂u · ∂u/∂k = b x, and the cost depends on
k directly: ∂L/∂k |_path = Σ_j 2 r k x_j² h = Σ_j 2 r u_j x_j h. The EM transition is
N(c_h x_j, σ² h), c_h = 1 + (a + b k) h, with k-score b x_j Δw_j/σ — again the
library's (C⁺ J_kF)ᵀ Δw — so ∇E[L] = E[∂L/∂k] + E[L s] exactly for the chain.

Discrete moments: P_j = E[x_j²] obeys P_{j+1} = c_h² P_j + σ² h, P_0 = x0²;
differentiating the recursion, P′_{j+1} = 2 c_h (b h) P_j + c_h² P′_j, P′_0 = 0, and
E[L] = (q + r k²) h Σ_{j<N} P_j + ½ q_T P_N,
dE[L]/dk = 2 r k h Σ_{j<N} P_j + (q + r k²) h Σ_{j<N} P′_j + ½ q_T P′_N.

Continuous: x is OU with rate c = a + b k, E[x_t²] = x0² e^{2ct} + σ² (e^{2ct} − 1)/(2c).
With g(c) = (e^{2cT} − 1)/(2c), ∫_0^T E[x_t²] dt = I(c) = x0² g + σ² (g − T)/(2c),
E[x_T²] = x0² e^{2cT} + σ² g, and
g′ = (T e^{2cT} − g)/c,  I′ = x0² g′ + σ² (g′/(2c) − (g − T)/(2c²)),
E[L] = (q + r k²) I + ½ q_T E[x_T²],
dE[L]/dk = 2 r k I + (q + r k²) b I′ + ½ q_T b (2 T x0² e^{2cT} + σ² g′).
"""

from __future__ import annotations

import numpy as np
from scipy.special import logsumexp
from scipy.stats import poisson


def loglog_slope(h, err) -> float:
    """Least-squares slope of log(err) against log(h)."""
    slope, _ = np.polyfit(np.log(np.asarray(h, float)), np.log(np.asarray(err, float)), 1)
    return float(slope)


# -- A. quadratic cost of a Gaussian terminal state --------------------------------------
def quadratic_cost_objectives(m, s2, dm, q, rho):
    """E[L], ξ, ξ⁺ and their θ-gradients for L = ½ q x², x ~ N(m, s²), dm = m′(θ).

    Returns
    -------
    dict with keys ``cost``, ``cost_grad``, ``xi``, ``xi_grad``, ``xi_plus``,
    ``xi_plus_grad`` (the last two are +inf / nan when 1 − ρ q s² ≤ 0).
    """
    out = {"cost": 0.5 * q * (m**2 + s2), "cost_grad": q * m * dm}
    d = 1.0 + rho * q * s2
    out["xi"] = np.log(d) / (2 * rho) + q * m**2 / (2 * d)
    out["xi_grad"] = q * m * dm / d
    d = 1.0 - rho * q * s2
    if d > 0:
        out["xi_plus"] = -np.log(d) / (2 * rho) + q * m**2 / (2 * d)
        out["xi_plus_grad"] = q * m * dm / d
    else:
        out["xi_plus"], out["xi_plus_grad"] = np.inf, np.nan
    return out


# -- B. OU with a constant control ------------------------------------------------------
def ou_em_moments(a, sigma, x0, theta, T, N):
    """m_N, s_N², m_N′(θ) of the Euler–Maruyama chain x_{k+1} = (1 − a h) x_k + θ h + σ Δw_k."""
    h = T / N
    alpha = 1.0 - a * h
    powers = alpha ** np.arange(N)
    dm = h * powers.sum()
    return alpha**N * x0 + theta * dm, sigma**2 * h * (powers**2).sum(), dm


def ou_moments(a, sigma, x0, theta, T):
    """m, s², m′(θ) of x_T for dx = (−a x + θ) dt + σ dw (continuous time)."""
    if a == 0:
        return x0 + theta * T, sigma**2 * T, T
    dm = -np.expm1(-a * T) / a
    return x0 * np.exp(-a * T) + theta * dm, sigma**2 * (-np.expm1(-2 * a * T)) / (2 * a), dm


# -- C. jump mixture --------------------------------------------------------------------
def jump_mixture_objectives(x0, theta, sigma, T, lam, mu_j, sd_j, q, rho, n_max=80):
    """ξ, ∇ξ (risk seeking), ξ⁺, ∇ξ⁺ (risk averse: inf/nan, see C), E[L], ∇E[L].

    For dx = θ dt + σ dw + J dP, J ~ N(μ_J, σ_J²), rate λ, L = ½ q x_T² (derivation C).
    The Poisson sum is truncated at ``n_max`` (π_n for n > n_max is below 1e-60 for λT ≤ 5).
    """
    trivial_jumps = lam == 0 or (mu_j == 0 and sd_j == 0)
    n = np.arange(1 if lam == 0 else n_max + 1)  # only the n with π_n > 0
    log_pi = poisson.logpmf(n, lam * T)
    m_n = x0 + theta * T + n * mu_j
    s2_n = sigma**2 * T + n * sd_j**2
    out = {}
    for key, c in (("xi", -rho * q), ("xi_plus", rho * q)):
        d = 1.0 - c * s2_n
        if np.any(d <= 0) or (c > 0 and not trivial_jumps):  # derivation C: the series diverges
            out[key], out[key + "_grad"] = np.inf, np.nan
            continue
        log_z = -0.5 * np.log(d) + c * m_n**2 / (2 * d)  # log E[exp(c x²/2) | n]
        log_total = logsumexp(log_pi + log_z)
        post = np.exp(log_pi + log_z - log_total)
        sign = -1.0 if c < 0 else 1.0
        out[key] = sign * log_total / rho
        # ∂_θ log Z_n = c m_n T / d_n ;  ∇ = (sign/ρ) Σ p_n ∂_θ log Z_n = Σ p_n q m_n T / d_n
        out[key + "_grad"] = float(np.sum(post * q * m_n * T / d))
    mean = x0 + theta * T + lam * T * mu_j
    var = sigma**2 * T + lam * T * (mu_j**2 + sd_j**2)
    out["cost"] = 0.5 * q * (mean**2 + var)
    out["cost_grad"] = q * T * mean
    return out


# -- D. LQ feedback gain ----------------------------------------------------------------
def lq_em(a, b, k, sigma, x0, q, r, q_T, T, N):
    """E[L] and dE[L]/dk of the Euler–Maruyama chain (derivation D, discrete)."""
    h = T / N
    c_h = 1.0 + (a + b * k) * h
    P, dP = x0**2, 0.0
    s, ds = 0.0, 0.0
    for _ in range(N):
        s += P
        ds += dP
        P, dP = c_h**2 * P + sigma**2 * h, 2 * c_h * b * h * P + c_h**2 * dP
    cost = (q + r * k**2) * h * s + 0.5 * q_T * P
    grad = 2 * r * k * h * s + (q + r * k**2) * h * ds + 0.5 * q_T * dP
    return cost, grad


def lq_continuous(a, b, k, sigma, x0, q, r, q_T, T):
    """E[L] and dE[L]/dk in continuous time (derivation D, continuous; needs a + b k ≠ 0)."""
    c = a + b * k
    e = np.exp(2 * c * T)
    g = np.expm1(2 * c * T) / (2 * c)
    dg = (T * e - g) / c
    integral = x0**2 * g + sigma**2 * (g - T) / (2 * c)
    d_integral = x0**2 * dg + sigma**2 * (dg / (2 * c) - (g - T) / (2 * c**2))
    ex2_T = x0**2 * e + sigma**2 * g
    d_ex2_T = 2 * T * x0**2 * e + sigma**2 * dg
    cost = (q + r * k**2) * integral + 0.5 * q_T * ex2_T
    grad = 2 * r * k * integral + (q + r * k**2) * b * d_integral + 0.5 * q_T * b * d_ex2_T
    return cost, grad
