r"""The streaming loop: a learner that updates θ along one stream of experience.

A *learner* learns from experience that arrives in one sequence drawn from one
generator — one ongoing trajectory of a system (PGSD and the true gradient,
:class:`RecedingHorizon`; REINFORCE along the trajectory, :class:`OnlineReinforce`), a
sequence of episodes (:class:`EpisodeGradient`, :class:`Reinforce`) or of trials
(:class:`JumpSignRule`). :func:`run_online` drives any of them: the budget in time
steps, the seed, the callback, the checkpoints, the progress bar and the result are the
loop's; the arithmetic is the learner's.

A learner has

- ``begin(task, theta0, n_steps, rng)``: check that it fits the task (refused before the
  first step) and set up a run of ``n_steps`` steps drawing from ``rng``;
- ``run(report)``: advance until the budget is spent, calling ``report(record)`` after
  every update (a dict of floats with ``"steps"``, the steps done so far); when
  ``report`` returns True the learner returns at once;
- ``outcome()``: the run so far, as the fields of a :class:`LearningResult` (``thetas``,
  ``costs`` and, where it has them, ``tracking``, ``states``, ``controls`` and per-update
  arrays to add to the history);
- ``fields``: the names of its records; ``steps_done``; ``theta_shape``; ``theta`` (the
  current θ);
- and, to be checkpointed, ``state()`` / ``load_state(state)`` (arrays and JSON-able
  values; ``load_state`` is given the checkpoint's ``thetas`` too).
"""

from __future__ import annotations

import json
from os import PathLike
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from fepg.sde import SeedLike
from fepg.sde.checks import count
from fepg.sde.checks import seed as check_seed
from fepg.sde.executors import progress_flag
from fepg.sde.files import FileFormatError

from ._checkpoint import (
    ConfigurationError,
    checkpoint_file,
    checkpoint_lock,
    holds_lock,
    load_run,
    restore_generator,
    save_run,
    seed_key,
)
from ._optimize import Callback
from ._result import DivergedError, History, LearningResult

__all__ = ["Learner", "run_online"]


@runtime_checkable
class Learner(Protocol):
    """What :func:`run_online` drives (module docstring)."""

    fields: tuple[str, ...]
    steps_done: int
    theta_shape: tuple[int, ...]
    theta: Any

    def begin(self, task: Any, theta0: ArrayLike, n_steps: int, rng: np.random.Generator) -> None:
        """Check the fit and set up a run.

        Parameters
        ----------
        task : object
            The task.
        theta0 : array_like
            The start θ₀.
        n_steps : int
            The budget in time steps.
        rng : numpy.random.Generator
            The one source of the run's noise.
        """
        ...

    def run(self, report: Any) -> None:
        """Advance until the budget is spent or ``report`` returns True.

        Parameters
        ----------
        report : callable
            ``report(record) -> bool`` after every update.
        """
        ...

    def outcome(self) -> dict:
        """The run so far as :class:`LearningResult` fields."""
        ...


