"""The harness's statistics: experience to a target (first reached, reached and kept), the
final gap to the optimum, medians with order-statistic intervals, the paired sign test
against the best, tuning, evaluation and the tables of the report."""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import Executor

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

from ._jobs import run_jobs
from ._registry import (
    LOOSE,
    METHODS,
    TARGET,
    TASK_LABELS,
    THRESHOLD,
    UNIT,
    optimum_metric,
    setting_label,
)

__all__ = [
    "evaluate",
    "final_gap",
    "fmt_rollouts",
    "fmt_used",
    "median_interval",
    "paired_test",
    "records",
    "table",
    "target_label",
    "targets",
    "to_target",
    "to_threshold",
    "tune",
    "verdict",
]


def to_target(
    used: ArrayLike,
    metrics: ArrayLike,
    budget: float,
    *,
    start: float | None = None,
    optimum: float = 0.0,
    fraction: float = THRESHOLD,
    kept: bool = False,
) -> tuple[float, bool]:
    """Experience until the metric is within ``fraction`` of the attainable improvement.

    The target is m − m* ≤ ``fraction`` × (m₀ − m*), m₀ the metric at θ₀ and m* the
    attainable one (``optimum``); with ``optimum = 0`` it is the relative target
    m ≤ ``fraction`` × m₀ (:func:`to_threshold`). A NaN or inf metric is not at the
    target.

    Parameters
    ----------
    used : array_like, shape (U+1,)
        Experience before the first update and after each.
    metrics : array_like, shape (U+1,)
        The noiseless metric at the same points.
    budget : float
        What a run that never gets there counts as (a censored value).
    start : float, optional
        m₀; ``metrics[0]`` when None.
    optimum : float
        m*, the metric at the task's optimum (0: the relative target).
    fraction : float
        τ, the fraction of the improvement m₀ − m* still allowed.
    kept : bool
        False: the first point at the target ("first reached"); True: the first point
        from which every later one is at the target, to the end of the run ("reached and
        kept"; a run whose last point is not at the target never got there).

    Returns
    -------
    value : float
        The experience at that point, else ``budget``.
    reached : bool
    """
    used, metrics = np.asarray(used, dtype=float), np.asarray(metrics, dtype=float)
    m0 = float(metrics[0]) if start is None else float(start)
    with np.errstate(invalid="ignore"):
        at = np.isfinite(metrics) & (metrics - optimum <= fraction * (m0 - optimum))
    if kept:
        if not at.size or not at[-1]:
            return float(budget), False
        misses = np.flatnonzero(~at)
        first = misses[-1] + 1 if misses.size else 0
        return float(used[first]), True
    hit = np.flatnonzero(at)
    return (float(used[hit[0]]), True) if hit.size else (float(budget), False)


def to_threshold(
    used: ArrayLike,
    metrics: ArrayLike,
    budget: float,
    threshold: float = THRESHOLD,
    *,
    kept: bool = False,
) -> tuple[float, bool]:
    """Experience until the metric is at most ``threshold`` × its value at θ₀.

    The relative target, :func:`to_target` with ``optimum = 0``.

    Parameters
    ----------
    used : array_like, shape (U+1,)
        Experience before the first update and after each.
    metrics : array_like, shape (U+1,)
        The noiseless metric at the same points.
    budget : float
        What a run that never gets there counts as (a censored value).
    threshold : float
        The fraction of the metric at θ₀.
    kept : bool
        False: the first update that reaches it; True: the first from which it is kept
        to the end of the run.

    Returns
    -------
    value : float
        The experience at that update, else ``budget``.
    reached : bool
    """
    return to_target(used, metrics, budget, fraction=threshold, kept=kept)


def final_gap(metrics: ArrayLike, *, start: float | None = None, optimum: float = 0.0) -> float:
    """The final gap to the optimum, (m_final − m*) / (m₀ − m*).

    Parameters
    ----------
    metrics : array_like, shape (U+1,)
        The noiseless metric before the first update and after each.
    start : float, optional
        m₀; ``metrics[0]`` when None.
    optimum : float
        m* (0: the final metric / the initial one).

    Returns
    -------
    float
        0 at the optimum, 1 where the run started; negative if the run ends with a metric
        below m* (m* is the metric at the cost's minimiser, not the metric's); inf if the
        run diverged.
    """
    metrics = np.asarray(metrics, dtype=float)
    m0 = float(metrics[0]) if start is None else float(start)
    return float((metrics[-1] - optimum) / (m0 - optimum))


