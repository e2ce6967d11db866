"""PGSD on the RC car (paper §IV-B, issue 5): features, masks, control costs, S, the target.

The full experiment (10 seeds, 4 laps, tuned step sizes, baselines) is
``benchmarks/bench_pgsd_car.py``; here the same set-up on a cheaper configuration.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fepg.gradients import (
    ModelGradient,
    SignedDerivative,
    dominant_sign_matrix,
    step_costs,
    validate_sign_matrix,
)
from fepg.systems import RCCar, multi_step_jacobians
from fepg.tasks import (
    CAR_SIGN_MATRIX,
    CAR_STATE_WEIGHTS,
    CarFeatures,
    ControlCost,
    car_tracking,
)
from fepg.train import EpisodeGradient, RecedingHorizon, run_online

Q_CAR = CAR_STATE_WEIGHTS
R_CAR = np.zeros(2)
H = 25
ALPHA_PGSD = 0.02  # chosen by the benchmark's tuning (see benchmarks/results/bench_pgsd_car.txt)


@pytest.fixture(scope="module")
def car_task():
    """The car: CarFeatures(car), the 16-entry mask, ControlCost.for_car, θ₀ the PD start."""
    task = car_tracking()
    car = task.system
    assert isinstance(car, RCCar) and isinstance(task.features, CarFeatures)
    assert task.lap_steps == round(car.track.period / car.dt) == 445 and task.horizon == H
    np.testing.assert_array_equal(task.mask, CarFeatures.mask())
    np.testing.assert_array_equal(task.theta0, task.features.pd_theta())
    want = ControlCost.for_car(car.params)
    for name in ("lower", "upper", "max_change", "range_weight", "change_weight"):
        np.testing.assert_array_equal(getattr(task.control_cost, name), getattr(want, name))
    np.testing.assert_array_equal(task.sign, CAR_SIGN_MATRIX)
    np.testing.assert_array_equal(task.Q, np.diag(Q_CAR))
    np.testing.assert_array_equal(task.R, np.diag(R_CAR))
    return task


def features_along(task, traj, t0=0.0):
    """φ(t_k, s_k) (N, d) of a rollout of N steps from t0."""
    n_steps = traj.controls.shape[0]
    return task.features(t0 + task.dt * np.arange(n_steps), traj.states[:-1])


# == features ===================================================================================
def test_features_shapes_mask_and_16_free_parameters(car_task):
    feat = car_task.features
    rng = np.random.default_rng(0)
    s = rng.normal(0, 0.1, (7, 6))
    t = rng.uniform(0, 20, 7)
    phi = feat(t, s)
    assert phi.shape == (7, feat.n_features) == (7, 12)
    assert len(feat.names) == 12
    np.testing.assert_allclose(np.stack([feat(t[i], s[i]) for i in range(7)]), phi, atol=1e-14)
    mask = CarFeatures.mask()
    assert mask.shape == (12, 2) and mask.dtype == bool
    assert mask.sum() == 16
    names = np.array(feat.names)
    # throttle ignores the lateral features, steering the longitudinal ones
    assert not mask[np.isin(names, ["e_lat", "de_lat", "ahead_lat", "omega_des"]), 0].any()
    assert not mask[np.isin(names, ["e_lon", "de_lon", "ahead_lon", "v_des"]), 1].any()
    assert mask[names == "bias"].all()
    theta = feat.pd_theta()
    assert theta.shape == (12, 2)
    assert np.all(theta[~mask] == 0)
    np.testing.assert_array_equal(feat.targets(t), np.zeros((7, 6)))
    np.testing.assert_array_equal(feat.targets(0.3), np.zeros(6))
    # features are O(0.1-1) along the PD run: scales chosen so θ entries are O(1)
    phis = features_along(car_task, car_task.rollout(theta, 400, seed=0))
    rms = np.sqrt((phis**2).mean(0))
    print(f"\nfeature rms along a PD run: {dict(zip(feat.names, rms.round(3), strict=True))}")
    assert np.all(rms[:5] > 0.03) and np.all(rms < 1.0)


def test_pd_theta_is_feedforward_plus_pd(car_task):
    feat = car_task.features
    rng = np.random.default_rng(1)
    s, t = rng.normal(0, 0.1, (5, 6)), rng.uniform(0, 9, 5)
    u = feat(t, s) @ feat.pd_theta()
    np.testing.assert_array_equal(car_task.policy(feat.pd_theta())(t, s), u)
    k = np.array(feat.pd_gains)
    ff = car_task.feedforward(t)
    np.testing.assert_array_equal(ff, car_task.system.feedforward(t))
    want_thr = ff[:, 0] - k[0] * s[:, 0] - k[3] * s[:, 3]
    want_st = ff[:, 1] - k[1] * s[:, 1] - k[2] * s[:, 2] - k[4] * s[:, 4] - k[5] * s[:, 5]
    np.testing.assert_allclose(u, np.column_stack([want_thr, want_st]), atol=1e-12)


def test_ahead_features_are_the_pose_error_to_the_reference_later(car_task):
    car, feat = car_task.system, car_task.features
    rng = np.random.default_rng(2)
    e, t = rng.normal(0, 0.1, (6, 6)), rng.uniform(0, 9, 6)
    world = car.to_world(t, e)
    ref = car.parameters(t + feat.lookahead)
    c, s = np.cos(ref[:, 2]), np.sin(ref[:, 2])
    d = world[:, :2] - ref[:, :2]
    want = np.column_stack(
        [c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], world[:, 2] - ref[:, 2]]
    )
    want[:, 2] = np.angle(np.exp(1j * want[:, 2]))
    np.testing.assert_allclose(feat.ahead(t, e), want, atol=1e-12)


def test_state_jacobian_matches_finite_differences(car_task):
    feat = car_task.features
    rng = np.random.default_rng(3)
    s, t = rng.normal(0, 0.1, (4, 6)), rng.uniform(0, 9, 4)
    jac = feat.state_jacobian(t, s)
    assert jac.shape == (4, 12, 6)
    h = 1e-6
    eye = np.eye(6)
    fd = np.stack([(feat(t, s + h * eye[j]) - feat(t, s - h * eye[j])) / (2 * h) for j in range(6)])
    fd = np.moveaxis(fd, 0, -1)
    np.testing.assert_allclose(jac, fd, atol=1e-8)
    np.testing.assert_allclose(feat.state_jacobian(t[0]), jac[0], atol=1e-14)


# == control costs ==============================================================================
@pytest.mark.parametrize("with_previous", [False, True])
def test_control_cost_gradient_matches_central_differences(with_previous):
    cost = ControlCost([-1.0, -0.4], [1.0, 0.4], [0.05, 0.02], [3.0, 5.0], [2.0, 7.0])
    rng = np.random.default_rng(4)
    u = rng.normal(0, 0.7, (9, 2))  # many outside the range, most changes above δ
    prev = rng.normal(0, 0.7, 2) if with_previous else None
    grad = cost.gradient(u, prev)
    h = 1e-6
    fd = np.zeros_like(u)
    for i in range(u.shape[0]):
        for j in range(2):
            up, um = u.copy(), u.copy()
            up[i, j] += h
            um[i, j] -= h
            fd[i, j] = (cost.values(up, prev).sum() - cost.values(um, prev).sum()) / (2 * h)
    print(f"\ncontrol cost: max |grad − FD| {np.abs(grad - fd).max():.2e}, max |grad| "
          f"{np.abs(grad).max():.2f}")  # fmt: skip
    assert np.abs(grad).max() > 1
    np.testing.assert_allclose(grad, fd, atol=1e-7)


def test_control_cost_values():
    cost = ControlCost([-1.0, -0.4], [1.0, 0.4], 0.1, range_weight=2.0, change_weight=3.0)
    u = np.array([[0.0, 0.0], [0.05, 0.5], [1.3, 0.5]])
    # step 1: steering 0.1 over its range, change 0.5 above δ by 0.4; step 2: throttle
    # 0.3 over, change 1.25 above δ by 1.15, steering 0.1 over
    want = [0.0, 2 * 0.01 + 3 * 0.16, 2 * (0.09 + 0.01) + 3 * 1.15**2]
    np.testing.assert_allclose(cost.values(u), want, rtol=1e-12)
    np.testing.assert_allclose(cost.values(u, previous=[0.0, 0.3])[0], 3 * 0.2**2)
    inside = np.array([[0.1, 0.0], [0.15, 0.05]])
    assert np.all(cost.values(inside) == 0) and np.all(cost.gradient(inside) == 0)


def test_control_cost_enters_the_update_exactly(car_task):
    """One episodic update = −α (PGSD gradient + φᵀ (½ ∂c/∂u) / H), masked."""
    cost = ControlCost([0.0, -0.1], [0.45, 0.1], [0.001, 0.001], 10.0, 10.0)  # binding
    task = dataclasses.replace(car_task, control_cost=cost)
    est = SignedDerivative(CAR_SIGN_MATRIX, Q_CAR, R_CAR, H)
    mask, theta0, n, alpha = CarFeatures.mask(), task.features.pd_theta(), 60, 0.01
    rec = run_online(
        EpisodeGradient(est, step_size=alpha, episode_steps=n), task, theta0, n_steps=n, seed=5
    )
    traj = task.rollout(theta0, n, seed=np.random.default_rng(5))
    states, controls, phis = traj.states, traj.controls, features_along(task, traj)
    g = est(states, controls, np.zeros_like(states), phis, mask).gradient.reshape(12, 2)
    g_cc = phis.T @ (0.5 * cost.gradient(controls)) / H
    g_cc[~mask] = 0
    assert np.abs(g_cc).max() > 0.1 * np.abs(g).max()
    np.testing.assert_allclose(rec.thetas[1], theta0 - alpha * (g + g_cc), atol=1e-12)
    want = step_costs(states[:-1], controls, 0 * states[:-1], Q_CAR, R_CAR) + cost.values(controls)
    np.testing.assert_allclose(rec.costs[0], want.mean(), rtol=1e-12)


def test_online_control_cost_uses_the_control_before_the_window(car_task):
    """Every online update rebuilt by hand (H = 5, binding control cost): the change term of
    the window's first control u_{k+1−H} is measured from u_{k−H}, the control before it
    (none in the first window). Exact replay: round-off only. Using no previous control,
    or the window's own first one, changes θ by 3e-5 to 5e-4 from the second update on."""
    h, alpha, n = 5, 0.02, 12
    cost = ControlCost([0.0, -0.1], [0.45, 0.1], [0.001, 0.001], 10.0, 10.0)
    task = dataclasses.replace(car_task, horizon=h, control_cost=cost)
    est = SignedDerivative(CAR_SIGN_MATRIX, Q_CAR, R_CAR, h)
    mask = CarFeatures.mask()
    rec = run_online(RecedingHorizon(est, step_size=alpha), task, task.theta0, n_steps=n, seed=3)
    thetas = rec.history["step_thetas"]  # θ before every step and after the last
    np.testing.assert_array_equal(rec.thetas, thetas[[0, *range(h, n + 1)]])  # per update
    phis = task.features(task.dt * np.arange(n), rec.states[:-1])
    for k in range(h - 1, n):
        w, wu = slice(k + 1 - h, k + 2), slice(k + 1 - h, k + 1)
        prev = rec.controls[k - h] if k >= h else None
        g = est(rec.states[w], rec.controls[wu], np.zeros((h + 1, 6)), phis[wu], mask).gradient
        g = g.reshape(12, 2) + phis[wu].T @ (0.5 * cost.gradient(rec.controls[wu], prev)) / h
        want = np.where(mask, thetas[k] - alpha * g, 0.0)
        np.testing.assert_allclose(thetas[k + 1], want, rtol=0, atol=1e-14)


