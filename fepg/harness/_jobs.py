"""The harness's jobs: one learning run each, serially or on any executor.

Every episodic job is one call of :func:`run_one`, the job function of
:func:`fepg.harness.sweep` too: a task factory, a method factory and its setting, a seed
and a budget. A harness job ``(method, task, seed, setting, budget)`` (:func:`run_job`)
names them in the registry; the arm's online methods (PGSD and the true gradient along
one trajectory, :func:`fepg.train.run_online`) are the one special case of
:func:`run_job`. A job builds its task and seeds itself, so a serial run and one on a
``concurrent.futures.Executor`` (a process pool, a Dask cluster's
``Client(ADDRESS).get_executor()``) give identical results, wall times apart.
"""

from __future__ import annotations

import functools
import inspect
import os
import sys
import sysconfig
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fepg.sde.executors import call, dumps, progress_flag, run_chunks
from fepg.tasks import arm_tracking
from fepg.train import RecedingHorizon, optimize, run_online

from ._registry import (
    BUDGETS,
    EPISODE,
    METHODS,
    ONLINE_EVERY,
    ONLINE_STEPS,
    QUICK_ONLINE_STEPS,
    make_task,
    theta0,
)

__all__ = [
    "METRICS",
    "make_executor",
    "metric_of",
    "run_job",
    "run_jobs",
    "run_one",
    "send_by_value",
    "setting_refused",
    "takes_seed",
]

METRICS = {
    "noiseless_metric": "noiseless metric",
    "noiseless_cost": "noiseless cost",
    "mean_cost": "mean cost of the update's rollouts",
}
"""What a job records per update, the first the task has: ``task.noiseless_metric(θ)``,
``task.noiseless_cost(θ)``, else the loop's ``history["mean_cost"]``."""


def metric_of(task: Any) -> str:
    """The key of :data:`METRICS` a job on ``task`` records.

    Parameters
    ----------
    task : object

    Returns
    -------
    str
    """
    for name in ("noiseless_metric", "noiseless_cost"):
        if callable(getattr(task, name, None)):
            return name
    return "mean_cost"


def takes_seed(make: Callable[..., Any]) -> bool:
    """Whether a method factory takes ``seed`` (a parameter of that name, or ``**kwargs``).

    Parameters
    ----------
    make : callable

    Returns
    -------
    bool
    """
    try:
        parameters = inspect.signature(make).parameters.values()
    except (TypeError, ValueError):  # no signature to read
        return False
    return any(p.name == "seed" or p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters)


def setting_refused(make: Callable[..., Any], setting: Mapping[str, Any], theta0: Any) -> str:
    """Why ``make(theta0, **setting)`` cannot be called: a key it does not take, or one it
    needs that is missing ("" when it can, or when ``make`` has no signature to read).

    Parameters
    ----------
    make : callable
        A method factory.
    setting : mapping
        Its keywords (``seed`` apart: :func:`takes_seed`).
    theta0 : ndarray, shape (P,)

    Returns
    -------
    str
        ``"(PIBB) takes no setting 'x'; its settings: ..."``, ``"cannot be made: missing a
        required argument: 'exploration'"`` or "".
    """
    try:
        signature = inspect.signature(make)
    except (TypeError, ValueError):  # no signature to read: the call will tell
        return ""
    params = list(signature.parameters.values())
    if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
        names = [p.name for p in params[1:] if p.kind in kinds and p.name != "seed"]
        unknown = [key for key in setting if key not in names]
        if unknown:
            what = getattr(make, "__qualname__", type(make).__name__)
            return (f"({what}) takes no setting {unknown[0]!r}; its settings: "
                    f"{', '.join(names) or 'none'}")  # fmt: skip
    try:
        signature.bind(theta0, **setting, **({"seed": 0} if takes_seed(make) else {}))
    except TypeError as exc:
        return f"cannot be made: {exc}"
    return ""


