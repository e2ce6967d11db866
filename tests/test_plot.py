"""fepg.plot: each helper draws headless, writes a readable PNG and plots the data it was given."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from _plotting import save

from fepg.plot import plot_basis, plot_demo_fit, plot_trajectories
from fepg.primitives import LimitCycle, PointAttractor

pytestmark = pytest.mark.usefixtures("no_show_and_close")  # see conftest.py


def path_lines(ax):
    return [ln for ln in ax.get_lines() if ln.get_label().startswith("_path ")]


def mean_line(ax, prefix):
    (line,) = [ln for ln in ax.get_lines() if ln.get_label().startswith(prefix)]
    return line


def min_jerk_demo(n=120, duration=1.5):
    t = np.linspace(0.0, duration, n)
    s = t / duration
    y = 10 * s**3 - 15 * s**4 + 6 * s**5 + 0.4 * np.sin(2 * np.pi * s) * np.sin(np.pi * s) ** 2
    return t, y


@pytest.fixture
def point_rollouts():
    dmp = PointAttractor(10, n_dofs=2, goal=[1.0, -0.5], exploration=1.0)
    paths = dmp.rollout(np.linspace(0.0, 1.0, 201), 30, seed=3)
    return dmp, paths


def test_plot_trajectories_point_attractor_png(tmp_path, point_rollouts):
    dmp, paths = point_rollouts
    fig = plot_trajectories(dmp, paths, max_paths=10)
    assert len(fig.axes) == 3
    assert [ax.get_ylabel() for ax in fig.axes] == ["position y₀", "velocity ẏ₀", "phase x"]
    assert fig.axes[-1].get_xlabel() == "time t"
    save(fig, tmp_path / "trajectories_point.png")


def test_plot_trajectories_lines_are_the_paths(point_rollouts):
    dmp, paths = point_rollouts
    fig = plot_trajectories(dmp, paths, dof=1, max_paths=7)
    ax_y, ax_v, ax_x = fig.axes
    y = dmp.positions(paths)[:, :, 1]
    yd = dmp.velocities(paths)[:, :, 1]
    for ax, values in ((ax_y, y), (ax_v, yd), (ax_x, paths.x[:, :, 0])):
        lines = path_lines(ax)
        assert len(lines) == 7
        for i, line in enumerate(lines):
            np.testing.assert_array_equal(line.get_xdata(), paths.t)
            np.testing.assert_array_equal(line.get_ydata(), values[i])
    np.testing.assert_allclose(mean_line(ax_y, "y: mean of 30").get_ydata(), y.mean(axis=0))
    np.testing.assert_allclose(mean_line(ax_v, "ẏ: mean of 30").get_ydata(), yd.mean(axis=0))
    goal = mean_line(ax_y, "goal")
    np.testing.assert_array_equal(goal.get_ydata(), [-0.5, -0.5])


def test_plot_trajectories_single_path_and_given_axes():
    dmp = PointAttractor(5)
    paths = dmp.rollout(np.linspace(0.0, 1.0, 101))
    fig, axes = plt.subplots(3, 1)
    assert plot_trajectories(dmp, paths, axes=axes) is fig
    assert not path_lines(axes[0])
    np.testing.assert_array_equal(
        mean_line(axes[0], "y: the path").get_ydata(), dmp.positions(paths)[0, :, 0]
    )
    with pytest.raises(ValueError, match="needs 3 axes"):
        plot_trajectories(dmp, paths, axes=axes[:2])
    with pytest.raises(ValueError, match="dof"):
        plot_trajectories(dmp, paths, dof=1)


def test_plot_trajectories_limit_cycle_png(tmp_path):
    lc = LimitCycle(12, start=0.3, exploration=0.2)
    paths = lc.rollout(np.linspace(0.0, 2.5, 801), 12, seed=1)
    fig = plot_trajectories(lc, paths)
    ax_y, _, ax_phi, ax_v = fig.axes
    assert ax_phi.get_ylabel() == "phase φ mod 2π"
    np.testing.assert_array_equal(path_lines(ax_y)[4].get_ydata(), lc.positions(paths)[4, :, 0])
    phi = mean_line(ax_phi, "φ: mean").get_ydata()
    finite = np.isfinite(phi)
    assert 0 < (~finite).sum() <= 3  # one break per wrap (2.5 s / period 1 s)
    np.testing.assert_allclose(phi[finite], np.mod(paths.x[0, :, 0], 2 * np.pi)[finite])
    assert [ln.get_label() for ln in ax_v.get_legend().get_lines()] == ["v₁", "v₂"]
    save(fig, tmp_path / "trajectories_limit_cycle.png")


def test_plot_basis_point_attractor_png(tmp_path):
    dmp = PointAttractor(8, tau=2.0)
    t = np.linspace(0.0, 2.0, 300)
    ax = plot_basis(dmp, t)
    lines = ax.get_lines()
    assert len(lines) == 8 + 1  # eight features and the phase
    phase = dmp.phase(t)
    features = dmp.features(phase[:, None])
    for i in range(8):
        np.testing.assert_array_equal(lines[i].get_xdata(), t)
        np.testing.assert_allclose(lines[i].get_ydata(), features[:, i])
    np.testing.assert_allclose(lines[-1].get_ydata(), phase)
    save(ax.figure, tmp_path / "basis_point.png")


def test_plot_basis_limit_cycle_over_phase_png(tmp_path):
    lc = LimitCycle(10)
    fig, ax = plt.subplots()
    assert plot_basis(lc, ax=ax) is ax
    lines = ax.get_lines()
    assert len(lines) == 10
    phi = lines[0].get_xdata()
    assert phi[0] == 0.0 and phi[-1] < 2 * np.pi
    total = np.sum([ln.get_ydata() for ln in lines], axis=0)
    np.testing.assert_allclose(total, 1.0)  # normalised: they sum to one at every φ
    save(fig, tmp_path / "basis_limit_cycle.png")


def test_plot_demo_fit_point_attractor_png(tmp_path):
    t, y = min_jerk_demo()
    dmp = PointAttractor(25).fit(t, y)
    theta = dmp.get_params()
    ax = plot_demo_fit(dmp, t, y)
    np.testing.assert_array_equal(dmp.get_params(), theta)  # the primitive is not modified
    demo = mean_line(ax, "demonstration")
    rep = mean_line(ax, "reproduction")
    np.testing.assert_array_equal(demo.get_xdata(), t)
    np.testing.assert_array_equal(demo.get_ydata(), y)
    assert rep.get_xdata()[0] == t[0] and rep.get_xdata()[-1] == pytest.approx(t[-1])
    np.testing.assert_allclose(
        rep.get_ydata(), np.interp(rep.get_xdata(), t, y), atol=0.02
    )  # a good fit reproduces the demonstration
    save(ax.figure, tmp_path / "demo_fit_point.png")


def test_plot_demo_fit_limit_cycle_two_dofs_ignores_exploration(tmp_path):
    t = np.linspace(0.0, 0.5, 100, endpoint=False)
    y = np.column_stack(
        [np.sin(4 * np.pi * t) + 0.3 * np.cos(8 * np.pi * t), np.cos(4 * np.pi * t)]
    )
    lc = LimitCycle(20, n_dofs=2, exploration=5.0).fit(t, y, frequency=2.0)
    ax = plot_demo_fit(lc, t, y, method="euler")
    assert lc.exploration is not None
    labels = [ln.get_label() for ln in ax.get_lines()]
    assert labels == [
        "demonstration (DOF 0)",
        "reproduction (DOF 0)",
        "demonstration (DOF 1)",
        "reproduction (DOF 1)",
    ]
    for d in range(2):
        rep = mean_line(ax, f"reproduction (DOF {d})")
        np.testing.assert_allclose(
            rep.get_ydata(), np.interp(rep.get_xdata(), t, y[:, d]), atol=0.05
        )
    save(ax.figure, tmp_path / "demo_fit_limit_cycle.png")


def test_plot_rejects_wrong_inputs(point_rollouts):
    dmp, paths = point_rollouts
    with pytest.raises(TypeError, match="PointAttractor or a LimitCycle"):
        plot_basis(object())
    with pytest.raises(ValueError, match=r"paths\.x must have shape"):
        plot_trajectories(LimitCycle(5, n_dofs=2), paths)
    with pytest.raises(ValueError, match="y_demo must have shape"):
        plot_demo_fit(dmp, np.linspace(0, 1, 5), np.zeros(5))
