"""Rollouts by the linear filter against the step-by-step reference (issue 12 §1).

Given the phase, a primitive's Euler recursion is a linear filter, so
``MovementPrimitive.rollout`` computes whole batches without a loop over time steps
where that applies. The reference is ``fepg.sde.simulate`` step by step
(``use_filter=False``): the filter must give the same ``Paths`` (the same recorded
increments bit for bit for the same seed, the states to 1e-12 relative per state
component), and must not be chosen where the model is not linear given the phase.
All randomness has fixed seeds.
"""

import numpy as np
import pytest

from fepg.gradients import SingularMeasureError, girsanov_score
from fepg.primitives import LimitCycle, PointAttractor
from fepg.sde import BLOCK_PATHS, Noise, NonFiniteError, simulate
from fepg.tasks import PrimitiveTask, rhythmic_task, via_point_task

RTOL = 1e-12  # relative to the largest value of each state component


def assert_states_close(fast, ref, rtol=RTOL, scale=None):
    """max_k |fast − ref| <= rtol · max_k |ref| (or ``scale``), for every state component."""
    assert fast.shape == ref.shape
    scale = np.abs(ref).max(axis=(0, 1)) if scale is None else scale
    dev = np.abs(fast - ref).max(axis=(0, 1))
    worst = float((dev / np.where(scale > 0, scale, 1.0)).max())
    print(f"  filter vs step by step: {worst:.1e} (relative)")
    assert np.all(dev <= rtol * scale), (dev, scale)


def point(n_dofs=2, **kw):
    pa = PointAttractor(6, n_dofs, tau=0.9, goal=[1.0, -0.4][:n_dofs], start=[0.2, 0.6][:n_dofs],
                        **kw)  # fmt: skip
    pa.set_params(np.random.default_rng(7).normal(0.0, 150.0, pa.n_params))
    pa.start_velocity = np.array([0.5, -1.0])[:n_dofs]
    return pa


def cycle(n_dofs=2, **kw):
    lc = LimitCycle(7, n_dofs, tau=0.35, goal=[0.1, -0.2][:n_dofs], amplitude=0.8, mu=2.0, **kw)
    lc.set_params(np.random.default_rng(8).normal(0.0, 100.0, lc.n_params))
    lc.v0 = np.array([0.3, 0.4])  # off the cycle: the nonlinear Hopf term is exercised
    return lc


PRIMITIVES = {"point": point, "cycle": cycle}
GRIDS = {
    "linspace": np.linspace(0.0, 2.0, 801),
    "arange": np.arange(151) * 0.01,
    "fine": np.linspace(0.0, 1.0, 10001),  # h α_z = 2.5e-3: the hardest for a filter
    "non-uniform": np.r_[0.0, np.sort(np.random.default_rng(1).uniform(0.0, 1.5, 299)), 1.5],
}


# =============================================================================
# 1. the same paths as the step-by-step reference
# =============================================================================
@pytest.mark.parametrize("grid", sorted(GRIDS))
@pytest.mark.parametrize("which", sorted(PRIMITIVES))
def test_deterministic_rollouts_equal_step_by_step(which, grid):
    prim, t = PRIMITIVES[which](), GRIDS[grid]
    assert prim.why_not_filter() == ""
    fast = prim.rollout(t, 3, use_filter=True)
    ref = prim.rollout(t, 3, use_filter=False)
    assert_states_close(fast.x, ref.x)
    np.testing.assert_array_equal(fast.x[:, 0], ref.x[:, 0])  # the start exactly
    assert fast.dW.shape == ref.dW.shape == (3, t.size - 1, 0)
    np.testing.assert_allclose(prim.deterministic_states(t), ref.x[0], rtol=0,
                               atol=RTOL * np.abs(ref.x[0]).max())  # fmt: skip


