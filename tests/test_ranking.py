"""The family ranking's statistics: targets against the optimum, the final gap, the paired
sign test against the best, PI2 as a harness job, and no unsourced reference figures."""

from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest
from scipy import stats

import fepg.harness as harness
from fepg.harness import (
    CHOSEN,
    METHODS,
    QUICK_BUDGETS,
    final_gap,
    optimum_metric,
    paired_test,
    records,
    run_job,
    table,
    to_target,
    to_threshold,
)

ROOT = pathlib.Path(__file__).resolve().parents[1]
USED = np.array([0.0, 10.0, 20.0, 30.0, 40.0])

# -- the optimum-relative target: first reached, reached and kept, censored ---------------


def test_first_reached_and_reached_and_kept_differ_on_a_curve_that_comes_back():
    # m* = 0.5, m₀ = 1: within 1% of the improvement is m <= 0.5 + 0.01 × 0.5 = 0.505
    metrics = [1.0, 0.6, 0.504, 0.52, 0.503]
    first = to_target(USED, metrics, 100, optimum=0.5, fraction=0.01)
    kept = to_target(USED, metrics, 100, optimum=0.5, fraction=0.01, kept=True)
    assert first == (20.0, True)  # crosses at 20 ...
    assert kept == (40.0, True)  # ... comes back above at 30, and stays from 40 on
    # the relative target (m <= 1% of m₀) is never reached on this curve: censored
    assert to_target(USED, metrics, 100, fraction=0.01) == (100.0, False)
    # 10% of the improvement: m <= 0.55, reached at 20 and kept from there
    assert to_target(USED, metrics, 100, optimum=0.5, fraction=0.1, kept=True) == (20.0, True)


def test_a_run_that_leaves_the_target_at_the_end_is_censored_when_kept():
    metrics = [1.0, 0.501, 0.502, 0.503, 0.7]
    assert to_target(USED, metrics, 100, optimum=0.5, fraction=0.01) == (10.0, True)
    assert to_target(USED, metrics, 100, optimum=0.5, fraction=0.01, kept=True) == (100.0, False)


def test_a_run_at_the_target_from_the_start_to_the_end_is_kept_from_zero():
    assert to_target(USED[:3], [1.0, 0.8, 0.9], 50, fraction=1.0, kept=True) == (0.0, True)
    assert to_target(USED[:3], [0.5, 0.0, 0.0], 50, start=100.0, kept=True) == (0.0, True)
    assert to_target(USED[:3], [1.0, 0.001, 0.002], 50, kept=True) == (10.0, True)


def test_a_diverged_metric_is_not_at_the_target():
    metrics = [1.0, 0.001, np.inf, np.nan, 0.001]
    assert to_target(USED, metrics, 100) == (10.0, True)
    assert to_target(USED, metrics, 100, kept=True) == (40.0, True)
    assert to_target(USED, [1.0, 0.001, 0.001, 0.001, np.inf], 100, kept=True) == (100.0, False)


def test_to_threshold_is_the_relative_target_first_reached_or_kept():
    metrics = [2.0, 0.01, 0.5, 0.015, 0.001]
    assert to_threshold(USED, metrics, 100) == (10.0, True)
    assert to_threshold(USED, metrics, 100, kept=True) == (30.0, True)
    assert to_threshold(USED, metrics, 100, 0.001, kept=True) == (40.0, True)


def test_the_final_gap_to_the_optimum():
    assert final_gap([1.0, 0.6, 0.505], optimum=0.5) == pytest.approx(0.01)
    assert final_gap([1.0, 0.6, 0.505]) == pytest.approx(0.505)  # relative: m_final / m₀
    assert final_gap([1.0, 0.49], optimum=0.5) == pytest.approx(-0.02)  # below m*
    assert final_gap([1.0, np.inf], optimum=0.5) == np.inf
    assert final_gap([3.0, 0.6], start=1.0, optimum=0.5) == pytest.approx(0.2)


def test_the_optimum_metric_is_the_tasks_and_none_on_the_arm():
    m_star = optimum_metric("via-point")
    task = harness.make_task("via-point")
    assert m_star == pytest.approx(task.optimum().metric)
    assert m_star < 1e-4 * task.noiseless_metric(harness.theta0(task))
    rhythmic = optimum_metric("rhythmic")
    start = harness.make_task("rhythmic").noiseless_metric(np.zeros(20))
    assert 0.01 < rhythmic / start < 0.0102  # 1% of m₀ is not attainable there
    assert optimum_metric("arm") is None
    assert harness.TARGET == {"via-point": "optimum", "rhythmic": "optimum", "arm": "relative"}


# -- the paired sign test -----------------------------------------------------------------


def _two_sided(k: int, n: int) -> float:
    """The exact two-sided sign-test p-value by hand: 2 × P(Bin(n, ½) >= max(k, n − k))."""
    tail = sum(math.comb(n, i) for i in range(max(k, n - k), n + 1)) / 2**n
    return min(1.0, 2 * tail)


@pytest.mark.parametrize(
    ("a", "b", "k", "n"),
    [
        ([20, 30, 40, 50, 60, 70, 80, 90, 100, 110], [10] * 10, 10, 10),  # 2/1024
        ([20, 30, 40, 50, 60, 70, 80, 90, 100, 5], [10] * 10, 9, 10),  # 22/1024
        ([20, 30, 40, 50, 60, 70, 80, 5, 5, 5], [10] * 10, 7, 10),
        ([20, 30, 10, 10, 10, 1000, 1000, 5, 30, 40], [10] * 5 + [1000, 1000, 10, 10, 10],
         4, 5),  # five zeros dropped, two of them censored at the budget on both sides
    ],
)  # fmt: skip
def test_the_sign_test_p_value_is_the_exact_binomial_one(a, b, k, n):
    p, n_used = paired_test(a, b)
    assert n_used == n
    assert p == pytest.approx(_two_sided(k, n), rel=1e-12)
    assert p == pytest.approx(stats.binomtest(k, n, 0.5).pvalue, rel=1e-12)
    assert paired_test(b, a) == pytest.approx((p, n_used))  # two-sided: symmetric


