"""What every command shares: argument types, usage errors, atomic figure and JSON files,
the lock of an output folder and the clean-up of the temporaries a killed run left."""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import os
import re
import shutil
import signal
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import NoReturn

import numpy as np

from fepg.sde.files import LockHeldError, atomic_file, pid_lock

__all__ = [
    "LOCK_NAME",
    "Parser",
    "UsageError",
    "count",
    "folder_lock",
    "machine_memory",
    "remove_temporaries",
    "save_figure",
    "writable_folder",
    "write_csv",
    "write_json",
]


class UsageError(Exception):
    """Arguments that parse but do not fit together (printed as a usage error, exit 2)."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit status 2 (no usage dump)."""

    def error(self, message: str) -> NoReturn:
        """Print ``message`` as one line naming the problem and exit with status 2.

        Parameters
        ----------
        message : str
            What is wrong.
        """
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def count(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer >= ``minimum``.

    Parameters
    ----------
    minimum : int

    Returns
    -------
    callable
        ``parse(text) -> int``, raising ``argparse.ArgumentTypeError``.
    """

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value

    return parse


def writable_folder(text: str) -> Path:
    """An argparse type: a folder that exists or can be made, and can be written in.

    Parameters
    ----------
    text : str

    Returns
    -------
    Path
    """
    if not text.strip():
        raise argparse.ArgumentTypeError(f"expected a folder name, got {text!r}")
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"cannot write in {text!r}: {exc.strerror}") from None
    return path


def save_figure(fig, path: Path, dpi: int = 110) -> None:
    """Write a figure as PNG atomically (an interrupted run leaves the old file) and close it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : Path
    dpi : int
    """
    import matplotlib.pyplot as plt

    try:
        with atomic_file(path) as fh:
            fig.savefig(fh, format="png", dpi=dpi)
    finally:
        plt.close(fig)


def _plain(value):
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if np.isfinite(value) else None  # JSON has no NaN or inf
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def write_json(path: Path, data: dict) -> None:
    """Write ``data`` as indented JSON atomically (NaN and inf as null).

    Parameters
    ----------
    path : Path
    data : dict
        Numbers, strings, lists, arrays and dicts of them.
    """
    with atomic_file(path) as fh:
        fh.write(json.dumps(_plain(data), indent=2, allow_nan=False).encode())


def write_csv(path: Path, columns: dict[str, np.ndarray]) -> None:
    """Write equal-length columns as CSV with a header row, atomically.

    Parameters
    ----------
    path : Path
    columns : dict of str to array_like, each of shape (U,)
    """
    names = list(columns)
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(names)
    for row in zip(*(np.asarray(columns[n]).tolist() for n in names), strict=True):
        writer.writerow([repr(v) if isinstance(v, float) else v for v in row])
    with atomic_file(path) as fh:
        fh.write(text.getvalue().encode())


LOCK_NAME = ".fepg-run.lock"
"""The lock file of an output folder: the pid of the ``fepg run`` or ``fepg compare`` that
writes in it."""

_TEMPORARY = re.compile(r"^\..+\.[A-Za-z0-9_]{8}\.tmp$")
"""The names :func:`fepg.sde.files.atomic_file` writes to (``.NAME.XXXXXXXX.tmp``)."""


@contextlib.contextmanager
def folder_lock(folder: Path) -> Iterator[Path]:
    """Hold ``folder``'s lock (:data:`LOCK_NAME`, holding this pid) while the block runs.

    The file is made with ``O_CREAT | O_EXCL``; it is removed when the block ends, on an
    error, on Ctrl-C and on SIGTERM too (a kill -9 leaves it: the next run takes it over,
    its pid being gone, with a note on stderr).

    Parameters
    ----------
    folder : Path
        The output folder (``--out``), which exists.

    Yields
    ------
    Path
        The lock file.

    Raises
    ------
    UsageError
        Another live process holds the lock (named by folder and pid).
    """
    lock = folder / LOCK_NAME

    def note(path: Path, pid: int | None) -> None:
        who = "names no process" if pid is None else f"names pid {pid}, which is not running"
        print(f"fepg: note: taking over the stale lock {path} (it {who})", file=sys.stderr)

    with contextlib.ExitStack() as stack:
        try:
            stack.enter_context(pid_lock(lock, on_stale=note))
        except LockHeldError as exc:
            raise UsageError(
                f"--out {folder}: the folder is in use by another fepg run (pid {exc.pid}, "
                f"lock file {LOCK_NAME}); wait for it to end or give another --out"
            ) from None
        except OSError as exc:
            raise UsageError(f"--out {folder}: cannot make the lock: {exc}") from None
        stack.callback(_exit_on_sigterm())  # put SIGTERM's action back before unlocking
        yield lock


def _exit_on_sigterm() -> Callable[[], None]:
    """Make SIGTERM end the process through the ``finally`` blocks (SystemExit 143) while
    the lock is held, when this is the main thread and SIGTERM has its default action;
    returns what puts the previous action back."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        return lambda: None

    def terminate(signum, frame):
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, terminate)
    return lambda: signal.signal(signal.SIGTERM, signal.SIG_DFL)


def remove_temporaries(folder: Path) -> list[Path]:
    """Remove the temporaries of :func:`fepg.sde.files.atomic_file` a killed run left.

    Call it only with the folder's lock held (:func:`folder_lock`): no live writer of
    fepg is then writing them.

    Parameters
    ----------
    folder : Path

    Returns
    -------
    list of Path
        What was removed (a note on stderr names how many).
    """
    removed = []
    for entry in sorted(folder.iterdir()):
        if not _TEMPORARY.match(entry.name):
            continue
        with contextlib.suppress(FileNotFoundError):
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
            removed.append(entry)
    if removed:
        print(
            f"fepg: note: removed {len(removed)} temporary file(s) an interrupted run left in "
            f"{folder}: {', '.join(p.name for p in removed[:5])}"
            + (", ..." if len(removed) > 5 else ""),
            file=sys.stderr,
        )
    return removed


def machine_memory() -> int | None:
    """The machine's physical memory in bytes, or None where the system does not say.

    Returns
    -------
    int or None
    """
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):
        return None
