"""fepg's files: tagged ``.npz`` archives, written atomically and read without pickle.

Every writer of fepg (:meth:`fepg.sde.Paths.save`, training checkpoints, the command
line's plots and JSON) goes through :func:`atomic_file` (:func:`write_npz` for
archives), which writes to a temporary file in the destination's folder and renames it
over the destination (``os.replace``): an interrupted save leaves the old file, or none,
never a partial one. Each archive carries a ``format`` entry
``"fepg/<kind>/<version>"``; :func:`read_npz` checks it, so a file of another kind (or
not of fepg at all) is refused by name. Every problem with a file's contents is one
error type, :class:`FileFormatError`, whose message names the file.

``save("run")`` and ``load("run")`` name the same file, ``run.npz`` (:func:`npz_path`).
"""

from __future__ import annotations

import contextlib
import math
import os
import stat
import tempfile
import time
import zipfile
from collections.abc import Callable, Iterator
from os import PathLike
from pathlib import Path
from typing import BinaryIO

import numpy as np

__all__ = [
    "FORMAT_VERSION",
    "FileFormatError",
    "LockHeldError",
    "atomic_file",
    "npz_path",
    "pid_lock",
    "read_npz",
    "write_npz",
]

FORMAT_VERSION = 1
"""Version of the archive layout written by this fepg."""


class FileFormatError(ValueError):
    """A file that is not what its reader expects: truncated, corrupted, foreign, another kind."""


def npz_path(file: str | PathLike) -> Path:
    """The file a name refers to: ``name`` as given if it ends in ``.npz``, else ``name.npz``.

    Parameters
    ----------
    file : str or path-like

    Returns
    -------
    Path
    """
    path = Path(file)
    return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")


