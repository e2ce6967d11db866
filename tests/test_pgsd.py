"""PGSD (DESIGN.md §6): sign-matrix validation, signed vs true gradients, the arm, TV-LQR.

Measured on the default arm along its default reference (one 4 s lap, dt =
0.008 s, H = 5, S = each joint's angle and velocity rows to its own torque):
ε = max ‖E‖₂ ≈ 3.5, median ‖E‖₂ ≈ 1.38; S's entries have the Jacobian's sign
everywhere (fraction 1.0), but the row's largest entry is S's only ≈ 0.79 of the
time (1.0 on the q2, q̇2 rows, ≈ 0.58 on the q1, q̇1 rows). One lap of online PGSD on common
noise: tracking cost per step ≈ 13e-4 against the PD start's ≈ 23e-4; the
learned θ, frozen, ≈ 7e-4 against PD's ≈ 33e-4 on a fresh lap; TV-LQR ≈ 3.7e-4.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from _linear_systems import LinearSystem, SetpointFeatures
from scipy.linalg import solve_discrete_are

from fepg.gradients import (
    LikelihoodRatio,
    ModelGradient,
    SignedDerivative,
    check_sign_matrix,
    control_gradients,
    dominant_sign_matrix,
    policy_gradient,
    step_costs,
    validate_sign_matrix,
)
from fepg.sde.checks import boolean_mask
from fepg.systems import (
    Trajectory,
    closed_loop_rollout,
    multi_step_jacobians,
    riccati_gains,
    tracking_lqr,
)
from fepg.tasks import (
    ARM_SIGN_MATRIX,
    ARM_STATE_WEIGHTS,
    ArmFeatures,
    TrackingTask,
    arm_tracking,
)
from fepg.train import (
    EpisodeGradient,
    OnlineReinforce,
    RecedingHorizon,
    Reinforce,
    run_online,
)

S_ARM = ARM_SIGN_MATRIX
Q_ARM = ARM_STATE_WEIGHTS
R_ARM = np.zeros(2)
LAP = 500


@pytest.fixture(scope="module")
def arm_task():
    """The arm from PD plus the fitted feedforward (θ₀ = feat.pd_theta(ff of one lap))."""
    task = arm_tracking("pd+ff")
    assert task.lap_steps == LAP and task.horizon == 5
    np.testing.assert_array_equal(task.sign, S_ARM)
    np.testing.assert_array_equal(task.Q, np.diag(Q_ARM))
    np.testing.assert_array_equal(task.R, np.diag(R_ARM))
    return task


@pytest.fixture(scope="module")
def arm_pd_task():
    """The arm from pure PD (no feedforward): θ₀ = feat.pd_theta()."""
    task = arm_tracking()
    np.testing.assert_array_equal(task.theta0, task.features.pd_theta())
    return task


def lap_reference(task):
    """The reference states of one lap (LAP + 1, n) and the feedforward of its LAP steps."""
    return task.targets(LAP), task.feedforward(task.dt * np.arange(LAP))


def features_along(task, traj):
    """φ(t_k, s_k) (N, d) of a rollout of N steps from t = 0."""
    n_steps = traj.controls.shape[0]
    return task.features(task.dt * np.arange(n_steps), traj.states[:-1])


def brute_control_gradients(states, controls, targets, sens, Q, R, H):
    """The formula of Algorithm 1 as a double loop."""
    n_steps = controls.shape[0]
    out = controls @ R.T
    for t in range(n_steps):
        for tp in range(t + 1, min(t + H, n_steps) + 1):
            m = sens if sens.ndim == 2 else sens[t, tp - t - 1]
            out[t] += m.T @ Q @ (states[tp] - targets[tp])
    return out


# == sign-matrix validation ==================================================================
def test_validation_recovers_known_D_and_epsilon():
    rng = np.random.default_rng(0)
    n_steps, h, n, m = 40, 5, 4, 2
    sign = np.array([[1, 0], [0, -1], [-1, 0], [0, 1.0]])
    d = np.array([0.3, 2.0, 0.01, 5.0])
    err = 0.1 * rng.normal(size=(n_steps, h, n, m))
    # make each row's error orthogonal to S_i on average, so the LS scale is exactly d
    proj = np.einsum("thij,ij->thi", err, sign).mean((0, 1))
    err -= proj[None, None, :, None] * sign
    jac = d[:, None] * (sign + err)
    v = validate_sign_matrix(jac, sign)
    # exact by construction (no noise, no fit error): only round-off, ~1e-15, remains
    np.testing.assert_allclose(v.scale, d, rtol=1e-12)
    np.testing.assert_allclose(v.error, err, atol=1e-12)
    want = np.linalg.norm(err, ord=2, axis=(-2, -1))
    assert v.epsilon == pytest.approx(want.max(), rel=1e-12)
    assert v.median == pytest.approx(np.median(want), rel=1e-12)
    assert v.sign_fraction == 1.0  # |E| << 1: S's entry stays dominant
    assert v.support_sign_fraction == 1.0
    np.testing.assert_array_equal(v.support_row_fraction, np.ones(n))
    np.testing.assert_array_equal(dominant_sign_matrix(jac), sign)
    # NaN entries (beyond the end of a trajectory) are ignored
    jac_nan = jac.copy()
    jac_nan[-1, 1:] = np.nan
    v2 = validate_sign_matrix(jac_nan, sign)
    assert np.isnan(v2.norms[-1, 1:]).all() and np.isfinite(v2.epsilon)
    # per-horizon scales: exact when the scale depends on h
    growth = np.arange(1, h + 1)[None, :, None, None]
    vh = validate_sign_matrix(jac * growth, sign, per_horizon=True)
    assert vh.scale.shape == (h, n)
    np.testing.assert_allclose(vh.scale, d * growth[0, :, :, 0], rtol=0.05)
    assert vh.epsilon < 1.5 * v.epsilon < validate_sign_matrix(jac * growth, sign).epsilon


def test_wrong_sign_is_reported():
    jac = np.tile(np.array([[-2.0, 0.1], [0.0, 1.0]]), (10, 3, 1, 1))
    v = validate_sign_matrix(jac, np.eye(2))
    assert v.row_fraction[0] == 0.0 and v.row_fraction[1] == 1.0
    np.testing.assert_array_equal(v.support_row_fraction, [0.0, 1.0])
    assert v.support_sign_fraction == 0.5
    assert v.scale[0] == pytest.approx(1e-12)  # clipped: the fitted d_0 is negative
    assert v.epsilon > 1e6


def test_support_sign_counts_S_entries_even_when_another_control_dominates():
    """Row 0: J = (1, 3): S's entry (+1, col 0) has the right sign but is not dominant;
    row 1: J = (0.5, −0.2) against S = (0, +1): col 1 has the wrong sign. Half of the
    rows hold S's sign on S's entry; the dominant-entry count is 0 of 2 rows."""
    jac = np.tile(np.array([[1.0, 3.0], [0.5, -0.2]]), (4, 2, 1, 1))
    v = validate_sign_matrix(jac, np.eye(2))
    np.testing.assert_array_equal(v.support_row_fraction, [1.0, 0.0])
    np.testing.assert_array_equal(v.row_fraction, [0.0, 0.0])
    assert v.support_sign_fraction == 0.5 and v.sign_fraction == 0.0


def test_arm_sign_matrix_along_the_reference(arm_task):
    """ε and the dominant-sign fraction of S_ARM on the arm's exact Jacobians.

    Each joint's velocity row is dominated by its own torque for q̇2 (M⁻¹ row 2:
    (−M12, M11), M11 > |M12|) but for q̇1 the entries M22 and −M12 of M⁻¹'s first
    row are nearly equal on this path (q2 in [1.29, 2.32] rad), so the q1, q̇1
    rows are a near tie: S_ARM gets them right about 58 % of the time. The
    majority-vote sign matrix is still S_ARM.
    """
    ref, ff = lap_reference(arm_task)
    a, b = arm_task.system.jacobians(ref[:-1], ff)
    jac = multi_step_jacobians(a, b, 5)
    v = validate_sign_matrix(jac, S_ARM)
    vh = validate_sign_matrix(jac, S_ARM, per_horizon=True)
    print(
        f"\narm, H = 5: eps = {v.epsilon:.3f}, median |E| = {v.median:.3f}, "
        f"sign fraction = {v.sign_fraction:.3f}, per row = {np.round(v.row_fraction, 3)}, "
        f"D = {v.scale}; per-horizon D: eps = {vh.epsilon:.3f}, median = {vh.median:.3f}"
    )
    np.testing.assert_array_equal(dominant_sign_matrix(jac), S_ARM)
    # S's own entries always have the Jacobian's sign (issue 5: >= 99%): each torque
    # speeds up its own joint, (M⁻¹)_ii > 0 for a positive definite M
    assert v.support_sign_fraction >= 0.99
    assert v.sign_fraction > 0.75
    assert np.all(v.row_fraction[[1, 3]] == 1.0)
    assert np.all(v.row_fraction[[0, 2]] > 0.5)
    assert np.all(v.scale > 1e-6)  # every fitted D entry is positive: the signs are right
    assert vh.epsilon < v.epsilon


# == gradients ============================================================================
def random_window(rng, n_steps=12, n=4, m=2, d=3):
    states = rng.normal(size=(n_steps + 1, n))
    controls = rng.normal(size=(n_steps, m))
    targets = rng.normal(size=(n_steps + 1, n))
    feats = rng.normal(size=(n_steps, d))
    return states, controls, targets, feats


@pytest.mark.parametrize("horizon", [1, 3, 5, 20])
def test_control_gradients_match_the_formula(horizon):
    rng = np.random.default_rng(1)
    states, controls, targets, _ = random_window(rng)
    q = np.diag(rng.uniform(0.5, 2, 4))
    r = np.diag(rng.uniform(0.1, 1, 2))
    jac = rng.normal(size=(12, max(horizon, 1), 4, 2))
    for sens in (S_ARM, jac):
        got = control_gradients(states, controls, targets, sens, q, r, horizon)
        want = brute_control_gradients(states, controls, targets, sens, q, r, horizon)
        # the same sums in another order: agreement to round-off (entries are O(1))
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    # Jacobians all equal to S reproduce PGSD exactly, up to the round-off of summing in
    # another order, which is that of the terms' size (a few ulps of max |entry|), not of
    # each entry's: an entry that cancels to near 0 came within 0.11 of rtol 1e-12 alone
    tiled = np.broadcast_to(S_ARM, (12, horizon, 4, 2))
    pgsd = control_gradients(states, controls, targets, S_ARM, q, r, horizon)
    np.testing.assert_allclose(
        control_gradients(states, controls, targets, tiled, q, r, horizon),
        pgsd,
        rtol=1e-12,
        atol=1e-12 * np.abs(pgsd).max(),
    )


def test_true_gradient_is_the_derivative_of_the_cost(arm_task):
    """With exact open-loop Jacobians and H >= T the formula is ∂(Σ_{t'>=1} C_{t'})/∂u_t."""
    arm = arm_task.system
    n_steps = 8
    rng = np.random.default_rng(2)
    s0 = arm_task.s0
    u = arm_task.feedforward(arm.dt * np.arange(n_steps)) + rng.normal(0, 2, (n_steps, 2))
    xi = rng.normal(size=(n_steps, 2))
    q, r = np.diag(Q_ARM), np.diag([1e-3, 2e-3])
    targets = arm_task.targets(n_steps)

    def cost(controls):
        x = arm.rollout(s0, controls, xi)
        e = x[1:] - targets[1:]
        return np.einsum("ti,ij,tj->", e, q, e) + np.einsum("ti,ij,tj->", controls, r, controls)

    x = arm.rollout(s0, u, xi)
    a, b = arm.jacobians(x[:-1], u, xi)
    jac = multi_step_jacobians(a, b, n_steps)
    got = 2 * control_gradients(x, u, targets, jac, q, r, n_steps)  # C is quadratic: factor 2
    fd = np.zeros_like(u)
    eps = 1e-5
    for t in range(n_steps):
        for j in range(2):
            du = np.zeros_like(u)
            du[t, j] = eps
            fd[t, j] = (cost(u + du) - cost(u - du)) / (2 * eps)
    np.testing.assert_allclose(got, fd, rtol=1e-5, atol=1e-9)


def test_estimators_and_policy_gradient():
    rng = np.random.default_rng(3)
    states, controls, targets, feats = random_window(rng, n_steps=5)
    q, r = np.eye(4), 0.1 * np.eye(2)
    g = control_gradients(states, controls, targets, S_ARM, q, r, 5)
    want = sum(np.outer(feats[t], g[t]) for t in range(5)) / 5
    np.testing.assert_allclose(policy_gradient(feats, g, 5), want, rtol=1e-12)
    est = SignedDerivative(S_ARM, q, r, 5)(states, controls, targets, feats)
    np.testing.assert_allclose(est.gradient, want.ravel(), rtol=1e-12)
    np.testing.assert_allclose(est.per_sample.sum(0), est.gradient, rtol=1e-12)
    assert est.value == pytest.approx(step_costs(states[:-1], controls, targets[:-1], q, r).sum())
    tiled = np.broadcast_to(S_ARM, (5, 5, 4, 2))
    model = ModelGradient(q, r, 5)(states, controls, targets, feats, tiled)
    np.testing.assert_allclose(model.gradient, est.gradient, rtol=1e-12)


def test_signed_and_true_gradients_agree_on_a_DS_system():
    """Jacobians exactly D S: PGSD is the true gradient of the cost with Q D⁻¹ for Q.

    (``Sᵀ Q e = Jᵀ D⁻¹ Q e``: the true gradient equals PGSD run with ``D Q``.)
    """
    d = np.array([0.5, 2.0])
    sign = np.array([[0.0, 1.0], [-1.0, 0.0]])
    system = LinearSystem(0.2 * d[:, None] * sign, noise=0.05 * np.sqrt(0.1))  # σ √dt
    feat = SetpointFeatures([1.0, -0.5])
    q, r = np.diag([1.0, 2.0]), 0.01 * np.eye(2)
    h, n_steps, z = 4, 30, np.zeros(2)
    theta0 = np.zeros((3, 2))
    task = TrackingTask(
        name="linear", system=system, features=feat, sign=sign, Q=q, R=r, horizon=h,
        theta0=theta0, lap_steps=n_steps,
    )  # fmt: skip
    traj = task.rollout(theta0, n_steps, seed=0, s0=z)
    states, controls, phis = traj.states, traj.controls, features_along(task, traj)
    targets = task.targets(n_steps)
    jac = np.broadcast_to(0.2 * d[:, None] * sign, (n_steps, h, 2, 2))
    g_sd = SignedDerivative(sign, q, r, h)(states, controls, targets, phis).gradient
    g_true = ModelGradient(q, r, h)(states, controls, targets, phis, jac).gradient
    g_dq = SignedDerivative(sign, 0.2 * np.diag(d) @ q, r, h)(states, controls, targets, phis)
    np.testing.assert_allclose(g_true, g_dq.gradient, rtol=1e-12, atol=1e-14)
    cos = g_sd @ g_true / (np.linalg.norm(g_sd) * np.linalg.norm(g_true))
    assert cos > 0.5, cos
    base_states, base_controls, _ = task.rollout(theta0, 200, seed=1, s0=z)
    base = step_costs(base_states[:-1], base_controls, targets[:1], q, r).mean()
    for est in (SignedDerivative(sign, q, r, h), ModelGradient(q, r, h, closed_loop=False)):
        rec = run_online(
            EpisodeGradient(est, step_size=0.01, episode_steps=n_steps, s0=z), task, theta0,
            n_steps=15 * n_steps, seed=1,
        )  # fmt: skip
        assert rec.costs[-1] < 0.3 * rec.costs[0], (type(est).__name__, rec.costs)
        online = run_online(
            RecedingHorizon(est, step_size=0.03, s0=z), task, theta0, n_steps=200, seed=1
        )
        step = online.history["step_costs"]  # (200,), a cost per step
        assert step.shape == (200,) and np.array_equal(online.costs, step[h - 1 :])
        assert step.mean() < 0.3 * base
        assert step[-50:].mean() < 0.01 * base


# == the arm: online PGSD vs PD vs TV-LQR =====================================================
def test_online_pgsd_beats_pd_and_lqr_beats_both(arm_task):
    arm, theta_pd = arm_task.system, arm_task.theta0
    assert theta_pd.shape == (7, 2) and np.abs(theta_pd).max() < 10  # 14 parameters, O(1)
    ref, ff = lap_reference(arm_task)
    targets = ref[:-1]

    def tracking(states, controls):
        return step_costs(states[:-1], controls, targets, Q_ARM, R_ARM).mean()

    seed, fresh = 1, 101
    pd_online = tracking(*arm_task.rollout(theta_pd, LAP, seed=seed)[:2])
    est = SignedDerivative(S_ARM, Q_ARM, R_ARM, 5)
    rec = run_online(
        RecedingHorizon(est, step_size=0.2), arm_task, theta_pd, n_steps=LAP, seed=seed
    )
    pgsd_online = rec.history["step_tracking"].mean()  # per step, the whole lap
    pd_fresh = tracking(*arm_task.rollout(theta_pd, LAP, seed=fresh)[:2])
    pgsd_fresh = tracking(*arm_task.rollout(rec.theta, LAP, seed=fresh)[:2])
    lqr = tracking_lqr(arm, ref, ff, Q_ARM, np.full(2, 1e-6))
    lqr_fresh = tracking(*closed_loop_rollout(arm, lqr, ref[0], LAP, seed=fresh)[:2])
    lqr_same = tracking(*closed_loop_rollout(arm, lqr, ref[0], LAP, seed=seed)[:2])
    print(
        f"\ntracking cost per step (x1e-4), one lap: online PD {pd_online * 1e4:.2f}, "
        f"online PGSD {pgsd_online * 1e4:.2f}, LQR {lqr_same * 1e4:.2f}; fresh noise: "
        f"PD {pd_fresh * 1e4:.2f}, learned θ {pgsd_fresh * 1e4:.2f}, LQR {lqr_fresh * 1e4:.2f}"
    )
    assert pgsd_online < 0.75 * pd_online
    assert pgsd_fresh < 0.5 * pd_fresh
    assert lqr_same < pd_online and lqr_fresh < pd_fresh
    assert lqr_fresh < pgsd_fresh  # the model-based lower bound


@pytest.mark.parametrize("seed", [0, 1])
def test_issue_targets_on_one_lap_from_pure_pd(arm_pd_task, seed):
    """Issue 5's arm targets on a cheaper configuration: 1 lap (500 steps) instead of 4.

    From the paper's initial controller, pure PD (no feedforward), with the step sizes
    the benchmark tuned (``benchmarks/bench_pgsd_arm.py``: PGSD α = 0.4, true-gradient
    α = 400, REINFORCE with resets α = 0.16, σ = 0.2, K = 8 x 50 steps; without resets
    α = 0.02, σ = 0.2). The thresholds are the issue's; measured over seeds 0-5 on this
    configuration: reduction vs PD 97.2-97.9% over steps [0, 250), 99.0-99.3% over
    [250, 500), frozen θ on a fresh lap 98.9-99.4%; PGSD / true-gradient 0.43-0.64;
    PGSD / TV-LQR 1.13-1.60; REINFORCE / PGSD 15.6-61.8 with resets, 96-176 without.
    One run per method and seed, common noise: the margins are many times the
    seed-to-seed spread, so two seeds suffice.
    """
    task = arm_pd_task
    arm, th0 = task.system, task.theta0
    ref, ff = lap_reference(task)
    targets = ref[:-1]

    def cost(states, controls):
        return step_costs(states[:-1], controls, targets, Q_ARM, R_ARM)

    pd = cost(*task.rollout(th0, LAP, seed=seed)[:2])
    pgsd = run_online(
        RecedingHorizon(SignedDerivative(S_ARM, Q_ARM, R_ARM, 5), step_size=0.4), task, th0,
        n_steps=LAP, seed=seed,
    )  # fmt: skip
    true_pg = run_online(
        RecedingHorizon(ModelGradient(Q_ARM, R_ARM, 5), step_size=400.0), task, th0,
        n_steps=LAP, seed=seed,
    )  # fmt: skip
    resets = run_online(
        Reinforce(LikelihoodRatio(), step_size=0.16, exploration=0.2, n_rollouts=8,
                  episode_steps=50, resets=True),
        task, th0, n_steps=(LAP // 50) * (8 + 1) * 50, seed=seed,
    )  # fmt: skip
    no_resets = run_online(
        OnlineReinforce(LikelihoodRatio(), step_size=0.02, exploration=0.2, n_rollouts=8,
                        episode_steps=50),
        task, th0, n_steps=LAP, seed=seed,
    )  # fmt: skip
    lqr = tracking_lqr(arm, ref, ff, Q_ARM, np.full(2, 1e-6))
    lqr_cost = cost(*closed_loop_rollout(arm, lqr, ref[0], LAP, seed=seed)[:2])
    fresh = 100 + seed
    pd_fresh = cost(*task.rollout(th0, LAP, seed=fresh)[:2]).mean()
    frozen = cost(*task.rollout(pgsd.theta, LAP, seed=fresh)[:2]).mean()
    step = pgsd.history["step_costs"]  # (LAP,), a cost per step
    assert np.array_equal(pgsd.costs, step[4:])  # per update: from step H - 1 = 4 on
    final = step[250:].mean()
    assert 1 - step[:250].mean() / pd[:250].mean() >= 0.5
    assert 1 - final / pd[250:].mean() >= 0.9
    assert 1 - frozen / pd_fresh >= 0.85
    assert final <= 1.5 * true_pg.history["step_costs"][250:].mean()
    assert final <= 10 * lqr_cost[250:].mean()
    nominal = resets.history["step_costs"]  # with resets: per step of the nominal trajectory
    assert nominal.shape == (LAP,) and resets.costs.shape == (LAP // 50,)
    # per update: the nominal rollout's mean step cost
    assert np.array_equal(resets.costs, nominal.reshape(-1, 50).mean(1))
    assert nominal[250:].mean() >= 1.5 * final  # the nominal rollout of steps 250-499
    assert no_resets.history["step_costs"][250:].mean() >= 10 * final


def test_episodic_pgsd_on_the_arm(arm_task):
    """8 episodes of one lap, one update each; the learned θ roughly halves PD's cost."""
    theta_pd = arm_task.theta0
    est = SignedDerivative(S_ARM, Q_ARM, R_ARM, 5)
    rec = run_online(
        EpisodeGradient(est, step_size=0.01, episode_steps=LAP), arm_task, theta_pd,
        n_steps=8 * LAP, seed=3,
    )  # fmt: skip
    assert rec.costs.shape == (8,) and rec.thetas.shape == (9, 7, 2)

    def fresh(theta):
        states, controls, _ = arm_task.rollout(theta, LAP, seed=203)
        return step_costs(states[:-1], controls, arm_task.targets(LAP)[:-1], Q_ARM, R_ARM).mean()

    pd, learned = fresh(theta_pd), fresh(rec.theta)
    print(f"\nepisodic PGSD, fresh noise (x1e-4): PD {pd * 1e4:.2f}, learned θ {learned * 1e4:.2f}")
    assert learned < 0.7 * pd


