"""A user's own CasADi model as a fepg system (casadi_system), and the protocol checks.

The models are a damped pendulum with state-dependent torque noise (θ = 0 hangs down,
θ = π is upright) and a cart-pole written with MX symbols, both checked against the same
equations written independently in numpy.
"""

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from fepg.gradients import validate_sign_matrix
from fepg.sde import simulate
from fepg.systems import (
    DiscreteSystem,
    RCCar,
    System,
    TwoLinkArm,
    casadi_system,
    check_system,
    closed_loop_rollout,
    iterative_lqr,
    multi_step_jacobians,
    tracking_lqr,
)
from fepg.tasks import FeatureMap, arm_tracking, check_feature_map

GRAVITY, LENGTH, MASS, FRICTION, SIGMA = 9.81, 0.5, 2.0, 0.1, 0.3
INERTIA = MASS * LENGTH**2
DT = 0.01
UPRIGHT = np.array([np.pi, 0.0])

# Two evaluations of one formula in double precision differ by a few roundings of
# values of size <= ~30 (the accelerations): |difference| <= ~10 ulp * 30 ~ 1e-13.
ROUND_OFF = 1e-12
# Central differences with step h: truncation ~h² |f'''| ~ 1e-12, round-off
# ~eps |f| / h ~ 2e-16 * 10 / 1e-6 = 2e-9; 1e-8 leaves a factor 5 (measured: 3e-10).
FD_STEP, FD_TOL = 1e-6, 1e-8


# == the models: CasADi and numpy ==========================================================
def pendulum_expressions():
    s, u = ca.SX.sym("s", 2), ca.SX.sym("u")
    q, v = s[0], s[1]
    acc = -GRAVITY / LENGTH * ca.sin(q) - FRICTION / INERTIA * v + u / INERTIA
    drift = ca.vertcat(v, acc)
    diffusion = ca.vertcat(0, SIGMA * (1 + 0.5 * ca.cos(q)) / INERTIA)  # (2, 1)
    return s, u, drift, diffusion


def pendulum(integrator="euler", noise=True):
    s, u, drift, diffusion = pendulum_expressions()
    return casadi_system(
        s,
        u,
        drift,
        diffusion if noise else None,
        dt=DT,
        integrator=integrator,
        name="pendulum",
        state_names=("theta", "omega"),
        control_names=("torque",),
    )


def np_pendulum(s, u):
    """Drift (K, 2) and diffusion (K, 2, 1) of the pendulum, in numpy."""
    q, v = s[:, 0], s[:, 1]
    acc = -GRAVITY / LENGTH * np.sin(q) - FRICTION / INERTIA * v + u[:, 0] / INERTIA
    g = np.zeros((s.shape[0], 2, 1))
    g[:, 1, 0] = SIGMA * (1 + 0.5 * np.cos(q)) / INERTIA
    return np.stack([v, acc], axis=1), g


CART, POLE, POLE_LENGTH, FORCE_NOISE = 1.0, 0.3, 0.6, 0.5


def cart_pole():
    """State (x, θ, ẋ, θ̇), control the force on the cart; MX symbols, semi-implicit step."""
    s, u = ca.MX.sym("s", 4), ca.MX.sym("u")
    th, xd, thd = s[1], s[2], s[3]
    den = CART + POLE * ca.sin(th) ** 2
    xdd = (u + POLE * ca.sin(th) * (POLE_LENGTH * thd**2 + GRAVITY * ca.cos(th))) / den
    thdd = (
        -u * ca.cos(th)
        - POLE * POLE_LENGTH * thd**2 * ca.cos(th) * ca.sin(th)
        - (CART + POLE) * GRAVITY * ca.sin(th)
    ) / (POLE_LENGTH * den)
    drift = ca.vertcat(xd, thd, xdd, thdd)
    g = FORCE_NOISE * ca.vertcat(0, 0, 1 / den, -ca.cos(th) / (POLE_LENGTH * den))
    return casadi_system(s, u, drift, g, dt=DT, integrator="semi_implicit", name="cart_pole")


