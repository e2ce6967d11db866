"""Bad input to fepg.gradients raises a clear error that names the problem."""

import numpy as np
import pytest

from fepg.gradients import (
    FreeEnergy,
    LikelihoodRatio,
    casadi_theta_jacobian,
    free_energy,
    girsanov_score,
    likelihood_ratio,
    score_accumulator,
)
from fepg.sde import JumpDiffusion, simulate

K = 6
GRID = np.linspace(0.0, 1.0, 5)
ESTIMATORS = [
    pytest.param(LikelihoodRatio("leave_one_out"), id="likelihood_ratio"),
    pytest.param(FreeEnergy(1.0), id="free_energy"),
]


def ou(with_jacobian=True):
    model = JumpDiffusion(lambda t, x: -x + 0.3, np.array([[0.5]]), noise="additive", name="ou")
    if with_jacobian:
        model.theta_jacobian = lambda t, x, u: np.ones((x.shape[0], 1, 1))
    return model


def good_batch():
    rng = np.random.default_rng(0)
    return rng.random(K), rng.normal(size=(K, 2)), rng.normal(size=(K, 2))


# -- ρ and the estimator settings -------------------------------------------------------------
@pytest.mark.parametrize("rho", [0.0, -1.0, np.nan, np.inf, -np.inf, "1", None, [1.0]])
def test_rho_must_be_finite_and_positive(rho):
    match = r"rho must be finite and > 0, got"
    with pytest.raises(ValueError, match=match):
        FreeEnergy(rho)
    cost, score, _ = good_batch()
    with pytest.raises(ValueError, match=match):
        free_energy(cost, score, rho=rho)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (
            lambda: LikelihoodRatio("avg"),
            r"baseline must be one of \('leave_one_out', 'batch_mean', 'optimal', 'none'\), "
            r"got 'avg'",
        ),
        (lambda: LikelihoodRatio(None), r"baseline must be .*, got None"),
        (
            lambda: likelihood_ratio(*good_batch()[:2], baseline="Mean"),
            r"baseline must be .*, got 'Mean'",
        ),
        (
            lambda: FreeEnergy(1.0, risk="neutral"),
            r"risk must be 'seeking' or 'averse', got 'neutral'",
        ),
        (
            lambda: FreeEnergy(1.0, rho_scale="std"),
            r"rho_scale must be 'fixed' or 'range', got 'std'",
        ),
        (
            lambda: free_energy(*good_batch()[:2], rho=1.0, risk="risky"),
            r"risk must be 'seeking' or 'averse', got 'risky'",
        ),
        (
            lambda: free_energy(*good_batch()[:2], rho=1.0, rho_scale="max"),
            r"rho_scale must be 'fixed' or 'range', got 'max'",
        ),
    ],
)
def test_unknown_settings(make, match):
    with pytest.raises(ValueError, match=match):
        make()


# -- batch shapes and values --------------------------------------------------------------------
@pytest.mark.parametrize("estimator", ESTIMATORS)
@pytest.mark.parametrize(
    ("change", "match"),
    [
        (
            lambda c, s, g: (c[:, None], s, g),
            r"cost must have shape \(K,\) with K >= 2, got shape \(6, 1\)",
        ),
        (
            lambda c, s, g: (c[:1], s[:1], g[:1]),
            r"cost must have shape \(K,\) with K >= 2, got shape \(1,\)",
        ),
        (lambda c, s, g: (c, s[:, 0], g), r"score must have shape \(6, P\), got shape \(6,\)"),
        (lambda c, s, g: (c, s[:-1], g), r"score must have shape \(6, P\), got shape \(5, 2\)"),
        (lambda c, s, g: (c, s[None], g), r"score must have shape \(6, P\), got shape \(1, 6, 2\)"),
        (
            lambda c, s, g: (c, s, g[:, 0]),
            r"cost_grad must have the shape of score \(6, 2\), got \(6,\)",
        ),
        (
            lambda c, s, g: (c, s, g[:, :1]),
            r"cost_grad must have the shape of score \(6, 2\), got \(6, 1\)",
        ),
    ],
)
def test_wrong_shapes(estimator, change, match):
    cost, score, grad = change(*good_batch())
    with pytest.raises(ValueError, match=match):
        estimator(cost, score, grad)


