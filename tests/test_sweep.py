"""``fepg.harness.sweep``: methods × settings × seeds on a user's task, on any executor.

The task is a cheap quadratic of the test's own (it answers ``ParameterRollouts`` and
``NoiselessCosts``), so every sweep here takes a fraction of a second; serial runs, a
process pool and (when ``distributed`` is installed) a Dask ``LocalCluster`` must give the
same records bit for bit, wall times apart.
"""

from __future__ import annotations

import csv
import functools
import importlib.util
import logging
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from fepg.cli import main
from fepg.gradients import FreeEnergy
from fepg.harness import (
    CHOSEN,
    METHODS,
    SweepResult,
    grid,
    make_task,
    run_job,
    setting_label,
    sweep,
    theta0,
)
from fepg.tasks import NoiselessCosts, ParameterRollouts
from fepg.train import CEM, PIBB, FixedStep, GradientDescent, optimize


class Quadratic:
    """Cost ‖θ − 1‖² with Gaussian noise of standard deviation 0.01 per rollout."""

    requests = (ParameterRollouts, NoiselessCosts)
    n_params = 3
    rollouts_made = 0  # counted across instances: did anything roll out?

    def costs(self, thetas, seed):
        type(self).rollouts_made += len(thetas)
        noise = np.random.default_rng(seed).standard_normal(len(thetas))
        return ((np.asarray(thetas) - 1.0) ** 2).sum(axis=1) + 0.01 * noise

    def noiseless_cost(self, theta):
        return float(((np.asarray(theta) - 1.0) ** 2).sum())


def make_quadratic():
    return Quadratic()


METHODS_2 = {"pibb": PIBB, "cem": functools.partial(CEM, n_rollouts=10)}
SETTINGS_2 = {"pibb": grid(exploration=[0.3, 1.0]), "cem": grid(exploration=[0.3, 1.0])}
SEEDS = (0, 1, 2)


def small_sweep(executor=None):
    """2 methods × 2 settings × 3 seeds, 60 rollouts each, rollouts to 1% recorded."""
    return sweep(
        make_quadratic,
        METHODS_2,
        settings=SETTINGS_2,
        seeds=SEEDS,
        max_rollouts=60,
        threshold=0.01,
        executor=executor,
    )


@pytest.fixture(scope="module")
def serial():
    return small_sweep()


def without_times(records):
    return [{k: v for k, v in r.items() if k != "seconds"} for r in records]


def assert_same_runs(a, b):
    assert without_times(a.records) == without_times(b.records)
    assert a.runs.keys() == b.runs.keys()
    for key in a.runs:
        for (u1, m1, _), (u2, m2, _) in zip(a.runs[key], b.runs[key], strict=True):
            np.testing.assert_array_equal(u1, u2)  # bit for bit
            np.testing.assert_array_equal(m1, m2)


def test_a_sweep_records_every_method_setting_and_seed(serial):
    assert len(serial.records) == 2 * 2 * 3
    assert [(r["method"], r["setting"], r["seed"]) for r in serial.records[:3]] == [
        ("pibb", "exploration 0.3", 0),
        ("pibb", "exploration 0.3", 1),
        ("pibb", "exploration 0.3", 2),
    ]
    assert serial.metric == "noiseless_cost"  # the task has no noiseless_metric
    for r in serial.records:
        assert r["initial_metric"] == 3.0  # ‖0 − 1‖² at θ₀ = 0
        assert r["rollouts"] <= 60 and not r["diverged"]
        assert r["reached"] == (r["to_threshold"] < 60)
    rows = serial.summary()
    assert [(r["method"], r["setting"], r["n"]) for r in rows] == [
        ("pibb", "exploration 0.3", 3),
        ("pibb", "exploration 1", 3),
        ("cem", "exploration 0.3", 3),
        ("cem", "exploration 1", 3),
    ]
    finals = [r["final_metric"] for r in serial.records[:3]]
    assert rows[0]["final_median"] == np.median(finals)
    assert (rows[0]["final_low"], rows[0]["final_high"]) == (min(finals), max(finals))  # n < 6
    table = serial.table({"pibb": "PI^BB"})
    assert len(table) == 2 + 4 and table[2].startswith("| PI^BB | exploration 0.3 |")


def test_serial_and_process_pool_sweeps_are_identical(serial):
    with ProcessPoolExecutor(2) as pool:
        parallel = small_sweep(pool)
    assert_same_runs(serial, parallel)