def paired_test(a: ArrayLike, b: ArrayLike) -> tuple[float, int]:
    """The two-sided sign test of paired values: does ``a`` differ from ``b`` per seed?

    The differences a_i − b_i of the same seeds; zero differences are dropped (two runs
    censored at the budget are a zero: neither reached the target, their order unknown).
    The sign test uses only each difference's sign, which a censored value (the budget, a
    lower bound) still gives whenever one of the pair reached the target; a signed-rank
    test would also use the sizes, which censoring distorts and the update grid ties.

    Parameters
    ----------
    a, b : array_like, shape (n,)
        Paired values (rollouts to a target per evaluation seed, censored at the budget).

    Returns
    -------
    p : float
        The exact two-sided binomial p-value of the positive differences among the
        nonzero ones (``scipy.stats.binomtest(k, n_used, 0.5)``); 1 when none is nonzero.
    n_used : int
        The number of nonzero differences.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"a and b must be paired 1-d arrays, got shapes {a.shape} and {b.shape}")
    d = a - b
    d = d[d != 0]
    if not d.size:
        return 1.0, 0
    return float(stats.binomtest(int(np.sum(d > 0)), d.size, 0.5).pvalue), int(d.size)


def verdict(p: float, n_used: int, alpha: float = 0.05) -> str:
    """``"tied with the best (p = …, n = …)"`` when p ≥ ``alpha``, else ``"worse (p = …)"``.

    Parameters
    ----------
    p : float
        :func:`paired_test`'s p-value.
    n_used : int
        Its number of nonzero differences.
    alpha : float
        The level.

    Returns
    -------
    str
    """
    if p >= alpha:
        return f"tied with the best (p = {p:.2g}, n = {n_used})"
    return f"worse (p = {p:.2g}, n = {n_used})"


def _targets_of(task: str) -> dict:
    """The keywords of :func:`to_target` and :func:`final_gap` for a task (m* or none)."""
    m_star = optimum_metric(task)
    return {"optimum": 0.0 if m_star is None else m_star}


def target_label(task: str) -> str:
    """How a task's targets are measured, for tables.

    Parameters
    ----------
    task : str
        One of :data:`TASKS`.

    Returns
    -------
    str
    """
    if TARGET[task] == "optimum":
        return "gap to m*"
    return "relative (m/m₀: no known optimum)"


def median_interval(x: ArrayLike) -> tuple[float, float, float, float]:
    """Median and its 95% order-statistic interval (min-max when n < 6).

    Parameters
    ----------
    x : array_like, shape (n,)

    Returns
    -------
    median : float
    low, high : float
        ``[x_(l), x_(n+1−l)]`` with the largest l such that P(Bin(n, ½) < l) ≤ 0.025.
    coverage : float
        That interval's coverage.
    """
    x = np.sort(np.asarray(x, dtype=float))
    n = x.size
    ell = 0
    while stats.binom.cdf(ell, n, 0.5) <= 0.025:  # P(B <= ell) = P(B < ell + 1)
        ell += 1
    ell = max(ell, 1)
    coverage = 1 - 2 * stats.binom.cdf(ell - 1, n, 0.5)
    return float(np.median(x)), float(x[ell - 1]), float(x[n - ell]), float(coverage)


def fmt_rollouts(value: float, budget: float) -> str:
    """A count of rollouts, ``≥`` in front when it is the (censored) budget.

    Parameters
    ----------
    value : float
    budget : float

    Returns
    -------
    str
    """
    return f"≥{value:.0f}" if value >= budget else f"{value:.0f}"


def fmt_used(value: float, budget: float) -> str:
    """Experience (3 significant digits from 10⁵), ``≥`` in front when censored.

    Parameters
    ----------
    value : float
    budget : float

    Returns
    -------
    str
    """
    text = f"{value:.0f}" if value < 1e5 else f"{value:.3g}"
    return f"≥{text}" if value >= budget else text


def _scores(used: ArrayLike, metrics: ArrayLike, task: str, budget: float) -> dict:
    """One run's figures: to 1% and 10% (first reached, kept) and the final gap."""
    target = _targets_of(task)
    out = {}
    for name, fraction in (("strict", THRESHOLD), ("loose", LOOSE)):
        for how, kept in (("first", False), ("kept", True)):
            out[name, how] = to_target(used, metrics, budget, fraction=fraction, kept=kept,
                                       **target)  # fmt: skip
    out["gap"] = final_gap(metrics, **target)
    return out