@pytest.mark.parametrize("estimator", ESTIMATORS)
def test_non_finite_costs_name_the_rollouts(estimator):
    cost, score, grad = good_batch()
    cost[3] = np.nan
    with pytest.raises(ValueError, match=r"cost is NaN or inf for rollouts \[3\]"):
        estimator(cost, score, grad)
    cost[1], cost[4] = np.inf, -np.inf
    with pytest.raises(ValueError, match=r"cost is NaN or inf for rollouts \[1, 3, 4\]"):
        estimator(cost, score, grad)


@pytest.mark.parametrize("estimator", ESTIMATORS)
def test_non_finite_score_or_cost_grad(estimator):
    cost, score, grad = good_batch()
    bad = score.copy()
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"score contains NaN or inf"):
        estimator(cost, bad, grad)
    bad = grad.copy()
    bad[0, 0] = np.inf
    with pytest.raises(ValueError, match=r"cost_grad contains NaN or inf"):
        estimator(cost, score, bad)


# -- paths the score cannot use ---------------------------------------------------------------
def test_paths_without_recorded_noise():
    model = ou()
    paths = simulate(model, [1.0], GRID, K, seed=0, record_noise=False)
    with pytest.raises(ValueError, match=r"recorded noise \(simulate with record_noise=True\)"):
        girsanov_score(model, paths)


@pytest.mark.parametrize("save_at", ["final", np.array([0, 2, 4])])
def test_paths_without_every_time_point(save_at):
    model = ou()
    paths = simulate(model, [1.0], GRID, K, seed=0, save_at=save_at)
    with pytest.raises(ValueError, match=r"every time point \(simulate with save_at='all'\)"):
        girsanov_score(model, paths)


def test_controlled_model_paths_without_controls():
    from dataclasses import replace

    model = JumpDiffusion(lambda t, x, u: -x + u, np.array([[0.5]]), noise="additive")
    model.theta_jacobian = lambda t, x, u: np.ones((x.shape[0], 1, 1))
    paths = replace(simulate(model, [1.0], GRID, K, seed=0, policy=lambda t, x: -x), u=None)
    with pytest.raises(ValueError, match=r"takes a control but the paths have no recorded u"):
        girsanov_score(model, paths)


# -- the θ-Jacobian ---------------------------------------------------------------------------
def test_missing_or_bad_jacobian():
    model = ou(with_jacobian=False)
    paths = simulate(model, [1.0], GRID, K, seed=0)
    with pytest.raises(TypeError, match=r"ou declares no theta_jacobian; pass jacobian="):
        girsanov_score(model, paths)
    with pytest.raises(TypeError, match=r"ou declares no theta_jacobian"):
        score_accumulator(model)
    with pytest.raises(TypeError, match=r"jacobian must be callable \(t, x, u\) -> \(K, n, P\)"):
        girsanov_score(model, paths, jacobian=np.ones((K, 1, 1)))
    with pytest.raises(ValueError, match=r"jacobian must return shape \(6, 1, P\), got \(6, 1\)"):
        girsanov_score(model, paths, jacobian=lambda t, x, u: np.ones((x.shape[0], 1)))
    with pytest.raises(
        ValueError, match=r"jacobian must return shape \(6, 1, P\), got \(6, 2, 1\)"
    ):
        girsanov_score(model, paths, jacobian=lambda t, x, u: np.ones((x.shape[0], 2, 1)))


@pytest.mark.parametrize("until", [-1, 5, 100])
def test_until_out_of_range(until):
    model = ou()
    paths = simulate(model, [1.0], GRID, K, seed=0)
    with pytest.raises(ValueError, match=rf"until must lie in \[0, 4\], got {until}"):
        girsanov_score(model, paths, until=until)


def test_until_must_be_an_integer():
    model = ou()
    paths = simulate(model, [1.0], GRID, K, seed=0)
    with pytest.raises((TypeError, ValueError), match="until"):
        girsanov_score(model, paths, until=2.5)


def test_casadi_theta_of_wrong_length():
    ca = pytest.importorskip("casadi")
    t, x, u, th = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("th", 2)
    fun = ca.Function("f", [t, x, u, th], [ca.vertcat(x[1], th[0] * x[0] + th[1] * u)])
    with pytest.raises(ValueError, match=r"theta"):
        jac = casadi_theta_jacobian(fun, np.ones(3))
        jac(0.0, np.ones((3, 2)), np.ones((3, 1)))