def replay_window(task, theta, s0, xi, t0):
    """The closed loop ``u = θᵀ φ(t, s)`` from (s0, t0) with the noise xi (L, 2), by hand."""
    s, out_s, out_u, out_p = s0.copy(), [s0], [], []
    for i in range(xi.shape[0]):
        t = t0 + i * task.dt
        p = task.features(t, s)
        u = theta.T @ p
        s = task.system.step(t, s, u, xi[i][None])
        out_s.append(s)
        out_u.append(u)
        out_p.append(p)
    return np.array(out_s), np.array(out_u), np.array(out_p)


def window_cost_gradient(task, theta, s0, xi, t0, eps=1e-6):
    """Central differences of the window's cost Σ_{t'>=1} e_{t'}ᵀ Q e_{t'} w.r.t. θ."""

    def window_cost(th):
        return np.sum(Q_CAR * replay_window(task, th, s0, xi, t0)[0][1:] ** 2)

    fd = np.zeros_like(theta)
    for i, j in np.ndindex(theta.shape):
        step = np.zeros_like(theta)
        step[i, j] = eps
        fd[i, j] = (window_cost(theta + step) - window_cost(theta - step)) / (2 * eps)
    return fd


def true_gradient_theta(task):
    """PD plus small look-ahead and bias gains (all inside the mask)."""
    theta = task.features.pd_theta()
    theta[8, 0], theta[9, 1], theta[10, 1], theta[11, 0] = 0.1, 0.05, 0.05, 0.02
    return theta


