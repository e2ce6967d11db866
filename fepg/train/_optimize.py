r"""The episodic loop: any method (:class:`Method`) on any task that answers its requests.

Each update asks the method for rollouts, has the task answer and tells the method the
answer. The request's type says which task method answers it and what it costs
(:mod:`fepg.tasks`: :class:`~fepg.tasks.ParameterRollouts`, :class:`~fepg.tasks.StepRollouts`,
:class:`~fepg.tasks.NoisyRollouts`, :class:`~fepg.tasks.NoiselessCosts`); a method that asks
for a request the task does not declare in its ``requests`` is refused before the first
rollout.

The noisy answers draw from the child ``i`` of ``root_seed(seed)`` for the i-th noisy
request (that is, update i for the methods that make one noisy request per update). The
monitoring cost of the mean (``task.noiseless_cost(method.mean)``) does not influence
learning and is not counted.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from concurrent.futures import Executor
from os import PathLike
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fepg.sde import SeedLike, root_seed
from fepg.sde.checks import count, flag
from fepg.sde.executors import check_executor, progress_flag
from fepg.sde.files import FileFormatError
from fepg.tasks import NoiselessCosts, Request, StepCosts, answered_requests

from ._checkpoint import (
    checkpoint_file,
    checkpoint_lock,
    holds_lock,
    load_run,
    save_run,
    seed_key,
)
from ._method import Method
from ._result import DivergedError, History, LearningResult

__all__ = ["optimize"]

_FIXED = (
    "update", "rollouts", "steps", "cost", "metric", "mean_cost", "grad_norm", "step_size",
    "seconds",
)  # fmt: skip

Callback = Callable[[int, NDArray[np.float64], dict], "bool | None"]


def optimize(
    method: Method,
    task: Any,
    *,
    max_rollouts: int,
    seed: SeedLike = None,
    callback: Callback | None = None,
    checkpoint: str | PathLike | None = None,
    progress: bool | None = None,
    executor: Executor | None = None,
    monitor: bool = True,
) -> LearningResult:
    """Run a method on a task until the rollout budget is spent or the method stops.

    Parameters
    ----------
    method : Method
        Any method of :mod:`fepg.train`: :class:`CEM`, :class:`PIBB`,
        :class:`EpisodicREPS`, :class:`CMAES`, :class:`PoWER`, :class:`ParameterGradient`
        (PGPE), :class:`PI2` (per-step parameters), :class:`GradientDescent` (an
        action-space estimator such as :class:`fepg.gradients.FreeEnergy` with a step
        rule) or :class:`JumpSignRule`.
    task : object
        A task whose ``requests`` include every request type in ``method.asks`` (e.g.
        :func:`fepg.tasks.via_point_task`); ``task.n_steps`` (time steps per rollout) is
        used when present.
    max_rollouts : int
        >= 0; stop before a request would exceed this many rollouts. Inside an update,
        a line search's trial beyond the budget is not evaluated and counts as no better
        (inf), so every rollout spent belongs to a recorded update.
    seed : int, Generator, SeedSequence or None
        The task's noise: the i-th noisy request uses the child ``i`` of
        ``root_seed(seed)``.
    callback : callable, optional
        ``callback(update, theta, record)`` after each update (``update`` counts from 1,
        ``record`` is the update's history row); returning True stops the run.
    checkpoint : path, optional
        ``.npz`` (appended when missing) written atomically after every update and
        resumed from if it exists: the method's ``state()`` (arrays and JSON-able values,
        no pickle), the thetas, the history and the counters. A resumed run gives the
        uninterrupted run's thetas and history (but the wall times). Needs a fixed
        ``seed``. A second run on a checkpoint that a live run holds (``<file>.lock``) is
        refused (RuntimeError); a checkpoint of another configuration (the method's repr
        and starting state, the task, the seed, ``monitor``) is refused with the
        differences named.
    progress : bool or None
        Show a progress bar (tqdm, on standard error) over the rollout budget; None
        (default): only when standard error is a terminal.
    executor : concurrent.futures.Executor, optional
        Where the task runs the blocks of paths of its answers (the same numbers as
        without it), passed to every task method of ``method.asks`` that takes an
        ``executor`` keyword; refused before the first rollout when none does, or when
        the task's ``why_not_executor(request_type)`` gives a reason for each (e.g. a
        primitive whose rollouts are one vectorised filter pass, which gains nothing).
    monitor : bool
        Record ``task.noiseless_cost(method.mean)`` and ``task.noiseless_metric(method.mean)``
        (where the task has them; from one rollout where it has ``noiseless_summary``)
        after each update (not counted).

    Returns
    -------
    LearningResult
        ``thetas`` (U+1, P): the method's mean before the first update and after each;
        ``costs`` (U,): the noiseless cost of the mean after each update (NaN without
        ``monitor`` or ``task.noiseless_cost``). ``history`` holds ``"update"``,
        ``"metric"`` (the task's noiseless metric of the mean, NaN without it),
        ``"rollouts"`` (every rollout counted, a line search's evaluations among them),
        ``"steps"`` (rollouts × ``task.n_steps``, 0 when unknown), ``"cost"`` (=
        ``costs``), ``"mean_cost"`` (the mean total cost of the update's noisy rollouts),
        ``"grad_norm"`` and ``"step_size"`` (NaN unless the method reports them),
        ``"seconds"`` and every other diagnostic the method's ``tell`` returns.
        ``stopped`` says why the run ended.

    Raises
    ------
    DivergedError
        A rollout diverged (NaN or inf); its ``result`` holds the run up to the last update.
    """
    _check_method(method)
    asks = tuple(method.asks)
    answered = answered_requests(task)
    missing = [kind for kind in asks if kind not in answered]
    if missing:
        raise TypeError(
            f"{type(method).__name__} asks for {', '.join(k.__name__ for k in missing)} "
            f"(task.{missing[0].task_method}), which the {_task_name(task)} task does not "
            f"answer (it answers {', '.join(k.__name__ for k in answered)})"
        )
    n_params = getattr(task, "n_params", None)
    shape = np.shape(method.mean)
    if isinstance(n_params, int) and shape != (n_params,):
        raise ValueError(
            f"theta0 must have shape ({n_params},) (P of the {_task_name(task)} task), got the "
            f"method's θ of shape {shape}"
        )
    budget = count(max_rollouts, "max_rollouts", minimum=0)
    monitor = flag(monitor, "monitor")
    if callback is not None and not callable(callback):
        raise TypeError(f"callback must be callable (update, theta, record), got {callback!r}")
    executor = check_executor(executor)
    remote: tuple[type[Request], ...] = ()
    if executor is not None:
        remote = tuple(kind for kind in asks if kind.takes_executor(task))
        why_not = getattr(task, "why_not_executor", None)
        reasons = [why_not(kind) for kind in remote] if callable(why_not) else []
        if remote and reasons and all(reasons):  # refused before the first rollout
            raise ValueError(f"executor: {reasons[0]}")
        if not remote:
            raise ValueError(
                f"executor: the {_task_name(task)} task answers "
                f"{', '.join(k.__name__ for k in asks)} with "
                f"{', '.join(f'{k.task_method}()' for k in asks)}, which take no executor "
                "(their rollouts run here); pass executor=None"
            )
    config = None
    if checkpoint is not None:
        checkpoint = checkpoint_file(checkpoint, seed)
        if not holds_lock(checkpoint):  # run again inside the checkpoint's lock
            with checkpoint_lock(checkpoint):
                return optimize(method, task, max_rollouts=budget, seed=seed, callback=callback,
                                checkpoint=checkpoint, progress=progress, executor=executor,
                                monitor=monitor)  # fmt: skip
        config = _config(method, task, seed, monitor)
    bar = None
    if progress_flag(progress):
        from tqdm.auto import tqdm

        bar = tqdm(total=budget, unit="rollouts", desc=type(method).__name__, leave=False)
    monitored = _monitor(task) if monitor else None
    steps_per_rollout = int(getattr(task, "n_steps", 0))
    root = root_seed(seed)
    history = History(*_FIXED)
    thetas = [method.mean]
    keys: tuple[str, ...] | None = None
    used, noisy, elapsed = 0, 0, 0.0
    if checkpoint is not None and checkpoint.exists():
        saved, records, state, counters, _ = load_run(
            checkpoint, config, "another method, its settings or start, task, seed or monitor",
            thetas[0].shape,
        )  # fmt: skip
        try:
            method.load_state(state)
            used, noisy = int(counters["used"]), int(counters["noisy"])
            keys = tuple(str(k) for k in counters["keys"]) or None
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise FileFormatError(f"checkpoint {checkpoint} is damaged: {exc}") from None
        history.restore(records)
        thetas = list(saved)
        elapsed = float(records["seconds"][-1]) if len(records["seconds"]) else 0.0
    update = len(thetas) - 1
    if bar is not None:
        bar.update(min(used, budget))
    tic = time.perf_counter()
    stopped, mean_cost, within = "budget", np.nan, False
    try:
        while True:
            if not within:  # the method's own criterion, checked between updates
                reason = method.stop()
                if reason:
                    stopped = f"method: {reason}"
                    break
            request = method.ask()
            if type(request) not in asks:
                raise TypeError(
                    f"{type(method).__name__}.ask() returned {request!r:.60}, which is not one "
                    f"of its asks ({', '.join(k.__name__ for k in asks)})"
                )
            if used + request.n_rollouts > budget:
                if not (within and isinstance(request, NoiselessCosts)):
                    break
                # a trial of a line search the budget cannot pay for is not evaluated: it
                # counts as no better (inf), so the update ends with the trials it had
                info = method.tell(request, np.full(request.n_rollouts, np.inf))
            else:
                info = None
                seq = None
                if request.noisy:
                    seq = np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, noisy))
                answer = request.answer_from(
                    task, seq, executor if type(request) in remote else None
                )
                if request.noisy:
                    noisy += 1
                    mean_cost = _mean_total_cost(answer)
                used += request.n_rollouts
                info = method.tell(request, answer)
            within = info is None  # inside an update that needs more evaluations
            if within:
                continue
            info = dict(info)
            if keys is None:
                keys = tuple(sorted(info))
            elif tuple(sorted(info)) != keys:
                raise ValueError(
                    f"{type(method).__name__}.tell returned the keys {sorted(info)}, before "
                    f"{list(keys)}"
                )
            mean = method.mean
            record = {
                "update": update,
                "rollouts": used,
                "steps": used * steps_per_rollout,
                **(
                    monitored(mean) if monitored is not None else {"cost": np.nan, "metric": np.nan}
                ),
                "mean_cost": mean_cost,
                "grad_norm": np.nan,
                "step_size": np.nan,
            }
            record.update({k: float(v) for k, v in info.items()})
            record["seconds"] = elapsed + time.perf_counter() - tic
            history.append(**record)
            thetas.append(mean)
            update += 1
            if checkpoint is not None:
                counters = {"used": used, "noisy": noisy, "keys": list(keys)}
                save_run(checkpoint, config, np.array(thetas), history.arrays(),
                         method.state(), counters)  # fmt: skip
            if bar is not None:
                bar.update(used - bar.n)
                bar.set_postfix(cost=f"{record['cost']:.4g}")
            if callback is not None and callback(update, mean.copy(), dict(record)):
                stopped = "callback"
                break
    except KeyboardInterrupt:
        stopped = "interrupted"
    except FloatingPointError as exc:
        result = _result(thetas, history, f"diverged: {exc}")
        raise DivergedError(f"{exc} (after {update} updates)", result) from exc
    finally:
        if bar is not None:
            bar.close()
    return _result(thetas, history, stopped)


def _result(thetas: list, history: History, stopped: str) -> LearningResult:
    arrays = history.arrays()
    return LearningResult(np.array(thetas), arrays["cost"], arrays, stopped=stopped)


def _monitor(task: Any) -> Callable[[NDArray[np.float64]], dict[str, float]] | None:
    """``mean -> {"cost", "metric"}``, the monitoring of the mean after an update: from one
    rollout where the task has ``noiseless_summary`` (cost and metric at once). A NaN
    from a task method is refused naming it, never recorded in silence."""
    name = type(task).__name__

    def number(value: Any, method: str) -> float:
        try:
            out = float(value)
        except (TypeError, ValueError):
            raise TypeError(f"{name}.{method} must return a number, got {value!r:.60}") from None
        if np.isnan(out):
            raise ValueError(f"{name}.{method} returned NaN for the method's mean")
        return out

    summary = getattr(task, "noiseless_summary", None)
    if callable(summary):

        def both(mean):
            cost, metric = summary(mean)
            return {"cost": number(cost, "noiseless_summary"),
                    "metric": number(metric, "noiseless_summary")}  # fmt: skip

        return both
    cost = getattr(task, "noiseless_cost", None)
    metric = getattr(task, "noiseless_metric", None)
    if cost is None and metric is None:
        return None

    def each(mean):
        return {
            "cost": number(cost(mean), "noiseless_cost") if cost is not None else np.nan,
            "metric": number(metric(mean), "noiseless_metric") if metric is not None else np.nan,
        }

    return each


def _check_method(method: Any) -> None:
    """The method has the protocol's members (a one-line TypeError naming the missing)."""
    needed = ("ask", "tell", "stop", "state", "load_state")
    missing = [name for name in needed if not callable(getattr(method, name, None))]
    missing += [name for name in ("mean", "asks") if not hasattr(method, name)]
    if missing:
        raise TypeError(
            f"method must have asks, mean, ask(), tell(request, answer), stop(), state() and "
            f"load_state(state) (e.g. fepg.train.CEM); {type(method).__name__} lacks {missing}"
        )


def _task_name(task: Any) -> str:
    name = getattr(task, "name", None)
    return name if isinstance(name, str) else type(task).__name__


def _mean_total_cost(answer: Any) -> float:
    """The mean total cost of a noisy answer: costs (K,), StepCosts or a Batch."""
    if isinstance(answer, StepCosts):
        return float(answer.costs.sum(axis=1).mean())
    if hasattr(answer, "cost"):
        return float(np.mean(answer.cost))
    return float(np.mean(answer))


def _config(method: Any, task: Any, seed: SeedLike, monitor: bool) -> str:
    """The configuration a checkpoint is written for (JSON)."""
    fingerprint = getattr(task, "fingerprint", None)
    start = {k: (v.tolist() if isinstance(v, np.ndarray) else v)
             for k, v in method.state().items()}  # fmt: skip
    config = {"loop": "optimize", "method": repr(method), "start": start, "monitor": monitor,
              "seed": seed_key(seed),
              "task": fingerprint() if callable(fingerprint) else type(task).__name__}  # fmt: skip
    return json.dumps(config, sort_keys=True)
