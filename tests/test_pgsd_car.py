"""PGSD on the RC car (paper §IV-B, issue 5): features, masks, control costs, S, the target.

The full experiment (10 seeds, 4 laps, tuned step sizes, baselines) is
``benchmarks/bench_pgsd_car.py``; here the same set-up on a cheaper configuration.
"""

from __future__ import annotations

import numpy as np
import pytest

from fepg.gradients import (
    CAR_SIGN_MATRIX,
    CAR_STATE_WEIGHTS,
    CarFeatures,
    ControlCost,
    ModelGradient,
    SignedDerivative,
    dominant_sign_matrix,
    rollout_policy,
    run_episodic,
    run_online,
    step_costs,
    validate_sign_matrix,
)
from fepg.systems import RCCar, multi_step_jacobians

Q_CAR = CAR_STATE_WEIGHTS
R_CAR = np.zeros(2)
H = 25
ALPHA_PGSD = 0.02  # chosen by the benchmark's tuning (see benchmarks/results/bench_pgsd_car.txt)


@pytest.fixture(scope="module")
def car_setup():
    car = RCCar()
    feat = CarFeatures(car)
    lap = round(car.track.period / car.dt)
    return car, feat, ControlCost.for_car(car.params), lap


# == features ===================================================================================
def test_features_shapes_mask_and_16_free_parameters(car_setup):
    car, feat, _, _ = car_setup
    rng = np.random.default_rng(0)
    s = rng.normal(0, 0.1, (7, 6))
    t = rng.uniform(0, 20, 7)
    phi = feat(s, t)
    assert phi.shape == (7, feat.n_features) == (7, 12)
    assert len(feat.names) == 12
    np.testing.assert_allclose(np.stack([feat(s[i], t[i]) for i in range(7)]), phi, atol=1e-14)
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
    _, _, phis, _ = rollout_policy(car, feat, theta, 400, seed=0)
    rms = np.sqrt((phis**2).mean(0))
    print(f"\nfeature rms along a PD run: {dict(zip(feat.names, rms.round(3), strict=True))}")
    assert np.all(rms[:5] > 0.03) and np.all(rms < 1.0)


def test_pd_theta_is_feedforward_plus_pd(car_setup):
    car, feat, _, _ = car_setup
    rng = np.random.default_rng(1)
    s, t = rng.normal(0, 0.1, (5, 6)), rng.uniform(0, 9, 5)
    u = feat(s, t) @ feat.pd_theta()
    k = np.array(feat.pd_gains)
    ff = car.feedforward(t)
    want_thr = ff[:, 0] - k[0] * s[:, 0] - k[3] * s[:, 3]
    want_st = ff[:, 1] - k[1] * s[:, 1] - k[2] * s[:, 2] - k[4] * s[:, 4] - k[5] * s[:, 5]
    np.testing.assert_allclose(u, np.column_stack([want_thr, want_st]), atol=1e-12)


def test_ahead_features_are_the_pose_error_to_the_reference_later(car_setup):
    car, feat, _, _ = car_setup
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
    np.testing.assert_allclose(feat.ahead(e, t), want, atol=1e-12)


def test_state_jacobian_matches_finite_differences(car_setup):
    _, feat, _, _ = car_setup
    rng = np.random.default_rng(3)
    s, t = rng.normal(0, 0.1, (4, 6)), rng.uniform(0, 9, 4)
    jac = feat.state_jacobian(s, t)
    assert jac.shape == (4, 12, 6)
    h = 1e-6
    eye = np.eye(6)
    fd = np.stack([(feat(s + h * eye[j], t) - feat(s - h * eye[j], t)) / (2 * h) for j in range(6)])
    fd = np.moveaxis(fd, 0, -1)
    np.testing.assert_allclose(jac, fd, atol=1e-8)
    np.testing.assert_allclose(feat.state_jacobian(None, t[0]), jac[0], atol=1e-14)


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


def test_control_cost_enters_the_update_exactly(car_setup):
    """One episodic update = −α (PGSD gradient + φᵀ (½ ∂c/∂u) / H), masked."""
    car, feat, _, _ = car_setup
    cost = ControlCost([0.0, -0.1], [0.45, 0.1], [0.001, 0.001], 10.0, 10.0)  # binding
    est = SignedDerivative(CAR_SIGN_MATRIX, Q_CAR, R_CAR, H)
    mask, theta0, n, alpha = CarFeatures.mask(), feat.pd_theta(), 60, 0.01
    rec = run_episodic(
        car, feat, theta0, est, step_size=alpha, n_episodes=1, n_steps=n, seed=5,
        mask=mask, control_cost=cost,
    )  # fmt: skip
    states, controls, phis, _ = rollout_policy(car, feat, theta0, n, seed=np.random.default_rng(5))
    g = est(states, controls, np.zeros_like(states), phis, mask).gradient.reshape(12, 2)
    g_cc = phis.T @ (0.5 * cost.gradient(controls)) / H
    g_cc[~mask] = 0
    assert np.abs(g_cc).max() > 0.1 * np.abs(g).max()
    np.testing.assert_allclose(rec.thetas[1], theta0 - alpha * (g + g_cc), atol=1e-12)
    want = step_costs(states[:-1], controls, 0 * states[:-1], Q_CAR, R_CAR) + cost.values(controls)
    np.testing.assert_allclose(rec.costs[0], want.mean(), rtol=1e-12)


