"""Sweeps: every method × every setting of its grid × every seed, over one task.

:func:`sweep` runs each combination as one job of the harness's job function (the one
:func:`fepg.harness.run_job` runs too): the job builds its own task and method, seeds
both, runs :func:`fepg.train.optimize` and records the metric of θ before the first
update and after each. So a sweep gives the same numbers serially and on any
``concurrent.futures.Executor`` (a process pool, a Dask cluster's
``Client(...).get_executor()``), wall times apart. Its :class:`SweepResult` holds the
runs, one record per job (CSV without pickle), the learning curves over seeds (median and
a band), a plot and a summary table with the order-statistic interval of each median.
"""

from __future__ import annotations

import csv
import functools
import inspect
import io
import pathlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from os import PathLike
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from fepg.sde.checks import count, finite_array, positive
from fepg.sde.files import FileFormatError, atomic_file
from fepg.tasks import answered_requests

from ._jobs import (
    METRICS,
    metric_of,
    run_jobs,
    run_one,
    send_by_value,
    setting_refused,
    takes_seed,
)
from ._plot import Curve, band_limits, draw_band, over_seeds
from ._registry import setting_label, theta0
from ._stats import fmt_rollouts, median_interval, to_threshold

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["SweepResult", "sweep", "why_not"]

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


def why_not(task: Any, method: Any) -> str:
    """Why ``task`` cannot run ``method``: the requests it asks for that the task does not
    answer ("" when it answers them all).

    Parameters
    ----------
    task : object
        A task (it declares the requests it answers in ``requests``).
    method : fepg.train.Method
        A method (``method.asks``: the request types it may make).

    Returns
    -------
    str
        ``"asks for R (task.m), which the T task does not answer (it answers ...)"``, or
        "" when nothing is missing.
    """
    answered = answered_requests(task)
    missing = [kind for kind in method.asks if kind not in answered]
    if not missing:
        return ""
    name = getattr(task, "name", None)
    name = name if isinstance(name, str) else type(task).__name__
    return (
        f"asks for {', '.join(k.__name__ for k in missing)} (task.{missing[0].task_method}), "
        f"which the {name} task does not answer (it answers "
        f"{', '.join(k.__name__ for k in answered)})"
    )


