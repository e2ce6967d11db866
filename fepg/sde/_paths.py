"""The result of a simulation, and its pickle-free ``.npz`` file format (:mod:`fepg.sde.files`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from os import PathLike

import numpy as np
from numpy.typing import NDArray

from ._noise import _EVENT_FIELDS, JumpEvents, Noise
from .files import FileFormatError, read_npz, write_npz

__all__ = ["Paths"]


@dataclass(frozen=True)
class Paths:
    """A batch of K simulated paths.

    Attributes
    ----------
    t : ndarray, shape (S,)
        Times of the stored states (the whole grid, S = N+1, unless ``save_at`` chose fewer).
    x : ndarray, shape (K, S, n)
        States at ``t``.
    u : ndarray, shape (K, N, p), or None
        Controls applied on each step (stored when a policy was used and every
        time point was saved).
    noise : Noise or None
        The recorded noise (None when ``record_noise=False``); pass it back to
        :func:`~fepg.sde.simulate` to reproduce these paths exactly.
    grid : ndarray, shape (N+1,)
        The integration grid.
    totals : dict of str to ndarray, shape (K, ...)
        Per-path sums of the ``accumulate`` functions over all steps.
    nonfinite_step : ndarray of int, shape (K,)
        First step whose result was NaN or inf, -1 for finite paths (only
        non-trivial with ``on_nonfinite="flag"``).
    method : str
        Name of the scheme used.
    """

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    u: NDArray[np.float64] | None
    noise: Noise | None
    grid: NDArray[np.float64]
    totals: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    nonfinite_step: NDArray[np.int64] | None = None
    method: str = "euler"

    @property
    def n_paths(self) -> int:
        """Number of paths K."""
        return self.x.shape[0]

    @property
    def dW(self) -> NDArray[np.float64]:
        """Brownian increments, shape (K, N, m)."""
        return self._require_noise().dW

    @property
    def dN(self) -> NDArray[np.int64]:
        """Poisson counts, shape (K, N, q)."""
        return self._require_noise().dN

    @property
    def nonfinite(self) -> NDArray[np.bool_]:
        """Mask of paths that produced NaN or inf, shape (K,)."""
        if self.nonfinite_step is None:
            return np.zeros(self.n_paths, dtype=bool)
        return self.nonfinite_step >= 0

    def _require_noise(self) -> Noise:
        if self.noise is None:
            raise AttributeError("these paths were simulated with record_noise=False")
        return self.noise

    def save(self, file: str | PathLike) -> None:
        """Write to an ``.npz`` file that :meth:`load` reads without pickle.

        The file is written atomically (:func:`fepg.sde.files.write_npz`): an interrupted
        save leaves the previous file, or none.

        Parameters
        ----------
        file : str or path-like
            ``.npz`` is appended when missing, as :meth:`load` does.
        """
        arrays: dict[str, np.ndarray] = {
            "t": self.t,
            "x": self.x,
            "grid": self.grid,
            "method": np.array(self.method),
        }
        if self.u is not None:
            arrays["u"] = self.u
        if self.nonfinite_step is not None:
            arrays["nonfinite_step"] = self.nonfinite_step
        for name, value in self.totals.items():
            arrays[f"totals/{name}"] = value
        if self.noise is not None:
            arrays["noise/dW"] = self.noise.dW
            arrays["noise/dN"] = self.noise.dN
            if self.noise.I is not None:
                arrays["noise/I"] = self.noise.I
            if self.noise.events is not None:
                for f in _EVENT_FIELDS:
                    arrays[f"events/{f}"] = getattr(self.noise.events, f)
        write_npz(file, arrays, kind="paths")

    @classmethod
    def load(cls, file: str | PathLike) -> Paths:
        """Read a file written by :meth:`save` (``allow_pickle=False``).

        Parameters
        ----------
        file : str or path-like
            ``.npz`` is appended when missing.

        Returns
        -------
        Paths

        Raises
        ------
        FileNotFoundError
            No such file.
        fepg.sde.files.FileFormatError
            Not a Paths file (truncated, corrupted, foreign, another fepg kind), or its
            arrays miss entries or disagree in shape or dtype.
        """
        d = read_npz(file, kind="paths", legacy_keys=("t", "x", "grid", "method"))
        missing = [k for k in ("t", "x", "grid", "method") if k not in d]
        if missing:
            raise FileFormatError(f"{file}: a Paths file needs entries {missing}")
        try:
            paths = cls._from_arrays(d)
        except (ValueError, TypeError) as exc:
            raise FileFormatError(f"{file}: {exc}") from None
        problem = _inconsistency(paths)
        if problem:
            raise FileFormatError(f"{file}: inconsistent Paths: {problem}")
        return paths

    @classmethod
    def _from_arrays(cls, d: dict[str, np.ndarray]) -> Paths:
        for name, kinds in _DTYPES.items():
            if name in d and d[name].dtype.kind not in kinds:
                raise ValueError(f"entry {name!r} has dtype {d[name].dtype}")
        for name, value in d.items():
            if name.startswith("totals/") and value.dtype.kind not in "fiu":
                raise ValueError(f"entry {name!r} has dtype {value.dtype}")
        noise = None
        if "noise/dW" in d:
            events = None
            if "events/path" in d:
                events = JumpEvents(**{f: d[f"events/{f}"] for f in _EVENT_FIELDS})
            noise = Noise(
                t=d["grid"], dW=d["noise/dW"], dN=d["noise/dN"], events=events, I=d.get("noise/I")
            )
        totals = {k.split("/", 1)[1]: v for k, v in d.items() if k.startswith("totals/")}
        return cls(
            t=d["t"],
            x=d["x"],
            u=d.get("u"),
            noise=noise,
            grid=d["grid"],
            totals=totals,
            nonfinite_step=d.get("nonfinite_step"),
            method=str(d["method"]),
        )


_DTYPES = {
    "t": "f", "x": "f", "grid": "f", "u": "f", "method": "U", "nonfinite_step": "iu",
    "noise/dW": "f", "noise/dN": "iu", "noise/I": "f", "events/path": "iu",
    "events/step": "iu", "events/counter": "iu", "events/time": "f", "events/mark": "f",
    "events/w_offset": "f",
}  # fmt: skip


def _inconsistency(p: Paths) -> str:
    """What is wrong with a :class:`Paths`: shapes, dtypes and the arrays' agreement, or ``""``."""
    t, x, grid = np.asarray(p.t), np.asarray(p.x), np.asarray(p.grid)
    if grid.ndim != 1 or grid.size < 2 or not np.all(np.isfinite(grid)):
        return f"grid must be finite with shape (N+1,), N >= 1, got shape {grid.shape}"
    if not np.all(np.diff(grid) > 0):
        return "grid must be increasing"
    if t.ndim != 1 or t.size == 0 or not np.all(np.isin(t, grid)):
        return f"t (shape {t.shape}) must be times of the grid"
    if not np.all(np.diff(t) > 0):
        return "t must be increasing (times of the grid, each once)"
    if x.ndim != 3 or x.shape[1] != t.size:
        return f"x must have shape (K, {t.size}, n) for t of {t.size} times, got {x.shape}"
    k, n_steps = x.shape[0], grid.size - 1
    if p.u is not None and (np.ndim(p.u) != 3 or np.shape(p.u)[:2] != (k, n_steps)):
        return f"u must have shape ({k}, {n_steps}, p), got {np.shape(p.u)}"
    if p.u is not None and t.size != grid.size:
        return f"u is stored only with the states at every time of the grid; t holds {t.size}"
    problem = _flags_inconsistency(p.nonfinite_step, x, t, grid)
    if problem:
        return problem
    for name, value in p.totals.items():
        if np.shape(value)[:1] != (k,):
            return f"totals[{name!r}] must have {k} rows, got shape {np.shape(value)}"
    if p.noise is not None:
        dw, dn = np.asarray(p.noise.dW), np.asarray(p.noise.dN)
        if dw.ndim != 3 or dw.shape[:2] != (k, n_steps):
            return f"noise.dW must have shape ({k}, {n_steps}, m), got {dw.shape}"
        if dn.ndim != 3 or dn.shape[:2] != (k, n_steps):
            return f"noise.dN must have shape ({k}, {n_steps}, q), got {dn.shape}"
        if np.shape(p.noise.t) != grid.shape:
            return f"noise.t must be the grid, shape {grid.shape}, got {np.shape(p.noise.t)}"
        if not np.all(np.isfinite(dw)):
            return "noise.dW holds NaN or inf"
        if dn.size and dn.min() < 0:
            return f"noise.dN must hold counts >= 0, got {dn.min()}"
        m, q = dw.shape[2], dn.shape[2]
        if p.noise.I is not None:
            if np.shape(p.noise.I) != (k, n_steps, m, m):
                got = np.shape(p.noise.I)
                return f"noise.I must have shape ({k}, {n_steps}, {m}, {m}), got {got}"
            if not np.all(np.isfinite(p.noise.I)):
                return "noise.I holds NaN or inf"
        if p.noise.events is not None:
            problem = _events_inconsistency(p.noise.events, k, n_steps, m, q, dn, grid)
            if problem:
                return problem
    return ""


