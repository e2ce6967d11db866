"""Ranking harness of the policy-search family on the primitive tasks (issue 11, part 3).

A first version. Every method gets K = 10 rollouts per update and is ranked by how many
rollouts it needs until the noiseless task metric (``task.noiseless_metric``: the via
error |y(t*) − p*|, the rhythmic task's rms error over the last period) is 1% of its
value at θ₀ = 0 ("rollouts to 99%"), and by the noiseless metric at the end of the budget.

Regime (a) only: every method learns from its own rollouts and nothing else — no line
search, no noise-free evaluation used for learning. The gradient methods (free energy,
likelihood ratio) see K noisy rollouts of the primitive's exploration noise at θ per update
(``train`` with ``FixedStep``); the parameter-space methods (PI^BB, CEM, CMA-ES, REPS,
PoWER) see one rollout per sampled θ_i (``optimize``; ``PrimitiveTask.costs`` rolls each
sampled θ_i out without the primitive's noise: the exploration is the sampling). The
noiseless metric of the learning curve is a monitoring rollout after each update: not
counted and not used. Regime (b) (line search, its noiseless rollouts counted) is not in
this version; neither is the arm (nor the car, nor PI2).

Methods (a registry in this script, not in the library): name -> runner
``run(task, seed, max_rollouts, setting) -> LearningResult``; the setting is the one value
tuned per method and task, on a stated grid (``GRIDS``):

- free energy: ``FreeEnergy(rho=1, rho_scale="range")`` (score centred), and likelihood
  ratio ``LikelihoodRatio()``, both with ``FixedStep(step_size, decay=0.1,
  normalize=True)``: the setting is the step size in parameter units;
- PI^BB (``PIBB``, dmpbbo's defaults), CEM (elite fraction 0.2 of K = 10: 2 elites), CMA-ES
  (``CMAES``, λ = 10; only if ``cma`` is importable), episodic REPS (``EpisodicREPS``, ε =
  0.5), PoWER (``PoWER``, its defaults): the setting is the initial std σ₀ in parameter
  units (θ* has norm ≈ 430 on the via-point task, ≈ 500 on the rhythmic task).

Tuning: every grid value is run on the tuning seeds 1001..1003 (1001 with --quick); the
chosen value has the lowest median rollouts to 99% over them, ties broken by the lowest
median final metric. Evaluation: the chosen value on seeds 0..9 (0..1 with --quick). A
seed that never reaches 99% counts as the budget (a censored value, printed "≥").
Intervals: the 95% order-statistic (distribution-free) interval of the median,
[x_(l), x_(n+1−l)] with the largest l such that P(Bin(n, ½) < l) ≤ 0.025 (for n = 10:
[x_(2), x_(9)], coverage 97.9%; for n < 6 no such l exists and min–max is printed).

Jobs: every run is one job (method, task, seed, setting), which builds its task and
seeds itself, so a serial run and a parallel one (``--jobs N``, a ProcessPoolExecutor)
give identical results, wall times apart.

Run:  python benchmarks/bench_family.py                 (full: results/bench_family.txt)
      python benchmarks/bench_family.py --quick         (smoke run, < 1 min, no file)
      python benchmarks/bench_family.py --jobs 2 --plot benchmarks/results
"""

from __future__ import annotations

import argparse
import datetime
import os
import pathlib
import platform
import sys
import time
from concurrent.futures import Executor, ProcessPoolExecutor

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from _common import source_fingerprint  # noqa: E402
from scipy import stats  # noqa: E402

from fepg.gradients import FreeEnergy, LikelihoodRatio  # noqa: E402
from fepg.tasks import rhythmic_task, via_point_task  # noqa: E402
from fepg.train import (  # noqa: E402
    CEM,
    CMAES,
    PIBB,
    EpisodicREPS,
    FixedStep,
    LearningResult,
    PoWER,
    optimize,
    train,
)

K = 10  # rollouts per update, every method
DECAY = 0.1  # FixedStep decay of the gradient methods: α_i = α / (1 + 0.1 i)
THRESHOLD = 0.01  # "to 99%": the noiseless metric at most 1% of its value at θ₀ = 0
TUNING_SEEDS = (1001, 1002, 1003)
EVAL_SEEDS = tuple(range(10))
BUDGETS = {"via point": 1000, "rhythmic": 2000}
QUICK_BUDGETS = {"via point": 300, "rhythmic": 300}
TASKS = {"via point": via_point_task, "rhythmic": rhythmic_task}
DEFAULT_OUT = pathlib.Path(__file__).parent / "results" / "bench_family.txt"
# context, not pass/fail: a reference implementation of regime (a), K = 10, on a 0.5 s
# version of the via-point task (ours is 1 s): median rollouts to 99%
REFERENCE = {"free energy": 40, "PI^BB": 50, "CMA-ES": 60}

