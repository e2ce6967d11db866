"""Dynamic movement primitives as controlled SDEs (DESIGN.md §5, ``fepg.primitives``).

Every check compares against something derived independently of the code under
test: closed forms (critically damped spring, exponential phase, the radial
equation of the Hopf oscillator), exact symmetries (goal/temporal/amplitude
scaling), the independent reference implementation in ``_dmp_reference.py``
(numpy Euler loop, scipy DOP853) or sample statistics with stated standard errors.
Measured errors are printed (``pytest -s``). All randomness has fixed seeds.
"""

import functools

import numpy as np
import pytest
from _dmp_reference import (
    LimitCycleRef,
    PointRef,
    accurate,
    euler,
    gaussian_centres_widths,
    minimum_jerk,
    von_mises_centres_widths,
)

from fepg.primitives import ALPHA_ONE_PERCENT, LimitCycle, PointAttractor
from fepg.sde import simulate

ROUND_OFF = 1e-12  # relative; a few hundred to thousands of float operations per value


def random_theta(n, scale, seed):
    return np.random.default_rng(seed).normal(0.0, scale, n)


def point_ref(pa: PointAttractor, scale=None) -> PointRef:
    """Reference twin of ``pa``; scale a_d = g − y₀ unless given (scaling='goal')."""
    a = pa.goal - pa.start if scale is None else scale
    return PointRef(
        theta=pa.get_params().reshape(pa.n_dofs, pa.n_basis),
        tau=pa.tau,
        goal=pa.goal,
        scale=a,
        alpha=pa.alpha,
        alpha_z=pa.alpha_z,
        beta_z=pa.beta_z,
        overlap=pa.overlap,
    )


def cycle_ref(lc: LimitCycle) -> LimitCycleRef:
    return LimitCycleRef(
        theta=lc.get_params().reshape(lc.n_dofs, lc.n_basis),
        tau=lc.tau,
        goal=lc.goal,
        scale=np.full(lc.n_dofs, lc.amplitude),
        alpha=1.0,  # unused by the limit cycle
        alpha_z=lc.alpha_z,
        beta_z=lc.beta_z,
        overlap=lc.overlap,
        amplitude=lc.amplitude,
        mu=lc.mu,
    )


def radius(lc, paths):
    return np.hypot(paths.x[:, :, 1], paths.x[:, :, 2])


# =============================================================================
# 1. point attractor with θ = 0
# =============================================================================
def test_point_attractor_reaches_goal_without_overshoot():
    """θ = 0, α_z = 25, β_z = α_z/4: critically damped, y(t) − g = (y₀ − g)(1 + ωt)e^{−ωt}.

    Several (start, goal) pairs at once, as independent DOFs of one primitive (θ = 0,
    so the DOFs do not interact). ω = α_z/(2τ). At 3τ the exact error is
    (1 + 37.5)e^{−37.5}|y₀ − g| ≈ 2e-15, so |y(3τ) − g| < 1e-3 checks the integration,
    not the model. Euler with h = τ/500 keeps the discrete double root 1 − ωh in (0, 1),
    so no overshoot is allowed at all (slack 1e-12 for round-off). Heun (sri2)
    against the closed form: error O((ωh)²) ≈ 5e-5 · |g − y₀|, asserted < 5e-4.
    """
    tau = 0.7
    y0 = np.array([0.0, 2.0, -0.3, 5.0, 1.0])
    g = np.array([1.0, -1.0, -0.2, 5.5, -30.0])
    pa = PointAttractor(8, 5, tau=tau, goal=g, start=y0)
    assert pa.alpha_z == 25.0 and pa.beta_z == 25.0 / 4.0
    t = np.linspace(0.0, 3 * tau, 1501)
    y = pa.positions(pa.rollout(t))[0]
    err_end = np.abs(y[-1] - g).max()
    lo, hi = np.minimum(y0, g), np.maximum(y0, g)
    slack = 1e-12 * np.maximum(1.0, np.maximum(abs(y0), abs(g)))
    assert err_end < 1e-3
    assert np.all(y >= lo - slack) and np.all(y <= hi + slack), "overshoot"
    assert np.all(np.sign(g - y0) * np.diff(y, axis=0) >= -slack), "not monotone"

    omega = pa.alpha_z / (2 * tau)
    closed = g + (y0 - g) * ((1 + omega * t) * np.exp(-omega * t))[:, None]
    y_h = pa.positions(pa.rollout(t, method="sri2"))[0]
    err_heun = (np.abs(y_h - closed).max(axis=0) / abs(g - y0)).max()
    print(f"\n|y(3τ) − g| ≤ {err_end:.2e}; sri2 vs closed form (rel) {err_heun:.2e}")
    assert err_heun < 5e-4


def test_phase_is_monotone_and_one_percent_at_tau():
    """x(t) = exp(−αt/τ), α = ln 100: x(τ) = 0.01 exactly (to round-off).

    The simulated canonical state is compared with the *exact discrete* solutions:
    Euler gives (1 − a)^k and Heun (1 − a + a²/2)^k with a = αh/τ (equal to
    round-off), and with the exact phase within the schemes' global error:
    0.01·k·a²/2 ≈ 2.7e-4 for Euler and 0.01·k·a³/6 ≈ 1e-6 for Heun at t = τ (h = τ/400)
    (asserted with a factor 1.5 margin for the higher-order terms).
    """
    tau, n = 0.8, 400
    pa = PointAttractor(5, tau=tau)
    alpha = pa.alpha
    assert alpha == ALPHA_ONE_PERCENT == pytest.approx(np.log(100.0), rel=1e-15)
    assert pa.phase(tau) == pytest.approx(0.01, rel=1e-14)
    assert pa.phase(0.0) == 1.0
    t = np.linspace(0.0, 2 * tau, 2 * n + 1)
    exact = pa.phase(t)
    np.testing.assert_allclose(exact, np.exp(-alpha * t / tau), rtol=1e-15)
    assert np.all(np.diff(exact) < 0)

    k = np.arange(t.size)
    a = alpha * (tau / n) / tau
    x_e = pa.rollout(t, method="euler").x[0, :, 0]
    x_h = pa.rollout(t, method="sri2").x[0, :, 0]
    np.testing.assert_allclose(x_e, (1 - a) ** k, rtol=ROUND_OFF)
    np.testing.assert_allclose(x_h, (1 - a + a**2 / 2) ** k, rtol=ROUND_OFF)
    assert np.all(np.diff(x_e) < 0) and np.all(np.diff(x_h) < 0)
    err_e, err_h = abs(x_e[n] - 0.01), abs(x_h[n] - 0.01)
    print(f"\nx(τ): Euler error {err_e:.2e}, Heun error {err_h:.2e}")
    assert err_e < 1.5 * 0.01 * n * a**2 / 2
    assert err_h < 1.5 * 0.01 * n * a**3 / 6


