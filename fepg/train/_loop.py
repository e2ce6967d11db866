"""The rollout-batch training loop: θ ← θ − step(∇), any estimator, any task, resumable.

The loop is deliberately small: an estimator (:mod:`fepg.gradients`) turns a
:class:`~fepg.tasks.Batch` into a gradient, a step rule turns the gradient into
a new θ. Step rules are small objects with ``init()`` and ``update(...)``; their
state is a flat dict of floats, so checkpoints are plain ``.npz`` + JSON.

Every rollout counts: the K noisy rollouts of an update and the noiseless
rollouts a line search evaluates. The monitoring rollout that records the
noiseless cost for the learning curve (``monitor=True``) does not influence
learning and is not counted.
"""

from __future__ import annotations

import inspect
import json
import time
from collections.abc import Callable, Generator
from concurrent.futures import Executor
from dataclasses import dataclass
from os import PathLike

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.gradients import GradientEstimate
from fepg.sde import SeedLike, root_seed
from fepg.sde.checks import count, flag, nonnegative, positive
from fepg.sde.executors import check_executor, progress_flag
from fepg.sde.files import FileFormatError

from ._checkpoint import checkpoint_file, history_columns, read_checkpoint, write_checkpoint
from ._protocols import RolloutTask, StepRule
from ._result import LearningResult

__all__ = ["FixedStep", "LineSearch", "checked_estimate", "drive", "train"]

_HISTORY_FIELDS = (
    "update", "rollouts", "steps", "noiseless_cost", "metric", "objective", "grad_norm", "ess",
    "step_size", "seconds",
)  # fmt: skip


@dataclass(frozen=True)
class FixedStep:
    """θ ← θ − α_i ∇ (or − α_i ∇/‖∇‖ with ``normalize``), α_i = α / (1 + decay · i).

    Parameters
    ----------
    step_size : float
        α >= 0.
    decay : float
        >= 0; 0 keeps α fixed.
    normalize : bool
        Step along the unit gradient (α is then a distance in parameter units).
    """

    step_size: float
    decay: float = 0.0
    normalize: bool = False
    uses_noiseless_cost = False  # class attribute: no noiseless rollouts are needed

    def __post_init__(self) -> None:
        object.__setattr__(self, "step_size", nonnegative(self.step_size, "step_size"))
        object.__setattr__(self, "decay", nonnegative(self.decay, "decay"))
        flag(self.normalize, "normalize")

    def init(self) -> dict[str, float]:
        """Initial state.

        Returns
        -------
        dict of str to float
            ``{"i": 0}``: the number of updates so far (the decay's counter).
        """
        return {"i": 0.0}

    def update(
        self,
        state: dict[str, float],
        theta: NDArray[np.float64],
        gradient: NDArray[np.float64],
        cost_at_theta: float,
        evaluate: Callable[[NDArray[np.float64]], float],
    ) -> tuple[NDArray[np.float64], dict[str, float], float, None]:
        """One step (see :class:`fepg.train.StepRule`).

        Parameters
        ----------
        state : dict
            From :meth:`init` or the previous update.
        theta, gradient : ndarray, shape (P,)
        cost_at_theta : float
            Unused.
        evaluate : callable
            Unused (a fixed step needs no evaluations).

        Returns
        -------
        theta : ndarray, shape (P,)
        state : dict
        step_size : float
            α_i.
        cost : None
            The cost at the new θ is not known.
        """
        alpha = self.step_size / (1.0 + self.decay * state["i"])
        direction = gradient / max(np.linalg.norm(gradient), 1e-300) if self.normalize else gradient
        return theta - alpha * direction, {"i": state["i"] + 1}, alpha, None

    def search(
        self,
        state: dict[str, float],
        theta: NDArray[np.float64],
        gradient: NDArray[np.float64],
        cost_at_theta: float | None,
    ) -> Generator[NDArray[np.float64], float, tuple]:
        """:meth:`update` as a generator that asks for no evaluation (see
        :meth:`LineSearch.search`).

        Parameters
        ----------
        state : dict
            From :meth:`init` or the previous update.
        theta, gradient : ndarray, shape (P,)
        cost_at_theta : float or None
            Unused.

        Returns
        -------
        tuple
            ``(theta, state, step_size, None)`` as :meth:`update`, as the generator's value.

        Yields
        ------
        ndarray, shape (P,)
            Nothing: a fixed step needs no trial θ, so the generator returns at once.
        """
        return self.update(state, theta, gradient, cost_at_theta, _no_evaluation)
        yield  # unreachable: makes this function a generator that evaluates nothing


