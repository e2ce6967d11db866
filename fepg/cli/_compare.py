"""``fepg compare TASK --methods A,B --seeds N``: the family harness on one task.

On a shipped task each method runs with the setting the harness tuned
(``fepg.harness.CHOSEN``, recorded in ``benchmarks/results/bench_family.txt``), not
re-tuned, on seeds 0..N−1 (the harness's jobs, :func:`fepg.harness.evaluate`'s).

TASK may also be a user's task factory (``module:function``, ``file.py:function`` or
``file.py``, :mod:`fepg.cli._user_task`): then the methods (``--methods``, by default every
method for a user task that it answers and that needs no setting of the user's) run with
their own defaults, the settings ``fepg run`` gives them on a user task
(:data:`fepg.cli._user_methods.USER_METHODS`), on seeds 0..N−1 and a budget of
``--rollouts`` (default 200), as one :func:`fepg.harness.sweep`; a method the task cannot
answer is refused before anything runs, naming the request it lacks. The table's figures
are the medians over seeds of the final metric and of the rollouts until the metric is 1%
of its value at θ₀, with their order-statistic intervals.

Either way the table (Markdown and CSV) and the learning curves with their 25–75% bands
are written, each atomically (:func:`fepg.sde.files.atomic_file`), with the folder's lock
held (a second run on it is refused; the temporaries of a run killed with -9 are removed
first), and a progress bar shows on a terminal.
"""

from __future__ import annotations

import argparse
import functools
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from fepg.sde.files import atomic_file

from ._common import UsageError, folder_lock, remove_temporaries, save_figure, write_csv
from ._tasks import COMPARE_TASKS, compare_methods
from ._user_task import is_task_spec

__all__ = ["compare_command"]


def compare_command(args: argparse.Namespace) -> int:
    """Run ``fepg compare`` with parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        ``task``, ``methods``, ``seeds``, ``rollouts``, ``steps``, ``out``, ``workers``,
        ``scheduler``.

    Returns
    -------
    int
        0.
    """
    from fepg.harness import METHODS

    if is_task_spec(args.task):
        return _user_command(args)
    if args.task not in COMPARE_TASKS:
        raise UsageError(f"compare: the harness covers {', '.join(COMPARE_TASKS)}, not {args.task}")
    available = compare_methods(args.task)
    slugs = [s.strip() for s in args.methods.split(",") if s.strip()] if args.methods else available
    for slug in slugs:
        if slug not in available:
            what = "does not apply to" if slug in METHODS else "is not a harness method for"
            raise UsageError(
                f"--methods: {slug!r} {what} {args.task}; its methods: {', '.join(available)}"
            )
    name = args.task
    if name == "arm" and args.rollouts is not None:
        raise UsageError("--rollouts does not apply to arm: its budget counts steps (--steps)")
    if name != "arm" and args.steps is not None:
        raise UsageError(f"--steps does not apply to {args.task}: its budget counts rollouts")
    budget = args.steps if name == "arm" else args.rollouts
    args.out.mkdir(parents=True, exist_ok=True)  # the default folder (an --out given exists)
    with folder_lock(args.out):
        remove_temporaries(args.out)  # left by a run killed with -9; no live owner now
        return _compare(args, slugs, budget)