def test_kernel_placement_matches_documentation():
    """Gaussian centres c_i = exp(−αi/(B−1)) evenly spaced in time, neighbours cross at
    ``overlap``; von Mises centres 2πi/B with the same crossing rule (reference formulas)."""
    pa = PointAttractor(7, tau=1.3, overlap=0.4)
    c, h = gaussian_centres_widths(7, pa.alpha, 0.4)
    # the same formulas by other code paths (numpy's vectorised exp, whose last bits
    # depend on the machine's instructions, against the scalar one); the widths divide by
    # squared gaps c_i − c_{i+1} ≈ c_i / 2, which multiply those bits' errors: 16 ulps
    # (3.6e-15) measured on one machine, so 1e-12 rather than a tolerance at round-off
    np.testing.assert_allclose(pa.centres, c, rtol=1e-12)
    np.testing.assert_allclose(pa.widths, h, rtol=1e-12)
    np.testing.assert_allclose(pa.centres, pa.phase(np.linspace(0, 1.3, 7)), rtol=1e-12)
    mid = 0.5 * (c[:-1] + c[1:])
    np.testing.assert_allclose(np.exp(-0.5 * h[:-1] * (mid - c[:-1]) ** 2), 0.4, rtol=1e-12)
    lc = LimitCycle(9, overlap=0.3)
    c, h = von_mises_centres_widths(9, 0.3)
    np.testing.assert_allclose(lc.centres, c, rtol=1e-12)
    np.testing.assert_allclose(lc.widths, h, rtol=1e-12)
    np.testing.assert_allclose(np.exp(h * (np.cos(np.pi / 9) - 1)), 0.3, rtol=1e-12)


# =============================================================================
# 2. goal and temporal scaling
# =============================================================================
def test_goal_scaling_maps_trajectory_affinely():
    """scaling='goal': with u = (y − y₀)/(g − y₀) and w = z/(g − y₀) the ODE no longer
    contains g, so u and w are the same for every goal — to round-off (1e-10 absolute, below;
    u is O(1)). θ ≠ 0 must matter (u differs from the θ = 0 path by > 0.05)."""
    theta = random_theta(10, 300.0, seed=1)
    y0 = 0.3
    t = np.linspace(0.0, 1.5, 751)
    normalised = []
    for g in (1.3, -0.7, 0.31):
        pa = PointAttractor(10, goal=g, start=y0)
        assert pa.scaling == "goal"
        pa.set_params(theta)
        p = pa.rollout(t)
        u = (pa.positions(p)[0, :, 0] - y0) / (g - y0)
        w = p.x[0, :, pa.z_index][:, 0] / (g - y0)
        normalised.append((u, w))
    u0, w0 = normalised[0]
    dev = max(max(np.abs(u - u0).max(), np.abs(w - w0).max() / 100) for u, w in normalised)
    print(f"\ngoal scaling: max deviation of the normalised paths {dev:.1e}")
    # the three runs agree in exact arithmetic; in floating point their round-off grows
    # along the 750 steps and depends on the machine's arithmetic (vectorised exp, fused
    # multiply-adds): 4e-13 measured on one machine, 0.4 of the former atol 1e-12. 1e-10
    # is far above it and still 5e8 below the effect of θ that the test tells apart
    for u, w in normalised[1:]:
        np.testing.assert_allclose(u, u0, rtol=0, atol=1e-10)
        np.testing.assert_allclose(w, w0, rtol=0, atol=1e-10 * np.abs(w0).max())
    passive = PointAttractor(10, goal=1.3, start=y0).rollout(t)
    u_passive = (passive.x[0, :, 2] - y0) / (1.3 - y0)
    assert np.abs(u0 - u_passive).max() > 0.05


def test_goal_scaling_acts_per_dof():
    """D = 2: changing the goal of DOF 1 leaves DOF 0 bit-for-bit unchanged and maps
    DOF 1 affinely (to round-off)."""
    theta = random_theta(2 * 6, 200.0, seed=2)
    t = np.linspace(0.0, 1.2, 601)
    runs = []
    for g1 in (2.0, -3.0):
        pa = PointAttractor(6, 2, goal=[1.0, g1], start=[0.0, 0.5])
        pa.set_params(theta)
        runs.append(pa.positions(pa.rollout(t)))
    np.testing.assert_array_equal(runs[0][0, :, 0], runs[1][0, :, 0])
    np.testing.assert_allclose(
        (runs[0][0, :, 1] - 0.5) / 1.5, (runs[1][0, :, 1] - 0.5) / -3.5, rtol=0, atol=1e-12
    )


def test_temporal_scaling_same_grid_sri2():
    """τ → 2τ: y₂(t) = y₁(t/2), ẏ₂(t) = ẏ₁(t/2)/2. Both on the same grid h = 2e-3 with
    Heun; each has an O(h²) error ≈ 2e-4 of the range, below the 1e-3 bound of the
    specification (the measured error is printed)."""
    theta = random_theta(10, 300.0, seed=3)
    h = 2e-3
    t1 = np.arange(601) * h
    t2 = np.arange(1201) * h
    paths = []
    for tau, t in ((1.0, t1), (2.0, t2)):
        pa = PointAttractor(10, tau=tau, goal=1.0, start=0.0)
        pa.set_params(theta)
        p = pa.rollout(t, method="sri2")
        paths.append((pa.positions(p)[0, :, 0], pa.velocities(p)[0, :, 0]))
    (y1, v1), (y2, v2) = paths
    err = np.abs(y2[::2] - y1).max()
    err_v = np.abs(2 * v2[::2] - v1).max() / np.abs(v1).max()
    print(f"\ntemporal scaling (same grid, sri2): position error {err:.2e}, velocity {err_v:.2e}")
    assert err < 1e-3
    assert err_v < 3e-3  # velocity: relative to max |ẏ|, Heun error ≈ 7e-4
    assert np.abs(y1 - np.interp(t1, t2, y2)).max() > 0.05  # the two really differ in time


