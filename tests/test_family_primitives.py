"""Parameter-space methods on the movement-primitive tasks: one deterministic rollout per θ_i.

``PrimitiveTask.costs`` rolls each sampled θ_i out once without the primitive's
exploration noise (the parameter-space regime, as dmpbbo's PI^BB and CMA-ES on DMPs);
the K rollouts run as one batched recursion, checked here against K single-θ
deterministic rollouts.
"""

from __future__ import annotations

import numpy as np
import pytest

from fepg.primitives import LimitCycle, PointAttractor
from fepg.tasks import rhythmic_task, via_point_task
from fepg.train import CEM, CMAES, PIBB, optimize

VIA = via_point_task()
P = VIA.n_params


@pytest.mark.parametrize(
    "primitive",
    [
        PointAttractor(10, n_dofs=2, goal=[1.0, -0.5], start=[0.0, 0.3]),
        PointAttractor(6, scaling="none"),
        LimitCycle(8, n_dofs=2, goal=[0.0, 1.0]),
    ],
    ids=["point-2dof", "point-unscaled", "limit-cycle-2dof"],
)
def test_the_batched_rollout_is_k_single_rollouts(primitive):
    t = np.linspace(0.0, 1.0, 151)
    thetas = np.random.default_rng(0).normal(size=(7, primitive.n_params)) * 300
    before = primitive.get_params()
    batch = primitive.deterministic_states_batch(t, thetas)
    np.testing.assert_array_equal(primitive.get_params(), before)  # θ left unchanged
    single = []
    for theta in thetas:
        primitive.set_params(theta)
        single.append(primitive.deterministic_states(t))
    assert batch.shape == (7, t.size, primitive.n_states)
    np.testing.assert_allclose(batch, np.array(single), rtol=0, atol=1e-12)


@pytest.mark.parametrize("task", [VIA, rhythmic_task()], ids=["via-point", "rhythmic"])
def test_costs_are_the_noiseless_costs_of_each_theta(task):
    thetas = np.random.default_rng(1).normal(size=(5, task.n_params)) * 200
    costs = task.costs(thetas, 0)
    expected = [task.noiseless_cost(theta) for theta in thetas]
    np.testing.assert_allclose(costs, expected, rtol=1e-12)
    np.testing.assert_array_equal(task.costs(thetas, 99), costs)  # deterministic: seed unused
    np.testing.assert_array_equal(task.costs(thetas[:1], None), costs[:1])  # K = 1 allowed
    assert task.n_steps == task.t.size - 1


def test_costs_check_their_input():
    with pytest.raises(ValueError, match="thetas"):
        VIA.costs(np.zeros((3, P + 1)), 0)
    with pytest.raises(ValueError, match="thetas"):
        VIA.costs(np.zeros(P), 0)
    with pytest.raises(ValueError, match="thetas"):
        VIA.costs(np.full((2, P), np.nan), 0)
    with pytest.raises(ValueError, match="seed"):
        VIA.costs(np.zeros((2, P)), -1)
    with pytest.raises(ValueError, match="thetas"):
        VIA.primitive.deterministic_states_batch(VIA.t, np.zeros((0, P)))


# Budget 200 deterministic rollouts from θ₀ = 0, exploration = 500 (θ of order 10³ reaches the
# via point): PI^BB K = 10 (dmpbbo's defaults otherwise), CEM K = 20 (ρ_e = 0.2), CMA-ES
# cma's default λ = 4 + ⌊3 ln 10⌋ = 10. The initial noiseless via error is |y(t*) − p*|
# ≈ 0.70; each must end below 10 % of it on at least 9 of seeds 0..9.
VIA_METHODS = {
    "PIBB": lambda s: PIBB(np.zeros(P), 500.0, n_rollouts=10, seed=s),
    "CEM": lambda s: CEM(np.zeros(P), 500.0, n_rollouts=20, seed=s),
    "CMAES": lambda s: CMAES(np.zeros(P), 500.0, seed=s),
}


@pytest.mark.parametrize("name", list(VIA_METHODS))
def test_reduces_the_via_point_error_on_nine_of_ten_seeds(name):
    if name == "CMAES":
        pytest.importorskip("cma")
    start = VIA.noiseless_metric(np.zeros(P))
    ratios = []
    for s in range(10):
        result = optimize(VIA_METHODS[name](s), VIA, max_rollouts=200, seed=s)
        assert result.rollouts <= 200
        assert result.history["steps"][-1] == result.rollouts * VIA.n_steps
        ratios.append(VIA.noiseless_metric(result.theta) / start)
    assert sum(r < 0.1 for r in ratios) >= 9, f"{name}: error ratios {np.round(ratios, 4)}"


# -- PI2 (step-based) on the primitive tasks: StepRollouts answered by step_rollouts --------


