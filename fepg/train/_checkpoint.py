"""What every checkpointed loop of :mod:`fepg.train` shares: the file, its checks, its format.

A checkpoint is one ``.npz`` archive of kind ``"checkpoint"`` (:func:`fepg.sde.files.write_npz`,
written atomically, read without pickle): arrays, and a JSON entry ``meta`` that holds the
configuration the run was started with (``meta["config"]``, a JSON string) and the loop's
counters. A run resumes a checkpoint only of its own configuration; any other is refused
with the settings that differ named (:func:`read_checkpoint`). A random generator's state
(``Generator.bit_generator.state``, a dict of ints) is stored in ``meta`` as JSON.

A checkpoint is sealed: ``meta["checksum"]`` holds a SHA-256 digest of every array (its
name, dtype, shape and bytes) and of every other entry of ``meta`` (its JSON), and one
over all of them. :func:`read_checkpoint` recomputes them and refuses a file whose
contents were damaged or edited (naming the first field that changed), and
:func:`load_run` refuses one whose fields disagree with each other (history columns of
different lengths, decreasing counts, counters that are not the history's).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
from collections.abc import Iterator
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fepg.sde import SeedLike, root_seed
from fepg.sde.files import FileFormatError, LockHeldError, npz_path, pid_lock, read_npz, write_npz

__all__ = [
    "ConfigurationError",
    "checkpoint_file",
    "checkpoint_lock",
    "config_difference",
    "history_columns",
    "holds_lock",
    "read_checkpoint",
    "restore_generator",
    "seed_key",
    "write_checkpoint",
]


class ConfigurationError(ValueError):
    """A checkpoint that is whole but of another run (raised by a learner's load_state)."""


def checkpoint_file(path: str | PathLike, seed: SeedLike, *, generator: bool = True) -> Path:
    """The checks of a checkpointed run: the folder exists, the seed is fixed; the file.

    Parameters
    ----------
    path : str or path-like
        The checkpoint (``.npz`` appended when missing).
    seed : int, Generator, SeedSequence or None
        The run's seed; None is refused (it could never be resumed).
    generator : bool
        Accept a Generator as ``seed`` (False: only an int or SeedSequence, for a loop
        that stores its generator's state and needs the seed to name the start).

    Returns
    -------
    Path
        ``npz_path(path)``.

    Raises
    ------
    FileNotFoundError
        The folder does not exist.
    ValueError
        ``seed`` is None (or a Generator where not accepted).
    """
    file = npz_path(path)
    if not file.parent.is_dir():
        raise FileNotFoundError(f"checkpoint {file}: the folder {file.parent} does not exist")
    if seed is None:
        raise ValueError(
            "a checkpointed run needs a fixed seed (an int or SeedSequence): seed=None draws "
            "new entropy on every call, so the checkpoint could never be resumed"
        )
    if not generator and isinstance(seed, np.random.Generator):
        raise ValueError(
            "a checkpointed run of this loop needs seed an int or SeedSequence, got a "
            "Generator: its state at the start cannot be named in the checkpoint"
        )
    return file


def seed_key(seed: SeedLike) -> list:
    """The root SeedSequence of ``seed`` as JSON: ``[str(entropy), spawn_key]``.

    Parameters
    ----------
    seed : int, Generator, SeedSequence or None
        As :func:`fepg.sde.root_seed` (a Generator is drawn from).

    Returns
    -------
    list
        ``[str(root.entropy), list(root.spawn_key)]``.
    """
    root = root_seed(seed)
    return [str(root.entropy), list(root.spawn_key)]


def config_difference(saved: str, config: str) -> str:
    """The settings in which two configurations differ, in one line.

    Parameters
    ----------
    saved, config : str
        JSON objects (nested dicts are compared key by key).

    Returns
    -------
    str
        ``"key: <there> there, <here> here; ..."`` (at most six keys).
    """
    try:
        old, new = json.loads(saved), json.loads(config)
    except (TypeError, ValueError):
        return "its configuration cannot be read"

    def flat(d, prefix=""):
        out = {}
        for k, v in d.items() if isinstance(d, dict) else ():
            key = f"{prefix}{k}"
            out.update(flat(v, key + ".") if isinstance(v, dict) else {key: v})
        return out

    a, b = flat(old), flat(new)
    keys = sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
    return "; ".join(f"{k}: {a.get(k)!r} there, {b.get(k)!r} here" for k in keys[:6])


def write_checkpoint(path: str | PathLike, meta: dict, arrays: dict[str, NDArray]) -> Path:
    """Write a checkpoint atomically: ``arrays`` and ``meta`` as a JSON entry, sealed.

    ``meta["checksum"]`` is set to the digests :func:`read_checkpoint` checks: one per
    array (``"arrays"``), one per other entry of ``meta`` (``"meta"``) and one over all
    of them (``"sha256"``).

    Parameters
    ----------
    path : str or path-like
        The checkpoint (``.npz`` appended when missing).
    meta : dict
        JSON-able: ``"config"`` (the configuration's JSON) and the loop's counters (a
        ``"checksum"`` entry is replaced).
    arrays : dict of str to ndarray
        Numeric arrays (no object arrays).

    Returns
    -------
    Path
        The file written.
    """
    arrays = {k: np.asarray(v) for k, v in arrays.items()}
    if "meta" in arrays or "format" in arrays:
        raise ValueError("a checkpoint's arrays cannot be named 'meta' or 'format'")
    rest = {k: v for k, v in meta.items() if k != "checksum"}
    # the digests of meta are taken over its JSON as read back (tuples become lists)
    checksum = _checksum(arrays, json.loads(json.dumps(rest)))
    text = json.dumps({**rest, "checksum": checksum})
    return write_npz(path, {"meta": np.array(text), **arrays}, kind="checkpoint")


def _array_digest(name: str, value: NDArray) -> str:
    """SHA-256 of an array's name, dtype, shape and bytes (C order)."""
    h = hashlib.sha256()
    h.update(json.dumps([name, value.dtype.str, list(value.shape)]).encode())
    h.update(np.ascontiguousarray(value).tobytes())
    return h.hexdigest()


def _meta_digest(name: str, value: Any) -> str:
    """SHA-256 of one entry of ``meta``: its name and its JSON (keys sorted)."""
    return hashlib.sha256(json.dumps([name, value], sort_keys=True).encode()).hexdigest()


def _checksum(arrays: dict[str, NDArray], rest: dict) -> dict:
    """The digests of a checkpoint: per array, per entry of meta, and over all of them."""
    per_array = {k: _array_digest(k, arrays[k]) for k in sorted(arrays)}
    per_meta = {k: _meta_digest(k, rest[k]) for k in sorted(rest)}
    whole = hashlib.sha256()
    for k, digest in per_array.items():
        whole.update(f"array {k} {digest}\n".encode())
    whole.update(json.dumps(rest, sort_keys=True).encode())
    return {"arrays": per_array, "meta": per_meta, "sha256": whole.hexdigest()}


def _check_checksum(path: Path, arrays: dict[str, NDArray], meta: dict) -> None:
    """Refuse a checkpoint whose contents are not the ones its checksum was taken of."""
    stored = meta.get("checksum")
    if not isinstance(stored, dict) or not all(
        isinstance(stored.get(k), want)
        for k, want in (("arrays", dict), ("meta", dict), ("sha256", str))
    ):
        raise FileFormatError(
            f"checkpoint {path} is damaged: it has no checksum (field meta.checksum is "
            f"{'missing' if stored is None else 'not one'}; a checkpoint of an older fepg "
            "cannot be resumed: start the run again)"
        )
    rest = {k: v for k, v in meta.items() if k != "checksum"}
    now = _checksum(arrays, rest)
    if now["sha256"] == stored["sha256"] and now["arrays"] == stored["arrays"]:
        return
    field = _changed_field(now, stored)
    raise FileFormatError(
        f"checkpoint {path} is damaged: its checksum does not match (field {field}?)"
    )


def _changed_field(now: dict, stored: dict) -> str:
    """The first field (arrays, then meta entries, by name) whose digest differs."""
    for group, prefix in (("arrays", ""), ("meta", "meta.")):
        a, b = now[group], stored[group]
        for k in sorted(a.keys() | b.keys()):
            if k not in b:
                return f"{prefix}{k} added"
            if k not in a:
                return f"{prefix}{k} removed"
            if a[k] != b[k]:
                return f"{prefix}{k} changed"
    return "meta.checksum changed"


def read_checkpoint(
    path: str | PathLike, config: str, what: str
) -> tuple[dict[str, NDArray], dict[str, Any]]:
    """Read a checkpoint of this configuration: its arrays and its ``meta``.

    Parameters
    ----------
    path : str or path-like
        The checkpoint.
    config : str
        The configuration (JSON) of the run that resumes it.
    what : str
        What a configuration is made of, for the error (``"another task, estimator, ..."``).

    Returns
    -------
    data : dict of str to ndarray
        Every entry of the archive.
    meta : dict
        The decoded ``meta`` entry.

    Raises
    ------
    FileFormatError
        Not a checkpoint, its ``meta`` is unreadable, or its contents do not match its
        checksum (the message names the file and the first field that changed).
    ValueError
        A checkpoint of another configuration, with the settings that differ.
    """
    path = npz_path(path)
    data = read_npz(path, kind="checkpoint")
    try:
        meta_entry = data["meta"]
        if meta_entry.dtype.kind != "U" or meta_entry.shape != ():
            raise TypeError(
                f"meta has dtype {meta_entry.dtype} and shape {meta_entry.shape}; one string "
                "expected"
            )
        meta = json.loads(str(meta_entry))
        if not isinstance(meta, dict):
            raise TypeError(f"meta is a {type(meta).__name__}, not a JSON object")
        saved_config = meta["config"]
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(f"checkpoint {path} is damaged: {exc!r}") from None
    _check_checksum(path, {k: v for k, v in data.items() if k != "meta"}, meta)
    meta.pop("checksum")
    if saved_config != config:
        raise ValueError(
            f"checkpoint {path} was written by another configuration ({what}): "
            f"{config_difference(saved_config, config)}"
        )
    return data, meta


def history_columns(data: dict[str, NDArray], names: Any, n: int) -> dict[str, NDArray[np.float64]]:
    """The ``history/<name>`` columns of a checkpoint, checked: float64, n entries each.

    Parameters
    ----------
    data : dict of str to ndarray
        The archive.
    names : list of str
        The columns (from ``meta``).
    n : int
        The number of records they must hold.

    Returns
    -------
    dict of str to ndarray, each (n,)

    Raises
    ------
    KeyError, TypeError, ValueError
        A missing or non-float64 column, one of another length, a name listed twice, or a
        ``history/`` array not listed (the caller reports the file as damaged).
    """
    if not isinstance(names, list) or not all(isinstance(k, str) for k in names):
        raise TypeError(f"the history's names are {names!r}, not a list of str")
    if len(set(names)) != len(names):
        raise ValueError(f"meta.history lists a column twice: {names!r}")
    unlisted = sorted(k for k in data if k.startswith("history/") and k[8:] not in names)
    if unlisted:
        raise ValueError(f"{unlisted[0]} is not a column of meta.history {names!r}")
    columns = {}
    for k in names:
        column = data[f"history/{k}"]
        if column.dtype != np.float64 or column.shape != (n,):
            raise ValueError(
                f"history/{k} has dtype {column.dtype} and shape {column.shape}; {n} "
                "float64 numbers expected"
            )
        columns[k] = np.asarray(column, dtype=float)
    return columns


def restore_generator(rng: np.random.Generator, state: Any) -> None:
    """Set ``rng`` to a stored ``bit_generator.state`` (of the same bit generator).

    Parameters
    ----------
    rng : numpy.random.Generator
        The run's generator.
    state : dict
        From ``meta`` (``rng.bit_generator.state`` when the checkpoint was written).

    Raises
    ------
    TypeError, ValueError
        A state of another bit generator, or not a state (the caller reports the file as
        damaged).
    """
    kind = rng.bit_generator.state["bit_generator"]
    if not isinstance(state, dict) or state.get("bit_generator") != kind:
        raise ValueError(f"the random generator's state is not one of {kind}: {state!r:.80}")
    rng.bit_generator.state = state


def split_state(state: dict, prefix: str) -> tuple[dict, dict[str, NDArray]]:
    """A method's or learner's ``state()`` as the JSON part and the array part.

    Parameters
    ----------
    state : dict
        Arrays and JSON-able values.
    prefix : str
        The arrays' key prefix in the archive (``"method/"``).

    Returns
    -------
    json_part : dict
        The values that are not arrays.
    arrays : dict of str to ndarray
        ``prefix + key`` -> array.
    """
    arrays = {f"{prefix}{k}": v for k, v in state.items() if isinstance(v, np.ndarray)}
    return {k: v for k, v in state.items() if not isinstance(v, np.ndarray)}, arrays


def join_state(data: dict[str, NDArray], json_part: Any, prefix: str) -> dict:
    """The inverse of :func:`split_state`: a state from a checkpoint's archive.

    Parameters
    ----------
    data : dict of str to ndarray
        The archive.
    json_part : dict
        The JSON part (from ``meta``).
    prefix : str
        The arrays' key prefix.

    Returns
    -------
    dict
        The state.
    """
    if not isinstance(json_part, dict):
        raise TypeError(f"the stored state is a {type(json_part).__name__}, not a dict")
    state = dict(json_part)
    state.update({k[len(prefix) :]: data[k] for k in data if k.startswith(prefix)})
    return state


def save_run(
    path: str | PathLike,
    config: str,
    thetas: NDArray,
    records: dict[str, NDArray],
    state: dict,
    counters: dict,
    arrays: dict[str, NDArray] | None = None,
) -> Path:
    """The one checkpoint of both loops: configuration, θ so far, history, state, counters.

    Parameters
    ----------
    path : str or path-like
        The checkpoint.
    config : str
        The run's configuration (JSON).
    thetas : ndarray, shape (U+1, ...)
        θ before the first update and after each.
    records : dict of str to ndarray
        The history, one column (U,) per field.
    state : dict
        The method's (or learner's) ``state()``.
    counters : dict
        JSON-able counters of the loop (rollouts used, noisy requests, steps).
    arrays : dict of str to ndarray, optional
        Further arrays of the loop (e.g. the trajectory so far).

    Returns
    -------
    Path
        The file written.
    """
    json_part, state_arrays = split_state(state, "state/")
    meta = {"config": config, "state": json_part, "counters": counters,
            "history": list(records)}  # fmt: skip
    columns = {f"history/{k}": np.asarray(v, dtype=float) for k, v in records.items()}
    return write_checkpoint(
        path, meta, {"thetas": np.asarray(thetas), **columns, **state_arrays, **(arrays or {})}
    )


def load_run(
    path: str | PathLike,
    config: str,
    what: str,
    theta_shape: tuple[int, ...],
    *,
    one_theta_per_record: bool = True,
) -> tuple[NDArray, dict[str, NDArray], dict, dict, dict[str, NDArray]]:
    """Read a checkpoint of :func:`save_run` of this configuration, checked.

    Parameters
    ----------
    path : str or path-like
        The checkpoint.
    config : str
        The configuration (JSON) of the run that resumes it.
    what : str
        What a configuration is made of, for the error.
    theta_shape : tuple of int
        The shape of one θ.
    one_theta_per_record : bool
        The history holds one record per θ after the first (U records, U+1 thetas);
        False: as many records as ``history/seconds`` holds (a learner that keeps θ per
        step, updating from a later step on).

    Returns
    -------
    thetas : ndarray, shape (U+1, ...)
    records : dict of str to ndarray, each (U,)
    state : dict
        The method's or learner's state.
    counters : dict
    data : dict of str to ndarray
        The whole archive (for the loop's own arrays).

    Raises
    ------
    FileFormatError
        A damaged checkpoint, naming the file and what is wrong.
    """
    file = npz_path(path)
    data, meta = read_checkpoint(file, config, what)
    try:
        if "thetas" not in data:
            raise KeyError("thetas")
        raw = data["thetas"]
        if raw.dtype != np.float64:
            raise TypeError(f"thetas has dtype {raw.dtype}; float64 expected")
        thetas = np.asarray(raw, dtype=float)
        n = thetas.shape[0] - 1 if thetas.ndim else -1
        if thetas.shape[1:] != tuple(theta_shape) or n < 0 or not np.all(np.isfinite(thetas)):
            raise ValueError(
                f"thetas has shape {thetas.shape}; finite (U+1, {', '.join(map(str, theta_shape))})"
                " expected"
            )
        if not one_theta_per_record:
            n = int(np.shape(data["history/seconds"])[0])
        records = history_columns(data, meta["history"], n)
        if "seconds" not in records:
            raise KeyError("history/seconds")
        _check_records(records)
        state = join_state(data, meta["state"], "state/")
        counters = meta["counters"]
        if not isinstance(counters, dict):
            raise TypeError(f"the counters are {counters!r:.80}, not a dict")
        _check_counters(counters, records)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise FileFormatError(f"checkpoint {file} is damaged: {exc!r}") from None
    return thetas, records, state, counters, data


_COUNTS = ("update", "rollouts", "steps")
"""History columns that count (where present): integers >= 0 that never decrease."""


def _check_records(records: dict[str, NDArray[np.float64]]) -> None:
    """Refuse a history whose clock or counts are not what a run records."""
    seconds = records["seconds"]
    if not np.all(np.isfinite(seconds)) or np.any(seconds < 0):
        raise ValueError("history/seconds holds values that are not finite numbers >= 0")
    if np.any(np.diff(seconds) < 0):
        at = int(np.flatnonzero(np.diff(seconds) < 0)[0]) + 1
        raise ValueError(f"history/seconds decreases at record {at}")
    for k in _COUNTS:
        column = records.get(k)
        if column is None:
            continue
        if not np.all(np.isfinite(column)) or np.any(column < 0) or np.any(column % 1):
            raise ValueError(f"history/{k} holds values that are not integers >= 0")
        if np.any(np.diff(column) < 0):
            at = int(np.flatnonzero(np.diff(column) < 0)[0]) + 1
            raise ValueError(f"history/{k} decreases at record {at}")


def _counter(counters: dict, name: str) -> int:
    """``counters[name]``, an int >= 0 (not a bool, a float or a string)."""
    value = counters[name]
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"counters[{name!r}] is {value!r:.40}, not an integer >= 0")
    return value


