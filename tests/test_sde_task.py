"""SDETask: a user's controlled SDE, policy and cost as a task every episodic method runs on.

The test bed is the scalar linear SDE dx = (a x + b u) dt + s dW with u = θ₁ x + θ₂ and the
exploration u + ε, ε dt = σ dW_e. On the Euler grid x_k is Gaussian with
m_{k+1} = c m_k + b θ₂ Δt, v_{k+1} = c² v_k + (s² + b² σ²) Δt, c = 1 + (a + b θ₁) Δt, so the
expected cost of a quadratic cost, its gradient (forward sensitivities of m and v, checked
against finite differences of the closed form) and the free energy of a terminal cost are
exact for the simulated chain, computed here independently of fepg.
"""

from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from fepg.gradients import PGPE, FreeEnergy, LikelihoodRatio, SingularMeasureError
from fepg.sde import JumpDiffusion, PoissonJumps, draw_brownian_increments
from fepg.tasks import NoiselessCosts, NoisyRollouts, ParameterRollouts, SDETask
from fepg.train import (
    CEM,
    CMAES,
    PIBB,
    EpisodicREPS,
    GradientDescent,
    ParameterGradient,
    PoWER,
    optimize,
)

A, B, S, X0 = 0.5, 1.0, 0.3, 1.0
Q, W, R = 1.0, 0.5, 0.1  # terminal, running state and control weights
N_STEPS, T = 50, 1.0
GRID = np.linspace(0.0, T, N_STEPS + 1)
DT = T / N_STEPS
THETA = np.array([-0.8, 0.3])


def linear_model(s=S, b=B):
    return JumpDiffusion(lambda t, x, u: A * x + b * u, np.array([[s]]), noise="additive")


def features(t, x):
    return np.stack([x, np.ones_like(x)], axis=2)  # (K, 1, 2): u = θ₁ x + θ₂


def quadratic_cost(paths):
    x = paths.x[:, :, 0]
    return 0.5 * Q * x[:, -1] ** 2 + 0.5 * W * DT * np.sum(x[:, :-1] ** 2, axis=1)


def terminal_cost(paths):
    return 0.5 * Q * paths.x[:, -1, 0] ** 2


def make_task(exploration=0.5, control_weight=R, cost=quadratic_cost, s=S, **kw):
    return SDETask(linear_model(s), [X0], GRID, cost, features=features,
                   exploration=exploration, control_weight=control_weight, **kw)  # fmt: skip


# -- closed forms of the Euler chain --------------------------------------------------------
def moments(theta, s, sigma):
    """m_k, v_k (N+1,) and their θ-derivatives (N+1, 2) on the grid."""
    th1, th2 = theta
    c, dc = 1 + (A + B * th1) * DT, np.array([B * DT, 0.0])
    dd, noise = np.array([0.0, B * DT]), (s**2 + B**2 * sigma**2) * DT
    m, v = np.zeros(N_STEPS + 1), np.zeros(N_STEPS + 1)
    dm, dv = np.zeros((N_STEPS + 1, 2)), np.zeros((N_STEPS + 1, 2))
    m[0] = X0
    for k in range(N_STEPS):
        m[k + 1] = c * m[k] + B * th2 * DT
        v[k + 1] = c**2 * v[k] + noise
        dm[k + 1] = dc * m[k] + c * dm[k] + dd
        dv[k + 1] = 2 * c * dc * v[k] + c**2 * dv[k]
    return m, v, dm, dv


def expected_cost(theta, s, sigma, r=R):
    """J(θ) = E[½ q x_N² + Σ ½ w x_k² Δt + Σ ½ r u_k² Δt] and ∇J, exactly."""
    th1, th2 = theta
    m, v, dm, dv = moments(theta, s, sigma)
    e2, de2 = m**2 + v, 2 * m[:, None] * dm + dv
    eu2 = th1**2 * e2 + 2 * th1 * th2 * m + th2**2
    deu2 = th1**2 * de2 + 2 * th1 * th2 * dm
    deu2[:, 0] += 2 * th1 * e2 + 2 * th2 * m
    deu2[:, 1] += 2 * th1 * m + 2 * th2
    j = 0.5 * Q * e2[-1] + 0.5 * DT * (W * e2[:-1].sum() + r * eu2[:-1].sum())
    dj = 0.5 * Q * de2[-1] + 0.5 * DT * (W * de2[:-1].sum(0) + r * deu2[:-1].sum(0))
    return j, dj


