"""Coupling terms and user subclasses of a movement primitive: honoured on every code path
(the linear filter, simulate, the batched θ_i rollouts, the scores, every learning method)
or refused when the class is created — never ignored."""

from __future__ import annotations

import numpy as np
import pytest

from fepg.gradients import girsanov_score
from fepg.primitives import (
    CouplingTerm,
    LimitCycle,
    ObstacleAvoidance2D,
    PointAttractor,
    VelocityLimit,
)
from fepg.sde import simulate
from fepg.tasks import PrimitiveTask

T = np.linspace(0.0, 1.0, 101)
OBSTACLE = np.array([0.45, 0.55])


# -----------------------------------------------------------------------------
# the shipped terms against independent formulas
# -----------------------------------------------------------------------------
def test_obstacle_avoidance_is_the_rotation_about_the_cross_product_axis():
    # Hoffmann et al.: C = γ R v φ exp(−β φ), R the rotation by +90° about the axis
    # r = (o − y) × v. In 3-D with z = 0, rotating v (⊥ r) by 90° about r̂ is r̂ × v
    # (Rodrigues), computed here with numpy's cross product, independently of the term.
    rng = np.random.default_rng(0)
    y, v = rng.normal(size=(50, 2)), rng.normal(size=(50, 2))
    term = ObstacleAvoidance2D(OBSTACLE, gamma=7.0, beta=2.0)
    got = term.acceleration(y, v)
    y3, v3, o3 = (
        np.column_stack([a, np.zeros(len(a))]) for a in (y, v, np.tile(OBSTACLE, (50, 1)))
    )
    axis = np.cross(o3 - y3, v3)
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    d = o3 - y3
    phi = np.arccos(
        np.einsum("kd,kd->k", d, v3) / np.linalg.norm(d, axis=1) / np.linalg.norm(v3, axis=1)
    )
    expected = 7.0 * np.cross(axis, v3) * (phi * np.exp(-2.0 * phi))[:, None]
    np.testing.assert_allclose(got, expected[:, :2], rtol=1e-10, atol=1e-12)
    # it turns away: the steering has a negative component towards the obstacle
    assert np.all(np.einsum("kd,kd->k", got, OBSTACLE - y) <= 1e-12)
    np.testing.assert_array_equal(term.acceleration(y, np.zeros_like(v)), 0.0)  # at rest
    with pytest.raises(ValueError, match="2-DOF"):
        term.acceleration(np.zeros((3, 1)), np.ones((3, 1)))


def test_velocity_limit_brakes_only_above_the_limit():
    term = VelocityLimit(2.0, gain=10.0)
    yd = np.array([[1.0, 1.0], [3.0, 4.0], [0.0, 0.0]])  # speeds √2, 5, 0
    got = term.acceleration(np.zeros_like(yd), yd)
    np.testing.assert_array_equal(got[[0, 2]], 0.0)
    np.testing.assert_allclose(got[1], -10.0 * (5.0 - 2.0) * np.array([3.0, 4.0]) / 5.0)


# -----------------------------------------------------------------------------
# coupled rollouts: the transformation system with τ² C in τ ż
# -----------------------------------------------------------------------------
def euler_by_hand(prim, t, theta, term):
    """The coupled DMP's Euler chain written out, independently of the primitive's drift."""
    x = prim.reset()
    c, d = prim.n_canonical, prim.n_dofs
    out = [x.copy()]
    th = theta.reshape(d, prim.n_basis)
    for k in range(t.size - 1):
        h = t[k + 1] - t[k]
        phase, z, y = x[:c], x[c : c + d], x[c + d :]
        f = (th @ prim.features(phase[None])[0]) * prim.forcing_scale()
        acc = term.acceleration(y[None], (z / prim.tau)[None])[0]
        zdot = (
            prim.alpha_z * (prim.beta_z * (prim.goal - y) - z) + f + prim.tau**2 * acc
        ) / prim.tau
        x = np.concatenate(
            [phase + h * prim.canonical_drift(phase[None])[0], z + h * zdot, y + h * z / prim.tau]
        )
        out.append(x)
    return np.array(out)


