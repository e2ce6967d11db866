"""The parameter-space policy-search family on the ask/tell interface, on the LQ task.

Tolerance. The default LQ task (``linear_quadratic_task()``) has k* ≈ −1.511,
J(k*) ≈ 2.255, curvature J''(k*) ≈ 1.42, and the total cost of one rollout at k* has a
standard deviation ≈ 1.39 (start, exploration and system noise). At |k − k*| = 0.15|k*|
≈ 0.227 the excess cost ½ J'' δ² ≈ 0.036 is 1.6 % of J* and 1/39 of one rollout's
noise, so telling such a k from k* by its costs takes about (1.39/0.036)² ≈ 1500
rollouts: the tolerance below is what a few thousand rollouts can resolve. The
methods see only their own noisy rollouts, so with a floor on the exploration their
mean ends in a stationary spread around k*; each test checks the final mean of seeds
0..9 and asks for at least 9 of 10 within the tolerance.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from scipy.special import xlogy

from fepg.gradients import PGPE
from fepg.tasks import ParameterRollouts, StepCosts, StepRollouts, linear_quadratic_task
from fepg.train import (
    CEM,
    CMAES,
    PI2,
    PIBB,
    EpisodicREPS,
    Method,
    ParameterGradient,
    PoWER,
    optimize,
)

TASK = linear_quadratic_task()
K_STAR = TASK.optimal_gain()
TOL = 0.15 * abs(K_STAR)
SEEDS = range(10)

# name: (make(seed) -> method, rollout budget). Ranking methods start at k0 = 0 with
# exploration = 1; the gradient method at k0 = −0.5 (near k = 0, the edge of closed-loop
# stability a + b k = 1, the sampled gradient is too large and noisy for a fixed step).
METHODS = {
    "CEM": (
        lambda s: CEM([0.0], 1.0, n_rollouts=20, smoothing=0.05, extra_std=0.1, seed=s),
        4000,
    ),
    "PIBB": (
        lambda s: PIBB([0.0], 1.0, n_rollouts=100, covariance_update="adapt", min_std=0.4, seed=s),
        6000,
    ),
    "EpisodicREPS": (
        lambda s: EpisodicREPS([0.0], 1.0, n_rollouts=100, epsilon=0.1, min_std=0.4, seed=s),
        6000,
    ),
    "CMAES": (lambda s: CMAES([0.0], 1.0, n_rollouts=100, seed=s), 10000),
    "ParameterGradient": (
        lambda s: ParameterGradient(
            PGPE(symmetric=True), [-0.5], 0.2, step_size=0.01, n_rollouts=40, seed=s
        ),
        6000,
    ),
}


def needs_cma(name: str) -> None:
    if name == "CMAES":
        pytest.importorskip("cma")


def tell_samples(method, thetas, costs):
    """Tell ``method`` the costs of samples chosen by the test, not drawn by its ask().

    The protocol accepts only the request of the last ask(); the exact-limit tests need
    samples of their own (mirrored about μ, or shared by two methods), so the pending ask
    is replaced by a request of the chosen thetas (``_pending``, the private bookkeeping of
    fepg.train's MethodBase) before the public tell, which checks and uses it as it would
    a drawn request.
    """
    method.ask()
    request = ParameterRollouts(np.asarray(thetas, dtype=float))
    method._pending = request
    return method.tell(request, costs)


@pytest.mark.parametrize("name", list(METHODS))
def test_reaches_the_optimal_gain_on_nine_of_ten_seeds(name):
    needs_cma(name)
    make, budget = METHODS[name]
    errors = []
    for s in SEEDS:
        result = optimize(make(s), TASK, max_rollouts=budget, seed=100 + s)
        assert result.rollouts <= budget
        errors.append(abs(result.theta[0] - K_STAR))
    assert sum(e <= TOL for e in errors) >= 9, f"{name}: |k − k*| = {np.round(errors, 3)}"


@pytest.mark.parametrize("name", list(METHODS))
def test_the_same_seeds_give_the_same_history(name):
    needs_cma(name)
    make, _ = METHODS[name]
    a, b = (optimize(make(3), TASK, max_rollouts=600, seed=7) for _ in range(2))
    np.testing.assert_array_equal(a.thetas, b.thetas)
    assert set(a.history) == set(b.history)
    for key in a.history:
        if key != "seconds":
            np.testing.assert_array_equal(a.history[key], b.history[key], err_msg=key)
    c = optimize(make(4), TASK, max_rollouts=600, seed=7)
    assert not np.array_equal(a.thetas, c.thetas)


@pytest.mark.parametrize("name", list(METHODS))
def test_is_an_ask_tell_method(name):
    needs_cma(name)
    method = METHODS[name][0](0)
    assert isinstance(method, Method)
    assert tuple(method.asks) == (ParameterRollouts,)
    request = method.ask()
    assert isinstance(request, ParameterRollouts)
    assert method.ask() is request  # asking again before the tell draws nothing new
    assert request.thetas.shape == (method.n_rollouts, 1)
    assert request.n_rollouts == method.n_rollouts
    info = method.tell(request, TASK.costs(request.thetas, 0))
    assert all(isinstance(v, float) for v in info.values())
    assert method.mean.shape == (1,)
    assert method.stop() is None


def test_optimize_records_the_history():
    method = CEM([0.0], 1.0, n_rollouts=20, seed=0)
    result = optimize(method, TASK, max_rollouts=105, seed=0)
    h = result.history
    assert result.n_updates == 5 and result.rollouts == 100  # a 6th ask would exceed 105
    np.testing.assert_array_equal(h["rollouts"], [20, 40, 60, 80, 100])
    np.testing.assert_array_equal(h["steps"], h["rollouts"] * TASK.n_steps)
    assert np.all(np.isnan(h["step_size"])) and np.all(np.isnan(h["grad_norm"]))
    np.testing.assert_allclose(h["cost"], TASK.cost(result.thetas[1:, 0]), rtol=1e-12)
    np.testing.assert_array_equal(result.costs, h["cost"])
    assert np.all(np.diff(h["seconds"]) >= 0) and "std" in h
    unmonitored = optimize(CEM([0.0], 1.0, seed=0), TASK, max_rollouts=40, monitor=False)
    assert np.all(np.isnan(unmonitored.costs))


def test_optimize_mean_cost_is_the_batch_mean():
    thetas = np.array([[-1.0], [-1.2], [-1.4], [-0.8]])

    class Recorder:
        asks = (ParameterRollouts,)
        n_rollouts = 4
        mean = np.array([-1.0])

        def __init__(self):
            self.told = []

        def ask(self):
            return ParameterRollouts(thetas)

        def tell(self, request, costs):
            self.told.append(np.array(costs))
            return {}

        def stop(self):
            return None

        def state(self):
            return {}

        def load_state(self, state):
            pass

    rec = Recorder()
    result = optimize(rec, TASK, max_rollouts=8, seed=5)
    assert len(rec.told) == 2
    np.testing.assert_allclose(result.history["mean_cost"], [c.mean() for c in rec.told])
    root = np.random.SeedSequence(5)
    first = np.random.SeedSequence(root.entropy, spawn_key=(0,))
    np.testing.assert_array_equal(rec.told[0], TASK.costs(thetas, first))


def test_parameter_gradient_reports_its_step():
    method = ParameterGradient(PGPE(), [-1.0], 0.2, step_size=0.01, decay=1.0, seed=0)
    h = optimize(method, TASK, max_rollouts=60, seed=0).history
    np.testing.assert_allclose(h["step_size"], [0.01, 0.005, 0.01 / 3])
    assert np.all(h["grad_norm"] > 0)


# -- the exact limits ----------------------------------------------------------------------


def symmetric_samples(mu, spread, half):
    """2·half samples mirrored about μ: their mean is μ up to rounding."""
    d = np.random.default_rng(11).standard_normal((half, mu.size)) * spread
    return np.vstack([mu + d, mu - d])


@pytest.mark.parametrize("covariance", ["diagonal", "full"])
def test_cem_with_elite_fraction_one_keeps_a_symmetric_mean(covariance):
    mu = np.array([0.7, -1.3])
    cem = CEM(mu, 0.5, n_rollouts=10, elite_fraction=1.0, covariance=covariance, seed=0)
    thetas = symmetric_samples(mu, 0.5, 5)
    tell_samples(cem, thetas, np.random.default_rng(2).standard_normal(10))
    np.testing.assert_allclose(cem.mean, thetas.mean(0), rtol=0, atol=0)
    # μ ± d_i rounded (u·|θ| each) and their sum of 10 (9u·max|θ|): within 10u·max|θ| of
    # μ (u = eps/2), about 3e-15 here, more than the former atol 1e-15
    atol = 16 * np.finfo(float).eps * np.abs(thetas).max()
    np.testing.assert_allclose(cem.mean, mu, rtol=0, atol=atol)


def test_pibb_at_zero_temperature_returns_the_best_sample():
    pibb = PIBB([0.0, 0.0], 1.0, n_rollouts=6, eliteness=math.inf, seed=0)
    request = pibb.ask()
    costs = np.array([3.0, 1.0, 2.0, 5.0, 4.0, 6.0])
    pibb.tell(request, costs)
    np.testing.assert_array_equal(pibb.mean, request.thetas[1])
    np.testing.assert_array_equal(PIBB.weights(costs, math.inf), np.eye(6)[1])
    # the limit: h = 1e3 gives the best sample to within exp(−h / 5)
    np.testing.assert_allclose(PIBB.weights(costs, 1e3), np.eye(6)[1], atol=1e-80)
    np.testing.assert_array_equal(PIBB.weights(np.ones(4), 10.0), np.full(4, 0.25))


# REPS guarantees KL(w ‖ uniform) <= ε exactly, for the KL as it computes it (the
# fepg.train._reps module docstring): (1/K) Σ_i φ(K w_i), φ(t) = t log t − t + 1, by
# t log1p(t − 1) − (t − 1) where |t − 1| <= 1/2. kl_to_uniform repeats those operations,
# so its value is the one EpisodicREPS.weights compared with ε, bit for bit.
REPS_LOG_ETA_TOL = 1e-10  # EpisodicREPS.weights' stated tolerance: log(η_hi / η_lo) <= 1e-10
U = np.finfo(float).eps / 2  # the unit round-off


def kl_to_uniform(w):
    if np.all(w == w[0]):
        return 0.0
    t = w.size * w
    r = t - 1.0
    near = np.abs(r) <= 0.5
    phi = np.empty_like(t)
    phi[near] = t[near] * np.log1p(r[near]) - r[near]
    phi[~near] = xlogy(t[~near], t[~near]) - r[~near]
    return float(np.sum(np.maximum(phi, 0.0)) / w.size)


def reps_active_tolerance(w, costs, eta, kl):
    """tol with KL(w ‖ q) >= ε (1 − tol) wherever the bound binds.

    EpisodicREPS.weights returns the weights at η_hi of a bisection bracket [η_lo, η_hi] with
    KL(w_lo) > ε >= KL(w_hi) as computed and log(η_hi / η_lo) <= REPS_LOG_ETA_TOL. Along
    log η the exact KL falls with slope s = Var_w(J) / (η² KL) (dKL/dβ = β Var_w(J),
    β = 1/η); over a bracket that narrow s is constant to far better than the factor 2
    allowed here, so KL(w_hi) >= KL(w_lo) (1 − 2 s REPS_LOG_ETA_TOL). Each computed KL
    is within δ KL of the exact one: a term of the sum has error <= 8u|r_i| + 20u φ_i
    (r_i = K w_i − 1; the rounding of K w_i, log1p or xlogy, the product and the
    difference), the rounding of the weights themselves adds as much again, and
    (1/K) Σ_i |r_i| <= √χ², χ² = (1/K) Σ_i r_i²; summation and the division by K add
    (log₂ K + 1) u. Both ends' errors count: tol = 2 s REPS_LOG_ETA_TOL + 2δ, with
    δ = 16 u √χ² / KL + (21 + log₂ K) u (about 5e-9 at ε = 1e-12, 4e-10 at ε = 0.1).
    """
    costs = np.asarray(costs, dtype=float)
    k = w.size
    mean = w @ costs
    s = (w @ (costs - mean) ** 2) / (eta**2 * kl)
    chi2 = np.mean((k * w - 1.0) ** 2)
    delta = (16 * math.sqrt(chi2) / kl + 21 + math.log2(k)) * U
    return 2 * s * REPS_LOG_ETA_TOL + 2 * delta


@pytest.mark.parametrize("epsilon", [1e-12, 1e-8, 1e-4])
def test_reps_with_a_vanishing_bound_does_not_move(epsilon):
    # KL(w ‖ uniform) <= ε and Pinsker: |μ' − θ̄| <= √(2ε) max_i |θ_i − θ̄|, θ̄ = μ here
    mu = np.array([-1.5, 0.2])
    reps = EpisodicREPS(mu, 0.3, n_rollouts=20, epsilon=epsilon, seed=0)
    thetas = symmetric_samples(mu, 0.3, 10)
    costs = np.random.default_rng(4).exponential(size=20)
    info = tell_samples(reps, thetas, costs)
    assert info["kl"] <= epsilon  # exactly: the bisection keeps the computed KL <= ε
    w, eta = EpisodicREPS.weights(costs, epsilon)
    assert kl_to_uniform(w) == info["kl"] and eta == info["eta"]
    assert info["kl"] >= epsilon * (1 - reps_active_tolerance(w, costs, eta, info["kl"]))
    # the factor covers the exact KL's excess over the computed one (δ above, < 1e-8)
    # and the rounding of μ' = Σ w_i θ_i (a few ulps of |θ| <= 2)
    bound = math.sqrt(2 * epsilon) * np.abs(thetas - mu).max(0)
    assert np.all(np.abs(reps.mean - mu) <= bound * (1 + 1e-8) + 1e-15)


@pytest.mark.parametrize("epsilon", [0.01, 0.1, 0.5, 1.0, 2.0])
def test_reps_weights_meet_the_kl_bound(epsilon):
    rng = np.random.default_rng(int(epsilon * 100))
    for _ in range(20):
        costs = rng.lognormal(size=30)
        w, eta = EpisodicREPS.weights(costs, epsilon)
        kl = kl_to_uniform(w)
        assert kl <= epsilon
        # the bound binds (ε < log 30) and is met to the solver's tolerance
        assert kl >= epsilon * (1 - reps_active_tolerance(w, costs, eta, kl))
        np.testing.assert_allclose(w.sum(), 1.0)
        boltzmann = np.exp(-(costs - costs.min()) / eta)
        np.testing.assert_allclose(w, boltzmann / boltzmann.sum(), rtol=1e-9)
    w, eta = EpisodicREPS.weights([1.0, 2.0, 3.0], 5.0)  # ε >= log 3: greedy
    np.testing.assert_array_equal(w, [1.0, 0.0, 0.0])
    assert eta == 0.0


def random_costs(rng, k):
    """Costs of many shapes: smooth, heavy-tailed, tied, tiny or huge spans and offsets."""
    kind = rng.integers(5)
    if kind == 0:
        c = rng.lognormal(sigma=rng.uniform(0.1, 3.0), size=k)
    elif kind == 1:
        c = rng.standard_cauchy(size=k)
    elif kind == 2:
        c = rng.integers(0, 4, size=k).astype(float)  # ties, at the minimum too
    elif kind == 3:
        c = rng.exponential(size=k)
        c[rng.integers(k)] = c.max() * 1e3  # one outlier
    else:
        c = rng.uniform(size=k)
    return c * 10 ** rng.uniform(-6, 6) + rng.uniform(-1e3, 1e3)


def test_reps_weights_never_exceed_the_kl_bound():
    # a property over 2000 random cost vectors and ε log-uniform in [1e-12, 1]: the
    # computed KL is <= ε, with no slack, and where the bound binds it is nearly active
    rng = np.random.default_rng(2024)
    for _ in range(2000):
        k = int(rng.integers(2, 201))
        costs = random_costs(rng, k)
        epsilon = 10 ** rng.uniform(-12, 0)
        w, eta = EpisodicREPS.weights(costs, epsilon)
        kl = kl_to_uniform(w)
        assert kl <= epsilon, (k, epsilon, kl)
        assert w.sum() == pytest.approx(1.0, abs=k * U * 4)
        if 0 < eta < math.inf and eta > 1e-12 * np.ptp(costs):  # the bisection's answer
            assert kl >= epsilon * (1 - reps_active_tolerance(w, costs, eta, kl)), (k, epsilon)
    # below any bracket: uniform weights, KL 0
    w, eta = EpisodicREPS.weights([0.0, 1.0, 2.0], 1e-300)
    assert kl_to_uniform(w) <= 1e-300


# -- bad input -------------------------------------------------------------------------------


BAD = [
    (lambda: CEM([0.0], 0.0), "exploration"),
    (lambda: CEM([0.0], -1.0), "exploration"),
    (lambda: PIBB([0.0], [0.0]), "exploration"),
    (lambda: EpisodicREPS([0.0], 1.0, epsilon=0.0), "epsilon"),
    (lambda: EpisodicREPS([0.0], 1.0, epsilon=-0.1), "epsilon"),
    (lambda: CEM([0.0], 1.0, elite_fraction=0.0), "elite_fraction"),
    (lambda: CEM([0.0], 1.0, elite_fraction=1.5), "elite_fraction"),
    (lambda: CEM([0.0], 1.0, n_rollouts=1), "n_rollouts"),
    (lambda: PIBB([0.0], 1.0, n_rollouts=1), "n_rollouts"),
    (lambda: EpisodicREPS([0.0], 1.0, n_rollouts=1), "n_rollouts"),
    (lambda: PIBB([0.0], 1.0, eliteness=0.0), "eliteness"),
    (lambda: PIBB([0.0], 1.0, decay=1.5), "decay"),
    (lambda: PIBB([0.0], 1.0, covariance_update="shrink"), "covariance_update"),
    (lambda: CEM([0.0], 1.0, covariance="banded"), "covariance"),
    (lambda: CEM([[0.0]], 1.0), "theta0"),
    (lambda: ParameterGradient(PGPE(), [0.0], 0.0, step_size=0.1), "exploration"),
    (lambda: ParameterGradient(PGPE(), [0.0], 1.0, step_size=0.1, n_rollouts=1), "n_rollouts"),
    (
        lambda: ParameterGradient(PGPE(symmetric=True), [0.0], 1.0, step_size=0.1, n_rollouts=5),
        "n_rollouts",
    ),
]


@pytest.mark.parametrize(("make", "name"), BAD)
def test_bad_settings_are_refused_naming_the_argument(make, name):
    with pytest.raises(ValueError, match=name):
        make()


@pytest.mark.parametrize(
    "make",
    [
        lambda: CEM([0.0], 1.0, elite=0.2),
        lambda: PIBB([0.0], 1.0, elite=0.2),
        lambda: EpisodicREPS([0.0], 1.0, elite=0.2),
        lambda: ParameterGradient(PGPE(), [0.0], 1.0, step_size=0.1, elite=0.2),
        lambda: CMAES([0.0], 1.0, elite=0.2),
    ],
)
def test_an_unknown_option_is_an_error_naming_it(make):
    with pytest.raises(TypeError, match="elite"):
        make()


def test_cma_settings_and_missing_package(monkeypatch):
    pytest.importorskip("cma")
    with pytest.raises(ValueError, match="exploration"):
        CMAES([0.0], 0.0)
    with pytest.raises(ValueError, match="n_rollouts"):
        CMAES([0.0], 1.0, n_rollouts=1)
    monkeypatch.setitem(sys.modules, "cma", None)
    with pytest.raises(ImportError, match=r'pip install "fepg\[family\]"'):
        CMAES([0.0], 1.0)


def test_cma_draws_leave_the_global_numpy_state_alone():
    pytest.importorskip("cma")
    before = np.random.get_state()[1].copy()  # noqa: NPY002 (the legacy global state)
    es = CMAES([0.0, 1.0], 0.5, seed=1)
    request = es.ask()
    es.tell(request, (request.thetas**2).sum(1))
    np.testing.assert_array_equal(np.random.get_state()[1], before)  # noqa: NPY002
    np.testing.assert_array_equal(request.thetas, CMAES([0.0, 1.0], 0.5, seed=1).ask().thetas)


def test_tell_checks_its_arrays():
    # a request of 3 rows told to a method of K = 4 (the method checks its request too)
    with pytest.raises(ValueError, match="thetas"):
        tell_samples(
            CEM([0.0], 1.0, n_rollouts=4, elite_fraction=0.5, seed=0), np.zeros((3, 1)), np.zeros(3)
        )
    cem = CEM([0.0], 1.0, n_rollouts=4, elite_fraction=0.5, seed=0)
    request = cem.ask()
    with pytest.raises(ValueError, match="costs"):
        cem.tell(request, [0.0, 1.0, np.nan, 2.0])
    with pytest.raises(ValueError, match="costs"):
        cem.tell(request, np.zeros(3))
    # the ask/tell protocol: each ask told once, with its own request
    once = r"tell\(request, answer\) .*each ask\(\) is told exactly once"
    with pytest.raises(RuntimeError, match=once):
        cem.tell(ParameterRollouts(request.thetas.copy()), np.zeros(4))  # another request
    assert cem.ask() is request  # the refused tells left the ask pending
    cem.tell(request, np.zeros(4))
    with pytest.raises(RuntimeError, match=once):
        cem.tell(request, np.zeros(4))  # a second tell
    with pytest.raises(RuntimeError, match=once):
        CEM([0.0], 1.0, n_rollouts=4, elite_fraction=0.5, seed=0).tell(
            request, np.zeros(4)
        )  # no ask
    with pytest.raises(TypeError, match="method"):
        optimize(object(), TASK, max_rollouts=10)
    with pytest.raises(ValueError, match="max_rollouts"):
        optimize(cem, TASK, max_rollouts=-1)


def test_lq_costs_are_the_rollouts_costs():
    gains = np.array([[-1.0], [-1.5], [-2.0]])
    np.testing.assert_array_equal(TASK.costs(gains, 9), TASK.simulate(gains[:, 0], 3, 9).cost)
    assert TASK.noiseless_cost([-1.5]) == TASK.cost(-1.5)
    with pytest.raises(ValueError, match="thetas"):
        TASK.costs(np.zeros((3, 2)), 0)


# -- PoWER (Kober & Peters 2009), episodic --------------------------------------------------


# K = 100 per update, the n_b = 300 best of the last 5 updates' samples, h = 3, σ adapted
# with a floor of 0.4; budget 6000 rollouts from k0 = 0, exploration = 1.
def make_power(s):
    return PoWER(
        [0.0], 1.0, n_rollouts=100, n_best=300, eliteness=3.0, memory=5,
        std_update="adapt", min_std=0.4, seed=s,
    )  # fmt: skip


def test_power_reaches_the_optimal_gain_on_nine_of_ten_seeds():
    errors = []
    for s in SEEDS:
        result = optimize(make_power(s), TASK, max_rollouts=6000, seed=100 + s)
        assert result.rollouts <= 6000
        errors.append(abs(result.theta[0] - K_STAR))
    assert sum(e <= TOL for e in errors) >= 9, f"PoWER: |k − k*| = {np.round(errors, 3)}"


def test_power_is_a_reproducible_ask_tell_method():
    assert isinstance(make_power(0), Method)
    a, b = (optimize(make_power(3), TASK, max_rollouts=600, seed=7) for _ in range(2))
    np.testing.assert_array_equal(a.thetas, b.thetas)
    np.testing.assert_array_equal(a.history["pool"], [100, 200, 300, 400, 500, 500])
    c = optimize(make_power(4), TASK, max_rollouts=600, seed=7)
    assert not np.array_equal(a.thetas, c.thetas)


def test_power_with_equal_costs_takes_the_mean_of_the_best():
    mu = np.array([0.7, -1.3])
    power = PoWER(mu, 0.5, n_rollouts=8, n_best=8, seed=0)
    request = power.ask()
    power.tell(request, np.full(8, 2.5))
    # the mean of 8 numbers summed in two orders: each within 7u·max|θ| of the exact one
    # (u = eps/2), so they may differ by 14u·max|θ|, about 4e-15 for |θ| near 3: more
    # than the former atol 1e-15, met only because the sums rounded kindly here
    atol = 16 * np.finfo(float).eps * np.abs(request.thetas).max()
    np.testing.assert_allclose(power.mean, request.thetas.mean(0), rtol=0, atol=atol)
    np.testing.assert_array_equal(power.std, [0.5, 0.5])  # "fixed"


def test_power_greedy_limits_return_the_best_sample_of_the_pool():
    for kwargs in ({"n_best": 1}, {"eliteness": math.inf}):
        power = PoWER([0.0, 0.0], 1.0, n_rollouts=4, seed=1, **kwargs)
        first = power.ask()
        power.tell(first, [3.0, 0.5, 2.0, 4.0])
        second = power.ask()
        power.tell(second, [1.0, 0.9, 5.0, 0.6])  # none beats 0.5 of the first batch
        np.testing.assert_allclose(power.mean, first.thetas[1], rtol=0, atol=1e-15)
    short = PoWER([0.0, 0.0], 1.0, n_rollouts=4, n_best=1, memory=1, seed=1)
    tell_samples(short, first.thetas, [3.0, 0.5, 2.0, 4.0])
    tell_samples(short, second.thetas, [1.0, 0.9, 5.0, 0.6])  # memory 1: first forgotten
    np.testing.assert_allclose(short.mean, second.thetas[3], rtol=0, atol=1e-15)


def test_power_with_memory_one_is_the_pibb_mean_update():
    costs = np.random.default_rng(3).exponential(size=10)
    power = PoWER([0.2, -0.4], 0.7, n_rollouts=10, n_best=10, memory=1, seed=5)
    pibb = PIBB([0.2, -0.4], 0.7, n_rollouts=10, covariance_update="fixed", seed=5)
    request = power.ask()
    power.tell(request, costs)
    tell_samples(pibb, request.thetas, costs)  # the same samples
    np.testing.assert_allclose(power.mean, pibb.mean, rtol=1e-14)


def test_power_adapts_the_exploration_by_the_same_weights():
    mu = np.array([1.0, 2.0])
    power = PoWER(mu, 0.5, n_rollouts=6, n_best=4, std_update="adapt", min_std=0.2, seed=2)
    request = power.ask()
    thetas = request.thetas
    costs = np.array([5.0, 1.0, 3.0, 2.0, 6.0, 4.0])
    power.tell(request, costs)
    best = np.argsort(costs)[:4]
    w = PIBB.weights(costs[best], 10.0)
    np.testing.assert_allclose(power.mean, w @ thetas[best], rtol=1e-14)
    expected = np.maximum(np.sqrt(w @ (thetas[best] - mu) ** 2), 0.2)
    np.testing.assert_allclose(power.std, expected, rtol=1e-14)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"exploration": 0.0}, "exploration"),
        ({"n_rollouts": 0}, "n_rollouts"),
        ({"n_best": 0}, "n_best"),
        ({"eliteness": 0.0}, "eliteness"),
        ({"memory": 0}, "memory"),
        ({"std_update": "decay"}, "std_update"),
        ({"min_std": -1.0}, "min_std"),
    ],
)
def test_power_refuses_bad_settings(kwargs, name):
    settings = {"exploration": 1.0, **kwargs}
    with pytest.raises(ValueError, match=name):
        PoWER([0.0], settings.pop("exploration"), **settings)
    with pytest.raises(TypeError, match="elite"):
        PoWER([0.0], 1.0, elite=0.2)


# -- PI2 (Theodorou, Buchli & Schaal 2010), step-based ------------------------------------


def test_pi2_with_equal_costs_steps_by_the_time_averaged_mean_noise():
    n = TASK.n_steps
    pi2 = PI2([0.3, -0.2], 0.5, n, n_rollouts=6, seed=0)
    request = pi2.ask()
    assert isinstance(request, StepRollouts) and request.thetas.shape == (6, n, 2)
    eps = request.thetas - np.array([0.3, -0.2])
    pi2.tell(request, StepCosts(np.full((6, n), 1.25)))  # no basis: no projection
    weights = np.arange(n, 0, -1.0)  # N − t
    expected = np.array([0.3, -0.2]) + weights @ eps.mean(0) / weights.sum()
    np.testing.assert_allclose(pi2.mean, expected, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(pi2.std, [0.5, 0.5])


def test_pi2_weights_are_the_normalised_exponential_of_the_cost_to_go():
    costs = np.random.default_rng(8).exponential(size=(7, 5))
    w = PI2.weights(costs, 10.0)
    to_go = np.array([[row[t:].sum() for t in range(5)] for row in costs])
    for t in range(5):
        np.testing.assert_allclose(w[:, t], PIBB.weights(to_go[:, t], 10.0), rtol=1e-12)
    greedy = PI2.weights(costs, math.inf)
    np.testing.assert_array_equal(greedy, (to_go == to_go.min(0)).astype(float))
    # a step whose costs to go tie is uniform, the others are not affected
    tied = costs.copy()
    tied[:, -1] = 2.0
    np.testing.assert_array_equal(PI2.weights(tied, 10.0)[:, -1], np.full(7, 1 / 7))


def test_lq_step_costs_are_the_rollouts_with_per_step_gains():
    gains = np.random.default_rng(1).normal(-1.5, 0.3, size=(4, TASK.n_steps, 1))
    answer = TASK.step_rollouts(gains, 3)
    assert isinstance(answer, StepCosts) and answer.basis is None  # one gain: no projection
    np.testing.assert_array_equal(answer.costs, TASK.simulate(gains[:, :, 0], 4, 3).step_costs)
    constant = np.full((4, TASK.n_steps, 1), -1.2)  # one gain per rollout: the usual rollouts
    np.testing.assert_allclose(
        TASK.step_rollouts(constant, 3).costs.sum(1),
        TASK.costs(np.full((4, 1), -1.2), 3),
        rtol=1e-14,
    )
    with pytest.raises(ValueError, match="thetas"):
        TASK.step_rollouts(np.zeros((4, TASK.n_steps)), 0)


# PI2 on the LQ task: K = 20, σ = 0.3 per step (fixed), h = 10, 8000 rollouts from k0 = 0.
# Its final gain random-walks around k* (seeds 0..9: |k − k*| from 0.05 to 0.56,
# median 0.25), so the stated tolerance is 0.4|k*|, not the family's 0.15|k*|.
def test_pi2_approaches_the_optimal_gain_on_nine_of_ten_seeds():
    errors = []
    for s in SEEDS:
        pi2 = PI2([0.0], 0.3, TASK.n_steps, n_rollouts=20, seed=s)
        result = optimize(pi2, TASK, max_rollouts=8000, seed=100 + s)
        assert result.rollouts <= 8000
        errors.append(abs(result.theta[0] - K_STAR))
    assert sum(e <= 0.4 * abs(K_STAR) for e in errors) >= 9, f"PI2: {np.round(errors, 3)}"
    again = optimize(PI2([0.0], 0.3, TASK.n_steps, seed=1), TASK, max_rollouts=50, seed=2)
    twice = optimize(PI2([0.0], 0.3, TASK.n_steps, seed=1), TASK, max_rollouts=50, seed=2)
    np.testing.assert_array_equal(again.thetas, twice.thetas)
    np.testing.assert_array_equal(again.history["steps"], again.history["rollouts"] * 20)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"exploration": 0.0}, "exploration"),
        ({"n_steps": 0}, "n_steps"),
        ({"n_rollouts": 0}, "n_rollouts"),
        ({"eliteness": -1.0}, "eliteness"),
        ({"decay": 1.5}, "decay"),
        ({"min_std": -0.1}, "min_std"),
    ],
)
def test_pi2_refuses_bad_settings(kwargs, name):
    settings = {"exploration": 1.0, "n_steps": 20, **kwargs}
    with pytest.raises(ValueError, match=name):
        PI2([0.0], settings.pop("exploration"), settings.pop("n_steps"), **settings)
    with pytest.raises(TypeError, match="elite"):
        PI2([0.0], 1.0, 20, elite=0.2)
    pi2 = PI2([0.0], 1.0, 20, n_rollouts=4)
    with pytest.raises(ValueError, match=r"costs must have shape \(4, 20\)"):
        pi2.tell(pi2.ask(), StepCosts(np.zeros((4, 19))))
    with pytest.raises(TypeError, match="StepCosts"):
        pi2.tell(pi2.ask(), np.zeros((4, 20)))  # bare costs: PI2 is told a StepCosts

    class CostsOnly:  # a task answering the parameter-space request only
        requests = (ParameterRollouts,)

        def costs(self, thetas, seed):
            return np.zeros(len(thetas))

    not_steps = r"PI2 asks for StepRollouts \(task\.step_rollouts\), which the CostsOnly task"
    with pytest.raises(TypeError, match=not_steps):
        optimize(pi2, CostsOnly(), max_rollouts=10)
    with pytest.raises(TypeError, match="declares no requests"):
        optimize(pi2, object(), max_rollouts=10)