def _flags_inconsistency(flags, x: NDArray, t: NDArray, grid: NDArray) -> str:
    """What is wrong with ``nonfinite_step`` (K,) given the states, or ``""``.

    A path flagged at step j has finite states up to ``grid[j]`` and a NaN or inf state
    at ``grid[j + 1]`` (when stored); one flagged -1 (or every path, without flags: a
    simulation with ``on_nonfinite="raise"``) has finite states only.
    """
    k, n_steps = x.shape[0], grid.size - 1
    finite = np.isfinite(x).all(axis=2)  # (K, S)
    if flags is None:
        if not finite.all():
            row = int(np.flatnonzero(~finite.all(axis=1))[0])
            return f"x of path {row} holds NaN or inf, but the file has no nonfinite_step flags"
        return ""
    flags = np.asarray(flags)
    if flags.shape != (k,):
        return f"nonfinite_step must have shape ({k},), got {flags.shape}"
    if flags.size and (flags.min() < -1 or flags.max() >= n_steps):
        return (
            f"nonfinite_step must lie in [-1, {n_steps}), got values in "
            f"[{flags.min()}, {flags.max()}]"
        )
    # the index in t of the first stored time after the flagged step's start
    step_of_t = np.searchsorted(grid, t)
    for row in range(k):
        j = int(flags[row])
        before = step_of_t <= (n_steps if j < 0 else j)
        if not finite[row, before].all():
            s = int(step_of_t[before][~finite[row, before]][0])
            flag = "-1 (finite)" if j < 0 else str(j)
            return (
                f"x of path {row} is NaN or inf at grid step {s}, but nonfinite_step[{row}] is "
                f"{flag}"
            )
        if j >= 0:
            at = np.flatnonzero(step_of_t == j + 1)
            if at.size and finite[row, at[0]]:
                return (
                    f"nonfinite_step[{row}] is {j}, but x of path {row} is finite at grid "
                    f"step {j + 1}"
                )
    return ""