def run_one(
    task: Callable[[], Any],
    make: Callable[..., Any],
    setting: Mapping[str, Any],
    seed: int,
    budget: int,
    *,
    unit: int = 1,
    theta0: ArrayLike | None = None,
    metric: str = "noiseless_metric",
) -> tuple[np.ndarray, np.ndarray, float]:
    """One episodic learning run: the job function of the harness and of ``sweep``.

    Builds ``task()`` and ``make(θ₀, **setting)`` (with ``seed=seed`` where ``make`` takes
    one: :func:`takes_seed`), runs ``fepg.train.optimize(method, task,
    max_rollouts=budget // unit, seed=seed, monitor=False)`` and computes the metric of
    θ before the first update and after each (monitoring: not counted, not timed).

    Parameters
    ----------
    task : callable
        The task factory, called with no argument.
    make : callable
        The method factory, ``make(theta0, **setting) -> fepg.train.Method``.
    setting : mapping
        Its keywords.
    seed : int
        The seed of the task's noise and of the method.
    budget : int
        The budget in experience: rollouts × ``unit``.
    unit : int
        The experience of one rollout (1: rollouts; the arm's episodes: 500 steps).
    theta0 : array_like, shape (P,), optional
        The start; ``task.theta0``, else zeros of ``task.n_params``, when None.
    metric : str
        A key of :data:`METRICS`.

    Returns
    -------
    used : ndarray, shape (U+1,)
        The experience before the first update and after each (with ``"mean_cost"``,
        shape (U,): after each update, whose rollouts' mean cost is the metric).
    metrics : ndarray, shape (U+1,) or (U,)
        The metric there; a run that diverged (NaN or inf in a rollout) is reported as
        ``used = [0, budget]``, ``metrics = [its value at θ₀, inf]``.
    seconds : float
        The wall time of the learning run.
    """
    tic = time.perf_counter()
    try:
        problem = task()
        start = _start(problem, theta0)
        method = make(start, **setting, **({"seed": seed} if takes_seed(make) else {}))
        with np.errstate(all="ignore"):  # a diverging run is reported, not warned about
            result = optimize(method, problem, max_rollouts=budget // unit, seed=seed,
                              monitor=False)  # fmt: skip
    except FloatingPointError:  # the closed loop or the SDE diverged (NaN or inf)
        return _diverged(task, theta0, budget, time.perf_counter() - tic, metric)
    except ValueError as exc:
        if "NaN or inf" not in str(exc):
            raise
        return _diverged(task, theta0, budget, time.perf_counter() - tic, metric)
    seconds = time.perf_counter() - tic
    rollouts = np.asarray(result.history["rollouts"], dtype=float)
    if metric == "mean_cost":
        if not rollouts.size:
            return np.array([0.0]), np.array([np.nan]), seconds
        return rollouts * unit, np.asarray(result.history["mean_cost"], dtype=float), seconds
    used = np.concatenate([[0.0], rollouts]) * unit
    evaluate = getattr(problem, metric)
    return used, np.array([evaluate(theta) for theta in result.thetas]), seconds


def _start(task: Any, given: ArrayLike | None) -> np.ndarray:
    return theta0(task) if given is None else np.array(given, dtype=float)


def _diverged(task, given, budget, seconds, metric):
    """A run that diverged: its metric is inf from the first update on (never reached)."""
    problem = task()
    start = np.nan if metric == "mean_cost" else getattr(problem, metric)(_start(problem, given))
    return np.array([0.0, float(budget)]), np.array([start, np.inf]), seconds


def run_job(job: tuple) -> tuple[np.ndarray, np.ndarray, float]:
    """One run of the harness.

    An episodic method is :func:`run_one` of ``make_task(task, **options)`` and the
    method's ``factory`` (the setting's ``Method.task_keys`` go to the task, the rest to
    the factory, with the job's seed and the task's ``Method.task_args``); PGSD and the
    true gradient learn online along one trajectory of the arm
    (:func:`fepg.train.run_online`), θ recorded every :data:`ONLINE_EVERY` steps.

    Parameters
    ----------
    job : tuple
        ``(method, task, seed, setting, budget)``: a name of :data:`METHODS`, of
        :data:`TASKS`, an int seed, a setting (dict) and the budget in the task's unit.

    Returns
    -------
    used : ndarray, shape (U+1,)
        The experience before the first update and after each, in the task's unit.
    metrics : ndarray, shape (U+1,)
        The noiseless metric of θ before the first update and after each (monitoring:
        not counted, not used); inf from the first update on if the run diverged.
    seconds : float
        The wall time of the learning run.
    """
    name, task_name, seed, setting, budget = job
    spec = METHODS[name]
    if spec.kind == "online":
        return _online(spec, task_name, seed, setting, budget)
    options = {k: v for k, v in setting.items() if k in spec.task_keys}
    chosen = {k: v for k, v in setting.items() if k not in spec.task_keys}
    task = functools.partial(make_task, task_name, **options)
    unit = EPISODE if task_name == "arm" else 1
    factory = spec.factory
    if spec.task_args:  # e.g. PI2's n_steps: read from the job's task
        probe = task()
        factory = functools.partial(factory, **{k: getattr(probe, k) for k in spec.task_args})
    return run_one(task, factory, chosen, seed, budget, unit=unit)


def _online(spec, task_name, seed, setting, budget):
    """PGSD or the true gradient along one trajectory of the arm -> (used, metrics, s)."""
    tic = time.perf_counter()
    try:
        base = arm_tracking("pd")
        estimator = base.signed_derivative() if spec.make == "signed" else base.model_gradient()
        n_steps = min(budget, ONLINE_STEPS if budget >= BUDGETS["arm"] else QUICK_ONLINE_STEPS)
        learner = RecedingHorizon(estimator, step_size=setting["step_size"])
        result = run_online(learner, base, base.theta0, n_steps=n_steps, seed=seed)
    except FloatingPointError:  # the closed loop diverged (NaN or inf)
        return _diverged(functools.partial(make_task, task_name), None, budget,
                         time.perf_counter() - tic, "noiseless_metric")  # fmt: skip
    except ValueError as exc:
        if "NaN or inf" not in str(exc):
            raise
        return _diverged(functools.partial(make_task, task_name), None, budget,
                         time.perf_counter() - tic, "noiseless_metric")  # fmt: skip
    seconds = time.perf_counter() - tic
    task = make_task(task_name)
    thetas = [task.params(th) for th in result.history["step_thetas"][::ONLINE_EVERY]]
    used = np.arange(len(thetas), dtype=float) * ONLINE_EVERY
    return used, np.array([task.noiseless_metric(theta) for theta in thetas]), seconds


