"""The harness's jobs: one learning run each, serially or on any executor.

A job is ``(method, task, seed, setting, budget)``; it builds its task and seeds itself,
so a serial run and one on a ``concurrent.futures.Executor`` (a process pool, a Dask
cluster's ``Client(ADDRESS).get_executor()``) give identical results, wall times apart.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import Any

import numpy as np

from fepg.sde.executors import call, dumps, progress_flag, run_chunks
from fepg.tasks import arm_tracking
from fepg.train import FixedStep, GradientDescent, LineSearch, RecedingHorizon, optimize, run_online

from ._registry import (
    BUDGETS,
    DECAY,
    EPISODE,
    METHODS,
    ONLINE_EVERY,
    ONLINE_STEPS,
    QUICK_ONLINE_STEPS,
    K,
    make_task,
    theta0,
)

__all__ = ["make_executor", "run_job", "run_jobs"]


def run_job(job: tuple) -> tuple[np.ndarray, np.ndarray, float]:
    """One run of the harness.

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
    tic = time.perf_counter()
    try:
        used, thetas, task = _learn(METHODS[name], task_name, seed, setting, budget)
    except FloatingPointError:  # the closed loop or the SDE diverged (NaN or inf)
        return _diverged(task_name, budget, time.perf_counter() - tic)
    except ValueError as exc:
        if "NaN or inf" not in str(exc):
            raise
        return _diverged(task_name, budget, time.perf_counter() - tic)
    seconds = time.perf_counter() - tic
    metrics = np.array([task.noiseless_metric(theta) for theta in thetas])
    return used, metrics, seconds


def _diverged(task_name, budget, seconds):
    """A run that diverged: its metric is inf from the first update on (never reached)."""
    task = make_task(task_name)
    start = task.noiseless_metric(theta0(task))
    return np.array([0.0, float(budget)]), np.array([start, np.inf]), seconds


def _learn(spec, task_name, seed, setting, budget):
    """The learning run of one job -> (used (U+1,), thetas (U+1, P), task)."""
    if spec.kind == "online":
        base = arm_tracking("pd")
        estimator = base.signed_derivative() if spec.make == "signed" else base.model_gradient()
        n_steps = min(budget, ONLINE_STEPS if budget >= BUDGETS["arm"] else QUICK_ONLINE_STEPS)
        learner = RecedingHorizon(estimator, step_size=setting["step_size"])
        result = run_online(learner, base, base.theta0, n_steps=n_steps, seed=seed)
        task = make_task(task_name)
        thetas = [task.params(th) for th in result.history["step_thetas"][::ONLINE_EVERY]]
        return np.arange(len(thetas), dtype=float) * ONLINE_EVERY, thetas, task
    exploration = setting.get("exploration") if spec.kind == "gradient" else None
    task = make_task(task_name, exploration)
    per_rollout = EPISODE if task_name == "arm" else 1
    if spec.kind == "gradient":
        step = (LineSearch(setting["step_size"]) if spec.regime == "b"
                else FixedStep(setting["step_size"], decay=DECAY))  # fmt: skip
        method = GradientDescent(spec.make, theta0(task), n_rollouts=K, step=step)
    else:
        method = spec.make(theta0(task), setting, seed)
    with np.errstate(all="ignore"):  # a diverging run is reported, not warned about
        result = optimize(method, task, max_rollouts=budget // per_rollout, seed=seed,
                          monitor=False)  # fmt: skip
    used = np.concatenate([[0.0], result.history["rollouts"]]) * per_rollout
    return used, result.thetas, task


def run_jobs(
    jobs: Sequence[tuple],
    executor: Executor | None = None,
    fn: Callable = run_job,
    *,
    progress: bool | None = None,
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
        The job function; a function of a module outside fepg (not ``__main__``) travels
        by value (cloudpickle), so the workers need not import that module.
    progress : bool or None
        Show a progress bar (tqdm, on standard error) over the jobs as they complete;
        None (default): only when standard error is a terminal.

    Returns
    -------
    list
        ``fn(job)`` for every job, in order. A worker that dies raises
        ``fepg.sde.ExecutorError`` naming its job.
    """
    jobs = list(jobs)
    name = getattr(fn, "__module__", "") or ""
    module = sys.modules.get(name)
    if (executor is not None and module is not None and name != "__main__"
            and name.split(".")[0] != "fepg"):  # fmt: skip
        import cloudpickle  # __main__ goes by value anyway

        cloudpickle.register_pickle_by_value(module)
    shared = None if executor is None else dumps(fn, {"the job function": fn}, executor)
    labels = [f"job {i} {job[:3]}" for i, job in enumerate(jobs)]
    if not progress_flag(progress):
        return run_chunks(call, fn, shared, [(job,) for job in jobs], labels, executor)
    from tqdm.auto import tqdm

    with tqdm(total=len(jobs), unit="jobs", desc="harness", leave=False) as bar:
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