def np_cart_pole(s, u):
    """Accelerations (K, 2) and velocity rows of the diffusion (K, 2) of the cart-pole."""
    th, thd, f = s[:, 1], s[:, 3], u[:, 0]
    den = CART + POLE * np.sin(th) ** 2
    xdd = (f + POLE * np.sin(th) * (POLE_LENGTH * thd**2 + GRAVITY * np.cos(th))) / den
    thdd = (
        -f * np.cos(th)
        - POLE * POLE_LENGTH * thd**2 * np.cos(th) * np.sin(th)
        - (CART + POLE) * GRAVITY * np.sin(th)
    ) / (POLE_LENGTH * den)
    g = FORCE_NOISE * np.stack([1 / den, -np.cos(th) / (POLE_LENGTH * den)], axis=1)
    return np.stack([xdd, thdd], axis=1), g


def random_points(rng, k, n, m, q):
    return rng.normal(0, 1.5, (k, n)), rng.normal(0, 2.0, (k, m)), rng.normal(size=(k, q))


def fd_jacobians(system, s, u, xi, h=FD_STEP):
    """Central differences of system.step in every coordinate of s and u."""
    n, m = s.shape[1], u.shape[1]
    a = np.empty((s.shape[0], n, n))
    b = np.empty((s.shape[0], n, m))
    for j in range(n):
        e = h * np.eye(n)[j]
        a[:, :, j] = (system.step(0.0, s + e, u, xi) - system.step(0.0, s - e, u, xi)) / (2 * h)
    for j in range(m):
        e = h * np.eye(m)[j]
        b[:, :, j] = (system.step(0.0, s, u + e, xi) - system.step(0.0, s, u - e, xi)) / (2 * h)
    return a, b


# == (a) the step is the formula ============================================================
def test_euler_step_is_s_plus_F_dt_plus_G_sqrt_dt_xi():
    rng = np.random.default_rng(0)
    sys_ = pendulum()
    s, u, xi = random_points(rng, 50, 2, 1, 1)
    f, g = np_pendulum(s, u)
    want = s + f * DT + np.einsum("knm,km->kn", g, np.sqrt(DT) * xi)
    np.testing.assert_allclose(sys_.step(0.0, s, u, xi), want, rtol=0, atol=ROUND_OFF)
    # the SDE's own drift and diffusion are the same F and G
    np.testing.assert_allclose(sys_.drift(0.0, s, u), f, rtol=0, atol=ROUND_OFF)
    np.testing.assert_allclose(sys_.diffusion(0.0, s), g, rtol=0, atol=ROUND_OFF)
    # one state (n,) in, one state out; no xi means xi = 0
    np.testing.assert_allclose(sys_.step(0.0, s[0], u[0]), s[0] + f[0] * DT, atol=ROUND_OFF)
    assert (sys_.n_states, sys_.n_controls, sys_.n_noise, sys_.n_params) == (2, 1, 1, 0)
    assert sys_.state_names == ("theta", "omega") and sys_.control_names == ("torque",)


def test_semi_implicit_step_updates_velocity_first():
    rng = np.random.default_rng(1)
    sys_ = pendulum("semi_implicit")
    s, u, xi = random_points(rng, 50, 2, 1, 1)
    f, g = np_pendulum(s, u)
    v_next = s[:, 1] + f[:, 1] * DT + g[:, 1, 0] * np.sqrt(DT) * xi[:, 0]
    want = np.stack([s[:, 0] + v_next * DT, v_next], axis=1)
    np.testing.assert_allclose(sys_.step(0.0, s, u, xi), want, rtol=0, atol=ROUND_OFF)


def test_cart_pole_from_mx_symbols_is_the_numpy_model():
    rng = np.random.default_rng(2)
    sys_ = cart_pole()
    s, u, xi = random_points(rng, 40, 4, 1, 1)
    acc, g = np_cart_pole(s, u)
    v_next = s[:, 2:] + acc * DT + g * np.sqrt(DT) * xi
    want = np.concatenate([s[:, :2] + v_next * DT, v_next], axis=1)
    np.testing.assert_allclose(sys_.step(0.0, s, u, xi), want, rtol=0, atol=ROUND_OFF)


