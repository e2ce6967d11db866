"""``fepg run`` on a user's own task factory (``file.py:function``, ``file.py``,
``module:function``), in process: the run is :func:`fepg.train.optimize`'s with the same
method and seed, bit for bit; the outputs are written; ``--resume`` after an interrupted
run gives the uninterrupted run; misuse is one line and exit status 2."""

import json
import re
import runpy

import numpy as np
import pytest

from fepg.cli import main
from fepg.gradients import FreeEnergy
from fepg.sde.files import read_npz
from fepg.train import CEM, PI2, PIBB, GradientDescent, LineSearch, optimize

QUADRATIC = '''
import os

import numpy as np

from fepg.tasks import ParameterRollouts


class NoisyQuadratic:
    """|θ − 1|² plus a little noise, one rollout per row; interrupted (Ctrl-C) after
    $FEPG_TEST_INTERRUPT_AFTER answers when that is set."""

    requests = (ParameterRollouts,)
    n_params = 3

    def __init__(self):
        self.answers = 0

    def costs(self, thetas, seed):
        self.answers += 1
        stop = os.environ.get("FEPG_TEST_INTERRUPT_AFTER")
        if stop is not None and self.answers > int(stop):
            raise KeyboardInterrupt
        noise = np.random.default_rng(seed).standard_normal(len(thetas))
        return np.sum((thetas - 1.0) ** 2, axis=1) + 0.01 * noise

    def noiseless_cost(self, theta):
        return float(np.sum((np.asarray(theta) - 1.0) ** 2))


class Bare:
    """Sampled costs only: no noiseless cost, no metric."""

    requests = (ParameterRollouts,)
    n_params = 2

    def costs(self, thetas, seed):
        noise = np.random.default_rng(seed).standard_normal(len(thetas))
        return np.sum(thetas**2, axis=1) + 1.0 + 0.1 * noise


def task():
    return NoisyQuadratic()


def bare():
    return Bare()


def needs_an_argument(scale):
    return NoisyQuadratic()


def not_a_task():
    return 42


def without_n_params():
    task = Bare()
    task.n_params = None
    return task
'''

PRIMITIVE = '''
import numpy as np

from fepg.primitives import PointAttractor
from fepg.tasks import PrimitiveTask


def make_task():
    """A point attractor through y(0.5 s) = 0.3, with a per-step cost for PI2."""
    primitive = PointAttractor(5, tau=1.0, goal=1.0, start=0.0, exploration=5.0)
    t = np.linspace(0.0, 1.0, 51)
    y = primitive.y_index.start

    def state_cost(paths):
        return 100.0 * (paths.x[:, 25, y] - 0.3) ** 2

    def step_cost(paths):
        out = np.zeros((paths.x.shape[0], t.size - 1))
        out[:, 24] = state_cost(paths)
        return out

    return PrimitiveTask(primitive, t, state_cost, control_weight=1e-6, n_rollouts=10,
                         name="user via point", step_cost=step_cost)
'''


@pytest.fixture
def files(tmp_path):
    (tmp_path / "quadratic.py").write_text(QUADRATIC)
    (tmp_path / "primitive.py").write_text(PRIMITIVE)
    return tmp_path


def factory(path, name):
    """The factory itself, from its file (what the user would call from Python)."""
    return runpy.run_path(str(path))[name]


def run(*args):
    assert main(["run", *map(str, args)]) == 0


