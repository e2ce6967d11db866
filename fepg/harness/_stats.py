"""The harness's statistics: experience to a threshold, medians with order-statistic
intervals, tuning, evaluation and the tables of the report."""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import Executor

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

from ._jobs import run_jobs
from ._registry import LOOSE, METHODS, REFERENCE, TASK_LABELS, THRESHOLD, UNIT, setting_label

__all__ = [
    "evaluate",
    "fmt_rollouts",
    "fmt_used",
    "median_interval",
    "records",
    "table",
    "targets",
    "to_threshold",
    "tune",
]


def to_threshold(
    used: ArrayLike, metrics: ArrayLike, budget: float, threshold: float = THRESHOLD
) -> tuple[float, bool]:
    """Experience until the metric is at most ``threshold`` × its value at θ₀.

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

    Returns
    -------
    value : float
        The experience at the first update that reaches it, else ``budget``.
    reached : bool
    """
    used, metrics = np.asarray(used), np.asarray(metrics)
    hit = np.flatnonzero(metrics <= threshold * metrics[0])
    return (float(used[hit[0]]), True) if hit.size else (float(budget), False)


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


def tune(
    keys: Sequence[tuple[str, str]],
    seeds: Sequence[int],
    budgets: dict,
    executor: Executor | None,
) -> tuple[dict, list[str]]:
    """The setting of each (method, task) with the lowest median to 99% on the seeds.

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
        (method, task) -> setting; ties broken by the lowest median final metric ratio.
    lines : list of str
        The rows of the tuning table (Markdown).
    """
    jobs = [(m, t, seed, s, budgets[t]) for m, t in keys for s in METHODS[m].grids[t]
            for seed in seeds]  # fmt: skip
    out = run_jobs(jobs, executor)
    scores: dict = {}
    for (m, t, _, s, budget), (used, metrics, _) in zip(jobs, out, strict=True):
        hit = to_threshold(used, metrics, budget)[0]
        scores.setdefault((m, t, setting_label(s)), []).append((hit, metrics[-1] / metrics[0]))
    chosen, lines = {}, []
    for m, t in keys:
        settings = METHODS[m].grids[t]
        key = {setting_label(s): (np.median([a for a, _ in scores[m, t, setting_label(s)]]),
                                  np.median([b for _, b in scores[m, t, setting_label(s)]]))
               for s in settings}  # fmt: skip
        best = min(settings, key=lambda s, key=key: key[setting_label(s)])
        chosen[m, t] = best
        cells = "; ".join(
            f"{label}: {fmt_used(v[0], budgets[t])} / {v[1]:.1e}" for label, v in key.items()
        )
        lines.append(
            f"| {TASK_LABELS[t]} | {METHODS[m].label} | {cells} | **{setting_label(best)}** |"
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

    Parameters
    ----------
    runs : dict
        :func:`evaluate`'s result.
    chosen : dict
        (method, task) -> setting.
    budgets : dict
        Task -> budget in its unit.
    regime : str, optional
        Only the methods of this regime (``"a"`` or ``"b"``); every method when None.

    Returns
    -------
    list of dict
        Keys ``task``, ``method``, ``regime``, ``setting``, ``unit``, ``budget``, ``n``,
        ``to99_median``, ``to99_low``, ``to99_high``, ``not_reached``, ``diverged``,
        ``to90_median``, ``to90_low``, ``to90_high``, ``final_ratio_median``,
        ``final_ratio_low``, ``final_ratio_high``, ``coverage``, ``seconds_per_run``,
        ``per_second``.
    """
    rows = []
    for (m, t), rs in runs.items():
        if regime is not None and METHODS[m].regime != regime:
            continue
        budget = budgets[t]
        hits = [to_threshold(u, x, budget) for u, x, _ in rs]
        med, lo, hi, coverage = median_interval([h for h, _ in hits])
        loose = median_interval([to_threshold(u, x, budget, LOOSE)[0] for u, x, _ in rs])
        fm, flo, fhi, _ = median_interval([x[-1] / x[0] for _, x, _ in rs])
        rows.append({
            "task": TASK_LABELS[t], "method": METHODS[m].label, "task_slug": t, "method_slug": m,
            "regime": METHODS[m].regime,
            "setting": setting_label(chosen[m, t]), "unit": UNIT[t], "budget": budget,
            "n": len(rs), "to99_median": med, "to99_low": lo, "to99_high": hi,
            "not_reached": sum(not ok for _, ok in hits),
            "diverged": sum(not np.isfinite(x[-1]) for _, x, _ in rs),
            "to90_median": loose[0], "to90_low": loose[1], "to90_high": loose[2],
            "final_ratio_median": fm, "final_ratio_low": flo, "final_ratio_high": fhi,
            "coverage": coverage,
            "seconds_per_run": float(np.median([s for *_, s in rs])),
            "per_second": float(np.median([u[-1] / s for u, _, s in rs])),
        })  # fmt: skip
    return rows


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
        (method, task) -> median to 99%.
    coverage : float
        The coverage of the intervals (NaN when no row).
    """
    rows = [
        "| task | method | setting | to 99%: median [CI] | not reached | to 90%: median [CI] "
        "| final metric / initial: median [CI] | s / run | per s |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    summary, coverage = {}, float("nan")
    for r in records(runs, chosen, budgets, regime):
        m, t, budget, coverage = r["method_slug"], r["task_slug"], r["budget"], r["coverage"]
        summary[m, t] = r["to99_median"]
        diverged = r["diverged"]
        rows.append(
            f"| {r['task']} | {r['method']} | {r['setting']} "
            f"| {fmt_used(r['to99_median'], budget)} "
            f"[{fmt_used(r['to99_low'], budget)}, {fmt_used(r['to99_high'], budget)}] "
            f"| {r['not_reached']}/{r['n']}{f' ({diverged} diverged)' if diverged else ''} "
            f"| {fmt_used(r['to90_median'], budget)} [{fmt_used(r['to90_low'], budget)}, "
            f"{fmt_used(r['to90_high'], budget)}] "
            f"| {r['final_ratio_median']:.1e} [{r['final_ratio_low']:.1e}, "
            f"{r['final_ratio_high']:.1e}] | {r['seconds_per_run']:.2f} "
            f"| {r['per_second']:.0f} {UNIT[t]} |"
        )
    return rows, summary, coverage


def targets(summary_a: dict, summary_b: dict, budgets: dict) -> list[str]:
    """The family comparison's targets on the via-point task, stated met or missed.

    Parameters
    ----------
    summary_a, summary_b : dict
        (method, task) -> median to 99% (:func:`table`) of regimes (a) and (b).
    budgets : dict
        Task -> budget in its unit.

    Returns
    -------
    list of str
        Markdown list items.
    """
    lines = []
    t = "via-point"
    fe = summary_a.get(("free-energy-fixed", t))
    if fe is None:
        return ["- via point not run: no targets measured"]
    for slug in ("pibb", "cmaes"):
        other = METHODS[slug].label if slug in METHODS else slug
        if (slug, t) not in summary_a:
            lines.append(f"- free energy ≤ {other} (via point, regime (a), median rollouts to "
                         f"99%): not measured ({other} unavailable)")  # fmt: skip
            continue
        o = summary_a[slug, t]
        verdict = "MET" if fe <= o else "MISSED"
        lines.append(
            f"- free energy ≤ {other} (via point, regime (a), median rollouts to 99%): "
            f"**{verdict}** (free energy {fmt_used(fe, budgets[t])}, {other} "
            f"{fmt_used(o, budgets[t])})"
        )
    verdict = "MET" if fe <= 60 else "MISSED"
    lines.append(f"- free energy, regime (a), median ≤ 60 rollouts to 99% (via point): "
                 f"**{verdict}** ({fmt_used(fe, budgets[t])})")  # fmt: skip
    ref = ", ".join(
        f"{METHODS[m].label} {fmt_used(summary_a[m, t], budgets[t])} (reference ≈ {v})"
        for m, v in REFERENCE.items() if (m, t) in summary_a
    )  # fmt: skip
    lines.append(
        f"- context, not pass/fail: here (1 s task) {ref}; the reference implementation's "
        "figures are on a 0.5 s version of the via-point task"
    )
    if ("free-energy-line-search", t) in summary_b:
        lines.append(
            f"- regime (b), free energy with the line search (its noiseless evaluations "
            f"counted): {fmt_used(summary_b['free-energy-line-search', t], budgets[t])} "
            "rollouts to 99% (via point)"
        )
    return lines
