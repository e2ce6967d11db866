"""Girsanov likelihood-ratio and free-energy gradients against closed forms (DESIGN.md §2–§4).

The closed forms (and their derivations) are in ``_gradient_closed_forms.py``,
written from the mathematics and checked here against finite differences and
quadrature. Each Monte Carlo check compares with the exact value *of the
Euler–Maruyama chain* (m_N, s_N², ...), for which the discrete Girsanov score is
the exact score, so only Monte Carlo error remains; discretisation error is
measured separately, without Monte Carlo, from the exact discrete and continuous
values.

Tolerances
----------
- Means: |estimate − exact| ≤ 4 standard errors, using the estimator's own
  reported ``stderr`` / ``value_stderr`` (two-sided p ≈ 6e-5 per comparison for a
  correct estimator; about 100 such comparisons run, so a false failure has
  probability ≈ 0.6 % — and seeds are fixed, so outcomes are deterministic). The
  self-normalised free-energy estimator has an O(1/K) bias: the mean over 400
  batches of K = 500 shows none at the 1.3-s.e. level (of 2·10⁵ paths), so at
  K = 10⁵ it is ≲ 10⁻² standard errors.
- The reported standard errors are themselves checked against the empirical
  spread over 400 independent batches (sample s.d. from 400 batches has relative
  s.e. ≈ 1/√(2·399) ≈ 3.5 %, a little more with heavy tails, so ±15 % ≈ 4 of them).
- Exact (non-Monte-Carlo) slopes: ±0.05, the pre-asymptotic curvature of an
  O(h) + O(h²) error over the chosen step sizes (measured ≤ 0.03).

Numbers of paths: K = 10⁵ with 5–10 steps for the closed-form checks (standard
errors ≈ 1–3 ‰ of the gradients, so a 1 % bias would be caught), smaller K
where many batches or step sizes are needed. Run ``pytest -s`` to see every
measured number.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from _gradient_closed_forms import (
    jump_mixture_objectives,
    loglog_slope,
    lq_continuous,
    lq_em,
    ou_em_moments,
    ou_moments,
    quadratic_cost_objectives,
)
from scipy.integrate import quad

from fepg.gradients import (
    FreeEnergy,
    LikelihoodRatio,
    SingularMeasureError,
    casadi_theta_jacobian,
    free_energy,
    girsanov_score,
    likelihood_ratio,
    linear_policy_jacobian,
    score_accumulator,
)
from fepg.sde import JumpDiffusion, PoissonJumps, simulate

N_SE = 4.0  # means agree within 4 reported standard errors (module docstring)
SPREAD_TOL = 0.15  # reported stderr vs spread over 400 batches (module docstring)
SLOPE_TOL = 0.05  # exact log-log slopes (module docstring)

# OU problem dx = (−a x + θ) dt + σ dw, L = ½ q x_T²
A, SIGMA, X0, T, Q = 1.0, 0.6, 1.0, 1.0, 1.0
K_BIG = 100_000
N_OU = 10
THETAS = (-1.0, 0.4, 1.2)
RHOS_SEEKING = (0.2, 1.0, 4.0)
# risk averse: 4 ρ q s_N² < 1 (s_N² ≈ 0.166) keeps the delta-method stderr reliable
RHOS_AVERSE = (0.5, 1.0)
BASELINES = ("none", "leave_one_out", "optimal")


def check_close(label, estimate, stderr, exact, n_se=N_SE):
    estimate, stderr = float(np.squeeze(estimate)), float(np.squeeze(stderr))
    z = (estimate - exact) / stderr
    print(f"{label}: {estimate:.5f} ± {stderr:.5f} vs exact {exact:.5f}  (z = {z:+.2f})")
    assert abs(z) <= n_se, f"{label}: estimate {estimate} ± {stderr}, exact {exact}, z = {z:.2f}"


def ou_model(theta, a=A, sigma=SIGMA):
    """The OU model for one θ (a closure: rebuilt for every θ), J_θF = 1."""
    model = JumpDiffusion(
        lambda t, x: -a * x + theta, np.array([[sigma]]), noise="additive", name="ou_theta"
    )
    model.theta_jacobian = lambda t, x, u: np.ones((x.shape[0], 1, 1))
    return model


@functools.cache
def ou_batch(theta, n_steps, n_paths, seed, t_end=T):
    """Costs ½ q x_T² and Girsanov scores of one simulated OU batch (cached, read-only)."""
    model = ou_model(theta)
    paths = simulate(model, [X0], np.linspace(0.0, t_end, n_steps + 1), n_paths, seed=seed)
    cost = 0.5 * Q * paths.x[:, -1, 0] ** 2
    score = girsanov_score(model, paths)
    cost.setflags(write=False)
    score.setflags(write=False)
    return cost, score


def ou_exact(theta, n_steps, rho, t_end=T):
    return quadratic_cost_objectives(*ou_em_moments(A, SIGMA, X0, theta, t_end, n_steps), Q, rho)


def ou_exact_continuous(theta, rho, t_end=T):
    return quadratic_cost_objectives(*ou_moments(A, SIGMA, X0, theta, t_end), Q, rho)


# -- the closed forms themselves ------------------------------------------------------------
def test_closed_forms_self_consistent():
    """Derivations A–D against quadrature, direct recursions and finite differences."""
    m, s2, q = 0.7, 0.3, 1.5
    for c in (-2.0, 1.0):  # c = −ρq (seeking) and +ρq (averse, 1 − c s² > 0)

        def pdf(x, c=c):
            return np.exp(c * x**2 / 2 - (x - m) ** 2 / (2 * s2)) / np.sqrt(2 * np.pi * s2)

        numeric = quad(pdf, -np.inf, np.inf)[0]
        rho = abs(c) / q
        ex = quadratic_cost_objectives(m, s2, 1.0, q, rho)
        log_mgf = -rho * ex["xi"] if c < 0 else rho * ex["xi_plus"]
        assert np.log(numeric) == pytest.approx(log_mgf, rel=1e-10)
    assert quadratic_cost_objectives(m, 1.0, 1.0, 1.0, 1.0)["xi_plus"] == np.inf

    # EM moments: geometric sums vs the mean/variance recursion of the chain
    theta, n, h = 0.4, 7, T / 7
    mean, var = X0, 0.0
    for _ in range(n):
        mean, var = (1 - A * h) * mean + theta * h, (1 - A * h) ** 2 * var + SIGMA**2 * h
    m_n, s2_n, _ = ou_em_moments(A, SIGMA, X0, theta, T, n)
    assert (m_n, s2_n) == pytest.approx((mean, var), rel=1e-12)

    # gradients = finite differences of the values (discrete and continuous OU)
    eps = 1e-5
    for rho in (0.3, 2.0):
        for moments in (
            lambda th: ou_em_moments(A, SIGMA, X0, th, T, 8),
            lambda th: ou_moments(A, SIGMA, X0, th, T),
        ):
            hi = quadratic_cost_objectives(*moments(theta + eps), Q, rho)
            lo = quadratic_cost_objectives(*moments(theta - eps), Q, rho)
            ex = quadratic_cost_objectives(*moments(theta), Q, rho)
            for key in ("cost", "xi", "xi_plus"):
                fd = (hi[key] - lo[key]) / (2 * eps)
                assert ex[key + "_grad"] == pytest.approx(fd, rel=1e-7)

    # jump mixture: no jumps reduces to A; gradients are finite differences; ξ⁺ = ∞
    no_jumps = jump_mixture_objectives(0.5, theta, 0.5, T, 0.0, 0.3, 0.4, Q, 1.0)
    plain = quadratic_cost_objectives(0.5 + theta * T, 0.25 * T, T, Q, 1.0)
    for key in ("xi", "xi_grad", "xi_plus", "xi_plus_grad"):
        assert no_jumps[key] == pytest.approx(plain[key], rel=1e-12)
    for mu_j, sd_j in ((0.3, 0.4), (-0.4, 0.0)):

        def f(th, mu_j=mu_j, sd_j=sd_j):
            return jump_mixture_objectives(0.5, th, 0.5, T, 1.5, mu_j, sd_j, Q, 2.0)

        ex = f(theta)
        for key in ("xi", "cost"):
            fd = (f(theta + eps)[key] - f(theta - eps)[key]) / (2 * eps)
            assert ex[key + "_grad"] == pytest.approx(fd, rel=1e-7)
        assert ex["xi_plus"] == np.inf  # derivation C
        # ρ → 0: ξ → E[L]
        assert jump_mixture_objectives(0.5, theta, 0.5, T, 1.5, mu_j, sd_j, Q, 1e-7)[
            "xi"
        ] == pytest.approx(ex["cost"], rel=1e-5)

    # LQ: dE[L]/dk = finite difference of E[L], discrete and continuous; E[x_t²] formula
    args = (0.5, 1.0)
    rest = (0.5, 1.0, 1.0, 0.5, 1.0, T)
    for k in (-1.5, -0.8):
        for fn in (lambda k: lq_em(*args, k, *rest, 13), lambda k: lq_continuous(*args, k, *rest)):
            fd = (fn(k + eps)[0] - fn(k - eps)[0]) / (2 * eps)
            assert fn(k)[1] == pytest.approx(fd, rel=1e-7)
        c = 0.5 + k

        def ex2(t, c=c):
            return np.exp(2 * c * t) + 0.25 * np.expm1(2 * c * t) / (2 * c)

        integral = quad(ex2, 0, T)[0]
        cost = (1.0 + 0.5 * k**2) * integral + 0.5 * ex2(T)
        assert lq_continuous(*args, k, *rest)[0] == pytest.approx(cost, rel=1e-10)


# -- 1. OU with a quadratic terminal cost ---------------------------------------------------
@pytest.mark.parametrize("theta", THETAS)
def test_ou_free_energy_matches_discrete_closed_form(theta):
    """ξ, ∇ξ (risk seeking) and ξ⁺, ∇ξ⁺ (risk averse) vs the EM chain's exact values."""
    cost, score = ou_batch(theta, N_OU, K_BIG, 1)
    for rho in RHOS_SEEKING:
        ex = ou_exact(theta, N_OU, rho)
        est = free_energy(cost, score, rho=rho)
        check_close(f"θ={theta} ρ={rho} ∇ξ", est.gradient, est.stderr, ex["xi_grad"])
        check_close(f"θ={theta} ρ={rho} ξ", est.value, est.value_stderr, ex["xi"])
        assert 1.0 <= est.ess <= K_BIG
    for rho in RHOS_AVERSE:
        ex = ou_exact(theta, N_OU, rho)
        est = free_energy(cost, score, rho=rho, risk="averse")
        check_close(f"θ={theta} ρ={rho} ∇ξ⁺", est.gradient, est.stderr, ex["xi_plus_grad"])
        check_close(f"θ={theta} ρ={rho} ξ⁺", est.value, est.value_stderr, ex["xi_plus"])
        assert 1.0 <= est.ess <= K_BIG


