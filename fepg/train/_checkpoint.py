"""What every checkpointed loop of :mod:`fepg.train` shares: the file, its checks, its format.

A checkpoint is one ``.npz`` archive of kind ``"checkpoint"`` (:func:`fepg.sde.files.write_npz`,
written atomically, read without pickle): arrays, and a JSON entry ``meta`` that holds the
configuration the run was started with (``meta["config"]``, a JSON string) and the loop's
counters. A run resumes a checkpoint only of its own configuration; any other is refused
with the settings that differ named (:func:`read_checkpoint`). A random generator's state
(``Generator.bit_generator.state``, a dict of ints) is stored in ``meta`` as JSON.
"""

from __future__ import annotations

import json
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fepg.sde import SeedLike, root_seed
from fepg.sde.files import FileFormatError, npz_path, read_npz, write_npz

__all__ = [
    "checkpoint_file",
    "config_difference",
    "history_columns",
    "read_checkpoint",
    "restore_generator",
    "seed_key",
    "write_checkpoint",
]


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
    """Write a checkpoint atomically: ``arrays`` and ``meta`` as a JSON entry.

    Parameters
    ----------
    path : str or path-like
        The checkpoint (``.npz`` appended when missing).
    meta : dict
        JSON-able: ``"config"`` (the configuration's JSON) and the loop's counters.
    arrays : dict of str to ndarray
        Numeric arrays (no object arrays).

    Returns
    -------
    Path
        The file written.
    """
    return write_npz(path, {"meta": np.array(json.dumps(meta)), **arrays}, kind="checkpoint")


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
        Not a checkpoint, or its ``meta`` is unreadable (the message names the file).
    ValueError
        A checkpoint of another configuration, with the settings that differ.
    """
    path = npz_path(path)
    data = read_npz(path, kind="checkpoint")
    try:
        meta = json.loads(str(data["meta"]))
        saved_config = meta["config"]
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(f"checkpoint {path} is damaged: {exc!r}") from None
    if saved_config != config:
        raise ValueError(
            f"checkpoint {path} was written by another configuration ({what}): "
            f"{config_difference(saved_config, config)}"
        )
    return data, meta


def history_columns(data: dict[str, NDArray], names: Any, n: int) -> dict[str, NDArray[np.float64]]:
    """The ``history/<name>`` columns of a checkpoint, checked: numeric, n entries each.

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
        A missing or non-numeric column, or one of another length (the caller reports the
        file as damaged).
    """
    if not isinstance(names, list) or not all(isinstance(k, str) for k in names):
        raise TypeError(f"the history's names are {names!r}, not a list of str")
    columns = {}
    for k in names:
        column = data[f"history/{k}"]
        if column.dtype.kind not in "fiu" or column.shape != (n,):
            raise ValueError(
                f"history/{k} has dtype {column.dtype} and shape {column.shape}; {n} "
                "numbers expected"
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
