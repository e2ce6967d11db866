"""Ranking harness of the policy-search family: every method, every task.

Every method runs through the one ask/tell loop, ``fepg.train.optimize`` (the free energy and
the likelihood ratio as ``GradientDescent``), except the online PGSD and true-gradient loops
on the arm (``fepg.train.run_online``), which report the same ``LearningResult``. Each is
ranked by how much experience it needs until its noiseless task metric m is close to what
is attainable, and by the gap left at the end:

- via point (``via_point_task()``, 1 s, θ₀ = 0): the via error |y(t*) − p*|; unit: rollouts;
- rhythmic (``rhythmic_task()``, 2 periods, θ₀ = 0): rms error over the last period; rollouts;
- arm (``arm_tracking("pd")`` as episodes, ``episodic_tracking``: one lap = 500 steps from
  the reference's start, θ₀ = the PD controller): the mean tracking cost per step of the
  noiseless lap; unit: system time steps (an episode is 500), since PGSD learns online.

Targets. The via-point and rhythmic tasks have an exact optimum (``task.optimum()``: their
noiseless cost is quadratic in θ), θ* and its metric m*, computed once per task
(``fepg.harness.optimum_metric``); m* is 1.8e-6 of m(θ₀) on the via point and 1.006e-2 on
the rhythmic task, where "1% of m(θ₀)" is therefore unattainable. On them a run is within
τ of the attainable improvement when m(θ) − m* ≤ τ (m(θ₀) − m*), τ = 1% ("to 1%") or 10%
("to 10%"); the arm has no known optimum and keeps the relative target m ≤ τ m(θ₀)
(labelled "relative" in the tables). Each is reported FIRST REACHED (the first update at the
target) and REACHED AND KEPT (the first update from which every later one is at the target,
to the end of the budget); the final gap is (m_final − m*) / (m(θ₀) − m*) (on the arm
m_final / m(θ₀)). A seed that never gets there counts as the budget (a censored value,
printed "≥"). The ranking's measure is the experience to 1%, reached and kept.

Ties. For each task and regime the best method is the one with the lowest median (ties:
the lowest median final gap); every other is compared with it across the evaluation seeds
(the same seeds for every method) by a two-sided sign test on the per-seed differences of
the experience to 1%, reached and kept (censored values at the budget, zero differences
dropped, exact binomial p, ``fepg.harness.paired_test``): "tied with the best" where
p ≥ 0.05, "worse" otherwise. The sign test needs only each difference's sign, which a
censored value still gives; a signed-rank test would use sizes that censoring distorts.
With n = 10 seeds it cannot call a method worse on fewer than 6 nonzero differences.

Two regimes, reported separately:
(a) every method learns from its own noisy rollouts only — no noise-free evaluation of the
    cost is used for learning. The gradient methods (free energy ``FreeEnergy(rho=1,
    rho_scale="range")``, likelihood ratio ``LikelihoodRatio()``) see K noisy rollouts of
    the task's action-space exploration at θ per update and step with ``FixedStep(α,
    decay=0.1)`` (not normalised); the parameter-space methods see one rollout per sampled θ_i
    (``task.costs``: on the primitive tasks the primitive is rolled out without its own noise,
    the sampling is the exploration; on the arm with the system's torque noise); PI2 (via
    point and rhythmic) samples per-step parameters and sees each step's cost
    (``task.step_rollouts``); PGSD and the true gradient learn online along one noisy
    trajectory, from the model's sign matrix S (PGSD) or its exact Jacobians (true
    gradient): model knowledge the others do not have.
(b) the gradient methods step with the line search (``LineSearch``), whose noiseless
    evaluations of the cost are each counted as a rollout. The other methods use none, so
    their regime-(b) figures are those of (a), and they are in the field the regime-(b)
    methods are compared with.
The learning curves' noiseless metric is monitoring: computed afterwards from the θ of
every update, not counted, not used.

Tuning, the same effort for every method: 12 configurations per method and task. An
episodic method: 3 values of its own setting × the batch size K ∈ {3, 5, 10, 20} (rollouts
per update, ``n_rollouts``); its other option, if it has one, is held at the value the
previous full tuning (6 settings at K = 10) chose, ``fepg.harness.CHOSEN``. The online
methods: 12 step sizes on a factor-√2 grid. Every configuration runs on the tuning seeds
1001..1003; the chosen one has the lowest median to 1%, reached and kept, ties broken by the
lowest median final gap; the whole tuning table is printed. Evaluation: the chosen
configuration on seeds 0..9. Reference defaults otherwise: PI^BB dmpbbo's (eliteness 10,
covariance decay 0.8), CMA-ES ``cma``'s, CEM 20%/50% elites, PoWER and PI2 their defaults.
Intervals: the 95% order-statistic interval of the median, [x_(l), x_(n+1−l)] with the
largest l such that P(Bin(n, ½) < l) ≤ 0.025 (n = 10: [x_(2), x_(9)], coverage 97.9%; n < 6:
min–max).

Jobs: every run is one job (method, task, seed, setting, budget) that builds its task and
seeds itself, so a serial run and one on any ``concurrent.futures.Executor`` (``--jobs N``: a
process pool; ``--scheduler ADDRESS``: a Dask cluster, ``Client(ADDRESS).get_executor()``)
give identical results, wall times apart. On a Dask cluster the workers need fepg (and cma)
installed, not this script: the registry, the jobs, the statistics and the plots are
``fepg.harness`` (shared with ``fepg compare``); this script tunes, evaluates and reports.

Not here: PI2 on the arm (``episodic_tracking`` answers no per-step costs), the car.

Run:  python benchmarks/bench_family.py --jobs 2 --plot benchmarks/results   (full)
      python benchmarks/bench_family.py --scheduler tcp://10.0.0.5:8786   (a Dask cluster)
      python benchmarks/bench_family.py --quick       (smoke run, no file)
      python benchmarks/bench_family.py --tasks via-point   (one task)
"""