def test_drift_given_as_casadi_function_and_time_varying_params():
    """F as a casadi.Function (s, u, rho) -> F, with ρ(t) = a moving pivot acceleration."""
    s, u, rho = ca.SX.sym("s", 2), ca.SX.sym("u"), ca.SX.sym("rho")
    acc = -(GRAVITY + rho) / LENGTH * ca.sin(s[0]) + u / INERTIA
    f = ca.Function("f", [s, u, rho], [ca.vertcat(s[1], acc)])

    def pivot(t):
        return np.sin(3.0 * t)[:, None]  # (K, 1)

    sys_ = casadi_system(s, u, f, dt=DT, params=rho, parameters=pivot, name="driven")
    rng = np.random.default_rng(3)
    st, ut, _ = random_points(rng, 20, 2, 1, 0)
    t = rng.uniform(0, 5, 20)
    a = -(GRAVITY + np.sin(3.0 * t)) / LENGTH * np.sin(st[:, 0]) + ut[:, 0] / INERTIA
    want = st + DT * np.stack([st[:, 1], a], axis=1)
    np.testing.assert_allclose(sys_.step(t, st, ut), want, rtol=0, atol=ROUND_OFF)
    assert sys_.n_noise == 0 and sys_.n_params == 1


# == (b) exact Jacobians ====================================================================
@pytest.mark.parametrize("make", [pendulum, lambda: pendulum("semi_implicit"), cart_pole])
def test_jacobians_match_central_differences(make):
    sys_ = make()
    rng = np.random.default_rng(4)
    s, u, xi = random_points(rng, 30, sys_.n_states, sys_.n_controls, sys_.n_noise)
    a, b = sys_.jacobians(s, u, xi)  # the noise is multiplicative: A depends on xi
    assert a.shape == (30, sys_.n_states, sys_.n_states)
    assert b.shape == (30, sys_.n_states, sys_.n_controls)  # also for m = 1
    a_fd, b_fd = fd_jacobians(sys_, s, u, xi)
    np.testing.assert_allclose(a, a_fd, rtol=0, atol=FD_TOL)
    np.testing.assert_allclose(b, b_fd, rtol=0, atol=FD_TOL)


def test_jacobians_at_upright_are_the_closed_form_linearisation():
    """A = I + dt ∂F/∂s, B = dt ∂F/∂u at θ = π (cos π = −1): exact up to round-off."""
    a, b = pendulum().jacobians(UPRIGHT[None], np.zeros((1, 1)))
    a_want = np.eye(2) + DT * np.array([[0, 1], [GRAVITY / LENGTH, -FRICTION / INERTIA]])
    np.testing.assert_allclose(a[0], a_want, rtol=0, atol=1e-15)
    np.testing.assert_allclose(b[0], [[0.0], [DT / INERTIA]], rtol=0, atol=1e-15)


# == (c) the SDE ============================================================================
@pytest.mark.parametrize("noise", [True, False])
def test_sde_simulated_with_euler_is_the_discrete_rollout(noise):
    sys_ = pendulum(noise=noise)
    grid = DT * np.arange(201)

    def pd(t, x):
        return -4.0 * (x[:, :1] - 0.3) - 0.5 * x[:, 1:]

    paths = simulate(sys_.sde(), np.array([1.0, 0.0]), grid, 5, seed=5, policy=pd)
    assert paths.dW.shape == (5, 200, sys_.n_noise)
    xi = sys_.xi_from_dw(paths.dW)
    got = sys_.rollout(paths.x[:, 0], paths.u, xi)
    # same arithmetic, in another order, over 200 stable steps: round-off only
    np.testing.assert_allclose(got, paths.x, rtol=0, atol=1e-10)
    for k in (0, 99, 199):
        step = sys_.step(grid[k], paths.x[:, k], paths.u[:, k], xi[:, k])
        np.testing.assert_allclose(step, paths.x[:, k + 1], rtol=0, atol=ROUND_OFF)
    if noise:
        assert np.std(paths.x[:, -1, 1]) > 0  # the noise is there