def tune(
    keys: Sequence[tuple[str, str]],
    seeds: Sequence[int],
    budgets: dict,
    executor: Executor | None,
) -> tuple[dict, list[str]]:
    """The setting of each (method, task) with the lowest median to 1%, reached and kept.

    Every configuration of the method's grid (:data:`N_CONFIGS` of them, the batch size
    among the settings) runs on every tuning seed.

    Parameters
    ----------
    keys : sequence of (str, str)
        (method, task) pairs.
    seeds : sequence of int
        The tuning seeds.
    budgets : dict
        Task -> budget in its unit.
    executor : concurrent.futures.Executor or None

    Returns
    -------
    chosen : dict
        (method, task) -> setting; ties broken by the lowest median final gap.
    lines : list of str
        The tuning table (Markdown, header included): one row per configuration, its
        medians over the seeds to 1% first reached and reached and kept and of the final
        gap, the chosen one marked.
    """
    jobs = [(m, t, seed, s, budgets[t]) for m, t in keys for s in METHODS[m].grids[t]
            for seed in seeds]  # fmt: skip
    out = run_jobs(jobs, executor)
    scores: dict = {}
    for (m, t, _, s, budget), (used, metrics, _) in zip(jobs, out, strict=True):
        scores.setdefault((m, t, setting_label(s)), []).append(_scores(used, metrics, t, budget))
    chosen = {}
    lines = [
        "| task | target | method | setting | to 1%: first reached | to 1%: reached and kept "
        "| final gap | chosen |",
        "|---|---|---|---|---:|---:|---:|---|",
    ]
    for m, t in keys:
        settings = METHODS[m].grids[t]
        key = {}
        for s in settings:
            runs = scores[m, t, setting_label(s)]
            key[setting_label(s)] = (
                float(np.median([r["strict", "kept"][0] for r in runs])),
                float(np.median([r["gap"] for r in runs])),
                float(np.median([r["strict", "first"][0] for r in runs])),
            )
        best = min(settings, key=lambda s, key=key: key[setting_label(s)][:2])
        chosen[m, t] = best
        for s in settings:
            kept, gap, first = key[setting_label(s)]
            mark = "**chosen**" if s is best else ""
            lines.append(
                f"| {TASK_LABELS[t]} | {target_label(t)} | {METHODS[m].label} "
                f"| {setting_label(s)} | {fmt_used(first, budgets[t])} "
                f"| {fmt_used(kept, budgets[t])} | {gap:.1e} | {mark} |"
            )
    return chosen, lines


def evaluate(chosen: dict, seeds: Sequence[int], budgets: dict, executor: Executor | None) -> dict:
    """Every chosen setting on every seed.

    Parameters
    ----------
    chosen : dict
        (method, task) -> setting.
    seeds : sequence of int
        The evaluation seeds.
    budgets : dict
        Task -> budget in its unit.
    executor : concurrent.futures.Executor or None

    Returns
    -------
    dict
        (method, task) -> list of :func:`run_job` results, one per seed, in order.
    """
    jobs = [(m, t, seed, s, budgets[t]) for (m, t), s in chosen.items() for seed in seeds]
    out = run_jobs(jobs, executor)
    runs: dict = {}
    for (m, t, *_), r in zip(jobs, out, strict=True):
        runs.setdefault((m, t), []).append(r)
    return runs


