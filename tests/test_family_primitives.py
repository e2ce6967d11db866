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
    assert batch.shape == (7, t.size, primitive.n_state)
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


# Budget 200 deterministic rollouts from θ₀ = 0, std0 = 500 (θ of order 10³ reaches the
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
