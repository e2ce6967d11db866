"""``fepg run TASK``: train one method on one task, write its curve, trajectories, history, θ.

The loop is the task's and method's (:mod:`fepg.cli._tasks`); what is written is the same
for every one: ``curve.png`` (:func:`fepg.plot.plot_metric_curve`), ``trajectories.png`` (θ₀
against the learned θ, drawn by the :mod:`fepg.plot` function of the task's kind),
``history.json`` (the configuration and every per-update record but wall times, so the same
seed gives the same file), ``history.csv`` and ``theta.npz`` (``theta0`` and ``theta``,
through :func:`fepg.sde.files.write_npz`, no pickle). ``--resume`` continues the
checkpoint ``checkpoint.npz`` in DIR, to the budget given (which may be larger than the
first run's): :func:`fepg.train.train` and :func:`fepg.train.optimize` write it after every
update, :func:`fepg.train.run_online` (pgsd, true-gradient) every 500 steps and
:func:`fepg.train.learn_jump` (sign-rule) every 100 trials, each after its last too; the
resumed run's ``history.json`` is the uninterrupted run's. Every method resumes (cmaes by
replaying its recorded generations, as :func:`fepg.train.optimize` does for a method
without ``state()``).
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial
from typing import Any

import numpy as np

from fepg.sde.files import npz_path, write_npz

from ._common import UsageError, save_figure, write_csv, write_json
from ._tasks import RECIPES, Recipe

__all__ = ["Outcome", "execute", "resumable", "run_command"]

CHECKPOINT = "checkpoint.npz"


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
    trajectories : callable
        ``trajectories() -> Figure``: θ₀ against θ, in a new figure (a :mod:`fepg.plot`
        function with its data).
    used : int
        The experience spent, in the recipe's unit.
    """

    history: dict
    theta0: np.ndarray
    theta: np.ndarray
    metric_name: str
    initial_metric: float
    final_metric: float
    curve: tuple
    trajectories: Callable[[], Any]
    used: int


class _Bar:
    """A tqdm bar with the current cost on stderr, only when stderr is a terminal."""

    def __init__(self, total: int, unit: str) -> None:
        from tqdm import tqdm

        self.bar = tqdm(
            total=total,
            unit=f" {unit}",
            disable=not sys.stderr.isatty(),
            file=sys.stderr,
            dynamic_ncols=True,
            leave=True,
        )

    def to(self, used: float, cost: float) -> None:
        self.bar.update(max(0, int(used) - self.bar.n))
        self.bar.set_postfix(cost=f"{cost:.4g}", refresh=False)

    def close(self) -> None:
        self.bar.close()


def _report(bar: _Bar, per_rollout: int) -> Callable[[int, Any, dict], None]:
    """The optimize callback that moves the bar after every update."""

    def callback(update: int, theta: Any, record: dict) -> None:
        bar.to(record["rollouts"] * per_rollout, record["mean_cost"])

    return callback


class _CountingFeatures:
    """A feature map that moves the bar every 50 steps of one trajectory (same φ); the
    step is read from the time, so a resumed run's bar starts where the checkpoint ends."""

    def __init__(self, features: Any, Q: np.ndarray, dt: float, bar: _Bar) -> None:
        self._features, self._Q, self._dt, self._bar = features, Q, dt, bar

    def __call__(self, t, s):
        s_arr = np.asarray(s)
        if s_arr.ndim == 1:
            k = round(float(t) / self._dt) + 1
            if k % 50 == 0:
                e = s_arr - np.asarray(self._features.targets(float(t)))
                self._bar.to(k, float(e @ self._Q @ e))
        return self._features(t, s)

    def __getattr__(self, name):
        return getattr(self._features, name)


def _primitive_outcome(task, theta0, result, history, used):
    from fepg.plot import plot_primitive_rollouts

    metrics = np.array([task.noiseless_metric(th) for th in result.thetas])
    x = np.concatenate([[0.0], history["rollouts"]])
    name = "|y(t*) - p*|" if task.name.startswith("via") else "RMS error, last period"
    return Outcome(
        history,
        np.asarray(theta0),
        result.theta,
        name,
        float(metrics[0]),
        float(metrics[-1]),
        (x, metrics, "rollouts (every one counted)", f"noiseless {name}", True),
        partial(plot_primitive_rollouts, task, np.asarray(theta0), result.theta),
        used,
    )