def test_online_true_gradient_on_the_arm(arm_task):
    theta_pd = arm_task.theta0
    n_steps = 250
    pd_states, pd_controls, _ = arm_task.rollout(theta_pd, n_steps, seed=4)
    pd = step_costs(
        pd_states[:-1], pd_controls, arm_task.targets(n_steps)[:-1], Q_ARM, R_ARM
    ).mean()
    est = ModelGradient(Q_ARM, R_ARM, 5)
    rec = run_online(
        RecedingHorizon(est, step_size=300.0), arm_task, theta_pd, n_steps=n_steps, seed=4
    )
    assert rec.history["step_tracking"].mean() < 0.8 * pd  # per step, all 250


def test_masks_keep_entries_at_zero(arm_task):
    theta_pd = arm_task.theta0
    mask = np.ones((7, 2), bool)
    mask[[0, 1, 2, 3], [1, 0, 1, 0]] = False  # no cross-joint gains
    mask[6] = False  # no bias
    task = dataclasses.replace(arm_task, mask=mask)
    est = SignedDerivative(S_ARM, Q_ARM, R_ARM, 5)
    rec = run_online(RecedingHorizon(est, step_size=0.2), task, theta_pd, n_steps=60, seed=0)
    steps = rec.history["step_thetas"]  # θ before every step and after the last
    assert steps.shape == (61, 7, 2) and np.array_equal(rec.thetas, steps[[0, *range(5, 61)]])
    assert np.all(steps[:, ~mask] == 0.0)
    assert np.any(steps[-1][mask] != steps[0][mask])
    g = policy_gradient(np.ones((3, 7)), np.ones((3, 2)), 5, mask)
    assert np.all(g[~mask] == 0.0) and np.all(g[mask] == 0.6)
    masked = task.check_theta(np.ones((7, 2)))
    assert np.all(masked[~mask] == 0.0) and np.all(masked[mask] == 1.0)
    assert np.all(task.theta0[~mask] == 0.0)  # the task's start is masked too