@pytest.mark.parametrize("theta", THETAS)
def test_ou_likelihood_ratio_matches_discrete_closed_form(theta):
    """∇E[L] with each baseline, and E[L], vs the EM chain's exact values."""
    cost, score = ou_batch(theta, N_OU, K_BIG, 1)
    ex = ou_exact(theta, N_OU, 1.0)
    for baseline in BASELINES:
        est = likelihood_ratio(cost, score, baseline=baseline)
        check_close(f"θ={theta} {baseline} ∇E[L]", est.gradient, est.stderr, ex["cost_grad"])
        assert est.ess == K_BIG
    check_close(f"θ={theta} E[L]", est.value, est.value_stderr, ex["cost"])


def test_ou_continuous_limit():
    """The estimators target the discrete chain; the continuous value is its h → 0 limit.

    On a coarse grid (N = 4) Monte Carlo resolves the discretisation error: the
    estimate agrees with the exact discrete gradient and is many standard errors
    from the continuous one. On a fine grid (N = 50, K = 2·10⁴) it agrees with the
    continuous gradient within 4 s.e. plus the (exactly known) discretisation gap.
    """
    theta, rho = 1.2, 1.0  # (at θ ≈ 0.4 the O(h) errors of m_N and s_N² nearly cancel in ∇ξ)
    cost, score = ou_batch(theta, 4, K_BIG, 2)
    disc, cont = ou_exact(theta, 4, rho), ou_exact_continuous(theta, rho)
    for est, key in (
        (free_energy(cost, score, rho=rho), "xi_grad"),
        (likelihood_ratio(cost, score), "cost_grad"),
    ):
        check_close(f"N=4 {key} vs discrete", est.gradient, est.stderr, disc[key])
        z_cont = (est.gradient[0] - cont[key]) / est.stderr[0]
        print(f"N=4: continuous {key} {cont[key]:.5f} is {z_cont:+.1f} s.e. away")
        assert abs(z_cont) > 2 * N_SE

    cost, score = ou_batch(theta, 50, 20_000, 3)
    for est, key in (
        (free_energy(cost, score, rho=rho), "xi_grad"),
        (likelihood_ratio(cost, score), "cost_grad"),
    ):
        gap = abs(ou_exact(theta, 50, rho)[key] - cont[key])
        err = abs(est.gradient[0] - cont[key])
        print(
            f"N=50: |est − continuous| = {err:.5f}, 4 s.e. = {4 * est.stderr[0]:.5f}, gap {gap:.5f}"
        )
        assert err <= N_SE * est.stderr[0] + gap
        assert gap < 0.02 * abs(cont[key])


