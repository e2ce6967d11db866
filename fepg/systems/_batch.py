"""Batched numpy evaluation of CasADi Functions, and input checks.

A CasADi ``Function`` evaluates one point; ``Function.map(K)`` evaluates K
points in one call, with the points stacked column-wise (``(r, K)`` for a
vector input, ``(r, c K)`` for a matrix output). :class:`Batched` hides that
layout: it takes numpy arrays with the batch first, ``(K, r)``, returns
``(K, r)`` for vector outputs and ``(K, r, c)`` for matrix outputs, and caches
the mapped Function of every batch size it has seen (building a map costs
~0.1-1 ms, calling it once per batch is what makes CasADi fast from Python).
"""

from __future__ import annotations

from collections import OrderedDict

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Batched", "as_batch", "as_sequence", "nonnegative_vector"]

_CACHE_SIZE = 16
"""Mapped Functions kept per :class:`Batched` (one per batch size K)."""


class Batched:
    """Evaluate a single-point CasADi Function on batches of numpy arrays.

    Parameters
    ----------
    fn : casadi.Function
        Inputs are column vectors (``r x 1``); outputs may be matrices.

    Notes
    -----
    An input given with a single row (shape ``(1, r)``) is broadcast to all K
    points by CasADi's ``map`` without copying.
    """

    def __init__(self, fn: ca.Function) -> None:
        self.fn = fn
        self._maps: OrderedDict[int, ca.Function] = OrderedDict()
        self._out_shapes = [fn.size_out(i) for i in range(fn.n_out())]

    def mapped(self, k: int) -> ca.Function:
        """The cached ``fn.map(k)``."""
        f = self._maps.get(k)
        if f is None:
            f = self.fn.map(k, "serial")
            self._maps[k] = f
            if len(self._maps) > _CACHE_SIZE:
                self._maps.popitem(last=False)
        else:
            self._maps.move_to_end(k)
        return f

    def __call__(self, k: int, *args: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        """Evaluate on K points.

        Parameters
        ----------
        k : int
            Batch size K.
        *args : ndarray, shape (K, r_i) or (1, r_i)
            One array per input of ``fn``, batch first.

        Returns
        -------
        tuple of ndarray
            Output i has shape (K, r_i) when it is a column vector, else (K, r_i, c_i).
        """
        res = self.mapped(k)(*[a.T for a in args])
        if not isinstance(res, (list, tuple)):
            res = [res]
        out = []
        for value, (r, c) in zip(res, self._out_shapes, strict=True):
            arr = value.full()
            if c == 1:
                out.append(np.ascontiguousarray(arr.T))
            else:
                out.append(arr.reshape(r, k, c).transpose(1, 0, 2))
        return tuple(out)


def as_batch(
    value: ArrayLike, width: int, name: str, rows: int | None = None
) -> tuple[NDArray[np.float64], bool]:
    """Check and convert a point ``(width,)`` or a batch ``(K, width)``.

    Parameters
    ----------
    value : array_like, shape (width,) or (K, width)
    width : int
        Required number of columns.
    name : str
        Used in the error message.
    rows : int, optional
        Required K.

    Returns
    -------
    batch : ndarray, shape (K, width)
    single : bool
        Whether ``value`` was a single point (1-d).
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be an array of floats, got {type(value).__name__}") from exc
    single = arr.ndim == 1
    if single:
        arr = arr[None, :]
    expected = f"({width},) or (K, {width})" if rows is None else f"({rows}, {width})"
    if arr.ndim != 2 or arr.shape[1] != width or (rows is not None and arr.shape[0] != rows):
        raise ValueError(f"{name} must have shape {expected}, got shape {np.shape(value)}")
    if arr.shape[0] == 0:
        raise ValueError(f"{name} must hold at least one row, got shape {np.shape(value)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr, single


def as_sequence(
    value: ArrayLike, width: int, name: str, steps: int | None = None
) -> tuple[NDArray[np.float64], bool]:
    """Check and convert a sequence ``(T, width)`` or a batch of them ``(K, T, width)``.

    Returns
    -------
    batch : ndarray, shape (K, T, width)
    single : bool
        Whether ``value`` was one sequence (2-d).
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be an array of floats, got {type(value).__name__}") from exc
    single = arr.ndim == 2
    if single:
        arr = arr[None]
    t = "T" if steps is None else str(steps)
    if arr.ndim != 3 or arr.shape[2] != width or (steps is not None and arr.shape[1] != steps):
        raise ValueError(
            f"{name} must have shape ({t}, {width}) or (K, {t}, {width}), got shape "
            f"{np.shape(value)}"
        )
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"{name} must hold at least one step, got shape {np.shape(value)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr, single


def nonnegative_vector(value: ArrayLike, size: int, name: str) -> NDArray[np.float64]:
    """A scalar or ``(size,)`` array broadcast to ``(size,)``, checked finite and >= 0."""
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (size,)).copy()
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a scalar or have shape ({size},), got {value!r}") from exc
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{name} must be finite and >= 0 with shape ({size},), got {value!r}")
    return arr
