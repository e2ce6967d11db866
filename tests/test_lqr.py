"""iLQR (`fepg.systems.iterative_lqr`): exact on linear systems, a feasible nominal for the car.

TV-LQR about a reference (`tracking_lqr`) is tested in tests/test_pgsd.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from _linear_systems import LinearSystem

from fepg.systems import IterativeLQR, closed_loop_rollout, iterative_lqr, tracking_lqr
from fepg.tasks import CAR_STATE_WEIGHTS, car_tracking


def quadratic_optimum(system, s0, targets, u_ref, q, r):
    """The exact minimiser: s is affine in the stacked controls, s = F u + g."""
    n_steps, m = u_ref.shape
    g = system.rollout(s0, np.zeros_like(u_ref))
    cols = []
    for i in range(n_steps * m):
        e = np.zeros(n_steps * m)
        e[i] = 1.0
        cols.append((system.rollout(s0, e.reshape(n_steps, m)) - g).ravel())
    f = np.array(cols).T  # ((T+1) n, T m)
    w = np.kron(np.eye(n_steps + 1), q)
    wr = np.kron(np.eye(n_steps), r)
    lhs = f.T @ w @ f + wr
    rhs = f.T @ w @ (targets.ravel() - g.ravel()) + wr @ u_ref.ravel()
    u = np.linalg.solve(lhs, rhs).reshape(n_steps, m)
    return u, system.rollout(s0, u)


def test_ilqr_is_exact_in_one_iteration_on_an_affine_system():
    """Linear dynamics, quadratic cost: one Gauss–Newton step (a = 1) is the optimum, so
    the nominal equals the closed-form minimiser to round-off (measured ≈ 1e-13) and the
    second iteration cannot lower the cost."""
    rng = np.random.default_rng(0)
    a = np.eye(3) + 0.1 * rng.normal(size=(3, 3))
    sys_ = LinearSystem(rng.normal(size=(3, 2)), a=a, offset=[0.1, -0.2, 0.05], noise=0.0)
    n_steps = 10
    targets = rng.normal(size=(n_steps + 1, 3))
    u0 = rng.normal(size=(n_steps, 2))
    q, r = np.diag([1.0, 2.0, 0.5]), np.diag([0.1, 0.3])
    s0 = np.zeros(3)
    res = iterative_lqr(sys_, s0, targets, u0, q, r, n_iter=5)
    u_opt, s_opt = quadratic_optimum(sys_, s0, targets, u0, q, r)
    assert isinstance(res, IterativeLQR) and res.converged
    assert res.costs.size == 2  # the initial cost and one accepted iteration
    np.testing.assert_allclose(res.feedforward, u_opt, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(res.states, s_opt, rtol=1e-9, atol=1e-10)
    assert res.gains.shape == (n_steps, 2, 3)
    # about the optimum, iLQR's gains are the TV-LQR's (same linearisation, same weights)
    lqr = tracking_lqr(sys_, res.states, res.feedforward, q, r)
    np.testing.assert_allclose(res.gains, lqr.gains, rtol=1e-9, atol=1e-12)


def test_ilqr_finds_a_feasible_nominal_for_the_car():
    """One lap of the car's figure eight (445 steps), noise free. The kinematic
    feedforward is not a trajectory of the car (cornering needs tyre slip), so TV-LQR about
    (e = 0, u_ff) cannot track it exactly; iLQR's nominal costs far less. Measured with
    noise (seed 0): tracking cost per step 2.6e-4 for iLQR against 6.6e-4 for TV-LQR about
    the reference; noise free, iLQR lowers the cost from 144 (open loop on the feedforward)
    to 0.12 over the lap. Asserted: iLQR < 0.7 x TV-LQR, costs decrease monotonically,
    and the returned nominal reproduces its own cost."""
    task = car_tracking()
    car, n_steps = task.system, task.lap_steps
    ff = task.feedforward(task.dt * np.arange(n_steps))
    zero = task.targets(n_steps)  # the error state's reference: zero
    np.testing.assert_array_equal(zero, np.zeros((n_steps + 1, 6)))
    r = np.full(2, 0.01)
    res = iterative_lqr(car, np.zeros(6), zero, ff, CAR_STATE_WEIGHTS, r, u_ref=ff)
    assert np.all(np.diff(res.costs) < 0)
    e = res.states
    du = res.feedforward - ff
    again = np.sum(CAR_STATE_WEIGHTS * e**2) + np.sum(r * du**2)
    assert again == pytest.approx(res.costs[-1], rel=1e-12)
    np.testing.assert_allclose(car.rollout(np.zeros(6), res.feedforward), res.states, atol=1e-9)

    def tracking(states):
        return np.sum(CAR_STATE_WEIGHTS * states[:-1] ** 2) / n_steps

    lqr = tracking_lqr(car, zero, ff, CAR_STATE_WEIGHTS, r)
    ilqr_cost = tracking(closed_loop_rollout(car, res, np.zeros(6), n_steps, seed=0).states)
    ref_cost = tracking(closed_loop_rollout(car, lqr, np.zeros(6), n_steps, seed=0).states)
    print(f"\ncar, one lap with noise: iLQR {ilqr_cost:.2e}, TV-LQR about the reference "
          f"{ref_cost:.2e} per step; iLQR costs {res.costs[[0, -1]]}")  # fmt: skip
    assert ilqr_cost < 0.7 * ref_cost


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"targets": np.zeros((11, 2))}, "targets"),
        ({"controls": np.zeros((9, 2))}, "controls"),
        ({"u_ref": np.zeros((10, 3))}, "u_ref"),
        ({"s0": np.zeros(2)}, "s0"),
        ({"R": np.zeros(2)}, "positive definite"),
        ({"n_iter": 0}, "n_iter"),
    ],
)
def test_ilqr_bad_input(kwargs, match):
    sys_ = LinearSystem(np.ones((3, 2)), noise=0.0)
    args = dict(
        s0=np.zeros(3), targets=np.zeros((11, 3)), controls=np.zeros((10, 2)), Q=np.ones(3),
        R=np.ones(2),
    )  # fmt: skip
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        iterative_lqr(sys_, **args)
