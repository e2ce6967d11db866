"""Budgets that cannot work are refused before anything runs: below one update of the
method (``fepg run``), below what a resumed checkpoint has used, or too large for the
machine's memory (``fepg run`` and :func:`fepg.sde.simulate`); each one line naming the
option or argument, exit status 2 for the command line."""

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from fepg.harness import CHOSEN
from fepg.sde import JumpDiffusion, simulate


def fepg(*args, cwd):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    env["MPLBACKEND"] = "Agg"
    return subprocess.run([sys.executable, "-m", "fepg", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)  # fmt: skip


def usage_line(run):
    assert run.returncode == 2, (run.stdout, run.stderr)
    lines = run.stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in run.stderr, run.stderr
    return lines[0]


# the batch sizes the harness tuned (fepg run uses them): one update is K rollouts
K_VIA_PIBB = CHOSEN["pibb", "via-point"]["n_rollouts"]
K_ARM_PIBB = CHOSEN["pibb", "arm"]["n_rollouts"]
K_ARM_CMAES = CHOSEN["cmaes", "arm"]["n_rollouts"]
BELOW_ONE_UPDATE = [
    (["via-point", "--method", "pibb", "--rollouts", str(K_VIA_PIBB - 1)],
     rf"--rollouts {K_VIA_PIBB - 1} buys no update of pibb on via-point: one update needs "
     rf"{K_VIA_PIBB} rollouts"),
    (["arm", "--method", "pibb", "--steps", "100"],
     rf"--steps 100 buys no update of pibb on arm: one update needs {500 * K_ARM_PIBB} steps "
     rf"\({K_ARM_PIBB} episodes of 500 steps\)"),
    (["arm", "--method", "cmaes", "--rollouts", str(K_ARM_CMAES - 1)],
     rf"--rollouts {K_ARM_CMAES - 1} buys no update of cmaes on arm: one update needs "
     rf"{K_ARM_CMAES} rollouts"),
    (["via-point", "--rollouts", "10"],
     r"--rollouts 10 buys no update of free-energy on via-point: one update needs 11 "
     r"rollouts \(10 noisy rollouts \+ 1 for the line search's starting cost\)"),
    (["rhythmic", "--method", "free-energy-fixed", "--rollouts", "9"],
     r"--rollouts 9 buys no update of free-energy-fixed on rhythmic: one update needs 10"),
    (["lq", "--rollouts", "19"], r"--rollouts 19 buys no update of likelihood-ratio on lq: "
     r"one update needs 20 rollouts"),
    (["arm", "--steps", "4"], r"--steps 4 buys no update of pgsd on arm: one update needs 5 "
     r"steps \(H = 5"),
    (["car", "--method", "true-gradient", "--steps", "24"],
     r"--steps 24 buys no update of true-gradient on car: one update needs 25 steps"),
]  # fmt: skip


@pytest.mark.parametrize(("args", "problem"), BELOW_ONE_UPDATE,
                         ids=["-".join(a[:1] + a[2:3]) for a, _ in BELOW_ONE_UPDATE])  # fmt: skip
def test_a_budget_below_one_update_is_refused_naming_the_smallest(args, problem, tmp_path):
    out = tmp_path / "out"
    line = usage_line(fepg("run", *args, "--out", str(out), cwd=tmp_path))
    assert re.search(problem, line), line
    assert not any(out.iterdir())  # nothing written, no lock left


def test_the_smallest_budget_runs(tmp_path):
    run = fepg("run", "via-point", "--method", "pibb", "--rollouts", str(K_VIA_PIBB), "--out",
               str(tmp_path / "out"), cwd=tmp_path)  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert json.loads((tmp_path / "out" / "history.json").read_text())["updates"] == 1


@pytest.mark.parametrize(
    "args",
    [["arm", "--steps", str(10**12)], ["jump", "--rollouts", str(10**12)],
     ["via-point", "--method", "pibb", "--rollouts", str(10**13)]],
    ids=["arm-online", "jump", "via-point-pibb"],
)  # fmt: skip
def test_a_budget_too_large_for_memory_is_refused(args, tmp_path):
    line = usage_line(fepg("run", *args, "--out", str(tmp_path / "out"), cwd=tmp_path))
    option = " ".join(args[-2:])
    assert re.search(rf"error: {option}: the run of .* would keep about .* GiB", line), line
    assert "more than this machine's" in line and "give at most" in line


@pytest.mark.parametrize(
    ("task", "option", "first", "then", "unit"),
    [("via-point", "--rollouts", "30", "20", "rollouts"), ("arm", "--steps", "150", "100", "steps"),
     ("jump", "--rollouts", "20", "10", "trials")],
    ids=["optimize", "run-online", "jump"],
)  # fmt: skip
def test_resume_below_the_checkpoints_budget_is_refused(task, option, first, then, unit, tmp_path):
    out = tmp_path / "out"
    done = fepg("run", task, option, first, "--out", str(out), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    before = (out / "history.json").read_bytes()
    line = usage_line(fepg("run", task, option, then, "--out", str(out), "--resume", cwd=tmp_path))
    assert re.search(
        rf"--resume: the checkpoint .*checkpoint.npz has used {first} {unit} already, more than "
        rf"{option} {then}; give {option} {first} or more",
        line,
    ), line
    assert (out / "history.json").read_bytes() == before  # nothing rewritten
    assert not (out / ".fepg-run.lock").exists()


OU = JumpDiffusion(lambda t, x: -x, 0.5 * np.eye(1), noise="additive")


@pytest.mark.parametrize(
    "options",
    [{}, {"chunk_size": 1000, "save_at": "final"},
     {"chunk_size": 4096, "save_at": "final", "record_noise": False}],
    ids=["whole", "chunked-final", "chunked-final-no-noise"],
)  # fmt: skip
def test_simulate_refuses_paths_that_cannot_fit_in_memory(options):
    with pytest.raises(ValueError, match=r"n_paths = 1000000000000: the run would need about "
                       r"[0-9.e+]+ GiB .* more than this machine's"):  # fmt: skip
        simulate(OU, [1.0], np.linspace(0.0, 1.0, 11), 10**12, seed=0, **options)


def test_simulate_still_runs_what_fits():
    paths = simulate(OU, [1.0], np.linspace(0.0, 1.0, 11), 10**5, seed=0, save_at="final",
                     chunk_size=4096, record_noise=False)  # fmt: skip
    assert paths.x.shape == (10**5, 1, 1)
