"""The policy-search family's ranking harness: registry, jobs, statistics and curves.

Every method of the family runs through the episodic loop, :func:`fepg.train.optimize`
(the free energy and the likelihood ratio as :class:`fepg.train.GradientDescent`), except
PGSD and the true gradient on the arm, which learn along one trajectory
(:func:`fepg.train.run_online` with :class:`fepg.train.RecedingHorizon`). Each
is ranked by how much experience it needs until the noiseless task metric is 1% of its
value at θ₀ (:func:`to_threshold`), with the 95% order-statistic interval of the median
over seeds (:func:`median_interval`).

- :data:`METHODS`: every method (:class:`Method`) with its grid of 6 settings per task;
  :data:`CHOSEN` the settings tuned on seeds 1001..1003 (recorded in
  ``benchmarks/results/bench_family.txt``).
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
    BUDGETS,
    CHOSEN,
    DECAY,
    EPISODE,
    EVAL_SEEDS,
    HAVE_CMA,
    LOOSE,
    METHODS,
    ONLINE_EVERY,
    ONLINE_STEPS,
    QUICK_BUDGETS,
    QUICK_ONLINE_STEPS,
    REFERENCE,
    TASK_LABELS,
    TASKS,
    THRESHOLD,
    TUNING_SEEDS,
    UNIT,
    K,
    Method,
    grid,
    make_task,
    setting_label,
    theta0,
)
from ._stats import (
    evaluate,
    fmt_rollouts,
    fmt_used,
    median_interval,
    records,
    table,
    targets,
    to_threshold,
    tune,
)
from ._sweep import SweepResult, sweep, why_not

__all__ = [
    "BUDGETS",
    "CHOSEN",
    "DECAY",
    "EPISODE",
    "EVAL_SEEDS",
    "HAVE_CMA",
    "LOOSE",
    "METHODS",
    "ONLINE_EVERY",
    "ONLINE_STEPS",
    "QUICK_BUDGETS",
    "QUICK_ONLINE_STEPS",
    "REFERENCE",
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
    "fmt_rollouts",
    "fmt_used",
    "grid",
    "make_executor",
    "make_task",
    "median_interval",
    "plot",
    "records",
    "run_job",
    "run_jobs",
    "setting_label",
    "sweep",
    "table",
    "targets",
    "theta0",
    "to_threshold",
    "tune",
    "why_not",
]
