"""fepg.plot's PGSD helpers: sign-matrix validation and learning curves, drawn headless."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from _plotting import save

from fepg.gradients import validate_sign_matrix
from fepg.plot import plot_learning_curves, plot_sign_validation
from fepg.systems import multi_step_jacobians
from fepg.tasks import ARM_SIGN_MATRIX, arm_tracking

S_ARM = ARM_SIGN_MATRIX


pytestmark = pytest.mark.usefixtures("no_show_and_close")  # see conftest.py


@pytest.fixture(scope="module")
def arm_jacobians():
    """Exact H = 5 Jacobians of the arm along 200 steps of its reference."""
    task = arm_tracking()
    t = task.dt * np.arange(200)
    a, b = task.system.jacobians(task.targets(200)[:-1], task.feedforward(t))
    return t, multi_step_jacobians(a, b, 5)


def images(ax):
    return [im for im in ax.get_images() if not im.get_label().startswith("_")]


@pytest.mark.parametrize("per_horizon", [False, True])
def test_plot_sign_validation_png(tmp_path, arm_jacobians, per_horizon):
    t, jac = arm_jacobians
    v = validate_sign_matrix(jac, S_ARM, per_horizon=per_horizon)
    fig = plot_sign_validation(
        v, jac, S_ARM, t=t, state_names=["q1", "q2", "dq1", "dq2"], control_names=["τ1", "τ2"]
    )
    save(fig, tmp_path / f"sign_{per_horizon}.png")
    heat = fig.axes[:2]
    for col, ax in enumerate(heat):
        (im,) = images(ax)
        data = np.ma.getdata(im.get_array())
        assert data.shape == (4 * 5, 200)  # (state, h) rows x time
        d = v.scale if v.scale.ndim == 1 else v.scale[2]
        # row (state 0, h = 2) holds D⁻¹ J[t, 2, 0, col]
        np.testing.assert_allclose(data[2], jac[:, 2, 0, col] / d[0])
        (strip,) = [im for ax2 in ax.child_axes for im in ax2.get_images()]
        np.testing.assert_array_equal(np.ravel(strip.get_array()), np.repeat(S_ARM[:, col], 5))
    norm_ax = fig.axes[2]
    lines = [ln for ln in norm_ax.get_lines() if ln.get_label().startswith("‖E‖")]
    assert len(lines) == 5
    np.testing.assert_allclose(lines[3].get_ydata(), v.norms[:, 3])
    np.testing.assert_allclose(lines[0].get_xdata(), t)


def test_plot_sign_validation_into_given_axes_and_nan(tmp_path, arm_jacobians):
    _, jac = arm_jacobians
    jac = jac.copy()
    jac[-3:] = np.nan  # beyond the trajectory's end, as multi_step_jacobians fills
    v = validate_sign_matrix(jac, S_ARM)
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), layout="constrained")
    assert plot_sign_validation(v, jac, S_ARM, axes=axes) is fig
    save(fig, tmp_path / "given.png")
    assert images(axes[0])[0].get_array().mask[:, -1].all()


def test_plot_sign_validation_bad_input(arm_jacobians):
    _, jac = arm_jacobians
    v = validate_sign_matrix(jac, S_ARM)
    with pytest.raises(ValueError, match="shape"):
        plot_sign_validation(v, jac[0], S_ARM)
    with pytest.raises(ValueError, match="sign"):
        plot_sign_validation(v, jac, S_ARM[:3])
    with pytest.raises(ValueError, match="norms"):
        plot_sign_validation(v, jac[:50], S_ARM)
    with pytest.raises(ValueError, match="t must"):
        plot_sign_validation(v, jac, S_ARM, t=np.arange(3))
    _, axes = plt.subplots(2, 1)
    with pytest.raises(ValueError, match="m \\+ 1"):
        plot_sign_validation(v, jac, S_ARM, axes=axes)


def test_plot_learning_curves_png(tmp_path):
    rng = np.random.default_rng(0)
    steps = np.arange(2000)
    records = {
        "PD": 25e-4 * np.exp(0.1 * rng.standard_normal((10, 2000))),
        "PGSD": (3e-4 + 20e-4 * np.exp(-steps / 300))
        * np.exp(0.1 * rng.standard_normal((10, 2000))),
        "TV-LQR": 3e-4 * np.exp(0.1 * rng.standard_normal(2000)),  # one run: no band
    }
    ax = plot_learning_curves(records, bin_size=50, dt=0.008)
    save(ax.figure, tmp_path / "curves.png")
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert set(records) <= set(lines)
    np.testing.assert_allclose(lines["PD"].get_xdata()[:2], [25 * 0.008, 75 * 0.008])
    want = records["PGSD"][:, :50].mean(1).mean()
    assert lines["PGSD"].get_ydata()[0] == pytest.approx(want)
    assert len(ax.collections) == 2  # bands for the two multi-run methods
    assert ax.get_yscale() == "log"
    # the band holds the mean of each bin
    band = ax.collections[1].get_paths()[0].vertices
    assert band[:, 1].min() < lines["PGSD"].get_ydata().min()


def test_plot_learning_curves_given_axes_linear_and_bad_input(tmp_path):
    _, ax = plt.subplots()
    out = plot_learning_curves(
        {"a": np.ones((3, 100)), "b": np.linspace(2, 1, 100)}, ax=ax, log=False
    )
    assert out is ax
    assert ax.get_yscale() == "linear"
    assert len(ax.get_lines()[0].get_xdata()) == 100
    with pytest.raises(ValueError, match="non-empty"):
        plot_learning_curves({})
    with pytest.raises(ValueError, match="bin_size"):
        plot_learning_curves({"a": np.ones(10)}, bin_size=0)
    with pytest.raises(ValueError, match="N >= bin_size"):
        plot_learning_curves({"a": np.ones(10)}, bin_size=20)
    with pytest.raises(ValueError, match="level"):
        plot_learning_curves({"a": np.ones(10)}, level=1.5)