@contextlib.contextmanager
def atomic_file(file: str | PathLike) -> Iterator[BinaryIO]:
    """A binary file to write that replaces ``file`` only once it is complete.

    The bytes go to a temporary file in ``file``'s folder, which is flushed, synced and
    renamed over ``file`` (``os.replace``) when the ``with`` block ends normally. If the
    block raises (or the process is killed), ``file`` is untouched and the temporary
    file is removed (left behind only by a kill).

    Parameters
    ----------
    file : str or path-like
        Destination, used as given.

    Yields
    ------
    file object
        Opened for writing bytes.

    Raises
    ------
    OSError
        The folder does not exist or cannot be written, or writing fails (a full disk,
        an I/O error): the same type and errno, with a message that names ``file``
        (``"<file>: No space left on device"``).
    """
    path = Path(file)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise OSError(exc.errno, f"cannot write {path}: {exc.strerror}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, _FILE_MODE)  # mkstemp makes it private; give it the usual mode
        os.replace(tmp, path)
    except OSError as exc:  # a full disk, a quota, an I/O error: say which file
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise _naming(exc, path) from exc
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _naming(exc: OSError, path: Path) -> OSError:
    """``exc`` again, of its type and errno, with a message that names ``path``."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    if str(path) in reason:
        return exc  # it names the file already
    try:
        named = type(exc)(exc.errno, f"{path}: {reason}")
    except Exception:  # a subclass with another constructor
        named = OSError(exc.errno, f"{path}: {reason}")
    if exc.errno is None:
        named = type(named)(f"{path}: {reason}")
    return named


def _umask_mode() -> int:
    """The mode ``open()`` would give a new file: 0o666 less the umask.

    Read once, at import: reading the umask means setting it, and a umask of 0 seen by
    another thread for that moment would give its new files mode 0o666.
    """
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


_FILE_MODE = _umask_mode()


def _tag(kind: str) -> str:
    return f"fepg/{kind}/{FORMAT_VERSION}"


def write_npz(file: str | PathLike, arrays: dict[str, np.ndarray], *, kind: str) -> Path:
    """Write ``arrays`` and the tag of ``kind`` to ``file`` atomically.

    Parameters
    ----------
    file : str or path-like
        Destination (``.npz`` is appended when missing).
    arrays : dict of str to ndarray
        Entries of the archive (no object arrays: they would need pickle).
    kind : str
        What the file holds (``"paths"``, ``"checkpoint"``), checked by :func:`read_npz`.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ValueError
        An array of dtype object (it could only be stored with pickle).
    OSError
        The folder does not exist or cannot be written.
    """
    path = npz_path(file)
    for name, value in arrays.items():
        if np.asarray(value).dtype == object:
            raise ValueError(f"{path}: entry {name!r} is an object array, which needs pickle")
    with atomic_file(path) as fh:
        np.savez(fh, format=np.array(_tag(kind)), **arrays)
    return path


def read_npz(
    file: str | PathLike, *, kind: str, legacy_keys: tuple[str, ...] = ()
) -> dict[str, np.ndarray]:
    """Read an archive written by :func:`write_npz` for ``kind``, without pickle.

    Parameters
    ----------
    file : str or path-like
        The file (``.npz`` is appended when missing).
    kind : str
        The kind the caller expects.
    legacy_keys : tuple of str
        The keys of the archives fepg wrote before the format tags (plain
        ``np.savez``): an archive without a tag is read when it holds all of them.

    Returns
    -------
    dict of str to ndarray
        Every entry but the tag.

    Raises
    ------
    FileNotFoundError
        No such file.
    FileFormatError
        Not a regular file (a folder, a FIFO, a device), not a zip archive (truncated,
        corrupted, text, another format), an entry whose header cannot be read or whose
        data the file cannot hold (checked before any data is read), an entry that cannot
        be read, no fepg tag, or another kind or version.
    """
    path = npz_path(file)
    _check_regular_file(path)
    if not zipfile.is_zipfile(path):
        raise FileFormatError(
            f"{path} is not an .npz archive (truncated, corrupted or another format)"
        )
    _check_npz_headers(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            entries = {name: data[name] for name in data.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        reason = "an entry holds Python objects" if "pickle" in str(exc) else str(exc)
        raise FileFormatError(f"{path} cannot be read: {reason}") from None
    tag = entries.pop("format", None)
    if tag is None and legacy_keys and set(legacy_keys) <= entries.keys():
        return entries  # written by fepg before the tags (plain np.savez)
    if tag is None or tag.dtype.kind != "U" or tag.shape != ():
        raise FileFormatError(f"{path} is not a fepg file (it has no fepg format tag)")
    if str(tag) != _tag(kind):
        raise FileFormatError(f"{path} holds {str(tag)!r}; expected {_tag(kind)!r}")
    return entries


_MAX_DEFLATE_RATIO = 1100
"""Deflate cannot shrink data by more than about 1032 times: a member that claims more is
not what it says (a zip bomb, or a damaged directory)."""


def _check_regular_file(path: Path) -> os.stat_result:
    """Refuse what is not a regular file before it is opened (a FIFO would block forever).

    Parameters
    ----------
    path : Path
        The file (a symbolic link is followed: it must lead to a regular file).

    Returns
    -------
    os.stat_result

    Raises
    ------
    FileNotFoundError
        No such file (or a link to nothing).
    FileFormatError
        A folder, a FIFO, a socket or a device.
    """
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"no file {path}") from None
    except OSError as exc:
        raise FileFormatError(f"{path} cannot be read: {exc.strerror}") from None
    if not stat.S_ISREG(info.st_mode):
        what = (
            "a folder" if stat.S_ISDIR(info.st_mode)
            else "a FIFO" if stat.S_ISFIFO(info.st_mode)
            else "a socket" if stat.S_ISSOCK(info.st_mode)
            else "a device or other special file"
        )  # fmt: skip
        raise FileFormatError(f"{path} is {what}, not a regular file")
    return info


def _npz_headers(path: Path) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """The shape and dtype of every ``.npy`` member of an archive, read from the headers only.

    No member's data is read: a header whose data would not fit in the member (or in the
    file) is refused before anything is allocated.

    Parameters
    ----------
    path : Path
        A zip archive.

    Returns
    -------
    dict of str to (shape, dtype)
        Per entry name (the member's name without ``.npy``; members of other names, which
        :func:`numpy.load` reads as bytes, are only checked for their size).

    Raises
    ------
    FileFormatError
        A member larger than the file can hold, a header that cannot be read, an object
        dtype, or a shape whose data is larger than what the member and the file hold.
    """
    disk = os.stat(path).st_size
    out: dict[str, tuple[tuple[int, ...], np.dtype]] = {}
    try:
        with zipfile.ZipFile(path) as archive:
            for info in archive.infolist():
                name = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
                where = f"{path}: entry {name!r}"
                if (
                    info.compress_size > disk
                    or (
                        info.compress_type != zipfile.ZIP_STORED
                        and info.file_size > _MAX_DEFLATE_RATIO * info.compress_size + 4096
                    )
                    or (info.compress_type == zipfile.ZIP_STORED and info.file_size > disk)
                ):
                    raise FileFormatError(
                        f"{where} claims {info.file_size} bytes, more than the file of {disk} "
                        "bytes can hold"
                    )
                if info.is_dir() or not info.filename.endswith(".npy"):
                    continue  # read as bytes (at most the size checked above), not an array
                with archive.open(info) as fh:
                    try:
                        version = np.lib.format.read_magic(fh)
                        if version == (1, 0):
                            shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
                        elif version == (2, 0):
                            shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
                        else:
                            raise ValueError(f"an .npy format version {version} not read here")
                        header = fh.tell()
                    except (ValueError, EOFError, OSError, SyntaxError, TypeError) as exc:
                        raise FileFormatError(f"{where} has no readable header: {exc}") from None
                if dtype.hasobject:
                    raise FileFormatError(f"{where} holds Python objects (it needs pickle)")
                size = math.prod(shape) * dtype.itemsize
                if size > info.file_size - header:
                    raise FileFormatError(
                        f"{where} has shape {shape} and dtype {dtype}: {size} bytes, more than "
                        f"its {max(info.file_size - header, 0)} bytes in the file"
                    )
                out[name] = (tuple(shape), dtype)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, NotImplementedError, OSError) as exc:
        raise FileFormatError(f"{path} cannot be read: {exc}") from None
    return out


def _check_npz_headers(path: Path) -> None:
    """:func:`_npz_headers`, for its checks only."""
    _npz_headers(path)


class LockHeldError(RuntimeError):
    """A lock file of :func:`pid_lock` held by another live process.

    Parameters
    ----------
    lock : Path
        The lock file.
    pid : int
        Its owner's process id.
    """

    def __init__(self, lock: Path, pid: int) -> None:
        super().__init__(f"{lock} is held by the running process {pid}")
        self.lock, self.pid = lock, pid


def _alive(pid: int) -> bool:
    """Whether a process of this id runs (on this machine)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    return True


