"""The command line never shows a traceback: ``python -m fepg`` run in a subprocess.

Bad arguments print exactly one line on stderr naming the problem and exit with status 2;
a failure inside a run prints one line and exits 1, with the traceback only under
``--debug`` (before or after the command).
"""

import os
import re
import subprocess
import sys

import pytest

SMALL = ["--no-learning", "--paths", "2", "--steps", "1"]


def fepg(*args, cwd):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    env["MPLBACKEND"] = "Agg"
    return subprocess.run(
        [sys.executable, "-m", "fepg", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def a_file(tmp):
    (tmp / "taken").write_text("a file where a folder should be\n")
    return str(tmp / "taken")


BAD_ARGUMENTS = [
    pytest.param(lambda tmp: ["demo", "--seed", "-1"], r"--seed: must be >= 0, got -1", id="seed"),
    pytest.param(lambda tmp: ["--seed", "-3"], r"--seed: must be >= 0, got -3", id="seed-no-cmd"),
    pytest.param(
        lambda tmp: ["demo", "--paths", "-5"], r"--paths: must be >= 2, got -5", id="paths"
    ),
    pytest.param(
        lambda tmp: ["demo", "--paths", "1"], r"--paths: must be >= 2, got 1", id="paths-1"
    ),
    pytest.param(lambda tmp: ["demo", "--steps", "0"], r"--steps: must be >= 1, got 0", id="steps"),
    pytest.param(
        lambda tmp: ["demo", "--via-rollouts", "0"], r"--via-rollouts: must be >= 1", id="budget"
    ),
    pytest.param(
        lambda tmp: ["demo", "--rhythmic-rollouts", "-2"],
        r"--rhythmic-rollouts: must be >= 1",
        id="budget-negative",
    ),
    pytest.param(
        lambda tmp: ["demo", "--steps", "2.5"],
        r"--steps: expected an integer, got '2.5'",
        id="float",
    ),
    pytest.param(
        lambda tmp: ["demo", "--seed", "abc"], r"--seed: expected an integer, got 'abc'", id="text"
    ),
    pytest.param(lambda tmp: ["demo", "--paths"], r"--paths: expected one argument", id="missing"),
    pytest.param(lambda tmp: ["frobnicate"], r"invalid choice: 'frobnicate'", id="unknown-command"),
    pytest.param(
        lambda tmp: ["demo", "--frob"], r"unrecognized arguments: --frob", id="unknown-opt"
    ),
    pytest.param(
        lambda tmp: ["demo", "--out", a_file(tmp)],
        r"--out: '.*taken' exists and is not a folder",
        id="out-is-a-file",
    ),
    pytest.param(
        lambda tmp: ["demo", "--out", "/proc/fepg-cannot-be-here"],
        r"--out: cannot write in '/proc/fepg-cannot-be-here'",
        id="out-under-proc",
    ),
    pytest.param(
        lambda tmp: ["demo", "--out", a_file(tmp) + "/sub"],
        r"--out: cannot write in '.*taken/sub'",
        id="out-under-a-file",
    ),
]


@pytest.mark.parametrize(("args", "problem"), BAD_ARGUMENTS)
def test_bad_arguments_are_one_line_and_exit_2(args, problem, tmp_path):
    run = fepg(*args(tmp_path), cwd=tmp_path)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.splitlines()
    assert len(lines) == 1, run.stderr
    assert "Traceback" not in run.stderr
    assert re.search(problem, lines[0]), lines[0]
    assert lines[0].startswith("fepg")
    assert not (tmp_path / "fepg-output").exists()  # nothing is run, nothing is written


def broken_output_folder(tmp):
    """A real failure inside a run: the summary's destination is a folder, not a file."""
    out = tmp / "out"
    (out / "summary.json").mkdir(parents=True)
    return str(out)


def test_a_failed_run_is_one_line_and_exits_1(tmp_path):
    run = fepg("demo", "--out", broken_output_folder(tmp_path), *SMALL, cwd=tmp_path)
    assert run.returncode == 1, run.stderr
    lines = run.stderr.splitlines()
    assert len(lines) == 1, run.stderr
    assert "Traceback" not in run.stderr
    assert "summary.json" in lines[0] and "--debug" in lines[0]
    # the plot written before the failure is whole, and no temporary file is left
    assert (tmp_path / "out" / "demo.png").stat().st_size > 1000
    assert not list((tmp_path / "out").glob(".*.tmp"))


@pytest.mark.parametrize("where", ["before", "after"])
def test_debug_shows_the_traceback_of_a_failed_run(where, tmp_path):
    out = ["--out", broken_output_folder(tmp_path), *SMALL]
    args = ["--debug", "demo", *out] if where == "before" else ["demo", "--debug", *out]
    run = fepg(*args, cwd=tmp_path)
    assert run.returncode == 1
    assert "Traceback (most recent call last)" in run.stderr
    assert "summary.json" in run.stderr.splitlines()[-1]
