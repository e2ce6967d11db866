"""``Paths.load`` refuses a file that disagrees with itself or is not a file: each malformed
file below raises ``FileFormatError`` naming the file and the array or field, within a
second (a folder, a FIFO, a link to a FIFO; a header whose shape the file cannot hold; jump
events that are not the counts of ``dN``; flags that are not the states' ...)."""

from __future__ import annotations

import io
import os
import re
import subprocess
import sys
import time
import zipfile

import numpy as np
import pytest

from fepg.sde import Paths, simulate
from fepg.sde.examples import merton_jump_diffusion
from fepg.sde.files import FileFormatError, read_npz, write_npz

GRID = np.linspace(0.0, 1.0, 21)
MODEL = merton_jump_diffusion(0.05, 0.2, 3.0, 0.0, 0.1)


def entries(**options):
    """The arrays of a saved simulation of 4 jump-diffusion paths (15 jumps)."""
    return simulate(MODEL, [1.0], GRID, 4, seed=0, on_nonfinite="flag", **options)


def arrays_of(tmp, paths):
    paths.save(tmp / "good")
    return read_npz(tmp / "good", kind="paths")


def refused(file, field, budget=1.0):
    tic = time.perf_counter()
    with pytest.raises(FileFormatError) as info:
        Paths.load(file)
    assert time.perf_counter() - tic < budget
    message = str(info.value)
    assert str(file) in message or str(file) + ".npz" in message, message
    assert re.search(field, message), message


# -- each edit: (change the arrays, the array or field the message names) ---------------------


def _negative_count(d):
    dn = d["noise/dN"].copy()
    dn[0, 0, 0] = -1
    dn[0, 1, 0] += 1  # the total is the events' still
    d["noise/dN"] = dn
    return r"noise\.dN"


def _event_dropped(d):
    for f in ("path", "step", "counter", "time", "mark", "w_offset"):
        d[f"events/{f}"] = d[f"events/{f}"][1:]
    return r"events .*noise\.dN"


def _event_moved(d):  # to another step, its time with it: the counts disagree
    step, times = d["events/step"].copy(), d["events/time"].copy()
    new = (step[0] + 1) % (GRID.size - 1)
    step[0], times[0] = new, GRID[new]
    d["events/step"], d["events/time"] = step, times
    return r"events .*path 0, step .*noise\.dN\[0, "


def _count_without_event(d):
    dn = d["noise/dN"].copy()
    dn[3, 19, 0] += 1
    d["noise/dN"] = dn
    return r"events hold 15 jumps, but noise\.dN counts 16"


def _time_outside_step(d):
    times = d["events/time"].copy()
    times[0] = GRID[d["events/step"][0] + 1] + 1e-3
    d["events/time"] = times
    return r"events\.time\[0\]"


def _unsorted(d):
    order = np.arange(d["events/path"].size)
    order[[0, 1]] = order[[1, 0]]
    for f in ("path", "step", "counter", "time", "mark", "w_offset"):
        d[f"events/{f}"] = d[f"events/{f}"][order]
    return r"events must be sorted"


def _mark_nan(d):
    marks = d["events/mark"].copy()
    marks[2] = np.nan
    d["events/mark"] = marks
    return r"events\.time and events\.mark"


def _offset_inf(d):
    w = d["events/w_offset"].copy()
    w[0, 0] = np.inf
    d["events/w_offset"] = w
    return r"events\.w_offset"


def _dw_nan(d):
    dw = d["noise/dW"].copy()
    dw[1, 4, 0] = np.nan
    d["noise/dW"] = dw
    return r"noise\.dW"


def _flag_on_a_finite_path(d):
    flags = d["nonfinite_step"].copy()
    flags[2] = 5
    d["nonfinite_step"] = flags
    return r"nonfinite_step\[2\] is 5, but x of path 2 is finite"


def _nan_state_unflagged(d):
    x = d["x"].copy()
    x[1, 7:] = np.nan
    d["x"] = x
    return r"x of path 1 .*nonfinite_step\[1\]"


def _nan_state_flagged_late(d):
    x, flags = d["x"].copy(), d["nonfinite_step"].copy()
    x[1, 7:] = np.nan
    flags[1] = 10
    d["x"], d["nonfinite_step"] = x, flags
    return r"x of path 1 .*grid step 7.*nonfinite_step\[1\] is 10"


def _nan_state_without_flags(d):
    x = d["x"].copy()
    x[0, -1] = np.inf
    d["x"] = x
    del d["nonfinite_step"]
    return r"x of path 0 .*no nonfinite_step"


def _flag_out_of_range(d):
    flags = d["nonfinite_step"].copy()
    flags[0] = 10**6
    d["nonfinite_step"] = flags
    return r"nonfinite_step must lie in \[-1, 20\)"


def _repeated_time(d):
    t = d["t"].copy()
    t[3] = t[2]
    d["t"] = t
    return r"\bt must be increasing"


def _controls_of_fewer_states(d):
    d["u"] = np.zeros((4, 20, 1))
    d["t"], d["x"] = d["t"][::2], d["x"][:, ::2]
    d["nonfinite_step"] = np.full(4, -1)
    return r"\bu is stored only"


EDITS = {
    f.__name__[1:]: f
    for f in (
        _negative_count,
        _event_dropped,
        _event_moved,
        _count_without_event,
        _time_outside_step,
        _unsorted,
        _mark_nan,
        _offset_inf,
        _dw_nan,
        _flag_on_a_finite_path,
        _nan_state_unflagged,
        _nan_state_flagged_late,
        _nan_state_without_flags,
        _flag_out_of_range,
        _repeated_time,
        _controls_of_fewer_states,
    )
}