@dataclass(frozen=True)
class LineSearch:
    """Backtracking line search along −∇/‖∇‖ on the noiseless cost, with a parabola.

    Evaluates the noiseless cost at distances α and 2α, fits the parabola through
    them and the current cost, evaluates its minimiser, and keeps the best point
    that lowers the cost; α then becomes that distance (so it adapts over orders
    of magnitude by itself). When nothing lowers the cost, α shrinks and the
    search retries, at most ``max_tries`` times. Exact in three evaluations for a
    quadratic cost.

    Parameters
    ----------
    step_size : float
        First trial distance α > 0 in parameter units.
    shrink : float
        Factor in (0, 1) applied to α after a failed try.
    max_tries : int
        Tries per update (>= 1) before giving up (θ then stays).
    """

    step_size: float = 1.0
    shrink: float = 0.25
    max_tries: int = 4
    uses_noiseless_cost = True  # class attribute: the search evaluates the noiseless cost

    def __post_init__(self) -> None:
        object.__setattr__(self, "step_size", positive(self.step_size, "step_size"))
        shrink = positive(self.shrink, "shrink")
        if shrink >= 1:
            raise ValueError(f"shrink must be in (0, 1), got {self.shrink!r}")
        object.__setattr__(self, "shrink", shrink)
        object.__setattr__(self, "max_tries", count(self.max_tries, "max_tries"))

    def init(self) -> dict[str, float]:
        """Initial state.

        Returns
        -------
        dict of str to float
            ``{"step_size": α}``.
        """
        return {"step_size": float(self.step_size)}

    def update(
        self,
        state: dict[str, float],
        theta: NDArray[np.float64],
        gradient: NDArray[np.float64],
        cost_at_theta: float,
        evaluate: Callable[[NDArray[np.float64]], float],
    ) -> tuple[NDArray[np.float64], dict[str, float], float, float]:
        """One search along −∇/‖∇‖ (see :class:`fepg.train.StepRule`).

        Parameters
        ----------
        state : dict
            ``{"step_size": α}`` from :meth:`init` or the previous update.
        theta, gradient : ndarray, shape (P,)
        cost_at_theta : float
            The noiseless cost at θ.
        evaluate : callable
            ``evaluate(theta) -> float``, the noiseless cost (each call is a rollout).

        Returns
        -------
        theta : ndarray, shape (P,)
        state : dict
        step_size : float
            The distance moved (0 when no trial lowered the cost).
        cost : float
            The noiseless cost at the new θ.
        """
        return drive(self.search(state, theta, gradient, cost_at_theta), evaluate)

    def search(
        self,
        state: dict[str, float],
        theta: NDArray[np.float64],
        gradient: NDArray[np.float64],
        cost_at_theta: float,
    ) -> Generator[NDArray[np.float64], float, tuple]:
        """The search as a generator: it yields each trial θ and is sent its noiseless cost.

        This is how an ask/tell method (:class:`fepg.train.GradientDescent`) asks the
        task for the evaluations one at a time; :meth:`update` drives the same generator
        with a callable, so both give the same trials in the same order.

        Parameters
        ----------
        state : dict
            ``{"step_size": α}``.
        theta, gradient : ndarray, shape (P,)
        cost_at_theta : float
            The noiseless cost at θ.

        Returns
        -------
        tuple
            ``(theta, state, step_size, cost)`` as :meth:`update`, as the generator's value.

        Yields
        ------
        ndarray, shape (P,)
            The next trial θ; send its noiseless cost (a float) back.
        """
        norm = np.linalg.norm(gradient)
        if not np.isfinite(norm) or norm == 0:
            return theta, state, 0.0, cost_at_theta
        d = -gradient / norm
        alpha = state["step_size"]
        for _ in range(self.max_tries):
            c1 = yield theta + alpha * d
            c2 = yield theta + 2 * alpha * d
            trials = [(alpha, c1), (2 * alpha, c2)]
            curvature = cost_at_theta - 2 * c1 + c2
            if curvature > 0:
                star = alpha * (3 * cost_at_theta - 4 * c1 + c2) / (2 * curvature)
                if np.isfinite(star) and star > 0:
                    trials.append((star, (yield theta + star * d)))
            best_step, best_cost = min(trials, key=lambda p: p[1])
            if best_cost < cost_at_theta:
                return theta + best_step * d, {"step_size": best_step}, best_step, best_cost
            alpha *= self.shrink
        return theta, {"step_size": alpha}, 0.0, cost_at_theta