def records(runs: dict, chosen: dict, budgets: dict, regime: str | None = None) -> list[dict]:
    """One row of figures per (method, task): the content of :func:`table`, as numbers.

    The targets are those of :func:`to_target`: within 1% (``strict``) and 10%
    (``loose``) of the attainable improvement m₀ − m* on a task with a known optimum
    (:func:`~fepg.harness.optimum_metric`), of m₀ on the arm (``target`` says which), each
    first reached and reached and kept; a seed that never gets there counts as the
    budget. The method with the lowest median to 1%, reached and kept, on a task (ties:
    the lowest median final gap) is the best of the rows compared; every other is
    compared with it by :func:`paired_test` on the same seeds.

    Parameters
    ----------
    runs : dict
        :func:`evaluate`'s result (the same seeds, in the same order, for every method).
    chosen : dict
        (method, task) -> setting.
    budgets : dict
        Task -> budget in its unit.
    regime : str, optional
        Only the methods of this regime (``"a"`` or ``"b"``); every method when None. The
        methods of regime (a) are also the field against which regime (b)'s are compared
        (they use no noiseless evaluation: their figures are the same in (b)).

    Returns
    -------
    list of dict
        Keys ``task``, ``method``, ``task_slug``, ``method_slug``, ``regime``, ``setting``,
        ``target`` (``"optimum"`` or ``"relative"``), ``optimum_metric`` (m*, NaN when
        none), ``unit``, ``budget``, ``n``; for each of ``strict_first``,
        ``strict_kept``, ``loose_first``, ``loose_kept``: ``_median``, ``_low``,
        ``_high``; ``not_reached`` (1%, kept), ``diverged``, ``gap_median``, ``gap_low``,
        ``gap_high``, ``best`` (the best method's slug on the task), ``p_vs_best``,
        ``n_vs_best`` (:func:`paired_test` of the per-seed values to 1%, kept; NaN and 0
        for the best itself), ``vs_best`` (``"best"``, ``"tied with the best (…)"`` or
        ``"worse (…)"``), ``coverage``, ``seconds_per_run``, ``per_second``.
    """
    field = [key for key in runs if regime is None or METHODS[key[0]].regime in ("a", regime)]
    per: dict = {}
    for m, t in field:
        per[m, t] = [_scores(u, x, t, budgets[t]) for u, x, _ in runs[m, t]]
    best: dict = {}
    for m, t in field:
        score = (float(np.median([r["strict", "kept"][0] for r in per[m, t]])),
                 float(np.median([r["gap"] for r in per[m, t]])))  # fmt: skip
        if t not in best or score < best[t][1]:
            best[t] = (m, score)
    rows = []
    for (m, t), rs in runs.items():
        if regime is not None and METHODS[m].regime != regime:
            continue
        budget, scores = budgets[t], per[m, t]
        row = {
            "task": TASK_LABELS[t], "method": METHODS[m].label, "task_slug": t,
            "method_slug": m, "regime": METHODS[m].regime, "setting": setting_label(chosen[m, t]),
            "target": TARGET[t],
            "optimum_metric": float("nan") if optimum_metric(t) is None else optimum_metric(t),
            "unit": UNIT[t], "budget": budget, "n": len(rs),
        }  # fmt: skip
        for name in ("strict", "loose"):
            for how in ("first", "kept"):
                med, lo, hi, coverage = median_interval([r[name, how][0] for r in scores])
                row.update({f"{name}_{how}_median": med, f"{name}_{how}_low": lo,
                            f"{name}_{how}_high": hi})  # fmt: skip
        gm, glo, ghi, _ = median_interval([r["gap"] for r in scores])
        top = best[t][0]
        if top == m:
            p, n_used, text = float("nan"), 0, "best"
        else:
            p, n_used = paired_test([r["strict", "kept"][0] for r in scores],
                                    [r["strict", "kept"][0] for r in per[top, t]])  # fmt: skip
            text = verdict(p, n_used)
        row.update({
            "not_reached": sum(not r["strict", "kept"][1] for r in scores),
            "diverged": sum(not np.isfinite(x[-1]) for _, x, _ in rs),
            "gap_median": gm, "gap_low": glo, "gap_high": ghi,
            "best": top, "p_vs_best": p, "n_vs_best": n_used, "vs_best": text,
            "coverage": coverage,
            "seconds_per_run": float(np.median([s for *_, s in rs])),
            "per_second": float(np.median([u[-1] / s for u, _, s in rs])),
        })  # fmt: skip
        rows.append(row)
    return rows


def _cell(row: dict, name: str) -> str:
    """``median [low, high]`` of one figure of a :func:`records` row, censored as ≥."""
    low, high, budget = row[name + "_low"], row[name + "_high"], row["budget"]
    return (f"{fmt_used(row[name + '_median'], budget)} [{fmt_used(low, budget)}, "
            f"{fmt_used(high, budget)}]")  # fmt: skip