@pytest.mark.parametrize("edit", EDITS)
def test_a_file_whose_arrays_disagree_is_refused_naming_the_array(tmp_path, edit):
    d = arrays_of(tmp_path, entries())
    field = EDITS[edit](d)
    file = write_npz(tmp_path / "bad", d, kind="paths")
    refused(file, rf"inconsistent Paths: .*{field}")


def test_the_intact_file_loads(tmp_path):
    paths = entries()
    back = Paths.load(write_npz(tmp_path / "ok", arrays_of(tmp_path, paths), kind="paths"))
    np.testing.assert_array_equal(back.x, paths.x)
    np.testing.assert_array_equal(back.noise.events.time, paths.noise.events.time)


# -- headers: a shape the file cannot hold is refused before anything is read ---------------


def _npy(shape, dtype="<f8", data=b""):
    out = io.BytesIO()
    header = {"descr": dtype, "fortran_order": False, "shape": shape}
    np.lib.format.write_array_header_1_0(out, header)
    return out.getvalue() + data


def archive(file, members, compression=zipfile.ZIP_STORED):
    """A Paths archive of GRID whose ``members`` (name -> .npy bytes) replace its entries."""
    good = {"t": GRID, "x": np.zeros((2, GRID.size, 1)), "grid": GRID, "method": "euler",
            "format": "fepg/paths/1"}  # fmt: skip
    with zipfile.ZipFile(file, "w", compression=compression) as z:
        for name, value in good.items():
            if name not in members:
                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.asarray(value), allow_pickle=False)
                z.writestr(f"{name}.npy", buf.getvalue())
        for name, data in members.items():
            z.writestr(f"{name}.npy", data)
    return file


@pytest.mark.parametrize(
    ("members", "field"),
    [
        ({"x": _npy((10**15, 21, 1))}, r"entry 'x' has shape \(1000000000000000, 21, 1\)"),
        ({"noise/dW": _npy((2**40, 20, 1))}, r"entry 'noise/dW' has shape"),
        ({"x": _npy((2, 10**9, 1), data=b"\0" * 64)}, r"entry 'x' has shape"),
        ({"u": _npy((2, 20, 10**10), dtype="<f8")}, r"entry 'u' has shape"),
        ({"t": _npy((10**12,), dtype="|V100")}, r"entry 't' has shape"),
    ],
    ids=["x-petabytes", "dW-huge", "x-larger-than-its-data", "u-huge", "t-huge-records"],
)
def test_a_header_the_file_cannot_hold_is_refused_before_reading(tmp_path, members, field):
    refused(archive(tmp_path / "big.npz", members), field)


def test_a_compressed_member_claiming_more_than_deflate_can_give_is_refused(tmp_path):
    file = archive(tmp_path / "bomb.npz", {"x": _npy((2, 21, 1), data=b"\0" * 336)},
                   compression=zipfile.ZIP_DEFLATED)  # fmt: skip
    data = bytearray(file.read_bytes())
    with zipfile.ZipFile(file) as z:
        info = z.getinfo("x.npy")
    # the central directory's uncompressed size of x.npy, set to 4 GB - 1
    at = data.rfind(b"PK\x01\x02", 0, data.rfind(b"x.npy"))
    data[at + 24 : at + 28] = (2**32 - 1).to_bytes(4, "little")
    assert info.compress_size < 2**20
    (tmp_path / "bomb.npz").write_bytes(bytes(data))
    refused(tmp_path / "bomb.npz", r"entry 'x' claims 4294967295 bytes")


# -- what is not a regular file ----------------------------------------------------------------


def test_a_folder_is_refused(tmp_path):
    (tmp_path / "run.npz").mkdir()
    refused(tmp_path / "run", r"run\.npz is a folder, not a regular file")


LOAD = """
import sys, time
from fepg.sde import Paths
from fepg.sde.files import FileFormatError
tic = time.perf_counter()
try:
    Paths.load(sys.argv[1])
except FileFormatError as exc:
    print("FileFormatError", time.perf_counter() - tic, exc)
"""


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
@pytest.mark.parametrize("link", [False, True], ids=["fifo", "link-to-fifo"])
def test_a_fifo_is_refused_before_it_is_opened(tmp_path, link):
    os.mkfifo(tmp_path / "pipe.npz")
    target = tmp_path / "pipe.npz"
    if link:
        (tmp_path / "link.npz").symlink_to(target)
        target = tmp_path / "link.npz"
    # in a subprocess: opening a FIFO with no writer blocks, and this test must not hang
    try:
        out = subprocess.run([sys.executable, "-c", LOAD, str(target)], capture_output=True,
                             text=True, timeout=20)  # fmt: skip
    except subprocess.TimeoutExpired:
        pytest.fail(f"Paths.load({target}) did not return")
    kind, seconds, message = out.stdout.split(" ", 2)
    assert kind == "FileFormatError", out.stdout + out.stderr
    assert float(seconds) < 1.0
    assert re.search(rf"{re.escape(str(target))} is a FIFO, not a regular file", message)


def test_a_link_to_nothing_is_not_found(tmp_path):
    (tmp_path / "gone.npz").symlink_to(tmp_path / "nowhere.npz")
    with pytest.raises(FileNotFoundError, match=r"gone\.npz"):
        Paths.load(tmp_path / "gone")