def test_reported_stderr_matches_spread_over_batches():
    """stderr / value_stderr vs the s.d. of the estimates over 400 batches of K = 500.

    Also the mean over the batches (2·10⁵ paths) against the exact value, within 4
    of its standard errors: this includes the O(1/K) = O(1/500) bias of the
    self-normalised estimators, which must stay small.
    """
    theta, n_steps, n_batches, k = 0.4, 5, 400, 500
    cost, score = ou_batch(theta, n_steps, n_batches * k, 7)
    for name, estimator, key in (
        ("free energy ρ=1", FreeEnergy(1.0), "xi"),
        ("risk averse ρ=1", FreeEnergy(1.0, risk="averse"), "xi_plus"),
        ("likelihood ratio", LikelihoodRatio("leave_one_out"), "cost"),
    ):
        ex = ou_exact(theta, n_steps, 1.0)
        out = [estimator(cost[i * k : (i + 1) * k], score[i * k : (i + 1) * k]) for i in range(400)]
        g = np.array([e.gradient[0] for e in out])
        v = np.array([e.value for e in out])
        for what, values, se, exact in (
            ("gradient", g, np.array([e.stderr[0] for e in out]), ex[key + "_grad"]),
            ("value", v, np.array([e.value_stderr for e in out]), ex[key]),
        ):
            spread, reported = values.std(ddof=1), np.sqrt(np.mean(se**2))
            print(f"{name} {what}: batch s.d. {spread:.5f}, reported stderr {reported:.5f}")
            assert reported / spread == pytest.approx(1.0, abs=SPREAD_TOL)
            check_close(f"{name} {what}, mean of 400", values.mean(), spread / 20.0, exact)


# -- 2. compound Poisson jumps not depending on θ -----------------------------------------
SIGMA_J, X0_J, LAM = 0.5, 0.5, 1.5
JUMP_SIZES = {"gaussian": (0.3, 0.4), "constant": (-0.4, 0.0)}


def jump_model(theta, kind, with_jumps=True):
    mu_j, sd_j = JUMP_SIZES[kind]
    if sd_j > 0:
        jumps = PoissonJumps(
            [LAM],
            lambda t, x, y: np.broadcast_to(y[:, None, :], (x.shape[0], 1, 1)),
            marks=lambda rng, size: rng.normal(mu_j, sd_j, size),
        )
    else:
        jumps = PoissonJumps([LAM], lambda t, x: np.full((x.shape[0], 1, 1), mu_j))
    model = JumpDiffusion(
        lambda t, x: np.full_like(x, theta),
        np.array([[SIGMA_J]]),
        jumps if with_jumps else None,
        noise="additive",
        name=f"drift_{kind}_jumps",
    )
    model.theta_jacobian = lambda t, x, u: np.ones((x.shape[0], 1, 1))
    return model


def test_jump_score_ignores_jumps():
    """girsanov_score of a jump diffusion = that of the jump-free model on the same dW."""
    grid = np.linspace(0.0, T, 11)
    with_j = simulate(jump_model(0.3, "gaussian"), [X0_J], grid, 2000, seed=4)
    without = simulate(jump_model(0.3, "gaussian", with_jumps=False), [X0_J], grid, 2000, seed=4)
    assert with_j.dN.sum() > 1000  # there are jumps, and they moved the paths
    assert not np.allclose(with_j.x, without.x)
    np.testing.assert_array_equal(with_j.dW, without.dW)
    s_jump = girsanov_score(jump_model(0.3, "gaussian"), with_j)
    s_free = girsanov_score(jump_model(0.3, "gaussian", with_jumps=False), without)
    np.testing.assert_array_equal(s_jump, s_free)
    np.testing.assert_allclose(s_jump, with_j.dW.sum(axis=1) / SIGMA_J, rtol=1e-12)