# == the task's policy and rollouts =============================================================
def linear_task(**kwargs):
    """A cheap 2-state task: s_{k+1} = s_k + B u_k + 0.1 ξ_k, φ = (s* − s, 1)."""
    system = LinearSystem(np.array([[0.5, 0.1], [0.0, 0.4]]), noise=0.1)
    options = dict(
        name="linear", system=system, features=SetpointFeatures([1.0, -0.5]),
        sign=np.eye(2), Q=np.ones(2), R=np.zeros(2), horizon=3,
        theta0=np.vstack([np.eye(2), np.zeros((1, 2))]), lap_steps=20,
    )  # fmt: skip
    options.update(kwargs)
    return TrackingTask(**options)


def test_check_theta_masks_entries_and_checks_the_shape():
    mask = np.array([[True, False], [False, True], [True, True]])
    task = linear_task(mask=mask, theta0=np.full((3, 2), 2.0))
    np.testing.assert_array_equal(task.theta0, np.where(mask, 2.0, 0.0))  # θ₀ masked
    theta = np.arange(6.0).reshape(3, 2) + 1
    got = task.check_theta(theta)
    np.testing.assert_array_equal(got, np.where(mask, theta, 0.0))
    assert got is not theta and np.all(theta != 0)  # a copy: the argument is untouched
    unmasked = dataclasses.replace(task, mask=None)
    np.testing.assert_array_equal(unmasked.check_theta(theta), theta)
    # a masked entry of θ changes nothing the task does
    traj = task.rollout(theta, 5, seed=0)
    np.testing.assert_array_equal(traj.states, task.rollout(got, 5, seed=0).states)
    with pytest.raises(ValueError, match=r"theta must have shape \(3, 2\), got shape \(2, 2\)"):
        task.check_theta(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="theta"):
        task.check_theta(np.full((3, 2), np.nan))
    with pytest.raises(ValueError, match="boolean"):
        linear_task(mask=np.ones((3, 2)))
    with pytest.raises(ValueError, match=r"mask must have the shape of theta \(3, 2\)"):
        boolean_mask(np.ones((2, 2), bool), (3, 2))
    assert boolean_mask(None, (3, 2)) is None


