"""``fepg compare TASK --methods A,B --seeds N``: the family harness on one task.

Each method runs with the setting the harness tuned (``fepg.harness.CHOSEN``, recorded in
``benchmarks/results/bench_family.txt``), not re-tuned, on seeds 0..N−1; the table (the
harness's, Markdown and CSV) and the learning curves with their 25–75% bands are written,
each atomically (:func:`fepg.sde.files.atomic_file`), with the folder's lock held (a second
run on it is refused; the temporaries of a run killed with -9 are removed first).
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

from fepg.sde.files import atomic_file

from ._common import UsageError, folder_lock, remove_temporaries, write_csv
from ._tasks import COMPARE_TASKS, compare_methods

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
        "benchmarks/results/bench_family.txt (chosen column), not re-tuned",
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
