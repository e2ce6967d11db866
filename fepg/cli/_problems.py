"""What ``fepg run`` runs for each task and method: the method or learner, the task, θ₀,
the budget in its loop's unit, and how the result becomes the summary, curve and figure."""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np

from ._tasks import Recipe

__all__ = ["Outcome", "Problem", "problem"]


@dataclass
class Outcome:
    """What a run gives the writers.

    Attributes
    ----------
    history : dict of str to ndarray, each (U,)
        Per-update records (no wall times).
    theta0, theta : ndarray
        The start and the learned parameters.
    metric_name : str
        What the metric measures.
    initial_metric, final_metric : float
        The metric at θ₀ and at θ.
    curve : tuple
        ``(x (M,), y (M,), x label, y label, log y)`` of the learning curve
        (:func:`fepg.plot.plot_metric_curve`).
    trajectories : callable or None
        ``trajectories() -> Figure``: θ₀ against θ, in a new figure (a :mod:`fepg.plot`
        function with its data); None where there is no plot of the task (``note`` says
        so).
    used : int
        The experience spent, in the recipe's unit.
    at_start, at_end : str
        Where the initial and final metric are taken, for the summary (``"at θ₀"``,
        ``"learned"``).
    note : str
        More lines for the summary (indented, joined by newlines), or "".
    extra : dict
        Further entries of ``history.json``.
    n_free : int or None
        How many entries of θ are free where a mask fixes the others at zero (the car's
        :attr:`~fepg.tasks.TrackingTask.mask`); None when every entry is free.
    """

    history: dict
    theta0: np.ndarray
    theta: np.ndarray
    metric_name: str
    initial_metric: float
    final_metric: float
    curve: tuple
    trajectories: Callable[[], Any] | None
    used: int
    at_start: str = "at θ₀"
    at_end: str = "learned"
    note: str = ""
    extra: dict = field(default_factory=dict)
    n_free: int | None = None


@dataclass
class Problem:
    """One run of ``fepg run``, ready for its loop.

    Attributes
    ----------
    loop : {"optimize", "run_online"}
        The episodic or the streaming loop of :mod:`fepg.train`.
    runner : object
        The method (``optimize``) or learner (``run_online``).
    task : object
        The task.
    theta0 : ndarray
        The start.
    budget : int
        In the loop's unit: rollouts for ``optimize``, steps for ``run_online``.
    per : int
        The recipe's unit per loop unit (an arm episode is 500 steps).
    seed : int
        The loop's seed.
    outcome : callable
        ``outcome(result) -> Outcome``.
    checkpoint_every : int
        Steps between checkpoints of ``run_online``.
    min_budget : int
        The budget of one update, in the loop's unit: the rollouts of one request of the
        method (read from its ``n_rollouts``; +1 for a line search's starting cost), H
        steps for a receding-horizon learner, one trial for the jump.
    min_about : str
        What ``min_budget`` is made of, for the message refusing a smaller budget.
    unit_bytes : int
        The memory the run keeps per loop unit (its per-update or per-step records),
        to refuse a budget whose run cannot fit in memory.
    memory_about : str
        What ``unit_bytes`` counts.
    """

    loop: str
    runner: Any
    task: Any
    theta0: np.ndarray
    budget: int
    per: int
    seed: int
    outcome: Callable[[Any], Outcome]
    checkpoint_every: int = 500
    min_budget: int = 1
    min_about: str = ""
    unit_bytes: int = 0
    memory_about: str = ""