def _compare(args: argparse.Namespace, slugs: list[str], budget: int | None) -> int:
    """Run the harness's jobs and write the table and curves (the folder's lock held)."""
    from fepg.harness import BUDGETS, CHOSEN, UNIT, make_executor, plot, records, table

    name = args.task
    budgets = {name: BUDGETS[name] if budget is None else budget}
    chosen = {(s, name): CHOSEN[s, name] for s in slugs}
    print(
        f"fepg compare {args.task}: {', '.join(slugs)} on seeds 0..{args.seeds - 1}, budget "
        f"{budgets[name]} {UNIT[name]}; settings: the tuned ones recorded in "
        "benchmarks/results/bench_family.txt (Chosen settings), not re-tuned",
        flush=True,
    )
    from fepg.harness import run_jobs

    jobs = [
        (m, t, seed, s, budgets[t]) for (m, t), s in chosen.items() for seed in range(args.seeds)
    ]
    executor, release = make_executor(args.workers, args.scheduler)
    tic = time.perf_counter()
    try:
        out = _with_bar(run_jobs, jobs, executor)
    finally:
        release()
    runs: dict = {}
    for (m, t, *_), r in zip(jobs, out, strict=True):
        runs.setdefault((m, t), []).append(r)
    seconds = time.perf_counter() - tic
    md = [
        f"# fepg compare {args.task} ({args.seeds} seeds, budget {budgets[name]} "
        f"{UNIT[name]}; tuned settings from benchmarks/results/bench_family.txt)",
        "",
    ]
    for regime, title in (
        ("a", "own noisy rollouts only"),
        ("b", "line search, noiseless evaluations counted"),
    ):
        rows, _, _ = table(runs, chosen, budgets, regime)
        if len(rows) > 2:
            md += [f"## Regime ({regime}): {title}", "", *rows, ""]
    with atomic_file(args.out / "table.md") as fh:
        fh.write(("\n".join(md) + "\n").encode("utf-8"))
    rec = records(runs, chosen, budgets)
    write_csv(args.out / "table.csv", {k: [r[k] for r in rec] for k in rec[0]})
    _write_curves(plot, runs, budgets, name, args.out / "curves.png")
    print("\n".join(md[2:]))
    print(
        f"{len(jobs)} runs in {seconds:.1f} s; wrote {args.out}/: table.md, table.csv, curves.png"
    )
    return 0


def _with_bar(run_jobs, jobs, executor):
    """Run the jobs with a tqdm bar on a terminal (one job at a time when serial)."""
    import sys

    from tqdm import tqdm

    if executor is not None or not sys.stderr.isatty():
        return run_jobs(jobs, executor)
    out = []
    for job in tqdm(jobs, unit=" runs", file=sys.stderr):
        out += run_jobs([job], None)
    return out


def _write_curves(plot, runs, budgets, name: str, target: Path) -> None:
    """The harness's curves figure, drawn (atomically) in a temporary folder beside
    ``target`` and renamed over it: no other file of the folder is touched, and a killed
    run leaves only the temporary (``.curves.png.XXXXXXXX.tmp``, removed by the next run)."""
    scratch = tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        (drawn,) = plot(runs, budgets, scratch, [name])
        os.replace(drawn, target)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


# -- a user's task -------------------------------------------------------------------------


def _user_command(args: argparse.Namespace) -> int:
    """``fepg compare FACTORY``: check the task and the methods, then sweep them (locked)."""
    from ._user_methods import USER_BUDGET
    from ._user_task import load_task_factory, user_task, user_theta0

    spec = args.task
    if args.steps is not None:
        raise UsageError(f"--steps does not apply to {spec}: a user task's budget counts rollouts")
    factory = load_task_factory(spec)
    task = user_task(spec)
    theta0 = user_theta0(task, spec)
    requested = [s.strip() for s in args.methods.split(",") if s.strip()] if args.methods else None
    chosen = _user_methods(spec, task, theta0, requested)
    budget = USER_BUDGET if args.rollouts is None else args.rollouts
    args.out.mkdir(parents=True, exist_ok=True)
    with folder_lock(args.out):
        remove_temporaries(args.out)  # left by a run killed with -9; no live owner now
        return _user_compare(args, factory, task, theta0, chosen, budget)


def _user_methods(spec: str, task: Any, theta0: np.ndarray, requested: list[str] | None) -> dict:
    """slug -> settings of the methods to run: those asked for, each checked (nothing runs),
    or every one the task answers that needs no setting of the user's."""
    from fepg.harness import why_not
    from fepg.tasks import answered_requests

    from ._user_methods import REQUIRED, USER_METHODS

    answered = ", ".join(k.__name__ for k in answered_requests(task))
    chosen = {}
    for slug in requested or USER_METHODS:
        entry = USER_METHODS.get(slug)
        if entry is None:
            raise UsageError(
                f"--methods: {slug!r} is not a method for a user task; methods: "
                f"{', '.join(USER_METHODS)}"
            )
        reason = why_not(task, entry)
        settings = entry.defaults(task)
        required = [k for k, v in settings.items() if v is REQUIRED]
        problem = ""
        if reason:
            problem = f"cannot run on {spec}: {entry.label} {reason}"
        elif required:
            problem = (
                f"has no default {required[0]} on a user task (fepg run {spec} --method "
                f"{slug} --set {required[0]}=VALUE runs it; fepg.harness.sweep runs a grid)"
            )
        else:
            try:
                entry.make(task, theta0, dict(settings), 0)  # it checks its settings
            except ImportError as exc:
                problem = f"is not available: {exc}"
            except (UsageError, TypeError, ValueError) as exc:
                problem = f"cannot be made with its own defaults: {exc}"
        if not problem:
            chosen[slug] = settings
        elif requested:
            raise UsageError(f"--methods: {slug!r} {problem}")
    if not chosen:
        raise UsageError(
            f"compare: no method for a user task runs on {spec} with its own defaults (it "
            f"answers {answered}); give --methods, or sweep settings with fepg.harness.sweep"
        )
    return chosen