def free_energy_terminal(theta, s, sigma, rho):
    """ξ = −(1/ρ) log E exp(−ρ q x_N² / 2) for x_N ~ N(m, v), and ∇ξ."""
    m, v, dm, dv = moments(theta, s, sigma)
    m, v, dm, dv = m[-1], v[-1], dm[-1], dv[-1]
    g = 1 + rho * Q * v
    xi = np.log(g) / (2 * rho) + Q * m**2 / (2 * g)
    dxi = Q * dv / (2 * g) + Q * m * dm / g - rho * Q**2 * m**2 * dv / (2 * g**2)
    return xi, dxi


def test_the_closed_forms_agree_with_their_finite_differences():
    h = 1e-6
    for fn in (lambda th: expected_cost(th, S, 0.5),
               lambda th: free_energy_terminal(th, S, 0.5, 2.0)):  # fmt: skip
        _, grad = fn(THETA)
        fd = [(fn(THETA + h * e)[0] - fn(THETA - h * e)[0]) / (2 * h) for e in np.eye(2)]
        np.testing.assert_allclose(grad, fd, rtol=1e-6)


# -- (1) the gradients are those of the closed form -------------------------------------------
def test_likelihood_ratio_gradient_is_unbiased_and_the_mean_cost_is_j():
    # K = 20000 paths: the leave-one-out LR estimate is exactly unbiased, and at this K its
    # standard error is under 10% of |∇J| on each entry, so 4 standard errors separate the
    # right score from one off by 40% (a missing σ, a wrong pseudo-inverse)
    sigma, k = 0.5, 20000
    task = make_task(sigma)
    batch = task.rollouts(THETA, seed=11, n_rollouts=k)
    j, dj = expected_cost(THETA, S, sigma)
    est = LikelihoodRatio()(batch.cost, batch.score, batch.cost_grad)
    assert np.all(est.stderr < 0.1 * np.abs(dj)), (est.stderr, dj)
    assert np.all(np.abs(est.gradient - dj) < 4 * est.stderr), (est.gradient, dj, est.stderr)
    assert abs(est.value - j) < 4 * est.value_stderr, (est.value, j)
    # E[s] = 0 (a score), within 4 standard errors
    s_mean, s_se = batch.score.mean(0), batch.score.std(0, ddof=1) / np.sqrt(k)
    assert np.all(np.abs(s_mean) < 4 * s_se)


def test_the_score_is_the_girsanov_formula_of_the_combined_noise():
    # C̃ = [s, b σ], J_θF = b (x, 1): (C̃C̃ᵀ)⁺C̃ΔW̃ = (s ΔW + bσ ΔW_e) / (s² + b²σ²), exactly
    sigma = 0.5
    batch = make_task(sigma).rollouts(THETA, seed=3, n_rollouts=7)
    x, dw = batch.paths.x[:, :-1, 0], batch.paths.dW
    assert dw.shape == (7, N_STEPS, 2)  # the model's Brownian motion, then the exploration's
    drive = (S * dw[..., 0] + B * sigma * dw[..., 1]) / (S**2 + B**2 * sigma**2)
    expected = B * np.stack([(x * drive).sum(1), drive.sum(1)], axis=1)
    np.testing.assert_allclose(batch.score, expected, rtol=1e-10, atol=1e-12)
    # the recorded controls are the policy's, the control cost's ∇θ is Σ Δt (∂π/∂θ)ᵀ R u
    u = THETA[0] * x + THETA[1]
    np.testing.assert_allclose(batch.paths.u[..., 0], u, rtol=1e-12)
    grad = R * DT * np.stack([(u * x).sum(1), u.sum(1)], axis=1)
    np.testing.assert_allclose(batch.cost_grad, grad, rtol=1e-12)


def test_free_energy_gradient_matches_the_closed_form():
    # FreeEnergy is consistent (bias O(1/K)); with K = 20000 the bias is far below the
    # standard error, so the estimate must lie within 4 standard errors of ∇ξ
    sigma, rho, k = 0.5, 2.0, 20000
    task = make_task(sigma, control_weight=0.0, cost=terminal_cost)
    batch = task.rollouts(THETA, seed=5, n_rollouts=k)
    xi, dxi = free_energy_terminal(THETA, S, sigma, rho)
    est = FreeEnergy(rho=rho)(batch.cost, batch.score, batch.cost_grad)
    assert np.all(est.stderr < 0.15 * np.abs(dxi)), (est.stderr, dxi)
    assert np.all(np.abs(est.gradient - dxi) < 4 * est.stderr), (est.gradient, dxi)
    assert abs(est.value - xi) < 4 * est.value_stderr