def _run_primitive(task_name, slug, recipe, budget, seed, out, resume, executor, bar):
    from fepg.gradients import FreeEnergy, LikelihoodRatio
    from fepg.tasks import rhythmic_task, via_point_task
    from fepg.train import train

    task = via_point_task() if task_name == "via-point" else rhythmic_task()
    theta0 = np.zeros(task.n_params)
    estimator = (
        FreeEnergy(**recipe.settings)
        if slug == "free-energy"
        else LikelihoodRatio(**recipe.settings)
    )
    checkpoint = out / CHECKPOINT
    if not resume and checkpoint.exists():
        checkpoint.unlink()  # a fresh run: the old checkpoint would be resumed
    result = train(
        estimator,
        task,
        theta0,
        max_rollouts=budget,
        seed=seed,
        checkpoint=checkpoint,
        executor=executor,
        callback=lambda u, th, r: bar.to(r["rollouts"], r["cost"]),
    )
    history = {k: v for k, v in result.history.items() if k != "seconds"}
    used = int(history["rollouts"][-1]) if len(history["rollouts"]) else 0
    return _primitive_outcome(task, theta0, result, history, used)


def _fresh_checkpoint(out, resume):
    """The checkpoint file of a run in ``out``; a fresh run (no --resume) deletes the old one."""
    checkpoint = out / CHECKPOINT
    if not resume and checkpoint.exists():
        checkpoint.unlink()  # a fresh run: the old checkpoint would be resumed
    return checkpoint


def _run_family(task_name, recipe, budget, seed, out, resume, bar):
    """A harness method (CHOSEN setting) through fepg.train.optimize."""
    from fepg.harness import DECAY, EPISODE, METHODS, K, make_task
    from fepg.harness import theta0 as start
    from fepg.plot import plot_tracking_laps
    from fepg.train import FixedStep, GradientDescent, LineSearch, optimize

    spec = METHODS[recipe.harness]
    setting = recipe.settings
    name = {"via-point": "via point", "rhythmic": "rhythmic", "arm": "arm"}[task_name]
    task = make_task(name, setting.get("exploration") if spec.kind == "gradient" else None)
    theta0 = start(task)
    if spec.kind == "gradient":
        step = (
            LineSearch(setting["step"])
            if spec.regime == "b"
            else FixedStep(setting["step"], decay=DECAY)
        )
        method = GradientDescent(spec.make, theta0, n_rollouts=K, step=step)
    else:
        method = spec.make(theta0, setting, seed)
    per = EPISODE if name == "arm" else 1
    result = optimize(
        method,
        task,
        callback=_report(bar, per),
        max_rollouts=budget // per,
        seed=seed,
        checkpoint=_fresh_checkpoint(out, resume),
    )
    history = {k: v for k, v in result.history.items() if k != "seconds"}
    used = int(history["rollouts"][-1]) * per if len(history["rollouts"]) else 0
    if name != "arm":
        return _primitive_outcome(task, theta0, result, history, used)
    metrics = np.array([task.noiseless_metric(th) for th in result.thetas])
    base = task.task
    return Outcome(
        history,
        np.asarray(theta0),
        result.theta,
        "mean tracking cost per step",
        float(metrics[0]),
        float(metrics[-1]),
        (
            np.concatenate([[0.0], history["rollouts"]]) * per,
            metrics,
            f"steps (episodes of {per})",
            "noiseless tracking cost per step",
            True,
        ),
        partial(
            plot_tracking_laps,
            base,
            base.theta0,
            task.theta(result.theta),
            n_steps=base.lap_steps,
            seed=seed,
        ),
        used,
    )


