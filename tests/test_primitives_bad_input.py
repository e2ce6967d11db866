"""Bad input to ``fepg.primitives`` raises a clear ValueError that names the argument.

Each case also checks that a rejected assignment leaves the primitive as it was.
"""

import warnings

import numpy as np
import pytest

from fepg.primitives import LimitCycle, PointAttractor

T = np.linspace(0.0, 1.0, 21)
Y = np.linspace(0.0, 1.0, 21) ** 2


# -- θ --------------------------------------------------------------------------
@pytest.mark.parametrize("cls", [PointAttractor, LimitCycle])
@pytest.mark.parametrize("shape", [(5,), (7,), (0,), (2, 2, 2), (3, 3)])
def test_theta_of_the_wrong_size(cls, shape):
    prim = cls(3, 2)
    theta = np.arange(6.0)
    prim.set_params(theta)
    with pytest.raises(
        ValueError, match=r"theta must have shape \(6,\) or \(n_dofs, n_basis\) = \(2, 3\)"
    ):
        prim.set_params(np.zeros(shape))
    with pytest.raises(ValueError, match=r"theta must have shape \(6,\)"):
        prim.theta = np.zeros(shape)
    np.testing.assert_array_equal(prim.get_params(), theta)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_theta_not_finite(bad):
    pa = PointAttractor(3)
    theta = np.ones(3)
    theta[1] = bad
    with pytest.raises(ValueError, match=r"theta contains NaN or inf"):
        pa.set_params(theta)
    np.testing.assert_array_equal(pa.get_params(), 0.0)


def test_theta_transposed_is_rejected():
    pa = PointAttractor(3, 2, goal=[1.0, 2.0])
    with pytest.raises(ValueError, match=r"theta"):
        pa.set_params(np.arange(6.0).reshape(3, 2))


# -- time constant, amplitude, gains, basis ---------------------------------------
@pytest.mark.parametrize("cls", [PointAttractor, LimitCycle])
@pytest.mark.parametrize("tau", [0.0, -1.0, np.nan, np.inf])
def test_non_positive_tau(cls, tau):
    with pytest.raises(ValueError, match=r"tau must be finite and > 0"):
        cls(3, tau=tau)
    prim = cls(3, tau=0.5)
    with pytest.raises(ValueError, match=r"tau must be finite and > 0"):
        prim.tau = tau
    assert prim.tau == 0.5


@pytest.mark.parametrize("r", [0.0, -0.5, np.nan, np.inf])
def test_non_positive_amplitude(r):
    with pytest.raises(ValueError, match=r"amplitude must be finite and > 0"):
        LimitCycle(3, amplitude=r)
    lc = LimitCycle(3, amplitude=2.0)
    with pytest.raises(ValueError, match=r"amplitude must be finite and > 0"):
        lc.amplitude = r
    assert lc.amplitude == 2.0


@pytest.mark.parametrize("cls", [PointAttractor, LimitCycle])
@pytest.mark.parametrize("n_basis", [0, -3, 2.5, True, "10"])
def test_bad_n_basis(cls, n_basis):
    with pytest.raises(ValueError, match=r"n_basis must be an int >= 1"):
        cls(n_basis)


@pytest.mark.parametrize("cls", [PointAttractor, LimitCycle])
@pytest.mark.parametrize("n_dofs", [0, -1, 1.0, True])
def test_bad_n_dofs(cls, n_dofs):
    with pytest.raises(ValueError, match=r"n_dofs must be an int >= 1"):
        cls(3, n_dofs)


