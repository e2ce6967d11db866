"""Plots of one learning run: its learning curve, and θ₀ against the learned θ on its task.

What ``fepg run`` writes as ``curve.png`` (:func:`plot_metric_curve`) and as
``trajectories.png``, one function per kind of task: movement primitives
(:func:`plot_primitive_rollouts`), reference tracking (:func:`plot_tracking_laps`), the
jump toy (:func:`plot_jump_shifts`) and the linear-quadratic problem
(:func:`plot_lq_rollouts`). Each takes plain data (arrays, a task from
:mod:`fepg.tasks`, the θ of a :class:`fepg.train.LearningResult`), draws into the axes
given or into a new figure, and returns the figure.

>>> import numpy as np
>>> from fepg.tasks import via_point_task
>>> from fepg.plot import plot_primitive_rollouts
>>> task = via_point_task()
>>> fig = plot_primitive_rollouts(task, np.zeros(task.n_params), np.ones(task.n_params))
>>> fig.savefig("trajectories.png")  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from fepg.sde.checks import count, finite_array

__all__ = [
    "plot_jump_shifts",
    "plot_lq_rollouts",
    "plot_metric_curve",
    "plot_primitive_rollouts",
    "plot_tracking_laps",
]

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from fepg.tasks import JumpTask, LinearQuadraticTask, PrimitiveTask, TrackingTask

_CURVE_SIZE = (7.0, 4.2)
_TRAJECTORY_SIZE = (10.0, 4.2)


def _axes(ax: Axes | None, figsize: tuple[float, float]) -> tuple[Figure, Axes, bool]:
    """``ax``, its figure and False, or one new axes on a new figure and True."""
    if ax is not None:
        return ax.figure, ax, False
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=figsize)
    return fig, ax, True


def _finish(fig: Figure, made: bool) -> Figure:
    """``fig``, laid out tight if this module made it (a figure given is left as it is)."""
    if made:
        fig.tight_layout()
    return fig


def plot_metric_curve(
    x: ArrayLike,
    y: ArrayLike,
    *,
    xlabel: str,
    ylabel: str,
    title: str = "",
    log: bool = True,
    ax: Axes | None = None,
) -> Figure:
    """A learning curve: a metric against the experience spent, as dots joined by a line.

    Parameters
    ----------
    x : array_like, shape (M,)
        The experience at each point (rollouts, steps, trials), e.g. ``0`` then
        ``result.history["rollouts"]`` of a :class:`fepg.train.LearningResult`.
    y : array_like, shape (M,)
        The metric there, e.g. the noiseless metric of each of ``result.thetas``
        (NaN and inf are drawn as gaps).
    xlabel, ylabel : str
        The axis labels.
    title : str
        The axes' title.
    log : bool
        Logarithmic y axis, when every finite ``y`` is > 0 (else linear).
    ax : Axes, optional
        Axes to draw into; a new 7 × 4.2 in figure (tight layout) when omitted.

    Returns
    -------
    Figure
        Its axes hold one line, ``(x, y)``.

    See Also
    --------
    plot_learning_curves : The per-step costs of several methods over seeds, with bands.
    """
    xs = np.asarray(x, dtype=float)
    ys = np.asarray(y, dtype=float)
    if xs.ndim != 1 or ys.shape != xs.shape:
        raise ValueError(
            f"x and y must be 1-d arrays of the same length (M,), got shapes {xs.shape} "
            f"and {ys.shape}"
        )
    fig, ax, made = _axes(ax, _CURVE_SIZE)
    ax.plot(xs, ys, "o-", ms=3)
    if log and np.all(ys[np.isfinite(ys)] > 0):
        ax.set_yscale("log")
    ax.set(xlabel=xlabel, ylabel=ylabel, title=title)
    return _finish(fig, made)


def plot_primitive_rollouts(
    task: PrimitiveTask,
    theta0: ArrayLike,
    theta: ArrayLike,
    *,
    ax: Axes | None = None,
) -> Figure:
    """The noiseless rollouts of a movement-primitive task at θ₀ and at the learned θ.

    Draws the position y (the primitive's first degree of freedom) of
    ``task.noiseless_paths(θ)`` against ``task.t``, θ₀ dotted, then the task's goal:
    the via point (t*, p*) as a cross when ``task.settings`` has ``t_star`` and
    ``p_star`` (:func:`fepg.tasks.via_point_task`), the target cos(ωt), ω = 2π ·
    ``frequency``, dashed when it has ``frequency`` (:func:`fepg.tasks.rhythmic_task`).

    Parameters
    ----------
    task : PrimitiveTask
        The task (its primitive's parameters are set to each θ in turn).
    theta0 : array_like, shape (P,)
        The start of learning.
    theta : array_like, shape (P,)
        The learned parameters, e.g. ``result.theta``.
    ax : Axes, optional
        Axes to draw into; a new 10 × 4.2 in figure (tight layout) when omitted.

    Returns
    -------
    Figure
        Its axes hold the lines labelled ``"θ₀"`` and ``"learned θ"`` (each
        ``(task.t, y (N+1,))``), then ``"via point p*"`` or ``"cos(ωt)"``.
    """
    y = task.primitive.y_index.start
    fig, ax, made = _axes(ax, _TRAJECTORY_SIZE)
    for th, style, label in ((theta0, "k:", "θ₀"), (theta, "C0", "learned θ")):
        ax.plot(task.t, task.noiseless_paths(th).x[0, :, y], style, label=label)
    settings = task.settings
    if "t_star" in settings and "p_star" in settings:
        point = ([settings["t_star"]], [settings["p_star"]])
        ax.plot(*point, "rx", ms=10, mew=2, label="via point p*")
    elif "frequency" in settings:
        omega = 2 * np.pi * settings["frequency"]
        ax.plot(task.t, np.cos(omega * task.t), "C3--", lw=1, label="cos(ωt)")
    ax.set(xlabel="t [s]", ylabel="y", title=f"{task.name}: noiseless rollouts")
    ax.legend(fontsize=8)
    return _finish(fig, made)


def plot_tracking_laps(
    task: TrackingTask,
    theta0: ArrayLike,
    theta: ArrayLike,
    *,
    n_steps: int | None = None,
    seed: int | np.random.SeedSequence = 0,
    states: Sequence[int] = (0, 1),
    labels: tuple[str, str] = ("θ₀ (PD)", "learned θ"),
    axes: Sequence[Axes] | None = None,
) -> Figure:
    """One lap of a tracking task at θ₀ and at the learned θ, with the same noise.

    One panel per state index in ``states``: the reference s*(t) dashed, and the
    states of ``task.rollout(θ, n_steps, seed=seed)`` for θ₀ (red) and θ (blue),
    against t = k dt, k = 0 .. n_steps.

    Parameters
    ----------
    task : TrackingTask
        The task (:func:`fepg.tasks.arm_tracking`, :func:`fepg.tasks.car_tracking`; the
        ``task.task`` of an :class:`~fepg.tasks.EpisodicTracking`).
    theta0 : array_like, shape (d, m)
        The start of learning.
    theta : array_like, shape (d, m)
        The learned gains.
    n_steps : int, optional
        Steps N of each rollout; ``task.lap_steps`` (one lap) by default.
    seed : int or SeedSequence
        The noise of both rollouts (the same draws for each).
    states : sequence of int
        The state indices drawn, one panel each (a state's name is
        ``task.system.state_names[i]``, or ``s{i}``).
    labels : tuple of str
        The legend labels of the rollouts at θ₀ and at θ.
    axes : sequence of Axes, optional
        One axes per state drawn; a new 10 × 4.2 in figure of side-by-side panels
        (tight layout) when omitted.

    Returns
    -------
    Figure
        Each panel holds the lines ``"reference"``, ``labels[0]`` and ``labels[1]``,
        each ``(t (N+1,), s_i (N+1,))``.
    """
    steps = task.lap_steps if n_steps is None else count(n_steps, "n_steps")
    shown = [count(i, "states", minimum=0) for i in states]
    n = task.system.n_states
    if not shown or max(shown) >= n:
        raise ValueError(f"states must be indices in [0, {n}), at least one, got {states!r}")
    if axes is None:
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=_TRAJECTORY_SIZE)
        axes = [fig.add_subplot(1, len(shown), j + 1) for j in range(len(shown))]
        made = True
    else:
        axes = list(np.ravel(np.asarray(axes, dtype=object)))
        if len(axes) != len(shown):
            raise ValueError(f"axes must hold one Axes per state ({len(shown)}), got {len(axes)}")
        fig, made = axes[0].figure, False
    ref = task.targets(steps)
    t = task.dt * np.arange(steps + 1)
    names = getattr(task.system, "state_names", None) or [f"s{i}" for i in range(n)]
    runs = [task.rollout(th, steps, seed=seed).states for th in (theta0, theta)]
    for ax, i in zip(axes, shown, strict=True):
        ax.plot(t, ref[:, i], "k--", lw=1, label="reference")
        for traj, color, label in zip(runs, ("C3", "C0"), labels, strict=True):
            ax.plot(t, traj[:, i], color=color, lw=1, label=label)
        ax.set(xlabel="t [s]", ylabel=names[i], title=f"{task.name}: one lap, same noise")
        ax.legend(fontsize=8)
    return _finish(fig, made)


def plot_jump_shifts(
    task: JumpTask,
    theta0: ArrayLike,
    theta: ArrayLike,
    *,
    n_states: int = 200,
    ax: Axes | None = None,
) -> Figure:
    """The jump toy's commanded weight shifts at θ₀ and at θ on unseen states.

    On the first ``n_states`` test states, sorted by the middle of their noise-free
    success band ``task.toy.success_band`` (drawn shaded, in cm), the shifts
    u = 100 φ(s)ᵀθ cm of θ₀ and θ as dots.

    Parameters
    ----------
    task : JumpTask
        The task (:func:`fepg.tasks.jump_task`).
    theta0 : array_like, shape (d,)
        The start of learning.
    theta : array_like, shape (d,)
        The learned parameters.
    n_states : int
        How many test states are drawn (at most ``task.test_states``' M).
    ax : Axes, optional
        Axes to draw into; a new 10 × 4.2 in figure (tight layout) when omitted.

    Returns
    -------
    Figure
        Its axes hold the band (a collection labelled ``"shifts that land
        (noise-free)"``) and the lines ``"θ₀"`` and ``"learned θ"``, each
        ``(state index (S,), shift [cm] (S,))``.
    """
    shown = task.test_states[: count(n_states, "n_states")]
    toy = task.toy
    fig, ax, made = _axes(ax, _TRAJECTORY_SIZE)
    band = toy.success_band(shown)
    order = np.argsort(band.mean(1))
    idx = np.arange(shown.shape[0])
    ax.fill_between(
        idx,
        100 * band[order, 0],
        100 * band[order, 1],
        color="C2",
        alpha=0.3,
        label="shifts that land (noise-free)",
    )
    phi = toy.features(shown)[order]
    ax.plot(idx, 100 * phi @ np.asarray(theta0, dtype=float), "C3.", ms=3, label="θ₀")
    ax.plot(idx, 100 * phi @ np.asarray(theta, dtype=float), "C0.", ms=3, label="learned θ")
    ax.set(
        xlabel="test state (sorted)",
        ylabel="weight shift u [cm]",
        title=f"jump: commanded shifts on {shown.shape[0]} unseen states",
    )
    ax.legend(fontsize=8)
    return _finish(fig, made)


def plot_lq_rollouts(
    task: LinearQuadraticTask,
    theta0: ArrayLike,
    theta: ArrayLike,
    *,
    n_rollouts: int = 200,
    seed: int | np.random.SeedSequence = 0,
    ax: Axes | None = None,
) -> Figure:
    """The state of the linear-quadratic task under the gains k₀ and k: median and 10–90%.

    For each gain, ``task.simulate(k, n_rollouts, seed)`` (the same noise for both):
    the median state s_t over the rollouts as a line, the 10–90% percentile band
    shaded, against the step t = 0 .. N; the title gives the optimal gain k*.

    Parameters
    ----------
    task : LinearQuadraticTask
        The task (:func:`fepg.tasks.linear_quadratic_task`).
    theta0 : float or array_like, shape (1,)
        The start gain k₀.
    theta : float or array_like, shape (1,)
        The learned gain k.
    n_rollouts : int
        K rollouts per gain.
    seed : int or SeedSequence
        The noise of both sets of rollouts.
    ax : Axes, optional
        Axes to draw into; a new 10 × 4.2 in figure (tight layout) when omitted.

    Returns
    -------
    Figure
        Its axes hold the median lines labelled ``"k₀ = …: median"`` and ``"learned
        k = …: median"``, each (N+1,), and their bands.
    """
    gains = []
    for value, name in ((theta0, "theta0"), (theta, "theta")):
        k = finite_array(value, name)
        if k.size != 1:
            raise ValueError(f"{name} must be one gain, shape (1,), got shape {k.shape}")
        gains.append(float(k.reshape(())))
    count(n_rollouts, "n_rollouts")
    k_star = task.optimal_gain()
    fig, ax, made = _axes(ax, _TRAJECTORY_SIZE)
    for k, color, label in zip(gains, ("C3", "C0"), ("k₀", "learned k"), strict=True):
        states = task.simulate(k, n_rollouts, seed).states
        lo, mid, hi = np.percentile(states, [10, 50, 90], axis=0)
        ax.plot(mid, color=color, label=f"{label} = {k:.3f}: median")
        ax.fill_between(np.arange(mid.size), lo, hi, color=color, alpha=0.2, lw=0)
    ax.set(
        xlabel="step",
        ylabel="state s_t",
        title=f"LQ: {n_rollouts} rollouts, 10–90% (k* = {k_star:.3f})",
    )
    ax.legend(fontsize=8)
    return _finish(fig, made)