def run_online(
    learner: Learner,
    task: Any,
    theta0: ArrayLike,
    *,
    n_steps: int,
    seed: SeedLike = None,
    callback: Callback | None = None,
    checkpoint: str | PathLike | None = None,
    checkpoint_every: int = 500,
    progress: bool | None = None,
) -> LearningResult:
    """Run a learner along one stream of experience until ``n_steps`` steps are spent.

    Parameters
    ----------
    learner : Learner
        :class:`RecedingHorizon` (PGSD and the true gradient along one trajectory),
        :class:`EpisodeGradient` (the same, one update per episode), :class:`Reinforce`
        (parameter-space REINFORCE, with or without resets), :class:`OnlineReinforce`
        (REINFORCE along one trajectory) or :class:`JumpSignRule` (the quadruped jump).
    task : object
        What the learner needs, e.g. :func:`fepg.tasks.arm_tracking` (a
        :class:`~fepg.tasks.TrackingTask`) or :func:`fepg.tasks.jump_task`; a learner
        that does not fit the task is refused before the first step.
    theta0 : array_like
        θ₀, of the task's shape (e.g. ``task.theta0``).
    n_steps : int
        The budget: time steps of experience, every simulated step counted (the steps
        of the trajectory; of every episode, side rollouts included; of the jump, one per
        trial). A learner whose update needs more than the budget is refused.
    seed : int, Generator, SeedSequence or None
        The run's one generator, ``numpy.random.default_rng(seed)``. With ``checkpoint``:
        an int or SeedSequence.
    callback : callable, optional
        ``callback(update, theta, record)`` after each update (``update`` from 1);
        returning True stops the run (``stopped == "callback"``).
    checkpoint : path, optional
        ``.npz`` (appended when missing) written atomically every ``checkpoint_every``
        steps and after the last, and resumed from if it exists: the learner's state,
        θ so far, the history and the generator's state (JSON, no pickle). A resumed run
        gives the uninterrupted run's numbers bit for bit (but the wall times), also when
        resumed with a larger ``n_steps``. A checkpoint of another configuration (the
        learner's repr, the task, θ₀, the seed) is refused with the differences named, a
        checkpoint that a live run holds (``<file>.lock``) with a RuntimeError,
        one of more than ``n_steps`` steps too. Refused for a learner without
        ``state()`` and ``load_state(state)``.
    checkpoint_every : int
        >= 1, steps between checkpoints.
    progress : bool or None
        A progress bar (tqdm, on standard error) over the steps; None (default): only
        when standard error is a terminal.

    Returns
    -------
    LearningResult
        ``thetas`` (U+1, ...) θ before the first update and after each, ``costs`` (U,) a
        cost per update (and ``tracking`` (U,), ``states``, ``controls`` where the learner
        has them), the history (one record per update: ``"rollouts"``, ``"steps"``,
        ``"grad_norm"``, ``"step_size"``, ``"seconds"`` and the learner's own; a learner
        along one trajectory adds its per-step curves ``"step_costs"`` (N,),
        ``"step_tracking"`` (N,) and, for :class:`RecedingHorizon`, ``"step_thetas"``
        (N+1, ...)) and ``stopped``.

    Raises
    ------
    DivergedError
        The state or a control became NaN or inf; its ``result`` holds the run so far.
    """
    for name in ("begin", "run", "outcome"):
        if not callable(getattr(learner, name, None)):
            raise TypeError(
                f"learner must have begin(task, theta0, n_steps, rng), run(report) and "
                f"outcome() (e.g. fepg.train.RecedingHorizon), got {type(learner).__name__}"
            )
    if callback is not None and not callable(callback):
        raise TypeError(f"callback must be callable (update, theta, record), got {callback!r}")
    n_steps = count(n_steps, "n_steps")
    every = count(checkpoint_every, "checkpoint_every")
    file = None
    if checkpoint is not None:
        missing = [n for n in ("state", "load_state") if not callable(getattr(learner, n, None))]
        if missing:
            raise TypeError(
                f"checkpoint: {type(learner).__name__} cannot be checkpointed (it has no "
                f"{' and no '.join(missing)}); run it without a checkpoint"
            )
        file = checkpoint_file(checkpoint, seed, generator=False)
        if not holds_lock(file):  # run again inside the checkpoint's lock
            with checkpoint_lock(file):
                return run_online(learner, task, theta0, n_steps=n_steps, seed=seed,
                                  callback=callback, checkpoint=file, checkpoint_every=every,
                                  progress=progress)  # fmt: skip
    rng = np.random.default_rng(check_seed(seed))
    learner.begin(task, theta0, n_steps, rng)
    history = History(*learner.fields)
    config = None
    if file is not None:
        fingerprint = getattr(task, "fingerprint", None)
        config = json.dumps(
            {"loop": "run_online", "learner": repr(learner), "seed": seed_key(seed),
             "task": fingerprint() if callable(fingerprint) else type(task).__name__,
             "theta0": np.asarray(learner.outcome()["thetas"][0]).tolist()}, sort_keys=True
        )  # fmt: skip
        if file.exists():
            _resume(file, config, learner, history, rng, n_steps)
    bar = None
    if progress_flag(progress):
        from tqdm.auto import tqdm

        bar = tqdm(total=n_steps, initial=learner.steps_done, unit="steps",
                   desc=type(learner).__name__, leave=False)  # fmt: skip
    marks = {"next": (learner.steps_done // every + 1) * every, "update": history.n,
             "saved": learner.steps_done}  # fmt: skip
    state: dict[str, Any] = {"stopped": "budget"}

    def save() -> None:
        out = learner.outcome()
        save_run(file, config, np.asarray(out["thetas"]), history.arrays(),
                 {**learner.state(), "rng": rng.bit_generator.state},
                 {"steps": learner.steps_done})  # fmt: skip
        marks["saved"] = learner.steps_done

    def report(record: dict) -> bool:
        history.append(**record)
        marks["update"] += 1
        steps = learner.steps_done
        if file is not None and (steps >= marks["next"] or steps >= n_steps):
            save()
            marks["next"] = (steps // every + 1) * every
        if bar is not None:
            bar.update(steps - bar.n)
        if callback is not None:
            theta = np.array(learner.theta)
            if callback(marks["update"], theta, dict(record)):
                state["stopped"] = "callback"
                return True
        return False

    try:
        learner.run(report)
        if file is not None and marks["saved"] != learner.steps_done:
            save()  # the last steps (or a callback's stop); an interrupt keeps the last save
    except KeyboardInterrupt:
        state["stopped"] = "interrupted"
    except FloatingPointError as exc:
        raise DivergedError(str(exc), _result(learner, history, f"diverged: {exc}")) from exc
    finally:
        if bar is not None:
            bar.close()
    return _result(learner, history, state["stopped"])


def _result(learner: Any, history: History, stopped: str) -> LearningResult:
    out = dict(learner.outcome())
    records = history.arrays()
    records.update(out.pop("history", {}))
    return LearningResult(history=records, stopped=stopped, **out)


def _resume(file, config, learner, history, rng, n_steps) -> None:
    """Load a checkpoint of this configuration into the learner, history and generator."""
    thetas, records, state, counters, _ = load_run(
        file, config, "another learner or its settings, task, seed or theta0", learner.theta_shape
    )
    try:
        steps = int(counters["steps"])
        if steps > n_steps:
            raise OverflowError
        restore_generator(rng, state.pop("rng"))
        learner.load_state({**state, "thetas": thetas, "steps": steps})
    except ConfigurationError as exc:
        raise ValueError(f"checkpoint {file} {exc}") from None
    except OverflowError:
        raise ValueError(
            f"checkpoint {file} holds {steps} steps, more than n_steps = {n_steps}: resume it "
            f"with n_steps >= {steps}"
        ) from None
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise FileFormatError(f"checkpoint {file} is damaged: {exc!r}") from None
    history.restore(records)
