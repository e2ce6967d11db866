"""The policy-search family's ranking harness: registry, jobs, statistics and curves.

Every method of the family runs through the episodic loop, :func:`fepg.train.optimize`
(the free energy and the likelihood ratio as :class:`fepg.train.GradientDescent`), except
PGSD and the true gradient on the arm, which learn along one trajectory
(:func:`fepg.train.run_online` with :class:`fepg.train.RecedingHorizon`). Each
is ranked by how much experience it needs until the noiseless task metric m is within 1%
(10%) of the attainable improvement, m − m* ≤ τ (m(θ₀) − m*) with m* the metric at the
task's exact optimum (:func:`optimum_metric`; on the arm, which has no known optimum,
m ≤ τ m(θ₀)), first reached and reached and kept to the end of the budget
(:func:`to_target`), and by the final gap (:func:`final_gap`); with the 95%
order-statistic interval of the median over seeds (:func:`median_interval`) and a paired
sign test across the evaluation seeds of each method against the best (:func:`paired_test`).

- :data:`METHODS`: every method (:class:`Method`) with its grid of :data:`N_CONFIGS`
  settings per task (3 values of its own setting × the batch size K ∈ :data:`BATCH_SIZES`,
  or 12 step sizes online); :data:`CHOSEN` the settings tuned on seeds 1001..1003 in the
  last full run (recorded in ``benchmarks/results/bench_family.txt``).
- :func:`run_job` / :func:`run_jobs`: one job ``(method, task, seed, setting, budget)``,
  serially or on any ``concurrent.futures.Executor`` (:func:`make_executor`) with
  identical results.
- :func:`tune`, :func:`evaluate`, :func:`table` / :func:`records`, :func:`targets`,
  :func:`plot`: the report of ``benchmarks/bench_family.py`` and of ``fepg compare``.
- :func:`sweep`: any methods × their settings × seeds on any task (a user's own), on any
  executor, through the same job function as :func:`run_job`; a :class:`SweepResult` of
  records (CSV), learning curves with bands, a plot and a summary table.

This layer imports :mod:`fepg.train`, :mod:`fepg.tasks` and the layers below; only the
command line imports it.
"""

from ._jobs import make_executor, run_job, run_jobs
from ._plot import Curve, plot
from ._registry import (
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
    TASK_LABELS,
    TASKS,
    THRESHOLD,
    TUNING_SEEDS,
    UNIT,
    K,
    Method,
    grid,
    make_task,
    optimum_metric,
    setting_label,
    theta0,
)
from ._stats import (
    evaluate,
    final_gap,
    fmt_rollouts,
    fmt_used,
    median_interval,
    paired_test,
    records,
    table,
    targets,
    to_target,
    to_threshold,
    tune,
)
from ._sweep import sweep, why_not
from ._sweep_result import SweepResult

__all__ = [
    "BATCH_SIZES",
    "BUDGETS",
    "CHOSEN",
    "DECAY",
    "EPISODE",
    "EVAL_SEEDS",
    "HAVE_CMA",
    "LOOSE",
    "METHODS",
    "N_CONFIGS",
    "ONLINE_EVERY",
    "ONLINE_STEPS",
    "QUICK_BUDGETS",
    "QUICK_ONLINE_STEPS",
    "TARGET",
    "TASKS",
    "TASK_LABELS",
    "THRESHOLD",
    "TUNING_SEEDS",
    "UNIT",
    "Curve",
    "K",
    "Method",
    "SweepResult",
    "evaluate",
    "final_gap",
    "fmt_rollouts",
    "fmt_used",
    "grid",
    "make_executor",
    "make_task",
    "median_interval",
    "optimum_metric",
    "paired_test",
    "plot",
    "records",
    "run_job",
    "run_jobs",
    "setting_label",
    "sweep",
    "table",
    "targets",
    "theta0",
    "to_target",
    "to_threshold",
    "tune",
    "why_not",
]