def test_temporal_scaling_scaled_grid_euler_is_exact():
    """With the grid scaled by 2 as well, every Euler increment h·f/τ is the same number
    (scaling by 2 is exact in binary floating point): equal to round-off."""
    theta = random_theta(10, 300.0, seed=4)
    t1 = np.linspace(0.0, 1.5, 1501)
    states = []
    for tau in (1.0, 2.0):
        pa = PointAttractor(10, tau=tau, goal=1.0, start=0.0)
        pa.set_params(theta)
        states.append(pa.rollout(tau * t1, method="euler").x[0])
    dev = np.abs(states[1] - states[0]).max()
    print(f"\ntemporal scaling (scaled grid, Euler): max state deviation {dev:.1e}")
    np.testing.assert_allclose(states[1], states[0], rtol=1e-13, atol=1e-14)


# =============================================================================
# 3. limit cycle
# =============================================================================
TAU_LC = 0.3
R_LC = 1.5
SPP = 200  # steps per period; Heun's radius bias ≈ 3.7e-4, period bias ≈ 1.6e-4 (relative)


@pytest.fixture(scope="module")
def cycle_from_starts():
    """4 starts off the cycle, 10 periods, Heun with 200 steps per period."""
    lc = LimitCycle(10, tau=TAU_LC, amplitude=R_LC, goal=0.2)
    starts = [(0.1, 0.0), (3.0, -2.0), (0.0, 0.01), (-0.5, 0.5)]
    x0 = []
    for v in starts:
        lc.v0 = np.array(v)
        x0.append(lc.reset())
    period = 2 * np.pi * TAU_LC
    t = np.linspace(0.0, 10 * period, 10 * SPP + 1)
    return lc, np.array(x0), simulate(lc, np.array(x0), t, method="sri2")


def test_limit_cycle_radius_converges(cycle_from_starts):
    """ρ obeys τρ̇ = −μ(ρ − r) exactly (the rotation does not change ρ), so
    ρ(t) = r + (ρ₀ − r)e^{−μt/τ}: after 10 periods |ρ − r| ~ e^{−63} ≈ 0 and what
    remains is Heun's O(h²) bias ≈ 3.7e-4 (200 steps/period; 9e-5 at 400) < 1e-3. The
    whole radial path is compared with the closed form within 1e-3."""
    lc, x0, p = cycle_from_starts
    rho = radius(lc, p)
    rho0 = np.hypot(x0[:, 1], x0[:, 2])
    assert np.all(np.abs(rho0 - R_LC) > 0.4)
    closed = R_LC + (rho0[:, None] - R_LC) * np.exp(-lc.mu * p.t / TAU_LC)
    err_end = np.abs(rho[:, -1] - R_LC).max()
    err_path = np.abs(rho - closed).max()
    print(f"\nlimit cycle |ρ − r| after 10 periods {err_end:.2e}; vs closed form {err_path:.2e}")
    assert err_end < 1e-3
    assert err_path < 1e-3


def test_limit_cycle_period(cycle_from_starts):
    """Upward zero crossings of v₁ (linear interpolation) are 2πτ apart: relative error
    < 1e-3 (Heun's phase error at 200 steps/period ≈ 1.6e-4, interpolation error smaller).
    The phase φ = t/τ is integrated exactly (constant drift): round-off."""
    _, _, p = cycle_from_starts
    period = 2 * np.pi * TAU_LC
    for k in range(p.n_paths):
        v1 = p.x[k, :, 1]
        i = np.flatnonzero((v1[:-1] < 0) & (v1[1:] >= 0))
        crossings = p.t[i] - v1[i] * (p.t[i + 1] - p.t[i]) / (v1[i + 1] - v1[i])
        measured = np.diff(crossings[1:])  # skip the first crossing (radial transient)
        assert measured.size >= 7
        rel = np.abs(measured / period - 1).max()
        assert rel < 1e-3
    print(f"\nperiod: relative error {rel:.1e}")
    np.testing.assert_allclose(p.x[:, :, 0], np.broadcast_to(p.t / TAU_LC, p.x.shape[:2]), 1e-12)


def test_limit_cycle_origin_is_a_fixed_point():
    """The origin is the unstable equilibrium: the oscillator stays there, finite."""
    lc = LimitCycle(5)
    lc.v0 = np.zeros(2)
    p = lc.rollout(np.linspace(0, 1, 101), method="sri2")
    np.testing.assert_array_equal(p.x[0, :, 1:3], 0.0)


def test_limit_cycle_deviation_is_linear_in_amplitude():
    """start = anchor g, z₀ = 0: (z, y − g) solve a linear ODE driven by f = rΦᵀθ and φ
    does not depend on r, so halving r halves y − g — to round-off (1e-12 of the
    deviation's size)."""
    theta = random_theta(12, 100.0, seed=5)
    t = np.linspace(0.0, 3 * 2 * np.pi * 0.2, 601)
    dev = {}
    for r in (1.0, 0.5):
        lc = LimitCycle(12, tau=0.2, goal=0.7, amplitude=r)
        lc.set_params(theta)
        assert np.all(lc.start == lc.goal)
        dev[r] = lc.positions(lc.rollout(t, method="sri2"))[0, :, 0] - 0.7
    size = np.abs(dev[1.0]).max()
    assert size > 1e-2
    err = np.abs(dev[0.5] - dev[1.0] / 2).max() / size
    print(f"\namplitude scaling: relative deviation {err:.1e} (size {size:.3f})")
    assert err < 1e-12