try:
    import cma  # noqa: F401

    HAVE_CMA = True
except ImportError:
    HAVE_CMA = False


# -- the method registry ----------------------------------------------------------------------
def _gradient(estimator):
    def run(task, seed, max_rollouts, setting) -> LearningResult:
        step = FixedStep(step_size=setting, decay=DECAY, normalize=True)
        theta0 = np.zeros(task.n_params)
        return train(
            estimator, task, theta0, max_rollouts=max_rollouts, step=step, seed=seed, monitor=True
        )

    return run


def _ask_tell(make):
    def run(task, seed, max_rollouts, setting) -> LearningResult:
        # the method's own sampling seed and the task's (unused, deterministic) noise seed
        method = make(np.zeros(task.n_params), setting, seed)
        return optimize(method, task, max_rollouts=max_rollouts, seed=seed)

    return run


METHODS = {
    "free energy": _gradient(FreeEnergy(rho=1.0, rho_scale="range")),
    "likelihood ratio": _gradient(LikelihoodRatio()),
    "PI^BB": _ask_tell(lambda th, s, seed: PIBB(th, s, n_rollouts=K, seed=seed)),
    "CEM": _ask_tell(lambda th, s, seed: CEM(th, s, n_rollouts=K, seed=seed)),
    "CMA-ES": _ask_tell(lambda th, s, seed: CMAES(th, s, n_rollouts=K, seed=seed)),
    "REPS": _ask_tell(lambda th, s, seed: EpisodicREPS(th, s, n_rollouts=K, seed=seed)),
    "PoWER": _ask_tell(lambda th, s, seed: PoWER(th, s, n_rollouts=K, seed=seed)),
}
if not HAVE_CMA:
    del METHODS["CMA-ES"]
SETTING_NAME = {"free energy": "step size", "likelihood ratio": "step size"}

# the tuned setting: step size (gradient methods) or σ₀ (the others), in parameter units
_STEPS = {"via point": (30.0, 100.0, 300.0), "rhythmic": (10.0, 30.0, 100.0)}
_STDS = {"via point": (100.0, 300.0, 1000.0), "rhythmic": (10.0, 30.0, 100.0)}
GRIDS = {(m, t): (_STEPS if m in SETTING_NAME else _STDS)[t] for m in METHODS for t in TASKS}
QUICK_GRIDS = {key: grid[1:] for key, grid in GRIDS.items()}


# -- jobs -------------------------------------------------------------------------------------
def run_job(job):
    """One run (method, task, seed, setting) -> (rollouts (U+1,), metrics (U+1,), seconds)."""
    method, task_name, seed, setting, budget = job
    task = TASKS[task_name](n_rollouts=K)
    tic = time.perf_counter()
    result = METHODS[method](task, seed, budget, setting)
    seconds = time.perf_counter() - tic
    # the monitoring metric of the mean after each update (not counted, not used)
    metrics = np.array([task.noiseless_metric(theta) for theta in result.thetas])
    rollouts = np.concatenate([[0.0], result.history["rollouts"]])
    return rollouts, metrics, seconds


def run_jobs(jobs, executor: Executor | None = None, fn=run_job):
    """``fn`` mapped over the jobs in order: serially, or with a concurrent.futures executor."""
    jobs = list(jobs)
    if executor is None:
        return [fn(job) for job in jobs]
    return list(executor.map(fn, jobs, chunksize=1))


# -- statistics -------------------------------------------------------------------------------
def to_99(rollouts, metrics, budget):
    """Rollouts until metric <= 1% of metric at θ₀ (and whether reached; else the budget)."""
    hit = np.flatnonzero(metrics <= THRESHOLD * metrics[0])
    return (float(rollouts[hit[0]]), True) if hit.size else (float(budget), False)


def median_interval(x):
    """Median and the 95% order-statistic interval (min-max when n < 6), and its coverage."""
    x = np.sort(np.asarray(x, dtype=float))
    n = x.size
    ell = 0
    while stats.binom.cdf(ell, n, 0.5) <= 0.025:  # P(B <= ell) = P(B < ell + 1)
        ell += 1
    ell = max(ell, 1)
    coverage = 1 - 2 * stats.binom.cdf(ell - 1, n, 0.5)
    return float(np.median(x)), float(x[ell - 1]), float(x[n - ell]), float(coverage)