def test_the_noiseless_cost_is_the_deterministic_chain():
    task = make_task(0.5)
    j0, _ = expected_cost(THETA, 0.0, 0.0)
    assert task.noiseless_cost(THETA) == pytest.approx(j0, rel=1e-12)
    cost, metric = task.noiseless_summary(THETA)
    assert cost == pytest.approx(j0, rel=1e-12)
    m, _, _, _ = moments(THETA, 0.0, 0.0)
    state = 0.5 * Q * m[-1] ** 2 + 0.5 * W * DT * np.sum(m[:-1] ** 2)
    assert metric == pytest.approx(state, rel=1e-12)  # the metric defaults to the state cost
    assert task.noiseless_metric(THETA) == metric
    np.testing.assert_allclose(task.noiseless_paths(THETA).x[0, :, 0], m, rtol=1e-12)


# -- (2) one rollout per θ, all in one call ----------------------------------------------------
def test_costs_of_k_thetas_are_k_single_theta_rollouts_on_the_seeds_paths():
    # row i of costs(thetas, seed) is the rollout of θ_i driven by the model's noise of path i
    # of simulate(..., n_paths=K, seed) (draw_brownian_increments gives those numbers), and
    # without the exploration: each row computed here as its own Euler chain
    thetas = np.array([[-0.8, 0.3], [0.0, 0.0], [-2.0, 1.0], [0.5, -0.5], [-0.8, 0.3]])
    k, seed = len(thetas), 7
    task = make_task(exploration=0.9)  # exploration must not enter the costs
    got = task.costs(thetas, seed)
    dw = draw_brownian_increments(seed, GRID, k, 1)[:, :, 0]  # (N, K)
    for i, (th1, th2) in enumerate(thetas):
        x, cost = X0, 0.0
        for n in range(N_STEPS):
            u = th1 * x + th2
            cost += 0.5 * DT * (W * x**2 + R * u**2)
            x = x + (A * x + B * u) * DT + S * dw[n, i]
        cost += 0.5 * Q * x**2
        assert got[i] == pytest.approx(cost, rel=1e-12), i
    assert got[0] != got[4]  # the same θ on two paths: two draws of the noise


def test_costs_of_a_noise_free_model_are_the_noiseless_costs():
    task = make_task(exploration=0.5, s=0.0)
    thetas = np.array([[-0.8, 0.3], [0.2, -0.1], [-1.5, 0.0]])
    batched = task.costs(thetas, seed=1)
    for i, theta in enumerate(thetas):
        assert batched[i] == pytest.approx(task.noiseless_cost(theta), rel=1e-12)
        assert batched[i] == pytest.approx(task.costs(theta[None], seed=2)[0], rel=1e-12)


# -- (3) every method runs on the task through optimize ----------------------------------------
def lowered(method, task, budget, seed=0):
    result = optimize(method, task, max_rollouts=budget, seed=seed)
    start = task.noiseless_cost(task.theta0)
    assert np.all(np.isfinite(result.costs)) and result.history["rollouts"][-1] <= budget
    return result.costs[-1], start


PARAMETER_METHODS = {
    "pibb": lambda z: PIBB(z, 1.0, n_rollouts=10, seed=0),
    "cmaes": lambda z: CMAES(z, 1.0, n_rollouts=8, seed=0),
    "cem": lambda z: CEM(z, 1.0, n_rollouts=10, seed=0),
    "reps": lambda z: EpisodicREPS(z, 1.0, n_rollouts=10, seed=0),
    "power": lambda z: PoWER(z, 1.0, n_rollouts=10, seed=0),
    "pgpe": lambda z: ParameterGradient(PGPE(), z, 0.5, step_size=0.2, n_rollouts=10, seed=0),
}


@pytest.mark.parametrize("name", list(PARAMETER_METHODS))
def test_parameter_space_methods_lower_the_cost(name):
    if name == "cmaes":
        pytest.importorskip("cma")
    task = make_task(0.5)
    final, start = lowered(PARAMETER_METHODS[name](task.theta0), task, 300)
    assert final < 0.5 * start, (final, start)