def test_closed_loop_true_gradient_with_time_varying_feature_jacobian(car_task):
    """ModelGradient on one car window with the closed-loop Jacobians ``A_k + B_k θᵀ ∂φ/∂s``,
    ∂φ/∂s at each step's own time t_k = t0 + k dt (t0 = 3 s), = half the derivative of
    the window's cost Σ_{t'} e_{t'}ᵀ Q e_{t'} (R = 0) w.r.t. θ, /H, by central differences
    of a replay with the same noise. CarFeatures' ∂φ/∂s varies with t (the look-ahead
    rotation); with the t = 0 one throughout, the relative error is ≈ 1e-2, with the
    open-loop Jacobians ≈ 0.3. Measured here: ≈ 2e-10 (differencing error, h = 1e-6);
    asserted < 1e-7. (The loops' own use of these Jacobians: the next test.)"""
    h = 25
    task = dataclasses.replace(car_task, mask=None, control_cost=None, horizon=h)
    car, feat = task.system, task.features
    theta = true_gradient_theta(task)
    traj = task.rollout(theta, 200, seed=1)
    k0 = 150
    t0, xi, s0 = k0 * car.dt, traj.xi[k0 : k0 + h], traj.states[k0]
    s, u, p = replay_window(task, theta, s0, xi, t0)
    np.testing.assert_allclose(s, traj.states[k0 : k0 + h + 1], rtol=0, atol=1e-14)
    a, b = car.jacobians(s[:-1], u, xi, t0)
    est = ModelGradient(Q_CAR, R_CAR, h)

    def gradient(dphi):  # dphi (h, d, n): ∂φ/∂s of each step
        jac = multi_step_jacobians(a + b @ np.einsum("dm,tdn->tmn", theta, dphi), b, h)
        return est(s, u, np.zeros_like(s), p, jac).gradient.reshape(theta.shape)

    grad = gradient(feat.state_jacobian(t0 + car.dt * np.arange(h), s[:-1]))
    fd = window_cost_gradient(task, theta, s0, xi, t0)
    err = np.abs(2 * h * grad - fd).max() / np.abs(fd).max()
    # the two approximations the docstring quotes
    frozen = gradient(np.broadcast_to(feat.state_jacobian(0.0), (h, 12, 6)))
    err_frozen = np.abs(2 * h * frozen - fd).max() / np.abs(fd).max()
    open_loop = est(s, u, np.zeros_like(s), p, multi_step_jacobians(a, b, h)).gradient
    err_open = np.abs(2 * h * open_loop.reshape(theta.shape) - fd).max() / np.abs(fd).max()
    print(f"\nclosed-loop true gradient vs FD: {err:.1e}; ∂φ/∂s at t = 0: {err_frozen:.1e}; "
          f"open loop: {err_open:.1e}")  # fmt: skip
    assert err < 1e-7
    assert err_frozen > 1e-3 and err_open > 0.1  # the time-varying closed loop matters here