def _run_online(task_name, slug, recipe, n_steps, seed, out, resume, bar):
    from fepg.plot import plot_tracking_laps
    from fepg.tasks import arm_tracking, car_tracking
    from fepg.train import run_online

    task = arm_tracking("pd") if task_name == "arm" else car_tracking()
    estimator = task.signed_derivative() if slug == "pgsd" else task.model_gradient()
    counted = replace(task, features=_CountingFeatures(task.features, task.Q, task.dt, bar))
    result = run_online(
        estimator,
        counted,
        task.theta0,
        step_size=recipe.settings["step"],
        n_steps=n_steps,
        seed=seed,
        checkpoint=_fresh_checkpoint(out, resume),
    )
    history = {k: v for k, v in result.history.items() if k != "seconds"}
    history["cost"] = result.costs[history["step"].astype(int)]
    history["tracking"] = result.tracking[history["step"].astype(int)]
    lap = min(task.lap_steps, n_steps)
    before = task.rollout(task.theta0, n_steps, seed=seed)
    pd = task.step_costs(before.states, before.controls, tracking=True)
    n_bins = max(1, n_steps // 100)
    edges = np.linspace(0, n_steps, n_bins + 1).astype(int)
    x = edges[1:].astype(float)
    y = np.array([result.tracking[a:b].mean() for a, b in itertools.pairwise(edges)])
    return Outcome(
        history,
        task.theta0,
        result.theta,
        "mean tracking cost eᵀQe per step, last lap (PD: same noise)",
        float(pd[-lap:].mean()),
        float(result.tracking[-lap:].mean()),
        (x, y, "steps (one trajectory)", "tracking cost eᵀQe, mean per 100 steps", True),
        partial(plot_tracking_laps, task, task.theta0, result.theta, n_steps=lap, seed=seed),
        n_steps,
    )


def _run_jump(recipe, n_trials, seed, out, resume, bar):
    from fepg.plot import plot_jump_shifts
    from fepg.tasks import jump_task
    from fepg.train import learn_jump

    # the training states of n trials are the first n of any larger budget's (one stream)
    task = jump_task(n_train=n_trials, n_test=2000, seed=seed)
    result = learn_jump(
        task,
        task.theta0,
        step_size=recipe.settings["step"],
        seed=seed + 100,
        checkpoint=_fresh_checkpoint(out, resume),
    )
    bar.to(n_trials, float(result.costs.mean()))
    history = {k: v for k, v in result.history.items() if k != "seconds"}
    history["failure"] = result.costs
    history["control"] = result.controls
    every = max(1, n_trials // 20)
    marks = np.arange(0, n_trials + 1, every)
    rates = np.array([task.success_rate(result.thetas[i], seed=2) for i in marks])
    return Outcome(
        history,
        task.theta0,
        result.theta,
        "failure rate on 2000 unseen states",
        1 - float(rates[0]),
        1 - float(rates[-1]),
        (marks.astype(float), 1 - rates, "training trials", "failure rate on unseen states", False),
        partial(plot_jump_shifts, task, task.theta0, result.theta, n_states=200),
        n_trials,
    )


def _run_lq(recipe, budget, seed, out, resume, bar):
    from fepg.gradients import FreeEnergy, LikelihoodRatio
    from fepg.plot import plot_lq_rollouts
    from fepg.tasks import linear_quadratic_task
    from fepg.train import FixedStep, GradientDescent, optimize

    lq = linear_quadratic_task()
    s = recipe.settings
    estimator = (
        LikelihoodRatio() if s["estimator"] == "likelihood ratio" else FreeEnergy(rho=s["rho"])
    )
    theta0 = np.array([-0.5])
    method = GradientDescent(
        estimator, theta0, n_rollouts=s["n_rollouts"], step=FixedStep(s["step"], decay=s["decay"])
    )
    result = optimize(
        method,
        lq,
        callback=_report(bar, 1),
        max_rollouts=budget,
        seed=seed,
        checkpoint=_fresh_checkpoint(out, resume),
    )
    history = {k: v for k, v in result.history.items() if k != "seconds"}
    history["gain"] = result.thetas[1:, 0]
    k_star = lq.optimal_gain()
    gains = result.thetas[:, 0]
    error = np.abs(gains - k_star) / abs(k_star)
    used = int(history["rollouts"][-1]) if len(history["rollouts"]) else 0
    return Outcome(
        history,
        theta0,
        result.theta,
        "|k - k*| / |k*|",
        float(error[0]),
        float(error[-1]),
        (np.concatenate([[0.0], history["rollouts"]]), error, "rollouts", "|k − k*| / |k*|", True),
        partial(
            plot_lq_rollouts, lq, result.thetas[0], result.thetas[-1], n_rollouts=200, seed=seed
        ),
        used,
    )


def execute(args: argparse.Namespace, executor: Any = None) -> tuple[Recipe, Outcome, int]:
    """Run the method of ``fepg run`` (arguments checked) and return what it gave.

    Parameters
    ----------
    args : argparse.Namespace
        ``task``, ``method``, ``seed``, ``rollouts``, ``steps``, ``out``, ``resume``.
    executor : concurrent.futures.Executor, optional
        For the rollouts of :func:`fepg.train.train` (the gradient methods).

    Returns
    -------
    recipe : Recipe
    outcome : Outcome
    budget : int
        In the recipe's unit.
    """
    recipe = RECIPES[args.task][args.method]
    budget = args.rollouts if recipe.unit in ("rollouts", "trials") else args.steps
    if budget is None and recipe.unit == "steps" and args.rollouts is not None:
        budget = args.rollouts * 500  # the arm's episodes
    budget = recipe.budget if budget is None else budget
    bar = _Bar(budget, recipe.unit)
    try:
        if recipe.loop == "train":
            outcome = _run_primitive(
                args.task,
                args.method,
                recipe,
                budget,
                args.seed,
                args.out,
                args.resume,
                executor,
                bar,
            )
        elif recipe.loop == "optimize" and args.task == "lq":
            outcome = _run_lq(recipe, budget, args.seed, args.out, args.resume, bar)
        elif recipe.loop == "optimize":
            outcome = _run_family(args.task, recipe, budget, args.seed, args.out, args.resume, bar)
        elif recipe.loop == "online":
            outcome = _run_online(
                args.task, args.method, recipe, budget, args.seed, args.out, args.resume, bar
            )
        else:
            outcome = _run_jump(recipe, budget, args.seed, args.out, args.resume, bar)
    finally:
        bar.close()
    return recipe, outcome, budget


def resumable(recipe: Recipe) -> bool:
    """Whether ``--resume`` applies: the loop writes a checkpoint for this method.

    Parameters
    ----------
    recipe : Recipe

    Returns
    -------
    bool
        True for the methods of the loops that checkpoint, which are all of them:
        :func:`fepg.train.train`, :func:`fepg.train.optimize` (CMA-ES by replay),
        :func:`fepg.train.run_online` and :func:`fepg.train.learn_jump`.
    """
    return recipe.loop in ("train", "optimize", "online", "jump")


def check(args: argparse.Namespace) -> None:
    """Refuse arguments that parse but do not fit the task and method.

    Parameters
    ----------
    args : argparse.Namespace

    Raises
    ------
    UsageError
        Naming the problem.
    """
    recipes = RECIPES[args.task]
    if args.method is None:
        args.method = next(iter(recipes))
    if args.method not in recipes:
        known = sorted({m for r in RECIPES.values() for m in r})
        if args.method in known:
            raise UsageError(
                f"--method {args.method} does not apply to {args.task}; its "
                f"methods: {', '.join(recipes)}"
            )
        raise UsageError(
            f"--method: unknown method {args.method!r}; {args.task}'s methods: "
            f"{', '.join(recipes)} (fepg list)"
        )
    recipe = recipes[args.method]
    if recipe.unit == "steps" and recipe.loop == "online" and args.rollouts is not None:
        raise UsageError(
            f"--rollouts does not apply to {args.method} on {args.task}: it "
            "learns online along one trajectory; give --steps N"
        )
    if recipe.unit != "steps" and args.steps is not None:
        raise UsageError(
            f"--steps does not apply to {args.method} on {args.task}: its budget "
            f"counts {recipe.unit}; give --rollouts B"
        )
    if args.workers > 1 or args.scheduler:
        raise UsageError(
            f"--workers/--scheduler do not apply to one run of {args.method} on {args.task}: "
            "its rollouts are one vectorised pass (or one serial trajectory), which gains "
            "nothing from more processes; use them with fepg compare, which runs many at once"
        )
    if args.resume:
        if not resumable(recipe):
            raise UsageError(
                f"--resume is not supported for {args.method} on {args.task}: its loop "
                f"{recipe.loop!r} writes no checkpoint; rerun without --resume"
            )
        if not npz_path(args.out / CHECKPOINT).exists():
            raise UsageError(
                f"--resume: no checkpoint {args.out / CHECKPOINT} to continue "
                "(run once without --resume first)"
            )


def run_command(args: argparse.Namespace) -> int:
    """Run ``fepg run`` with parsed arguments: train, write the outputs, print a summary.

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    int
        0.
    """
    import matplotlib

    from fepg.harness import make_executor
    from fepg.plot import plot_metric_curve

    check(args)
    # an --out given was made and checked by argparse; the default folder is made here,
    # once the arguments are known to be good (a usage error writes nothing)
    args.out.mkdir(parents=True, exist_ok=True)
    executor, release = make_executor(args.workers, args.scheduler)
    tic = time.perf_counter()
    try:
        recipe, outcome, budget = execute(args, executor)
    finally:
        release()
    seconds = time.perf_counter() - tic
    out = args.out
    title = f"fepg run {args.task} --method {args.method} --seed {args.seed}"
    matplotlib.use("Agg")  # headless: fepg.plot never chooses a backend
    x, y, xlabel, ylabel, log = outcome.curve
    curve = plot_metric_curve(x, y, xlabel=xlabel, ylabel=ylabel, title=title, log=log)
    save_figure(curve, out / "curve.png")
    save_figure(outcome.trajectories(), out / "trajectories.png")
    columns = {k: np.asarray(v) for k, v in outcome.history.items()}
    record = {
        "task": args.task,
        "method": args.method,
        "seed": args.seed,
        "unit": recipe.unit,
        "budget": budget,
        "used": outcome.used,
        "settings": recipe.settings,
        "loop": recipe.loop,
        "metric": outcome.metric_name,
        "initial_metric": outcome.initial_metric,
        "final_metric": outcome.final_metric,
        "updates": len(next(iter(columns.values()))) if columns else 0,
        "theta0": outcome.theta0,
        "theta": outcome.theta,
        "history": columns,
    }
    write_json(out / "history.json", record)
    write_csv(out / "history.csv", columns)
    write_npz(
        out / "theta.npz",
        {"theta0": np.asarray(outcome.theta0), "theta": np.asarray(outcome.theta)},
        kind="theta",
    )
    ratio = outcome.final_metric / outcome.initial_metric if outcome.initial_metric else np.nan
    lines = [
        f"fepg run {args.task}: {args.method} ({recipe.about})",
        f"  seed {args.seed}; budget {budget} {recipe.unit}, used {outcome.used}; "
        f"{record['updates']} updates in {seconds:.2f} s"
        + (" (resumed from the checkpoint)" if args.resume else ""),
        f"  settings: {', '.join(f'{k} {v}' for k, v in recipe.settings.items()) or 'defaults'}",
        f"  {outcome.metric_name}: {outcome.initial_metric:.4g} at θ₀ -> "
        f"{outcome.final_metric:.4g} learned (ratio {ratio:.3g})",
        f"  θ: {np.asarray(outcome.theta).size} parameters, |θ| = "
        f"{np.linalg.norm(outcome.theta):.4g}",
        f"wrote {out}/: curve.png, trajectories.png, history.json, history.csv, theta.npz"
        + (f", {CHECKPOINT}" if resumable(recipe) else ""),
    ]
    print("\n".join(lines))
    return 0