@pytest.fixture(scope="module")
def pushed_cycle():
    """2 periods from reset, then one batch of 3 paths from the state reached, for 4
    periods: unperturbed, pushed in (v, z, y), pushed in φ by 2π·25/200 (and y)."""
    lc = LimitCycle(12, tau=0.25, goal=0.3, amplitude=1.2)
    lc.set_params(random_theta(12, 100.0, seed=6))
    period = 2 * np.pi * lc.tau
    t = np.linspace(0.0, 6 * period, 6 * SPP + 1)
    mid = 2 * SPP
    first = simulate(lc, lc.reset(), t[: mid + 1], 1, method="sri2")
    s = first.x[0, -1]
    push = s.copy()
    push[1:3] = [-0.3 * s[2], 0.3 * s[1]]  # radius × 0.3, rotated by 90°
    push[lc.z_index] += 3.0
    push[lc.y_index] += 0.8
    phase = s.copy()
    phase[0] += 2 * np.pi * PHASE_SHIFT / SPP
    phase[lc.y_index] -= 0.5
    return lc, simulate(lc, np.array([s, push, phase]), t[mid:], method="sri2")


PHASE_SHIFT = 25  # grid steps


def test_limit_cycle_recovers_after_a_push(pushed_cycle):
    """Restart from a pushed state (v scaled/rotated, z and y kicked): the push is large
    at first (> 0.1), ρ returns to r (< 1e-3; Heun bias 3.7e-4) and y returns to the
    unperturbed path (same φ; the (z, y) error decays like e^{−α_z t/(2τ)}, so over the
    last period only round-off remains: < 1e-9)."""
    lc, p = pushed_cycle
    y = lc.positions(p)[:, :, 0]
    gap = np.abs(y[1] - y[0])
    rho_err = np.abs(radius(lc, p)[1, -1] - lc.amplitude)
    print(f"\npush: initial gap {gap[:SPP].max():.2f}, last period {gap[-SPP:].max():.1e}")
    print(f"|ρ − r| at the end {rho_err:.1e}")
    assert gap[:SPP].max() > 0.1
    assert gap[-SPP:].max() < 1e-9
    assert rho_err < 1e-3


def test_limit_cycle_phase_push_gives_the_same_cycle_shifted(pushed_cycle):
    """Pushing φ by δ = 2π·25/200 moves the output along the same cycle: after the
    transient y_pushed(t) = y_ref(t + δτ) (to 1e-9; on the grid the shift is 25 steps).
    The output really varies along the cycle (range > 0.1), so the shift is visible."""
    lc, p = pushed_cycle
    y = lc.positions(p)[:, :, 0]
    shifted, ref = y[2, :-PHASE_SHIFT], y[0, PHASE_SHIFT:]
    gap = np.abs(shifted - ref)
    print(f"\nphase push: initial gap {gap[0]:.2f}, last period {gap[-SPP:].max():.1e}")
    assert np.ptp(ref[-SPP:]) > 0.1
    assert gap[0] > 0.1
    assert gap[-SPP:].max() < 1e-9
    assert np.abs(y[2, -SPP:] - y[0, -SPP:]).max() > 0.01  # a shift, not the same path


# =============================================================================
# 4. imitation
# =============================================================================
def rollout_error(prim, t_fine, y_true, method="sri2"):
    """max |y − y_true| / range(y_true) of a deterministic rollout."""
    y = prim.positions(prim.rollout(t_fine, method=method))[0]
    y_true = np.asarray(y_true).reshape(y.shape)
    rng = y_true.max(axis=0) - y_true.min(axis=0)
    return float((np.abs(y - y_true).max(axis=0) / rng).max())


@pytest.mark.parametrize("derivatives", ["finite differences", "analytic"])
def test_fit_minimum_jerk_reach(derivatives):
    """201 samples on [0, 1], 20 kernels; the rollout (Heun, h = 2e-3) is within 1% of
    the range (measured ≈ 0.04%). fit sets start, goal and τ from the demonstration."""
    t = np.linspace(0.0, 1.0, 201)
    y, yd, ydd = minimum_jerk(t, 0.2, 1.5)
    pa = PointAttractor(20, goal=9.0, start=-4.0, tau=3.0)
    if derivatives == "analytic":
        pa.fit(t, y, yd, ydd)
    else:
        pa.fit(t, y)
    assert pa.start == pytest.approx([0.2]) and pa.goal == pytest.approx([1.5])
    assert pa.tau == pytest.approx(1.0)
    t_fine = np.linspace(0.0, 1.0, 501)
    err = rollout_error(pa, t_fine, minimum_jerk(t_fine, 0.2, 1.5)[0])
    print(f"\nminimum jerk ({derivatives}): max error {100 * err:.3f}% of range")
    assert err < 0.01
    # the fit must matter: θ = 0 is far off
    pa.set_params(np.zeros(pa.n_params))
    assert rollout_error(pa, t_fine, minimum_jerk(t_fine, 0.2, 1.5)[0]) > 0.05


def test_fit_cosine_return_movement_with_scaling_none():
    """cos(2πt) on [0, 1] returns to its start; with scaling='none' it is imitated within
    1% of its range 2 (30 kernels, 201 samples; measured ≈ 0.03%)."""
    t = np.linspace(0.0, 1.0, 201)
    pa = PointAttractor(30, scaling="none").fit(t, np.cos(2 * np.pi * t))
    t_fine = np.linspace(0.0, 1.0, 501)
    err = rollout_error(pa, t_fine, np.cos(2 * np.pi * t_fine))
    print(f"\ncos demo (scaling='none'): max error {100 * err:.3f}% of range")
    assert err < 0.01


def test_fit_return_movement_with_goal_scaling_raises():
    """With scaling='goal' and g = y₀ the forcing scale is 0: fit must refuse."""
    t = np.linspace(0.0, 1.0, 201)
    pa = PointAttractor(30)
    with pytest.raises(ValueError, match=r"forcing scale g − y₀ is 0.*scaling='none'"):
        pa.fit(t, np.cos(2 * np.pi * t))