def _lock_owner(lock: Path, wait: bool) -> int | None:
    """The pid a lock file holds; None when none (``wait``: a moment for an owner that has
    made the file but not yet written its pid)."""
    for _ in range(20 if wait else 1):
        try:
            text = lock.read_text(encoding="ascii", errors="replace").strip()
        except OSError:
            return None
        if text.isdigit():
            return int(text)
        if wait:
            time.sleep(0.05)
    return None


@contextlib.contextmanager
def pid_lock(
    lock: str | PathLike, on_stale: Callable[[Path, int | None], None] | None = None
) -> Iterator[Path]:
    """Hold a lock file with this process's pid while the block runs.

    The file is made with ``O_CREAT | O_EXCL`` and removed when the block ends (also on
    an error). A lock whose pid is not running (its owner was killed with -9) is stale:
    it is taken over, after ``on_stale(lock, pid)`` when given.

    Parameters
    ----------
    lock : str or path-like
        The lock file (its folder exists).
    on_stale : callable, optional
        Told of a stale lock before it is taken over.

    Yields
    ------
    Path
        The lock file.

    Raises
    ------
    LockHeldError
        Another live process holds the lock.
    OSError
        The lock file cannot be made (naming it).
    """
    path = Path(lock)
    for _ in range(5):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            pid = _lock_owner(path, wait=True)
            if pid is not None and pid != os.getpid() and _alive(pid):
                raise LockHeldError(path, pid) from None
            if on_stale is not None:
                on_stale(path, pid)
            with contextlib.suppress(FileNotFoundError):
                os.unlink(path)
            continue
        except OSError as exc:
            raise type(exc)(exc.errno, f"{path}: {exc.strerror}") from None
        with os.fdopen(fd, "w", encoding="ascii") as fh:
            fh.write(f"{os.getpid()}\n")
        break
    else:
        raise OSError(f"{path}: cannot take the lock (other processes keep taking it)")
    try:
        yield path
    finally:
        if _lock_owner(path, wait=False) == os.getpid():
            with contextlib.suppress(FileNotFoundError):
                os.unlink(path)
