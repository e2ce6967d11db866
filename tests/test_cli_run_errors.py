"""Bad arguments to ``fepg run`` and ``fepg compare``: one usage line naming the problem,
exit status 2, no traceback, nothing trained or written."""

import os
import re
import subprocess
import sys

import pytest

from fepg.harness import CHOSEN


def fepg(*args, cwd):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    env["MPLBACKEND"] = "Agg"
    return subprocess.run([sys.executable, "-m", "fepg", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)  # fmt: skip


def a_file(tmp):
    (tmp / "taken").write_text("a file where a folder should be\n")
    return str(tmp / "taken")


BAD = [
    (lambda t: ["run", "maze"], r"unknown task 'maze'; tasks: via-point, rhythmic", "task"),
    (lambda t: ["compare", "maze"], r"unknown task 'maze'", "compare-task"),
    (lambda t: ["run", "via-point", "--method", "frob"], r"--method: unknown method 'frob'",
     "method"),
    (lambda t: ["run", "via-point", "--method", "pgsd"],
     r"--method pgsd does not apply to via-point; its methods: free-energy", "not-applying"),
    (lambda t: ["run", "car", "--method", "cmaes"], r"cmaes does not apply to car", "car"),
    (lambda t: ["run", "via-point", "--rollouts", "-3"], r"--rollouts: must be >= 1, got -3",
     "negative"),
    (lambda t: ["run", "arm", "--steps", "0"], r"--steps: must be >= 1, got 0", "zero"),
    (lambda t: ["run", "jump", "--seed", "-1"], r"--seed: must be >= 0", "seed"),
    (lambda t: ["compare", "via-point", "--seeds", "0"], r"--seeds: must be >= 1", "seeds"),
    (lambda t: ["run", "via-point", "--workers", "-2"], r"--workers: must be >= 1", "workers"),
    (lambda t: ["run", "via-point", "--rollouts", "5", "--steps", "5"],
     r"not allowed with argument", "both-budgets"),
    (lambda t: ["run", "via-point", "--steps", "50"], r"--steps does not apply to free-energy",
     "steps-on-rollouts"),
    (lambda t: ["run", "arm", "--rollouts", "50"], r"--rollouts does not apply to pgsd on arm",
     "rollouts-online"),
    (lambda t: ["run", "via-point", "--out", a_file(t)], r"--out: '.*taken' exists and is not",
     "out-file"),
    (lambda t: ["run", "via-point", "--out", "/proc/fepg-no"], r"--out: cannot write in",
     "out-proc"),
    (lambda t: ["compare", "arm", "--out", a_file(t) + "/x"], r"--out: cannot write in",
     "compare-out"),
    (lambda t: ["run", "via-point", "--out", str(t / "empty"), "--resume"],
     r"--resume: no checkpoint .*checkpoint.npz", "resume-none"),
    (lambda t: ["run", "via-point", "--method", "cmaes", "--out", str(t / "o"), "--resume"],
     r"--resume: no checkpoint .*checkpoint.npz", "resume-cmaes-none"),
    (lambda t: ["run", "via-point", "--method", "pibb", "--out", str(t / "empty"), "--resume"],
     r"--resume: no checkpoint .*checkpoint.npz", "resume-pibb-none"),
    (lambda t: ["run", "arm", "--out", str(t / "empty"), "--resume"],
     r"--resume: no checkpoint .*checkpoint.npz", "resume-online-none"),
    (lambda t: ["run", "jump", "--out", str(t / "empty"), "--resume"],
     r"--resume: no checkpoint .*checkpoint.npz", "resume-jump-none"),
    (lambda t: ["run", "lq", "--workers", "2"], r"--workers/--scheduler do not apply to one",
     "workers-lq"),
    (lambda t: ["compare", "car"], r"compare: the harness covers via-point, rhythmic, arm",
     "compare-car"),
    (lambda t: ["compare", "via-point", "--methods", "pgsd"], r"'pgsd' does not apply to",
     "compare-method"),
    (lambda t: ["compare", "via-point", "--methods", "frob"], r"'frob' is not a harness method",
     "compare-unknown"),
    (lambda t: ["compare", "arm", "--rollouts", "5"], r"--rollouts does not apply to arm",
     "compare-unit"),
    (lambda t: ["run", "via-point", "--out", ""], r"--out: expected a folder name, got ''",
     "out-empty"),
    (lambda t: ["compare", "via-point", "--out", ""], r"--out: expected a folder name, got ''",
     "compare-out-empty"),
    (lambda t: ["run", "via-point", "--method", "free-energy-fixed", "--rollouts", "2"],
     r"--rollouts 2 buys no update of free-energy-fixed on via-point: one update needs "
     rf"{CHOSEN['free-energy-fixed', 'via-point']['n_rollouts']} rollouts",
     "below-one-update"),
    (lambda t: ["run", "arm", "--method", "pibb", "--steps", "100"],
     r"--steps 100 buys no update of pibb on arm: one update needs 5000 steps", "arm-episodes"),
    (lambda t: ["run", "arm", "--steps", str(10**12)],
     r"--steps 1000000000000: the run of pgsd on arm would keep about .* GiB", "arm-memory"),
]  # fmt: skip


@pytest.mark.parametrize(("args", "problem"), [b[:2] for b in BAD], ids=[b[2] for b in BAD])
def test_bad_arguments_are_one_usage_line_and_exit_2(args, problem, tmp_path):
    run = fepg(*args(tmp_path), cwd=tmp_path)
    assert run.returncode == 2, (run.stdout, run.stderr)
    lines = run.stderr.splitlines()
    assert len(lines) == 1, run.stderr
    assert "Traceback" not in run.stderr
    assert re.search(problem, lines[0]), lines[0]
    assert lines[0].startswith("fepg")
    assert not list(tmp_path.rglob("*.png")) and not list(tmp_path.rglob("*.json"))
