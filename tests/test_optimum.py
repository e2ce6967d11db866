"""The exact optimum of the primitive tasks and of the LQ task, against independent solves.

The task identifies its noiseless cost as a quadratic from one batch of the linear filter's
rollouts; the tests build the same least-squares problems from ``simulate`` step by step
(the reference, not the filter) and solve them in closed form.
"""

from __future__ import annotations

import numpy as np
import pytest

from fepg.primitives import ObstacleAvoidance2D, PointAttractor
from fepg.sde import simulate
from fepg.tasks import PrimitiveTask, linear_quadratic_task, rhythmic_task, via_point_task


def responses(task):
    """y on the grid for θ = 0 and each θ = e_i, by simulate step by step: (N+1,), (N+1, P)."""
    prim, t = task.primitive, task.t
    prim.exploration = None  # the noiseless rollouts
    ys = []
    for theta in np.vstack([np.zeros(task.n_params), np.eye(task.n_params)]):
        prim.theta = theta
        ys.append(simulate(prim, prim.reset(), t, 1).x[0, :, prim.y_index][:, 0])
    y0 = ys[0]
    return y0, np.stack(ys[1:], axis=1) - y0[:, None]


def test_the_via_point_optimum_is_the_closed_form_least_squares():
    # J = w (a + bᵀθ − p*)² + (c T / 2) |θ|²  →  θ* = −2 w (a − p*) b / (c T + 2 w bᵀb)
    task = via_point_task()
    s = task.settings
    k = round(s["t_star"] / s["dt"])
    y0, m = responses(via_point_task())
    a, b = y0[k], m[k]
    w, ct = 1e4, task.control_weight * task.duration
    expected = -2 * w * (a - s["p_star"]) * b / (ct + 2 * w * b @ b)
    got = task.optimum()
    # two computations of one rank-one least squares: round-off relative to the largest
    # entry of θ* (~300; the kernels past t* barely move y(t*), their entries are ~1e-8)
    np.testing.assert_allclose(got.theta, expected, rtol=1e-6, atol=1e-8 * np.abs(expected).max())
    np.testing.assert_allclose(got.cost, task.noiseless_cost(expected), rtol=1e-8)
    assert got.metric < 1e-5 * task.noiseless_metric(np.zeros(task.n_params))


def test_the_rhythmic_optimum_is_the_weighted_least_squares_solution():
    # J = Σ_k w_k (y0_k + M_k θ − r_k)² + (c T / 2)|θ|², w the trapezoid weights
    task = rhythmic_task()
    t = task.t
    target = np.cos(2 * np.pi * task.settings["frequency"] * t)
    weights = np.zeros(t.size)
    weights[:-1] += 0.5 * np.diff(t)
    weights[1:] += 0.5 * np.diff(t)
    y0, m = responses(rhythmic_task())
    ct = task.control_weight * task.duration
    lhs = m.T @ (weights[:, None] * m) + 0.5 * ct * np.eye(task.n_params)
    rhs = m.T @ (weights * (target - y0))
    expected = np.linalg.solve(lhs, rhs)
    got = task.optimum()
    np.testing.assert_allclose(got.theta, expected, rtol=1e-6, atol=1e-6 * np.abs(expected).max())
    np.testing.assert_allclose(got.cost, task.noiseless_cost(expected), rtol=1e-8)
    # the optimum lies above 1% of the start: "to 99%" is not attainable on this task
    start = task.noiseless_metric(np.zeros(task.n_params))
    assert 0.01 < got.metric / start < 0.011


def test_the_optimum_is_a_minimum_in_every_direction():
    task = via_point_task()
    opt = task.optimum()
    rng = np.random.default_rng(0)
    steps = rng.normal(size=(20, task.n_params)) * np.abs(opt.theta).max() * 1e-3
    assert np.all(task.costs(opt.theta + steps) >= opt.cost)


def test_a_cost_that_is_not_quadratic_has_no_exact_optimum():
    prim = PointAttractor(4, 2, goal=[1.0, 1.0], exploration=5.0,
                          coupling=ObstacleAvoidance2D([0.5, 0.5]))  # fmt: skip
    t = np.linspace(0, 1, 51)
    task = PrimitiveTask(prim, t, lambda paths: np.sum(paths.x[:, 20, prim.y_index] ** 2, axis=1))
    with pytest.raises(ValueError, match="not quadratic"):
        task.optimum()
    flat = PrimitiveTask(
        PointAttractor(4, exploration=1.0), t, lambda paths: np.zeros(len(paths.x))
    )
    with pytest.raises(ValueError, match="not positive definite"):
        flat.optimum()


def test_the_lq_optimum_is_the_optimal_gain():
    task = linear_quadratic_task()
    opt = task.optimum()
    assert opt.theta.shape == (1,) and opt.theta[0] == task.optimal_gain()
    assert opt.cost == task.cost(opt.theta[0]) <= task.cost(opt.theta[0] + 1e-4)
