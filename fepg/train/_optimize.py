r"""The ask/tell loop: any method of the family (:class:`AskTell`) on any task.

Each update asks the method for rollouts, has the task answer and tells the method the
answer. What a method asks for decides how the task answers (and what is counted):

- an array (K, P), parameter-space methods (:class:`CEM`, :class:`PIBB`, :class:`CMAES`,
  :class:`EpisodicREPS`, :class:`PoWER`, :class:`ParameterGradient`): one rollout per
  row, ``task.costs(thetas, seed) -> (K,)``; K rollouts;
- an array (K, N, P) of per-step parameters (:class:`PI2`): ``task.step_costs(thetas,
  seed) -> (K, N)``; K rollouts;
- a :class:`Rollouts` request (:class:`GradientDescent`, the free-energy and
  likelihood-ratio gradients): ``"actions"``, K noisy rollouts at θ with their scores,
  ``task.rollouts(theta, seed, n_rollouts=K)`` (a :class:`fepg.tasks.Batch`), K
  rollouts; ``"noiseless"``, ``task.noiseless_cost(theta)`` per row, each counted.

The noisy answers draw from the child ``i`` of ``root_seed(seed)`` for the i-th noisy
request (that is, update i), as :func:`fepg.train.train`. The monitoring cost of the mean
(``task.noiseless_cost(method.mean)``) does not influence learning and is not counted.

A checkpoint resumes a method in one of two ways, by what the method has:

- ``state()`` and ``load_state(state)`` (every method of the family but :class:`CMAES`):
  the checkpoint holds the method's state after the last update, which is loaded;
- neither (:class:`CMAES`, whose ``cma`` saves its state only by pickle): *replay*. The
  checkpoint holds every request since the start (the asked parameters: (K, P), (K, N, P)
  or a noiseless request's θ (M, P)) and the answer told ((K,), (K, N) or (M,)); the
  resumed run asks the new method again and tells it the recorded answers, request by
  request, without a rollout, then goes on. The method must be deterministic given its
  seed and the answers: each replayed ask must be the recorded one bit for bit, and the
  mean after each replayed update the recorded θ, else the run is refused (naming the
  file and the update). A method resumed by replay cannot ask for ``"actions"`` rollouts
  (their answer, a :class:`fepg.tasks.Batch`, is not recorded).
"""

from __future__ import annotations

import json
import time
from os import PathLike
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde import SeedLike, root_seed
from fepg.sde.checks import count, flag
from fepg.sde.executors import progress_flag
from fepg.sde.files import FileFormatError, npz_path

from ._ask_tell import AskTell
from ._checkpoint import checkpoint_file, read_checkpoint, seed_key, write_checkpoint
from ._gradient_descent import Rollouts
from ._result import History, LearningResult

__all__ = ["CostTask", "optimize"]

_FIXED = ("update", "rollouts", "steps", "cost", "mean_cost", "grad_norm", "step_size", "seconds")


@runtime_checkable
class CostTask(Protocol):
    """A task that returns the total cost of one noisy rollout per parameter vector,
    e.g. :class:`fepg.tasks.LinearQuadraticTask`; ``noiseless_cost(theta)`` is optional."""

    def costs(self, thetas: ArrayLike, seed: Any) -> NDArray[np.float64]:
        """One rollout per row of ``thetas``, each with its own noise.

        Parameters
        ----------
        thetas : array_like, shape (K, P)
            One parameter vector per rollout.
        seed : int, Generator, SeedSequence or None
            The noise of the rollouts.

        Returns
        -------
        ndarray, shape (K,)
            The total cost of each rollout.
        """
        ...


