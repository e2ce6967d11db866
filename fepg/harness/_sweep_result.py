"""The result of a :func:`fepg.harness.sweep`: its records (CSV without pickle), learning
curves over seeds (median and a band), a summary table and a plot."""

from __future__ import annotations

import csv
import io
import pathlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from os import PathLike
from typing import TYPE_CHECKING, Any

import numpy as np

from fepg.sde.files import FileFormatError, atomic_file

from ._jobs import METRICS
from ._plot import Curve, band_limits, draw_band, over_seeds
from ._stats import fmt_rollouts, median_interval

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["SweepResult"]

_COLUMNS: dict[str, Callable[[str], Any] | None] = {
    "method": str,
    "setting": str,
    "seed": int,
    "rollouts": int,
    "initial_metric": float,
    "final_metric": float,
    "to_threshold": float,
    "reached": None,
    "diverged": None,
    "seconds": float,
}
"""The columns of :meth:`SweepResult.to_csv`, in order, with how each is read back
(None: a bool, ``True`` or ``False``)."""


@dataclass(frozen=True)
class SweepResult:
    """The runs of a :func:`sweep`, per job and over seeds.

    Attributes
    ----------
    records : list of dict
        One per job, in the order method, setting, seed: ``method``, ``setting`` (its
        label, ``"name value, ..."`` or ``"defaults"``), ``seed``, ``rollouts`` (spent),
        ``initial_metric`` (at θ₀), ``final_metric``, with a threshold ``to_threshold``
        (rollouts until it, censored at the budget) and ``reached``, then ``diverged``
        and ``seconds`` (the learning run's wall time).
    runs : dict
        (method, setting label) -> one ``(used (U+1,), metrics (U+1,), seconds)`` per
        seed, in the order of ``seeds``: the rollouts spent before the first update and
        after each and the metric there (with ``metric == "mean_cost"``: after each
        update, shape (U,)).
    settings : dict
        (method, setting label) -> the setting (dict).
    seeds : tuple of int
    max_rollouts : int
        The budget of every run.
    metric : str
        What was recorded: ``"noiseless_metric"``, ``"noiseless_cost"`` or
        ``"mean_cost"`` (the mean cost of each update's rollouts).
    threshold : float or None
        The fraction of θ₀'s metric that ``to_threshold`` counts rollouts to.
    """

    records: list[dict]
    runs: dict[tuple[str, str], list[tuple[np.ndarray, np.ndarray, float]]]
    settings: dict[tuple[str, str], dict]
    seeds: tuple[int, ...]
    max_rollouts: int
    metric: str
    threshold: float | None

    def curves(
        self, band: tuple[float, float] = (25.0, 75.0), *, relative: bool = False
    ) -> dict[tuple[str, str], Curve]:
        """The learning curve of every method and setting: median and band over seeds.

        Parameters
        ----------
        band : (float, float)
            The percentiles of the band, 0 <= low < 50 < high <= 100.
        relative : bool
            The metric divided by its value at θ₀, run by run.

        Returns
        -------
        dict
            (method, setting label) -> :class:`Curve`; its grid starts where every seed
            has a value (0 unless ``metric == "mean_cost"``) and holds every number of
            rollouts at which a seed recorded one.
        """
        return {key: over_seeds(runs, band, relative=relative) for key, runs in self.runs.items()}

    def summary(self) -> list[dict]:
        """One row per method and setting: medians over seeds with their intervals.

        Returns
        -------
        list of dict
            Keys ``method``, ``setting``, ``n`` (seeds), ``initial_metric`` (median at θ₀),
            ``final_median``, ``final_low``, ``final_high`` (the final metric: median and
            its 95% order-statistic interval, :func:`fepg.harness.median_interval`),
            ``coverage``, with a threshold ``to_threshold_median``, ``to_threshold_low``,
            ``to_threshold_high`` and ``not_reached``, then ``diverged`` (runs) and
            ``seconds_per_run`` (median).
        """
        rows = []
        for name, label in self.runs:
            recs = [r for r in self.records if r["method"] == name and r["setting"] == label]
            med, lo, hi, coverage = median_interval([r["final_metric"] for r in recs])
            row = {
                "method": name,
                "setting": label,
                "n": len(recs),
                "initial_metric": float(np.median([r["initial_metric"] for r in recs])),
                "final_median": med,
                "final_low": lo,
                "final_high": hi,
                "coverage": coverage,
            }
            if self.threshold is not None:
                tm, tlo, thi, _ = median_interval([r["to_threshold"] for r in recs])
                row.update(
                    to_threshold_median=tm,
                    to_threshold_low=tlo,
                    to_threshold_high=thi,
                    not_reached=sum(not r["reached"] for r in recs),
                )
            row.update(
                diverged=sum(r["diverged"] for r in recs),
                seconds_per_run=float(np.median([r["seconds"] for r in recs])),
            )
            rows.append(row)
        return rows

    def table(self, labels: Mapping[str, str] | None = None) -> list[str]:
        """The summary as a Markdown table.

        Parameters
        ----------
        labels : mapping of str to str, optional
            How to print a method's name (e.g. its slug -> ``"PI^BB"``); the name itself
            where not given.

        Returns
        -------
        list of str
            Header, separator and one row per method and setting: the metric at θ₀, the
            final metric's median [95% interval], with a threshold the rollouts until it
            (median [interval], ``≥`` when censored at the budget) and the runs that never
            got there, the diverged runs, seconds per run.
        """
        what = METRICS[self.metric]
        head = f"| method | setting | {what} at θ₀ | final {what}: median [CI] |"
        rule = "|---|---|---:|---:|"
        if self.threshold is not None:
            head += f" rollouts to {self.threshold:g} × that: median [CI] | not reached |"
            rule += "---:|---:|"
        rows = [head + " diverged | s / run |", rule + "---:|---:|"]
        labels = labels or {}
        for r in self.summary():
            line = (
                f"| {labels.get(r['method'], r['method'])} | {r['setting']} "
                f"| {r['initial_metric']:.3g} | "
                f"{r['final_median']:.3g} [{r['final_low']:.3g}, {r['final_high']:.3g}] |"
            )
            if self.threshold is not None:
                b = self.max_rollouts
                line += (
                    f" {fmt_rollouts(r['to_threshold_median'], b)} "
                    f"[{fmt_rollouts(r['to_threshold_low'], b)}, "
                    f"{fmt_rollouts(r['to_threshold_high'], b)}] | {r['not_reached']}/{r['n']} |"
                )
            rows.append(line + f" {r['diverged']}/{r['n']} | {r['seconds_per_run']:.2f} |")
        return rows

    def plot(
        self,
        *,
        band: tuple[float, float] = (25.0, 75.0),
        relative: bool = False,
        labels: Mapping[str, str] | None = None,
        ax: Axes | None = None,
    ) -> Figure:
        """The learning curves: per method and setting, the median over seeds and its band.

        Parameters
        ----------
        band : (float, float)
            The percentiles of the band (:meth:`curves`).
        relative : bool
            The metric divided by its value at θ₀ (with a threshold, drawn dotted).
        labels : mapping of str to str, optional
            How to print a method's name in the legend (as :meth:`table`).
        ax : Axes, optional
            Axes to draw into; a new 7.5 × 4.8 in figure (tight layout) when omitted.

        Returns
        -------
        Figure
            One step line per method and setting (labelled ``method`` or ``method
            (setting)`` when the method has several), its band shaded; the y axis is
            logarithmic when every finite value is > 0. No backend is chosen and nothing
            is shown.
        """
        curves = self.curves(band, relative=relative)
        made = ax is None
        if made:
            import matplotlib.pyplot as plt

            fig, ax = plt.subplots(figsize=(7.5, 4.8))
        else:
            fig = ax.figure
        several = {name: sum(m == name for m, _ in curves) > 1 for name, _ in curves}
        labels = labels or {}
        for (name, setting), c in curves.items():
            text = labels.get(name, name)
            text = f"{text} ({setting})" if several[name] else text
            x, *ys = c
            if x[-1] < self.max_rollouts:  # a run's last value holds to the budget
                x, ys = np.append(x, self.max_rollouts), [np.append(y, y[-1]) for y in ys]
            draw_band(ax, x, *ys, label=text, step=True)
        values = np.concatenate([np.concatenate(c[1:]) for c in curves.values()])
        finite = values[np.isfinite(values)]
        if finite.size and np.all(finite > 0):
            ax.set_yscale("log")
        if relative and self.threshold is not None:
            ax.axhline(self.threshold, color="k", ls=":", lw=1)
        ax.set_xlim(0, self.max_rollouts)
        what = METRICS[self.metric]
        ax.set_xlabel("rollouts (every one counted)")
        ax.set_ylabel(f"{what} / its value at θ₀" if relative else what)
        lo, hi = band_limits(band)
        ax.set_title(f"median and {lo:g}–{hi:g}% band over {len(self.seeds)} seeds", fontsize=9)
        ax.legend(fontsize=7, ncol=2)
        if made:
            fig.tight_layout()
        return fig

    def to_csv(self, path: str | PathLike) -> pathlib.Path:
        """Write :attr:`records` as CSV (a header row, one row per job), atomically.

        Floats are written exactly (``repr``), bools as ``True`` / ``False``; nothing is
        pickled. :meth:`read_csv` reads the file back to equal records.

        Parameters
        ----------
        path : str or path-like

        Returns
        -------
        Path
        """
        path = pathlib.Path(path)
        names = [k for k in _COLUMNS if self.records and k in self.records[0]]
        text = io.StringIO()
        writer = csv.writer(text, lineterminator="\n")
        writer.writerow(names)
        for record in self.records:
            writer.writerow(
                [repr(record[k]) if isinstance(record[k], float) else record[k] for k in names]
            )
        with atomic_file(path) as fh:
            fh.write(text.getvalue().encode("utf-8"))
        return path

    @staticmethod
    def read_csv(path: str | PathLike) -> list[dict]:
        """The records of a file :meth:`to_csv` wrote.

        Parameters
        ----------
        path : str or path-like

        Returns
        -------
        list of dict
            Equal to the records written (ints, floats, bools and strs as they were).

        Raises
        ------
        FileFormatError
            A column that is not a record's, or a value that does not read as its type,
            naming the file, the row and the column.
        """
        path = pathlib.Path(path)
        with path.open(encoding="utf-8", newline="") as fh:
            rows = list(csv.reader(fh))
        if not rows:
            raise FileFormatError(f"{path}: empty, not a sweep's records")
        names = rows[0]
        unknown = [n for n in names if n not in _COLUMNS]
        if unknown:
            raise FileFormatError(f"{path}: columns {unknown} are not a sweep's records")
        out = []
        for number, row in enumerate(rows[1:], 2):
            if len(row) != len(names):
                raise FileFormatError(
                    f"{path}, row {number}: {len(row)} values for {len(names)} columns"
                )
            record = {}
            for name, text in zip(names, row, strict=True):
                record[name] = _read(text, _COLUMNS[name], f"{path}, row {number}, column {name}")
            out.append(record)
        return out


def _read(text: str, kind: Callable[[str], Any] | None, where: str) -> Any:
    if kind is None:
        if text not in ("True", "False"):
            raise FileFormatError(f"{where}: expected True or False, got {text!r}")
        return text == "True"
    try:
        return kind(text)
    except ValueError:
        raise FileFormatError(f"{where}: expected {kind.__name__}, got {text!r}") from None