def test_the_free_energy_gradient_lowers_the_cost():
    task = make_task(0.5)
    method = GradientDescent(FreeEnergy(rho=1.0), task.theta0, n_rollouts=50)
    final, start = lowered(method, task, 600)
    assert final < 0.5 * start, (final, start)


# -- (4) misuse is refused, naming the argument ------------------------------------------------
def test_a_policy_of_the_wrong_shape_is_refused():
    model = linear_model()
    with pytest.raises(ValueError, match=r"policy must return shape \(K, p\).*got shape \(3,\)"):
        SDETask(model, [X0], GRID, quadratic_cost, theta0=[0.0],
                policy=lambda t, x, th: th[:, 0] * x[:, 0],
                policy_jacobian=lambda t, x, th: x[:, :, None])  # fmt: skip
    with pytest.raises(ValueError, match=r"features must return shape \(K, p, P\)"):
        SDETask(model, [X0], GRID, quadratic_cost, features=lambda t, x: x)
    with pytest.raises(ValueError, match=r"policy_jacobian must return an array of shape"):
        SDETask(model, [X0], GRID, quadratic_cost, theta0=[0.0, 0.0],
                policy=lambda t, x, th: th[:, :1] * x,
                policy_jacobian=lambda t, x, th: x[:, :, None])  # fmt: skip
    with pytest.raises(ValueError, match=r"cost must return an array of shape \(1,\)"):
        SDETask(model, [X0], GRID, lambda p: p.x[:, -1], features=features)
    task = make_task()
    with pytest.raises(ValueError, match=r"thetas must have shape \(K, 2\).*got shape \(2,\)"):
        task.costs(THETA, 0)
    with pytest.raises(ValueError, match=r"theta must have shape \(2,\)"):
        task.rollouts([1.0, 2.0, 3.0], 0)
    with pytest.raises(ValueError, match=r"theta0 must have shape \(2,\)"):
        make_task(theta0=[0.0])
    with pytest.raises(ValueError, match=r"exploration must be a number σ, stds of shape"):
        make_task(exploration=[0.1, 0.2])
    with pytest.raises(ValueError, match=r"n_rollouts must be an int >= 2"):
        make_task(n_rollouts=1)
    with pytest.raises(TypeError, match=r"either features"):
        SDETask(model, [X0], GRID, quadratic_cost)


def test_a_model_that_takes_no_control_is_refused():
    model = JumpDiffusion(lambda t, x: -x, np.array([[S]]), noise="additive")
    with pytest.raises(TypeError, match=r"takes only \(t, x\); a task needs a controlled SDE"):
        SDETask(model, [X0], GRID, quadratic_cost, features=features)


def test_a_drift_not_affine_in_u_is_refused_with_exploration():
    model = JumpDiffusion(lambda t, x, u: A * x + np.sin(u), np.array([[S]]), noise="additive")
    with pytest.raises(ValueError, match=r"not affine in u.*exploration in the control channel"):
        SDETask(model, [X0], GRID, quadratic_cost, features=features, exploration=0.5)
    with pytest.raises(ValueError, match=r"not affine in u.*give control_jacobian"):
        SDETask(model, [X0], GRID, quadratic_cost, features=features)


def test_exploration_without_a_score_is_refused():
    # noise on x1 only, the control moves x2: without exploration the measures are singular
    def drift(t, x, u):
        return np.stack([x[:, 1], u[:, 0]], axis=1)

    def feats(t, x):
        return x[:, None, :]

    model = JumpDiffusion(drift, np.array([[0.3], [0.0]]), noise="additive")
    with pytest.raises(SingularMeasureError, match=r"model's own noise C \(exploration = 0\)"):
        SDETask(model, [1.0, 0.5], GRID, lambda p: p.x[:, -1, 0] ** 2, features=feats)
    # in the control channel the score exists
    SDETask(model, [1.0, 0.5], GRID, lambda p: p.x[:, -1, 0] ** 2, features=feats,
            exploration=0.2)  # fmt: skip
    # two controls, each on its own state, no noise of the model's: exploration on one only
    two = JumpDiffusion(lambda t, x, u: u, np.zeros((2, 0)), noise="additive")
    both = lambda t, x: np.repeat(np.eye(2)[None], x.shape[0], axis=0)  # noqa: E731
    with pytest.raises(SingularMeasureError, match=r"columns \[1\] of J_θF"):
        SDETask(two, [0.0, 0.0], GRID, lambda p: p.x[:, -1, 0], features=both,
                exploration=[0.5, 0.0])  # fmt: skip
    with pytest.raises(SingularMeasureError, match=r"no noise \(m = 0\)"):
        SDETask(two, [0.0, 0.0], GRID, lambda p: p.x[:, -1, 0], features=both)