def test_refused_fit_leaves_the_primitive_unchanged():
    t = np.linspace(0.0, 1.0, 201)
    pa = PointAttractor(30, tau=2.0, goal=1.0, start=0.0)
    before = (pa.goal, pa.start, pa.tau, pa.start_velocity.copy())
    with pytest.raises(ValueError):
        pa.fit(t, 3.0 + np.cos(2 * np.pi * t))
    after = (pa.goal, pa.start, pa.tau, pa.start_velocity)
    for b, a in zip(before, after, strict=True):
        np.testing.assert_array_equal(a, b)


def test_fit_more_kernels_than_samples():
    """50 kernels, 20 samples: the ridge term keeps the normal equations regular. θ is
    finite, the fitted forcing interpolates the regression target at the samples
    (relative residual < 1e-4; measured ≈ 1e-7) and the rollout is finite and settles
    at the goal (|y(3τ) − g| < 1e-3). Between the samples the rollout is *not* close to
    the demonstration (≈ 30% error, printed): kernels that see no sample get θ ≈ 0."""
    t = np.linspace(0.0, 1.0, 20)
    y, yd, ydd = minimum_jerk(t, 0.2, 1.5)
    pa = PointAttractor(50).fit(t, y, yd, ydd)
    theta = pa.get_params()
    assert theta.shape == (50,) and np.all(np.isfinite(theta))
    target = ydd - pa.alpha_z * (pa.beta_z * (1.5 - y) - yd)  # τ = 1
    forcing = pa.forcing(pa.phase(t)[:, None])[:, 0]
    resid = np.abs(forcing - target).max() / np.abs(target).max()
    t_fine = np.linspace(0.0, 3.0, 1501)
    y_roll = pa.positions(pa.rollout(t_fine, method="sri2"))[0, :, 0]
    between = np.abs(y_roll[:501] - minimum_jerk(t_fine[:501], 0.2, 1.5)[0]).max() / 1.3
    print(f"\n50 kernels / 20 samples: target residual {resid:.1e}, rollout error {between:.2f}")
    assert resid < 1e-4
    assert np.all(np.isfinite(y_roll))
    assert abs(y_roll[-1] - 1.5) < 1e-3


def test_fit_two_dofs():
    """D = 2 point attractor: a minimum-jerk reach and a reach with a bump, each within
    1% of its range; θ is DOF-major (DOF 0's block only depends on DOF 0's demo)."""
    t = np.linspace(0.0, 0.8, 161)
    s = t / 0.8
    y_a = minimum_jerk(t, 0.0, 1.0, duration=0.8)[0]
    y_b = minimum_jerk(t, 1.0, -0.5, duration=0.8)[0] + 0.4 * np.sin(np.pi * s) ** 2
    pa = PointAttractor(25, 2).fit(t, np.column_stack([y_a, y_b]))
    np.testing.assert_allclose(pa.goal, [1.0, -0.5], atol=1e-12)
    assert pa.tau == pytest.approx(0.8)
    t_fine = np.linspace(0.0, 0.8, 801)
    s_f = t_fine / 0.8
    truth = np.column_stack(
        [
            minimum_jerk(t_fine, 0.0, 1.0, duration=0.8)[0],
            minimum_jerk(t_fine, 1.0, -0.5, duration=0.8)[0] + 0.4 * np.sin(np.pi * s_f) ** 2,
        ]
    )
    err = rollout_error(pa, t_fine, truth)
    print(f"\nD = 2 fit: max error {100 * err:.3f}% of range")
    assert err < 0.01
    single = PointAttractor(25).fit(t, y_a)
    np.testing.assert_allclose(pa.get_params()[:25], single.get_params(), rtol=1e-10)


def test_limit_cycle_fit_reproduces_five_periods():
    """One period (100 samples, 2 Hz) of 0.5 + cos ωt + 0.3 sin 2ωt, 20 kernels; the
    rollout over 5 periods (Heun, 200 steps/period) is within 2% of the range
    (measured ≈ 0.45%; the kernel count, not the integrator, limits it)."""
    f0 = 2.0
    w = 2 * np.pi * f0

    def demo(t):
        return 0.5 + np.cos(w * t) + 0.3 * np.sin(2 * w * t)

    t = np.linspace(0.0, 1.0 / f0, 100, endpoint=False)
    lc = LimitCycle(20).fit(t, demo(t), f0)
    assert lc.tau == pytest.approx(1.0 / w)
    assert lc.goal == pytest.approx([0.5], abs=1e-12)  # mean over a whole period
    t_fine = np.linspace(0.0, 5.0 / f0, 5 * SPP + 1)
    err = rollout_error(lc, t_fine, demo(t_fine))
    print(f"\nlimit cycle fit: max error over 5 periods {100 * err:.2f}% of range")
    assert err < 0.02


def test_limit_cycle_fit_two_dofs():
    """D = 2 limit cycle (cos, sin of different amplitudes): < 2% of each range."""
    f0 = 1.5
    w = 2 * np.pi * f0
    t = np.linspace(0.0, 1.0 / f0, 120, endpoint=False)
    y = np.column_stack([np.cos(w * t), 0.5 * np.sin(w * t) + 0.2 * np.cos(2 * w * t)])
    lc = LimitCycle(20, 2).fit(t, y, f0)
    t_fine = np.linspace(0.0, 5.0 / f0, 5 * SPP + 1)
    truth = np.column_stack(
        [np.cos(w * t_fine), 0.5 * np.sin(w * t_fine) + 0.2 * np.cos(2 * w * t_fine)]
    )
    err = rollout_error(lc, t_fine, truth)
    print(f"\nlimit cycle D = 2 fit: max error {100 * err:.2f}% of range")
    assert err < 0.02


# =============================================================================
# 5. the SDE form
# =============================================================================
def point_example():
    pa = PointAttractor(6, 2, tau=0.9, goal=[1.0, -0.4], start=[0.2, 0.6])
    pa.set_params(random_theta(pa.n_params, 150.0, seed=7))
    return pa, point_ref(pa)


def cycle_example():
    lc = LimitCycle(7, 2, tau=0.35, goal=[0.1, -0.2], amplitude=0.8, mu=2.0)
    lc.set_params(random_theta(lc.n_params, 100.0, seed=8))
    lc.v0 = np.array([0.3, 0.4])  # off the cycle, so the Hopf term is exercised
    return lc, cycle_ref(lc)