@pytest.mark.parametrize("loop", ["episodic", "online"])
def test_loops_use_the_closed_loop_true_gradient(car_task, loop):
    """The loops' ModelGradient update is the window's exact derivative: with α = 1 the first
    update of EpisodeGradient (one episode of H steps) and of RecedingHorizon (its first window,
    steps 0 .. H) is θ₀ − ∂(Σ_{t'} e_{t'}ᵀ Q e_{t'})/∂θ / (2H), by central differences of a
    replay of the same noise (drawn as ``task.rollout``'s). Start: a state along a PD run
    (off the reference), t = 0; the window spans 0.5 s of the time-varying ∂φ/∂s."""
    h = 25
    task = dataclasses.replace(car_task, mask=None, control_cost=None, horizon=h)
    theta = true_gradient_theta(task)
    s0 = task.rollout(theta, 151, seed=1).states[150]
    est = ModelGradient(Q_CAR, R_CAR, h)
    if loop == "episodic":
        rec = run_online(
            EpisodeGradient(est, step_size=1.0, episode_steps=h, s0=s0), task, theta, n_steps=h,
            seed=2,
        )  # fmt: skip
        step = rec.thetas[1] - rec.thetas[0]
    else:
        rec = run_online(RecedingHorizon(est, step_size=1.0, s0=s0), task, theta, n_steps=h, seed=2)
        thetas = rec.history["step_thetas"]  # θ before every step and after the last
        np.testing.assert_array_equal(rec.thetas, thetas[[0, h]])  # one update, at step H - 1
        np.testing.assert_array_equal(thetas[:h], np.broadcast_to(theta, (h, 12, 2)))
        step = thetas[h] - thetas[h - 1]
    xi = task.rollout(theta, h, seed=2, s0=s0).xi
    s, u, _ = replay_window(task, theta, s0, xi, 0.0)
    np.testing.assert_allclose(rec.states, s, rtol=0, atol=1e-14)  # the same episode
    np.testing.assert_allclose(rec.controls, u, rtol=0, atol=1e-14)
    fd = window_cost_gradient(task, theta, s0, xi, 0.0)
    assert np.abs(-2 * h * step - fd).max() < 1e-7 * np.abs(fd).max()