# == (d) the protocol, multi-step Jacobians, LQR, rollouts ==================================
def test_meets_the_system_protocol():
    for sys_ in (pendulum(), pendulum("semi_implicit", noise=False), cart_pole()):
        assert isinstance(sys_, System) and isinstance(sys_, DiscreteSystem)
        check_system(sys_)
        check_system(sys_, s=np.full(sys_.n_states, 0.3), u=np.ones(sys_.n_controls))
    check_system(TwoLinkArm())  # the shipped systems pass too
    check_system(RCCar())


def test_multi_step_jacobians_match_differences_of_rollouts():
    """∂s_{t+h+1}/∂u_t from the chained one-step Jacobians == FD of whole rollouts."""
    sys_ = pendulum()
    rng = np.random.default_rng(6)
    n_steps, horizon = 8, 4
    u = rng.normal(0, 1, (n_steps, 1))
    xi = rng.normal(size=(n_steps, 1))
    states = sys_.rollout(np.array([0.4, -0.2]), u, xi)
    a, b = sys_.jacobians(states[:-1], u, xi)
    p = multi_step_jacobians(a, b, horizon)
    for t in range(n_steps):
        e = np.zeros_like(u)
        e[t] = FD_STEP
        diff = (sys_.rollout(states[0], u + e, xi) - sys_.rollout(states[0], u - e, xi)) / (
            2 * FD_STEP
        )
        for h in range(min(horizon, n_steps - t)):
            np.testing.assert_allclose(p[t, h, :, 0], diff[t + h + 1], rtol=0, atol=FD_TOL)


def test_lqr_stabilises_the_upright_pendulum():
    """Closed form: the Euler linearisation at θ = π and its DARE gain; |eig(A − BK)| < 1."""
    sys_ = pendulum()
    a = np.eye(2) + DT * np.array([[0, 1], [GRAVITY / LENGTH, -FRICTION / INERTIA]])
    b = np.array([[0.0], [DT / INERTIA]])
    q, r = np.diag([10.0, 1.0]), np.array([[0.1]])
    assert np.max(np.abs(np.linalg.eigvals(a))) > 1  # upright is unstable open loop
    p = solve_discrete_are(a, b, q, r)
    k_inf = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
    n_steps = 1500
    lqr = tracking_lqr(sys_, np.tile(UPRIGHT, (n_steps + 1, 1)), np.zeros((n_steps, 1)), q, r)
    # far from the horizon's end the finite-horizon gain is the stationary one; the
    # recursion contracts geometrically, so only round-off is left
    np.testing.assert_allclose(lqr.gains[0], k_inf, rtol=1e-8)
    closed = np.linalg.eigvals(a - b @ lqr.gains[0])
    assert np.max(np.abs(closed)) < 1
    # the nonlinear pendulum, started 0.2 rad off upright, is brought up
    traj = closed_loop_rollout(sys_, lqr, UPRIGHT + [0.2, 0.0], 1000, seed=7, system_noise=False)
    assert np.max(np.abs(traj.states[-1] - UPRIGHT)) < 1e-3
    # with the noise on, it stays near upright
    noisy = closed_loop_rollout(sys_, lqr, np.tile(UPRIGHT, (20, 1)), 1000, seed=8)
    assert np.max(np.abs(noisy.states[:, :, 0] - np.pi)) < 0.2


def test_iterative_lqr_lowers_the_tracking_cost():
    sys_ = pendulum(noise=False)
    n_steps = 150
    targets = np.tile(UPRIGHT, (n_steps + 1, 1))
    result = iterative_lqr(
        sys_, UPRIGHT - [0.5, 0.0], targets, np.zeros((n_steps, 1)), [10.0, 1.0], [0.01]
    )
    assert np.all(np.diff(result.costs) <= 0) and result.costs[-1] < 0.5 * result.costs[0]