def fmt_rollouts(value, budget):
    return f"≥{value:.0f}" if value >= budget else f"{value:.0f}"


# -- the harness ------------------------------------------------------------------------------
def tune(grids, seeds, budgets, executor):
    jobs = [(m, t, seed, s, budgets[t]) for (m, t), grid in grids.items() for s in grid
            for seed in seeds]  # fmt: skip
    out = run_jobs(jobs, executor)
    scores: dict = {}
    for (m, t, _, s, budget), (rollouts, metrics, _) in zip(jobs, out, strict=True):
        hit = to_99(rollouts, metrics, budget)[0]
        scores.setdefault((m, t, s), []).append((hit, metrics[-1] / metrics[0]))
    chosen, lines = {}, []
    for (m, t), grid in grids.items():
        key = {s: (np.median([a for a, _ in scores[m, t, s]]),
                   np.median([b for _, b in scores[m, t, s]])) for s in grid}  # fmt: skip
        chosen[m, t] = min(grid, key=lambda s, key=key: key[s])
        cells = ", ".join(
            f"{s:g}: {fmt_rollouts(key[s][0], budgets[t])} / {key[s][1]:.1e}" for s in grid
        )
        lines.append(f"| {t} | {m} | {cells} | **{chosen[m, t]:g}** |")
    return chosen, lines


def evaluate(chosen, seeds, budgets, executor):
    jobs = [(m, t, seed, s, budgets[t]) for (m, t), s in chosen.items() for seed in seeds]
    out = run_jobs(jobs, executor)
    runs: dict = {}
    for (m, t, *_), r in zip(jobs, out, strict=True):
        runs.setdefault((m, t), []).append(r)
    return runs