# == learning: masks, estimators ================================================================
@pytest.mark.parametrize("method", ["pgsd", "true", "true-open-loop"])
def test_masked_entries_stay_exactly_zero(car_task, method):
    cost = car_task.control_cost
    est = {
        "pgsd": SignedDerivative(CAR_SIGN_MATRIX, Q_CAR, R_CAR, H),
        "true": ModelGradient(Q_CAR, R_CAR, H),
        "true-open-loop": ModelGradient(Q_CAR, R_CAR, H, closed_loop=False),
    }[method]
    alpha = ALPHA_PGSD if method == "pgsd" else 2.0
    mask = CarFeatures.mask()
    theta0 = car_task.features.pd_theta()
    rec = run_online(RecedingHorizon(est, step_size=alpha), car_task, theta0, n_steps=120, seed=6)
    assert np.all(rec.history["step_thetas"][:, ~mask] == 0)  # at every step
    assert np.abs(rec.theta - theta0)[mask].max() > 1e-4  # and the free ones moved
    step_costs, step_tracking = rec.history["step_costs"], rec.history["step_tracking"]
    np.testing.assert_array_equal(rec.costs, step_costs[H - 1 :])  # per update
    np.testing.assert_array_equal(rec.tracking, step_tracking[H - 1 :])
    np.testing.assert_allclose(step_costs - step_tracking, cost.values(rec.controls), atol=1e-15)


def test_sign_matrix_agrees_with_the_dominant_signs_on_a_pd_run(car_task):
    """S = CAR_SIGN_MATRIX is the sign matrix of the dominant Jacobian entries for h < 10.

    One PD lap (445 steps, exact open-loop Jacobians). Over the full H = 25 the ė_ψ row
    is throttle-dominated on most (t, h) (a speed change changes the yaw rate of a
    turning car, persistently; a steering pulse's yaw-rate effect decays within
    ~0.1 s), with a sign that flips with the turn direction, so no fixed S can follow it;
    the benchmark reports the fractions. The rows that fail at long h (ė_lon, ė_ψ) have
    weight 0 in CAR_STATE_WEIGHTS, so they never enter PGSD's update Sᵀ Q e.
    """
    car, lap = car_task.system, car_task.lap_steps
    states, controls, xi = car_task.rollout(car_task.theta0, lap, seed=7)
    jac = multi_step_jacobians(*car.jacobians(states[:-1], controls, xi, 0.0), H)
    np.testing.assert_array_equal(dominant_sign_matrix(jac[:, :10]), CAR_SIGN_MATRIX)
    v = validate_sign_matrix(jac[:, :10], CAR_SIGN_MATRIX)
    print(f"\ncar S over h < 10: row fractions {v.row_fraction.round(3)}, ε {v.epsilon:.2f}")
    assert np.all(v.row_fraction[[1, 2, 4]] == 1.0)  # lateral / heading rows: always right
    assert v.sign_fraction > 0.9