def _check_counters(counters: dict, records: dict[str, NDArray[np.float64]]) -> None:
    """Refuse counters that disagree with the history: ``used``, ``noisy`` and ``keys`` of
    :func:`fepg.train.optimize`, ``steps`` of :func:`fepg.train.run_online`."""
    n = records["seconds"].size
    if "used" in counters:
        used = _counter(counters, "used")
        if n and "rollouts" in records and used != records["rollouts"][-1]:
            raise ValueError(
                f"counters['used'] is {used}, but the last record of history/rollouts is "
                f"{records['rollouts'][-1]:g}"
            )
    if "noisy" in counters:
        noisy = _counter(counters, "noisy")
        if "used" in counters and noisy > counters["used"]:
            raise ValueError(
                f"counters['noisy'] is {noisy}, more than the {counters['used']} rollouts "
                "used (counters['used'])"
            )
    if "keys" in counters:
        keys = counters["keys"]
        if not isinstance(keys, list) or not all(isinstance(k, str) for k in keys):
            raise TypeError(f"counters['keys'] is {keys!r:.80}, not a list of str")
        if keys != sorted(set(keys)):
            raise ValueError(f"counters['keys'] {keys!r:.80} is not sorted and distinct")
        missing = [k for k in keys if k not in records]
        if missing:
            raise ValueError(f"counters['keys'] names {missing[0]!r}, not a history column")
        if n and not keys:
            raise ValueError(f"counters['keys'] is empty after {n} records")
    if "steps" in counters:
        steps = _counter(counters, "steps")
        # steps without an update (the first H-1 of PGSD) are counted but not recorded
        if n and "steps" in records and steps < records["steps"][-1]:
            raise ValueError(
                f"counters['steps'] is {steps}, fewer than the last record of history/steps "
                f"({records['steps'][-1]:g})"
            )