def test_sign_validation_of_the_pendulum():
    """S = (1, 1)ᵀ. Euler: ∂θ_{t+1}/∂u_t = 0, so E's θ row is −1 and ε = 1 exactly with
    H = 1 (∂ω_{t+1}/∂u_t = dt/I is constant, so that row of E is 0). Semi-implicit:
    J = (dt²/I, dt/I) is constant, so D fits it exactly and ε = 0 up to round-off."""
    sign = np.array([[1.0], [1.0]])
    u = np.random.default_rng(9).normal(0, 1, (50, 1))
    for integrator, eps in (("euler", 1.0), ("semi_implicit", 0.0)):
        sys_ = pendulum(integrator, noise=False)
        states = sys_.rollout(np.array([0.3, 0.0]), u)
        a, b = sys_.jacobians(states[:-1], u)
        v = validate_sign_matrix(multi_step_jacobians(a, b, 1), sign)
        assert v.epsilon == pytest.approx(eps, abs=1e-9)
        # two states on one control: accepted below √2 (the singular value of S)
        assert v.acceptable_epsilon == v.uncertified_epsilon == pytest.approx(np.sqrt(2))
        assert v.acceptable is True and "verdict: acceptable" in str(v)


def test_the_epsilon_thresholds_are_the_descent_condition():
    """Below √(min_j c_j) every error w in the range of S has ⟨Sᵀw, (S + E)ᵀw⟩ > 0, and
    just above it an E breaks that for some such w; from ‖S‖₂ = √(max_j c_j) on an E
    breaks it for every w."""
    rng = np.random.default_rng(10)
    sign = np.array([[1, 0], [0, -1], [1, 0], [1, 0.0]])  # c = (3, 1)
    lo, hi = 1.0, np.sqrt(3)
    for _ in range(2000):
        e = rng.normal(size=(4, 2))
        e *= 0.999 * lo / np.linalg.norm(e, 2)
        w = sign @ rng.normal(size=2)
        assert (sign.T @ w) @ ((sign + e).T @ w) > 0
    e = np.zeros((4, 2))
    e[1, 1] = 1.01  # ‖E‖₂ = 1.01 lo, and the error of control 2's only state
    w = sign @ [0.0, 1.0]
    assert (sign.T @ w) @ ((sign + e).T @ w) < 0
    e = -1.01 * sign  # ‖E‖₂ = 1.01 ‖S‖₂
    assert np.linalg.norm(e, 2) == pytest.approx(1.01 * hi)
    for _ in range(100):
        w = rng.normal(size=4)
        assert (sign.T @ w) @ ((sign + e).T @ w) < 0
    # the summary's verdicts: E off S's support leaves D = I, so ε = ‖E‖₂
    for off, verdict, ok in ((0.5, "acceptable", True), (1.2, "partly certified", False),
                             (2.0, "not certified", False)):  # fmt: skip
        e = np.zeros((4, 2))
        e[0, 1] = off
        v = validate_sign_matrix(np.tile(sign + e, (6, 3, 1, 1)), sign)
        assert v.epsilon == pytest.approx(off, rel=1e-12)
        assert (v.acceptable_epsilon, v.uncertified_epsilon) == pytest.approx((lo, hi))
        assert v.acceptable is ok and f"verdict: {verdict}" in v.summary() == str(v)
    per_h = validate_sign_matrix(np.tile(sign, (6, 3, 1, 1)), sign, per_horizon=True)
    assert per_h.acceptable is None and "does not apply" in per_h.summary()


# == (e) the protocol checks name what is wrong ============================================
class NoJacobians:
    dt, n_states, n_controls, n_noise = 0.1, 2, 1, 0

    def step(self, t, s, u, xi=None):
        return np.asarray(s, dtype=float)