class CountingExecutor(ThreadPoolExecutor):
    def __init__(self):
        super().__init__(max_workers=2)
        self.submitted = 0

    def submit(self, fn, /, *args, **kwargs):
        self.submitted += 1
        return super().submit(fn, *args, **kwargs)


def test_an_executor_is_used_where_it_is_taken_and_refused_elsewhere():
    task = make_task(0.5)
    thetas = np.array([[-0.8, 0.3], [0.1, 0.2]])
    with CountingExecutor() as pool:
        remote = task.rollouts(THETA, 4, n_rollouts=6, executor=pool)
        assert pool.submitted == 1
        remote_costs = task.costs(thetas, 4, executor=pool)
        assert pool.submitted == 2
        result = optimize(PIBB(task.theta0, 1.0, n_rollouts=4, seed=0), task, max_rollouts=8,
                          seed=0, executor=pool)  # fmt: skip
        assert pool.submitted == 4 and len(result.costs) == 2
    here = task.rollouts(THETA, 4, n_rollouts=6)
    np.testing.assert_array_equal(remote.cost, here.cost)  # bit for bit
    np.testing.assert_array_equal(remote.score, here.score)
    np.testing.assert_array_equal(remote_costs, task.costs(thetas, 4))
    assert task.why_not_executor(NoisyRollouts) == ""
    assert task.why_not_executor(ParameterRollouts) == ""
    assert "without an executor" in task.why_not_executor(NoiselessCosts)
    with pytest.raises(TypeError, match="executor"):
        task.noiseless_cost(THETA, executor=ThreadPoolExecutor())  # type: ignore[call-arg]
    with pytest.raises(TypeError, match=r"executor must be a concurrent\.futures\.Executor"):
        task.rollouts(THETA, 0, executor="threads")


def test_a_policy_without_jacobian_answers_the_parameter_space_requests_only():
    task = SDETask(linear_model(), [X0], GRID, quadratic_cost, theta0=[0.0, 0.0],
                   policy=lambda t, x, th: th[:, :1] * x + th[:, 1:])  # fmt: skip
    assert task.requests == (ParameterRollouts, NoiselessCosts)
    with pytest.raises(TypeError, match=r"noisy rollouts need the score.*policy_jacobian"):
        task.rollouts(THETA, 0)
    with pytest.raises(TypeError, match=r"asks for NoisyRollouts"):
        optimize(GradientDescent(FreeEnergy(), THETA, n_rollouts=4), task, max_rollouts=8)
    with pytest.raises(ValueError, match=r"exploration is used only by the noisy rollouts"):
        SDETask(linear_model(), [X0], GRID, quadratic_cost, theta0=[0.0, 0.0], exploration=0.5,
                policy=lambda t, x, th: th[:, :1] * x + th[:, 1:])  # fmt: skip


# -- (5) the settings are honoured ------------------------------------------------------------
def test_the_exploration_sets_the_variance_of_the_noisy_rollouts():
    # Var x_N = v_N of the chain with s² + b²σ²: K = 4000 paths, the sample variance within 5
    # standard errors v_N √(2/K); the two settings' v_N differ by far more than that
    k, seed = 4000, 9
    variances = []
    for sigma in (0.0, 1.5):
        batch = make_task(sigma).rollouts(THETA, seed, n_rollouts=k)
        x_n = batch.paths.x[:, -1, 0]
        _, v, _, _ = moments(THETA, S, sigma)
        assert abs(x_n.var(ddof=1) - v[-1]) < 5 * v[-1] * np.sqrt(2 / k), (sigma, v[-1])
        assert batch.paths.dW.shape[2] == (1 if sigma == 0 else 2)
        variances.append(v[-1])
    assert variances[1] > 5 * variances[0]


