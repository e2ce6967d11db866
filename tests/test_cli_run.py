"""``fepg list``, ``fepg run`` and ``fepg compare`` in a subprocess: exit codes, every output
exists and parses, the same seed gives the same JSON, ``--resume`` repeats an uninterrupted
run."""

import csv
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from fepg.sde.files import read_npz

RUN_OUTPUTS = ("curve.png", "trajectories.png", "history.json", "history.csv", "theta.npz")


def fepg(*args, cwd):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    env["MPLBACKEND"] = "Agg"
    return subprocess.run(
        [sys.executable, "-m", "fepg", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


def is_png(path):
    return path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def check_run_outputs(out):
    for name in RUN_OUTPUTS:
        assert (out / name).is_file(), name
    assert is_png(out / "curve.png") and is_png(out / "trajectories.png")
    record = json.loads((out / "history.json").read_text())
    rows = list(csv.DictReader((out / "history.csv").open()))
    assert len(rows) == record["updates"] >= 1
    assert set(rows[0]) == set(record["history"])
    with np.load(out / "theta.npz", allow_pickle=False) as npz:
        theta = npz["theta"]
    np.testing.assert_allclose(theta, np.asarray(record["theta"]))
    assert read_npz(out / "theta.npz", kind="theta")["theta0"].shape == theta.shape
    return record


def test_list_names_every_task_and_its_default_method(tmp_path):
    run = fepg("list", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    for task in ("via-point", "rhythmic", "arm", "car", "jump", "lq"):
        assert f"\n{task}: " in "\n" + run.stdout
    assert "free-energy [default]" in run.stdout and "pgsd [default]" in run.stdout
    assert "sign-rule [default]" in run.stdout and "likelihood-ratio [default]" in run.stdout


def test_the_main_job_runs_on_its_defaults_in_a_fresh_folder(tmp_path):
    """The README's main job, ``fepg run via-point``, with no option: its folder is made."""
    run = fepg("run", "via-point", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    check_run_outputs(tmp_path / "fepg-run")


def test_run_writes_every_output_and_the_same_seed_gives_the_same_json(tmp_path):
    first, second = tmp_path / "a", tmp_path / "b"
    for out in (first, second):
        run = fepg("run", "via-point", "--rollouts", "40", "--seed", "3", "--out", str(out),
                   cwd=tmp_path)  # fmt: skip
        assert run.returncode == 0, run.stderr
        assert "Traceback" not in run.stderr and run.stderr == ""  # no bar off a terminal
    record = check_run_outputs(first)
    assert (first / "history.json").read_text() == (second / "history.json").read_text()
    assert record["method"] == "free-energy" and record["used"] <= 40
    assert record["final_metric"] < 0.01 * record["initial_metric"]
    assert "wrote" in run.stdout and "|y(t*) - p*|" in run.stdout


@pytest.mark.parametrize(
    "args",
    [
        ["rhythmic", "--rollouts", "30"],
        ["via-point", "--method", "pibb", "--rollouts", "30"],
        ["arm", "--steps", "150"],
        ["arm", "--method", "cmaes", "--rollouts", "20"],
        ["car", "--steps", "60"],
        ["jump", "--rollouts", "20"],
        ["lq", "--rollouts", "100"],
    ],
    ids=lambda a: "-".join(a[:3:2] if "--method" in a else a[:1]),
)
def test_run_every_task(args, tmp_path):
    run = fepg("run", *args, "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    record = check_run_outputs(tmp_path / "out")
    assert record["task"] == args[0] and np.isfinite(record["final_metric"])


def test_resume_continues_from_the_checkpoint(tmp_path):
    out = tmp_path / "out"
    assert fepg("run", "via-point", "--rollouts", "30", "--out", str(out),
                cwd=tmp_path).returncode == 0  # fmt: skip
    first = json.loads((out / "history.json").read_text())
    resumed = fepg("run", "via-point", "--rollouts", "60", "--out", str(out), "--resume",
                   cwd=tmp_path)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    assert "resumed" in resumed.stdout
    second = json.loads((out / "history.json").read_text())
    n = first["updates"]
    assert second["updates"] > n and second["used"] <= 60
    # the first part is kept as it was, and the run goes on from its last θ
    for key, values in first["history"].items():
        assert second["history"][key][:n] == values, key
    # a fresh run (no --resume) starts over: the checkpoint is not continued
    again = fepg("run", "via-point", "--rollouts", "30", "--out", str(out), cwd=tmp_path)
    assert again.returncode == 0
    assert json.loads((out / "history.json").read_text()) == first


@pytest.mark.parametrize("method", ["pibb", "cmaes"])
def test_resume_continues_an_ask_tell_method(method, tmp_path):
    # pibb and cmaes run through fepg.train.optimize: resumed to 60 rollouts, either is the
    # run to 60 (pibb from its state(), cmaes by replaying its 3 recorded generations)
    if method == "cmaes":
        pytest.importorskip("cma")
    out, whole = tmp_path / "out", tmp_path / "whole"
    base = ("run", "via-point", "--method", method)
    assert fepg(*base, "--rollouts", "30", "--out", str(out), cwd=tmp_path).returncode == 0
    assert (out / "checkpoint.npz").exists()
    resumed = fepg(*base, "--rollouts", "60", "--out", str(out), "--resume", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert "resumed" in resumed.stdout
    assert fepg(*base, "--rollouts", "60", "--out", str(whole), cwd=tmp_path).returncode == 0
    second = json.loads((out / "history.json").read_text())
    assert second["updates"] > 1 and second["method"] == method
    assert second == json.loads((whole / "history.json").read_text())
    np.testing.assert_array_equal(
        read_npz(out / "theta.npz", kind="theta")["theta"],
        read_npz(whole / "theta.npz", kind="theta")["theta"],
    )


def test_compare_writes_its_table_and_curves(tmp_path):
    out = tmp_path / "cmp"
    run = fepg("compare", "via-point", "--methods", "pibb,cem", "--seeds", "2",
               "--rollouts", "30", "--out", str(out), cwd=tmp_path)  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "tuned" in run.stdout and "not re-tuned" in run.stdout
    text = (out / "table.md").read_text()
    assert "| via point | PI^BB |" in text and "| via point | CEM |" in text
    rows = list(csv.DictReader((out / "table.csv").open()))
    assert [r["method"] for r in rows] == ["PI^BB", "CEM"] and rows[0]["n"] == "2"
    assert is_png(out / "curves.png")


def test_compare_makes_its_default_folder(tmp_path):
    run = fepg("compare", "via-point", "--methods", "pibb", "--seeds", "2", "--rollouts", "20",
               cwd=tmp_path)  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "fepg-compare" / "table.md").is_file()


@pytest.mark.parametrize(
    ("task", "budget", "first", "then"),
    [("arm", "--steps", "150", "300"), ("jump", "--rollouts", "20", "50")],
    ids=["arm-pgsd-online", "jump-sign-rule"],
)
def test_resume_continues_an_online_run_and_the_jump(task, budget, first, then, tmp_path):
    # run_online (the arm's default) and learn_jump checkpoint too: resumed to a larger
    # budget, the run is the uninterrupted one to that budget, JSON and θ alike
    out, whole = tmp_path / "out", tmp_path / "whole"
    assert fepg("run", task, budget, first, "--out", str(out), cwd=tmp_path).returncode == 0
    assert (out / "checkpoint.npz").exists()
    n = json.loads((out / "history.json").read_text())["updates"]
    resumed = fepg("run", task, budget, then, "--out", str(out), "--resume", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert "resumed" in resumed.stdout and "checkpoint.npz" in resumed.stdout
    assert fepg("run", task, budget, then, "--out", str(whole), cwd=tmp_path).returncode == 0
    second = json.loads((out / "history.json").read_text())
    assert second["updates"] > n and second["used"] == int(then)
    assert (out / "history.json").read_text() == (whole / "history.json").read_text()
    np.testing.assert_array_equal(
        read_npz(out / "theta.npz", kind="theta")["theta"],
        read_npz(whole / "theta.npz", kind="theta")["theta"],
    )


@pytest.mark.parametrize("method", ["pibb", "free-energy-fixed", "pi2"])
def test_run_uses_the_recorded_batch_size_of_a_tuned_method(method, tmp_path):
    # the harness tuned K per method; fepg run must use it, not a fixed K = 10
    from fepg.harness import CHOSEN

    k = CHOSEN[method, "via-point"]["n_rollouts"]
    run = fepg("run", "via-point", "--method", method, "--rollouts", str(4 * k),
               "--out", "out", cwd=tmp_path)  # fmt: skip
    assert run.returncode == 0, run.stderr
    rollouts = json.loads((tmp_path / "out" / "history.json").read_text())["history"]["rollouts"]
    assert np.diff([0, *rollouts]).tolist() == [k] * len(rollouts) and len(rollouts) == 4