class FloatSize(NoJacobians):
    n_states = 2.0

    def jacobians(self, states, controls, xi=None, t0=0.0):
        k = len(states)
        return np.zeros((k, 2, 2)), np.zeros((k, 2, 1))


class WrongShapes(FloatSize):
    n_states = 2

    def jacobians(self, states, controls, xi=None, t0=0.0):
        k = len(states)
        return np.zeros((k, 2, 2)), np.zeros((k, 1, 2))  # B transposed


class NoNoiseArgument(FloatSize):
    n_states = 2

    def step(self, t, s, u):
        return s


def check_message(obj, checker=check_system):
    with pytest.raises(TypeError) as info:
        checker(obj)
    return str(info.value)


def test_check_system_names_the_missing_member():
    msg = check_message(NoJacobians())
    assert msg.startswith("NoJacobians does not meet the fepg.systems.System protocol")
    problems = msg.splitlines()[1:]
    assert len(problems) == 1  # step and the sizes are fine
    assert problems[0].startswith("  - missing method jacobians(states, controls, xi=None, t0=0.0)")


def test_check_system_names_an_ill_typed_size_and_every_problem():
    msg = check_message(FloatSize())
    assert "n_states must be an int >= 1" in msg and "float 2.0" in msg
    both = type("Both", (FloatSize,), {"jacobians": None, "dt": -1.0})()
    lines = check_message(both).splitlines()[1:]
    assert len(lines) == 3  # dt, n_states, jacobians: all of them, one per line
    assert lines[0].startswith("  - dt must be a finite float > 0") and "-1.0" in lines[0]
    assert lines[1].startswith("  - n_states must be an int")
    assert lines[2].startswith("  - missing method jacobians")


def test_check_system_names_the_member_with_the_wrong_output_shape():
    msg = check_message(WrongShapes())
    assert "jacobians(states (3, 2), controls (3, 1)" in msg
    assert "B of shape (3, 2, 1), got shape (3, 1, 2)" in msg
    assert "step must accept step(t, s, u, xi=None)" in check_message(NoNoiseArgument())


class OwnFeatures:
    """φ = s* − s with the upright reference: d = n = 2, ∂φ/∂s = −I."""

    def __call__(self, t, s):
        return UPRIGHT - np.asarray(s, dtype=float)

    def targets(self, t):
        return np.broadcast_to(UPRIGHT, (*np.shape(t), 2)).copy()

    def state_jacobian(self, t=0.0, s=None):
        return -np.eye(2)


def test_check_feature_map():
    check_feature_map(OwnFeatures(), n_states=2)
    assert isinstance(OwnFeatures(), FeatureMap)
    check_feature_map(arm_tracking().features, n_states=4)  # the shipped features pass
    no_jac = type(
        "NoJac", (), {k: v for k, v in vars(OwnFeatures).items() if k != "state_jacobian"}
    )
    assert "missing method state_jacobian(t=0.0, s=None)" in check_message(
        no_jac(), check_feature_map
    )
    varies = type("Varies", (OwnFeatures,), {"state_jacobian_varies": 1})()
    assert "state_jacobian_varies must be a bool, got int 1" in check_message(
        varies, check_feature_map
    )
    with pytest.raises(TypeError, match=r"targets\(0.0\) must return shape \(3,\), got shape"):
        check_feature_map(OwnFeatures(), n_states=3)
    wide = type("Wide", (OwnFeatures,), {"state_jacobian": lambda self, t=0.0, s=None: np.eye(3)})
    with pytest.raises(TypeError, match=r"state_jacobian\(\) must return shape \(2, 2\)"):
        check_feature_map(wide())