@pytest.mark.parametrize("grid", sorted(GRIDS))
@pytest.mark.parametrize("which", sorted(PRIMITIVES))
def test_noisy_rollouts_equal_step_by_step(which, grid):
    prim, t = PRIMITIVES[which](exploration=20.0), GRIDS[grid]
    fast = prim.rollout(t, 5, seed=11, use_filter=True)
    ref = prim.rollout(t, 5, seed=11, use_filter=False)
    np.testing.assert_array_equal(fast.dW, ref.dW)  # the same increments, bit for bit
    assert fast.dN.shape == ref.dN.shape and fast.noise.events is None
    assert_states_close(fast.x, ref.x)
    assert np.std(fast.x[:, -1, prim.y_index]) > 1e-3  # the noise really moved the paths


@pytest.mark.parametrize("which", sorted(PRIMITIVES))
def test_full_covariance_exploration(which):
    """A correlated Σ (P, P): the noise enters as C = G L with a non-diagonal L."""
    prim = PRIMITIVES[which]()
    a = np.random.default_rng(2).normal(size=(prim.n_params, prim.n_params))
    prim.exploration = 40.0 * (a @ a.T) / prim.n_params
    t = GRIDS["linspace"]
    fast = prim.rollout(t, 4, seed=3)
    ref = prim.rollout(t, 4, seed=3, use_filter=False)
    np.testing.assert_array_equal(fast.dW, ref.dW)
    assert_states_close(fast.x, ref.x)


@pytest.mark.parametrize("beta_z", [1.0, 6.25, 40.0])  # over-, critically, under-damped
def test_damping_regimes(beta_z):
    """Real distinct, double (defective M) and complex poles of the filter."""
    pa = point(1, beta_z=beta_z, exploration=10.0)
    t = np.linspace(0.0, 1.5, 1501)
    assert_states_close(pa.rollout(t, 3, seed=5).x, pa.rollout(t, 3, seed=5, use_filter=False).x)


@pytest.mark.parametrize(
    "seed",
    [0, np.random.SeedSequence(4, spawn_key=(2,)), "generator"],
    ids=["int", "SeedSequence", "Generator"],
)
def test_same_seed_same_noise_over_several_blocks(seed):
    """K > BLOCK_PATHS: every block from its own stream, as simulate draws them."""
    pa = PointAttractor(3, exploration=2.0)
    t = np.linspace(0.0, 0.2, 21)
    k = BLOCK_PATHS + 37
    make = (lambda: np.random.default_rng(9)) if seed == "generator" else (lambda: seed)
    fast = pa.rollout(t, k, seed=make())
    ref = simulate(pa, pa.reset(), t, k, seed=make())
    np.testing.assert_array_equal(fast.dW, ref.dW)
    assert_states_close(fast.x, ref.x)


def test_paths_fields_and_options_equal_simulate():
    pa = point(exploration=5.0)
    t = GRIDS["arange"]
    scale = np.abs(pa.rollout(t, 4, seed=1, use_filter=False).x).max(axis=(0, 1))
    for kw in ({}, {"save_at": "final"}, {"save_at": np.array([0, 7, 150])},
               {"record_noise": False}, {"on_nonfinite": "flag"}):  # fmt: skip
        fast = pa.rollout(t, 4, seed=1, **kw)
        ref = pa.rollout(t, 4, seed=1, use_filter=False, **kw)
        np.testing.assert_array_equal(fast.t, ref.t)
        np.testing.assert_array_equal(fast.grid, ref.grid)
        assert (fast.method, fast.u, fast.totals) == (ref.method, ref.u, ref.totals)
        assert (fast.noise is None) == (ref.noise is None)
        if ref.nonfinite_step is None:
            assert fast.nonfinite_step is None
        else:
            np.testing.assert_array_equal(fast.nonfinite_step, ref.nonfinite_step)
        assert_states_close(fast.x, ref.x, scale=scale)


def test_replayed_noise():
    pa = cycle(exploration=8.0)
    t = GRIDS["linspace"]
    first = pa.rollout(t, 6, seed=2)
    again = pa.rollout(t, 6, noise=first.noise)
    np.testing.assert_array_equal(again.x, first.x)
    assert again.noise is first.noise
    assert_states_close(again.x, simulate(pa, pa.reset(), t, noise=first.noise).x)


