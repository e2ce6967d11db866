"""The scalar LQ task's closed forms, and the policy-search estimators checked against them.

Closed forms (``fepg.tasks.LinearQuadraticTask``, derived in its module docstring):
J(k) from the second-moment recursion m_{t+1} = (a + bk)² m_t + b²σ² + s_w², dJ/dk from
its k-derivative, F(k) = Σ_{t<N} m_t/σ², and the Gaussian-smoothed J by exact
Gauss–Hermite quadrature. They are checked here against finite differences of
themselves, a hand expansion for N = 1, adaptive quadrature, and plain Monte Carlo means
of the rollouts' states and costs.

Tolerances
----------
- Monte Carlo means: |estimate − exact| <= 4 standard errors (N_SE), using the
  estimator's reported ``stderr`` (two-sided p ≈ 6e-5 per comparison for a correct
  estimator; about 200 comparisons run, so a false failure has probability ≈ 1 %; seeds
  are fixed, so the outcome is deterministic). The "optimal"-baseline, natural-gradient
  and eNAC estimators are ratios with an O(1/K) bias; at K = 10⁵ that is ~1/√K ≈ 0.3 %
  of a standard error.
- Power: with K = 10⁵ rollouts (K_GRAD) each estimate's 4 s.e. is below POWER (20 %) of
  the gradient it estimates (asserted; GPOMDP without a baseline is checked for bias only),
  so an error of that size would fail. The Monte Carlo check of J, E[s_t²] and the step
  costs uses K = 10⁵ paths (4 s.e. < 1.5 % of J, asserted).
- Deterministic identities: relative 1e-6 (central differences of J with h = 1e-5 have a
  relative error ≈ 1e-9 plus rounding), 1e-9 for quadrature.
- Reported standard errors against the spread over 300 batches (slow): the sample s.d.
  of 300 values has relative s.e. ≈ 1/√598 ≈ 4 %, more with heavy tails, so ±20 %.

Gains: k ∈ {−2.5, −1.0, −0.5} (default task: k* ≈ −1.51, J′ = −1.58, 1.03, 5.05). Run
``pytest -s`` to see every measured number.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.stats import norm

from fepg.gradients import (
    GPOMDP,
    PGPE,
    CentralDifferences,
    EpisodicNAC,
    FreeEnergy,
    GradientEstimate,
    LikelihoodRatio,
    NaturalGradient,
    central_difference_points,
    central_difference_seeds,
    fisher_information,
    pgpe_parameters,
)
from fepg.tasks import LinearQuadraticNoise, LinearQuadraticTask, linear_quadratic_task

N_SE = 4.0  # Monte Carlo agreement, in reported standard errors (module docstring)
POWER = 0.2  # 4 s.e. must be below this fraction of the quantity estimated
K_GRAD = 100_000  # rollouts per gradient estimate
GAINS = (-2.5, -1.0, -0.5)
FD_STEP = 0.02

TASK = linear_quadratic_task()

VARIANTS = {
    "default": {},
    "undiscounted": {"discount": 1.0},
    "no system noise": {"noise_std": 0.0},
    "fixed start": {"start_std": 0.0},
    "terminal weight": {"q_final": 5.0},
    "negative b": {"b": -0.7, "a": 0.9},
    "one step": {"n_steps": 1},
    "deterministic policy": {"exploration": 0.0},
}


def check_close(label, estimate, stderr, exact, n_se=N_SE):
    estimate, stderr = float(np.squeeze(estimate)), float(np.squeeze(stderr))
    z = (estimate - exact) / stderr
    print(f"{label}: {estimate:.5f} ± {stderr:.5f} vs exact {exact:.5f}  (z = {z:+.2f})")
    assert abs(z) <= n_se, f"{label}: z = {z:.2f}"


def check_power(label, stderr, exact):
    assert N_SE * float(np.squeeze(stderr)) < POWER * abs(exact), f"{label}: too imprecise"


# -- closed forms ------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(VARIANTS))
def test_gradient_is_the_derivative_of_the_cost(name):
    task = linear_quadratic_task(**VARIANTS[name])
    h = 1e-5
    for k in (-2.5, -1.5, -1.0, -0.5, 0.3):
        fd = (task.cost(k + h) - task.cost(k - h)) / (2 * h)
        assert task.gradient(k) == pytest.approx(fd, rel=1e-6, abs=1e-9), (name, k)


def test_cost_and_gain_match_a_hand_expansion_for_one_step():
    # N = 1: J = q m0 + r (k² m0 + σ²) + γ q_N ((a + bk)² m0 + b²σ² + s_w²),
    # minimised at k* = −γ q_N a b / (r + γ q_N b²)
    a, b, q, r, qn, g, sig, sw, mu, s0 = 0.8, -0.6, 2.0, 0.3, 4.0, 0.9, 0.4, 0.2, 1.5, 0.7
    task = LinearQuadraticTask(a, b, q, r, qn, g, 1, sig, sw, mu, s0)
    m0 = mu**2 + s0**2
    for k in (-1.0, 0.0, 0.7):
        exact = q * m0 + r * (k**2 * m0 + sig**2) + g * qn * ((a + b * k) ** 2 * m0)
        exact += g * qn * (b**2 * sig**2 + sw**2)
        assert task.cost(k) == pytest.approx(exact, rel=1e-12)
    assert task.optimal_gain() == pytest.approx(-g * qn * a * b / (r + g * qn * b**2), abs=1e-9)


def test_cost_is_vectorised_over_gains():
    ks = np.array([-2.0, -1.0, 0.5])
    assert np.allclose(TASK.cost(ks), [TASK.cost(k) for k in ks], rtol=1e-14)
    assert np.allclose(TASK.gradient(ks), [TASK.gradient(k) for k in ks], rtol=1e-14)
    assert TASK.second_moments(ks).shape == (TASK.n_steps + 1, 3)


@pytest.mark.parametrize("name", ["default", "undiscounted", "terminal weight", "negative b"])
def test_optimal_gain_is_the_global_minimiser(name):
    task = linear_quadratic_task(**VARIANTS[name])
    k_star = task.optimal_gain()
    grid = np.linspace(k_star - 3, k_star + 3, 60_001)
    assert task.cost(k_star) <= task.cost(grid).min() + 1e-12
    scale = abs(task.gradient(k_star + 0.1))
    assert abs(task.gradient(k_star)) < 1e-6 * scale
    print(f"{name}: k* = {k_star:.6f}, J(k*) = {task.cost(k_star):.6f}")


def test_default_task_is_stable_with_the_optimum_inside_the_range():
    k_star = TASK.optimal_gain()
    assert abs(TASK.a + TASK.b * k_star) < 0.5  # stable closed loop
    assert min(GAINS) < k_star < max(GAINS)
    assert TASK.gradient(min(GAINS)) < 0 < TASK.gradient(max(GAINS))


def test_smoothed_cost_is_the_gaussian_average():
    for mean, std in ((-2.5, 0.2), (-1.0, 0.3), (-1.5, 0.0)):
        value, d_mean, d_std = TASK.smoothed_cost(mean, std)
        if std == 0:
            assert value == pytest.approx(TASK.cost(mean), rel=1e-12)
            assert d_mean == pytest.approx(TASK.gradient(mean), rel=1e-12, abs=1e-12)
            continue
        ref = quad(
            lambda x, m=mean, sd=std: TASK.cost(m + sd * x) * norm.pdf(x), -12, 12, epsabs=0
        )[0]
        assert value == pytest.approx(ref, rel=1e-9)
        h = 1e-5
        fd_mean = (TASK.smoothed_cost(mean + h, std)[0] - TASK.smoothed_cost(mean - h, std)[0]) / (
            2 * h
        )
        fd_std = (TASK.smoothed_cost(mean, std + h)[0] - TASK.smoothed_cost(mean, std - h)[0]) / (
            2 * h
        )
        assert d_mean == pytest.approx(fd_mean, rel=1e-6)
        assert d_std == pytest.approx(fd_std, rel=1e-6)


def test_free_energy_closed_form():
    """ξ(k) = −(1/ρ) log E[e^{−ρL}]: its ρ → 0 limit J, and one-dimensional quadrature."""
    for k in GAINS:
        assert TASK.free_energy(k, 1e-9) == pytest.approx(TASK.cost(k), rel=1e-7)
        assert TASK.free_energy(k, 0.5) < TASK.cost(k)  # risk seeking: ξ <= E[L]
    # N = 1, fixed start, no system noise: L depends on ε_0 only
    a, b, q, r, qn, g, sig, mu = 0.8, -0.6, 2.0, 0.3, 4.0, 0.9, 0.4, 1.5
    task = LinearQuadraticTask(a, b, q, r, qn, g, 1, sig, 0.0, mu, 0.0)
    for k, rho in ((-1.0, 0.3), (0.5, 2.0)):

        def weight(e, k=k, rho=rho):
            cost = q * mu**2 + r * (k * mu + sig * e) ** 2
            cost += g * qn * ((a + b * k) * mu + b * sig * e) ** 2
            return np.exp(-rho * cost) * norm.pdf(e)

        ref = -np.log(quad(weight, -12, 12, epsabs=0)[0]) / rho
        assert task.free_energy(k, rho) == pytest.approx(ref, rel=1e-9)


@pytest.mark.parametrize("rho", [0.01, 0.5])
def test_free_energy_estimator_matches_the_closed_form(rho):
    """fepg.gradients.FreeEnergy on the rollouts: ξ and dξ/dk (central difference h = 1e-5)."""
    est = FreeEnergy(rho)
    h = 1e-5
    for i, k in enumerate(GAINS):
        r = TASK.simulate(k, K_GRAD, seed=150 + i)
        e = est(r.cost, r.score)
        slope = (TASK.free_energy(k + h, rho) - TASK.free_energy(k - h, rho)) / (2 * h)
        check_close(f"ξ ρ = {rho} k = {k}", e.value, e.value_stderr, TASK.free_energy(k, rho))
        check_close(f"dξ/dk ρ = {rho} k = {k}", e.gradient, e.stderr, slope)


def test_cost_second_moments_and_step_costs_match_monte_carlo():
    """K = 10⁵ state paths at each gain: E[s_t²] (t = 0..N), E[step cost_t] and J."""
    k_paths = 100_000
    g = TASK.discount ** np.arange(TASK.n_steps + 1)
    for i, k in enumerate(GAINS):
        r = TASK.simulate(k, k_paths, seed=100 + i)
        m = TASK.second_moments(k)
        s2 = r.states**2
        for t in range(TASK.n_steps + 1):
            se = s2[:, t].std(ddof=1) / np.sqrt(k_paths)
            z = (s2[:, t].mean() - m[t]) / se
            assert abs(z) <= N_SE, f"k = {k}: E[s_{t}²] z = {z:.2f}"
        expected = g[:-1] * ((TASK.q + TASK.r * k**2) * m[:-1] + TASK.r * TASK.exploration**2)
        expected[-1] += g[-1] * TASK.q_final * m[-1]
        se = r.step_costs.std(0, ddof=1) / np.sqrt(k_paths)
        z = (r.step_costs.mean(0) - expected) / se
        assert np.all(np.abs(z) <= N_SE), f"k = {k}: step costs max |z| = {np.abs(z).max():.2f}"
        se = r.cost.std(ddof=1) / np.sqrt(k_paths)
        check_close(f"J({k}) Monte Carlo", r.cost.mean(), se, TASK.cost(k))
        assert N_SE * se < 0.015 * TASK.cost(k)


# -- rollouts -----------------------------------------------------------------------------


def test_rollouts_shapes_scores_and_exact_replay():
    k_roll, n = 50, TASK.n_steps
    r = TASK.simulate(-1.0, k_roll, seed=3)
    assert r.states.shape == (k_roll, n + 1) and r.controls.shape == (k_roll, n)
    assert r.step_costs.shape == (k_roll, n) and r.step_scores.shape == (k_roll, n)
    assert r.score.shape == (k_roll, 1) and r.cost.shape == (k_roll,)
    # the score is ∂/∂k log N(u; k s, σ²) = (u − k s) s / σ²
    s = r.states[:, :-1]
    assert np.allclose(r.step_scores, (r.controls + 1.0 * s) * s / TASK.exploration**2)
    # the dynamics and the discounted cost, step by step
    w = TASK.noise_std * r.noise.system
    assert np.array_equal(r.disturbance, w) and r.eps is r.noise.eps
    assert np.allclose(r.states[:, 1:], TASK.a * s + TASK.b * r.controls + w)
    g = TASK.discount ** np.arange(n)
    direct = (g * (TASK.q * s**2 + TASK.r * r.controls**2)).sum(1)
    direct += TASK.discount**n * TASK.q_final * r.states[:, -1] ** 2
    assert np.allclose(r.cost, direct)
    # replay: the same noise (recorded, or the same seed) at another gain
    again = TASK.simulate(-1.0, k_roll, noise=r.noise)
    assert np.array_equal(again.states, r.states) and np.array_equal(again.step_costs, r.step_costs)
    other = TASK.simulate(-2.0, k_roll, seed=3)
    assert np.array_equal(other.noise.eps, r.noise.eps)
    assert np.array_equal(other.states[:, 0], r.states[:, 0])
    assert not np.allclose(other.states[:, 1:], r.states[:, 1:])
    # one gain per rollout equals the rollouts at each gain
    gains = np.linspace(-2, 0, k_roll)
    mixed = TASK.simulate(gains, k_roll, noise=r.noise)
    single = TASK.simulate(gains[7], k_roll, noise=r.noise)
    assert np.allclose(mixed.states[7], single.states[7])


def test_rollouts_refuse_bad_input():
    r = TASK.simulate(-1.0, 4, seed=0)
    with pytest.raises(ValueError, match="either seed or noise"):
        TASK.simulate(-1.0, 4, seed=1, noise=r.noise)
    with pytest.raises(ValueError, match="noise must hold"):
        TASK.simulate(-1.0, 5, noise=r.noise)
    with pytest.raises(ValueError, match="k must"):
        TASK.simulate(np.zeros(3), 4)
    with pytest.raises(ValueError, match="k contains NaN"):
        TASK.simulate(np.nan, 4)
    with pytest.raises(ValueError, match="n_rollouts"):
        TASK.simulate(-1.0, 0)
    with pytest.raises(ValueError, match=r"noise\.system"):
        LinearQuadraticNoise(np.zeros((2, 3)), np.zeros((2, 4)), np.zeros(2))
    with pytest.raises(ValueError, match="exploration > 0"):
        _ = linear_quadratic_task(exploration=0.0).simulate(-1.0, 4, seed=0).step_scores


@pytest.mark.parametrize(
    ("settings", "match"),
    [
        ({"r": 0.0}, "r must"),
        ({"q": -1.0}, "q must"),
        ({"discount": 1.5}, "discount must"),
        ({"discount": 0.0}, "discount must"),
        ({"n_steps": 0}, "n_steps must"),
        ({"n_steps": 2.0}, "n_steps must"),
        ({"a": np.nan}, "a must"),
        ({"a": True}, "a must"),
        ({"exploration": -0.1}, "exploration must"),
        ({"start_std": -1.0}, "start_std must"),
        ({"horizon": 5}, "unknown settings"),
    ],
)
def test_task_refuses_bad_settings(settings, match):
    with pytest.raises(ValueError, match=match):
        linear_quadratic_task(**settings)


def test_optimal_gain_refuses_a_cost_that_does_not_depend_on_k():
    task = linear_quadratic_task(n_steps=1, start_mean=0.0, start_std=0.0)
    with pytest.raises(ValueError, match="does not depend on k"):
        task.optimal_gain()


# -- estimators: unbiased for dJ/dk at three gains -------------------------------------------


@pytest.mark.parametrize("baseline", ["none", "leave_one_out", "optimal"])
def test_gpomdp_is_unbiased(baseline):
    est = GPOMDP(baseline)
    for i, k in enumerate(GAINS):
        r = TASK.simulate(k, K_GRAD, seed=200 + i)
        g = est(r.step_costs, r.step_scores[..., None])
        check_close(f"GPOMDP {baseline} k = {k}", g.gradient, g.stderr, TASK.gradient(k))
        if baseline != "none":  # without a baseline 4 s.e. is ~20 % of J′ at k = −1
            check_power("GPOMDP", g.stderr, TASK.gradient(k))
        assert g.value == pytest.approx(r.cost.mean(), rel=1e-12)


def test_gpomdp_has_lower_variance_than_reinforce_on_the_same_rollouts():
    for i, k in enumerate(GAINS):
        r = TASK.simulate(k, K_GRAD, seed=300 + i)
        reinforce = LikelihoodRatio("leave_one_out")(r.cost, r.score)
        gpomdp = GPOMDP("leave_one_out")(r.step_costs, r.step_scores[..., None])
        print(f"k = {k}: stderr REINFORCE {reinforce.stderr[0]:.4f}, GPOMDP {gpomdp.stderr[0]:.4f}")
        assert gpomdp.stderr[0] < 0.95 * reinforce.stderr[0]


@pytest.mark.slow
@pytest.mark.parametrize(("baseline", "k_batch"), [("leave_one_out", 5), ("optimal", 20)])
def test_gpomdp_is_exactly_unbiased_at_small_k(baseline, k_batch):
    """10⁵ rollouts in batches of K = 5 (20): the mean of the batch estimates is J′.

    The optimal baseline needs K = 20 to give a useful standard error. Estimated from the
    whole batch rather than leave-one-out, its N = 20 baselines make the mean of these
    batch estimates the wrong sign (measured: z = +29, −29, −57), so this check fails for
    that estimator (and by −6 % at K = 1000, benchmarks/README.md).
    """
    est = GPOMDP(baseline)
    n_batch = 100_000 // k_batch
    for i, k in enumerate(GAINS):
        r = TASK.simulate(k, 100_000, seed=400 + i)
        costs = r.step_costs.reshape(n_batch, k_batch, -1)
        scores = r.step_scores.reshape(n_batch, k_batch, -1, 1)
        g = np.array([est(c, s).gradient[0] for c, s in zip(costs, scores, strict=True)])
        check_close(
            f"GPOMDP {baseline} (K = {k_batch}) k = {k}",
            g.mean(),
            g.std(ddof=1) / np.sqrt(g.size),
            TASK.gradient(k),
        )


@pytest.mark.parametrize("common", [True, False], ids=["crn", "independent"])
def test_central_differences_are_unbiased_for_the_central_difference_of_j(common):
    est = CentralDifferences(FD_STEP)
    for i, k in enumerate(GAINS):
        plus, minus = central_difference_points([k], FD_STEP)
        ((seed_plus, seed_minus),) = central_difference_seeds(500 + i, 1, common=common)
        c_plus = TASK.simulate(plus[0, 0], K_GRAD, seed=seed_plus).cost
        c_minus = TASK.simulate(minus[0, 0], K_GRAD, seed=seed_minus).cost
        g = est(c_plus[:, None], c_minus[:, None])
        exact = (TASK.cost(k + FD_STEP) - TASK.cost(k - FD_STEP)) / (2 * FD_STEP)
        check_close(f"FD common={common} k = {k}", g.gradient, g.stderr, exact)
        # the O(h²) error of the central difference itself, h = 0.02: at most 0.14 % of J′
        # (k = −0.5), i.e. 0.5 s.e. of the CRN estimate, hence the comparison with it
        assert abs(exact - TASK.gradient(k)) < 2e-3 * abs(TASK.gradient(k))
        if common:
            check_power("FD with CRN", g.stderr, TASK.gradient(k))
        assert g.n_paths == 2 * K_GRAD


def test_common_random_numbers_lower_the_variance_of_finite_differences():
    """Per-pair variance with the same seed for + and − against independent seeds."""
    k_pairs = 20_000
    for i, k in enumerate(GAINS):
        var = {}
        for common in (True, False):
            ((sp, sm),) = central_difference_seeds(600 + i, 1, common=common)
            c_plus = TASK.simulate(k + FD_STEP, k_pairs, seed=sp).cost[:, None]
            c_minus = TASK.simulate(k - FD_STEP, k_pairs, seed=sm).cost[:, None]
            var[common] = CentralDifferences(FD_STEP)(c_plus, c_minus).per_sample.var(ddof=1)
        ratio = var[False] / var[True]
        print(
            f"k = {k}: per-pair variance CRN {var[True]:.3g}, "
            f"independent {var[False]:.3g}, ratio {ratio:.0f}"
        )
        assert ratio > 100


def test_central_difference_helpers():
    plus, minus = central_difference_points([1.0, -2.0, 0.5], 0.1)
    assert np.allclose(plus - minus, 0.2 * np.eye(3))
    shared = central_difference_seeds(7, 3, common=True)
    assert all(a is shared[0][0] and b is shared[0][0] for a, b in shared)
    independent = central_difference_seeds(7, 3, common=False)
    states = {tuple(s.generate_state(2)) for pair in independent for s in pair}
    assert len(states) == 6
    # a multi-parameter objective with a known gradient: L = θᵀθ + noise (the same in ±)
    theta = np.array([1.0, -2.0, 0.5])
    noise = np.random.default_rng(0).normal(size=(100, 1))
    cost = lambda pts: (pts**2).sum(-1)[None, :] + noise  # noqa: E731
    g = CentralDifferences(0.1)(cost(plus), cost(minus))
    assert np.allclose(g.gradient, 2 * theta) and np.allclose(g.stderr, 0)


def test_natural_gradient_fisher_and_direction():
    """F̂ against F(k) = Σ m_t/σ²; the direction against J′/((1 + δ) F) (scalar k)."""
    nat = NaturalGradient()  # δ = 1e-3 relative to tr F̂ / P: λ = δ F̂ for P = 1
    for i, k in enumerate(GAINS):
        r = TASK.simulate(k, K_GRAD, seed=700 + i)
        fisher = TASK.fisher(k)
        for label, score in (("rollout", r.score), ("per step", r.step_scores[..., None])):
            terms = score[:, 0] ** 2 if score.ndim == 2 else (score[..., 0] ** 2).sum(1)
            f_hat = fisher_information(score)[0, 0]
            assert f_hat == pytest.approx(terms.mean(), rel=1e-12)
            check_close(f"F̂ ({label}) k = {k}", f_hat, terms.std(ddof=1) / np.sqrt(K_GRAD), fisher)
            vanilla = GPOMDP("leave_one_out")(r.step_costs, r.step_scores[..., None])
            d = nat(score, vanilla)
            exact = TASK.gradient(k) / ((1 + nat.damping) * fisher)
            check_close(f"natural ({label}) k = {k}", d.gradient, d.stderr, exact)
            check_power("natural", d.stderr, exact)
            assert np.sign(d.gradient[0]) == np.sign(vanilla.gradient[0])


def test_natural_gradient_is_the_damped_solve():
    rng = np.random.default_rng(1)
    score = rng.normal(size=(400, 2)) @ np.array([[1.0, 0.5], [0.0, 2.0]])
    cost = score @ np.array([1.0, -1.0]) + rng.normal(size=400)
    vanilla = LikelihoodRatio("leave_one_out")(cost, score)
    f_hat = score.T @ score / 400
    for damping, scale in ((1e-3, "trace"), (0.5, "trace"), (0.2, "fixed"), (0.0, "fixed")):
        lam = damping * np.trace(f_hat) / 2 if scale == "trace" else damping
        d = NaturalGradient(damping, scale)(score, vanilla)
        assert np.allclose(d.gradient, np.linalg.solve(f_hat + lam * np.eye(2), vanilla.gradient))
        assert np.allclose(d.per_sample.mean(0), d.gradient)
    singular = np.hstack([score[:, :1], np.zeros((400, 1))])
    with pytest.raises(ValueError, match="singular"):
        NaturalGradient(0.0)(singular, LikelihoodRatio()(cost, singular))
    with pytest.raises(ValueError, match="K = 10"):
        NaturalGradient()(score[:10], vanilla)


def test_enac_is_the_natural_gradient():
    enac = EpisodicNAC()
    for i, k in enumerate(GAINS):
        r = TASK.simulate(k, K_GRAD, seed=800 + i)
        g = enac(r.cost, r.score)
        exact = TASK.gradient(k) / TASK.fisher(k)
        check_close(f"eNAC k = {k}", g.gradient, g.stderr, exact)
        check_power("eNAC", g.stderr, exact)
        check_close(f"eNAC intercept k = {k}", g.value, g.value_stderr, TASK.cost(k))
        assert np.allclose(g.per_sample.mean(0), g.gradient)


@pytest.mark.parametrize("symmetric", [False, True], ids=["plain", "symmetric"])
def test_pgpe_matches_the_smoothed_cost(symmetric):
    """θ_i = μ + σ_θ ε_i, deterministic-in-θ rollouts; ∇ of E[J(μ + σ_θ ε)] in μ and σ_θ."""
    std = 0.2
    est = PGPE(symmetric=symmetric)
    for i, mean in enumerate((-2.5, -1.5, -1.0)):
        eps = np.random.default_rng(900 + i).standard_normal((K_GRAD, 1))
        theta = pgpe_parameters([mean], std, eps, symmetric=symmetric)
        if symmetric:
            cost = np.stack(
                [TASK.simulate(theta[:, j, 0], K_GRAD, seed=950 + 2 * i + j).cost for j in (0, 1)],
                axis=1,
            )
        else:
            cost = TASK.simulate(theta[:, 0], K_GRAD, seed=950 + i).cost
        g = est(cost, eps, std)
        value, d_mean, d_std = TASK.smoothed_cost(mean, std)
        check_close(f"PGPE μ symmetric={symmetric} μ = {mean}", g.gradient[0], g.stderr[0], d_mean)
        check_close(f"PGPE σ symmetric={symmetric} μ = {mean}", g.gradient[1], g.stderr[1], d_std)
        check_close(f"PGPE J_σ symmetric={symmetric} μ = {mean}", g.value, g.value_stderr, value)
        if mean != -1.5:  # near k* the μ-gradient is about 0
            check_power("PGPE μ", g.stderr[0], d_mean)


@pytest.mark.slow
def test_reported_standard_errors_match_the_spread_over_batches():
    """300 batches of K = 2000 at k = −1: reported stderr against the spread of the estimates."""
    k, n_batch, k_batch = -1.0, 300, 2000
    n = n_batch * k_batch
    r = TASK.simulate(k, n, seed=1000)
    step_costs = r.step_costs.reshape(n_batch, k_batch, -1)
    steps = r.step_scores.reshape(n_batch, k_batch, -1, 1)
    scores = r.score.reshape(n_batch, k_batch, 1)
    eps = np.random.default_rng(1001).standard_normal((n, 1))
    pgpe_cost = TASK.simulate(k + 0.2 * eps[:, 0], n, seed=1002).cost.reshape(n_batch, k_batch)
    eps = eps.reshape(n_batch, k_batch, 1)
    cases = {
        "GPOMDP optimal": lambda b: GPOMDP("optimal")(step_costs[b], steps[b]),
        "natural": lambda b: NaturalGradient()(steps[b], GPOMDP()(step_costs[b], steps[b])),
        "eNAC": lambda b: EpisodicNAC()(step_costs[b].sum(1), scores[b]),
        "PGPE": lambda b: PGPE()(pgpe_cost[b], eps[b], 0.2),
    }
    for name, fn in cases.items():
        out = [fn(b) for b in range(n_batch)]
        for j in range(out[0].gradient.size):
            spread = np.std([o.gradient[j] for o in out], ddof=1)
            reported = np.mean([o.stderr[j] for o in out])
            print(f"{name} [{j}]: reported {reported:.4g}, spread {spread:.4g}")
            assert reported == pytest.approx(spread, rel=0.2), (name, j)


# -- bad input of the estimators ----------------------------------------------------------


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: GPOMDP("mean"), "baseline must"),
        (lambda: PGPE(baseline="optimal"), "baseline must"),
        (lambda: PGPE(symmetric="yes"), "symmetric must"),
        (lambda: NaturalGradient(-1.0), "damping must"),
        (lambda: NaturalGradient(damping_scale="max"), "damping_scale must"),
        (lambda: CentralDifferences(0.0), "step must"),
        (lambda: central_difference_seeds(0, 2, common="yes"), "common must"),
        (lambda: central_difference_points([[1.0]], 0.1), "theta must"),
    ],
)
def test_estimator_settings_are_checked_at_construction(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_estimators_refuse_inconsistent_arrays():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="step_scores must have shape"):
        GPOMDP()(rng.normal(size=(5, 4)), rng.normal(size=(5, 3, 1)))
    with pytest.raises(ValueError, match="step_costs contains NaN"):
        GPOMDP()(np.full((5, 4), np.nan), rng.normal(size=(5, 4, 1)))
    with pytest.raises(ValueError, match="cost_minus must have the shape"):
        CentralDifferences(0.1)(np.zeros((5, 2)), np.zeros((5, 1)))
    with pytest.raises(ValueError, match="K >= P \\+ 2"):
        EpisodicNAC()(np.zeros(3), rng.normal(size=(3, 2)))
    with pytest.raises(ValueError, match="rank deficient"):
        EpisodicNAC()(rng.normal(size=10), np.ones((10, 1)))
    with pytest.raises(ValueError, match="cost must have shape \\(5, 2\\)"):
        PGPE(symmetric=True)(np.zeros(5), rng.normal(size=(5, 1)), 0.1)
    with pytest.raises(ValueError, match="std must be > 0"):
        PGPE()(np.zeros(5), rng.normal(size=(5, 1)), 0.0)
    with pytest.raises(TypeError, match="estimate must be a GradientEstimate"):
        NaturalGradient()(rng.normal(size=(5, 1)), np.zeros(1))
    assert isinstance(PGPE()(rng.normal(size=5), rng.normal(size=(5, 2)), 0.1), GradientEstimate)