from __future__ import annotations

import argparse
import datetime
import os
import pathlib
import platform
import sys
import time

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from _common import source_fingerprint  # noqa: E402

# the harness itself lives in the package (fepg.harness), shared with `fepg compare`
from fepg.harness import (  # noqa: E402, F401
    BATCH_SIZES,
    BUDGETS,
    CHOSEN,
    DECAY,
    EPISODE,
    EVAL_SEEDS,
    HAVE_CMA,
    LOOSE,
    METHODS,
    N_CONFIGS,
    ONLINE_EVERY,
    ONLINE_STEPS,
    QUICK_BUDGETS,
    QUICK_ONLINE_STEPS,
    TARGET,
    TASKS,
    THRESHOLD,
    TUNING_SEEDS,
    UNIT,
    K,
    Method,
    evaluate,
    fmt_rollouts,
    fmt_used,
    grid,
    make_executor,
    make_task,
    median_interval,
    optimum_metric,
    paired_test,
    plot,
    records,
    run_job,
    run_jobs,
    setting_label,
    table,
    targets,
    theta0,
    to_target,
    to_threshold,
    tune,
)

DEFAULT_OUT = pathlib.Path(__file__).parent / "results" / "bench_family.txt"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--quick", action="store_true",
                        help="2 seeds, 1 tuning seed, 2 configurations, small budgets")  # fmt: skip
    parser.add_argument("--jobs", type=int, default=1, help="processes (1: serial)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="run the jobs on a Dask cluster (e.g. tcp://10.0.0.5:8786) "
                        "instead of --jobs processes")  # fmt: skip
    parser.add_argument("--tasks", default=",".join(TASKS),
                        help=f"comma-separated subset of {', '.join(TASKS)}")  # fmt: skip
    parser.add_argument("--plot", metavar="DIR", help="write family_<task>.png there")
    parser.add_argument("--out", metavar="FILE",
                        help=f"also write the report here (default {DEFAULT_OUT.name} "
                        "in results/ for a full run, none with --quick)")  # fmt: skip
    args = parser.parse_args(argv)
    tasks = tuple(t.strip() for t in args.tasks.split(",") if t.strip())
    unknown = [t for t in tasks if t not in TASKS]
    if unknown:
        parser.error(f"unknown task(s) {unknown}; expected a subset of {', '.join(TASKS)}")
    quick = args.quick
    budgets = QUICK_BUDGETS if quick else BUDGETS
    tuning_seeds = TUNING_SEEDS[:1] if quick else TUNING_SEEDS
    eval_seeds = EVAL_SEEDS[:2] if quick else EVAL_SEEDS
    out = args.out or (None if quick or tasks != TASKS else DEFAULT_OUT)
    keys = [(m, t) for t in tasks for m, spec in METHODS.items() if spec.applies(t)]
    if quick:  # the first own value at K = 5 and 10 (online: the first 2 step sizes)
        for m, t in keys:
            configs = METHODS[m].grids[t]
            METHODS[m].grids[t] = [s for s in configs if s.get("n_rollouts") in (None, 5, 10)][:2]
    report: list[str] = []

    def say(line=""):
        print(line, flush=True)
        report.append(line)

    if args.scheduler and args.jobs > 1:
        parser.error("give --jobs or --scheduler, not both")
    tic = time.perf_counter()
    executor, release = make_executor(args.jobs, args.scheduler)
    try:
        chosen, tuning_lines = tune(keys, tuning_seeds, budgets, executor)
        tuned = time.perf_counter() - tic
        runs = evaluate(chosen, eval_seeds, budgets, executor)
    finally:
        release()
    total = time.perf_counter() - tic
    rows_a, summary_a, coverage = table(runs, chosen, budgets, "a")
    rows_b, summary_b, _ = table(runs, chosen, budgets, "b")

    where = f"--scheduler {args.scheduler}" if args.scheduler else f"--jobs {args.jobs}"
    say(f"# bench_family{' --quick' if quick else ''}: K (rollouts per update) tuned over "
        f"{', '.join(map(str, BATCH_SIZES))}")  # fmt: skip
    say()
    say(f"date {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}; "
        f"python {platform.python_version()}, numpy {np.__version__}; "
        f"os.cpu_count() = {os.cpu_count()}, {where}; "
        f"fepg source {source_fingerprint()}")  # fmt: skip
    say()
    online = QUICK_ONLINE_STEPS if quick else ONLINE_STEPS
    say(f"Budgets: {', '.join(f'{t} {budgets[t]:g} {UNIT[t]}' for t in tasks)}"
        f"{f' (online loops: {online} steps)' if 'arm' in tasks else ''}; "
        "a seed that never reaches a target counts as the budget, printed ≥.")  # fmt: skip
    say()
    say("Targets: to 1% (10%) = m − m* ≤ 0.01 (0.1) × (m(θ₀) − m*), m* the noiseless metric "
        "at the task's exact optimum θ* (\"gap to m*\"); on a task with no known optimum "
        "m ≤ 0.01 (0.1) × m(θ₀) (\"relative\"). First reached: the first update at the "
        "target; reached and kept: the first update from which every later one is, to the "
        "end of the budget. Final gap to J*: (m_final − m*) / (m(θ₀) − m*), the metric's "
        "gap at the end (θ* minimises the cost J, so it may be negative); relative: "
        "m_final / m(θ₀).")  # fmt: skip
    for t in tasks:
        m_star = optimum_metric(t)
        if m_star is not None:
            m0 = make_task(t).noiseless_metric(theta0(make_task(t)))
            say(f"- {t}: m* = {m_star:.4g} = {m_star / m0:.3g} × m(θ₀) (task.optimum())")
        else:
            say(f"- {t}: no known optimum: relative target")
    say()
    say("vs the best: the method with the lowest median to 1%, reached and kept (ties: "
        "lowest median final gap), among the regime's methods (regime (b): with those of "
        "(a)); every other compared with it by a two-sided sign test across the evaluation "
        "seeds on the per-seed rollouts to 1%, reached and kept (censored at the budget; "
        "zero differences dropped, n = those left; exact binomial p): tied where "
        "p ≥ 0.05.")  # fmt: skip
    if not HAVE_CMA:
        say("CMA-ES skipped: `cma` is not importable (pip install cma).")
    say()
    say("What each method used: " + "; ".join(
        f"{m}: {spec.uses}" for m, spec in METHODS.items() if any(k[0] == m for k in keys)
    ) + ".")  # fmt: skip
    say()
    say(f"## Tuning on seeds {', '.join(map(str, tuning_seeds))}: every configuration's "
        "medians over them")  # fmt: skip
    say()
    for line in tuning_lines:
        say(line)
    say()
    say("## Chosen settings (to replace fepg.harness.CHOSEN after a full run)")
    say()
    for (m, t), setting in chosen.items():
        say(f"- {t} / {m}: {setting!r}")
    say()
    say(f"## Regime (a): own noisy rollouts only. Evaluation on seeds {eval_seeds[0]}.."
        f"{eval_seeds[-1]} (n = {len(eval_seeds)}; order-statistic interval of the median, "
        f"coverage {coverage:.1%})")  # fmt: skip
    say()
    for row in rows_a:
        say(row)
    say()
    say("## Regime (b): the gradient methods with the line search, every noiseless "
        "evaluation counted (the other methods use none: their figures are those of "
        "(a))")  # fmt: skip
    say()
    for row in rows_b:
        say(row)
    say()
    say("s / run: median wall time of one learning run (without the metric curve computed "
        "afterwards); per s: experience counted / that time.")  # fmt: skip
    say()
    say("## Targets")
    say()
    for line in targets(summary_a, summary_b, budgets):
        say(line)
    say()
    say(f"Wall time: {total:.0f} s in all ({tuned:.0f} s tuning), {where}.")
    if args.plot:
        for path in plot(runs, budgets, args.plot, tasks):
            say(f"plot: {path}")
    if out is not None:
        out = pathlib.Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text("\n".join(report) + "\n", encoding="utf-8")
        print(f"(written to {out})", file=sys.stderr)


if __name__ == "__main__":
    main()