def test_serial_and_dask_sweeps_are_identical(tmp_path):
    distributed = pytest.importorskip("distributed")
    # a task of a file the worker cannot import by name: it travels by value
    (tmp_path / "bowl.py").write_text(TASK_FILE)
    loader = importlib.util.spec_from_file_location("sweep_test_bowl_module", tmp_path / "bowl.py")
    module = importlib.util.module_from_spec(loader)
    sys.modules[loader.name] = module
    try:
        loader.loader.exec_module(module)
        here = sweep(module.make, METHODS_2, settings=SETTINGS_2, seeds=SEEDS, max_rollouts=40)
        # one worker process: starting it and importing fepg there is most of the time
        with (
            distributed.LocalCluster(
                n_workers=1,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.CRITICAL,
                scheduler_kwargs={"dashboard_address": ":0"},
            ) as cluster,
            distributed.Client(cluster) as client,
        ):
            client.wait_for_workers(1, timeout=60)
            assert not any(client.run(importlib.util.find_spec, loader.name).values())
            there = sweep(
                module.make,
                METHODS_2,
                settings=SETTINGS_2,
                seeds=SEEDS,
                max_rollouts=40,
                executor=client.get_executor(),
            )
    finally:
        del sys.modules[loader.name]
    assert here.metric == "noiseless_metric"
    assert_same_runs(here, there)


def test_the_records_round_trip_through_csv(serial, tmp_path):
    path = serial.to_csv(tmp_path / "records.csv")
    assert SweepResult.read_csv(path) == serial.records
    rows = list(csv.DictReader(path.open()))
    assert (
        len(rows) == 12 and rows[0]["method"] == "pibb" and rows[0]["reached"] in ("True", "False")
    )
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]  # written atomically


def test_a_task_class_or_a_task_object_runs_as_its_factory():
    settings = {"pibb": [{"exploration": 1.0}]}
    runs = [sweep(task, {"pibb": PIBB}, settings=settings, seeds=[4, 5], max_rollouts=30)
            for task in (make_quadratic, Quadratic, Quadratic())]  # fmt: skip
    for other in runs[1:]:
        assert_same_runs(runs[0], other)


def held(used, metrics, x):
    """The metric after the last update with used <= x, by a plain loop."""
    value = metrics[0]
    for u, m in zip(used, metrics, strict=True):
        if u <= x:
            value = m
    return value


def test_the_curves_are_the_percentiles_of_the_raw_runs(serial):
    curves = serial.curves((25, 75))
    assert curves.keys() == serial.runs.keys()
    for key, runs in serial.runs.items():
        grid_ = sorted({float(u) for used, _, _ in runs for u in used})
        values = np.array([[held(used, m, x) for x in grid_] for used, m, _ in runs])
        curve = curves[key]
        np.testing.assert_array_equal(curve.rollouts, grid_)
        np.testing.assert_array_equal(curve.median, np.median(values, axis=0))
        np.testing.assert_array_equal(curve.low, np.percentile(values, 25, axis=0, method="lower"))
        np.testing.assert_array_equal(
            curve.high, np.percentile(values, 75, axis=0, method="higher")
        )
        assert np.all(curve.low <= curve.median) and np.all(curve.median <= curve.high)
    relative = serial.curves(relative=True)
    key = next(iter(relative))
    np.testing.assert_array_equal(relative[key].median, curves[key].median / 3.0)


def test_the_plot_draws_a_band_per_method_and_setting(serial, no_show_and_close):
    fig = serial.plot(relative=True, labels={"pibb": "PI^BB"})
    ax = fig.axes[0]
    assert [line.get_label() for line in ax.get_lines()][:4] == [
        "PI^BB (exploration 0.3)",
        "PI^BB (exploration 1)",
        "cem (exploration 0.3)",
        "cem (exploration 1)",
    ]
    assert len(ax.collections) == 4 and ax.get_yscale() == "log"


def test_a_setting_the_method_does_not_take_is_refused_before_any_job():
    before = Quadratic.rollouts_made
    with pytest.raises(
        TypeError,
        match=r"settings\['pibb'\]\[1\]: the method 'pibb' .*takes no "
        r"setting 'elite_fraction'",
    ):
        sweep(
            make_quadratic,
            {"pibb": PIBB},
            seeds=[0],
            max_rollouts=20,
            settings={"pibb": [{"exploration": 1.0}, {"exploration": 1.0, "elite_fraction": 0.2}]},
        )
    with pytest.raises(
        TypeError,
        match=r"'pibb' cannot be made: missing a required argument: "
        r"'exploration'",
    ):
        sweep(make_quadratic, {"pibb": PIBB}, seeds=[0], max_rollouts=20)
    with pytest.raises(ValueError, match="seed is not a setting"):
        sweep(
            make_quadratic,
            {"pibb": PIBB},
            seeds=[0],
            max_rollouts=20,
            settings={"pibb": [{"exploration": 1.0, "seed": 3}]},
        )
    assert Quadratic.rollouts_made == before  # nothing rolled out


