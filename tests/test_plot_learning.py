"""fepg.plot's learning-run figures (what ``fepg run`` writes): each returns a Figure whose
axes, labels and lines are the data given, and draws headless into a readable PNG."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from _plotting import save
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure

from fepg.plot import (
    plot_jump_shifts,
    plot_lq_rollouts,
    plot_metric_curve,
    plot_primitive_rollouts,
    plot_tracking_laps,
)
from fepg.tasks import (
    arm_tracking,
    jump_task,
    linear_quadratic_task,
    rhythmic_task,
    via_point_task,
)
from fepg.train import JumpSignRule, run_online

pytestmark = pytest.mark.usefixtures("no_show_and_close")  # see conftest.py


def labels(ax):
    return [line.get_label() for line in ax.get_lines()]


def bands(ax):
    return [c for c in ax.collections if isinstance(c, PolyCollection)]


# -- the learning curve --------------------------------------------------------------------


@pytest.fixture(scope="module")
def jump_run():
    task = jump_task(n_train=30, n_test=60, seed=0)
    rule = JumpSignRule(step_size=0.002)
    return task, run_online(rule, task, task.theta0, n_steps=len(task.train_states), seed=1)


def test_metric_curve_draws_the_results_costs(tmp_path, jump_run):
    _, result = jump_run
    x = result.history["steps"]
    fig = plot_metric_curve(
        x, result.costs, xlabel="trials", ylabel="failure", title="the run", log=True
    )
    assert isinstance(fig, Figure)
    (ax,) = fig.axes
    (line,) = ax.get_lines()
    np.testing.assert_array_equal(line.get_xdata(), x)
    np.testing.assert_array_equal(line.get_ydata(), result.costs)
    assert (line.get_marker(), line.get_linestyle()) == ("o", "-")
    assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_title()) == ("trials", "failure", "the run")
    assert 0 in result.costs and ax.get_yscale() == "linear"  # a zero cost: no log axis
    save(fig, tmp_path / "curve.png")


def test_metric_curve_is_logarithmic_when_every_finite_value_is_positive():
    y = np.array([1.0, 0.3, np.nan, 0.01, np.inf])
    fig = plot_metric_curve(np.arange(5), y, xlabel="x", ylabel="y")
    ax = fig.axes[0]
    assert ax.get_yscale() == "log" and ax.get_title() == ""
    np.testing.assert_array_equal(ax.get_lines()[0].get_ydata(), y)
    linear = plot_metric_curve([0, 1], [1, 2], xlabel="x", ylabel="y", log=False)
    assert linear.axes[0].get_yscale() == "linear"


def test_metric_curve_draws_into_the_axes_given_and_checks_shapes():
    fig, (left, right) = plt.subplots(1, 2)
    assert plot_metric_curve([0, 1, 2], [3, 2, 1], xlabel="x", ylabel="y", ax=right) is fig
    assert len(right.get_lines()) == 1 and not left.get_lines()
    with pytest.raises(ValueError, match=r"same length \(M,\)"):
        plot_metric_curve([0, 1, 2], [3, 2], xlabel="x", ylabel="y")
    with pytest.raises(ValueError, match="1-d"):
        plot_metric_curve(np.zeros((2, 2)), np.zeros((2, 2)), xlabel="x", ylabel="y")


# -- movement primitives ---------------------------------------------------------------


def test_primitive_rollouts_of_the_via_point_task(tmp_path):
    task = via_point_task(p_star=0.5, t_star=0.4)
    rng = np.random.default_rng(0)
    theta0, theta = np.zeros(task.n_params), 300 * rng.standard_normal(task.n_params)
    y = task.primitive.y_index.start
    expected = [task.noiseless_paths(th).x[0, :, y] for th in (theta0, theta)]
    fig = plot_primitive_rollouts(task, theta0, theta)
    (ax,) = fig.axes
    assert labels(ax) == ["θ₀", "learned θ", "via point p*"]
    for line, values in zip(ax.get_lines()[:2], expected, strict=True):
        np.testing.assert_array_equal(line.get_xdata(), task.t)
        np.testing.assert_array_equal(line.get_ydata(), values)
    via = ax.get_lines()[2]
    assert (list(via.get_xdata()), list(via.get_ydata())) == ([0.4], [0.5])
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("t [s]", "y")
    assert ax.get_title() == "via point: noiseless rollouts"
    assert [t.get_text() for t in ax.get_legend().get_texts()] == labels(ax)
    save(fig, tmp_path / "trajectories_via.png")


def test_primitive_rollouts_of_the_rhythmic_task_draw_its_target():
    task = rhythmic_task(frequency=0.5, periods=1.0)
    theta = np.linspace(-1.0, 1.0, task.n_params)
    fig = plot_primitive_rollouts(task, np.zeros(task.n_params), theta)
    ax = fig.axes[0]
    assert labels(ax) == ["θ₀", "learned θ", "cos(ωt)"]
    target = ax.get_lines()[2]
    np.testing.assert_allclose(target.get_ydata(), np.cos(2 * np.pi * 0.5 * task.t))
    y = task.primitive.y_index.start
    np.testing.assert_array_equal(
        ax.get_lines()[1].get_ydata(), task.noiseless_paths(theta).x[0, :, y]
    )
    assert ax.get_title() == "rhythmic: noiseless rollouts"


# -- tracking ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def arm():
    return arm_tracking("pd")


def test_tracking_laps_draw_the_reference_and_both_rollouts(tmp_path, arm):
    theta = 1.3 * arm.theta0
    n_steps, seed = 60, 3
    fig = plot_tracking_laps(arm, arm.theta0, theta, n_steps=n_steps, seed=seed)
    assert len(fig.axes) == 2
    t = arm.dt * np.arange(n_steps + 1)
    ref = arm.targets(n_steps)
    runs = [arm.rollout(th, n_steps, seed=seed).states for th in (arm.theta0, theta)]
    for i, ax in enumerate(fig.axes):
        assert labels(ax) == ["reference", "θ₀ (PD)", "learned θ"]
        for line in ax.get_lines():
            np.testing.assert_array_equal(line.get_xdata(), t)
        drawn = [line.get_ydata() for line in ax.get_lines()]
        np.testing.assert_array_equal(drawn[0], ref[:, i])
        np.testing.assert_array_equal(drawn[1], runs[0][:, i])
        np.testing.assert_array_equal(drawn[2], runs[1][:, i])
        assert (ax.get_xlabel(), ax.get_ylabel()) == ("t [s]", arm.system.state_names[i])
        assert ax.get_title() == "arm: one lap, same noise"
    save(fig, tmp_path / "trajectories_arm.png")


def test_tracking_laps_default_to_one_lap_and_take_states_labels_and_axes(arm):
    fig = plot_tracking_laps(arm, arm.theta0, arm.theta0)
    assert fig.axes[0].get_lines()[0].get_xdata().size == arm.lap_steps + 1
    given, (a, b) = plt.subplots(1, 2)
    out = plot_tracking_laps(
        arm, arm.theta0, arm.theta0, n_steps=10, states=(3, 1), labels=("a", "b"), axes=[a, b]
    )
    assert out is given
    assert [a.get_ylabel(), b.get_ylabel()] == ["dq2", "q2"]
    assert labels(a) == ["reference", "a", "b"]
    with pytest.raises(ValueError, match=r"indices in \[0, 4\)"):
        plot_tracking_laps(arm, arm.theta0, arm.theta0, n_steps=10, states=(4,))
    with pytest.raises(ValueError, match="one Axes per state"):
        plot_tracking_laps(arm, arm.theta0, arm.theta0, n_steps=10, axes=[a])


# -- the jump toy --------------------------------------------------------------------------


def test_jump_shifts_are_the_policies_on_the_sorted_test_states(tmp_path, jump_run):
    task, result = jump_run
    fig = plot_jump_shifts(task, task.theta0, result.theta, n_states=40)
    (ax,) = fig.axes
    shown = task.test_states[:40]
    band = task.toy.success_band(shown)
    order = np.argsort(band.mean(1))
    phi = task.toy.features(shown)[order]
    assert labels(ax) == ["θ₀", "learned θ"]
    for line, th in zip(ax.get_lines(), (task.theta0, result.theta), strict=True):
        np.testing.assert_array_equal(line.get_xdata(), np.arange(40))
        np.testing.assert_allclose(line.get_ydata(), 100 * phi @ th)
    (shade,) = bands(ax)
    assert shade.get_label() == "shifts that land (noise-free)"
    assert ax.get_title() == "jump: commanded shifts on 40 unseen states"
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("test state (sorted)", "weight shift u [cm]")
    save(fig, tmp_path / "trajectories_jump.png")


# -- the linear-quadratic problem ----------------------------------------------------------


def test_lq_rollouts_draw_the_median_state_of_each_gain(tmp_path):
    lq = linear_quadratic_task()
    k_star = lq.optimal_gain()
    fig = plot_lq_rollouts(lq, np.array([-0.5]), np.array([k_star]), n_rollouts=50, seed=4)
    (ax,) = fig.axes
    assert labels(ax) == ["k₀ = -0.500: median", f"learned k = {k_star:.3f}: median"]
    for line, k in zip(ax.get_lines(), (-0.5, k_star), strict=True):
        states = lq.simulate(k, 50, 4).states
        np.testing.assert_allclose(line.get_ydata(), np.median(states, axis=0), rtol=1e-12)
        np.testing.assert_array_equal(line.get_xdata(), np.arange(states.shape[1]))
    assert len(bands(ax)) == 2
    assert ax.get_title() == f"LQ: 50 rollouts, 10–90% (k* = {k_star:.3f})"
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("step", "state s_t")
    save(fig, tmp_path / "trajectories_lq.png")


def test_lq_rollouts_take_one_gain_each():
    lq = linear_quadratic_task()
    assert len(plot_lq_rollouts(lq, -0.5, -1.0, n_rollouts=5).axes[0].get_lines()) == 2
    with pytest.raises(ValueError, match=r"theta must be one gain"):
        plot_lq_rollouts(lq, [-0.5], [-1.0, -2.0])