def test_online_control_cost_uses_the_control_before_the_window(car_setup):
    """Every online update rebuilt by hand (H = 5, binding control cost): the change term of
    the window's first control u_{k+1−H} is measured from u_{k−H}, the control before it
    (none in the first window). Exact replay: round-off only. Using no previous control,
    or the window's own first one, changes θ by 3e-5 to 5e-4 from the second update on."""
    car, feat, _, _ = car_setup
    h, alpha, n = 5, 0.02, 12
    cost = ControlCost([0.0, -0.1], [0.45, 0.1], [0.001, 0.001], 10.0, 10.0)
    est = SignedDerivative(CAR_SIGN_MATRIX, Q_CAR, R_CAR, h)
    mask = CarFeatures.mask()
    rec = run_online(
        car, feat, feat.pd_theta(), est, step_size=alpha, n_steps=n, seed=3, mask=mask,
        control_cost=cost,
    )  # fmt: skip
    phis = feat(rec.states[:-1], car.dt * np.arange(n))
    for k in range(h - 1, n):
        w, wu = slice(k + 1 - h, k + 2), slice(k + 1 - h, k + 1)
        prev = rec.controls[k - h] if k >= h else None
        g = est(rec.states[w], rec.controls[wu], np.zeros((h + 1, 6)), phis[wu], mask).gradient
        g = g.reshape(12, 2) + phis[wu].T @ (0.5 * cost.gradient(rec.controls[wu], prev)) / h
        want = np.where(mask, rec.thetas[k] - alpha * g, 0.0)
        np.testing.assert_allclose(rec.thetas[k + 1], want, rtol=0, atol=1e-14)


def test_closed_loop_true_gradient_with_time_varying_feature_jacobian(car_setup):
    """ModelGradient (closed loop) on one car window = half the derivative of the window's
    cost Σ_{t'} e_{t'}ᵀ Q e_{t'} (R = 0) w.r.t. θ, /H, by central differences of a replay
    with the same noise. CarFeatures' ∂φ/∂s varies with t (the look-ahead rotation); with
    the t = 0 one throughout, the relative error is ≈ 1e-2, with the open-loop Jacobians
    ≈ 0.3. Measured here: ≈ 2e-10 (differencing error, h = 1e-6); asserted < 1e-7."""
    from fepg.gradients._pgsd_loops import _window_gradient

    car, feat, _, _ = car_setup
    h = 25
    theta = feat.pd_theta()
    theta[8, 0], theta[9, 1], theta[10, 1], theta[11, 0] = 0.1, 0.05, 0.05, 0.02
    states, _, _, xis = rollout_policy(car, feat, theta, 200, seed=1)
    k0 = 150
    t0, xi, s0 = k0 * car.dt, xis[k0 : k0 + h], states[k0]

    def replay(th):
        s, out_s, out_u, out_p = s0.copy(), [s0], [], []
        for i in range(h):
            t = t0 + i * car.dt
            p = feat(s, t)
            u = th.T @ p
            s = car.step(s, u, xi[i][None], t)
            out_s.append(s)
            out_u.append(u)
            out_p.append(p)
        return np.array(out_s), np.array(out_u), np.array(out_p)

    def window_cost(th):
        return np.sum(Q_CAR * replay(th)[0][1:] ** 2)

    s, u, p = replay(theta)
    grad = _window_gradient(
        car, ModelGradient(Q_CAR, R_CAR, h), feat, theta, s, u, np.zeros_like(s), p, xi, t0, None
    ).reshape(theta.shape)
    fd = np.zeros_like(theta)
    for i, j in np.ndindex(theta.shape):
        step = np.zeros_like(theta)
        step[i, j] = 1e-6
        fd[i, j] = (window_cost(theta + step) - window_cost(theta - step)) / 2e-6
    assert np.abs(2 * h * grad - fd).max() < 1e-7 * np.abs(fd).max()


# == learning: masks, estimators ================================================================
@pytest.mark.parametrize("method", ["pgsd", "true", "true-open-loop"])
def test_masked_entries_stay_exactly_zero(car_setup, method):
    car, feat, cost, _ = car_setup
    est = {
        "pgsd": SignedDerivative(CAR_SIGN_MATRIX, Q_CAR, R_CAR, H),
        "true": ModelGradient(Q_CAR, R_CAR, H),
        "true-open-loop": ModelGradient(Q_CAR, R_CAR, H, closed_loop=False),
    }[method]
    alpha = ALPHA_PGSD if method == "pgsd" else 2.0
    mask = CarFeatures.mask()
    rec = run_online(
        car, feat, feat.pd_theta(), est, step_size=alpha, n_steps=120, seed=6, mask=mask,
        control_cost=cost,
    )  # fmt: skip
    assert np.all(rec.thetas[:, ~mask] == 0)
    assert np.abs(rec.theta - feat.pd_theta())[mask].max() > 1e-4  # and the free ones moved
    np.testing.assert_allclose(rec.costs - rec.tracking, cost.values(rec.controls), atol=1e-15)