def test_a_method_the_task_cannot_answer_is_refused_before_any_job():
    before = Quadratic.rollouts_made

    def free_energy(theta, step_size):
        return GradientDescent(FreeEnergy(), theta, n_rollouts=10, step=FixedStep(step_size))

    with pytest.raises(
        TypeError,
        match=r"methods\['free energy'\]: GradientDescent asks for "
        r"NoisyRollouts \(task.rollouts\), which the Quadratic task does not "
        r"answer",
    ):
        sweep(
            make_quadratic,
            {"pibb": PIBB, "free energy": free_energy},
            seeds=[0, 1],
            max_rollouts=20,
            settings={"pibb": [{"exploration": 1.0}], "free energy": [{"step_size": 0.1}]},
        )
    assert Quadratic.rollouts_made == before


def test_the_harness_jobs_and_a_sweep_of_its_factories_give_the_same_numbers():
    """run_job, a sweep of the registry's factories and the loop called by hand agree."""
    setting = CHOSEN["pibb", "via-point"]
    used, metrics, _ = run_job(("pibb", "via-point", 1, setting, 40))
    task = make_task("via-point")
    method = PIBB(
        theta0(task),
        setting["exploration"],
        n_rollouts=setting["n_rollouts"],
        covariance_update=setting["covariance_update"],
        seed=1,
    )
    result = optimize(method, task, max_rollouts=40, seed=1, monitor=False)
    np.testing.assert_array_equal(used, np.concatenate([[0.0], result.history["rollouts"]]))
    np.testing.assert_array_equal(metrics, [task.noiseless_metric(th) for th in result.thetas])
    swept = sweep(
        functools.partial(make_task, "via-point"),
        {"pibb": METHODS["pibb"].factory},
        settings={"pibb": [setting]},
        seeds=[1],
        max_rollouts=40,
    )
    ((u, m, _),) = swept.runs["pibb", setting_label(setting)]
    np.testing.assert_array_equal(u, used)
    np.testing.assert_array_equal(m, metrics)
    # a gradient method: the setting's exploration is the task's, the step the method's
    setting = CHOSEN["free-energy-fixed", "via-point"]
    used, metrics, _ = run_job(("free-energy-fixed", "via-point", 2, setting, 30))
    task = make_task("via-point", setting["exploration"])
    method = GradientDescent(
        FreeEnergy(rho=1.0, rho_scale="range"),
        theta0(task),
        n_rollouts=setting["n_rollouts"],
        step=FixedStep(setting["step_size"], decay=0.1),
    )
    result = optimize(method, task, max_rollouts=30, seed=2, monitor=False)
    np.testing.assert_array_equal(metrics, [task.noiseless_metric(th) for th in result.thetas])


TASK_FILE = """
import numpy as np
from fepg.tasks import NoiselessCosts, ParameterRollouts


class Bowl:
    requests = (ParameterRollouts, NoiselessCosts)
    n_params = 2
    theta0 = np.array([2.0, -1.0])

    def costs(self, thetas, seed):
        noise = np.random.default_rng(seed).standard_normal(len(thetas))
        return (np.asarray(thetas) ** 2).sum(axis=1) + 0.01 * noise

    def noiseless_cost(self, theta):
        return float((np.asarray(theta) ** 2).sum())

    def noiseless_metric(self, theta):
        return float(np.abs(theta).max())


def make():
    return Bowl()
"""


def test_compare_on_a_user_task_writes_its_three_outputs(tmp_path, capsys):
    (tmp_path / "bowl.py").write_text(TASK_FILE)
    spec = f"{tmp_path / 'bowl.py'}:make"
    tables = []
    for out, where in ((tmp_path / "serial", []), (tmp_path / "pool", ["--workers", "2"])):
        argv = [
            "compare",
            spec,
            "--methods",
            "pibb,cem",
            "--seeds",
            "3",
            "--rollouts",
            "40",
            "--out",
            str(out),
            *where,
        ]
        assert main(argv) == 0
        assert sorted(p.name for p in out.iterdir()) == ["curves.png", "table.csv", "table.md"]
        assert (out / "curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        text = (out / "table.md").read_text()
        assert "| PI^BB | defaults |" in text and "| CEM | defaults |" in text
        assert "noiseless metric" in text and "exploration 1" in text
        rows = list(csv.DictReader((out / "table.csv").open()))
        assert [r["method_slug"] for r in rows] == ["pibb", "cem"] and rows[0]["n"] == "3"
        tables.append([{k: v for k, v in r.items() if k != "seconds_per_run"} for r in rows])
    assert tables[0] == tables[1]  # a process pool gives the serial figures
    assert "budget 40 rollouts" in capsys.readouterr().out


def test_compare_refuses_a_method_the_user_task_cannot_answer_before_anything(tmp_path, capsys):
    (tmp_path / "bowl.py").write_text(TASK_FILE)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as stop:
        main(
            [
                "compare",
                f"{tmp_path / 'bowl.py'}:make",
                "--methods",
                "pibb,free-energy-line-search",
                "--out",
                str(out),
            ]
        )
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "'free-energy-line-search' cannot run on" in err and "asks for NoisyRollouts" in err
    assert not out.exists() or not any(out.iterdir())  # --out is made when parsed
