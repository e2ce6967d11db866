"""Output folders and files of the command line: one run at a time per folder (its lock,
``.fepg-run.lock``, holding the owner's pid; a stale one taken over), the temporaries of a
killed run removed, every output written through the atomic writer, and a failed write
(a full disk) naming its file."""

import errno
import os
import re
import signal
import subprocess
import sys
import time

import pytest

from fepg.sde import files as fepg_files

LOCK = ".fepg-run.lock"


def fepg(*args, cwd, wait=True):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    env["MPLBACKEND"] = "Agg"
    command = [sys.executable, "-m", "fepg", *args]
    if not wait:
        return subprocess.Popen(command, cwd=cwd, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)  # fmt: skip
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=300)  # fmt: skip


def usage_line(run):
    assert run.returncode == 2, (run.stdout, run.stderr)
    lines = run.stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in run.stderr, run.stderr
    return lines[0]


@pytest.fixture
def live_pid():
    """The pid of a process that runs for the test."""
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    yield proc.pid
    proc.kill()
    proc.wait()


def dead_pid():
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()  # reaped: os.kill(pid, 0) raises ProcessLookupError
    return proc.pid


RUN = ("run", "via-point", "--method", "pibb", "--rollouts", "10")
COMPARE = ("compare", "via-point", "--methods", "pibb", "--seeds", "1", "--rollouts", "10")


@pytest.mark.parametrize("command", [RUN, COMPARE], ids=["run", "compare"])
def test_a_folder_with_a_live_owner_is_refused_naming_it_and_the_pid(command, live_pid, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / LOCK).write_text(f"{live_pid}\n")
    stale = out / ".history.json.abcd1234.tmp"
    stale.write_bytes(b"{")
    line = usage_line(fepg(*command, "--out", str(out), cwd=tmp_path))
    assert re.search(rf"--out {re.escape(str(out))}: the folder is in use by another fepg run "
                     rf"\(pid {live_pid}", line), line  # fmt: skip
    assert (out / LOCK).read_text() == f"{live_pid}\n"  # the owner's lock is left alone
    assert stale.exists()  # and so are its temporaries
    assert sorted(p.name for p in out.iterdir()) == sorted([LOCK, stale.name])