def test_the_control_weight_is_charged_and_differentiated():
    plain, weighted = make_task(0.5, control_weight=0.0), make_task(0.5, control_weight=2.0)
    m, _, _, _ = moments(THETA, 0.0, 0.0)
    u = THETA[0] * m[:-1] + THETA[1]
    extra = 0.5 * 2.0 * DT * np.sum(u**2)
    diff = weighted.noiseless_cost(THETA) - plain.noiseless_cost(THETA)
    assert diff == pytest.approx(extra, rel=1e-10)
    assert not np.any(plain.rollouts(THETA, 0, n_rollouts=3).cost_grad)


def test_a_user_control_jacobian_and_policy_are_used():
    # the same linear policy given as a policy with its Jacobian, and ∂F/∂u given: the same
    # rollouts; a wrong ∂F/∂u is caught by the affinity check (so it is the one used)
    ref = make_task(0.5).rollouts(THETA, 2, n_rollouts=5)
    task = SDETask(linear_model(), [X0], GRID, quadratic_cost, theta0=[0.0, 0.0],
                   policy=lambda t, x, th: th[:, :1] * x + th[:, 1:],
                   policy_jacobian=lambda t, x, th: features(t, x),
                   control_jacobian=lambda t, x, u: np.full((x.shape[0], 1, 1), B),
                   exploration=0.5, control_weight=R)  # fmt: skip
    got = task.rollouts(THETA, 2, n_rollouts=5)
    np.testing.assert_allclose(got.cost, ref.cost, rtol=1e-12)
    np.testing.assert_allclose(got.score, ref.score, rtol=1e-12)
    np.testing.assert_allclose(got.cost_grad, ref.cost_grad, rtol=1e-12)
    with pytest.raises(ValueError, match="not affine in u"):
        make_task(0.5, control_jacobian=lambda t, x, u: np.full((x.shape[0], 1, 1), 2 * B))


def test_a_drift_nonlinear_in_u_uses_the_models_noise_and_the_given_jacobian():
    # dx = (a x + sin u) dt + s dW, no exploration: the score Σ cos(u_k) ∂π/∂θ ΔW_k / s
    model = JumpDiffusion(lambda t, x, u: A * x + np.sin(u), np.array([[S]]), noise="additive")
    task = SDETask(model, [X0], GRID, quadratic_cost, features=features,
                   control_jacobian=lambda t, x, u: np.cos(u)[:, :, None])  # fmt: skip
    batch = task.rollouts(THETA, 1, n_rollouts=6)
    x, u, dw = batch.paths.x[:, :-1, 0], batch.paths.u[..., 0], batch.paths.dW[..., 0]
    drive = np.cos(u) * dw / S
    np.testing.assert_allclose(batch.score, np.stack([(x * drive).sum(1), drive.sum(1)], 1),
                               rtol=1e-10, atol=1e-12)  # fmt: skip


def test_jumps_of_the_model_are_kept_in_the_noisy_answers_and_dropped_when_noiseless():
    jumps = PoissonJumps([5.0], lambda t, x: np.full((x.shape[0], 1, 1), 0.5))
    model = JumpDiffusion(lambda t, x, u: A * x + B * u, np.array([[S]]), jumps,
                          noise="additive")  # fmt: skip
    task = SDETask(model, [X0], GRID, terminal_cost, features=features, exploration=0.5)
    batch = task.rollouts(THETA, 0, n_rollouts=200)
    assert batch.paths.dN.sum() > 0 and np.all(np.isfinite(batch.score))
    # each jump adds 0.5 to x: E x_N = m_N + 0.5 ν Δt Σ_k c^(N-1-k), within 5 standard errors
    c = 1 + (A + B * THETA[0]) * DT
    m, _, _, _ = moments(THETA, S, 0.5)
    mean = m[-1] + 0.5 * 5.0 * DT * np.sum(c ** np.arange(N_STEPS))
    x_n = batch.paths.x[:, -1, 0]
    assert abs(x_n.mean() - mean) < 5 * x_n.std(ddof=1) / np.sqrt(200)
    m0, _, _, _ = moments(THETA, 0.0, 0.0)
    assert task.noiseless_cost(THETA) == pytest.approx(0.5 * Q * m0[-1] ** 2, rel=1e-12)


def test_the_fingerprint_names_the_settings():
    a, b = make_task(0.5).fingerprint(), make_task(0.7).fingerprint()
    assert json.loads(json.dumps(a)) == a and a != b
    assert a["dims"] == [1, 1, 1, 0] and a["n_params"] == 2