def test_sign_matrix_agrees_with_the_dominant_signs_on_a_pd_run(car_setup):
    """S = CAR_SIGN_MATRIX is the sign matrix of the dominant Jacobian entries for h < 10.

    One PD lap (445 steps, exact open-loop Jacobians). Over the full H = 25 the ė_ψ row
    is throttle-dominated on most (t, h) (a speed change changes the yaw rate of a
    turning car, persistently; a steering pulse's yaw-rate effect decays within
    ~0.1 s), with a sign that flips with the turn direction, so no fixed S can follow it;
    the benchmark reports the fractions. The rows that fail at long h (ė_lon, ė_ψ) have
    weight 0 in CAR_STATE_WEIGHTS, so they never enter PGSD's update Sᵀ Q e.
    """
    car, feat, _, lap = car_setup
    states, controls, _, xi = rollout_policy(car, feat, feat.pd_theta(), lap, seed=7)
    jac = multi_step_jacobians(*car.jacobians(states[:-1], controls, xi, 0.0), H)
    np.testing.assert_array_equal(dominant_sign_matrix(jac[:, :10]), CAR_SIGN_MATRIX)
    v = validate_sign_matrix(jac[:, :10], CAR_SIGN_MATRIX)
    print(f"\ncar S over h < 10: row fractions {v.row_fraction.round(3)}, ε {v.epsilon:.2f}")
    assert np.all(v.row_fraction[[1, 2, 4]] == 1.0)  # lateral / heading rows: always right
    assert v.sign_fraction > 0.9


# == the issue-5 target ==========================================================================
def test_pgsd_beats_pd_by_30_percent_within_three_laps(car_setup):
    """PGSD lowers PD's tracking cost eᵀQe by ≥ 30% over lap 3, on each of 2 seeds.

    2 seeds x 3 laps (1335 steps) at the benchmark's tuned α (0.02), same noise for PD
    and PGSD (2 seeds keep it under ~5 s; the threshold is per seed, so more seeds
    would only repeat the check). 30% is the issue's threshold, not a fitted one: the
    benchmark's 10 evaluation seeds give lap-3 reductions of 66.2% (min) to 79.8%,
    median 70.1%, so a failure means a real regression, not noise.
    """
    car, feat, cost, lap = car_setup
    n = 3 * lap
    est = SignedDerivative(CAR_SIGN_MATRIX, Q_CAR, R_CAR, H)
    for seed in (11, 12):
        states, controls, _, _ = rollout_policy(car, feat, feat.pd_theta(), n, seed=seed)
        pd = step_costs(states[:-1], controls, 0 * states[:-1], Q_CAR, R_CAR)[-lap:].mean()
        rec = run_online(
            car, feat, feat.pd_theta(), est, step_size=ALPHA_PGSD, n_steps=n, seed=seed,
            mask=CarFeatures.mask(), control_cost=cost,
        )  # fmt: skip
        reduction = 1 - rec.tracking[-lap:].mean() / pd
        print(f"\nseed {seed}: PGSD lap-3 tracking cost {reduction:.1%} below PD")
        assert reduction >= 0.30


# == bad input ===================================================================================
def test_bad_inputs(car_setup):
    car, feat, cost, _ = car_setup
    with pytest.raises(TypeError, match="car must be an RCCar"):
        CarFeatures(None)
    with pytest.raises(ValueError, match="scales must be 6"):
        CarFeatures(car, scales=(1.0, 2.0))
    with pytest.raises(ValueError, match="lookahead must be finite and > 0"):
        CarFeatures(car, lookahead=0.0)
    with pytest.raises(ValueError, match=r"s must have shape \(6,\) or \(K, 6\), got shape \(5,\)"):
        feat(np.zeros(5), 0.0)
    with pytest.raises(ValueError, match=r"t must be a float or have shape \(3,\)"):
        feat(np.zeros((3, 6)), np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        feat(np.full(6, np.nan), 0.0)
    with pytest.raises(ValueError, match="t must be a float when s is omitted"):
        feat.state_jacobian(None, np.zeros(3))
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
    est = SignedDerivative(CAR_SIGN_MATRIX, Q_CAR, R_CAR, H)
    kw = dict(step_size=0.01, n_steps=5, mask=CarFeatures.mask())
    with pytest.raises(TypeError, match="control_cost must be a ControlCost"):
        run_online(car, feat, feat.pd_theta(), est, control_cost="no", **kw)
    with pytest.raises(ValueError, match="control_cost is for 1 controls, the system has 2"):
        run_online(car, feat, feat.pd_theta(), est, control_cost=ControlCost(0, 1, 0.1), **kw)