def table(runs: dict, chosen: dict, budgets: dict, regime: str) -> tuple[list, dict, float]:
    """The Markdown table of one regime.

    Parameters
    ----------
    runs : dict
        :func:`evaluate`'s result.
    chosen : dict
        (method, task) -> setting.
    budgets : dict
        Task -> budget in its unit.
    regime : str
        ``"a"`` or ``"b"``.

    Returns
    -------
    rows : list of str
        Header, separator and one row per (method, task).
    summary : dict
        (method, task) -> the row of :func:`records` (its medians, ``vs_best``, ...).
    coverage : float
        The coverage of the intervals (NaN when no row).
    """
    rows = [
        "| task | method | setting | target | to 1%: first reached, median [CI] "
        "| to 1%: reached and kept, median [CI] | not reached (kept) "
        "| to 10%: first reached | to 10%: reached and kept "
        "| final gap to J*: median [CI] | vs the best (sign test, same seeds) "
        "| s / run | per s |",
        "|---|---|---|---|---:|---:|---:|---:|---:|---:|---|---:|---:|",
    ]
    summary, coverage = {}, float("nan")
    for r in records(runs, chosen, budgets, regime):
        m, t, budget, coverage = r["method_slug"], r["task_slug"], r["budget"], r["coverage"]
        summary[m, t] = r
        diverged = r["diverged"]

        vs = r["vs_best"] if r["vs_best"] != "best" else "**best**"
        if r["best"] != m and METHODS[r["best"]].regime != regime:
            vs += f" ({METHODS[r['best']].label})"
        rows.append(
            f"| {r['task']} | {r['method']} | {r['setting']} | {target_label(t)} "
            f"| {_cell(r, 'strict_first')} | {_cell(r, 'strict_kept')} "
            f"| {r['not_reached']}/{r['n']}{f' ({diverged} diverged)' if diverged else ''} "
            f"| {fmt_used(r['loose_first_median'], budget)} "
            f"| {fmt_used(r['loose_kept_median'], budget)} "
            f"| {r['gap_median']:.1e} [{r['gap_low']:.1e}, {r['gap_high']:.1e}] | {vs} "
            f"| {r['seconds_per_run']:.2f} | {r['per_second']:.0f} {UNIT[t]} |"
        )
    return rows, summary, coverage


def targets(summary_a: dict, summary_b: dict, budgets: dict) -> list[str]:
    """The family comparison's targets on the via-point task, stated met or missed.

    Measured by the median to 1% of the attainable improvement, reached and kept, and
    qualified by the paired sign test across the evaluation seeds: a missed comparison
    whose difference the test does not resolve is said to be a tie.

    Parameters
    ----------
    summary_a, summary_b : dict
        (method, task) -> the row of :func:`records` (:func:`table`'s summary) of regimes
        (a) and (b).
    budgets : dict
        Task -> budget in its unit.

    Returns
    -------
    list of str
        Markdown list items.
    """
    lines = []
    t = "via-point"
    what = "via point, regime (a), median rollouts to 1% of the gap to m*, reached and kept"
    fe = summary_a.get(("free-energy-fixed", t))
    if fe is None:
        return ["- via point not run: no targets measured"]
    fe_value = fe["strict_kept_median"]
    best = fe["best"]
    for slug in ("pibb", "cmaes"):
        other = METHODS[slug].label if slug in METHODS else slug
        if (slug, t) not in summary_a:
            lines.append(f"- free energy ≤ {other} ({what}): not measured ({other} "
                         "unavailable)")  # fmt: skip
            continue
        o = summary_a[slug, t]["strict_kept_median"]
        verdict_ = "MET" if fe_value <= o else "MISSED"
        lines.append(
            f"- free energy ≤ {other} ({what}): **{verdict_}** (free energy "
            f"{fmt_used(fe_value, budgets[t])}, {other} {fmt_used(o, budgets[t])})"
        )
    verdict_ = "MET" if fe_value <= 60 else "MISSED"
    lines.append(f"- free energy median ≤ 60 rollouts ({what}): **{verdict_}** "
                 f"({fmt_used(fe_value, budgets[t])})")  # fmt: skip
    lines.append(
        f"- the best on the via point in regime (a): {METHODS[best].label}; free energy "
        f"{fe['vs_best'] if best != 'free-energy-fixed' else 'is the best'}"
    )
    if ("free-energy-line-search", t) in summary_b:
        row = summary_b["free-energy-line-search", t]
        lines.append(
            f"- regime (b), free energy with the line search (its noiseless evaluations "
            f"counted): {fmt_used(row['strict_kept_median'], budgets[t])} rollouts to 1% of "
            "the gap, reached and kept (via point)"
        )
    return lines
