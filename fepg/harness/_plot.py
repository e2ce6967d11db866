"""The harness's learning curves: median and 25–75% band over the seeds, per task."""

from __future__ import annotations

import pathlib
from collections.abc import Sequence
from os import PathLike

import numpy as np

from fepg.sde.files import atomic_file

from ._registry import METHODS, TASK_LABELS, THRESHOLD, UNIT

__all__ = ["plot"]


def plot(
    runs: dict, budgets: dict, folder: str | PathLike, tasks: Sequence[str]
) -> list[pathlib.Path]:
    """Write ``family_<task>.png`` per task: every method's median metric ratio and band.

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
            ratio = np.array([x[:n] / x[0] for _, x, _ in rs])
            used = rs[0][0][:n]
            q25, q50, q75 = np.percentile(ratio, [25, 50, 75], axis=0)
            style = "--" if METHODS[m].regime == "b" else "-"
            (line,) = ax.plot(np.maximum(used, 1), q50, style, label=METHODS[m].label)
            ax.fill_between(np.maximum(used, 1), q25, q75, color=line.get_color(), alpha=0.15,
                            lw=0)  # fmt: skip
        ax.axhline(THRESHOLD, color="k", ls=":", lw=1)
        ax.set_yscale("log")
        if t == "arm":
            ax.set_xscale("log")
        ax.set_xlim(1 if t == "arm" else 0, budgets[t])
        how = "episodes of 500 steps; PGSD online" if t == "arm" else "K = 10 per update"
        ax.set_xlabel(f"{UNIT[t]} ({how})")
        ax.set_ylabel("noiseless metric / metric at θ₀")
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