def send_by_value(objects: Iterable[Any]) -> None:
    """Have cloudpickle send the code of these objects' own modules by value.

    The module that defines each object (a function, a class, a ``functools.partial``'s
    function, else the object's class) is registered with
    ``cloudpickle.register_pickle_by_value`` unless it is part of fepg, ``__main__``
    (sent by value anyway), the standard library or an installed package: so a user's
    task factory or method from a script or a file the workers cannot import runs there.

    Parameters
    ----------
    objects : iterable
        Task factories, tasks, method factories, job functions.
    """
    import cloudpickle

    for obj in objects:
        for name in _modules(obj):
            module = sys.modules.get(name)
            if module is not None and _own(name, module):
                cloudpickle.register_pickle_by_value(module)


def _modules(obj: Any) -> list[str]:
    """The names of the modules that define ``obj`` (a partial: its function and arguments)."""
    if isinstance(obj, functools.partial):
        inner = [obj.func, *obj.args, *obj.keywords.values()]
        return [name for part in inner for name in _modules(part)]
    if inspect.isfunction(obj) or inspect.isclass(obj) or inspect.ismethod(obj):
        return [getattr(obj, "__module__", "") or ""]
    return [type(obj).__module__]


_INSTALLED = tuple({os.path.realpath(sysconfig.get_paths()[k]) for k in ("purelib", "platlib")})
"""The folders of installed packages, whose modules the workers import by name."""


def _own(name: str, module: Any) -> bool:
    """Whether ``module`` is the user's own code (not fepg, __main__, stdlib, installed)."""
    top = name.split(".")[0]
    if name == "__main__" or top == "fepg" or top in sys.stdlib_module_names:
        return False
    file = getattr(module, "__file__", None)
    if not file:
        return False  # a built-in or a namespace: nothing to send
    return not os.path.realpath(file).startswith(_INSTALLED)


def run_jobs(
    jobs: Sequence[tuple],
    executor: Executor | None = None,
    fn: Callable = run_job,
    *,
    progress: bool | None = None,
    desc: str = "harness",
) -> list[Any]:
    """``fn`` mapped over the jobs in order: serially, or with a concurrent.futures executor.

    Parameters
    ----------
    jobs : sequence of tuple
        The jobs (:func:`run_job`'s argument).
    executor : concurrent.futures.Executor, optional
        Where the jobs run (a process pool, ``distributed.Client(...).get_executor()``);
        serially when None. The workers need fepg installed.
    fn : callable
        The job function, serialised once with cloudpickle; one of your own modules
        (not fepg, not an installed package, :func:`send_by_value`) travels by value, so
        the workers need not import that module.
    progress : bool or None
        Show a progress bar (tqdm, on standard error) over the jobs as they complete;
        None (default): only when standard error is a terminal.
    desc : str
        The bar's label.

    Returns
    -------
    list
        ``fn(job)`` for every job, in order. A worker that dies raises
        ``fepg.sde.ExecutorError`` naming its job.
    """
    jobs = list(jobs)
    if executor is not None:
        send_by_value([fn])
    shared = None if executor is None else dumps(fn, {"the job function": fn}, executor)
    labels = [f"job {i} {job[:3]}" for i, job in enumerate(jobs)]
    if not progress_flag(progress):
        return run_chunks(call, fn, shared, [(job,) for job in jobs], labels, executor)
    from tqdm.auto import tqdm

    with tqdm(total=len(jobs), unit="jobs", desc=desc, leave=False) as bar:
        return run_chunks(call, fn, shared, [(job,) for job in jobs], labels, executor,
                          on_done=lambda _: bar.update(1))  # fmt: skip


def make_executor(workers: int, scheduler: str | None) -> tuple[Executor | None, Callable]:
    """The executor of ``--workers``/``--scheduler`` and a function that releases it.

    Parameters
    ----------
    workers : int
        Processes of a local pool; serial (None) when 1 or less.
    scheduler : str or None
        The address of a Dask scheduler (e.g. ``tcp://10.0.0.5:8786``): its
        ``distributed.Client(address).get_executor()``; takes precedence over ``workers``.

    Returns
    -------
    executor : concurrent.futures.Executor or None
    release : callable
        Shuts the pool down or closes the client.
    """
    if scheduler:
        from distributed import Client

        client = Client(scheduler)
        return client.get_executor(), client.close
    if workers > 1:
        pool = ProcessPoolExecutor(workers)
        return pool, pool.shutdown
    return None, lambda: None
