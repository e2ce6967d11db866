"""REINFORCE with parameter noise (the PGSD paper's comparator, §IV-A).

Measured (default arm, default reference, one 4 s lap = 500 steps, σ = 0.05,
K = 8, Q = (1, 1, 0.01, 0.01), R = 0; mean step cost × 1e4 over the last
quarter of the run, 4 seeds, paired with α = 0 on the same noise):
without resets, 12 updates: α = 0 → 27–31, α = 0.05 → 18–25, α = 0.2 → 11–14
with common noise and diverges on 3 of 4 seeds without; with resets (episodes
of 50 steps branching off the ongoing trajectory), 120 updates: α = 0 → 34–41,
α = 0.2 → 15–18. At K = 50 the per-entry standard error of ĝ on a lap is ≈ 1,
the size of ĝ itself (≈ 0.25 with common noise): REINFORCE is noisy.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from _linear_systems import LinearSystem, SetpointFeatures

from fepg.gradients import LikelihoodRatio, parameter_noise_score
from fepg.tasks import ControlCost, TrackingTask, arm_tracking
from fepg.train import (
    LearningResult,
    OnlineReinforce,
    Reinforce,
    reinforce_gradient,
    run_online,
)

LAP = 500
REINFORCE = LikelihoodRatio()  # leave-one-out baseline


@pytest.fixture(scope="module")
def arm_task():
    """The arm (Q = diag(1, 1, 0.01, 0.01), R = 0) from PD plus the fitted feedforward."""
    task = arm_tracking("pd+ff")
    assert task.lap_steps == LAP
    return task


def linear_task(b, target, *, q=1.0, r=0.0, theta0=None, lap_steps=10, **system):
    """A TrackingTask on the linear toy: ``s' = A s + B u + noise ξ``, ``φ(t, s) = (s* − s, 1)``.

    q, r: diagonals of Q and R (scalars are repeated), or matrices.
    """
    sys_, feat = LinearSystem(b, **system), SetpointFeatures(target)
    n, m = sys_.n_states, sys_.n_controls
    sign = np.zeros((n, m))
    sign[np.arange(n), np.arange(n) % m] = 1.0  # (one ±1 per row; unused by REINFORCE)
    return TrackingTask(
        name="linear",
        system=sys_,
        features=feat,
        sign=sign,
        Q=np.full(n, q) if np.ndim(q) == 0 else q,
        R=np.full(m, r) if np.ndim(r) == 0 else r,
        horizon=1,
        theta0=np.zeros((n + 1, m)) if theta0 is None else theta0,
        lap_steps=lap_steps,
    )


def reinforce(task, theta0, *, n_updates, seed, **settings):
    """``n_updates`` updates of :class:`Reinforce` (``settings``: its options): a budget of
    U (K + 1) L steps, L = ``episode_steps`` or one lap."""
    learner = Reinforce(REINFORCE, **settings)
    steps = task.lap_steps if learner.episode_steps is None else learner.episode_steps
    n_steps = n_updates * (learner.n_rollouts + 1) * steps
    return run_online(learner, task, theta0, n_steps=n_steps, seed=seed)


def parameter_noise_estimate(costs, noise, sigma, baseline="leave_one_out"):
    """REINFORCE from K parameter-noise episodes: J_i (K,), ε_i (K, ...), σ."""
    return LikelihoodRatio(baseline)(costs, parameter_noise_score(noise, sigma))


def test_estimate_unbiased_on_quadratic():
    # J(θ) = (θ − c)ᵀ A (θ − c) + noise: E[ĝ] = 2 A (θ − c) exactly (quadratic ⇒ the
    # Gaussian smoothing only adds σ² tr A).
    rng = np.random.default_rng(0)
    a = np.array([[2.0, 0.5, 0.0], [0.5, 1.0, -0.3], [0.0, -0.3, 0.5]])
    c = np.array([1.0, -2.0, 0.5])
    theta = np.array([0.3, 0.1, -0.4])
    sigma, k, reps = 0.2, 10, 2000
    eps = rng.standard_normal((reps, k, 3))
    dth = theta + sigma * eps - c
    j = np.einsum("rki,ij,rkj->rk", dth, a, dth) + 0.1 * rng.standard_normal((reps, k))
    grads = np.array([parameter_noise_estimate(j[r], eps[r], sigma).gradient for r in range(reps)])
    exact = 2 * a @ (theta - c)
    se = grads.std(axis=0, ddof=1) / np.sqrt(reps)
    assert np.all(np.abs(grads.mean(axis=0) - exact) < 4 * se)
    # the plain mean baseline is biased by (K − 1)/K, detectably here
    biased = np.array(
        [
            parameter_noise_estimate(j[r], eps[r], sigma, baseline="batch_mean").gradient
            for r in range(reps)
        ]
    )
    np.testing.assert_allclose(biased.mean(axis=0), exact * (k - 1) / k, atol=4 * se.max())
    # batch by batch, exactly (K − 1)/K times the leave-one-out estimate
    np.testing.assert_allclose(biased, grads * (k - 1) / k, rtol=1e-12, atol=1e-12)


def test_rollout_estimate_unbiased_one_step_linear():
    # One step of s' = s + B u + c ξ, u = θᵀ(s* − s, 1), J = e'ᵀ Q e' + uᵀ R u: quadratic in θ,
    # ∇J = φ ∂J/∂uᵀ with ∂J/∂u = −2 Bᵀ Q (s* − s − B u) + 2 R u.
    b = np.array([[1.0, 0.2], [0.0, 0.5]])
    q, r = np.array([1.0, 2.0]), np.array([0.1, 0.2])
    task = linear_task(b, [1.0, -0.5], q=q, r=r)
    feat = task.features
    s0 = np.array([0.2, 0.3])
    theta = np.array([[0.4, 0.0], [0.1, 0.3], [0.05, -0.1]])
    phi = feat(0.0, s0)
    u = theta.T @ phi
    du = -2 * b.T @ (q * (feat.target - s0 - b @ u)) + 2 * r * u
    exact = np.outer(phi, du).ravel()
    rng = np.random.default_rng(1)
    grads = np.array(
        [
            reinforce_gradient(
                REINFORCE,
                task,
                theta,
                exploration=0.1,
                n_rollouts=8,
                episode_steps=1,
                s0=s0,
                seed=rng,
            ).gradient
            for _ in range(1500)
        ]
    )
    se = grads.std(axis=0, ddof=1) / np.sqrt(len(grads))
    assert np.all(np.abs(grads.mean(axis=0) - exact) < 4 * se)


def test_arm_short_run_lowers_cost(arm_task):
    # Paired with α = 0 on the same noise (the draws do not depend on α). With common noise
    # across an update's rollouts, 6 updates of K = 8 one-lap episodes at α = 0.05 lower the
    # mean nominal lap cost of the last 2 updates: ratio to α = 0 of 0.70–0.91 over seeds
    # 0–7 (0.75 on seed 0); asserted < 0.95.
    th0 = arm_task.theta0
    kw = dict(exploration=0.05, n_updates=6, n_rollouts=8, seed=0, common_noise=True)
    learn = reinforce(arm_task, th0, step_size=0.05, **kw)
    frozen = reinforce(arm_task, th0, step_size=0.0, **kw)
    assert learn.stopped == "budget" and learn.steps == 6 * 9 * LAP
    assert isinstance(learn, LearningResult)
    assert learn.costs.shape == (6,) and learn.history["episode_costs"].shape == (6, 8)
    assert learn.thetas.shape == (7, 7, 2) and learn.states.shape == (LAP + 1, 4)
    assert np.all(np.isfinite(learn.thetas))
    np.testing.assert_array_equal(frozen.thetas[-1], th0)
    np.testing.assert_array_equal(learn.history["start_time"], 0.0)
    assert learn.costs[-2:].mean() < 0.95 * frozen.costs[-2:].mean()


def test_arm_independent_noise_does_not_diverge(arm_task):
    # Independent system noise per rollout (as on a robot) at α = 0.02: the ratio to α = 0
    # is 0.82–1.12 over seeds 0–7 (REINFORCE is noisy); asserted: finite and < 1.5.
    th0 = arm_task.theta0
    kw = dict(exploration=0.05, n_updates=6, n_rollouts=8, seed=1)
    learn = reinforce(arm_task, th0, step_size=0.02, **kw)
    frozen = reinforce(arm_task, th0, step_size=0.0, **kw)
    assert np.all(np.isfinite(learn.costs))
    assert learn.costs[-2:].mean() < 1.5 * frozen.costs[-2:].mean()


def test_arm_with_resets(arm_task):
    # Episodes of 50 steps branching off the ongoing trajectory, 30 updates = 3 laps, common
    # noise, α = 0.1: last-10 cost ratio to α = 0 of 0.83–0.97 over seeds 0–7 (0.85 on seed 0).
    th0 = arm_task.theta0
    kw = dict(
        exploration=0.05, n_updates=30, n_rollouts=6, episode_steps=50, resets=True, seed=0,
        common_noise=True,
    )  # fmt: skip
    learn = reinforce(arm_task, th0, step_size=0.1, **kw)
    frozen = reinforce(arm_task, th0, step_size=0.0, **kw)
    np.testing.assert_allclose(learn.history["start_time"], arm_task.dt * 50 * np.arange(30))
    # the whole ongoing nominal trajectory, its per-step costs, and their per-update means
    step_costs, step_tracking = learn.history["step_costs"], learn.history["step_tracking"]
    assert step_costs.shape == step_tracking.shape == (30 * 50,)
    assert learn.states.shape == (30 * 50 + 1, 4) and learn.controls.shape == (30 * 50, 2)
    assert learn.costs.shape == learn.tracking.shape == (30,)
    np.testing.assert_array_equal(learn.costs, learn.history["cost"])
    np.testing.assert_allclose(learn.history["cost"], step_costs.reshape(30, 50).mean(1))
    np.testing.assert_allclose(learn.tracking, step_tracking.reshape(30, 50).mean(1))
    assert np.all(np.isfinite(step_costs))
    assert learn.history["cost"][-10:].mean() < frozen.history["cost"][-10:].mean()


def test_reproducible(arm_task):
    th0 = arm_task.theta0
    kw = dict(step_size=0.05, exploration=0.05, n_updates=2, n_rollouts=3)
    a = reinforce(arm_task, th0, episode_steps=40, seed=7, **kw)
    b = reinforce(arm_task, th0, episode_steps=40, seed=7, **kw)
    c = reinforce(arm_task, th0, episode_steps=40, seed=8, **kw)
    np.testing.assert_array_equal(a.thetas, b.thetas)
    np.testing.assert_array_equal(a.history["episode_costs"], b.history["episode_costs"])
    assert not np.array_equal(a.thetas, c.thetas)


def test_common_noise_lowers_variance():
    task = linear_task(np.eye(2), [1.0, -0.5], q=1.0, r=0.0, noise=0.5)
    theta = np.zeros((3, 2))
    kw = dict(exploration=0.1, n_rollouts=8, episode_steps=3)
    indep = [reinforce_gradient(REINFORCE, task, theta, seed=s, **kw).gradient for s in range(200)]
    common = [
        reinforce_gradient(REINFORCE, task, theta, seed=s, common_noise=True, **kw).gradient
        for s in range(200)
    ]
    assert np.var(common, axis=0).sum() < np.var(indep, axis=0).sum()


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_divergence_raises():
    task = linear_task(np.eye(1) * 1e200, [1.0], q=1.0, r=0.0, noise=0.0)
    with pytest.raises(FloatingPointError):
        reinforce(
            task, np.ones((2, 1)), step_size=0.1, exploration=0.1, n_updates=2, n_rollouts=2,
            episode_steps=5, seed=0,
        )  # fmt: skip


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"exploration": 0.0}, ValueError, "exploration"),
        ({"exploration": np.nan}, ValueError, "exploration"),
        ({"step_size": -1.0}, ValueError, "step_size"),
        ({"n_rollouts": 1}, ValueError, "n_rollouts"),
        ({"n_updates": 0}, ValueError, "n_steps"),
        ({"episode_steps": 2.5}, ValueError, "episode_steps"),
        ({"theta0": np.zeros((3, 1))}, ValueError, "theta"),
        ({"theta0": np.full((3, 2), np.nan)}, ValueError, "NaN"),
        ({"s0": np.zeros(3)}, ValueError, "s0"),
        ({"Q": np.ones(3)}, ValueError, "Q"),
        ({"R": np.ones((3, 3))}, ValueError, "R"),
        ({"estimator": object()}, TypeError, "estimator"),
    ],
)
def test_run_bad_input(kwargs, exc, match):
    args = dict(
        estimator=REINFORCE, theta0=np.zeros((3, 2)), Q=np.ones(2), R=np.zeros(2),
        step_size=0.1, exploration=0.1, n_updates=2, n_rollouts=3, episode_steps=2,
    )  # fmt: skip
    args.update(kwargs)
    weights = {"q": args.pop("Q"), "r": args.pop("R")}
    estimator, theta0, n_updates = args.pop("estimator"), args.pop("theta0"), args.pop("n_updates")
    s0 = args.pop("s0", None)
    # Q and R are checked when the task is built; the learner's settings by Reinforce, θ₀
    # and s0 when the run begins, the budget (n_updates (K + 1) L steps) by run_online
    with pytest.raises(exc, match=match):
        task = linear_task(np.eye(2), [1.0, 0.0], **weights)
        learner = Reinforce(estimator, s0=s0, **args)
        run_online(learner, task, theta0, n_steps=n_updates * (3 + 1) * 2, seed=0)


def test_episode_steps_default_to_one_lap():
    # (a task always knows its lap: episode_steps=None is one lap, task.lap_steps)
    task = linear_task(np.eye(2), [1.0, 0.0], lap_steps=7)
    rec = reinforce(
        task, np.zeros((3, 2)), step_size=0.1, exploration=0.1, n_updates=2, n_rollouts=3, seed=0
    )
    assert rec.states.shape == (8, 2) and rec.controls.shape == (7, 2)
    assert rec.n_updates == 2 and rec.steps == 2 * (3 + 1) * 7
    with pytest.raises(ValueError, match=r"n_steps: one update of Reinforce needs .* = 28 steps"):
        run_online(
            Reinforce(REINFORCE, step_size=0.1, exploration=0.1, n_rollouts=3), task,
            np.zeros((3, 2)), n_steps=27, seed=0,
        )  # fmt: skip


def test_loops_refuse_a_control_cost():
    cost = ControlCost(lower=[-1.0, -1.0], upper=[1.0, 1.0], max_change=0.5)
    costly = replace(linear_task(np.eye(2), [1.0, 0.0]), control_cost=cost)
    theta = np.zeros((3, 2))
    kw = dict(step_size=0.1, exploration=0.1, n_rollouts=3, episode_steps=2)
    with pytest.raises(ValueError, match="control cost"):
        run_online(Reinforce(REINFORCE, **kw), costly, theta, n_steps=8, seed=0)
    with pytest.raises(ValueError, match="control cost"):
        run_online(OnlineReinforce(REINFORCE, **kw), costly, theta, n_steps=6, seed=0)
    with pytest.raises(ValueError, match="control cost"):
        reinforce_gradient(REINFORCE, costly, theta, exploration=0.1, n_rollouts=3, episode_steps=2)


@pytest.mark.parametrize(
    ("costs", "noise", "sigma", "baseline", "match"),
    [
        (np.ones(1), np.ones((1, 2)), 0.1, "leave_one_out", "K >= 2"),
        # the noise of the wrong number of episodes gives a score of the wrong shape
        (np.ones(3), np.ones((2, 2)), 0.1, "leave_one_out", r"score must have shape \(3, P\)"),
        (np.ones(3), np.ones(3), 0.1, "leave_one_out", "noise"),
        (np.array([1.0, np.inf, 0.0]), np.ones((3, 2)), 0.1, "leave_one_out", "NaN"),
        (np.ones(3), np.ones((3, 2)), -0.1, "leave_one_out", "sigma"),
        (np.ones(3), np.ones((3, 2)), 0.1, "median", "baseline"),
    ],
)
def test_estimate_bad_input(costs, noise, sigma, baseline, match):
    with pytest.raises(ValueError, match=match):
        parameter_noise_estimate(costs, noise, sigma, baseline=baseline)


# == REINFORCE without resets, along one ongoing trajectory =================================
def manual_online(sys_, feat, theta, *, q, r, alpha, sigma, n_steps, k, steps, seed, s0):
    """OnlineReinforce as a plain loop: episodes are consecutive pieces of one path."""
    rng = np.random.default_rng(seed)
    s, states, thetas = np.asarray(s0, float), [np.asarray(s0, float)], [theta]
    eps, costs = [], []
    for e in range(n_steps // steps):
        eps.append(rng.standard_normal(theta.shape))
        th = theta + sigma * eps[-1]
        j = 0.0
        for _ in range(steps):
            u = th.T @ feat(0.0, s)
            s = sys_.step(0.0, s[None], u[None], rng.standard_normal((1, s.size)))[0]
            e_next = s - feat.target
            j += e_next @ (q * e_next) + u @ (r * u)
            states.append(s)
        costs.append(j)
        if (e + 1) % k == 0:
            grad = parameter_noise_estimate(
                np.array(costs[-k:]), np.array(eps[-k:]), sigma
            ).gradient
            theta = theta - alpha * grad.reshape(theta.shape)
            thetas.append(theta)
    return np.array(states), np.array(thetas), np.array(costs).reshape(-1, k)


def test_online_without_resets_is_consecutive_episodes():
    """Exact (round-off) agreement with a hand-written loop on a 2-d linear system: 3
    updates of K = 4 episodes of 5 steps, each episode starting where the last ended."""
    q, r, s0 = np.array([1.0, 2.0]), np.array([0.1, 0.2]), np.array([0.2, 0.3])
    task = linear_task(np.array([[0.5, 0.1], [0.0, 0.4]]), [1.0, -0.5], q=q, r=r)
    sys_, feat = task.system, task.features
    th0 = np.array([[0.4, 0.0], [0.1, 0.3], [0.05, -0.1]])
    learner = OnlineReinforce(
        REINFORCE, step_size=0.05, exploration=0.1, n_rollouts=4, episode_steps=5, s0=s0
    )
    rec = run_online(learner, task, th0, n_steps=60, seed=3)
    states, thetas, costs = manual_online(
        sys_, feat, th0, q=q, r=r, alpha=0.05, sigma=0.1, n_steps=60, k=4, steps=5, seed=3, s0=s0
    )
    assert isinstance(rec, LearningResult)
    step_costs = rec.history["step_costs"]
    assert step_costs.shape == (60,) and rec.states.shape == (61, 2)
    assert rec.costs.shape == (3,) and rec.thetas.shape == (4, 3, 2)
    np.testing.assert_allclose(rec.states, states, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(rec.thetas, thetas, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(rec.history["episode_costs"], costs, rtol=1e-12)
    np.testing.assert_allclose(rec.history["start_time"], sys_.dt * 20 * np.arange(3))
    # per-step costs follow run_online's convention C_k = e_kᵀ Q e_k + u_kᵀ R u_k
    e = rec.states[:-1] - feat.target
    np.testing.assert_allclose(
        step_costs, np.sum(q * e**2, 1) + np.sum(r * rec.controls**2, 1), rtol=1e-12
    )
    np.testing.assert_allclose(rec.history["step_tracking"], np.sum(q * e**2, 1), rtol=1e-12)
    # an update's cost: the mean step cost C_k of its K episodes' 20 steps
    np.testing.assert_array_equal(rec.costs, step_costs.reshape(3, 20).mean(1))
    # an incomplete last update is not applied: 62 steps still give 3 updates
    learner = OnlineReinforce(
        REINFORCE, step_size=0.05, exploration=0.1, n_rollouts=4, episode_steps=5, s0=s0
    )
    more = run_online(learner, task, th0, n_steps=62, seed=3)
    assert more.thetas.shape == (4, 3, 2) and more.costs.shape == (3,)
    assert more.history["step_costs"].shape == (62,)
    np.testing.assert_array_equal(more.costs, rec.costs)
    np.testing.assert_allclose(more.states[:61], rec.states, rtol=1e-12)


def test_online_without_resets_on_the_arm(arm_task):
    """From the pure PD controller, 2 updates of K = 8 episodes of 50 steps: finite, θ moves.

    No learning claim: paired with α = 0 on the same draws, the cost ratio of the last lap
    of 2000 steps at α = 0.005, σ = 0.05 is 0.78-1.02 over seeds 0-5 (REINFORCE without
    resets is that noisy); its comparison with PGSD is in tests/test_pgsd.py and the
    arm benchmark."""
    th0 = arm_task.features.pd_theta()  # arm_tracking("pd").theta0
    learner = OnlineReinforce(
        REINFORCE, step_size=0.005, exploration=0.05, n_rollouts=8, episode_steps=50
    )
    rec = run_online(learner, arm_task, th0, n_steps=800, seed=0)
    assert rec.thetas.shape == (3, 7, 2) and rec.history["episode_costs"].shape == (2, 8)
    assert np.all(np.isfinite(rec.costs)) and not np.array_equal(rec.thetas[-1], th0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"exploration": 0.0}, "exploration"),
        ({"step_size": np.inf}, "step_size"),
        ({"n_rollouts": 1}, "n_rollouts"),
        ({"n_steps": 0}, "n_steps"),
        ({"theta0": np.zeros((2, 2))}, "theta"),
        ({"s0": np.zeros(5)}, "s0"),
    ],
)
def test_online_without_resets_bad_input(kwargs, match):
    task = linear_task(np.eye(2), [1.0, 0.0], q=np.ones(2), r=np.zeros(2))
    args = dict(
        theta0=np.zeros((3, 2)), step_size=0.1, exploration=0.1, n_steps=10, n_rollouts=3,
        episode_steps=2,
    )  # fmt: skip
    args.update(kwargs)
    theta0, n_steps = args.pop("theta0"), args.pop("n_steps")
    with pytest.raises(ValueError, match=match):
        run_online(OnlineReinforce(REINFORCE, **args), task, theta0, n_steps=n_steps, seed=0)