def test_the_sign_test_hand_values():
    assert paired_test([2] * 10, [1] * 10) == pytest.approx((2 / 1024, 10))
    assert paired_test([2] * 9 + [0], [1] * 10) == pytest.approx((22 / 1024, 10))
    assert paired_test([2] * 5, [1] * 5) == pytest.approx((2 / 32, 5))  # never below 0.05
    assert paired_test([3, 3], [3, 3]) == (1.0, 0)  # no nonzero difference: no evidence
    with pytest.raises(ValueError, match="paired"):
        paired_test([1, 2], [1, 2, 3])


def _runs_reaching_at(reach: list[float], m_star: float, budget: float = 100.0) -> list:
    """Runs of 10 updates of 10 rollouts whose metric drops from 1 to m* at ``reach``."""
    used = np.arange(0.0, budget + 1, 10.0)
    out = []
    for at in reach:
        metrics = np.where(used >= at, m_star, 1.0)
        out.append((used, metrics, 0.1))
    return out


def test_tied_and_worse_against_the_best_on_constructed_per_seed_data():
    m_star = optimum_metric("via-point")
    budget = {"via-point": 100}
    runs = {
        ("power", "via-point"): _runs_reaching_at([10.0] * 10, m_star),  # the best
        ("pibb", "via-point"): _runs_reaching_at([50.0] * 10, m_star),  # 10/10 later
        ("cem", "via-point"): _runs_reaching_at([10.0] * 5 + [50.0] * 5, m_star),  # 5/5 later
        ("reps", "via-point"): _runs_reaching_at([200.0] * 10, m_star),  # never: censored
    }
    chosen = {key: {} for key in runs}
    rows = {r["method_slug"]: r for r in records(runs, chosen, budget, "a")}
    assert {r["best"] for r in rows.values()} == {"power"}
    assert rows["power"]["vs_best"] == "best" and rows["power"]["n_vs_best"] == 0
    assert rows["pibb"]["p_vs_best"] == pytest.approx(2 / 1024)
    assert rows["pibb"]["vs_best"].startswith("worse (p = 0.002")
    # 5 zero differences dropped, 5 positive: p = 2/32 = 0.0625 >= 0.05: a tie
    assert (rows["cem"]["p_vs_best"], rows["cem"]["n_vs_best"]) == pytest.approx((0.0625, 5))
    assert rows["cem"]["vs_best"].startswith("tied with the best")
    assert rows["reps"]["strict_kept_median"] == 100 and rows["reps"]["not_reached"] == 10
    assert rows["reps"]["vs_best"].startswith("worse")
    assert rows["power"]["gap_median"] == pytest.approx(0.0)
    lines, summary, _ = table(runs, chosen, budget, "a")
    header = lines[0]
    for column in ("first reached", "reached and kept", "final gap to J*", "vs the best"):
        assert column in header
    assert any("**best**" in line and "PoWER" in line for line in lines)
    assert any("tied with the best" in line and "CEM" in line for line in lines)
    assert summary["pibb", "via-point"]["vs_best"].startswith("worse")


def test_a_regime_b_method_is_compared_with_the_methods_of_a():
    m_star = optimum_metric("via-point")
    runs = {
        ("power", "via-point"): _runs_reaching_at([10.0] * 10, m_star),
        ("free-energy-line-search", "via-point"): _runs_reaching_at([30.0] * 10, m_star),
    }
    chosen = {key: {} for key in runs}
    (row,) = records(runs, chosen, {"via-point": 100}, "b")
    assert row["method_slug"] == "free-energy-line-search" and row["best"] == "power"
    assert row["vs_best"].startswith("worse")


# -- PI2 in the harness, the registry -----------------------------------------------------


@pytest.mark.parametrize(
    ("task", "exploration", "budget"),
    [("via-point", 300.0, QUICK_BUDGETS["via-point"]), ("rhythmic", 100.0, 60)],
)
def test_pi2_runs_as_a_harness_job(task, exploration, budget):
    setting = {"exploration": exploration, "n_rollouts": 10}
    used, metrics, seconds = run_job(("pi2", task, 0, setting, budget))
    assert used[-1] == budget and used.size == budget // 10 + 1
    assert np.all(np.isfinite(metrics)) and metrics[-1] < metrics[0] and seconds > 0
    again = run_job(("pi2", task, 0, setting, budget))
    np.testing.assert_array_equal(again[1], metrics)  # seeded: the same run


def test_every_tuned_episodic_setting_names_its_batch_size_and_pi2_is_tuned():
    # the last full run tuned K for every episodic method: each CHOSEN entry records it
    assert ("pi2", "via-point") in CHOSEN and ("pi2", "rhythmic") in CHOSEN
    for (m, _), setting in CHOSEN.items():
        if METHODS[m].kind != "online":
            assert setting["n_rollouts"] in harness.BATCH_SIZES, m


def test_no_unsourced_reference_figures_remain():
    assert not hasattr(harness, "REFERENCE")
    texts = [p.read_text(encoding="utf-8") for p in (ROOT / "fepg" / "harness").glob("*.py")]
    texts.append((ROOT / "benchmarks" / "bench_family.py").read_text(encoding="utf-8"))
    for text in texts:
        assert "REFERENCE" not in text and "reference ≈" not in text
        assert "issue 11" not in text
