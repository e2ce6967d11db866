"""The result of a simulation, and its pickle-free ``.npz`` file format."""

from __future__ import annotations

from dataclasses import dataclass, field
from os import PathLike

import numpy as np
from numpy.typing import NDArray

from ._noise import _EVENT_FIELDS, JumpEvents, Noise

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
        """Write to an ``.npz`` file that :meth:`load` reads without pickle."""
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
        np.savez(file, **arrays)

    @classmethod
    def load(cls, file: str | PathLike) -> Paths:
        """Read a file written by :meth:`save` (``allow_pickle=False``)."""
        with np.load(file, allow_pickle=False) as data:
            d = {k: data[k] for k in data.files}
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