# == (f) bad input ==========================================================================
def bad_cases():
    s, u, drift, diffusion = pendulum_expressions()
    other = ca.SX.sym("k")
    mx = ca.MX.sym("m", 2)
    f2 = ca.Function("f2", [s], [ca.vertcat(s[1], -s[0])])  # takes no control
    return [
        ("state matrix", dict(state=ca.SX.sym("s", 2, 2)), ValueError, r"state must be a column"),
        ("state expression", dict(state=2 * s), ValueError, r"state must hold only symbols"),
        ("state numpy", dict(state=np.zeros(2)), TypeError, r"state must be a casadi.SX"),
        ("control MX", dict(control=ca.MX.sym("u")), TypeError, r"control must be a casadi.SX"),
        ("control empty", dict(control=ca.SX.sym("u", 0)), ValueError, r"control must be a col"),
        ("shared symbol", dict(control=s[1]), ValueError, r"in both state and control"),
        ("free symbol", dict(drift=drift * other), ValueError, r"drift depends on symbols .*: k"),
        (
            "drift shape",
            dict(drift=drift.T),
            ValueError,
            r"drift must have shape \(n, 1\) = \(2, 1\), got shape \(1, 2\)",
        ),
        ("drift mixed", dict(drift=ca.vertcat(mx[1], mx[0])), TypeError, r"drift is a casadi.MX"),
        ("drift type", dict(drift="x"), TypeError, r"drift must be a casadi.SX expression"),
        (
            "drift Function",
            dict(drift=f2),
            ValueError,
            r"drift must be a casadi.Function of \(state, control\)",
        ),
        (
            "diffusion shape",
            dict(diffusion=diffusion.T),
            ValueError,
            r"diffusion must have shape \(n, m_noise\) = \(2, m_noise\)",
        ),
        (
            "diffusion on u",
            dict(diffusion=diffusion * u),
            ValueError,
            r"diffusion must not depend on control",
        ),
        ("dt zero", dict(dt=0.0), ValueError, r"dt must be finite and > 0, got 0.0"),
        ("dt negative", dict(dt=-0.01), ValueError, r"dt must be finite and > 0"),
        ("dt string", dict(dt="0.01"), ValueError, r"dt must be finite and > 0"),
        (
            "integrator",
            dict(integrator="rk4"),
            ValueError,
            r"integrator must be one of \('euler', 'semi_implicit'\), got 'rk4'",
        ),
        (
            "semi-implicit",
            dict(integrator="semi_implicit", drift=ca.vertcat(2 * s[1], drift[1])),
            ValueError,
            r"drift\[0\] = .* is not state\[1\]",
        ),
        (
            "semi-implicit noise",
            dict(integrator="semi_implicit", diffusion=ca.vertcat(0.1, 0.1)),
            ValueError,
            r"diffusion\[:1, :\] = .* is not zero",
        ),
        (
            "params alone",
            dict(parameters=lambda t: t[:, None]),
            ValueError,
            r"parameters .* without params",
        ),
        (
            "params without values",
            dict(params=ca.SX.sym("r")),
            TypeError,
            r"params needs parameters",
        ),
        ("name", dict(name="my pendulum"), ValueError, r"name must be a CasADi name"),
        ("state_names", dict(state_names=("theta",)), ValueError, r"state_names must hold 2 names"),
    ], (s, u, drift, diffusion)


CASES, SYMBOLS = bad_cases()


@pytest.mark.parametrize(("label", "change", "error", "match"), CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_refused_naming_the_argument(label, change, error, match):
    s, u, drift, diffusion = SYMBOLS
    kwargs = dict(state=s, control=u, drift=drift, diffusion=diffusion, dt=DT)
    kwargs.update(change)
    with pytest.raises(error, match=match):
        casadi_system(**kwargs)


def test_parameters_output_is_checked():
    s, u, rho = ca.SX.sym("s", 2), ca.SX.sym("u"), ca.SX.sym("rho", 2)
    drift = ca.vertcat(s[1], rho[0] * u + rho[1])
    sys_ = casadi_system(s, u, drift, dt=DT, params=rho, parameters=lambda t: np.ones((1, 3)))
    with pytest.raises(ValueError, match=r"parameters must return an array of shape \(4, 2\)"):
        sys_.step(np.zeros(4), np.zeros((4, 2)), np.zeros((4, 1)))