def drive(
    search: Generator[NDArray[np.float64], float, tuple],
    evaluate: Callable[[NDArray[np.float64]], float],
) -> tuple:
    """Run a step rule's :meth:`~LineSearch.search` generator, evaluating each trial θ.

    Parameters
    ----------
    search : generator
        Yields trial θ (P,), is sent their costs, returns the update's tuple.
    evaluate : callable
        ``evaluate(theta (P,)) -> float``.

    Returns
    -------
    tuple
        The generator's value, ``(theta, state, step_size, cost)``.
    """
    try:
        trial = next(search)
        while True:
            trial = search.send(evaluate(trial))
    except StopIteration as stop:
        return stop.value


def _no_evaluation(theta: NDArray[np.float64]) -> float:
    raise RuntimeError("a fixed step evaluates no cost")


def train(
    estimator: Callable[..., GradientEstimate],
    task: RolloutTask,
    theta0: ArrayLike,
    *,
    n_updates: int | None = None,
    max_rollouts: int | None = None,
    step: StepRule | None = None,
    seed: SeedLike = 0,
    callback: Callable[[int, NDArray[np.float64], dict], bool | None] | None = None,
    checkpoint: str | PathLike | None = None,
    monitor: bool = True,
    progress: bool | None = None,
    executor: Executor | None = None,
) -> LearningResult:
    """Train θ on a task with an estimator and a step rule.

    Parameters
    ----------
    estimator : callable
        ``estimator(cost, score, cost_grad) -> GradientEstimate`` (e.g.
        ``FreeEnergy(rho=...)``, ``LikelihoodRatio()``).
    task : RolloutTask
        E.g. :func:`fepg.tasks.via_point_task`: ``rollouts(theta, seed)``,
        ``noiseless_cost`` and ``noiseless_metric``.
    theta0 : array_like, shape (P,)
    n_updates : int, optional
        Stop after this many updates.
    max_rollouts : int, optional
        Stop before an update would exceed this many rollouts.
    step : StepRule, optional
        :class:`FixedStep` or :class:`LineSearch`; default ``LineSearch()``.
    seed : int, SeedSequence or Generator
        Update i draws its noise from the child ``i`` of ``root_seed(seed)``
        (:func:`fepg.sde.root_seed`), so a resumed run repeats the uninterrupted one.
    callback : callable, optional
        ``callback(update, theta, record)`` after each update; returning True stops.
    checkpoint : path, optional
        ``.npz`` written (atomically) after every update and resumed from if it exists;
        ``.npz`` is appended when missing. A checkpoint of another configuration (task,
        estimator, step rule, seed, θ₀) is refused with both configurations named.
    monitor : bool
        Record the noiseless cost and metric after each update (not counted).
    progress : bool or None
        Show a progress bar (tqdm, on standard error) with the rollouts used and the
        noiseless cost; None (default): only when standard error is a terminal.
    executor : concurrent.futures.Executor, optional
        Passed to every ``task.rollouts(theta, seed, executor=executor)`` (e.g.
        :meth:`fepg.tasks.PrimitiveTask.rollouts`, which hands it to
        :func:`fepg.sde.simulate`): the rollouts' blocks of paths run on it, with the
        same numbers as without it. The task's ``rollouts`` must take the keyword.

    Returns
    -------
    LearningResult
        ``costs`` (U,): the noiseless cost after each update (NaN without ``monitor``);
        ``history`` adds ``"update"``, ``"noiseless_cost"``, ``"metric"``,
        ``"objective"`` (the estimator's value) and ``"ess"`` to the common fields.

    Notes
    -----
    Every rollout counts: the K noisy rollouts of an update and the noiseless
    rollouts a line search evaluates (and the one that gives it the starting cost).
    The monitoring rollout that records the noiseless cost for the learning curve
    does not influence learning and is not counted.
    """
    if n_updates is None and max_rollouts is None:
        raise ValueError("give n_updates or max_rollouts")
    n_updates = None if n_updates is None else count(n_updates, "n_updates", minimum=0)
    max_rollouts = None if max_rollouts is None else count(max_rollouts, "max_rollouts", 0)
    step = LineSearch() if step is None else step
    if not (callable(getattr(step, "init", None)) and callable(getattr(step, "update", None))):
        raise TypeError(f"step must be a step rule (LineSearch(), FixedStep(α)), got {step!r}")
    if not callable(estimator):
        raise TypeError(f"estimator must be callable (cost, score, cost_grad), got {estimator!r}")
    if not isinstance(task, RolloutTask):
        raise TypeError(
            f"task must be a RolloutTask (e.g. fepg.tasks.via_point_task()), got "
            f"{type(task).__name__}"
        )
    monitor, progress = flag(monitor, "monitor"), progress_flag(progress)
    executor = check_executor(executor)
    if executor is not None and "executor" not in inspect.signature(task.rollouts).parameters:
        raise TypeError(
            f"executor: {type(task).__name__}.rollouts takes no executor keyword, so its "
            "rollouts cannot be sent to one; pass executor=None"
        )
    options = {} if executor is None else {"executor": executor}
    if callback is not None and not callable(callback):
        raise TypeError(f"callback must be callable (update, theta, record), got {callback!r}")
    if checkpoint is not None:
        checkpoint = checkpoint_file(checkpoint, seed)
    theta = task.check_theta(theta0, "theta0")
    root = root_seed(seed)
    config = json.dumps(
        {"estimator": repr(estimator), "step": repr(step),
         "seed": [str(root.entropy), list(root.spawn_key)],
         "task": task.fingerprint(), "theta0": theta.tolist()}, sort_keys=True
    )  # fmt: skip
    history = {f: [] for f in _HISTORY_FIELDS}
    thetas = [theta.copy()]
    state = step.init()
    start_update, used, elapsed = 0, 0, 0.0
    if checkpoint is not None and checkpoint.exists():
        thetas, history, state, start_update, used, elapsed = _load(checkpoint, config)
        theta = np.array(thetas[-1])
    steps_per_rollout = task.n_steps
    cost_at_theta = task.noiseless_cost(theta)
    if start_update == 0 and getattr(step, "uses_noiseless_cost", True):
        used += 1  # the line search needs the starting cost: one noiseless rollout
    update = start_update
    bar = None
    if progress:
        from tqdm.auto import tqdm

        total = max_rollouts if max_rollouts is not None else None
        bar = tqdm(total=total, initial=used, unit="rollouts", desc="train", leave=False)
    while n_updates is None or update < n_updates:
        if max_rollouts is not None and used + task.n_rollouts > max_rollouts:
            break
        tic = time.perf_counter()
        seq = np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, update))
        batch = task.rollouts(theta, seq, **options)
        estimate = checked_estimate(estimator, batch, theta.shape)
        used += task.n_rollouts
        evaluations = [0]
        remaining = np.inf if max_rollouts is None else max_rollouts - used

        def evaluate(candidate, _count=evaluations, _remaining=remaining):
            # a line search may not exceed the budget: beyond it a trial "costs" inf
            if _count[0] >= _remaining:
                return np.inf
            _count[0] += 1
            return task.noiseless_cost(candidate)

        theta, state, step_size, new_cost = _step(
            step, state, theta, estimate.gradient, cost_at_theta, evaluate
        )
        used += evaluations[0]
        cost_at_theta = task.noiseless_cost(theta) if new_cost is None else new_cost
        elapsed += time.perf_counter() - tic
        record = {
            "update": update,
            "rollouts": used,
            "steps": used * steps_per_rollout,
            "noiseless_cost": cost_at_theta if monitor else np.nan,
            "metric": task.noiseless_metric(theta) if monitor else np.nan,
            "objective": estimate.value,
            "grad_norm": float(np.linalg.norm(estimate.gradient)),
            "ess": estimate.ess,
            "step_size": step_size,
            "seconds": elapsed,
        }
        for key, value in record.items():
            history[key].append(float(value))
        thetas.append(np.array(theta))
        update += 1
        if checkpoint is not None:
            _save(checkpoint, config, thetas, history, state, update, used, elapsed)
        if bar is not None:
            bar.update(used - bar.n)
            bar.set_postfix(cost=f"{record['noiseless_cost']:.4g}", ess=f"{record['ess']:.1f}")
        if callback is not None and callback(update, theta.copy(), record):
            break
    if bar is not None:
        bar.close()
    arrays = {k: np.array(v, dtype=float) for k, v in history.items()}
    return LearningResult(np.array(thetas), arrays["noiseless_cost"], arrays)