def optimize(
    method: AskTell,
    task: CostTask,
    *,
    max_rollouts: int,
    seed: SeedLike = None,
    monitor: bool = True,
    progress: bool | None = None,
    checkpoint: str | PathLike | None = None,
) -> LearningResult:
    """Run any method of the family on a task until the rollout budget is spent.

    Parameters
    ----------
    method : AskTell or GradientDescent or PI2
        :class:`CEM`, :class:`PIBB`, :class:`EpisodicREPS`, :class:`CMAES`,
        :class:`PoWER`, :class:`ParameterGradient` (its own ``seed`` draws the samples),
        :class:`PI2` (per-step parameters) or :class:`GradientDescent` (an action-space
        estimator such as :class:`fepg.gradients.FreeEnergy` with a step rule).
    task : CostTask
        Whatever the method's requests need (module docstring): ``costs(thetas (K, P),
        seed) -> (K,)``, ``step_costs(thetas (K, N, P), seed) -> (K, N)``,
        ``rollouts(theta (P,), seed, n_rollouts=K) -> Batch`` or
        ``noiseless_cost(theta (P,)) -> float``; ``task.n_steps`` (time steps per
        rollout) is used when present.
    max_rollouts : int
        >= 0; stop before a request would exceed this many rollouts.
    seed : int, Generator, SeedSequence or None
        The task's noise: the i-th noisy request (update i) uses the child ``i`` of
        ``root_seed(seed)``.
    monitor : bool
        Record ``task.noiseless_cost(method.mean)`` after each update (not counted).
    progress : bool or None
        Show a progress bar (tqdm, on standard error) over the rollout budget; None
        (default): only when standard error is a terminal.
    checkpoint : path, optional
        ``.npz`` (appended when missing) written atomically after every update and
        resumed from if it exists: the method's ``state()`` (arrays and JSON-able
        values, no pickle), the thetas, the history, the rollouts used and the count of
        noisy requests; for a method without ``state()`` and ``load_state(state)``
        (:class:`CMAES`) every request and its answer instead, replayed on resume
        (module docstring). A resumed run gives the uninterrupted run's thetas and
        history (but the wall times). Needs a fixed ``seed``; a checkpoint of another
        configuration (the method's repr and starting state, or its starting mean when
        replayed, the task, the seed, ``monitor``) is refused with both named, and a
        replay that does not give the recorded asks and means is refused naming the
        update where it diverged.

    Returns
    -------
    LearningResult
        ``thetas`` (U+1, P): the method's mean before the first update and after each;
        ``costs`` (U,): the noiseless cost of the mean after each update (NaN without
        ``monitor`` or ``task.noiseless_cost``). ``history`` holds ``"update"``,
        ``"rollouts"`` (every rollout counted, a line search's evaluations among them),
        ``"steps"`` (rollouts × ``task.n_steps``, 0 when unknown),
        ``"cost"`` (= ``costs``), ``"mean_cost"`` (the mean total cost of the update's
        noisy rollouts), ``"grad_norm"`` and ``"step_size"`` (NaN unless the method
        reports them),
        ``"seconds"`` and every other diagnostic the method's ``tell`` returns.
    """
    if not (callable(getattr(method, "ask", None)) and callable(getattr(method, "tell", None))
            and hasattr(method, "mean")):  # fmt: skip
        raise TypeError(
            f"method must have ask(), tell(asked, answer) and mean (e.g. fepg.train.CEM, "
            f"fepg.train.GradientDescent), got {type(method).__name__}"
        )
    budget = count(max_rollouts, "max_rollouts", minimum=0)
    monitor = flag(monitor, "monitor")
    config, replayed = None, False
    if checkpoint is not None:
        replayed = _replayed(method)
        config = _checkpoint_config(method, task, seed, monitor, checkpoint, replayed)
    bar = None
    if progress_flag(progress):
        from tqdm.auto import tqdm

        bar = tqdm(total=budget, unit="rollouts", desc=type(method).__name__, leave=False)
    noiseless = getattr(task, "noiseless_cost", None) if monitor else None
    steps_per_rollout = int(getattr(task, "n_steps", 0))
    root = root_seed(seed)
    history = History(*_FIXED)
    thetas = [method.mean]
    keys: tuple[str, ...] | None = None
    used, update, noisy, mean_cost, elapsed = 0, 0, 0, np.nan, 0.0
    log: list[tuple[str, NDArray, NDArray]] | None = [] if replayed else None
    if checkpoint is not None and npz_path(checkpoint).exists():
        thetas, records, keys, used, noisy, elapsed, log = _load(
            checkpoint, config, method, replayed
        )
        for record in records:
            history.append(**record)
        update = len(records)
    if bar is not None:
        bar.update(min(used, budget))
    tic = time.perf_counter()
    while True:
        asked = method.ask()
        kind, n = _kind(asked)
        if used + n > budget:
            break
        if log is not None and kind == "actions":
            raise TypeError(
                f"{type(method).__name__} has no state() and load_state(state), so a "
                "checkpoint resumes it by replaying its requests, but it asks for 'actions' "
                "rollouts, whose answer (a Batch) is not recorded; give it state() and "
                "load_state(state), or run it without a checkpoint"
            )
        seq = np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, noisy))
        answer = _answer(task, kind, asked, seq)
        if kind != "noiseless":
            noisy += 1
            mean_cost = float(_total_costs(answer).mean())
        used += n
        if log is not None:
            log.append((kind, _asked_array(asked), np.array(answer, dtype=float)))
        info = method.tell(asked, answer)
        if info is None:  # the update needs more evaluations (a line search)
            continue
        info = dict(info)
        if keys is None:
            keys = tuple(sorted(info))
        elif tuple(sorted(info)) != keys:
            raise ValueError(f"method.tell returned the keys {sorted(info)}, before {list(keys)}")
        mean = method.mean
        record = {
            "update": update,
            "rollouts": used,
            "steps": used * steps_per_rollout,
            "cost": float(noiseless(mean)) if noiseless is not None else np.nan,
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
            _save(checkpoint, config, method, thetas, history, keys, used, noisy, log)
        if bar is not None:
            bar.update(used - bar.n)
            bar.set_postfix(cost=f"{record['cost']:.4g}")
    if bar is not None:
        bar.close()
    arrays = history.arrays()
    return LearningResult(np.array(thetas), arrays["cost"], arrays)


def _kind(asked: Any) -> tuple[str, int]:
    """What a request asks for and how many rollouts answering it costs."""
    if isinstance(asked, Rollouts):
        return asked.kind, asked.n_rollouts
    shape = np.shape(asked)
    if len(shape) == 2:
        return "parameters", shape[0]
    if len(shape) == 3:
        return "steps", shape[0]
    raise ValueError(
        f"method.ask() must return thetas (K, P), per-step thetas (K, N, P) or a "
        f"fepg.train.Rollouts request, got shape {shape}"
    )


def _answer(task: Any, kind: str, asked: Any, seed: np.random.SeedSequence) -> Any:
    """The task's answer to one request, checked: finite, of the shape asked."""
    need = {"parameters": "costs", "steps": "step_costs", "actions": "rollouts",
            "noiseless": "noiseless_cost"}[kind]  # fmt: skip
    if not callable(getattr(task, need, None)):
        raise TypeError(
            f"the method asks for {kind!r} rollouts, which need task.{need}(...); "
            f"{type(task).__name__} has none"
        )
    if kind == "actions":
        return task.rollouts(asked.thetas[0], seed, n_rollouts=asked.n_rollouts)
    if kind == "noiseless":
        out = np.array([task.noiseless_cost(theta) for theta in asked.thetas], dtype=float)
        expected: tuple[int, ...] = (asked.thetas.shape[0],)
    else:
        thetas = np.asarray(asked, dtype=float)
        out = np.asarray(getattr(task, need)(thetas, seed), dtype=float)
        expected = thetas.shape[:1] if kind == "parameters" else thetas.shape[:2]
    if out.shape != expected or not np.all(np.isfinite(out)):
        raise ValueError(
            f"task.{need} returned shape {out.shape}"
            f"{' holding NaN or inf' if out.shape == expected else ''}; expected {expected} "
            "finite costs"
        )
    return out


def _total_costs(answer: Any) -> NDArray[np.float64]:
    """Each rollout's total cost in a noisy answer: costs (K,), step costs (K, N) or a Batch."""
    if hasattr(answer, "cost"):
        return np.asarray(answer.cost, dtype=float)
    return answer if answer.ndim == 1 else answer.sum(axis=1)


def _replayed(method: Any) -> bool:
    """Whether a checkpoint resumes ``method`` by replay: it has neither ``state()`` nor
    ``load_state(state)`` (with both, by its state; with one only, a TypeError)."""
    has = [callable(getattr(method, name, None)) for name in ("state", "load_state")]
    if any(has) and not all(has):
        missing = "load_state(state)" if has[0] else "state()"
        raise TypeError(
            f"{type(method).__name__} cannot be checkpointed: it has "
            f"{'state()' if has[0] else 'load_state(state)'} but no {missing} (a method "
            "has both, or neither and is resumed by replay)"
        )
    return not any(has)


def _checkpoint_config(
    method: Any, task: Any, seed: SeedLike, monitor: bool, path: Any, replayed: bool
) -> str:
    """The configuration a checkpoint is written for (JSON), the checks of a checkpointed run."""
    checkpoint_file(path, seed)
    fingerprint = getattr(task, "fingerprint", None)
    if replayed:  # the seed of the method is checked by the replay itself
        start = {"mean": np.asarray(method.mean, dtype=float).tolist()}
    else:
        start = {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                 for k, v in method.state().items()}  # fmt: skip
    config = {"method": repr(method), "start": start, "monitor": monitor,
              "seed": seed_key(seed),
              "task": fingerprint() if callable(fingerprint) else type(task).__name__}  # fmt: skip
    if replayed:
        config["resume"] = "replay"
    return json.dumps(config, sort_keys=True)


def _asked_array(asked: Any) -> NDArray[np.float64]:
    """The parameters of a request (a copy): thetas (K, P) or (K, N, P), or a noiseless
    request's thetas (M, P)."""
    return np.array(asked.thetas if isinstance(asked, Rollouts) else asked, dtype=float)


def _bits(a: NDArray) -> tuple:
    """An array's shape and bytes as float64: equal only if equal bit for bit."""
    a = np.ascontiguousarray(a, dtype=float)
    return a.shape, a.tobytes()


def _replay(path, method, log, thetas, n) -> None:
    """Re-ask ``method`` and tell it the recorded answers, request by request (no rollout);
    a replayed ask or mean that is not the recorded one bit for bit is a ValueError."""

    def diverged(update, i, what):
        return ValueError(
            f"checkpoint {path} does not replay: at update (generation) {update}, request "
            f"{i} of {len(log)}, {what} is not the one recorded; the method is not "
            "deterministic given its seed and the answers, or it is configured otherwise "
            "than the run that wrote the checkpoint (another seed?); delete the checkpoint "
            "to start over"
        )

    update = 0
    for i, (kind, recorded, answer) in enumerate(log, start=1):
        asked = method.ask()
        if _kind(asked)[0] != kind or _bits(_asked_array(asked)) != _bits(recorded):
            raise diverged(update, i, f"method.ask() (a {kind!r} request)")
        if method.tell(asked, answer.copy()) is None:
            continue
        if update >= n or _bits(np.asarray(method.mean)) != _bits(thetas[update + 1]):
            raise diverged(update, i, "the mean after the update")
        update += 1
    if update != n:
        raise diverged(update, len(log), f"the number of updates ({update}; {n} recorded)")


def _log_arrays(log) -> tuple[list, dict[str, NDArray]]:
    """The replay log as ``meta`` (each request's kind and shapes) and two flat arrays."""
    meta = [[kind, list(a.shape), list(b.shape)] for kind, a, b in log]
    empty = np.zeros(0)
    arrays = {
        "replay/asked": np.concatenate([a.ravel() for _, a, _ in log] or [empty]),
        "replay/answers": np.concatenate([b.ravel() for _, _, b in log] or [empty]),
    }
    return meta, arrays


def _read_log(data, entries) -> list[tuple[str, NDArray, NDArray]]:
    """The replay log of a checkpoint, checked (a KeyError, TypeError or ValueError when
    damaged)."""
    flat = {k: data[f"replay/{k}"] for k in ("asked", "answers")}
    if any(a.dtype.kind != "f" or a.ndim != 1 for a in flat.values()):
        raise ValueError("replay/asked and replay/answers must be flat float arrays")
    if not isinstance(entries, list):
        raise TypeError(f"the replay log is {entries!r:.80}, not a list")
    log, at = [], {"asked": 0, "answers": 0}
    ndims = {"parameters": (2, 1), "steps": (3, 2), "noiseless": (2, 1)}
    for entry in entries:
        kind, shapes = entry[0], entry[1:]
        if (kind not in ndims or len(shapes) != 2
                or [len(s) for s in shapes] != list(ndims[kind])
                or not all(isinstance(d, int) and d >= 0 for s in shapes for d in s)):  # fmt: skip
            raise ValueError(f"a replay entry {entry!r:.80} is not [kind, shape, shape]")
        pair = []
        for key, shape in zip(("asked", "answers"), shapes, strict=True):
            size = int(np.prod(shape))
            if at[key] + size > flat[key].size:
                raise ValueError(f"replay/{key} holds fewer numbers than its entries need")
            pair.append(flat[key][at[key] : at[key] + size].reshape(shape))
            at[key] += size
        log.append((kind, pair[0], pair[1]))
    if any(at[k] != flat[k].size for k in at):
        raise ValueError("replay/asked or replay/answers holds more numbers than its entries")
    return log


def _save(path, config, method, thetas, history, keys, used, noisy, log) -> None:
    """The checkpoint after an update: method state (or the replay log), thetas, history,
    counters (atomic)."""
    records = history.arrays()
    if log is None:
        state = method.state()
        arrays = {f"method/{k}": np.asarray(v) for k, v in state.items()
                  if isinstance(v, np.ndarray)}  # fmt: skip
        head = {"method": {k: v for k, v in state.items() if not isinstance(v, np.ndarray)}}
    else:
        entries, arrays = _log_arrays(log)
        head = {"replay": entries}
    meta = {"config": config, **head, "keys": list(keys or ()), "used": used, "noisy": noisy,
            "history": list(records)}  # fmt: skip
    columns = {f"history/{k}": v for k, v in records.items()}
    write_checkpoint(path, meta, {"thetas": np.array(thetas), **columns, **arrays})


def _load(path, config, method, replayed):
    """Thetas, per-update records, info keys, rollouts used, noisy requests, seconds and
    the replay log (None unless ``replayed``) of a checkpoint of this configuration, the
    method's state loaded or its requests replayed."""
    path = npz_path(path)
    data, meta = read_checkpoint(
        path, config, "another method, its settings or start, task, seed or monitor"
    )
    try:
        thetas = np.asarray(data["thetas"], dtype=float)
        names = [str(k) for k in meta["history"]]
        columns = {k: np.asarray(data[f"history/{k}"], dtype=float) for k in names}
        n = thetas.shape[0] - 1
        if n < 1 or any(c.shape != (n,) for c in columns.values()) or "seconds" not in columns:
            raise ValueError(f"{n} updates need {n} history entries of every field")
        keys = tuple(str(k) for k in meta["keys"])
        used, noisy = int(meta["used"]), int(meta["noisy"])
        log = None
        if replayed:
            log = _read_log(data, meta["replay"])
        else:
            state = dict(meta["method"])
            prefix = "method/"
            state.update({k[len(prefix) :]: data[k] for k in data if k.startswith(prefix)})
            method.load_state(state)
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        raise FileFormatError(f"checkpoint {path} is damaged: {exc!r}") from None
    if log is not None:
        _replay(path, method, log, thetas, n)
    records = [{k: float(columns[k][i]) for k in names} for i in range(n)]
    elapsed = float(columns["seconds"][-1])
    return [row for row in thetas], records, keys, used, noisy, elapsed, log
