"""The checks of ``fepg run``'s arguments: the task's methods, the budget's option and
size (at least one update, within the machine's memory) and ``--resume``; for a user's
task factory, that it gives a task whose requests the method makes
(:func:`fepg.cli._user_problem.user_recipe`)."""

from __future__ import annotations

import argparse
import json

from fepg.sde.files import npz_path, read_npz

from ._common import UsageError, machine_memory
from ._problems import Problem, problem
from ._tasks import RECIPES, Recipe
from ._user_problem import UserRecipe, check_user_resume, user_recipe
from ._user_task import is_task_spec

__all__ = [
    "CHECKPOINT",
    "budget_of",
    "check",
    "check_budget",
    "check_resume",
    "recipe_of",
    "resumable",
]

CHECKPOINT = "checkpoint.npz"


def recipe_of(args: argparse.Namespace) -> Recipe:
    """The recipe of ``fepg run``: a shipped task's (:data:`~fepg.cli._tasks.RECIPES`), or
    the user task's that :func:`check` made (``args.recipe``).

    Parameters
    ----------
    args : argparse.Namespace
        Checked by :func:`check`.

    Returns
    -------
    Recipe
    """
    recipe = getattr(args, "recipe", None)
    return RECIPES[args.task][args.method] if recipe is None else recipe


def budget_of(args: argparse.Namespace, recipe: Recipe) -> int:
    """The budget in the recipe's unit: the option given, or the recipe's default."""
    budget = args.rollouts if recipe.unit in ("rollouts", "trials") else args.steps
    if budget is None and recipe.unit == "steps" and args.rollouts is not None:
        budget = args.rollouts * 500  # the arm's episodes
    return recipe.budget if budget is None else budget


def _option(args: argparse.Namespace, recipe: Recipe) -> tuple[str, str, str]:
    """The budget as the user gave it (``"--rollouts 5"``), its option and its unit."""
    if args.rollouts is not None:
        unit = "trials" if recipe.unit == "trials" else "rollouts"
        return f"--rollouts {args.rollouts}", "--rollouts", unit
    if args.steps is not None:
        return f"--steps {args.steps}", "--steps", "steps"
    flag = "--steps" if recipe.unit == "steps" else "--rollouts"
    return f"the default budget ({flag} {recipe.budget})", flag, recipe.unit


def _in_units(loop_units: int, run: Problem, args: argparse.Namespace) -> int:
    """A count in the loop's unit as the user's option counts it (arm episodes: steps)."""
    return loop_units * run.per if args.rollouts is None else loop_units


def check_budget(args: argparse.Namespace) -> None:
    """Refuse a budget that buys no update, or whose run cannot fit in memory.

    One update is read from the method (its ``n_rollouts``, +1 for a line search's
    starting cost), the learner (PGSD: H steps) or the jump (one trial), on a problem
    built for a budget of one unit (nothing sized by the budget is made, no random
    number drawn); the memory is what the loop keeps per rollout or step times the budget,
    against the machine's physical memory.

    Parameters
    ----------
    args : argparse.Namespace
        Checked by :func:`check`.

    Raises
    ------
    UsageError
        Naming the option and the smallest budget that buys one update, or the memory.
    """
    recipe = recipe_of(args)
    if args.rollouts is None and args.steps is None and not isinstance(recipe, UserRecipe):
        return  # the recipe's default budget buys updates and fits
    budget = budget_of(args, recipe)
    probe = problem(args.task, args.method, recipe, 1, args.seed)
    option, _, unit = _option(args, recipe)
    loop_budget = budget // probe.per
    if loop_budget < probe.min_budget:
        need = _in_units(probe.min_budget, probe, args)
        about = [probe.min_about] if probe.min_about else []
        if probe.per > 1 and args.rollouts is None:
            about.insert(0, f"{probe.min_budget} episodes of {probe.per} steps")
        raise UsageError(
            f"{option} buys no update of {args.method} on {args.task}: one update needs "
            f"{need} {unit}" + (f" ({'; '.join(about)})" if about else "")
        )
    memory = machine_memory()
    need = loop_budget * probe.unit_bytes
    if memory is not None and need > memory:
        most = _in_units(memory // max(1, probe.unit_bytes), probe, args)
        raise UsageError(
            f"{option}: the run of {args.method} on {args.task} would keep about "
            f"{need / 2**30:.3g} GiB ({probe.memory_about}, {probe.unit_bytes} bytes per "
            f"{'episode' if probe.per > 1 else unit.rstrip('s')}), more than this machine's "
            f"{memory / 2**30:.3g} GiB of memory; give at most {most} {unit}"
        )


def check_resume(args: argparse.Namespace) -> None:
    """Refuse ``--resume`` to a budget below what the checkpoint has used already, and on a
    user task a checkpoint of another task, method or setting."""
    recipe = recipe_of(args)
    path = npz_path(args.out / CHECKPOINT)
    data = read_npz(path, kind="checkpoint")
    probe = problem(args.task, args.method, recipe, 1, args.seed)
    try:
        meta = json.loads(str(data["meta"]))
        if isinstance(recipe, UserRecipe):
            check_user_resume(recipe, meta["config"], path, probe.runner)
        counters = meta["counters"]
        used = int(counters["used" if recipe.loop in ("train", "optimize") else "steps"])
    except (KeyError, TypeError, ValueError):
        return  # not a checkpoint of this loop: the loop refuses it by name
    budget = budget_of(args, recipe) // probe.per
    if budget < used:
        option, flag, unit = _option(args, recipe)
        used = _in_units(used, probe, args)
        raise UsageError(
            f"--resume: the checkpoint {path} has used {used} {unit} already, more than "
            f"{option}; give {flag} {used} or more"
        )


def resumable(recipe: Recipe) -> bool:
    """Whether ``--resume`` applies: the loop writes a checkpoint for this method.

    Parameters
    ----------
    recipe : Recipe

    Returns
    -------
    bool
        True for the methods of the loops that checkpoint, which are all of them:
        :func:`fepg.train.optimize` and :func:`fepg.train.run_online`.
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
    user = is_task_spec(args.task)
    if user:
        args.recipe = user_recipe(args)  # the factory is called here, once
        recipes = {args.method: args.recipe}
    else:
        recipes = RECIPES[args.task]
        if getattr(args, "set", None):
            raise UsageError(
                f"--set applies to a user task (TASK given as module:function or file.py); "
                f"{args.task} runs its own settings (fepg list)"
            )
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
    if (args.workers > 1 or args.scheduler) and user:
        raise UsageError(
            "--workers/--scheduler do not apply to fepg run on a user task: its rollouts run "
            "in this process; pass an executor to fepg.train.optimize(..., executor=) from "
            "Python for a task whose methods take one"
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
