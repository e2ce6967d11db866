"""The harness's learning curves: median and 25–75% band over the seeds, per task
(:func:`plot`), and a sweep's (:class:`Curve`, :func:`over_seeds`), drawn alike
(:func:`draw_band`)."""

from __future__ import annotations

import pathlib
from collections.abc import Sequence
from os import PathLike
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from fepg.sde.files import atomic_file

from ._registry import METHODS, TASK_LABELS, THRESHOLD, UNIT, optimum_metric

_FLOOR = 1e-12
"""The smallest gap drawn on the log scale (a run may end at or just below m*)."""

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["Curve", "band_limits", "draw_band", "over_seeds", "plot"]


class Curve(NamedTuple):
    """A learning curve over seeds, on a common grid of rollouts.

    Attributes
    ----------
    rollouts : ndarray, shape (M,)
        The grid: every number of rollouts at which a seed's run recorded the metric.
    median : ndarray, shape (M,)
        The median over seeds of the metric in hand there (each run's value after its
        last update within that many rollouts; a run that ended earlier keeps its last).
    low, high : ndarray, shape (M,)
        The band: the order statistics at and around the band's percentiles
        (``numpy.percentile`` with ``method="lower"`` and ``"higher"``: no interpolation,
        so a diverged seed's inf stays inf).
    """

    rollouts: np.ndarray
    median: np.ndarray
    low: np.ndarray
    high: np.ndarray


def band_limits(band: Any) -> tuple[float, float]:
    """The percentiles of a band, checked: 0 <= low < 50 < high <= 100.

    Parameters
    ----------
    band : (float, float)

    Returns
    -------
    low, high : float
    """
    try:
        low, high = (float(b) for b in band)
    except (TypeError, ValueError):
        raise ValueError(f"band must be two percentiles (low, high), got {band!r}") from None
    if not 0.0 <= low < 50.0 < high <= 100.0:
        raise ValueError(f"band must satisfy 0 <= low < 50 < high <= 100, got {band!r}")
    return low, high


def over_seeds(
    runs: Sequence[tuple[np.ndarray, np.ndarray, float]],
    band: tuple[float, float] = (25.0, 75.0),
    *,
    relative: bool = False,
) -> Curve:
    """The median and band over seeds of runs that recorded their metric at different points.

    Parameters
    ----------
    runs : sequence of (used (U+1,), metrics (U+1,), seconds)
        One run per seed (:func:`run_job`'s result): the experience before the first update
        and after each, and the metric there.
    band : (float, float)
        The band's percentiles (:func:`band_limits`).
    relative : bool
        Each run's metric divided by its first value.

    Returns
    -------
    Curve
        On the grid of every point a run recorded, from the first at which every run has
        a value.
    """
    low, high = band_limits(band)
    grid = np.unique(np.concatenate([used for used, _, _ in runs]))
    grid = grid[grid >= max(used[0] for used, _, _ in runs)]
    values = []
    for used, metrics, _ in runs:
        held = np.asarray(metrics, dtype=float)
        if relative:
            held = held / held[0]
        values.append(held[np.searchsorted(used, grid, side="right") - 1])  # the last update
    return Curve(
        grid,
        np.median(values, axis=0),
        np.percentile(values, low, axis=0, method="lower"),
        np.percentile(values, high, axis=0, method="higher"),
    )


def draw_band(
    ax: Axes,
    x: ArrayLike,
    median: ArrayLike,
    low: ArrayLike,
    high: ArrayLike,
    *,
    label: str,
    style: str = "-",
    step: bool = False,
) -> Any:
    """One learning curve with its band: the line of the median, the band shaded (15%).

    Parameters
    ----------
    ax : Axes
    x : array_like, shape (M,)
        The experience at each point.
    median, low, high : array_like, shape (M,)
        The curve and its band there.
    label : str
        The line's legend label.
    style : str
        The line's format (``"-"``, ``"--"``).
    step : bool
        Draw steps (each value held until the next point) instead of straight segments.

    Returns
    -------
    Line2D
        The median's line.
    """
    (line,) = ax.plot(x, median, style, label=label, drawstyle="steps-post" if step else "default")
    ax.fill_between(x, low, high, color=line.get_color(), alpha=0.15, lw=0,
                    step="post" if step else None)  # fmt: skip
    return line


def plot(
    runs: dict, budgets: dict, folder: str | PathLike, tasks: Sequence[str]
) -> list[pathlib.Path]:
    """Write ``family_<task>.png`` per task: every method's median gap to the optimum and band.

    The gap is (m − m*) / (m(θ₀) − m*) where the task's optimum m* is known, m / m(θ₀) else.

    Parameters
    ----------
    runs : dict
        (method, task) -> list of :func:`run_job` results (:func:`evaluate`).
    budgets : dict
        Task -> budget in its unit (the x-axis' end).
    folder : str or path-like
        Made when missing.
    tasks : sequence of str
        The tasks to plot.

    Returns
    -------
    list of Path
        The files written, one per task.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = pathlib.Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for t in tasks:
        fig, ax = plt.subplots(figsize=(7.5, 4.8))
        n_seeds = 0
        for m in METHODS:
            if (m, t) not in runs:
                continue
            rs = runs[m, t]
            n_seeds = len(rs)
            n = min(len(x) for _, x, _ in rs)
            best = optimum_metric(t) or 0.0  # m*: the gap to the optimum where it is known
            gap = np.array([(x[:n] - best) / (x[0] - best) for _, x, _ in rs])
            ratio = np.maximum(gap, _FLOOR)  # a run can end a hair below m*: shown at the floor
            used = rs[0][0][:n]
            q25, q50, q75 = np.percentile(ratio, [25, 50, 75], axis=0)
            style = "--" if METHODS[m].regime == "b" else "-"
            draw_band(ax, np.maximum(used, 1), q50, q25, q75, label=METHODS[m].label, style=style)
        ax.axhline(THRESHOLD, color="k", ls=":", lw=1)
        ax.set_yscale("log")
        if t == "arm":
            ax.set_xscale("log")
        ax.set_xlim(1 if t == "arm" else 0, budgets[t])
        how = "episodes of 500 steps; PGSD online" if t == "arm" else "K tuned per method"
        ax.set_xlabel(f"{UNIT[t]} ({how})")
        ax.set_ylabel("noiseless metric / metric at θ₀" if optimum_metric(t) is None
                      else "noiseless metric's gap to m*, (m − m*) / (m(θ₀) − m*)")  # fmt: skip
        ax.set_title(f"{TASK_LABELS[t]}: median and 25–75% band over {n_seeds} seeds "
                     "(solid: regime (a), dashed: (b))", fontsize=9)  # fmt: skip
        ax.legend(fontsize=7, ncol=2)
        fig.tight_layout()
        path = folder / f"family_{t.replace('-', '_')}.png"
        try:
            with atomic_file(path) as fh:
                fig.savefig(fh, format="png", dpi=120)
        finally:
            plt.close(fig)
        paths.append(path)
    return paths