# PI2 from θ₀ = 0 with σ = 300 (via point) or 100 (rhythmic) per step, K = 10, 200
# deterministic rollouts (20 updates), seeds 0..2: the via error falls to 0.06–0.20 of its
# start, the rhythmic error of the last period to 0.85–0.87; the bounds below (0.5, 0.95)
# leave a margin on seed 0, the one checked.
@pytest.mark.parametrize(
    ("make", "std", "bound"),
    [(via_point_task, 300.0, 0.5), (rhythmic_task, 100.0, 0.95)],
    ids=["via-point", "rhythmic"],
)
def test_pi2_runs_through_optimize_on_the_primitive_tasks(make, std, bound):
    from fepg.tasks import StepRollouts
    from fepg.train import PI2

    task = make()
    assert StepRollouts in task.requests
    p = task.n_params
    runs = [
        optimize(PI2(np.zeros(p), std, task.n_steps, n_rollouts=10, seed=0), task,
                 max_rollouts=200, seed=0)
        for _ in range(2)
    ]  # fmt: skip
    result = runs[0]
    assert result.stopped == "budget" and result.n_updates == 20 and result.rollouts == 200
    np.testing.assert_array_equal(result.history["rollouts"], np.arange(10, 201, 10))
    np.testing.assert_array_equal(
        result.history["steps"], result.history["rollouts"] * task.n_steps
    )
    assert np.all(np.isfinite(result.thetas)) and np.all(np.isfinite(result.history["mean_cost"]))
    np.testing.assert_allclose(result.costs, [task.noiseless_cost(th) for th in result.thetas[1:]],
                               rtol=1e-12)  # fmt: skip
    start = task.noiseless_metric(np.zeros(p))
    assert task.noiseless_metric(result.theta) < bound * start
    np.testing.assert_array_equal(runs[1].thetas, result.thetas)  # same seeds, same run


def test_pi2_with_equal_costs_steps_by_the_projected_time_averaged_noise():
    # The exact limit on a primitive: every step cost 0 (state cost 0, control weight 0),
    # so P_{i,t} = 1/K and one update moves θ by exactly
    #     δθ = Σ_t w_t (1/K) Σ_i M_{i,t} ε_{i,t},   w_t = (N − t) / Σ_t (N − t),
    #     M_{i,t} = g_t g_tᵀ / (g_tᵀ g_t),
    # with g_t the z-row of G(s_t) along the deterministic rollout. G depends on the
    # phase only (θ-free, the same for every rollout), and for one DOF its z-row is the
    # basis vector a Φ(x_t) / τ. Everything here is computed from the primitive, not from
    # step_rollouts or PI2: the two sides differ by round-off only (pinv against the
    # outer product, summation order), hence rtol 1e-12.
    from fepg.tasks import PrimitiveTask, StepRollouts
    from fepg.train import PI2

    prim = PointAttractor(6, exploration=1.0)
    t = np.linspace(0.0, 1.0, 41)
    n = t.size - 1
    task = PrimitiveTask(
        prim,
        t,
        lambda paths: np.zeros(paths.x.shape[0]),
        control_weight=0.0,
        step_cost=lambda paths: np.zeros((paths.x.shape[0], n)),
        name="flat",
    )
    theta0 = np.random.default_rng(5).normal(size=prim.n_params) * 50
    k = 7
    pi2 = PI2(theta0, 40.0, n, n_rollouts=k, seed=3)
    request = pi2.ask()
    assert isinstance(request, StepRollouts)
    answer = request.answer_from(task, None)
    np.testing.assert_array_equal(answer.costs, np.zeros((k, n)))
    pi2.tell(request, answer)

    # the basis rows, independently: the deterministic rollout's states, G's z-row
    prim.set_params(theta0)
    states = prim.deterministic_states(t)[:-1]  # s_t, t = 0 .. N−1
    g = prim.G(states)[:, prim.z_index, :][:, 0, :]  # (N, P): one DOF, one row
    phase = states[:, : prim.n_canonical]
    np.testing.assert_allclose(
        g, prim.forcing_scale()[0] * prim.features(phase) / prim.tau, rtol=1e-12, atol=0
    )  # the scaled basis vector
    m = np.einsum("tp,tq->tpq", g, g) / np.einsum("tp,tp->t", g, g)[:, None, None]
    eps = request.thetas - theta0  # (K, N, P)
    mean_projected = np.einsum("tpq,ktq->tp", m, eps) / k  # (1/K) Σ_i M_t ε_{i,t}
    w = (n - np.arange(n)) / np.sum(n - np.arange(n))
    expected = w @ mean_projected
    np.testing.assert_allclose(pi2.mean - theta0, expected, rtol=1e-12, atol=0)
    # the same update through optimize (one update of K rollouts)
    again = optimize(PI2(theta0, 40.0, n, n_rollouts=k, seed=3), task, max_rollouts=k, seed=0)
    assert again.n_updates == 1
    np.testing.assert_array_equal(again.theta, pi2.mean)


@pytest.mark.parametrize("task", [VIA, rhythmic_task()], ids=["via-point", "rhythmic"])
def test_step_rollouts_with_a_constant_theta_sum_to_the_noiseless_cost(task):
    # With θ_{i,t} = θ_i for every t, each row of step_rollouts' costs sums to
    # noiseless_cost(θ_i): both are the Euler recursion of the same system, step_rollouts
    # step by step and noiseless_cost through the primitive's linear filter (cached
    # responses), and the step costs split the state cost exactly (the via cost on one
    # step, the trapezoid rule step by step); they differ by round-off only, hence rtol 1e-9.
    thetas = np.random.default_rng(2).normal(size=(4, task.n_params)) * 200
    per_step = np.repeat(thetas[:, None, :], task.n_steps, axis=1)
    answer = task.step_rollouts(per_step, 0)
    assert answer.costs.shape == (4, task.n_steps)
    assert answer.basis.shape == (4, task.n_steps, task.primitive.n_dofs, task.n_params)
    expected = [task.noiseless_cost(theta) for theta in thetas]
    np.testing.assert_allclose(answer.costs.sum(axis=1), expected, rtol=1e-9)
