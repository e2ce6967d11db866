"""Training loop: θ ← θ − step(∇), any estimator, any task, resumable checkpoints.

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

import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.gradients import GradientEstimate

HISTORY_FIELDS = (
    "update", "rollouts", "noiseless_cost", "metric", "objective", "grad_norm", "ess",
    "step_size", "seconds",
)  # fmt: skip


@dataclass(frozen=True)
class FixedStep:
    """θ ← θ − γ ∇ (or − γ ∇/‖∇‖ with ``normalize``), γ decaying as γ/(1 + decay·i)."""

    gamma: float
    decay: float = 0.0
    normalize: bool = False
    uses_noiseless_cost = False  # class attribute: no noiseless rollouts are needed

    def init(self) -> dict[str, float]:
        """Initial state."""
        return {"i": 0.0}

    def update(self, state, theta, gradient, cost_at_theta, evaluate):
        """New θ, state, noiseless evaluations used, step size, cost at new θ (None)."""
        gamma = self.gamma / (1.0 + self.decay * state["i"])
        direction = gradient / max(np.linalg.norm(gradient), 1e-300) if self.normalize else gradient
        return theta - gamma * direction, {"i": state["i"] + 1}, 0, gamma, None


@dataclass(frozen=True)
class LineSearch:
    """Backtracking line search along −∇/‖∇‖ on the noiseless cost, with a parabola.

    Evaluates the noiseless cost at distances η and 2η, fits the parabola through
    them and the current cost, evaluates its minimiser, and keeps the best point
    that lowers the cost; η then becomes that distance (so it adapts over orders
    of magnitude by itself). When nothing lowers the cost, η shrinks and the
    search retries, at most ``max_tries`` times. Exact in three evaluations for a
    quadratic cost.

    Parameters
    ----------
    initial : float
        First trial distance η in parameter units.
    shrink : float
        Factor applied to η after a failed try.
    max_tries : int
        Tries per update before giving up (θ then stays).
    """

    initial: float = 1.0
    shrink: float = 0.25
    max_tries: int = 4

    def init(self) -> dict[str, float]:
        """Initial state."""
        return {"eta": float(self.initial)}

    def update(self, state, theta, gradient, cost_at_theta, evaluate):
        """New θ, state, noiseless evaluations used, step size, cost at the new θ."""
        norm = np.linalg.norm(gradient)
        if not np.isfinite(norm) or norm == 0:
            return theta, state, 0, 0.0, cost_at_theta
        d = -gradient / norm
        eta, used = state["eta"], 0
        for _ in range(self.max_tries):
            c1, c2 = evaluate(theta + eta * d), evaluate(theta + 2 * eta * d)
            used += 2
            trials = [(eta, c1), (2 * eta, c2)]
            curvature = cost_at_theta - 2 * c1 + c2
            if curvature > 0:
                star = eta * (3 * cost_at_theta - 4 * c1 + c2) / (2 * curvature)
                if np.isfinite(star) and star > 0:
                    trials.append((star, evaluate(theta + star * d)))
                    used += 1
            best_step, best_cost = min(trials, key=lambda p: p[1])
            if best_cost < cost_at_theta:
                return theta + best_step * d, {"eta": best_step}, used, best_step, best_cost
            eta *= self.shrink
        return theta, {"eta": eta}, used, 0.0, cost_at_theta


@dataclass
class TrainResult:
    """θ after training and the per-update history (arrays, one entry per update)."""

    theta: NDArray[np.float64]
    history: dict[str, NDArray[np.float64]] = field(default_factory=dict)

    @property
    def rollouts(self) -> int:
        """Rollouts used (noisy + line-search evaluations)."""
        return int(self.history["rollouts"][-1]) if len(self.history["rollouts"]) else 0


def train(
    estimator: Callable[..., GradientEstimate],
    task,
    theta0: ArrayLike,
    *,
    n_updates: int | None = None,
    max_rollouts: int | None = None,
    step=None,
    seed: int = 0,
    callback: Callable[[int, NDArray[np.float64], dict], bool | None] | None = None,
    checkpoint: str | PathLike | None = None,
    monitor: bool = True,
    progress: bool = False,
) -> TrainResult:
    """Train θ on a task with an estimator and a step rule.

    Parameters
    ----------
    estimator : callable
        ``estimator(cost, score, cost_grad) -> GradientEstimate`` (e.g.
        ``FreeEnergy(rho=...)``).
    task : PrimitiveTask
        Provides ``rollouts(theta, seed)``, ``noiseless_cost`` and ``noiseless_metric``.
    theta0 : array_like, shape (P,)
    n_updates : int, optional
        Stop after this many updates.
    max_rollouts : int, optional
        Stop before an update would exceed this many rollouts.
    step : FixedStep or LineSearch, optional
        Default ``LineSearch()``.
    seed : int
        Update i draws its noise from ``SeedSequence(seed, spawn_key=(i,))``, so
        a resumed run repeats the uninterrupted one exactly.
    callback : callable, optional
        ``callback(update, theta, record)`` after each update; returning True stops.
    checkpoint : path, optional
        ``.npz`` written after every update and resumed from if it exists.
    monitor : bool
        Record the noiseless cost and metric after each update (not counted).
    progress : bool
        Print a progress line to stderr.

    Returns
    -------
    TrainResult
    """
    if n_updates is None and max_rollouts is None:
        raise ValueError("give n_updates or max_rollouts")
    for name, value in (("n_updates", n_updates), ("max_rollouts", max_rollouts)):
        if value is not None and (
            isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0
        ):
            raise ValueError(f"{name} must be an int >= 0, got {value!r}")
    step = LineSearch() if step is None else step
    if not (callable(getattr(step, "init", None)) and callable(getattr(step, "update", None))):
        raise TypeError(f"step must be a step rule (LineSearch(), FixedStep(γ)), got {step!r}")
    if not callable(estimator):
        raise TypeError(f"estimator must be callable (cost, score, cost_grad), got {estimator!r}")
    theta = task._check_theta(theta0).copy()
    config = json.dumps(
        {"estimator": repr(estimator), "step": repr(step), "seed": int(seed),
         "task": task.fingerprint(), "theta0": theta.tolist()}, sort_keys=True
    )  # fmt: skip
    history = {f: [] for f in HISTORY_FIELDS}
    state = step.init()
    start_update, used, elapsed = 0, 0, 0.0
    if checkpoint is not None and Path(checkpoint).exists():
        theta, history, state, start_update, used, elapsed = _load(checkpoint, config)
    cost_at_theta = task.noiseless_cost(theta)
    if start_update == 0 and getattr(step, "uses_noiseless_cost", True):
        used += 1  # the line search needs the starting cost: one noiseless rollout
    update = start_update
    while n_updates is None or update < n_updates:
        if max_rollouts is not None and used + task.n_rollouts > max_rollouts:
            break
        tic = time.perf_counter()
        batch = task.rollouts(theta, np.random.SeedSequence(seed, spawn_key=(update,)))
        estimate = estimator(batch.cost, batch.score, batch.cost_grad)
        used += task.n_rollouts
        evaluations = [0]
        remaining = np.inf if max_rollouts is None else max_rollouts - used

        def evaluate(candidate, _count=evaluations, _remaining=remaining):
            # a line search may not exceed the budget: beyond it a trial "costs" inf
            if _count[0] >= _remaining:
                return np.inf
            _count[0] += 1
            return task.noiseless_cost(candidate)

        theta, state, _, step_size, new_cost = step.update(
            state, theta, estimate.gradient, cost_at_theta, evaluate
        )
        used += evaluations[0]
        cost_at_theta = task.noiseless_cost(theta) if new_cost is None else new_cost
        elapsed += time.perf_counter() - tic
        record = {
            "update": update,
            "rollouts": used,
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
        update += 1
        if checkpoint is not None:
            _save(checkpoint, config, theta, history, state, update, used, elapsed)
        if progress:
            print(
                f"\rupdate {update}  rollouts {used}  cost {record['noiseless_cost']:.4g}  "
                f"metric {record['metric']:.3g}  ess {record['ess']:.1f}",
                end="", file=sys.stderr, flush=True,
            )  # fmt: skip
        if callback is not None and callback(update, theta.copy(), record):
            break
    if progress:
        print(file=sys.stderr)
    return TrainResult(theta, {k: np.array(v) for k, v in history.items()})


def _save(path, config, theta, history, state, update, used, elapsed) -> None:
    meta = {"config": config, "state": state, "update": update, "used": used,
            "elapsed": elapsed}  # fmt: skip
    tmp = Path(str(path) + ".tmp.npz")
    np.savez(tmp, theta=theta, meta=np.array(json.dumps(meta)),
             **{f"history/{k}": np.array(v) for k, v in history.items()})  # fmt: skip
    tmp.replace(path)


def _load(path, config):
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
        if meta["config"] != config:
            raise ValueError(
                f"checkpoint {path} was written by another configuration:\n{meta['config']}\n"
                f"now:\n{config}"
            )
        theta = data["theta"].copy()
        history = {k: data[f"history/{k}"].tolist() for k in HISTORY_FIELDS}
    return theta, history, meta["state"], meta["update"], meta["used"], meta["elapsed"]
