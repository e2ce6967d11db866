"""The ranking harness benchmarks/bench_family.py: serial and parallel jobs agree; --quick runs."""

from __future__ import annotations

import pathlib
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

BENCHMARKS = pathlib.Path(__file__).resolve().parents[1] / "benchmarks"
SCRIPT = BENCHMARKS / "bench_family.py"


@pytest.fixture(scope="module")
def family():
    sys.path.insert(0, str(BENCHMARKS))
    try:
        import bench_family
    finally:
        sys.path.remove(str(BENCHMARKS))
    return bench_family


def test_serial_and_parallel_jobs_give_identical_results(family):
    jobs = [
        ("free-energy-fixed", "via-point", 0, {"exploration": 5.0, "step_size": 15.0}, 40),
        ("free-energy-line-search", "via-point", 0, {"exploration": 5.0, "step_size": 100.0}, 40),
        ("pibb", "via-point", 1, {"exploration": 300.0, "covariance_update": "decay"}, 40),
        ("reps", "rhythmic", 2, {"exploration": 30.0, "epsilon": 0.5}, 30),
        ("cmaes", "arm", 3, {"exploration": 0.3}, 20 * family.EPISODE),
        ("pgsd", "arm", 3, {"step_size": 0.2}, 300),
    ]
    serial = family.run_jobs(jobs)
    with ProcessPoolExecutor(2) as pool:
        parallel = family.run_jobs(jobs, pool)
    for (r1, m1, _), (r2, m2, _) in zip(serial, parallel, strict=True):
        np.testing.assert_array_equal(r1, r2)  # wall times apart, bit for bit
        np.testing.assert_array_equal(m1, m2)
    assert serial[0][0][-1] == 40  # K = 10: four updates within 40 rollouts
    # the line search: 1 noiseless rollout for the start, then K + its trials per update
    assert serial[1][0][1] >= 1 + 10 + 2
    np.testing.assert_array_equal(serial[4][0], np.arange(3) * 10 * family.EPISODE)
    np.testing.assert_array_equal(serial[5][0], [0, 100, 200, 300])  # online: every 100 steps


def test_every_method_has_the_same_number_of_configurations_and_k_is_tuned(family):
    for name, spec in family.METHODS.items():
        for task, settings in spec.grids.items():
            assert task in family.TASKS
            assert len(settings) == family.N_CONFIGS == 12, (name, task)  # equal effort
            if spec.kind != "online":  # every episodic method tunes its batch size K
                assert {s["n_rollouts"] for s in settings} == set(family.BATCH_SIZES)
                assert len({family.setting_label(s) for s in settings}) == 12
    gradient = {"free-energy-fixed", "likelihood-ratio-fixed", "pibb", "cem", "reps", "power",
                "pgpe"}  # fmt: skip
    for name in gradient:
        assert set(family.METHODS[name].grids) == set(family.TASKS)
    assert set(family.METHODS["pi2"].grids) == {"via-point", "rhythmic"}


def test_the_order_statistic_interval_of_the_median(family):
    med, lo, hi, coverage = family.median_interval(np.arange(10.0, 0.0, -1.0))
    assert (med, lo, hi) == (5.5, 2.0, 9.0)  # [x_(2), x_(9)] for n = 10
    assert coverage == pytest.approx(1 - 2 * 11 / 1024)


@pytest.mark.slow
def test_quick_mode_runs(tmp_path):
    out = tmp_path / "family.txt"
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--quick", "--out", str(out), "--plot", str(tmp_path)],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    text = out.read_text(encoding="utf-8")
    assert "regime (b)" in text.lower() and "## Targets" in text
    assert "reached and kept" in text and "first reached" in text and "final gap to J*" in text
    assert "| PI2 |" in text and "## Chosen settings" in text
    assert (tmp_path / "family_via_point.png").exists()
    assert (tmp_path / "family_rhythmic.png").exists()
    assert (tmp_path / "family_arm.png").exists()


# the run diverges on purpose: numpy's overflow warnings are expected
@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_a_diverging_run_is_reported_not_raised(family):
    used, metrics, _ = family.run_job(("pgsd", "arm", 0, {"step_size": 1000.0}, 300))
    assert metrics[-1] == np.inf and used[-1] == 300
    assert family.to_threshold(used, metrics, 300) == (300.0, False)


def test_the_harness_shows_a_progress_bar_over_its_jobs_when_asked(family, capsys):
    jobs = [("pibb", "via-point", 1, {"exploration": 300.0, "covariance_update": "decay"}, 20)] * 2
    family.run_jobs(jobs, progress=True)
    assert "harness" in capsys.readouterr().err
    family.run_jobs(jobs)
    assert capsys.readouterr().err == ""  # not a terminal here