def test_non_finite_paths_are_reported_as_simulate_reports_them():
    """A diverging rollout (h α_z = 25: Euler is unstable) goes to simulate, which
    raises or flags it."""
    pa = PointAttractor(4, exploration=1.0)
    pa.set_params(np.random.default_rng(0).normal(size=4))
    coarse = np.linspace(0.0, 1000.0, 1001)
    with np.errstate(all="ignore"):
        with pytest.raises(NonFiniteError):
            pa.rollout(coarse, 2, seed=0)
        flagged = pa.rollout(coarse, 2, seed=0, on_nonfinite="flag")
        ref = simulate(pa, pa.reset(), coarse, 2, seed=0, on_nonfinite="flag")
    assert flagged.nonfinite.all()
    np.testing.assert_array_equal(flagged.nonfinite_step, ref.nonfinite_step)


# =============================================================================
# 2. the automatic choice, and where it must not apply
# =============================================================================
def test_filter_is_chosen_for_both_primitives_and_refused_for_other_schemes():
    for make in PRIMITIVES.values():
        prim = make(exploration=1.0)
        assert prim.linear_given_phase and prim.why_not_filter() == ""
        for kw, word in [({"method": "sri2"}, "Euler"), ({"chunk_size": 2}, "chunk"),
                         ({"accumulate": {"one": lambda step: np.ones(2)}}, "accumulate"),
                         ({"policy": lambda t, x: np.zeros((2, 1))}, "policy")]:  # fmt: skip
            assert word in prim.why_not_filter(**kw)
    pa = point(exploration=3.0)
    t = GRIDS["arange"]
    sri2 = simulate(pa, pa.reset(), t, 2, seed=4, method="sri2")
    np.testing.assert_array_equal(pa.rollout(t, 2, seed=4, method="sri2").x, sri2.x)
    with pytest.raises(ValueError, match="does not apply: method='sri2'"):
        pa.rollout(t, 2, method="sri2", use_filter=True)
    acc = pa.rollout(t, 2, seed=4, accumulate={"y": lambda step: step.x[:, pa.y_index]})
    assert acc.totals["y"].shape == (2, pa.n_dofs)  # simulate ran, with its accumulator


def test_a_policy_is_never_ignored():
    """A primitive's drift takes no control: simulate refuses a policy, so must rollout."""
    pa = point()
    with pytest.raises(TypeError, match="policy"):
        pa.rollout(GRIDS["arange"], 2, policy=lambda t, x: np.zeros((2, 1)))


class SoftWall:
    """A nonlinear coupling term: ÿ gets −k (y − wall)₊³ (a soft wall)."""

    def __init__(self, k=400.0, wall=0.5):
        self.k, self.wall = k, wall

    def acceleration(self, y, yd):
        return -self.k * np.clip(y - self.wall, 0.0, None) ** 3


def coupled(prim, k=400.0, wall=0.5):
    """``prim`` with a soft wall at y = ``wall``: the coupling term's τ² C enters τ ż."""
    prim.coupling = SoftWall(k / prim.tau**2, wall)
    return prim


@pytest.mark.parametrize("exploration", [None, 5.0])
def test_nonlinear_coupling_is_simulated_step_by_step(exploration):
    """The filter must NOT be used for a coupled drift: it would ignore the coupling."""
    t = np.linspace(0.0, 1.0, 201)
    plain = PointAttractor(5, goal=1.0, exploration=exploration)
    wall = coupled(PointAttractor(5, goal=1.0, exploration=exploration))
    assert not wall.linear_given_phase
    assert "coupling terms" in wall.why_not_filter()
    with pytest.raises(ValueError, match="does not apply"):
        wall.rollout(t, 2, seed=1, use_filter=True)
    auto = wall.rollout(t, 2, seed=1)
    np.testing.assert_array_equal(auto.x, simulate(wall, wall.reset(), t, 2, seed=1).x)
    linear = plain.rollout(t, 2, seed=1)
    assert np.abs(auto.x - linear.x).max() > 0.05  # the coupling matters: the filter would fail
    np.testing.assert_array_equal(wall.deterministic_states(t), quiet_simulation(wall, t).x[0])
    thetas = np.random.default_rng(3).normal(0.0, 20.0, (3, wall.n_params))
    batch = wall.deterministic_states_batch(t, thetas)  # one simulate call, θ_i per path
    for i, theta in enumerate(thetas):  # each row is the step-by-step rollout at θ_i
        wall.theta = theta
        np.testing.assert_allclose(batch[i], wall.deterministic_states(t), rtol=1e-12, atol=1e-12)