@pytest.mark.parametrize(
    ("cls", "kwargs", "match"),
    [
        (PointAttractor, {"alpha": 0.0}, r"alpha must be finite and > 0"),
        (PointAttractor, {"alpha": -1.0}, r"alpha must be finite and > 0"),
        (PointAttractor, {"alpha_z": 0.0}, r"alpha_z must be finite and > 0"),
        (LimitCycle, {"alpha_z": -25.0}, r"alpha_z must be finite and > 0"),
        (PointAttractor, {"beta_z": -1.0}, r"beta_z must be finite and > 0"),
        (LimitCycle, {"mu": 0.0}, r"mu must be finite and > 0"),
        (PointAttractor, {"overlap": 1.0}, r"overlap must lie in \(0, 1\)"),
        (LimitCycle, {"overlap": 0.0}, r"overlap must lie in \(0, 1\)"),
        (PointAttractor, {"scaling": "goals"}, r"scaling must be 'goal', 'none' or amplitudes"),
    ],
)
def test_bad_gains_and_options(cls, kwargs, match):
    with pytest.raises(ValueError, match=match):
        cls(3, **kwargs)


# -- DOF shapes -------------------------------------------------------------------
@pytest.mark.parametrize("cls", [PointAttractor, LimitCycle])
@pytest.mark.parametrize("value", [[1.0, 2.0, 3.0], [1.0], [[1.0, 2.0]], [1.0, np.nan]])
def test_goal_of_the_wrong_shape(cls, value):
    match = r"goal (must be a scalar or have shape \(2,\)|contains NaN)"
    with pytest.raises(ValueError, match=match):
        cls(3, 2, goal=value)
    prim = cls(3, 2, goal=[1.0, 2.0], start=[0.0, 0.0])
    with pytest.raises(ValueError, match=match):
        prim.goal = value
    np.testing.assert_array_equal(prim.goal, [1.0, 2.0])


@pytest.mark.parametrize("cls", [PointAttractor, LimitCycle])
def test_start_of_the_wrong_shape(cls):
    match = r"start must be a scalar or have shape \(2,\) \(one per DOF\), got shape \(3,\)"
    with pytest.raises(ValueError, match=match):
        cls(3, 2, goal=[1.0, 2.0], start=[0.0, 0.0, 0.0])
    prim = cls(3, 2, goal=[1.0, 2.0], start=[0.0, 0.0])
    with pytest.raises(ValueError, match=match):
        prim.start = [0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match=r"start must be a scalar or have shape \(2,\)"):
        prim.reset(y0=[0.0, 0.0, 0.0])  # reset's y0 becomes the start
    with pytest.raises(ValueError, match=r"dy0 must be a scalar or have shape \(2,\)"):
        prim.reset(dy0=[0.0, 0.0, 0.0])
    np.testing.assert_array_equal(prim.start, [0.0, 0.0])


def test_scaling_of_the_wrong_shape():
    with pytest.raises(ValueError, match=r"scaling must be a scalar or have shape \(2,\)"):
        PointAttractor(3, 2, goal=[1.0, 2.0], scaling=[1.0, 2.0, 3.0])


def test_v0_of_the_wrong_shape():
    lc = LimitCycle(3)
    with pytest.raises(ValueError, match=r"v0"):
        lc.v0 = np.array([1.0, 0.0, 0.0])
        lc.reset()


# -- exploration -------------------------------------------------------------------
@pytest.mark.parametrize("cls", [PointAttractor, LimitCycle])
@pytest.mark.parametrize("shape", [(6,), (5, 5), (6, 5), (1, 6, 6), (3, 3)])
def test_exploration_covariance_of_the_wrong_shape(cls, shape):
    match = r"exploration must be a std \(scalar\) or a covariance of shape \(6, 6\)"
    with pytest.raises(ValueError, match=match):
        cls(3, 2, goal=[1.0, 2.0], exploration=np.ones(shape))
    prim = cls(3, 2, goal=[1.0, 2.0], exploration=0.5)
    with pytest.raises(ValueError, match=match):
        prim.exploration = np.ones(shape)
    np.testing.assert_allclose(prim.exploration, 0.25 * np.eye(6))