def sweep(
    task: Callable[[], Any] | Any,
    methods: Mapping[str, Callable[..., Any]],
    *,
    seeds: Iterable[int],
    max_rollouts: int,
    settings: Mapping[str, Sequence[Mapping[str, Any]]] | None = None,
    theta0: ArrayLike | None = None,
    threshold: float | None = None,
    executor: Executor | None = None,
    progress: bool | None = None,
) -> SweepResult:
    """Every method with every setting of its grid on every seed, as independent jobs.

    Each job builds its task (``task()``) and its method (``make(θ₀, **setting)``, with
    ``seed=`` the job's seed where ``make`` takes a ``seed``), runs
    ``fepg.train.optimize(method, task, max_rollouts=max_rollouts, seed=seed)`` and
    records, before the first update and after each, the rollouts spent and the metric
    of θ: ``task.noiseless_metric(θ)`` if the task has it, else ``task.noiseless_cost(θ)``,
    else the loop's mean cost of each update's rollouts (``SweepResult.metric`` says
    which). A run in which a rollout diverged (NaN or inf) is recorded, not raised: the
    budget spent and the metric inf. Everything is checked before the first job: the
    task answers every method's requests, every setting names only keywords its method
    takes, the seeds are distinct ints >= 0.

    Parameters
    ----------
    task : callable or object
        A task factory, called with no argument in every job (a module-level function or
        class, or a ``functools.partial``: picklable, so the job runs the same anywhere),
        or a task itself (an object with ``requests``), shared by the serial jobs and
        copied to each worker: give a factory when the task keeps state between calls.
    methods : mapping of str to callable
        Name -> method factory ``make(theta0, **setting) -> fepg.train.Method``, e.g. a
        class (``PIBB``), a ``functools.partial`` of one or ``lambda th, exploration, seed:
        PIBB(th, exploration, seed=seed)``. A method that samples must take ``seed``: it
        gets the job's seed, else its runs are not reproducible.
    seeds : iterable of int
        The seeds, each >= 0 and given once: of the task's noise and of the method.
    max_rollouts : int
        >= 1: the budget of every run, every rollout counted (``optimize``'s).
    settings : mapping of str to sequence of dict, optional
        Name -> the settings of that method (its grid, e.g. ``fepg.harness.grid(
        exploration=[1.0, 3.0])``); a method not named runs once with ``{}``, its own
        defaults. ``seed`` is not a setting (it is the sweep's).
    theta0 : array_like, shape (P,), optional
        The start of every run; ``task.theta0`` where the task has one, else zeros of
        ``task.n_params``.
    threshold : float, optional
        > 0: also record the rollouts until the metric is at most ``threshold`` × its
        value at θ₀ (:func:`fepg.harness.to_threshold`; a run that never gets there counts
        as ``max_rollouts``).
    executor : concurrent.futures.Executor, optional
        Where the jobs run (a process pool, ``distributed.Client(...).get_executor()``);
        serially when None. The workers need fepg installed; the factories and tasks of
        your own modules travel by value (cloudpickle), as with ``run_jobs``.
    progress : bool or None
        A progress bar over the jobs (tqdm, standard error); None: when standard error
        is a terminal.

    Returns
    -------
    SweepResult
        The runs in the order method, setting, seed.

    Raises
    ------
    TypeError
        The task is not one, a method asks for a request the task does not answer (naming
        the method and the request), or a setting names a keyword its method does not
        take (naming the method and the key); before any job.
    ValueError
        A bad seed, budget, threshold or θ₀; before any job.

    Examples
    --------
    >>> from concurrent.futures import ProcessPoolExecutor
    >>> from fepg.harness import grid, sweep
    >>> from fepg.tasks import via_point_task
    >>> from fepg.train import CEM, PIBB
    >>> with ProcessPoolExecutor(2) as pool:  # doctest: +SKIP
    ...     result = sweep(via_point_task, {"pibb": PIBB, "cem": CEM}, seeds=range(5),
    ...                    max_rollouts=200, settings={"pibb": grid(exploration=[100.0, 300.0]),
    ...                                                "cem": [{"exploration": 300.0}]},
    ...                    threshold=0.01, executor=pool)
    >>> print("\\n".join(result.table()))  # doctest: +SKIP
    """
    named = _methods(methods)
    grids = _settings(settings, named)
    seeds = _seeds(seeds)
    budget = count(max_rollouts, "max_rollouts", minimum=1)
    if threshold is not None:
        threshold = positive(threshold, "threshold")
    factory = inspect.isclass(task) or not hasattr(task, "requests")
    if factory and not callable(task):
        raise TypeError(
            f"task must be a task factory (callable with no argument) or a task (with "
            f"requests), got {type(task).__name__}"
        )
    probe = task() if factory else task
    try:
        answered_requests(probe)
    except TypeError as exc:
        raise TypeError(f"task: {exc}") from None
    start = _theta0(probe, theta0)
    table: dict[tuple[str, str], dict] = {}
    for name, make in named.items():
        for i, setting in enumerate(grids[name]):
            label = setting_label(setting) or "defaults"
            if (name, label) in table:
                raise ValueError(f"settings[{name!r}]: two settings read {label!r}; give each once")
            refused = setting_refused(make, setting, start)
            if refused:
                raise TypeError(f"settings[{name!r}][{i}]: the method {name!r} {refused}")
            extra = {"seed": seeds[0]} if takes_seed(make) else {}
            try:
                method = make(start.copy(), **setting, **extra)
            except Exception as exc:  # the method refuses a value: say which setting
                if hasattr(exc, "add_note"):  # Python >= 3.11
                    exc.add_note(f"(making methods[{name!r}] with settings[{name!r}][{i}])")
                raise
            reason = why_not(probe, method)
            if reason:
                raise TypeError(f"methods[{name!r}]: {type(method).__name__} {reason}")
            table[name, label] = dict(setting)
    metric = metric_of(probe)
    jobs = [(name, label, seed) for name, label in table for seed in seeds]
    if executor is not None:
        send_by_value([task, *named.values()])
    fn = _Jobs(task, factory, named, table, budget, start, metric)
    out = run_jobs(jobs, executor, fn, progress=progress, desc="sweep")
    runs: dict[tuple[str, str], list] = {key: [] for key in table}
    records = []
    for (name, label, seed), (used, metrics, seconds) in zip(jobs, out, strict=True):
        runs[name, label].append((used, metrics, seconds))
        record = {
            "method": name,
            "setting": label,
            "seed": seed,
            "rollouts": int(used[-1]),
            "initial_metric": float(metrics[0]),
            "final_metric": float(metrics[-1]),
        }
        if threshold is not None:
            value, reached = to_threshold(used, metrics, budget, threshold)
            record.update(to_threshold=value, reached=reached)
        record.update(diverged=bool(metrics[-1] == np.inf), seconds=float(seconds))
        records.append(record)
    return SweepResult(records, runs, table, tuple(seeds), budget, metric, threshold)