@pytest.mark.parametrize("kind", sorted(JUMP_SIZES))
@pytest.mark.parametrize("theta", (-0.6, 0.5))
def test_jump_mixture_closed_form(theta, kind):
    """Estimators on jump paths vs the Poisson-mixture closed form (EM is exact here)."""
    mu_j, sd_j = JUMP_SIZES[kind]
    model = jump_model(theta, kind)
    paths = simulate(model, [X0_J], np.linspace(0.0, T, 6), K_BIG, seed=5)
    cost = 0.5 * Q * paths.x[:, -1, 0] ** 2
    score = girsanov_score(model, paths)
    for rho in (0.5, 2.0):
        ex = jump_mixture_objectives(X0_J, theta, SIGMA_J, T, LAM, mu_j, sd_j, Q, rho)
        est = free_energy(cost, score, rho=rho)
        check_close(f"{kind} θ={theta} ρ={rho} ∇ξ", est.gradient, est.stderr, ex["xi_grad"])
        check_close(f"{kind} θ={theta} ρ={rho} ξ", est.value, est.value_stderr, ex["xi"])
    for baseline in BASELINES:
        est = likelihood_ratio(cost, score, baseline=baseline)
        check_close(f"{kind} θ={theta} {baseline} ∇E[L]", est.gradient, est.stderr, ex["cost_grad"])
    check_close(f"{kind} θ={theta} E[L]", est.value, est.value_stderr, ex["cost"])


# -- 3. feedback gain of an LQ problem ------------------------------------------------------
LQ = {"a": 0.5, "b": 1.0, "sigma": 0.5, "x0": 1.0, "q": 1.0, "r": 0.5, "q_T": 1.0, "T": T}


def lq_model():
    return JumpDiffusion(
        lambda t, x, u: LQ["a"] * x + LQ["b"] * u,
        np.array([[LQ["sigma"]]]),
        noise="additive",
        name="lq",
    )


LQ_JACOBIAN = linear_policy_jacobian(
    control_jacobian=lambda t, x, u: LQ["b"] * np.ones((x.shape[0], 1, 1)),
    features=lambda t, x: x[:, :, None],
)


def lq_batch(k, n_steps, n_paths, seed):
    """Cost Σ (q x² + r u²) h + ½ q_T x_N², its explicit ∇_k (Σ 2 r u x h), and the score."""
    h = LQ["T"] / n_steps
    model = lq_model()
    paths = simulate(
        model,
        [LQ["x0"]],
        np.linspace(0.0, LQ["T"], n_steps + 1),
        n_paths,
        seed=seed,
        policy=lambda t, x: k * x,
    )
    x, u = paths.x[:, :-1, 0], paths.u[:, :, 0]
    cost = ((LQ["q"] * x**2 + LQ["r"] * u**2) * h).sum(1) + 0.5 * LQ["q_T"] * paths.x[:, -1, 0] ** 2
    cost_grad = (2 * LQ["r"] * u * x * h).sum(1)[:, None]
    return cost, cost_grad, girsanov_score(model, paths, jacobian=LQ_JACOBIAN)


def lq_exact(k, n_steps=None):
    p = LQ
    args = (p["a"], p["b"], k, p["sigma"], p["x0"], p["q"], p["r"], p["q_T"], p["T"])
    return lq_continuous(*args) if n_steps is None else lq_em(*args, n_steps)


@pytest.mark.parametrize("k", (-2.5, -0.8))
def test_lq_gain_gradient_discrete(k):
    """dE[L]/dk for u = k x (score through x, explicit ∇_k L) vs the EM recursion."""
    cost, cost_grad, score = lq_batch(k, 10, K_BIG, 6)
    exact_cost, exact_grad = lq_exact(k, 10)
    for baseline in BASELINES:
        est = likelihood_ratio(cost, score, cost_grad, baseline=baseline)
        check_close(f"k={k} {baseline} dE[L]/dk", est.gradient, est.stderr, exact_grad)
    check_close(f"k={k} E[L]", est.value, est.value_stderr, exact_cost)
    # without the explicit term the estimate is wrong by E[Σ 2 r u x h] (many s.e.)
    wrong = likelihood_ratio(cost, score, baseline="leave_one_out")
    assert abs(wrong.gradient[0] - exact_grad) > 10 * N_SE * wrong.stderr[0]


def test_lq_continuous_limit():
    """Loosely: the exact discrete gradient approaches the continuous one (O(h)), and the
    Monte Carlo estimate at N = 40 lies within 4 s.e. plus that gap of the continuous value."""
    k = -1.5
    cont_cost, cont_grad = lq_exact(k)
    gaps = [abs(lq_exact(k, n)[1] - cont_grad) for n in (10, 20, 40, 80)]
    print(f"LQ |discrete − continuous| dE/dk: {np.round(gaps, 5)} (continuous {cont_grad:.5f})")
    # first order: the gap halves with h (ratios within 10 % of 2)
    np.testing.assert_allclose(np.array(gaps[:-1]) / np.array(gaps[1:]), 2.0, rtol=0.1)
    cost, cost_grad, score = lq_batch(k, 40, 20_000, 8)
    est = likelihood_ratio(cost, score, cost_grad, baseline="optimal")
    err = abs(est.gradient[0] - cont_grad)
    print(f"N=40: |est − continuous| = {err:.5f}; 4 s.e. + gap = {4 * est.stderr[0] + gaps[2]:.5f}")
    assert err <= N_SE * est.stderr[0] + gaps[2]
    assert abs(est.value - cont_cost) <= N_SE * est.value_stderr + abs(
        lq_exact(k, 40)[0] - cont_cost
    )