@pytest.mark.parametrize("command", [RUN, COMPARE], ids=["run", "compare"])
def test_a_stale_lock_is_taken_over_and_killed_runs_temporaries_removed(command, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    pid = dead_pid()
    (out / LOCK).write_text(f"{pid}\n")
    temporaries = [out / ".history.json.k9k9k9k9.tmp", out / ".curves.png.a1b2c3d4.tmp",
                   out / ".checkpoint.npz.zz_zz_zz.tmp"]  # fmt: skip
    for path in temporaries:
        path.write_bytes(b"half")
    keep = out / "notes.tmp"  # not a temporary of the atomic writer
    keep.write_text("mine")
    run = fepg(*command, "--out", str(out), cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert re.search(rf"taking over the stale lock .*{LOCK} \(it names pid {pid}, which is not "
                     "running\\)", run.stderr), run.stderr  # fmt: skip
    assert "removed 3 temporary file(s)" in run.stderr
    assert not any(p.exists() for p in temporaries) and keep.read_text() == "mine"
    assert not (out / LOCK).exists()  # released at the end
    assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp") and p != keep]


def test_the_lock_is_released_when_the_run_fails(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "checkpoint.npz").write_bytes(b"not an archive")
    run = fepg("run", "via-point", "--out", str(out), "--resume", cwd=tmp_path)
    assert run.returncode == 1 and "checkpoint.npz is not an .npz archive" in run.stderr
    assert not (out / LOCK).exists()


def test_a_second_run_is_refused_while_the_first_runs_and_sigterm_releases(tmp_path):
    out = tmp_path / "out"
    first = fepg("run", "arm", "--steps", "200000", "--out", str(out), cwd=tmp_path, wait=False)
    try:
        for _ in range(600):
            if (out / LOCK).exists() and (out / LOCK).read_text().strip():
                break
            time.sleep(0.05)
        assert (out / LOCK).read_text().strip() == str(first.pid)
        line = usage_line(fepg(*RUN, "--out", str(out), cwd=tmp_path))
        assert f"(pid {first.pid}" in line and str(out) in line
    finally:
        first.send_signal(signal.SIGTERM)
        first.communicate(timeout=60)
    assert first.returncode != 0
    assert not (out / LOCK).exists()  # SIGTERM ends it through its finally blocks


def test_out_empty_is_refused(tmp_path):
    line = usage_line(fepg(*RUN, "--out", "", cwd=tmp_path))
    assert re.search(r"--out: expected a folder name, got ''", line), line
    assert not any(tmp_path.iterdir())


def spy_on_replace(monkeypatch):
    """Record every file renamed into place (how the atomic writer finishes a file)."""
    targets = []
    real = os.replace

    def replace(src, dst, *args, **kwargs):
        targets.append(os.path.basename(os.fspath(dst)))
        return real(src, dst, *args, **kwargs)

    monkeypatch.setattr(os, "replace", replace)
    return targets


def test_every_output_of_run_and_compare_goes_through_the_atomic_writer(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    from fepg.cli import main

    written = spy_on_replace(monkeypatch)
    assert main([*RUN, "--out", str(tmp_path / "run")]) == 0
    outputs = {p.name for p in (tmp_path / "run").iterdir()}
    assert outputs >= {"curve.png", "trajectories.png", "history.json", "history.csv",
                       "theta.npz"}  # fmt: skip
    assert outputs <= set(written), outputs - set(written)
    written.clear()
    assert main([*COMPARE, "--out", str(tmp_path / "compare")]) == 0
    outputs = {p.name for p in (tmp_path / "compare").iterdir()}
    assert outputs == {"table.md", "table.csv", "curves.png"}, outputs
    assert outputs <= set(written), outputs - set(written)


@pytest.mark.parametrize(
    ("exc", "where"),
    [(OSError(errno.ENOSPC, "No space left on device"), "block"),
     (OSError(errno.ENOSPC, "No space left on device"), "fsync"),
     (PermissionError(errno.EACCES, "Permission denied"), "replace"),
     (OSError(errno.EIO, "Input/output error"), "block")],
    ids=["disk-full-writing", "disk-full-fsync", "permission-rename", "io-error"],
)  # fmt: skip
def test_a_failed_atomic_write_names_the_file_and_keeps_errno_and_type(exc, where, tmp_path,
                                                                       monkeypatch):  # fmt: skip
    target = tmp_path / "table.md"
    target.write_text("old")

    def fail(*args, **kwargs):
        raise exc

    if where != "block":
        monkeypatch.setattr(fepg_files.os, where, fail)
    with pytest.raises(type(exc)) as caught, fepg_files.atomic_file(target) as fh:
        fh.write(b"new")
        if where == "block":
            raise exc
    monkeypatch.undo()
    assert caught.value.errno == exc.errno
    assert str(target) in str(caught.value) and exc.strerror in str(caught.value)
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.md"]


def test_a_disk_full_while_writing_an_archive_names_it(tmp_path, monkeypatch):
    def savez(file, **arrays):
        file.write(b"PK\x03\x04")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(fepg_files.np, "savez", savez)
    with pytest.raises(OSError, match=rf"{re.escape(str(tmp_path / 'theta.npz'))}: No space"):
        fepg_files.write_npz(tmp_path / "theta", {"theta": fepg_files.np.zeros(3)}, kind="theta")


# -- the library: two runs on one checkpoint ----------------------------------------------


def _lq_run(path, budget=40):
    from fepg.tasks import linear_quadratic_task
    from fepg.train import PIBB, optimize

    return optimize(PIBB([0.0], 1.0, n_rollouts=10, seed=1), linear_quadratic_task(),
                    max_rollouts=budget, seed=3, checkpoint=path)  # fmt: skip


def test_a_second_run_on_a_checkpoint_a_live_run_holds_is_refused(tmp_path):
    import subprocess
    import sys

    from fepg.tasks import arm_tracking
    from fepg.train import RecedingHorizon, run_online

    path = tmp_path / "c.npz"
    owner = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / "c.npz.lock").write_text(f"{owner.pid}\n")
        with pytest.raises(
            RuntimeError, match=rf"checkpoint .*c\.npz: in use by another run \(pid {owner.pid}"
        ):
            _lq_run(path)
        task = arm_tracking()
        with pytest.raises(RuntimeError, match=r"in use by another run"):
            run_online(RecedingHorizon(task.signed_derivative(), step_size=0.4), task,
                       task.theta0, n_steps=20, seed=0, checkpoint=path)  # fmt: skip
        assert not path.exists()  # nothing was written
    finally:
        owner.kill()
        owner.wait()


def test_a_stale_checkpoint_lock_is_taken_over_and_released(tmp_path):
    import subprocess
    import sys

    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    path = tmp_path / "c.npz"
    (tmp_path / "c.npz.lock").write_text(f"{gone.pid}\n")
    result = _lq_run(path)
    assert result.n_updates == 4 and path.exists()
    assert not (tmp_path / "c.npz.lock").exists()  # released when the run ended
    again = _lq_run(path, budget=60)  # and the next run takes it again
    assert again.n_updates == 6