def table(runs, chosen, budgets):
    rows = [
        "| task | method | setting | rollouts to 99%: median [CI] | not reached "
        "| final metric / initial: median [CI] | s / run | rollouts / s |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    summary = {}
    for (m, t), rs in runs.items():
        budget = budgets[t]
        hits = [to_99(r, x, budget) for r, x, _ in rs]
        med, lo, hi, cov = median_interval([h for h, _ in hits])
        missed = sum(not ok for _, ok in hits)
        fm, flo, fhi, _ = median_interval([x[-1] / x[0] for _, x, _ in rs])
        secs = np.median([s for *_, s in rs])
        speed = np.median([r[-1] / s for r, _, s in rs])
        summary[m, t] = med
        label = SETTING_NAME.get(m, "σ₀")
        rows.append(
            f"| {t} | {m} | {label} {chosen[m, t]:g} | {fmt_rollouts(med, budget)} "
            f"[{fmt_rollouts(lo, budget)}, {fmt_rollouts(hi, budget)}] | {missed}/{len(rs)} "
            f"| {fm:.1e} [{flo:.1e}, {fhi:.1e}] | {secs:.2f} | {speed:.0f} |"
        )
    return rows, summary, cov


def targets(summary, budgets):
    lines = []
    t = "via point"
    fe = summary.get(("free energy", t))
    for other in ("PI^BB", "CMA-ES"):
        if (other, t) not in summary:
            lines.append(f"- free energy ≤ {other} (via point, median rollouts to 99%): "
                         f"not measured ({other} unavailable)")  # fmt: skip
            continue
        o = summary[other, t]
        verdict = "MET" if fe <= o else "MISSED"
        lines.append(
            f"- free energy ≤ {other} (via point, median rollouts to 99%): **{verdict}** "
            f"(free energy {fmt_rollouts(fe, budgets[t])}, {other} "
            f"{fmt_rollouts(o, budgets[t])})"
        )
    ref = ", ".join(
        f"{m} {fmt_rollouts(summary[m, t], budgets[t])} (reference ≈ {v})"
        for m, v in REFERENCE.items() if (m, t) in summary
    )  # fmt: skip
    lines.append(
        f"- context, not pass/fail: here (1 s task) {ref}; the reference implementation's "
        "figures are on a 0.5 s version of the via-point task"
    )
    return lines


def plot(runs, budgets, folder):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = pathlib.Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for t in TASKS:
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for m in METHODS:
            if (m, t) not in runs:
                continue
            rs = runs[m, t]
            n = min(len(x) for _, x, _ in rs)
            ratio = np.array([x[:n] / x[0] for _, x, _ in rs])
            r = rs[0][0][:n]
            q25, q50, q75 = np.percentile(ratio, [25, 50, 75], axis=0)
            (line,) = ax.plot(r, q50, label=m)
            ax.fill_between(r, q25, q75, color=line.get_color(), alpha=0.2, lw=0)
        ax.axhline(THRESHOLD, color="k", ls=":", lw=1)
        ax.set_yscale("log")
        ax.set_xlim(0, budgets[t])
        ax.set_xlabel("rollouts (K = 10 per update)")
        ax.set_ylabel("noiseless metric / metric at θ₀")
        ax.set_title(f"{t}: median and 25–75% band over {len(rs)} seeds, regime (a)")
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = folder / f"family_{t.replace(' ', '_')}.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        paths.append(path)
    return paths


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--quick", action="store_true",
                        help="2 seeds, 1 tuning seed, 2-point grids, 300 rollouts")  # fmt: skip
    parser.add_argument("--jobs", type=int, default=1, help="processes (1: serial)")
    parser.add_argument("--plot", metavar="DIR", help="write family_<task>.png there")
    parser.add_argument("--out", metavar="FILE",
                        help=f"also write the report here (default {DEFAULT_OUT.name} "
                        "in results/ for a full run, none with --quick)")  # fmt: skip
    args = parser.parse_args(argv)
    quick = args.quick
    budgets = QUICK_BUDGETS if quick else BUDGETS
    grids = QUICK_GRIDS if quick else GRIDS
    tuning_seeds = TUNING_SEEDS[:1] if quick else TUNING_SEEDS
    eval_seeds = EVAL_SEEDS[:2] if quick else EVAL_SEEDS
    out = args.out or (None if quick else DEFAULT_OUT)
    report: list[str] = []

    def say(line=""):
        print(line, flush=True)
        report.append(line)

    tic = time.perf_counter()
    executor = ProcessPoolExecutor(args.jobs) if args.jobs > 1 else None
    try:
        chosen, tuning_lines = tune(grids, tuning_seeds, budgets, executor)
        tuned = time.perf_counter() - tic
        runs = evaluate(chosen, eval_seeds, budgets, executor)
    finally:
        if executor is not None:
            executor.shutdown()
    total = time.perf_counter() - tic
    rows, summary, coverage = table(runs, chosen, budgets)

    say(f"# bench_family{' --quick' if quick else ''}: regime (a), K = {K} rollouts per update")
    say()
    say(f"date {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}; "
        f"python {platform.python_version()}, numpy {np.__version__}; "
        f"os.cpu_count() = {os.cpu_count()}, --jobs {args.jobs}; "
        f"fepg source {source_fingerprint()}")  # fmt: skip
    say()
    say("Regime (a): each method learns from its own rollouts only (no line search, no "
        "noise-free evaluation used for learning); the noiseless metric of the learning "
        "curve is monitoring, not counted and not used. Regime (b) (line search, counted) "
        "is not in this version; nor are the arm, the car and PI2.")  # fmt: skip
    say(f"Budgets: {', '.join(f'{t} {b} rollouts' for t, b in budgets.items())}; θ₀ = 0; "
        f"to 99% = noiseless metric ≤ {THRESHOLD:g} × its value at θ₀ (a seed that never "
        "reaches it counts as the budget, printed ≥).")  # fmt: skip
    if not HAVE_CMA:
        say("CMA-ES skipped: `cma` is not importable.")
    say()
    say(f"## Tuning on seeds {', '.join(map(str, tuning_seeds))}: median rollouts to 99% / "
        "median final metric ratio per grid value")  # fmt: skip
    say()
    say("| task | method | grid value: to 99% / final metric | chosen |")
    say("|---|---|---|---:|")
    for line in tuning_lines:
        say(line)
    say()
    say(f"## Evaluation on seeds {eval_seeds[0]}..{eval_seeds[-1]} (n = {len(eval_seeds)}; "
        f"order-statistic interval of the median, coverage {coverage:.1%})")  # fmt: skip
    say()
    for row in rows:
        say(row)
    say()
    say("s / run: median wall time of one run (the learning, with train's or optimize's "
        "monitoring noiseless cost; without the metric curve computed afterwards); "
        "rollouts / s: rollouts counted / that time.")  # fmt: skip
    say()
    say("## Targets")
    say()
    for line in targets(summary, budgets):
        say(line)
    say()
    say(f"Wall time: {total:.0f} s in all ({tuned:.0f} s tuning), --jobs {args.jobs}.")
    if args.plot:
        for path in plot(runs, budgets, args.plot):
            say(f"plot: {path}")
    if out is not None:
        out = pathlib.Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text("\n".join(report) + "\n", encoding="utf-8")
        print(f"(written to {out})", file=sys.stderr)


if __name__ == "__main__":
    main()
