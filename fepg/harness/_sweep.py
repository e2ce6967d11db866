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

import functools
import inspect
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from fepg.sde.checks import count, finite_array, positive
from fepg.tasks import answered_requests

from ._jobs import (
    metric_of,
    run_jobs,
    run_one,
    send_by_value,
    setting_refused,
    takes_seed,
)
from ._registry import setting_label, theta0
from ._stats import to_threshold
from ._sweep_result import SweepResult

if TYPE_CHECKING:
    pass

__all__ = ["sweep", "why_not"]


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
