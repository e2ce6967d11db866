"""Kill-safety: a save interrupted half-way leaves the previous file whole, and no temporary file.

The writer is made to fail after it has written part of the archive (``numpy.savez``
replaced by one that writes some bytes, then raises, as a full disk or a Ctrl-C would);
the previous file must still load, unchanged, and the folder must hold nothing else.
"""

import numpy as np
import pytest

from fepg.gradients import FreeEnergy
from fepg.sde import JumpDiffusion, Paths, simulate
from fepg.sde import files as fepg_files
from fepg.tasks import via_point_task
from fepg.train import train

T = np.linspace(0.0, 1.0, 11)


def break_savez(monkeypatch, exc):
    """Make every archive write stop half-way with ``exc``."""

    def savez(file, **arrays):
        file.write(b"PK\x03\x04" + b"\0" * 512)  # the start of a zip, then nothing
        raise exc

    monkeypatch.setattr(fepg_files.np, "savez", savez)


def updates(n):
    """A run of n updates (train has no n_updates: a callback stops it)."""
    return {"max_rollouts": 10**6, "callback": lambda update, theta, record: update >= n}


def assert_only(folder, *names):
    assert sorted(p.name for p in folder.iterdir()) == sorted(names)


@pytest.mark.parametrize("exc", [OSError(28, "No space left on device"), KeyboardInterrupt()])
def test_an_interrupted_paths_save_keeps_the_old_file(tmp_path, monkeypatch, exc):
    model = JumpDiffusion(lambda t, x: -x, 0.5 * np.eye(1), noise="additive")
    old = simulate(model, [1.0], T, 4, seed=0)
    old.save(tmp_path / "run")
    before = (tmp_path / "run.npz").read_bytes()

    break_savez(monkeypatch, exc)
    with pytest.raises(type(exc)):
        simulate(model, [2.0], T, 4, seed=1).save(tmp_path / "run")
    monkeypatch.undo()

    assert (tmp_path / "run.npz").read_bytes() == before
    back = Paths.load(tmp_path / "run")
    np.testing.assert_array_equal(back.x, old.x)
    np.testing.assert_array_equal(back.dW, old.dW)
    assert_only(tmp_path, "run.npz")


@pytest.mark.parametrize("exc", [OSError(28, "No space left on device"), KeyboardInterrupt()])
def test_an_interrupted_checkpoint_keeps_the_previous_update(tmp_path, monkeypatch, exc):
    task, theta0, path = via_point_task(n_rollouts=4), np.zeros(10), tmp_path / "ck"
    first = train(FreeEnergy(), task, theta0, checkpoint=path, seed=3, **updates(1))
    before = fepg_files.read_npz(path, kind="checkpoint")

    break_savez(monkeypatch, exc)
    # update 2 is computed, its checkpoint write fails
    if isinstance(exc, KeyboardInterrupt):  # optimize ends the run: stopped "interrupted"
        result = train(FreeEnergy(), task, theta0, checkpoint=path, seed=3, **updates(2))
        assert result.stopped == "interrupted"
    else:
        with pytest.raises(type(exc)):
            train(FreeEnergy(), task, theta0, checkpoint=path, seed=3, **updates(2))
    monkeypatch.undo()

    after = fepg_files.read_npz(path, kind="checkpoint")
    assert after.keys() == before.keys()
    for key in before:
        np.testing.assert_array_equal(after[key], before[key])
    assert_only(tmp_path, "ck.npz")
    # and it resumes: the run continues from update 1 as if nothing had happened
    resumed = train(FreeEnergy(), task, theta0, checkpoint=path, seed=3, **updates(2))
    straight = train(FreeEnergy(), task, theta0, seed=3, **updates(2))
    assert resumed.n_updates == straight.n_updates == 2
    np.testing.assert_array_equal(resumed.thetas[:2], first.thetas)
    np.testing.assert_array_equal(resumed.thetas, straight.thetas)


def test_atomic_file_keeps_the_old_bytes_when_the_block_raises(tmp_path):
    target = tmp_path / "summary.json"
    target.write_text('{"old": true}')
    with pytest.raises(RuntimeError), fepg_files.atomic_file(target) as fh:
        fh.write(b'{"new": ')
        raise RuntimeError("killed")
    assert target.read_text() == '{"old": true}'
    assert_only(tmp_path, "summary.json")
    with fepg_files.atomic_file(target) as fh:
        fh.write(b'{"new": true}')
    assert target.read_text() == '{"new": true}'
    assert_only(tmp_path, "summary.json")