def _events_inconsistency(
    ev: JumpEvents, k: int, n_steps: int, m: int, q: int, dn: NDArray, grid: NDArray
) -> str:
    """What is wrong with jump events of K paths, N steps, m Brownian motions and q
    counters, given the counts ``dn`` (K, N, q) and the grid, or ``""``."""
    e = np.shape(ev.path)
    for f in _EVENT_FIELDS[:-1]:
        if np.shape(getattr(ev, f)) != e or len(e) != 1:
            got = np.shape(getattr(ev, f))
            return f"events.{f} must have shape (E,) like events.path {e}, got {got}"
    if np.shape(ev.w_offset) != (*e, m):
        return f"events.w_offset must have shape ({e[0]}, {m}), got {np.shape(ev.w_offset)}"
    for f, size in (("path", k), ("step", n_steps), ("counter", q)):
        index = np.asarray(getattr(ev, f))
        if index.size and (index.min() < 0 or index.max() >= size):
            return (
                f"events.{f} must lie in [0, {size}), got values in [{index.min()}, {index.max()}]"
            )
    path, step, counter = (np.asarray(a, dtype=np.int64) for a in (ev.path, ev.step, ev.counter))
    time = np.asarray(ev.time)
    total = int(dn.sum())
    if path.size != total:
        return f"events hold {path.size} jumps, but noise.dN counts {total}"
    counts = np.zeros(dn.shape, dtype=np.int64)
    np.add.at(counts, (path, step, counter), 1)
    if not np.array_equal(counts, dn):
        bad = np.argwhere(counts != dn)[0]
        a, b, c = (int(i) for i in bad)
        return (
            f"events hold {counts[a, b, c]} jumps of path {a}, step {b}, counter {c}, but "
            f"noise.dN[{a}, {b}, {c}] is {dn[a, b, c]}"
        )
    if not (np.all(np.isfinite(time)) and np.all(np.isfinite(ev.mark))):
        return "events.time and events.mark must be finite"
    if not np.all(np.isfinite(ev.w_offset)):
        return "events.w_offset holds NaN or inf"
    if path.size and not (np.all(time >= grid[step]) and np.all(time < grid[step + 1])):
        row = int(np.flatnonzero((time < grid[step]) | (time >= grid[step + 1]))[0])
        return (
            f"events.time[{row}] = {time[row]!r} is not inside its step {step[row]}, "
            f"[{grid[step[row]]!r}, {grid[step[row] + 1]!r})"
        )
    if path.size > 1:
        order = np.lexsort((time, step, path))
        if not np.array_equal(order, np.arange(path.size)):
            return "events must be sorted by (path, step, time)"
    return ""