def _episodic_sizes(method: Any, n_params: int) -> dict:
    """``min_budget`` and the memory per rollout of an ``optimize`` run, from the method's
    attributes (nothing is asked, no random number drawn)."""
    k = int(method.n_rollouts)
    line_search = bool(getattr(getattr(method, "step", None), "uses_noiseless_cost", False))
    about = f"{k} noisy rollouts + 1 for the line search's starting cost" if line_search else ""
    # per update: θ (P) and the history's columns (~16 numbers), 8 bytes each
    per_update = 8 * (n_params + 16)
    return {
        "min_budget": k + line_search,
        "min_about": about,
        "unit_bytes": -(-per_update // k),
        "memory_about": f"θ ({n_params} numbers) and the records of every update",
    }


def _history(result: Any) -> dict:
    """The per-update records (the per-step curves and wall times left out)."""
    return {k: v for k, v in result.history.items()
            if k != "seconds" and not k.startswith("step_")}  # fmt: skip


def _used(history: dict, per: int = 1) -> int:
    return int(history["rollouts"][-1]) * per if len(history["rollouts"]) else 0


def _primitive_outcome(task: Any, theta0: np.ndarray, result: Any) -> Outcome:
    from fepg.plot import plot_primitive_rollouts

    history = _history(result)
    metrics = np.array([task.noiseless_metric(th) for th in result.thetas])
    x = np.concatenate([[0.0], history["rollouts"]])
    name = "|y(t*) - p*|" if task.name.startswith("via") else "RMS error, last period"
    return Outcome(
        history, np.asarray(theta0), result.theta, name, float(metrics[0]), float(metrics[-1]),
        (x, metrics, "rollouts (every one counted)", f"noiseless {name}", True),
        partial(plot_primitive_rollouts, task, np.asarray(theta0), result.theta),
        _used(history),
    )  # fmt: skip


def _primitive(task_name: str, slug: str, recipe: Recipe, budget: int, seed: int) -> Problem:
    """The free-energy paper's set-up: the free energy (or the likelihood ratio) with the
    line search on the task's own exploration."""
    from fepg.gradients import FreeEnergy, LikelihoodRatio
    from fepg.tasks import rhythmic_task, via_point_task
    from fepg.train import GradientDescent

    task = via_point_task() if task_name == "via-point" else rhythmic_task()
    theta0 = np.zeros(task.n_params)
    make = FreeEnergy if slug == "free-energy" else LikelihoodRatio
    method = GradientDescent(make(**recipe.settings), theta0, n_rollouts=task.n_rollouts)
    return Problem("optimize", method, task, theta0, budget, 1, seed,
                   partial(_primitive_outcome, task, theta0),
                   **_episodic_sizes(method, theta0.size))  # fmt: skip


def _family(task_name: str, recipe: Recipe, budget: int, seed: int) -> Problem:
    """A harness method with its tuned (CHOSEN) setting."""
    from fepg.harness import DECAY, EPISODE, METHODS, K, make_task
    from fepg.harness import theta0 as start
    from fepg.plot import plot_tracking_laps
    from fepg.train import FixedStep, GradientDescent, LineSearch

    spec, setting = METHODS[recipe.harness], recipe.settings
    name = task_name
    task = make_task(name, setting.get("exploration") if spec.kind == "gradient" else None)
    theta0 = start(task)
    if spec.kind == "gradient":
        step = (LineSearch(setting["step_size"]) if spec.regime == "b"
                else FixedStep(setting["step_size"], decay=DECAY))  # fmt: skip
        extra = set(setting) - {"step_size", "exploration", "n_rollouts"}
        if extra:  # a recorded setting this runner would not honour: refuse, never ignore
            raise ValueError(f"{recipe.harness}: setting keys {sorted(extra)} are not supported")
        method = GradientDescent(spec.make, theta0, n_rollouts=int(setting.get("n_rollouts", K)),
                                 step=step)  # fmt: skip
    else:  # the task's attributes the method needs (PI2's n_steps), as the harness's jobs
        method = spec.make(theta0, {**setting, **{k: getattr(task, k) for k in spec.task_args}},
                           seed)  # fmt: skip
    per = EPISODE if name == "arm" else 1
    sizes = _episodic_sizes(method, np.size(theta0))
    if name != "arm":
        return Problem("optimize", method, task, theta0, budget, 1, seed,
                       partial(_primitive_outcome, task, theta0), **sizes)  # fmt: skip

    def outcome(result: Any) -> Outcome:
        history = _history(result)
        metrics = np.array([task.noiseless_metric(th) for th in result.thetas])
        base = task.task
        x = np.concatenate([[0.0], history["rollouts"]]) * per
        return Outcome(
            history, np.asarray(theta0), result.theta, "mean tracking cost per step",
            float(metrics[0]), float(metrics[-1]),
            (x, metrics, f"steps (episodes of {per})", "noiseless tracking cost per step", True),
            partial(plot_tracking_laps, base, base.theta0, task.theta(result.theta),
                    n_steps=base.lap_steps, seed=seed),
            _used(history, per),
        )  # fmt: skip

    return Problem("optimize", method, task, theta0, budget // per, per, seed, outcome, **sizes)


def _lq(recipe: Recipe, budget: int, seed: int) -> Problem:
    from fepg.gradients import FreeEnergy, LikelihoodRatio
    from fepg.plot import plot_lq_rollouts
    from fepg.tasks import linear_quadratic_task
    from fepg.train import FixedStep, GradientDescent

    lq, s = linear_quadratic_task(), recipe.settings
    estimator = (LikelihoodRatio() if s["estimator"] == "likelihood ratio"
                 else FreeEnergy(rho=s["rho"]))  # fmt: skip
    theta0 = np.array([-0.5])
    step = FixedStep(s["step_size"], decay=s["decay"])
    method = GradientDescent(estimator, theta0, n_rollouts=s["n_rollouts"], step=step)

    def outcome(result: Any) -> Outcome:
        history = _history(result)
        history["gain"] = result.thetas[1:, 0]
        k_star = lq.optimal_gain()
        error = np.abs(result.thetas[:, 0] - k_star) / abs(k_star)
        x = np.concatenate([[0.0], history["rollouts"]])
        return Outcome(
            history, theta0, result.theta, "|k - k*| / |k*|", float(error[0]), float(error[-1]),
            (x, error, "rollouts", "|k − k*| / |k*|", True),
            partial(plot_lq_rollouts, lq, result.thetas[0], result.thetas[-1], n_rollouts=200,
                    seed=seed),
            _used(history),
        )  # fmt: skip

    return Problem("optimize", method, lq, theta0, budget, 1, seed, outcome,
                   **_episodic_sizes(method, theta0.size))  # fmt: skip


def _online(task_name: str, slug: str, recipe: Recipe, n_steps: int, seed: int) -> Problem:
    from fepg.plot import plot_tracking_laps
    from fepg.tasks import arm_tracking, car_tracking
    from fepg.train import RecedingHorizon

    task = arm_tracking("pd") if task_name == "arm" else car_tracking()
    estimator = task.signed_derivative() if slug == "pgsd" else task.model_gradient()
    learner = RecedingHorizon(estimator, step_size=recipe.settings["step_size"])

    def outcome(result: Any) -> Outcome:
        history = _history(result)
        history["cost"], history["tracking"] = result.costs, result.tracking
        tracking = result.history["step_tracking"]  # (N,), per step
        lap = min(task.lap_steps, n_steps)
        before = task.rollout(task.theta0, n_steps, seed=seed)
        pd = task.step_costs(before.states, before.controls, tracking=True)
        edges = np.linspace(0, n_steps, max(1, n_steps // 100) + 1).astype(int)
        y = np.array([tracking[a:b].mean() for a, b in itertools.pairwise(edges)])
        return Outcome(
            history, task.theta0, result.theta,
            "mean tracking cost eᵀQe per step, last lap (PD: same noise)",
            float(pd[-lap:].mean()), float(tracking[-lap:].mean()),
            (edges[1:].astype(float), y, "steps (one trajectory)",
             "tracking cost eᵀQe, mean per 100 steps", True),
            partial(plot_tracking_laps, task, task.theta0, result.theta, n_steps=lap, seed=seed),
            n_steps, n_free=None if task.mask is None else int(np.count_nonzero(task.mask)),
        )  # fmt: skip

    # per step the loop keeps the state, control, noise and θ of the step, the per-update θ
    # and records, and the summary rolls out θ₀ over the same steps: ~(2n + 2dm + 4m + 16) × 8
    n, (d, m) = np.size(task.start_state(None)), np.shape(task.theta0)
    h = int(estimator.horizon)
    kept = f"the state (n = {n}), control and θ ({d}×{m}) of each step"
    return Problem("run_online", learner, task, task.theta0, n_steps, 1, seed, outcome,
                   min_budget=h, min_about=f"H = {h} steps before the first update",
                   unit_bytes=8 * (2 * n + 2 * d * m + 4 * m + 16), memory_about=kept)  # fmt: skip


def _jump(recipe: Recipe, n_trials: int, seed: int) -> Problem:
    from fepg.plot import plot_jump_shifts
    from fepg.tasks import jump_task
    from fepg.train import JumpSignRule

    # the training states of n trials are the first n of any larger budget's (one stream)
    task = jump_task(n_train=n_trials, n_test=2000, seed=seed)
    learner = JumpSignRule(step_size=recipe.settings["step_size"])

    def outcome(result: Any) -> Outcome:
        history = _history(result)
        history["failure"] = result.costs
        history["control"] = result.controls
        marks = np.arange(0, n_trials + 1, max(1, n_trials // 20))
        rates = np.array([task.success_rate(result.thetas[i], seed=2) for i in marks])
        return Outcome(
            history, task.theta0, result.theta, "failure rate on 2000 unseen states",
            1 - float(rates[0]), 1 - float(rates[-1]),
            (marks.astype(float), 1 - rates, "training trials", "failure rate on unseen states",
             False),
            partial(plot_jump_shifts, task, task.theta0, result.theta, n_states=200),
            n_trials,
        )  # fmt: skip

    n, p = task.train_states.shape[1], np.size(task.theta0)
    return Problem("run_online", learner, task, task.theta0, n_trials, 1, seed + 100, outcome,
                   checkpoint_every=100, min_budget=1, min_about="one trial",
                   unit_bytes=8 * (n + 2 * p + 16),
                   memory_about=f"the state (n = {n}) and θ ({p}) of every trial")  # fmt: skip


def problem(task_name: str, slug: str, recipe: Recipe, budget: int, seed: int) -> Problem:
    """The run of ``fepg run TASK --method SLUG`` with a budget in the recipe's unit.

    Parameters
    ----------
    task_name, slug : str
        The task (a shipped task's name, or a user's factory) and the method.
    recipe : Recipe
        Their recipe.
    budget : int
        In the recipe's unit.
    seed : int
        ``--seed``.

    Returns
    -------
    Problem
        A user task's (a :class:`~fepg.cli._user_problem.UserRecipe`) from
        :func:`~fepg.cli._user_problem.user_problem`.
    """
    from ._user_problem import UserRecipe, user_problem

    if isinstance(recipe, UserRecipe):
        return user_problem(recipe, budget, seed)
    if recipe.loop == "train":
        return _primitive(task_name, slug, recipe, budget, seed)
    if recipe.loop == "optimize":
        if task_name == "lq":
            return _lq(recipe, budget, seed)
        return _family(task_name, recipe, budget, seed)
    if recipe.loop == "online":
        return _online(task_name, slug, recipe, budget, seed)
    return _jump(recipe, budget, seed)
