"""``fepg run`` on a user's own task: ``fepg run module:function --method M [--set KEY=VALUE]``.

The factory's task (:mod:`fepg.cli._user_task`) runs in the episodic loop
:func:`fepg.train.optimize` with any method of the family whose ``asks`` it answers
(:func:`fepg.tasks.answered_requests`); a method it cannot answer is refused before
anything runs, naming the method, the task and the missing request:

- ``free-energy-line-search``, ``likelihood-ratio-line-search``:
  :class:`~fepg.train.GradientDescent` with :class:`~fepg.gradients.FreeEnergy` or
  :class:`~fepg.gradients.LikelihoodRatio` and :class:`~fepg.train.LineSearch` (the
  default on a task that answers :class:`~fepg.tasks.NoisyRollouts` and
  :class:`~fepg.tasks.NoiselessCosts`: the search finds the step's scale itself);
- ``free-energy-fixed``, ``likelihood-ratio-fixed``: the same with
  :class:`~fepg.train.FixedStep` (:class:`~fepg.tasks.NoisyRollouts` only; its
  ``step_size`` has no default: ``--set step_size=α``);
- ``pibb``, ``cem``, ``cmaes``, ``reps``, ``power``, ``pgpe``: the parameter-space
  methods (:class:`~fepg.tasks.ParameterRollouts`; PGPE's ``step_size`` has no default);
- ``pi2``: :class:`~fepg.train.PI2` (:class:`~fepg.tasks.StepRollouts`, with the task's
  ``n_steps``).

Settings are each method's own defaults (its constructor's, the estimator's and the
step rule's), but two the methods leave to the problem: the parameter-space σ₀
``exploration`` is 1 (``_user_methods.USER_EXPLORATION``) and a gradient method's ``n_rollouts``
is the task's ``n_rollouts`` where it has one, else 10 (``fepg.harness.K``). ``--set
KEY=VALUE`` (repeatable) changes one; an unknown key is refused with the method's keys.
A value is read as true/false, none, an integer, a real number, comma-separated real
numbers (one per parameter) or else text; the method checks it. The method gets the
run's ``--seed`` as its own seed, as :func:`fepg.train.optimize` does.

The checkpoint recognises the task: the task runs wrapped with a ``fingerprint()`` of
the factory (:func:`~fepg.cli._user_task.factory_name`) and the task's own
``fingerprint()`` (else its ``settings``, else its class name), so ``--resume`` with
another task, method or setting is refused. The curve is the task's noiseless metric if
it has one (``noiseless_metric``), else its noiseless cost, else the mean sampled cost
of each update's rollouts; the trajectories figure is drawn for the shipped task kinds
(:class:`~fepg.tasks.PrimitiveTask`, :class:`~fepg.tasks.LinearQuadraticTask`,
:class:`~fepg.tasks.EpisodicTracking`) and otherwise left out, saying so.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np

from ._common import UsageError
from ._problems import Outcome, Problem, _episodic_sizes, _history, _used
from ._tasks import Recipe
from ._user_methods import (
    DEFAULT_METHODS,
    REQUIRED,
    USER_BUDGET,
    USER_EXPLORATION,
    USER_METHODS,
    request_names,
    runnable_methods,
)
from ._user_task import factory_name, user_task, user_theta0

__all__ = [
    "UserRecipe",
    "check_user_resume",
    "identified",
    "user_listing",
    "user_problem",
    "user_recipe",
]


@dataclass(frozen=True)
class UserRecipe(Recipe):
    """A :class:`~fepg.cli._tasks.Recipe` for a user task: the task and how to build the
    method.

    Attributes
    ----------
    loop, unit, budget, settings, about, harness
        As :class:`~fepg.cli._tasks.Recipe` (``"optimize"``, ``"rollouts"``; the
        settings are the method's, defaults and ``--set`` together).
    spec : str
        The factory (:func:`~fepg.cli._user_task.factory_name`).
    task : object
        The factory's task.
    theta0 : ndarray, shape (P,)
        The start.
    identity : dict
        What the checkpoint records of the task (:func:`identified`).
    build : callable
        ``build(seed) -> method``, a new method each call.
    """

    spec: str = ""
    task: Any = None
    theta0: Any = None
    identity: dict = field(default_factory=dict)
    build: Callable[[int], Any] | None = None


# -- the settings ----------------------------------------------------------------------------


def _value(text: str) -> Any:
    """A ``--set`` value: true/false, none, an int, a float, floats separated by commas, or
    the text itself."""
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    if low == "none":
        return None
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    if "," in text:
        try:
            return [float(v) for v in text.split(",")]
        except ValueError:
            pass
    return text


def _settings(slug: str, task: Any, given: list[str] | None) -> tuple[dict, list[str]]:
    """The method's settings: its defaults, then ``--set``; and the keys given."""
    settings = USER_METHODS[slug].defaults(task)
    keys: list[str] = []
    for item in given or ():
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise UsageError(f"--set expects KEY=VALUE, got {item!r}")
        if key not in settings:
            raise UsageError(
                f"--set {key}: not a setting of {slug}; its settings: {', '.join(settings)}"
            )
        if key in keys:
            raise UsageError(f"--set {key} is given twice")
        keys.append(key)
        settings[key] = _value(text)
    missing = [k for k, v in settings.items() if v is REQUIRED]
    if missing:
        raise UsageError(
            f"--method {slug} on a user task needs --set {missing[0]}=VALUE: its "
            f"{missing[0]} has no default (its settings: {', '.join(settings)})"
        )
    return settings, keys


# -- the task's identity ---------------------------------------------------------------------


class _Identified:
    """A user task that carries the identity its checkpoints record (``fingerprint()``);
    every other attribute is the task's."""

    def __init__(self, task: Any, identity: dict) -> None:
        self.__dict__["_task"] = task
        self.__dict__["_identity"] = identity

    def __getattr__(self, name: str) -> Any:
        try:
            task = self.__dict__["_task"]
        except KeyError:
            raise AttributeError(name) from None
        return getattr(task, name)

    def fingerprint(self) -> dict:
        """What identifies the task in a checkpoint: the factory and the task's own.

        Returns
        -------
        dict
            ``{"factory": ..., "task": ...}``.
        """
        return self.__dict__["_identity"]

    def __repr__(self) -> str:
        return repr(self.__dict__["_task"])


def _identity(task: Any, spec: str, given: str) -> dict:
    """``{"factory": spec, "task": fingerprint() | {"kind", "settings"} | {"kind"}}``, JSON."""
    fingerprint = getattr(task, "fingerprint", None)
    kind = type(task).__name__
    if callable(fingerprint):
        own = fingerprint()
    elif isinstance(getattr(task, "settings", None), dict):
        items = sorted(task.settings.items(), key=lambda kv: str(kv[0]))
        own = {"kind": kind, "settings": {str(k): repr(v) for k, v in items}}
    else:
        own = {"kind": kind}
    try:
        return json.loads(json.dumps({"factory": spec, "task": own}, sort_keys=True))
    except (TypeError, ValueError) as exc:
        raise UsageError(
            f"task factory {given!r}: {kind}.fingerprint() must return JSON-able values "
            f"(numbers, strings, lists, dicts): {exc}"
        ) from None


def identified(task: Any, identity: dict) -> Any:
    """The task with ``fingerprint() -> identity`` (every other attribute its own), of a
    class of the task's class name, so that messages name it.

    Parameters
    ----------
    task : object
        A user task.
    identity : dict
        JSON-able.

    Returns
    -------
    object
    """
    cls = type(type(task).__name__, (_Identified,), {"__doc__": _Identified.__doc__})
    return cls(task, identity)


def _difference(there: Any, here: Any) -> str:
    """The entries in which two identities differ (at most three), in one line."""

    def flat(d: Any, prefix: str = "") -> dict:
        if not isinstance(d, dict):
            return {prefix.rstrip(".") or "task": d}
        out = {}
        for k, v in d.items():
            out.update(flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
        return out

    a, b = flat(there), flat(here)
    keys = sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
    return "; ".join(f"{k}: {a.get(k)!r} there, {b.get(k)!r} here" for k in keys[:3])


def check_user_resume(recipe: UserRecipe, config: Any, path: Any, method: Any) -> None:
    """Refuse ``--resume`` of a checkpoint written for another task, method or setting.

    Parameters
    ----------
    recipe : UserRecipe
        The run.
    config : str
        The checkpoint's configuration (``meta["config"]``, JSON).
    path : Path
        The checkpoint, for the message.
    method : object
        The run's method (its repr is in the configuration).

    Raises
    ------
    UsageError
        Naming what differs.
    """
    try:
        saved = json.loads(config)
    except (TypeError, ValueError):
        return  # a damaged checkpoint: the loop refuses it naming the field
    if not isinstance(saved, dict):
        return
    again = "rerun without --resume to start over, or give another --out"
    if saved.get("task") != recipe.identity:
        raise UsageError(
            f"--resume: the checkpoint {path} was written for another task "
            f"({_difference(saved.get('task'), recipe.identity)}); {again}"
        )
    if saved.get("method") != repr(method):
        there, here = (" ".join(str(m).split()) for m in (saved.get("method"), repr(method)))
        raise UsageError(
            f"--resume: the checkpoint {path} was written by another method or setting "
            f"({there} there, {here} here); {again}"
        )


# -- the recipe and the run ------------------------------------------------------------------


def _default_method(spec: str, answered: tuple) -> str:
    for slug in DEFAULT_METHODS:
        if set(USER_METHODS[slug].asks) <= set(answered):
            return slug
    fixed = [s for s in runnable_methods(answered) if s not in DEFAULT_METHODS]
    raise UsageError(
        f"{spec}: no default method for a task that answers {request_names(answered)}; "
        "give --method" + (f" ({', '.join(fixed)}) with --set step_size=VALUE" if fixed else "")
    )


def user_recipe(args: argparse.Namespace) -> UserRecipe:
    """Load the user task of ``args.task`` and check the method and settings for it.

    Sets ``args.method`` to the default when it is None: free-energy-line-search where
    the task answers its requests, else pibb, else pi2. Nothing is rolled out.

    Parameters
    ----------
    args : argparse.Namespace
        ``task`` (the factory), ``method``, ``set`` (``KEY=VALUE`` strings or None) and
        ``seed``.

    Returns
    -------
    UserRecipe

    Raises
    ------
    UsageError
        No such factory, not a task, a method the task cannot answer (naming the missing
        request), an unknown or missing setting, or one the method refuses.
    """
    from fepg.tasks import answered_requests

    spec = args.task
    task = user_task(spec)
    theta0 = user_theta0(task, spec)
    answered = answered_requests(task)
    if args.method is None:
        args.method = _default_method(spec, answered)
    slug = args.method
    entry = USER_METHODS.get(slug)
    if entry is None:
        raise UsageError(
            f"--method: {slug!r} is not a method for a user task; methods: "
            f"{', '.join(USER_METHODS)} ({spec} answers {request_names(answered)}: "
            f"{', '.join(runnable_methods(answered)) or 'none of them'})"
        )
    missing = [kind for kind in entry.asks if kind not in answered]
    if missing:
        can = ", ".join(runnable_methods(answered)) or "none"
        raise UsageError(
            f"--method {slug} cannot run on {spec}: {entry.label} asks for "
            f"{', '.join(f'{k.__name__} (task.{k.task_method})' for k in missing)}, which the "
            f"{type(task).__name__} task does not answer (it answers {request_names(answered)}); "
            f"methods it can run: {can}"
        )
    settings, given = _settings(slug, task, getattr(args, "set", None))
    name = factory_name(spec)
    identity = _identity(task, name, spec)

    def build(seed: int) -> Any:
        return entry.make(task, theta0, dict(settings), seed)

    try:
        build(args.seed)  # the method checks its settings at construction
    except ImportError as exc:
        raise UsageError(f"--method {slug}: {exc}") from None
    except (TypeError, ValueError) as exc:
        where = f" (--set {', '.join(given)})" if given else ""
        raise UsageError(f"--method {slug} on {spec}{where}: {exc}") from None
    from fepg.harness import METHODS

    about = (f"{entry.label} (fepg.train.optimize), its own defaults"
             + (f", --set {', '.join(given)}" if given else ""))  # fmt: skip
    return UserRecipe("optimize", "rollouts", USER_BUDGET, settings, about,
                      slug if slug in METHODS else "", spec=name, task=task, theta0=theta0,
                      identity=identity, build=build)  # fmt: skip


def _noiseless(task: Any, theta: np.ndarray, which: str) -> float:
    """The task's noiseless cost or metric of θ, as the loop records it (from
    ``noiseless_summary`` where the task has one)."""
    summary = getattr(task, "noiseless_summary", None)
    if callable(summary):
        cost, metric = summary(theta)
        return float(metric if which == "metric" else cost)
    return float(getattr(task, f"noiseless_{which}")(theta))


def _trajectories(task: Any, theta0: np.ndarray, theta: np.ndarray, seed: int) -> Any:
    """``() -> Figure`` of θ₀ against θ for the shipped kinds of task, else None."""
    from fepg.plot import plot_lq_rollouts, plot_primitive_rollouts, plot_tracking_laps
    from fepg.tasks import EpisodicTracking, LinearQuadraticTask, PrimitiveTask

    if isinstance(task, PrimitiveTask):
        return partial(plot_primitive_rollouts, task, theta0, theta)
    if isinstance(task, LinearQuadraticTask):
        return partial(plot_lq_rollouts, task, theta0, theta, n_rollouts=200, seed=seed)
    if isinstance(task, EpisodicTracking):
        base = task.task
        return partial(plot_tracking_laps, base, task.theta(theta0), task.theta(theta),
                       n_steps=base.lap_steps, seed=seed)  # fmt: skip
    return None


def _outcome(recipe: UserRecipe, seed: int, result: Any) -> Outcome:
    """The curve, metric and figure of a user task's run."""
    from fepg.tasks import answered_requests

    task, theta0 = recipe.task, recipe.theta0
    history = _history(result)
    rollouts = np.asarray(history["rollouts"], dtype=float)
    summary = callable(getattr(task, "noiseless_summary", None))
    ends = ("at θ₀", "learned")
    if summary or callable(getattr(task, "noiseless_metric", None)):
        which, name = "metric", "noiseless metric (task.noiseless_metric)"
    elif callable(getattr(task, "noiseless_cost", None)):
        which, name = "cost", "noiseless cost (task.noiseless_cost)"
    else:
        which, name = "", "mean sampled cost of an update's rollouts (no task.noiseless_cost)"
        ends = ("in the first update", "in the last")
    if which:
        x = np.concatenate([[0.0], rollouts])
        y = np.concatenate([[_noiseless(task, theta0, which)], history[which]])
    else:
        x, y = rollouts, np.asarray(history["mean_cost"], dtype=float)
    first, last = (float(y[0]), float(y[-1])) if y.size else (np.nan, np.nan)
    finite = y[np.isfinite(y)]
    log = bool(finite.size) and bool(np.all(finite > 0)) and finite.max() >= 10 * finite.min()
    figure = _trajectories(task, theta0, result.theta, seed)
    kind = type(task).__name__
    missing = "" if figure is not None else (
        f"no trajectories.png: fepg has no generic plot of a {kind} (it draws one for a "
        "PrimitiveTask, LinearQuadraticTask or EpisodicTracking); the learning curve is "
        "curve.png"
    )  # fmt: skip
    stopped = "" if result.stopped == "budget" else (
        f"stopped before the budget: {result.stopped}"
        + (" (--resume continues it)" if result.stopped == "interrupted" else "")
    )  # fmt: skip
    note = "\n  ".join(n for n in (stopped, missing) if n)
    extra = {
        "factory": recipe.spec,
        "task_class": kind,
        "requests": [k.__name__ for k in answered_requests(task)],
        "curve": name,
        "trajectories": "trajectories.png" if figure is not None else missing,
        "stopped": result.stopped,
    }
    return Outcome(
        history, np.asarray(theta0), result.theta, name, first, last,
        (x, y, "rollouts (every one counted)", name.split(" (")[0], log), figure,
        _used(history), at_start=ends[0], at_end=ends[1], note=note, extra=extra,
    )  # fmt: skip


def user_problem(recipe: UserRecipe, budget: int, seed: int) -> Problem:
    """The run of ``fepg run FACTORY --method M`` for :func:`fepg.train.optimize`.

    Parameters
    ----------
    recipe : UserRecipe
        From :func:`user_recipe`.
    budget : int
        Rollouts.
    seed : int
        ``--seed``: the loop's and the method's.

    Returns
    -------
    Problem
    """
    method = recipe.build(seed)
    task = identified(recipe.task, recipe.identity)
    return Problem("optimize", method, task, recipe.theta0, budget, 1, seed,
                   partial(_outcome, recipe, seed),
                   **_episodic_sizes(method, recipe.theta0.size))  # fmt: skip


def user_listing() -> list[str]:
    """What ``fepg list`` says of user tasks: the forms of a factory and the methods by
    the requests they need.

    Returns
    -------
    list of str
        Lines.
    """
    groups: dict[tuple, list[str]] = {}
    for slug, m in USER_METHODS.items():
        needs = [k for k, v in m.defaults(None).items() if v is REQUIRED]
        named = slug + "".join(f" (--set {k}=VALUE)" for k in needs)
        groups.setdefault(tuple(m.asks), []).append(named)
    lines = [
        "your own task: TASK = module:function, path/to/file.py:function or path/to/file.py "
        "(its task()), a factory called with no argument that returns a task (its requests "
        f"and n_params); fepg.train.optimize, --rollouts B (default {USER_BUDGET}), "
        "--resume; the methods whose requests it answers (the default: the first of "
        f"{', '.join(DEFAULT_METHODS)} it answers):",
    ]
    for asks, slugs in groups.items():
        lines.append(f"  {', '.join(slugs)}: {request_names(asks)}")
    lines.append(
        f"  settings: each method's own defaults (exploration {USER_EXPLORATION:g}); "
        "change one with --set KEY=VALUE"
    )
    return lines