def usage_error(capsys, *args):
    """The one line a usage error prints, checking its exit status 2."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as caught:
        main(["run", *map(str, args)])
    assert caught.value.code == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and "Traceback" not in lines[0], lines
    return lines[0]


def same_as(out, result):
    """The run written in ``out`` is ``result``, bit for bit (wall times apart)."""
    record = json.loads((out / "history.json").read_text())
    # the loop's per-step columns and wall times are not written (as for a shipped task)
    kept = {k for k in result.history if k != "seconds" and not k.startswith("step_")}
    assert set(record["history"]) == kept
    for key, column in record["history"].items():
        got = np.array([np.nan if v is None else v for v in column], dtype=float)
        np.testing.assert_array_equal(got, result.history[key], err_msg=key)
    theta = read_npz(out / "theta.npz", kind="theta")
    np.testing.assert_array_equal(theta["theta"], result.theta)
    np.testing.assert_array_equal(theta["theta0"], result.thetas[0])
    assert record["updates"] == result.n_updates >= 1
    return record


def test_a_file_factory_runs_pibb_as_optimize_does(files, capsys):
    out = files / "out"
    out.mkdir()
    (out / "trajectories.png").write_bytes(b"an earlier run's figure")
    run(files / "quadratic.py:task", "--method", "pibb", "--rollouts", 60, "--seed", 3,
        "--out", out)  # fmt: skip
    stdout = capsys.readouterr().out
    task = factory(files / "quadratic.py", "task")()
    result = optimize(PIBB(np.zeros(3), 1.0, seed=3), task, max_rollouts=60, seed=3)
    record = same_as(out, result)
    assert {p.name for p in out.iterdir()} == {
        "curve.png", "history.json", "history.csv", "theta.npz", "checkpoint.npz",
    }  # fmt: skip
    assert (out / "curve.png").read_bytes()[:4] == b"\x89PNG"
    assert record["method"] == "pibb" and record["used"] == 60 and record["seed"] == 3
    assert record["factory"] == f"{files / 'quadratic.py'}:task"
    assert record["curve"] == "noiseless cost (task.noiseless_cost)"
    assert record["settings"]["exploration"] == 1.0 and record["settings"]["n_rollouts"] == 10
    assert record["initial_metric"] == task.noiseless_cost(np.zeros(3)) == 3.0
    assert record["final_metric"] == result.costs[-1] < 0.3
    assert "no trajectories.png: fepg has no generic plot of a NoisyQuadratic" in stdout
    assert len((out / "history.csv").read_text().splitlines()) == result.n_updates + 1


def test_set_changes_the_settings_and_a_bare_task_plots_its_sampled_costs(files):
    out = files / "out"
    run(files / "quadratic.py:bare", "--method", "cem", "--set", "exploration=0.5",
        "--set", "n_rollouts=6", "--set", "elite_fraction=0.5", "--rollouts", 36,
        "--out", out)  # fmt: skip
    task = factory(files / "quadratic.py", "bare")()
    method = CEM(np.zeros(2), 0.5, n_rollouts=6, elite_fraction=0.5, seed=0)
    result = optimize(method, task, max_rollouts=36, seed=0)
    record = same_as(out, result)
    assert record["curve"] == "mean sampled cost of an update's rollouts (no task.noiseless_cost)"
    assert record["initial_metric"] == result.history["mean_cost"][0]
    assert record["settings"]["elite_fraction"] == 0.5


def test_a_primitive_task_runs_its_default_line_search_and_pi2(files, capsys):
    spec = files / "primitive.py:make_task"
    make = factory(files / "primitive.py", "make_task")
    run(spec, "--rollouts", 40, "--out", files / "fe")
    record = json.loads((files / "fe" / "history.json").read_text())
    assert record["method"] == "free-energy-line-search"  # the default: it answers both
    task = make()
    method = GradientDescent(FreeEnergy(), np.zeros(5), n_rollouts=10, step=LineSearch())
    same_as(files / "fe", optimize(method, task, max_rollouts=40, seed=0))
    assert (files / "fe" / "trajectories.png").read_bytes()[:4] == b"\x89PNG"
    assert record["curve"] == "noiseless metric (task.noiseless_metric)"
    run(spec, "--method", "pi2", "--rollouts", 30, "--seed", 1, "--out", files / "pi2")
    task = make()
    result = optimize(PI2(np.zeros(5), 1.0, task.n_steps, seed=1), task, max_rollouts=30, seed=1)
    same_as(files / "pi2", result)
    assert "trajectories.png" in capsys.readouterr().out


def test_the_module_form(files, monkeypatch):
    # a module importable as "<name>" (here from tmp_path on sys.path), and a bare file
    name = "fepg_test_" + re.sub(r"\W", "_", files.name)
    (files / f"{name}.py").write_text(QUADRATIC)
    monkeypatch.syspath_prepend(str(files))
    monkeypatch.delitem(__import__("sys").modules, name, raising=False)
    run(f"{name}:task", "--method", "pibb", "--rollouts", 30, "--out", files / "module")
    run(files / "quadratic.py", "--method", "pibb", "--rollouts", 30, "--out", files / "file")
    a, b = (json.loads((files / d / "history.json").read_text()) for d in ("module", "file"))
    assert a["factory"] == f"{name}:task" and b["factory"] == f"{files / 'quadratic.py'}:task"
    assert a["history"] == b["history"] and a["theta"] == b["theta"]


def test_resume_after_an_interrupted_run_is_the_uninterrupted_run(files, monkeypatch, capsys):
    spec, base = files / "quadratic.py:task", ("--method", "pibb", "--rollouts", 80)
    monkeypatch.setenv("FEPG_TEST_INTERRUPT_AFTER", "3")  # Ctrl-C at the 4th update
    run(spec, *base, "--out", files / "out")
    first = json.loads((files / "out" / "history.json").read_text())
    assert first["stopped"] == "interrupted" and first["updates"] == 3 and first["used"] == 30
    assert "--resume continues it" in capsys.readouterr().out
    monkeypatch.delenv("FEPG_TEST_INTERRUPT_AFTER")
    run(spec, *base, "--out", files / "out", "--resume")
    assert "resumed from the checkpoint" in capsys.readouterr().out
    run(spec, *base, "--out", files / "whole")
    text = (files / "out" / "history.json").read_text()
    assert text == (files / "whole" / "history.json").read_text()
    assert json.loads(text)["stopped"] == "budget"
    a, b = (read_npz(files / d / "theta.npz", kind="theta") for d in ("out", "whole"))
    np.testing.assert_array_equal(a["theta"], b["theta"])
    # and to a larger budget than the first run's: the run to that budget
    run(spec, "--method", "pibb", "--rollouts", 120, "--out", files / "out", "--resume")
    task = factory(files / "quadratic.py", "task")()
    same_as(files / "out", optimize(PIBB(np.zeros(3), 1.0, seed=0), task, max_rollouts=120,
                                    seed=0))  # fmt: skip


MISUSE = [
    (["no_such_module_for_fepg:task"], r"no module named 'no_such_module_for_fepg'"),
    (["{dir}/missing.py"], r"missing\.py is not a file"),
    (["{dir}/quadratic.py:nope"], r"quadratic\.py has no attribute 'nope'"),
    (["{dir}/quadratic.py:needs_an_argument"],
     r"must be callable with no argument: missing a required argument: 'scale'"),
    (["{dir}/quadratic.py:not_a_task"], r"did not return a task: int declares no requests"),
    (["{dir}/quadratic.py:without_n_params"],
     r"did not return a task: Bare has no integer n_params"),
    (["{dir}/quadratic.py", "--method", "free-energy-line-search"],
     r"--method free-energy-line-search cannot run on .*quadratic\.py: free energy, line search "
     r"asks for NoisyRollouts \(task\.rollouts\), NoiselessCosts \(task\.noiseless_cost\), which "
     r"the NoisyQuadratic task does not answer \(it answers ParameterRollouts\); methods it can "
     r"run: pibb, cem"),
    (["{dir}/quadratic.py", "--method", "pi2"],
     r"PI2 asks for StepRollouts \(task\.step_rollouts\)"),
    (["{dir}/quadratic.py", "--method", "sgd"], r"--method: 'sgd' is not a method for a user task"),
    (["{dir}/quadratic.py", "--method", "pibb", "--set", "sigma=2"],
     r"--set sigma: not a setting of pibb; its settings: exploration, n_rollouts, eliteness"),
    (["{dir}/quadratic.py", "--method", "pibb", "--set", "exploration"],
     r"--set expects KEY=VALUE, got 'exploration'"),
    (["{dir}/quadratic.py", "--method", "pibb", "--set", "exploration=-1"],
     r"--method pibb on .* \(--set exploration\): exploration must be > 0"),
    (["{dir}/quadratic.py", "--method", "pgpe"],
     r"--method pgpe on a user task needs --set step_size"),
    (["{dir}/quadratic.py", "--rollouts", "5"],
     r"--rollouts 5 buys no update of pibb on .*: one update needs 10 rollouts"),
    (["{dir}/quadratic.py", "--steps", "50"], r"--steps does not apply to pibb on .*quadratic\.py"),
    (["{dir}/quadratic.py", "--workers", "2"],
     r"--workers/--scheduler do not apply to fepg run on a user task"),
    (["via-point", "--set", "rho=2"], r"--set applies to a user task"),
    (["via_point"], r"unknown task 'via_point'; tasks: .*, or a task factory of your own"),
]  # fmt: skip


@pytest.mark.parametrize(("args", "message"), MISUSE, ids=lambda a: None)
def test_misuse_is_one_line_and_exit_status_2(args, message, files, capsys):
    out = files / "out"
    line = usage_error(capsys, *[a.format(dir=files) for a in args], "--out", out)
    assert re.search(message, line), line
    assert not (out / "history.json").exists()


def test_resume_with_another_task_or_setting_is_refused(files, capsys):
    out = files / "out"
    run(files / "quadratic.py:task", "--method", "pibb", "--rollouts", 30, "--out", out)
    line = usage_error(capsys, files / "quadratic.py:bare", "--method", "pibb", "--rollouts", 60,
                       "--out", out, "--resume")  # fmt: skip
    pattern = (r"--resume: the checkpoint .* was written for another task \(factory: "
               r"'.*quadratic\.py:task' there, '.*quadratic\.py:bare' here")  # fmt: skip
    assert re.search(pattern, line), line
    line = usage_error(capsys, files / "quadratic.py:task", "--method", "pibb", "--set",
                       "decay=0.5", "--rollouts", 60, "--out", out, "--resume")  # fmt: skip
    assert "was written by another method or setting" in line and "decay=0.5," in line
    line = usage_error(capsys, files / "quadratic.py:task", "--method", "cem", "--rollouts", 60,
                       "--out", out, "--resume")  # fmt: skip
    assert "another method or setting (PIBB(" in line and "CEM(" in line
    # a task of the same class and settings from another file is another task too
    (files / "copy.py").write_text(QUADRATIC)
    line = usage_error(capsys, files / "copy.py:task", "--method", "pibb", "--rollouts", 60,
                       "--out", out, "--resume")  # fmt: skip
    assert "written for another task" in line and "copy.py:task' here" in line


def test_list_says_a_factory_can_be_given(capsys):
    assert main(["list"]) == 0
    text = capsys.readouterr().out
    assert "your own task: TASK = module:function, path/to/file.py:function" in text
    assert "pibb, cem, cmaes, reps, power, pgpe (--set step_size=VALUE): ParameterRollouts" in text
    assert "pi2: StepRollouts" in text