@pytest.mark.parametrize("make", [PointAttractor, LimitCycle], ids=["point", "limit-cycle"])
def test_coupled_rollouts_follow_the_coupled_euler_chain(make):
    term = ObstacleAvoidance2D(OBSTACLE, gamma=50.0)
    prim = (
        make(5, 2, goal=[1.0, 1.0], coupling=term)
        if make is PointAttractor
        else make(5, 2, coupling=term)
    )
    theta = np.random.default_rng(1).normal(0.0, 30.0, prim.n_params)
    prim.theta = theta
    assert not prim.linear_given_phase and "coupling" in prim.why_not_filter()
    expected = euler_by_hand(prim, T, theta, term)
    # the same arithmetic in another order: equal to ~1e-13 relative, so 1e-10 is round-off
    np.testing.assert_allclose(prim.deterministic_states(T), expected, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(prim.rollout(T, 3).x[1], expected, rtol=1e-10, atol=1e-10)
    batch = prim.deterministic_states_batch(T, np.stack([theta, 0 * theta]))
    np.testing.assert_allclose(batch[0], expected, rtol=1e-10, atol=1e-10)
    plain = make(5, 2, goal=[1.0, 1.0]) if make is PointAttractor else make(5, 2)
    plain.theta = theta
    assert np.abs(plain.deterministic_states(T) - expected).max() > 1e-3  # it matters


def test_the_obstacle_is_avoided_and_the_speed_limited():
    t = np.linspace(0.0, 1.0, 501)
    free = PointAttractor(5, 2, goal=[1.0, 1.0])
    avoid = PointAttractor(5, 2, goal=[1.0, 1.0], coupling=ObstacleAvoidance2D([0.5, 0.52]))
    gap = [np.linalg.norm(p.deterministic_states(t)[:, p.y_index] - [0.5, 0.52], axis=1).min()
           for p in (free, avoid)]  # fmt: skip
    assert gap[0] < 0.03 and gap[1] > 2 * gap[0]
    # The limit is soft: the speed settles where the braking k (|ẏ| − v_max) balances the
    # spring's pull, at most α_z β_z |g − y₀| / τ² = 25 · 6.25 · √2 ≈ 221 here, so with
    # k = 500 (k dt = 1 keeps the explicit step stable) the excess is at most 0.44.
    limited = PointAttractor(5, 2, goal=[1.0, 1.0], coupling=[VelocityLimit(1.0, gain=500.0)])
    speed = [np.linalg.norm(p.velocities(p.rollout(t, 1)), axis=2).max() for p in (free, limited)]
    assert speed[0] > 5.0 and speed[1] < 1.0 + 221 / 500


def test_a_coupling_term_of_the_wrong_shape_or_type_is_refused():
    class Bad:
        def acceleration(self, y, yd):
            return np.zeros(len(y))

    prim = PointAttractor(3, 2, coupling=Bad())
    with pytest.raises(ValueError, match=r"coupling term .* shape \(\d+,\), expected \(K, D\)"):
        prim.deterministic_states(T)
    with pytest.raises(TypeError, match="acceleration"):
        PointAttractor(3, coupling=lambda y, yd: y)
    with pytest.raises(TypeError, match="coupling must be"):
        PointAttractor(3, coupling="wall")
    assert isinstance(ObstacleAvoidance2D([0, 0]), CouplingTerm)


# -----------------------------------------------------------------------------
# a coupled task: scores, batched costs, step costs and every method
# -----------------------------------------------------------------------------
def obstacle_task(exploration=20.0, n_rollouts=10):
    prim = PointAttractor(5, 2, goal=[1.0, 1.0], exploration=exploration,
                          coupling=ObstacleAvoidance2D(OBSTACLE, gamma=100.0))  # fmt: skip
    via = np.array([0.2, 0.8])
    k = 40  # the via point is at t = 0.4

    def cost(paths):
        return 1e3 * np.sum((paths.x[:, k, prim.y_index] - via) ** 2, axis=1)

    def step_cost(paths):
        out = np.zeros((paths.x.shape[0], paths.x.shape[1] - 1))
        out[:, k - 1] = cost(paths)  # the control of step k − 1 reaches grid point k
        return out

    return PrimitiveTask(prim, T, cost, control_weight=1e-6, n_rollouts=n_rollouts, until=k,
                         step_cost=step_cost, name="obstacle")  # fmt: skip


def test_the_closed_form_score_holds_with_coupling_and_has_mean_zero():
    # The coupling changes the drift, not G or C, so the task's closed-form score equals
    # girsanov_score of the coupled model; the score is a martingale: mean 0. K = 4000
    # paths, each component within 4 standard errors (a false alarm ~6e-5 per component).
    task = obstacle_task(n_rollouts=4000)
    batch = task.rollouts(np.zeros(task.n_params), seed=5)
    np.testing.assert_allclose(batch.score, girsanov_score(task.primitive, batch.paths, until=40),
                               rtol=1e-9, atol=1e-9)  # fmt: skip
    se = batch.score.std(axis=0, ddof=1) / np.sqrt(4000)
    assert np.all(np.abs(batch.score.mean(axis=0)) < 4 * se)


def test_costs_step_costs_and_noiseless_cost_agree_with_coupling():
    task = obstacle_task()
    thetas = np.random.default_rng(2).normal(0.0, 40.0, (4, task.n_params))
    expected = [task.noiseless_cost(th) for th in thetas]  # one step-by-step rollout each
    # the same Euler chain computed in another order: 1e-9 relative is round-off
    np.testing.assert_allclose(task.costs(thetas), expected, rtol=1e-9)
    per_step = np.repeat(thetas[:, None], task.n_steps, axis=1)
    np.testing.assert_allclose(task.step_rollouts(per_step).costs.sum(axis=1), expected, rtol=1e-9)


def test_every_kind_of_method_learns_the_coupled_task():
    from fepg.gradients import FreeEnergy
    from fepg.train import CMAES, PI2, PIBB, GradientDescent, LineSearch, optimize

    pytest.importorskip("cma")
    task = obstacle_task()
    p = task.n_params
    theta0 = np.zeros(p)
    start = task.noiseless_cost(theta0)
    methods = {
        "free energy": GradientDescent(FreeEnergy(), theta0, n_rollouts=10, step=LineSearch(10.0)),
        "PI^BB": PIBB(theta0, 40.0, seed=0),
        "CMA-ES": CMAES(theta0, 40.0, seed=0),
        # per-step noise averages out over the N steps: PI2 needs a larger std (as on the
        # shipped via-point task, where it uses 300)
        "PI2": PI2(theta0, 300.0, task.n_steps, n_rollouts=10, seed=0),
    }
    for name, method in methods.items():
        result = optimize(method, task, max_rollouts=150, seed=0)
        assert task.noiseless_cost(result.theta) < 0.5 * start, name


# -----------------------------------------------------------------------------
# user subclasses: honoured or refused
# -----------------------------------------------------------------------------
def test_redefined_features_are_honoured_by_the_filter_and_by_simulate():
    class Shifted(PointAttractor):
        def features(self, xc):
            return 2.0 * super().features(xc) + 0.1

    prim, base = Shifted(4, exploration=5.0), PointAttractor(4, exploration=5.0)
    for p in (prim, base):
        p.theta = np.arange(4.0) * 10
    filtered, stepwise = prim.rollout(T, 3, seed=1), simulate(prim, prim.reset(), T, 3, seed=1)
    np.testing.assert_allclose(filtered.x, stepwise.x, rtol=1e-10, atol=1e-10)
    assert np.abs(filtered.x - base.rollout(T, 3, seed=1).x).max() > 1e-2  # the override acts


def test_a_nonlinear_canonical_system_of_a_limit_cycle_subclass_is_honoured():
    class Faster(LimitCycle):
        def canonical_drift(self, xc):
            return 1.5 * super().canonical_drift(xc)

    prim = Faster(4, exploration=2.0)
    prim.theta = np.ones(4) * 5
    np.testing.assert_allclose(
        prim.rollout(T, 2, seed=0).x,
        simulate(prim, prim.reset(), T, 2, seed=0).x,
        rtol=1e-10,
        atol=1e-10,
    )
    base = LimitCycle(4, exploration=2.0)
    base.theta = prim.theta
    assert np.abs(prim.deterministic_states(T) - base.deterministic_states(T)).max() > 1e-2


def test_the_caches_follow_a_user_attribute_of_the_features():
    class Scaled(PointAttractor):
        gain = 1.0

        def features(self, xc):
            return self.gain * super().features(xc)

    prim = Scaled(4)
    prim.theta = np.ones(4) * 50
    before = prim.deterministic_states(T)
    prim.gain = 2.0
    after = prim.deterministic_states(T)
    np.testing.assert_allclose(
        after, simulate(prim, prim.reset(), T, 1).x[0], rtol=1e-10, atol=1e-10
    )
    assert np.abs(after - before).max() > 1e-2


@pytest.mark.parametrize(
    "name", ["F", "G", "noise_matrix", "drift", "drift_at", "forcing", "rollout"]
)
def test_redefining_the_sde_in_a_subclass_is_refused(name):
    with pytest.raises(TypeError, match=f"redefines {name}.*coupling"):
        type("Mine", (PointAttractor,), {name: lambda self, *a: None})


def test_a_partial_canonical_system_is_refused():
    with pytest.raises(TypeError, match="not canonical_matrix, phase"):
        type("Mine", (PointAttractor,), {"canonical_drift": lambda self, xc: -xc})


@pytest.mark.parametrize("name", ["drift", "diffusion", "F", "G", "noise"])
def test_replacing_the_sde_on_an_instance_is_refused(name):
    prim = PointAttractor(3, exploration=1.0)
    with pytest.raises(AttributeError, match="coupling term"):
        setattr(prim, name, lambda *a: None)