EXAMPLES = {"point": point_example, "cycle": cycle_example}


@pytest.mark.parametrize("which", sorted(EXAMPLES))
def test_simulate_equals_own_euler_loop(which):
    """simulate(method='euler') without noise = the reference Euler loop on the
    equations of DESIGN.md §5, to round-off (rtol 1e-12, atol 1e-12·max|state|)."""
    prim, ref = EXAMPLES[which]()
    t = np.linspace(0.0, 2.0, 801)
    x = simulate(prim, prim.reset(), t, 1, method="euler").x[0]
    mine = euler(ref, prim.reset(), t)
    dev = np.abs(x - mine).max() / np.abs(mine).max()
    print(f"\n{which}: fepg Euler vs own Euler loop {dev:.1e} (relative)")
    np.testing.assert_allclose(x, mine, rtol=1e-12, atol=1e-12 * np.abs(mine).max())


@functools.cache
def accurate_solution(which):
    """DOP853 solution of the reference ODE on the 801-point grid of [0, 2]."""
    prim, ref = EXAMPLES[which]()
    return accurate(ref, prim.reset(), np.linspace(0.0, 2.0, 801))


@pytest.mark.parametrize(("method", "order"), [("euler", 1), ("sri2", 2)])
@pytest.mark.parametrize("which", sorted(EXAMPLES))
def test_deterministic_error_against_solve_ivp(which, method, order):
    """Against DOP853 (rtol = atol = 1e-12): the max error over the path halves (Euler)
    or quarters (Heun) when h halves — observed order within ±0.25 of the theory, at
    h = 2/400 and 2/800 (relative errors printed; loose sanity bounds 0.1 and 0.01)."""
    prim, _ = EXAMPLES[which]()
    exact_fine = accurate_solution(which)
    errors = []
    for n in (400, 800):
        t = np.linspace(0.0, 2.0, n + 1)
        x = simulate(prim, prim.reset(), t, 1, method=method).x[0]
        exact = exact_fine[:: 800 // n]
        errors.append(np.abs(x - exact).max() / np.abs(exact).max())
    observed = np.log2(errors[0] / errors[1])
    print(f"\n{which} {method}: errors {errors[0]:.2e}, {errors[1]:.2e}; order {observed:.2f}")
    assert abs(observed - order) < 0.25
    assert errors[1] < (0.1 if order == 1 else 1e-2)


def fixed_state(prim):
    """A state in the middle of a movement (canonical part not at its start)."""
    s = prim.reset()
    s[0] = 0.35 if isinstance(prim, PointAttractor) else 2.1
    s[prim.z_index] = [0.5, -0.2]
    s[prim.y_index] = [0.4, 0.9]
    return s


@pytest.mark.parametrize("which", sorted(EXAMPLES))
@pytest.mark.parametrize("kind", ["std", "covariance"])
def test_one_step_increment_statistics(which, kind):
    """K = 40000 one-step Euler increments from a fixed state, Δt = 0.01.

    Mean of each z increment vs (F + Gθ)Δt within 4 SE, SE = sqrt(Σ̃_ii/K); each entry
    of the sample covariance vs Σ̃ = GΣGᵀΔt within 4 SE, SE = sqrt((Σ̃_ii Σ̃_jj + Σ̃_ij²)/K)
    (Gaussian sample covariance). Canonical and y increments are noise-free: equal to
    the drift times Δt on every path. Path-wise, z increments equal drift·Δt + G L ΔW
    with the recorded ΔW (round-off)."""
    prim, ref = EXAMPLES[which]()
    p = prim.n_params
    if kind == "std":
        prim.exploration = 0.7
        sigma = 0.49 * np.eye(p)
    else:
        a = np.random.default_rng(9).normal(size=(p, p))
        sigma = a @ a.T / p + 0.1 * np.eye(p)
        prim.exploration = sigma
    np.testing.assert_allclose(prim.exploration, sigma, rtol=1e-10, atol=1e-12)
    s = fixed_state(prim)
    dt, k = 0.01, 40000
    paths = simulate(prim, s, np.array([0.0, dt]), k, seed=11, method="euler")
    inc = paths.x[:, 1] - paths.x[:, 0]
    drift = ref.rhs(0.0, s)
    g = ref.G(s)
    expected_cov = g @ sigma @ g.T * dt
    z = prim.z_index
    c = expected_cov[z, z]
    mean_se = np.sqrt(np.diag(c) / k)
    mean_z = (inc[:, z].mean(axis=0) - drift[z] * dt) / mean_se
    cov_se = np.sqrt((np.outer(np.diag(c), np.diag(c)) + c**2) / k)
    cov_z = (np.cov(inc[:, z].T) - c) / cov_se
    print(f"\n{which} {kind}: mean z-scores {np.round(mean_z, 2)}, cov z-scores")
    print(np.round(cov_z, 2))
    assert np.all(np.abs(mean_z) < 4)
    assert np.all(np.abs(cov_z) < 4)
    others = np.r_[0 : prim.n_canonical, prim.y_index]
    np.testing.assert_allclose(
        inc[:, others],
        np.broadcast_to(drift[others] * dt, (k, others.size)),
        rtol=1e-12,
        atol=1e-15,
    )
    # any L with L Lᵀ = Σ gives the same law; the path-wise check needs the library's L
    lib_c = prim.noise_matrix(s[None])[0]
    np.testing.assert_allclose(lib_c @ lib_c.T, g @ sigma @ g.T, rtol=1e-10, atol=1e-12)
    pathwise = drift[z] * dt + paths.dW[:, 0] @ lib_c[z].T
    np.testing.assert_allclose(inc[:, z], pathwise, rtol=1e-10, atol=1e-12)


def test_design_scalar_transition_one_dof():
    """DESIGN.md §5, one DOF, Σ = σ²I: z_{k+1} = z_k + (Δt/τ)(a_k + Φ_kᵀθ) + (σ/τ)Φ_kᵀΔw_k
    with Φ including the scale g − y₀; checked path-wise over a 50-step rollout (Euler,
    recorded ΔW) to round-off."""
    sigma = 0.3
    pa = PointAttractor(5, tau=0.6, goal=2.0, start=0.5, exploration=sigma)
    pa.set_params(random_theta(5, 50.0, seed=12))
    ref = point_ref(pa)
    t = np.linspace(0.0, 0.5, 51)
    paths = pa.rollout(t, 3, seed=13)
    x, dw = paths.x, paths.dW
    for k in range(50):
        s = x[:, k]
        phi = np.array([ref.features(si) * ref.scale[0] for si in s])  # (K, B)
        passive = pa.alpha_z * (pa.beta_z * (2.0 - s[:, 2]) - s[:, 1])
        expected = (
            s[:, 1]
            + 0.01 / pa.tau * (passive + phi @ pa.get_params())
            + sigma / pa.tau * np.einsum("kb,kb->k", phi, dw[:, k])
        )
        np.testing.assert_allclose(x[:, k + 1, 1], expected, rtol=1e-11, atol=1e-12)


@pytest.mark.parametrize("which", sorted(EXAMPLES))
def test_G_is_the_derivative_of_the_drift(which):
    """G = ∂drift/∂θ: central differences with step 1 (the drift is linear in θ, so the
    difference quotient is exact up to round-off ~1e-12 of the drift's size), on 5
    states; F = drift at θ = 0; drift = F + Gθ; G equals the reference G; only the z
    rows are non-zero and row z_d only touches θ_d (DOF-major)."""
    prim, ref = EXAMPLES[which]()
    theta = prim.get_params()
    rng = np.random.default_rng(14)
    states = np.array([fixed_state(prim) for _ in range(5)])
    states += rng.normal(0, 0.3, states.shape)
    g = prim.G(states)
    n, p = prim.n_states, prim.n_params
    assert g.shape == (5, n, p)
    fd = np.empty_like(g)
    for j in range(p):
        e = np.zeros(p)
        e[j] = 1.0
        prim.set_params(theta + e)
        up = prim.drift_at(0.0, states, None)
        prim.set_params(theta - e)
        down = prim.drift_at(0.0, states, None)
        fd[:, :, j] = (up - down) / 2
    prim.set_params(theta)
    size = np.abs(prim.drift_at(0.0, states, None)).max()
    dev = np.abs(fd - g).max() / size
    print(f"\n{which}: G vs central differences {dev:.1e} (relative to the drift)")
    np.testing.assert_allclose(fd, g, rtol=0, atol=1e-12 * size)
    for i in range(5):
        np.testing.assert_allclose(g[i], ref.G(states[i]), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(
            prim.drift_at(0.0, states[i : i + 1], None)[0], ref.rhs(0.0, states[i]), rtol=1e-12
        )
    f = prim.F(states)
    np.testing.assert_allclose(prim.drift_at(0.0, states, None), f + g @ theta, rtol=1e-12)
    prim.set_params(np.zeros(p))
    np.testing.assert_allclose(prim.drift_at(0.0, states, None), f, rtol=1e-14)
    prim.set_params(theta)
    rows = np.flatnonzero(np.abs(g).sum(axis=(0, 2)))
    np.testing.assert_array_equal(rows, np.arange(n)[prim.z_index])
    b = prim.n_basis
    for d in range(prim.n_dofs):
        block = g[:, prim.n_canonical + d]
        assert np.all(np.abs(block[:, d * b : (d + 1) * b]).max(axis=1) > 0)
        np.testing.assert_array_equal(np.delete(block, np.s_[d * b : (d + 1) * b], axis=1), 0)


def test_noise_matrix_without_exploration_is_zero():
    pa, _ = point_example()
    assert pa.exploration is None
    c = pa.noise_matrix(pa.reset()[None])
    np.testing.assert_array_equal(c, 0.0)
    a = pa.rollout(np.linspace(0, 1, 11), 2, seed=1)
    b = pa.rollout(np.linspace(0, 1, 11), 2, seed=2)
    np.testing.assert_array_equal(a.x, b.x)
    pa.exploration = 0.0
    assert pa.exploration is None


# =============================================================================
# 6. parameters, runtime settings, reset
# =============================================================================
def test_params_are_flat_and_dof_major():
    pa = PointAttractor(4, 3, goal=[1.0, 2.0, 3.0])
    assert pa.n_params == 12
    assert pa.get_params().shape == (12,)
    np.testing.assert_array_equal(pa.get_params(), 0.0)
    theta = np.arange(12.0)
    pa.set_params(theta)
    np.testing.assert_array_equal(pa.get_params(), theta)
    np.testing.assert_array_equal(pa.theta, theta)
    got = pa.get_params()
    got[0] = 99.0  # a copy: mutating it does not touch the primitive
    assert pa.get_params()[0] == 0.0
    pa.set_params(theta.reshape(3, 4))  # (D, n_basis) is accepted
    np.testing.assert_array_equal(pa.get_params(), theta)
    # DOF-major: forcing of DOF d uses entries d·B .. (d+1)·B − 1
    xc = np.array([[0.7], [0.2]])
    phi = pa.features(xc)
    f = pa.forcing(xc)
    for d in range(3):
        np.testing.assert_allclose(f[:, d], pa.forcing_scale()[d] * phi @ theta[4 * d : 4 * d + 4])
    theta[5] = -1.0  # the primitive stored a copy
    assert pa.get_params()[5] == 5.0
    lc = LimitCycle(6, 2)
    assert lc.n_params == 12
    lc.theta = np.ones(12)
    np.testing.assert_array_equal(lc.get_params(), 1.0)


def test_only_the_own_dof_block_moves_a_dof():
    """Changing θ of DOF 1 leaves DOF 0's rollout bit-for-bit unchanged."""
    pa = PointAttractor(5, 2, goal=[1.0, 1.0])
    t = np.linspace(0, 1, 201)
    base = pa.positions(pa.rollout(t))[0]
    theta = np.zeros(10)
    theta[5:] = 100.0
    pa.set_params(theta)
    moved = pa.positions(pa.rollout(t))[0]
    np.testing.assert_array_equal(moved[:, 0], base[:, 0])
    assert np.abs(moved[:, 1] - base[:, 1]).max() > 0.05


def test_runtime_goal_change_takes_effect():
    pa = PointAttractor(6, tau=0.5, goal=1.0, start=0.0)
    pa.set_params(random_theta(6, 100.0, seed=15))
    t = np.linspace(0, 1.5, 1501)
    assert abs(pa.positions(pa.rollout(t))[0, -1, 0] - 1.0) < 1e-3
    pa.goal = -2.0
    y = pa.positions(pa.rollout(t))[0, :, 0]
    assert abs(y[-1] + 2.0) < 1e-3
    np.testing.assert_array_equal(pa.forcing_scale(), [-2.0])
    fresh = PointAttractor(6, tau=0.5, goal=-2.0, start=0.0)
    fresh.set_params(pa.get_params())
    np.testing.assert_array_equal(y, fresh.positions(fresh.rollout(t))[0, :, 0])


def test_runtime_tau_change_takes_effect():
    pa = PointAttractor(6, tau=0.5)
    pa.set_params(random_theta(6, 100.0, seed=16))
    pa.tau = 1.25
    t = np.linspace(0, 1.25, 1001)
    p = pa.rollout(t, method="sri2")
    assert abs(p.x[0, -1, 0] - 0.01) < 1e-5  # 1% at the new τ
    fresh = PointAttractor(6, tau=1.25)
    fresh.set_params(pa.get_params())
    np.testing.assert_array_equal(p.x, fresh.rollout(t, method="sri2").x)
    lc = LimitCycle(5, tau=0.2)
    lc.tau = 0.4
    q = lc.rollout(np.linspace(0, 2 * np.pi * 0.4, 201), method="sri2")
    np.testing.assert_allclose(q.x[0, -1, 0], 2 * np.pi, rtol=1e-12)  # φ = t/τ
    np.testing.assert_allclose(q.x[0, -1, 1:3], [1.0, 0.0], atol=2e-3)  # one full turn


def test_runtime_amplitude_change_takes_effect():
    """r → 2: forcing scale and the oscillator's radius follow in the next rollout."""
    lc = LimitCycle(8, tau=0.2, amplitude=1.0)
    lc.set_params(random_theta(8, 100.0, seed=17))
    t = np.linspace(0, 5 * 2 * np.pi * 0.2, 5 * SPP + 1)
    y1 = lc.positions(lc.rollout(t, method="sri2"))[0, :, 0]
    lc.amplitude = 2.0
    np.testing.assert_array_equal(lc.forcing_scale(), [2.0])
    p = lc.rollout(t, method="sri2")
    assert abs(radius(lc, p)[0, -1] - 2.0) < 1e-3
    np.testing.assert_allclose(lc.positions(p)[0, :, 0], 2 * y1, rtol=0, atol=1e-12)


def test_reset_after_amplitude_change_starts_on_the_cycle():
    lc = LimitCycle(8, amplitude=1.0)
    lc.amplitude = 2.0
    np.testing.assert_allclose(lc.reset()[1:3], [2.0, 0.0])


def test_reset_layout():
    pa = PointAttractor(4, 2, tau=0.5, goal=[1.0, 2.0], start=[0.3, -0.1])
    s = pa.reset()
    assert s.shape == (pa.n_states,) == (5,)
    np.testing.assert_array_equal(s, [1.0, 0.0, 0.0, 0.3, -0.1])
    s = pa.reset(y0=[0.5, 0.6], dy0=[2.0, -4.0])
    np.testing.assert_array_equal(s, [1.0, 1.0, -2.0, 0.5, 0.6])  # z₀ = τ ẏ₀
    np.testing.assert_array_equal(pa.start, [0.5, 0.6])  # y0 becomes the start
    np.testing.assert_array_equal(pa.forcing_scale(), [0.5, 1.4])
    assert pa.z_index == slice(1, 3) and pa.y_index == slice(3, 5)
    p = pa.rollout(np.linspace(0, 1, 11))
    np.testing.assert_array_equal(p.x[0, 0], [1.0, 0.0, 0.0, 0.5, 0.6])
    np.testing.assert_array_equal(pa.velocities(p)[0, 0], 0.0)

    lc = LimitCycle(4, 3, tau=0.25, goal=[0.1, 0.2, 0.3], amplitude=1.5)
    s = lc.reset()
    assert s.shape == (lc.n_states,) == (9,)
    np.testing.assert_array_equal(s, [0.0, 1.5, 0.0, 0, 0, 0, 0.1, 0.2, 0.3])
    lc.v0 = np.array([0.2, -0.3])
    s = lc.reset(y0=[1.0, 1.0, 1.0], dy0=[4.0, 0.0, -4.0])
    np.testing.assert_array_equal(s, [0.0, 0.2, -0.3, 1.0, 0.0, -1.0, 1.0, 1.0, 1.0])
    assert lc.z_index == slice(3, 6) and lc.y_index == slice(6, 9)


def test_exploration_rollouts_are_reproducible_and_replayable():
    pa, _ = point_example()
    pa.exploration = 0.5
    t = np.linspace(0, 1, 51)
    a = pa.rollout(t, 8, seed=3)
    b = pa.rollout(t, 8, seed=3)
    np.testing.assert_array_equal(a.x, b.x)
    c = pa.rollout(t, 8, noise=a.noise)
    np.testing.assert_array_equal(a.x, c.x)
    assert a.dW.shape == (8, 50, pa.n_params)
    assert np.std(a.x[:, -1, pa.y_index]) > 0


@pytest.mark.parametrize("cls", [PointAttractor, LimitCycle])
def test_paths_with_different_canonical_states_match_single_runs(cls):
    """The drift's shared-phase shortcut must not leak between paths of different phase."""
    prim = cls(6)
    prim.set_params(np.random.default_rng(3).normal(size=prim.n_params) * 50)
    x0 = np.repeat(prim.reset()[None, :], 3, axis=0)
    x0[1, 0] = 0.5 if cls is PointAttractor else 1.0  # another phase for path 1
    t = np.linspace(0, 1, 201)
    together = simulate(prim, x0, t)
    for i in range(3):
        alone = simulate(prim, x0[i], t, 1)
        np.testing.assert_allclose(together.x[i], alone.x[0], rtol=1e-13, atol=1e-13)