# == the issue-5 target ==========================================================================
def test_pgsd_beats_pd_by_30_percent_within_three_laps(car_task):
    """PGSD lowers PD's tracking cost eᵀQe by ≥ 30% over lap 3, on each of 2 seeds.

    2 seeds x 3 laps (1335 steps) at the benchmark's tuned α (0.02), same noise for PD
    and PGSD (2 seeds keep it under ~5 s; the threshold is per seed, so more seeds
    would only repeat the check). 30% is the issue's threshold, not a fitted one: the
    benchmark's 10 evaluation seeds give lap-3 reductions of 66.2% (min) to 79.8%,
    median 70.1%, so a failure means a real regression, not noise.
    """
    lap = car_task.lap_steps
    n = 3 * lap
    est = SignedDerivative(CAR_SIGN_MATRIX, Q_CAR, R_CAR, H)
    theta0 = car_task.theta0  # the PD start; the task has the mask and the control cost
    for seed in (11, 12):
        states, controls, _ = car_task.rollout(theta0, n, seed=seed)
        pd = step_costs(states[:-1], controls, 0 * states[:-1], Q_CAR, R_CAR)[-lap:].mean()
        learner = RecedingHorizon(est, step_size=ALPHA_PGSD)
        rec = run_online(learner, car_task, theta0, n_steps=n, seed=seed)
        reduction = 1 - rec.history["step_tracking"][-lap:].mean() / pd  # per step, lap 3
        print(f"\nseed {seed}: PGSD lap-3 tracking cost {reduction:.1%} below PD")
        assert reduction >= 0.30


# == bad input ===================================================================================
def test_bad_inputs(car_task):
    car, feat, cost = car_task.system, car_task.features, car_task.control_cost
    with pytest.raises(TypeError, match="car must be an RCCar"):
        CarFeatures(None)
    with pytest.raises(ValueError, match="scales must be 6"):
        CarFeatures(car, scales=(1.0, 2.0))
    with pytest.raises(ValueError, match="lookahead must be finite and > 0"):
        CarFeatures(car, lookahead=0.0)
    with pytest.raises(ValueError, match=r"s must have shape \(6,\) or \(K, 6\), got shape \(5,\)"):
        feat(0.0, np.zeros(5))
    with pytest.raises(ValueError, match=r"t must be a float or have shape \(3,\)"):
        feat(np.zeros(2), np.zeros((3, 6)))
    with pytest.raises(ValueError, match="finite"):
        feat(0.0, np.full(6, np.nan))
    with pytest.raises(ValueError, match="t must be a float when s is omitted"):
        feat.state_jacobian(np.zeros(3))
    with pytest.raises(ValueError, match="lower and upper must have the same shape"):
        ControlCost([0.0], [1.0, 2.0], 0.1)
    with pytest.raises(ValueError, match="lower < upper"):
        ControlCost([1.0, 0.0], [0.0, 1.0], 0.1)
    with pytest.raises(ValueError, match="max_change must be > 0"):
        ControlCost([0.0], [1.0], 0.0)
    with pytest.raises(ValueError, match=r"change_weight must be a float or have shape \(2,\)"):
        ControlCost([0.0, 0.0], [1.0, 1.0], 0.1, change_weight=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"u must have shape \(T, 2\), got shape \(3,\)"):
        cost.values(np.zeros(3))
    with pytest.raises(ValueError, match=r"previous must have shape \(2,\)"):
        cost.gradient(np.zeros((3, 2)), previous=np.zeros(3))
    # the control cost is the task's now: checked when the task is built
    with pytest.raises(TypeError, match="control_cost must be a ControlCost"):
        dataclasses.replace(car_task, control_cost="no")
    with pytest.raises(ValueError, match="control_cost is for 1 controls, the system has 2"):
        dataclasses.replace(car_task, control_cost=ControlCost(0, 1, 0.1))