@dataclass(frozen=True)
class _Jobs:
    """The job function of one sweep: ``(method, setting label, seed) -> run_one(...)``."""

    task: Any
    factory: bool
    methods: dict
    settings: dict
    budget: int
    theta0: np.ndarray
    metric: str

    def __call__(self, job: tuple[str, str, int]) -> tuple[np.ndarray, np.ndarray, float]:
        name, label, seed = job
        task = self.task if self.factory else functools.partial(_same, self.task)
        return run_one(
            task,
            self.methods[name],
            self.settings[name, label],
            seed,
            self.budget,
            theta0=self.theta0,
            metric=self.metric,
        )


def _same(task: Any) -> Any:
    return task


def _methods(methods: Any) -> dict[str, Callable[..., Any]]:
    if not isinstance(methods, Mapping) or not methods:
        raise TypeError(f"methods must be a non-empty mapping of name -> factory, got {methods!r}")
    for name, make in methods.items():
        if not isinstance(name, str) or not name:
            raise TypeError(f"methods: every name must be a non-empty str, got {name!r}")
        if not callable(make):
            raise TypeError(
                f"methods[{name!r}] must be a method factory make(theta0, **setting) or a "
                f"class, got {type(make).__name__}"
            )
    return dict(methods)


def _settings(settings: Any, methods: dict) -> dict[str, list[dict]]:
    if settings is None:
        return {name: [{}] for name in methods}
    if not isinstance(settings, Mapping):
        raise TypeError(f"settings must map a method's name to its settings, got {settings!r}")
    unknown = [name for name in settings if name not in methods]
    if unknown:
        raise ValueError(f"settings: {unknown} not among the methods ({', '.join(methods)})")
    out = {}
    for name in methods:
        given = settings.get(name, [{}])
        if isinstance(given, Mapping) or not isinstance(given, Sequence) or not given:
            raise TypeError(
                f"settings[{name!r}] must be a non-empty list of dicts (one per setting), got "
                f"{given!r}"
            )
        for i, setting in enumerate(given):
            if not isinstance(setting, Mapping) or not all(isinstance(k, str) for k in setting):
                raise TypeError(
                    f"settings[{name!r}][{i}] must be a dict of str keys, got {setting!r}"
                )
            if "seed" in setting:
                raise ValueError(
                    f"settings[{name!r}][{i}]: seed is not a setting; the sweep gives each job "
                    "its seed (seeds=)"
                )
        out[name] = [dict(s) for s in given]
    return out


def _seeds(seeds: Any) -> list[int]:
    try:
        values = [count(s, "seeds", minimum=0) for s in seeds]
    except TypeError:
        raise TypeError(f"seeds must be an iterable of ints, got {seeds!r}") from None
    if not values or len(set(values)) != len(values):
        raise ValueError(f"seeds must be one or more distinct ints, got {values}")
    return values


def _theta0(task: Any, given: ArrayLike | None) -> np.ndarray:
    n = getattr(task, "n_params", None)
    if given is None:
        if not hasattr(task, "theta0") and not isinstance(n, (int, np.integer)):
            raise TypeError(
                f"the {type(task).__name__} task has no theta0 nor n_params: give theta0"
            )
        return np.array(theta0(task), dtype=float)
    start = finite_array(given, "theta0")
    if start.ndim != 1 or (isinstance(n, (int, np.integer)) and start.shape != (n,)):
        want = n if n is not None else "P"
        raise ValueError(f"theta0 must have shape ({want},), got shape {start.shape}")
    return start.copy()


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