# -- 4. discretisation error and the control-cost term ---------------------------------------
def test_exact_discrete_gradient_converges_first_order():
    """|∇_N − ∇| = O(h): log-log slope 1 over N = 10 … 320 (exact values, no Monte Carlo)."""
    ns = np.array([10, 20, 40, 80, 160, 320])
    h = T / ns
    theta = 1.2  # (at θ = 0.4 the O(h) terms of ∇ξ nearly cancel: a pre-asymptotic slope 0.93)
    limit = ou_exact_continuous(theta, 1.0)
    errors = {
        f"OU {key}": [abs(ou_exact(theta, n, 1.0)[key] - limit[key]) for n in ns]
        for key in ("cost_grad", "xi_grad", "xi_plus_grad", "xi")
    }
    errors["LQ dE/dk"] = [abs(lq_exact(-1.5, n)[1] - lq_exact(-1.5)[1]) for n in ns]
    for name, err in errors.items():
        slope = loglog_slope(h, err)
        shown = ", ".join(f"{e:.3e}" for e in err)
        print(f"{name}: errors [{shown}], slope {slope:.4f}")
        assert slope == pytest.approx(1.0, abs=SLOPE_TOL)


def test_monte_carlo_tracks_discrete_value_at_each_step_size():
    """At every N the estimate agrees with the exact discrete gradient (not the continuous)."""
    theta, rho = 1.2, 1.0
    for n in (5, 10, 20, 40):
        cost, score = ou_batch(theta, n, 30_000, 10 + n)
        ex = ou_exact(theta, n, rho)
        gap = ex["xi_grad"] - ou_exact_continuous(theta, rho)["xi_grad"]
        est = free_energy(cost, score, rho=rho)
        print(f"N={n}: discretisation gap {gap:+.5f} = {gap / est.stderr[0]:+.1f} s.e.")
        check_close(f"N={n} ∇ξ", est.gradient, est.stderr, ex["xi_grad"])
        if n == 5:  # here Monte Carlo resolves the discretisation error
            assert abs(est.gradient[0] - ex["xi_grad"] + gap) > N_SE * est.stderr[0]
        est = likelihood_ratio(cost, score)
        check_close(f"N={n} ∇E[L]", est.gradient, est.stderr, ex["cost_grad"])


def _control_cost_contribution(n_steps, dt, r, theta=0.4, gamma=0.1, n_paths=2000):
    """−γ dt (∇_with − ∇_without) for the control cost ½ θ R θ dt summed over the N steps.

    Same rollouts for both estimates; returns one value per estimator.
    """
    grid = np.arange(n_steps + 1) * dt
    model = ou_model(theta)
    paths = simulate(model, [X0], grid, n_paths, seed=11)
    score = girsanov_score(model, paths)
    cost = 0.5 * Q * paths.x[:, -1, 0] ** 2
    steps = np.diff(paths.grid)
    control_cost = np.full(n_paths, np.sum(0.5 * r * theta**2 * steps))  # ½ θRθ·Δt per step
    control_grad = np.full((n_paths, 1), np.sum(r * theta * steps))
    out = []
    for estimator in (
        FreeEnergy(1.0),
        LikelihoodRatio("leave_one_out"),
        LikelihoodRatio("optimal"),
    ):
        with_cc = estimator(cost + control_cost, score, control_grad).gradient
        without = estimator(cost, score).gradient
        out.append(float(-gamma * dt * (with_cc - without)[0]))
    return np.array(out)


def test_control_cost_term_is_order_dt_squared_at_fixed_n():
    """The dt-scaled update γ dt ∇ gets −γ R θ N dt² from the control cost ½θRθ·T.

    Measured from the estimators (with minus without the control cost, same
    rollouts). At fixed N the term scales as dt² — the reading the paper's
    "O(dt²)" needs; at fixed horizon T = N dt it is −γ R θ T dt, only O(dt).
    """
    theta, gamma, r = 0.4, 0.1, 0.7
    dts = np.array([0.0125, 0.025, 0.05, 0.1])
    n_fixed = 10
    fixed_n = np.array([_control_cost_contribution(n_fixed, dt, r) for dt in dts])
    fixed_t = np.array([_control_cost_contribution(round(T / dt), dt, r) for dt in dts])
    np.testing.assert_allclose(
        fixed_n, (-gamma * r * theta * n_fixed * dts**2)[:, None].repeat(3, 1), rtol=1e-9
    )
    np.testing.assert_allclose(
        fixed_t, (-gamma * r * theta * T * dts)[:, None].repeat(3, 1), rtol=1e-9
    )
    for j, name in enumerate(("free energy", "LR leave one out", "LR optimal")):
        s_n, s_t = loglog_slope(dts, -fixed_n[:, j]), loglog_slope(dts, -fixed_t[:, j])
        print(f"{name}: control-cost term slope {s_n:.6f} at fixed N, {s_t:.6f} at fixed T")
        assert s_n == pytest.approx(2.0, abs=1e-6)
        assert s_t == pytest.approx(1.0, abs=1e-6)
    # θ not in the cost: no contribution at all (R = 0), exactly
    np.testing.assert_array_equal(_control_cost_contribution(n_fixed, 0.05, 0.0), 0.0)


def test_theta_independent_cost_shift_leaves_estimate_unchanged():
    """A cost term that does not depend on θ (constant over rollouts) changes nothing."""
    cost, score = ou_batch(0.4, N_OU, 20_000, 12)
    for estimator in (
        FreeEnergy(1.0),
        FreeEnergy(0.5, risk="averse"),
        LikelihoodRatio("leave_one_out"),
    ):
        base = estimator(cost, score).gradient
        shifted = estimator(cost + 3.7, score, np.zeros_like(score)).gradient
        np.testing.assert_allclose(shifted, base, rtol=1e-10, atol=1e-12)


