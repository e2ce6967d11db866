"""``fepg run TASK``: train one method on one task, write its curve, trajectories, history, θ.

The loop is the task's and method's (:mod:`fepg.cli._tasks`); what is written is the same
for every one: ``curve.png`` (:func:`fepg.plot.plot_metric_curve`), ``trajectories.png`` (θ₀
against the learned θ, drawn by the :mod:`fepg.plot` function of the task's kind),
``history.json`` (the configuration and every per-update record but wall times, so the same
seed gives the same file), ``history.csv`` and ``theta.npz`` (``theta0`` and ``theta``,
through :func:`fepg.sde.files.write_npz`, no pickle). A user's task factory
(:mod:`fepg.cli._user_problem`) runs in ``optimize`` with the same outputs, but
``trajectories.png`` only for the kinds of task :mod:`fepg.plot` draws (the summary says
when it is left out). ``--resume`` continues the
checkpoint ``checkpoint.npz`` in DIR, to the budget given (which may be larger than the
first run's): :func:`fepg.train.optimize` (and ``train``) write it after every update,
:func:`fepg.train.run_online` every 500 steps (pgsd and true-gradient with
:class:`~fepg.train.RecedingHorizon`) or 100 trials (sign-rule, with
:class:`~fepg.train.JumpSignRule`), each after its last too; the resumed run's
``history.json`` is the uninterrupted run's. Every method resumes from its own state
(cmaes rebuilds itself from its recorded populations and costs).

Before anything runs, a budget that buys no update (below one request of the method, H
steps of PGSD), one whose run cannot fit in the machine's memory and, with ``--resume``,
one below what the checkpoint has used already are refused as usage errors. While it
runs, ``fepg run`` holds DIR's lock (``.fepg-run.lock``, its pid): a second run on the
same folder is refused; the temporaries of a run killed with -9 are removed first.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from fepg.sde.files import write_npz

from ._common import (
    folder_lock,
    remove_temporaries,
    save_figure,
    write_csv,
    write_json,
)
from ._problems import Outcome, Problem, problem
from ._run_checks import (
    CHECKPOINT,
    budget_of,
    check,
    check_budget,
    check_resume,
    recipe_of,
    resumable,
)
from ._tasks import Recipe

__all__ = ["Outcome", "check", "check_budget", "execute", "resumable", "run_command"]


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

    def to(self, used: float, cost: float | None = None) -> None:
        self.bar.update(max(0, int(used) - self.bar.n))
        if cost is not None:
            self.bar.set_postfix(cost=f"{cost:.4g}", refresh=False)

    def close(self) -> None:
        self.bar.close()


def _episodic(run: Problem, bar: _Bar, checkpoint: Any) -> Any:
    """The runner of :func:`fepg.train.optimize`: the bar moves after every update."""
    from fepg.train import optimize

    def callback(update: int, theta: Any, record: dict) -> None:
        bar.to(record["rollouts"] * run.per, record["mean_cost"])

    return optimize(run.runner, run.task, max_rollouts=run.budget, seed=run.seed,
                    callback=callback, checkpoint=checkpoint)  # fmt: skip


def _streaming(run: Problem, bar: _Bar, checkpoint: Any) -> Any:
    """The runner of :func:`fepg.train.run_online`: the bar moves every 50 updates."""
    from fepg.train import run_online

    def callback(update: int, theta: Any, record: dict) -> None:
        if update % 50 == 0:
            bar.to(record["steps"])

    return run_online(run.runner, run.task, run.theta0, n_steps=run.budget, seed=run.seed,
                      callback=callback, checkpoint=checkpoint,
                      checkpoint_every=run.checkpoint_every)  # fmt: skip


_RUNNERS: dict[str, Callable[[Problem, _Bar, Any], Any]] = {
    "optimize": _episodic,
    "run_online": _streaming,
}


def execute(args: argparse.Namespace) -> tuple[Recipe, Outcome, int]:
    """Run the method of ``fepg run`` (arguments checked) and return what it gave.

    Parameters
    ----------
    args : argparse.Namespace
        ``task``, ``method``, ``seed``, ``rollouts``, ``steps``, ``out``, ``resume``.

    Returns
    -------
    recipe : Recipe
    outcome : Outcome
    budget : int
        In the recipe's unit.
    """
    recipe = recipe_of(args)
    budget = budget_of(args, recipe)
    run = problem(args.task, args.method, recipe, budget, args.seed)
    checkpoint = args.out / CHECKPOINT
    if not args.resume and checkpoint.exists():
        checkpoint.unlink()  # a fresh run: the old checkpoint would be resumed
    bar = _Bar(budget, recipe.unit)
    try:
        result = _RUNNERS[run.loop](run, bar, checkpoint)
    finally:
        bar.close()
    return recipe, run.outcome(result), budget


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
    check(args)
    check_budget(args)
    # an --out given was made and checked by argparse; the default folder is made here,
    # once the arguments are known to be good (a usage error writes nothing)
    args.out.mkdir(parents=True, exist_ok=True)
    with folder_lock(args.out):
        remove_temporaries(args.out)  # left by a run killed with -9; no live owner now
        if args.resume:
            check_resume(args)
        return _run_and_write(args)


def _parameters(size: int, n_free: int | None) -> str:
    """``"P parameters"``, or the free count first where a mask fixes the rest at zero."""
    if n_free is None or n_free == size:
        return f"{size} parameters"
    return f"{n_free} free parameters ({size} with the fixed zeros)"


def _run_and_write(args: argparse.Namespace) -> int:
    """Train, write the outputs, print the summary (with the folder's lock held)."""
    import matplotlib

    from fepg.plot import plot_metric_curve

    tic = time.perf_counter()
    recipe, outcome, budget = execute(args)
    seconds = time.perf_counter() - tic
    out = args.out
    title = f"fepg run {args.task} --method {args.method} --seed {args.seed}"
    matplotlib.use("Agg")  # headless: fepg.plot never chooses a backend
    x, y, xlabel, ylabel, log = outcome.curve
    curve = plot_metric_curve(x, y, xlabel=xlabel, ylabel=ylabel, title=title, log=log)
    save_figure(curve, out / "curve.png")
    figures = ["curve.png"]
    if outcome.trajectories is not None:
        save_figure(outcome.trajectories(), out / "trajectories.png")
        figures.append("trajectories.png")
    else:  # one an earlier run left would pass for this run's
        (out / "trajectories.png").unlink(missing_ok=True)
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
        **outcome.extra,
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
        f"  {outcome.metric_name}: {outcome.initial_metric:.4g} {outcome.at_start} -> "
        f"{outcome.final_metric:.4g} {outcome.at_end} (ratio {ratio:.3g})",
        f"  θ: {_parameters(np.asarray(outcome.theta).size, outcome.n_free)}, |θ| = "
        f"{np.linalg.norm(outcome.theta):.4g}",
        *([f"  {outcome.note}"] if outcome.note else []),
        f"wrote {out}/: {', '.join(figures)}, history.json, history.csv, theta.npz"
        + (f", {CHECKPOINT}" if resumable(recipe) else ""),
    ]
    print("\n".join(lines))
    return 0