def checked_estimate(estimator, batch, shape) -> GradientEstimate:
    """The estimator's output, checked once per update (O(P)): a gradient of θ's shape."""
    estimate = estimator(batch.cost, batch.score, batch.cost_grad)
    missing = [a for a in ("gradient", "value", "ess") if not hasattr(estimate, a)]
    if missing:
        raise TypeError(
            f"estimator must return a GradientEstimate, got a {type(estimate).__name__} "
            f"without {missing}"
        )
    try:
        gradient = np.asarray(estimate.gradient, dtype=float)
    except (TypeError, ValueError):
        gradient = np.array(None)
    if gradient.shape != shape:
        raise ValueError(
            f"estimator returned a gradient of shape {gradient.shape}; theta has shape {shape}"
        )
    if not np.all(np.isfinite(gradient)):
        raise ValueError("estimator returned a gradient holding NaN or inf")
    return estimate


def _step(step, state, theta, gradient, cost_at_theta, evaluate):
    """The step rule's update, its new θ checked (O(P)): the shape of θ, finite."""
    out = step.update(state, theta, gradient, cost_at_theta, evaluate)
    if not (isinstance(out, tuple) and len(out) == 4):
        raise TypeError(
            f"step.update must return (theta, state, step_size, cost), got {type(out).__name__}"
        )
    new = np.asarray(out[0], dtype=float)
    if new.shape != theta.shape or not np.all(np.isfinite(new)):
        raise ValueError(
            f"step.update returned theta of shape {new.shape}"
            f"{'' if new.shape != theta.shape else ' holding NaN or inf'}; theta has shape "
            f"{theta.shape}"
        )
    return new, *out[1:]