def test_rollout_draws_xi_then_exploration_and_matches_the_policy():
    """Per step: ξ_k ~ N(0, I) (n_noise), then ε_k (m); u_k = θᵀ φ(t_k, s_k) + σ ε_k."""
    task = linear_task()
    theta, n_steps, sigma = task.theta0 + 0.1, 6, 0.3
    traj = task.rollout(theta, n_steps, seed=4, exploration=sigma)
    assert isinstance(traj, Trajectory) and traj._fields == ("states", "controls", "xi")
    assert traj.states.shape == (7, 2) and traj.controls.shape == (6, 2) and traj.xi.shape == (6, 2)
    rng = np.random.default_rng(4)
    s = task.s0
    np.testing.assert_array_equal(traj.states[0], s)
    for k in range(n_steps):
        xi, eps = rng.standard_normal(2), rng.standard_normal(2)
        u = theta.T @ task.features(k * task.dt, s) + sigma * eps
        s = task.system.step(k * task.dt, s, u, xi)
        np.testing.assert_array_equal(traj.xi[k], xi)
        np.testing.assert_allclose(traj.controls[k], u, rtol=1e-15, atol=1e-15)
        np.testing.assert_allclose(traj.states[k + 1], s, rtol=1e-15, atol=1e-15)


def test_batch_rollout_with_common_noise_equals_single_rollouts():
    """s0 (K, n), common_noise: every path gets the one ξ_k of a single rollout of that seed
    (nothing else is drawn: no exploration), so path i is the single rollout from s0[i]."""
    task = linear_task()
    rng = np.random.default_rng(5)
    starts = rng.normal(size=(3, 2))
    thetas = task.theta0 + 0.2 * rng.normal(size=(3, 3, 2))
    batch = closed_loop_rollout(
        task.system, task.policy(thetas), starts, 8, seed=9, t0=0.5, common_noise=True
    )
    assert batch.states.shape == (3, 9, 2) and batch.controls.shape == (3, 8, 2)
    assert batch.xi.shape == (3, 8, 2)
    for i in range(3):
        single = closed_loop_rollout(
            task.system, task.policy(thetas[i]), starts[i], 8, seed=9, t0=0.5
        )
        np.testing.assert_array_equal(batch.xi[i], single.xi)
        np.testing.assert_allclose(batch.states[i], single.states, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(batch.controls[i], single.controls, rtol=1e-14, atol=1e-14)
        # the task's rollout is the same single path
        via_task = task.rollout(thetas[i], 8, seed=9, s0=starts[i], t0=0.5)
        np.testing.assert_array_equal(via_task.states, single.states)
    # without common noise the K paths get K different ξ_k
    own = closed_loop_rollout(task.system, task.policy(thetas), starts, 8, seed=9)
    assert not np.allclose(own.xi[0], own.xi[1])


def test_closed_loop_rollout_errors_name_the_step_and_the_policy():
    system = LinearSystem(np.eye(1), a=[[1e100]], noise=0.0)
    with np.errstate(over="ignore", invalid="ignore"):
        # s_k = 1e100^k: finite up to s_3 = 1e300, inf at s_4 (after step 3, t = 0.3)
        with pytest.raises(FloatingPointError, match=r"NaN or inf at step 3 \(t = 0\.3\)"):
            closed_loop_rollout(system, lambda t, s: np.zeros(1), np.ones(1), 10, seed=0)
    with pytest.raises(ValueError, match=r"policy must return shape \(1,\), got shape \(2,\)"):
        closed_loop_rollout(system, lambda t, s: np.zeros(2), np.ones(1), 3, seed=0)
    with pytest.raises(ValueError, match=r"policy must return shape \(4, 1\)"):
        closed_loop_rollout(system, lambda t, s: np.zeros(1), np.ones((4, 1)), 3, seed=0)


# == TV-LQR ====================================================================================
def test_riccati_converges_to_the_dare():
    rng = np.random.default_rng(5)
    a = np.eye(3) + 0.1 * rng.normal(size=(3, 3))
    b = rng.normal(size=(3, 2))
    q, r = np.diag([1.0, 2.0, 3.0]), np.diag([0.5, 1.0])
    k, p = riccati_gains(np.tile(a, (400, 1, 1)), np.tile(b, (400, 1, 1)), q, r)
    p_inf = solve_discrete_are(a, b, q, r)
    np.testing.assert_allclose(p[0], p_inf, rtol=1e-8)
    k_inf = np.linalg.solve(r + b.T @ p_inf @ b, b.T @ p_inf @ a)
    np.testing.assert_allclose(k[0], k_inf, rtol=1e-8)


# == bad input ===================================================================================
def test_bad_sign_matrices():
    with pytest.raises(ValueError, match="2-d"):
        check_sign_matrix(np.ones(4))
    with pytest.raises(ValueError, match="shape"):
        check_sign_matrix(S_ARM, 3, 2)
    with pytest.raises(ValueError, match="only -1, 0"):
        check_sign_matrix(2 * S_ARM)
    with pytest.raises(ValueError, match="exactly one non-zero"):
        check_sign_matrix(np.ones((4, 2)))
    with pytest.raises(ValueError, match="exactly one non-zero"):
        check_sign_matrix(np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"shape \(4, 2\)"):
        validate_sign_matrix(np.zeros((3, 2, 4, 2)), np.eye(2))
    with pytest.raises(ValueError, match=r"\(T, H, n, m\)"):
        validate_sign_matrix(np.zeros((3, 4, 2)), S_ARM)
    with pytest.raises(ValueError, match="horizon"):
        SignedDerivative(S_ARM, Q_ARM, R_ARM, 0)


def test_bad_gradient_inputs():
    rng = np.random.default_rng(6)
    states, controls, targets, feats = random_window(rng, n_steps=5)
    q, r = np.eye(4), np.eye(2)
    with pytest.raises(ValueError, match="controls must have shape"):
        control_gradients(states, controls[:-1], targets, S_ARM, q, r, 3)
    with pytest.raises(ValueError, match="targets must have the shape"):
        control_gradients(states, controls, targets[:-1], S_ARM, q, r, 3)
    with pytest.raises(ValueError, match="Q must have shape"):
        control_gradients(states, controls, targets, S_ARM, np.eye(3), r, 3)
    with pytest.raises(ValueError, match="sensitivity must be"):
        control_gradients(states, controls, targets, np.zeros((5, 3, 4)), q, r, 3)
    with pytest.raises(ValueError, match="horizon steps"):
        control_gradients(states, controls, targets, np.zeros((5, 2, 4, 2)), q, r, 3)
    with pytest.raises(ValueError, match="features must have shape"):
        SignedDerivative(S_ARM, q, r, 3)(states, controls, targets, feats[:-1])
    with pytest.raises(ValueError, match="features must have shape"):
        policy_gradient(feats[:, 0], np.zeros((5, 2)), 3)
    with pytest.raises(ValueError, match="boolean"):
        policy_gradient(feats, np.zeros((5, 2)), 3, mask=np.ones((3, 2)))
    with pytest.raises(ValueError, match="shape of theta"):
        policy_gradient(feats, np.zeros((5, 2)), 3, mask=np.ones((2, 2), bool))


def test_bad_loop_and_lqr_inputs(arm_task):
    arm, feat, theta_pd = arm_task.system, arm_task.features, arm_task.theta0
    ref = arm_task.targets(LAP)
    ff = arm_task.feedforward(arm.dt * np.arange(LAP + 1))  # one row too many
    est = SignedDerivative(S_ARM, Q_ARM, R_ARM, 5)
    with pytest.raises(ValueError, match=r"theta0 must have shape \(7, 2\), got shape \(6, 2\)"):
        run_online(RecedingHorizon(est, step_size=0.1), arm_task, theta_pd[:6], n_steps=10)
    with pytest.raises(ValueError, match="s0 must have shape"):
        run_online(
            RecedingHorizon(est, step_size=0.1, s0=np.zeros(3)), arm_task, theta_pd, n_steps=10
        )
    with pytest.raises(TypeError, match="SignedDerivative or ModelGradient"):
        RecedingHorizon(object(), step_size=0.1)
    with pytest.raises(TypeError, match="SignedDerivative or ModelGradient"):
        EpisodeGradient(object(), step_size=0.1, episode_steps=10)
    with pytest.raises(ValueError, match="step_size"):
        RecedingHorizon(est, step_size=-1.0)
    with pytest.raises(ValueError, match="s must have shape"):
        feat(0.0, np.zeros(3))
    with pytest.raises(ValueError, match="terms"):
        ArmFeatures(q=feat.q, qd=feat.qd, qdd=feat.qdd, dt=arm.dt, terms=("tan",))
    with pytest.raises(ValueError, match="feedforward must have shape"):
        feat.pd_theta(ff)
    with pytest.raises(ValueError, match="feedforward must have shape"):
        tracking_lqr(arm, ref, ff, Q_ARM, np.ones(2))
    with pytest.raises(ValueError, match="positive definite"):
        riccati_gains(np.zeros((2, 4, 4)), np.zeros((2, 4, 2)), Q_ARM, np.zeros(2))
    with pytest.raises(ValueError, match="B must have shape"):
        riccati_gains(np.zeros((2, 4, 4)), np.zeros((3, 4, 2)), Q_ARM, np.ones(2))