_HELD: set[Path] = set()  # the checkpoint locks this process holds


def holds_lock(path: str | PathLike) -> bool:
    """Whether this process holds ``path``'s :func:`checkpoint_lock` now.

    Parameters
    ----------
    path : str or path-like
        The checkpoint.

    Returns
    -------
    bool
    """
    return npz_path(path).resolve() in _HELD


@contextlib.contextmanager
def checkpoint_lock(path: str | PathLike) -> Iterator[Path]:
    """Hold ``<checkpoint>.lock`` (this process's pid) while a run writes the checkpoint.

    Two runs on one checkpoint would interleave their writes and one run's results would be
    lost: the second is refused while the first is alive. A lock whose pid is not running
    (a run killed with -9) is stale and taken over.

    Parameters
    ----------
    path : str or path-like
        The checkpoint (``.npz`` appended when missing).

    Yields
    ------
    Path
        The lock file.

    Raises
    ------
    RuntimeError
        Another live process holds the lock (its pid named).
    """
    file = npz_path(path)
    key = file.resolve()
    try:
        with pid_lock(file.with_name(file.name + ".lock")) as lock:
            _HELD.add(key)
            try:
                yield lock
            finally:
                _HELD.discard(key)
    except LockHeldError as exc:
        raise RuntimeError(
            f"checkpoint {file}: in use by another run (pid {exc.pid}, lock file "
            f"{exc.lock.name}); wait for it to end or give another checkpoint"
        ) from None