# -- 5. the ρ → 0 limit and score centring ---------------------------------------------------
def test_small_rho_limit_is_likelihood_ratio():
    """FreeEnergy(ρ → 0) → the centred-score likelihood ratio, linearly in ρ.

    Exact algebra for one batch: with w_i = (1 − ρ(L_i − L̄))/K + O(ρ²),
    −(1/ρ) Σ w_i (s_i − s̄) = (1/K) Σ (L_i − L̄)(s_i − s̄) + O(ρ), while
    LikelihoodRatio("leave_one_out") = (1/(K−1)) Σ (L_i − L̄)(s_i − s̄).
    So the difference to LikelihoodRatio("leave_one_out") tends to −LR/K (an O(1/K)
    offset, far inside the statistical error), and the difference to
    LikelihoodRatio("none") on the centred score tends to 0 linearly in ρ.
    LikelihoodRatio("batch_mean") (the batch mean L̄ as baseline, which depends on L_i) is
    exactly (1/K) Σ (L_i − L̄) s_i: the centred-score estimate, (K − 1)/K times the
    leave-one-out one (its O(1/K) bias).
    Also ξ → L̄ − (ρ/2) Var(L) with an O(ρ²) remainder.
    """
    k = 10_000
    cost, score = ou_batch(0.4, N_OU, k, 13)
    lr_loo = LikelihoodRatio("leave_one_out")(cost, score)
    lr_batch_mean = LikelihoodRatio("batch_mean")(cost, score).gradient[0]
    lr_centred = LikelihoodRatio("none")(cost, score - score.mean(0)).gradient[0]
    rhos = np.array([1e-1, 1e-2, 1e-3, 1e-4])
    fe = [FreeEnergy(float(rho))(cost, score) for rho in rhos]
    d_signed = np.array([e.gradient[0] - lr_centred for e in fe])
    d_centred = np.abs(d_signed)
    d_loo = np.array([e.gradient[0] - lr_loo.gradient[0] for e in fe])
    d_value = np.array(
        [
            abs(e.value - (cost.mean() - rho / 2 * cost.var()))
            for e, rho in zip(fe, rhos, strict=True)
        ]
    )
    print(f"|FE − LR(centred score)|: {d_centred}, slope {loglog_slope(rhos, d_centred):.4f}")
    print(f"FE − LR(leave one out): {d_loo}; −LR/K = {-lr_loo.gradient[0] / k:.3e}")
    print(f"|ξ − (L̄ − ρ Var/2)|: {d_value}, slope {loglog_slope(rhos[:3], d_value[:3]):.4f}")
    assert loglog_slope(rhos, d_centred) == pytest.approx(1.0, abs=SLOPE_TOL)
    assert d_centred[-1] < 1e-2 * lr_loo.stderr[0]
    assert lr_centred == pytest.approx((k - 1) / k * lr_loo.gradient[0], rel=1e-10)
    assert lr_batch_mean == pytest.approx(lr_centred, rel=1e-10)
    np.testing.assert_allclose(d_loo + lr_loo.gradient[0] / k, d_signed, rtol=1e-6)
    assert abs(d_loo[-1]) < 1e-2 * lr_loo.stderr[0]
    # (ρ = 1e-4 is left out of the value slope: there rounding, ~1e-16/ρ, is comparable)
    assert loglog_slope(rhos[:3], d_value[:3]) == pytest.approx(2.0, abs=SLOPE_TOL)
    # and the limit is the true ∇E[L]
    check_close(
        "FE ρ=1e-4 vs ∇E[L]", fe[-1].gradient, fe[-1].stderr, ou_exact(0.4, N_OU, 1)["cost_grad"]
    )


def test_score_centring_keeps_variance_bounded_as_rho_shrinks():
    """Spread over 200 batches of K = 500: uncentred ∝ 1/ρ, centred bounded.

    ``per_sample`` (= ∇L + (∓1/ρ)(s − s̄)) has variance ∝ 1/ρ² with or without
    centring; what centring bounds is the estimator's spread (the s̄ term cancels in
    the weighted mean), so that spread — and the reported stderr — is measured.
    """
    n_batches, k = 200, 500
    cost, score = ou_batch(0.4, 5, n_batches * k, 14)
    rhos = (1.0, 0.1, 0.01)
    spread, reported = {}, {}
    for centre in (True, False):
        for rho in rhos:
            est = FreeEnergy(rho, center_score=centre)
            out = [est(cost[i * k : (i + 1) * k], score[i * k : (i + 1) * k]) for i in range(200)]
            spread[centre, rho] = np.std([e.gradient[0] for e in out], ddof=1)
            reported[centre, rho] = np.sqrt(np.mean([e.stderr[0] ** 2 for e in out]))
            per_sample_var = np.var(out[0].per_sample[:, 0])
            print(
                f"centre={centre} ρ={rho}: batch s.d. {spread[centre, rho]:.4f}, reported "
                f"{reported[centre, rho]:.4f}, per-sample variance {per_sample_var:.3g}"
            )
            # the stderr tracks the spread also here (200 batches: ±20 % ≈ 4 s.e. of an s.d.)
            assert reported[centre, rho] / spread[centre, rho] == pytest.approx(1.0, abs=0.2)
    ratio = np.array([spread[False, rho] / spread[True, rho] for rho in rhos])
    print(f"s.d. ratio uncentred / centred: {ratio}")
    assert np.all(np.diff(ratio) > 0)
    assert ratio[-1] / ratio[0] > 20  # ∝ 1/ρ: 100× in theory over ρ = 1 → 0.01
    assert spread[False, 0.01] * 0.01 == pytest.approx(spread[False, 0.1] * 0.1, rel=0.2)
    centred = np.array([spread[True, rho] for rho in rhos])
    assert centred.max() / centred.min() < 1.5  # bounded