def _user_method(slug: str, task: Any, settings: dict, theta0: np.ndarray, seed: Any = None) -> Any:
    """A sweep's method factory: the user-task method ``slug`` with ``settings`` (its own
    defaults; ``task`` for what they read of it, e.g. PI2's ``n_steps``)."""
    from ._user_methods import USER_METHODS

    return USER_METHODS[slug].make(task, theta0, dict(settings), seed)


def _user_compare(
    args: argparse.Namespace, factory: Any, task: Any, theta0: np.ndarray, chosen: dict,
    budget: int,
) -> int:  # fmt: skip
    """Sweep the methods on the user's task and write the table and curves (lock held)."""
    from fepg.harness import THRESHOLD, make_executor, setting_label, sweep

    from ._user_methods import USER_METHODS
    from ._user_task import factory_name

    labels = {slug: USER_METHODS[slug].label for slug in chosen}
    slugs = ", ".join(chosen)
    print(
        f"fepg compare {args.task}: {slugs} on seeds 0..{args.seeds - 1}, budget {budget} "
        "rollouts; settings: each method's own defaults (as fepg run on a user task), not "
        "tuned",
        flush=True,
    )
    methods = {slug: functools.partial(_user_method, slug, task, s) for slug, s in chosen.items()}
    executor, release = make_executor(args.workers, args.scheduler)
    tic = time.perf_counter()
    try:
        result = sweep(factory, methods, seeds=range(args.seeds), max_rollouts=budget,
                       theta0=theta0, threshold=THRESHOLD, executor=executor)  # fmt: skip
    finally:
        release()
    seconds = time.perf_counter() - tic
    what = {"noiseless_metric": "its noiseless metric (task.noiseless_metric)",
            "noiseless_cost": "its noiseless cost (task.noiseless_cost)",
            "mean_cost": "the mean cost of each update's rollouts (no task.noiseless_cost)",
            }[result.metric]  # fmt: skip
    rows = result.table(labels)
    summary = result.summary()
    coverage = summary[0]["coverage"]
    md = [
        f"# fepg compare {args.task} ({args.seeds} seeds, budget {budget} rollouts; each "
        "method's own defaults, not tuned)",
        "",
        f"Task: {type(task).__name__} from {factory_name(args.task)}; metric: {what}. "
        f"Intervals: the order-statistic interval of the median over seeds (coverage "
        f"{coverage:.1%}); rollouts to {THRESHOLD:g} × the metric at θ₀, ≥ the budget when "
        "never reached.",
        "",
        *rows,
        "",
        "Settings:",
        "",
        *(f"- {labels[slug]} ({slug}): {setting_label(s)}" for slug, s in chosen.items()),
        "",
    ]
    with atomic_file(args.out / "table.md") as fh:
        fh.write(("\n".join(md) + "\n").encode("utf-8"))
    columns = {"method": [labels[r["method"]] for r in summary],
               "method_slug": [r["method"] for r in summary]}  # fmt: skip
    columns.update({k: [r[k] for r in summary] for k in summary[0] if k != "method"})
    write_csv(args.out / "table.csv", columns)
    import matplotlib

    matplotlib.use("Agg")  # headless: fepg.harness never shows a figure
    save_figure(result.plot(relative=True, labels=labels), args.out / "curves.png", dpi=120)
    print("\n".join(md[2:]))
    print(
        f"{len(result.records)} runs in {seconds:.1f} s; wrote {args.out}/: table.md, "
        "table.csv, curves.png"
    )
    return 0