def _save(path, config, thetas, history, state, update, used, elapsed) -> None:
    meta = {"config": config, "state": state, "update": update, "used": used,
            "elapsed": elapsed}  # fmt: skip
    arrays = {f"history/{k}": np.array(v, dtype=float) for k, v in history.items()}
    write_checkpoint(path, meta, {"thetas": np.array(thetas), **arrays})


def _load(path, config):
    data, meta = read_checkpoint(path, config, "another task, estimator, step rule, seed or theta0")
    try:
        thetas = np.asarray(data["thetas"], dtype=float)
        update = int(meta["update"])
        columns = history_columns(data, list(_HISTORY_FIELDS), update)
        history = {k: v.tolist() for k, v in columns.items()}
        state, used, elapsed = meta["state"], int(meta["used"]), float(meta["elapsed"])
        if not isinstance(state, dict):
            raise TypeError(f"the step rule's state is a {type(state).__name__}, not a dict")
    except (KeyError, ValueError, TypeError) as exc:
        raise FileFormatError(f"checkpoint {path} is damaged: {exc!r}") from None
    n_params = len(json.loads(config)["theta0"])
    if thetas.shape != (update + 1, n_params) or not np.all(np.isfinite(thetas)):
        raise FileFormatError(
            f"checkpoint {path} is damaged: {update} updates need finite thetas of shape "
            f"({update + 1}, {n_params}) and {update} history entries, got thetas {thetas.shape}"
        )
    return list(thetas), history, state, update, used, elapsed