# -- 6. numerical robustness ---------------------------------------------------------------
def test_huge_costs_give_finite_results():
    rng = np.random.default_rng(0)
    k = 5000
    score = rng.normal(size=(k, 2))
    for cost in (1e6 + 1e3 * rng.normal(size=k), 1e6 * (1 + rng.random(k)), np.full(k, 1e6)):
        for risk in ("seeking", "averse"):
            for scale in ("fixed", "range"):
                est = free_energy(cost, score, rho=1.0, risk=risk, rho_scale=scale)
                assert np.all(np.isfinite(est.weights)) and est.weights.sum() == pytest.approx(1)
                assert np.all(np.isfinite(est.gradient)) and np.all(np.isfinite(est.stderr))
                assert np.isfinite(est.value) and np.isfinite(est.value_stderr)
                assert 1.0 - 1e-9 <= est.ess <= k * (1 + 1e-9)
                # Jensen: min L ≤ ξ ≤ mean L ≤ ξ⁺ ≤ max L
                lo, hi = (
                    (cost.min(), cost.mean()) if risk == "seeking" else (cost.mean(), cost.max())
                )
                assert lo - 1e-6 * abs(lo) <= est.value <= hi + 1e-6 * abs(hi)
        est = likelihood_ratio(cost, score)
        assert np.all(np.isfinite(est.gradient)) and np.isfinite(est.value)
    # 1e6-sized cost differences with ρ = 1: all weight on the best rollout, ESS = 1
    est = free_energy(1e6 * (1 + rng.random(k)), score, rho=1.0)
    assert est.ess == pytest.approx(1.0)


def test_equal_costs_give_full_ess():
    k = 1000
    score = np.random.default_rng(1).normal(size=(k, 3))
    for risk in ("seeking", "averse"):
        for scale in ("fixed", "range"):
            est = free_energy(np.full(k, 12.5), score, rho=3.0, risk=risk, rho_scale=scale)
            assert est.ess == pytest.approx(k, rel=1e-12)
            np.testing.assert_allclose(est.weights, 1.0 / k, rtol=1e-12)
            assert est.value == pytest.approx(12.5, rel=1e-12)
            np.testing.assert_allclose(est.gradient, 0.0, atol=1e-12)  # centred score


def test_range_scaled_rho_is_affine_invariant():
    """rho_scale="range": the weights do not change when L → αL + β (α > 0)."""
    cost, score = ou_batch(0.4, N_OU, 20_000, 15)
    base = FreeEnergy(2.0, rho_scale="range")(cost, score)
    moved = FreeEnergy(2.0, rho_scale="range")(1e4 * cost + 1e6, score)
    np.testing.assert_allclose(moved.weights, base.weights, rtol=1e-6)
    assert 1.0 < base.ess < cost.size


# -- 7. the score: singular measures, CasADi, on-the-fly accumulation, until ------------------
def _double_integrator(jacobian_columns):
    """x1' = x2 (no noise), x2' = σ dw; J_θF has the given constant columns."""
    model = JumpDiffusion(
        lambda t, x: np.stack([x[:, 1], np.zeros(x.shape[0])], axis=1),
        np.array([[0.0], [0.5]]),
        noise="additive",
        name="double_integrator",
    )
    cols = np.asarray(jacobian_columns, dtype=float)
    model.theta_jacobian = lambda t, x, u: np.broadcast_to(cols, (x.shape[0], *cols.shape))
    return model


def test_singular_measure_error():
    grid = np.linspace(0.0, 1.0, 11)
    model = _double_integrator([[1.0, 0.0], [0.0, 1.0]])  # θ₀ moves the noise-free x1
    paths = simulate(model, [0.0, 0.0], grid, 8, seed=0)
    match = r"columns \[0\] of J_θF are not in the range of the noise matrix C.*singular"
    with pytest.raises(SingularMeasureError, match=match):
        girsanov_score(model, paths)
    with pytest.raises(SingularMeasureError, match=match):
        simulate(model, [0.0, 0.0], grid, 8, seed=0, accumulate={"s": score_accumulator(model)})
    assert issubclass(SingularMeasureError, ValueError)
    # θ in the noisy direction: the pseudo-inverse score Σ Δw/σ
    ok = _double_integrator([[0.0], [1.0]])
    np.testing.assert_allclose(girsanov_score(ok, paths), paths.dW.sum(axis=1) / 0.5, rtol=1e-12)
    # no noise at all
    ode = JumpDiffusion(lambda t, x: -x, np.zeros((1, 0)), noise="additive", name="ode")
    ode.theta_jacobian = lambda t, x, u: np.ones((x.shape[0], 1, 1))
    ode_paths = simulate(ode, [1.0], grid, 4, seed=0)
    with pytest.raises(SingularMeasureError, match=r"ode has no noise \(m = 0\)"):
        girsanov_score(ode, ode_paths)


def test_pseudo_inverse_score_for_non_square_noise():
    """C = σ (1, 1)ᵀ (one noise, two states), J_θF = (1, 1)ᵀ: (CCᵀ)⁺C J = 1/σ per Δw."""
    sigma = 0.3
    model = JumpDiffusion(lambda t, x: -x, sigma * np.ones((2, 1)), noise="additive")
    model.theta_jacobian = lambda t, x, u: np.ones((x.shape[0], 2, 1))
    paths = simulate(model, [1.0, -1.0], np.linspace(0, 1, 9), 16, seed=1)
    np.testing.assert_allclose(
        girsanov_score(model, paths), paths.dW.sum(axis=1) / sigma, rtol=1e-12
    )