@pytest.mark.parametrize(
    "cov",
    [
        np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),  # not symmetric
        -np.eye(3),  # negative definite
        np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),  # indefinite
        np.full((3, 3), np.nan),
    ],
)
def test_exploration_covariance_not_psd(cov):
    with pytest.raises(ValueError, match=r"exploration covariance must be symmetric positive"):
        PointAttractor(3, exploration=cov)


@pytest.mark.parametrize("sigma", [-0.1, np.nan, np.inf])
def test_exploration_std_not_positive(sigma):
    with pytest.raises(ValueError, match=r"exploration must be finite and > 0"):
        PointAttractor(3, exploration=sigma)


# -- demonstrations ---------------------------------------------------------------
@pytest.mark.parametrize(
    "t",
    [
        T[::-1],  # decreasing
        np.concatenate([[0.0, 0.1, 0.1], np.linspace(0.2, 1.0, 18)]),  # repeated time
        np.concatenate([[0.0, 0.2, 0.1], np.linspace(0.3, 1.0, 18)]),  # one step back
        np.concatenate([[0.0, np.nan], np.linspace(0.1, 1.0, 19)]),
    ],
)
def test_demo_times_not_increasing(t):
    with pytest.raises(ValueError, match=r"\bt must be finite and strictly increasing"):
        PointAttractor(5).fit(t, 1.0 + Y)
    with pytest.raises(ValueError, match=r"\bt must be finite and strictly increasing"):
        LimitCycle(5).fit(t, Y, 1.0)


def test_demo_too_short_or_mismatched():
    with pytest.raises(ValueError, match=r"\bt must be a 1-d array of at least 3 times"):
        PointAttractor(5).fit(T[:2], Y[:2])
    with pytest.raises(ValueError, match=r"\by must have shape \(T,\) or \(T, D\) with T=21"):
        PointAttractor(5).fit(T, Y[:-1])
    with pytest.raises(ValueError, match=r"\by has 1 DOFs, the primitive has 2"):
        PointAttractor(5, 2).fit(T, Y)
    with pytest.raises(ValueError, match=r"\by has 2 DOFs, the primitive has 1"):
        LimitCycle(5).fit(T, np.column_stack([Y, Y]), 1.0)
    with pytest.raises(ValueError, match=r"yd must have the shape of y"):
        PointAttractor(5).fit(T, Y, np.ones((21, 2)), np.ones((21, 2)))
    with pytest.raises(ValueError, match=r"demonstration contains NaN or inf"):
        PointAttractor(5).fit(T, np.r_[Y[:-1], np.nan])


def test_demo_velocity_of_the_wrong_length():
    with pytest.raises(ValueError, match=r"yd"):
        PointAttractor(5).fit(T, Y, np.ones(20))


@pytest.mark.parametrize("frequency", [0.0, -1.0, np.nan])
def test_limit_cycle_fit_bad_frequency(frequency):
    with pytest.raises(ValueError, match=r"frequency must be finite and > 0"):
        LimitCycle(5).fit(T, Y, frequency)


def test_point_fit_negative_regularization():
    with pytest.raises(ValueError, match=r"regularization must be finite and >= 0"):
        PointAttractor(5).fit(T, Y, regularization=-1.0)


def test_limit_cycle_fit_negative_regularization():
    with pytest.raises(ValueError, match=r"regularization must be finite and >= 0"):
        LimitCycle(5).fit(T, np.cos(2 * np.pi * T), 1.0, regularization=-1.0)


# -- zero forcing scale: a warning, not an error ------------------------------------
def test_goal_equal_to_start_warns_with_goal_scaling():
    with pytest.warns(UserWarning, match=r"forcing scale of DOF\(s\) \[0\] is 0"):
        PointAttractor(3, goal=0.5, start=0.5)
    pa = PointAttractor(3, 2, goal=[1.0, 2.0], start=[0.0, 0.0])
    with pytest.warns(UserWarning, match=r"forcing scale of DOF\(s\) \[1\] is 0"):
        pa.goal = [1.0, 0.0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        PointAttractor(3, goal=0.5, start=0.5, scaling="none")  # no warning