# =============================================================================
# 3. the tasks: batched deterministic costs and the closed-form score
# =============================================================================
TASKS = {"via point": via_point_task, "rhythmic": rhythmic_task}


def quiet_simulation(prim, t):
    """The reference deterministic rollout: simulate step by step with zero noise."""
    n, m = t.size - 1, (0 if prim.exploration is None else prim.n_params)
    zero = Noise(t=t, dW=np.zeros((1, n, m)), dN=np.zeros((1, n, 0), dtype=np.int64))
    return simulate(prim, prim.reset(), t, noise=zero)


@pytest.mark.parametrize("name", sorted(TASKS))
def test_task_costs_and_noiseless_cost_equal_simulate(name):
    task = TASKS[name]()
    thetas = np.random.default_rng(5).normal(0.0, 200.0, (4, task.n_params))
    costs = task.costs(thetas)
    for i, theta in enumerate(thetas):  # the reference: one simulation per θ
        task.primitive.set_params(theta)
        ref_paths = quiet_simulation(task.primitive, task.t)
        assert_states_close(task.noiseless_paths(theta).x, ref_paths.x)
        ref = task.state_cost(ref_paths)[0] + task.control_cost(theta)
        np.testing.assert_allclose(costs[i], ref, rtol=1e-11)
        np.testing.assert_allclose(task.noiseless_cost(theta), ref, rtol=1e-11)


@pytest.mark.parametrize("name", sorted(TASKS))
def test_task_rollouts_equal_simulate_and_girsanov_score(name):
    task = TASKS[name]()
    theta = np.random.default_rng(6).normal(0.0, 100.0, task.n_params)
    batch = task.rollouts(theta, seed=21)
    task.primitive.set_params(theta)
    ref = simulate(task.primitive, task.primitive.reset(), task.t, task.n_rollouts, seed=21)
    np.testing.assert_array_equal(batch.paths.dW, ref.dW)
    assert_states_close(batch.paths.x, ref.x)
    score = girsanov_score(task.primitive, ref, until=task.until)
    np.testing.assert_allclose(batch.score, score, rtol=0, atol=RTOL * np.abs(score).max())
    np.testing.assert_allclose(batch.cost, task.state_cost(ref) + task.control_cost(theta),
                               rtol=1e-11)  # fmt: skip


def test_score_of_two_dofs_with_correlated_noise_equals_girsanov_score():
    pa = point()
    a = np.random.default_rng(3).normal(size=(pa.n_params, pa.n_params))
    pa.exploration = 30.0 * (a @ a.T) / pa.n_params
    t = GRIDS["arange"]
    task = PrimitiveTask(pa, t, lambda p: p.x[:, -1, 3] ** 2, n_rollouts=4, until=90)
    paths = pa.rollout(t, 4, seed=8)
    ref = girsanov_score(pa, paths, until=90)
    np.testing.assert_allclose(task.score(paths), ref, rtol=0, atol=RTOL * np.abs(ref).max())


def test_score_refuses_singular_noise_as_girsanov_score_does():
    """Σ without noise on DOF 2's kernels: θ moves the drift where noise cannot reach."""
    pa = point()
    cov = np.zeros((pa.n_params, pa.n_params))
    cov[: pa.n_basis, : pa.n_basis] = np.eye(pa.n_basis)  # noise on DOF 1 only
    pa.exploration = cov
    t = GRIDS["arange"]
    task = PrimitiveTask(pa, t, lambda p: p.x[:, -1, 3] ** 2, n_rollouts=3)
    paths = pa.rollout(t, 3, seed=1)
    with pytest.raises(SingularMeasureError):
        girsanov_score(pa, paths)
    with pytest.raises(SingularMeasureError):
        task.score(paths)