def test_singular_measure_detected_after_first_step():
    """J_θF = (x2, 0)ᵀ with x2(0) = 0: in range at step 0 only, singular afterwards."""
    model = JumpDiffusion(
        lambda t, x: np.stack([0.3 * x[:, 1], np.zeros(x.shape[0])], axis=1),
        np.array([[0.0], [0.5]]),
        noise="additive",
    )
    model.theta_jacobian = lambda t, x, u: np.stack([x[:, 1], np.zeros(x.shape[0])], axis=1)[
        :, :, None
    ]
    paths = simulate(model, [0.0, 0.0], np.linspace(0.0, 1.0, 11), 8, seed=0)
    with pytest.raises(SingularMeasureError):
        girsanov_score(model, paths)


def _casadi_pendulum():
    """F(t, x, u, θ) = (x2, −θ0 sin x1 − θ1 x2 + θ0 θ1 u cos t), noise on x2 only."""
    ca = pytest.importorskip("casadi")
    t, x, u, th = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("th", 2)
    rhs = ca.vertcat(x[1], -th[0] * ca.sin(x[0]) - th[1] * x[1] + th[0] * th[1] * u[0] * ca.cos(t))
    return ca.Function("pendulum", [t, x, u, th], [rhs])


def _pendulum_jacobian(theta):
    def jac(t, x, u):
        out = np.zeros((x.shape[0], 2, 2))
        out[:, 1, 0] = -np.sin(x[:, 0]) + theta[1] * u[:, 0] * np.cos(t)
        out[:, 1, 1] = -x[:, 1] + theta[0] * u[:, 0] * np.cos(t)
        return out

    return jac


def test_casadi_theta_jacobian_matches_analytic():
    theta = np.array([0.7, 0.3])
    jac = casadi_theta_jacobian(_casadi_pendulum(), theta)
    rng = np.random.default_rng(2)
    for k in (1, 7, 7, 33):  # also re-uses the mapped function for a repeated K
        x, u = rng.normal(size=(k, 2)), rng.normal(size=(k, 1))
        for t in (0.0, 0.4, 2.0):
            got = jac(t, x, u)
            assert got.shape == (k, 2, 2)
            np.testing.assert_allclose(
                got, _pendulum_jacobian(theta)(t, x, u), rtol=1e-12, atol=1e-14
            )


def test_casadi_score_equals_analytic_score():
    theta = np.array([0.7, 0.3])
    fun = _casadi_pendulum()
    model = JumpDiffusion(
        lambda t, x, u: (
            np.asarray(fun.map(x.shape[0])(t, x.T, u.T, np.repeat(theta[:, None], x.shape[0], 1))).T
        ),
        np.array([[0.0], [0.4]]),
        noise="additive",
        name="pendulum",
    )

    def policy(t, x):
        return -0.5 * x[:, :1]

    paths = simulate(model, [0.5, 0.0], np.linspace(0, 1, 21), 64, seed=3, policy=policy)
    s_casadi = girsanov_score(model, paths, jacobian=casadi_theta_jacobian(fun, theta))
    s_exact = girsanov_score(model, paths, jacobian=_pendulum_jacobian(theta))
    np.testing.assert_allclose(s_casadi, s_exact, rtol=1e-12, atol=1e-13)
    # and both are Σ_k J[1, :] Δw_k / σ (noise on x2 only: the pseudo-inverse form)
    jac = _pendulum_jacobian(theta)
    by_hand = sum(
        jac(paths.grid[k], paths.x[:, k], paths.u[:, k])[:, 1, :] * paths.dW[:, k] / 0.4
        for k in range(20)
    )
    np.testing.assert_allclose(s_exact, by_hand, rtol=1e-12, atol=1e-13)
    assert np.abs(s_exact).max() > 0.1


def test_score_accumulator_equals_stored_score():
    grid = np.linspace(0.0, 1.0, 17)
    model = lq_model()

    def policy(t, x):
        return -1.5 * x

    acc = {"score": score_accumulator(model, LQ_JACOBIAN)}
    stored = simulate(model, [1.0], grid, 3000, seed=9, policy=policy)
    on_fly = simulate(
        model, [1.0], grid, 3000, seed=9, policy=policy, save_at="final", accumulate=acc
    )
    chunked = simulate(
        model, [1.0], grid, 3000, seed=9, policy=policy, accumulate=acc, chunk_size=1024
    )
    expected = girsanov_score(model, stored, jacobian=LQ_JACOBIAN)
    np.testing.assert_allclose(on_fly.totals["score"], expected, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(chunked.totals["score"], expected, rtol=1e-12, atol=1e-14)
    # the model's declared Jacobian is used when none is passed
    ou = ou_model(0.4)
    paths = simulate(ou, [X0], grid, 500, seed=9, accumulate={"s": score_accumulator(ou)})
    np.testing.assert_allclose(paths.totals["s"], girsanov_score(ou, paths), rtol=1e-12)


def test_until_gives_partial_sums():
    grid = np.linspace(0.0, 1.0, 13)
    model = lq_model()
    paths = simulate(model, [1.0], grid, 200, seed=10, policy=lambda t, x: -1.5 * x)
    per_step = girsanov_score(model, paths, jacobian=LQ_JACOBIAN, per_step=True)
    assert per_step.shape == (200, 12, 1)
    # increment k is b x_k Δw_k / σ
    np.testing.assert_allclose(
        per_step[:, :, 0],
        LQ["b"] * paths.x[:, :-1, 0] * paths.dW[:, :, 0] / LQ["sigma"],
        rtol=1e-12,
    )
    for until in (0, 1, 5, 12):
        partial = girsanov_score(model, paths, jacobian=LQ_JACOBIAN, until=until)
        assert partial.shape == (200, 1)
        np.testing.assert_allclose(partial, per_step[:, :until].sum(axis=1), rtol=1e-12, atol=0)
    np.testing.assert_allclose(
        girsanov_score(model, paths, jacobian=LQ_JACOBIAN, until=12),
        girsanov_score(model, paths, jacobian=LQ_JACOBIAN),
    )
