"""Argument checks shared by every layer of fepg (one definition each).

Each check takes the value and the argument's name, and raises ``ValueError``
(``TypeError`` for a value of the wrong kind) with a message that names the
argument, what was expected and what was given. They return the value converted
(``float``, ``int`` or a float array), so a caller validates and converts once.

This module imports nothing of fepg; every layer above :mod:`fepg.sde` uses it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "boolean_mask",
    "count",
    "finite_array",
    "nonnegative",
    "parameters",
    "positive",
    "weight_matrix",
]


def positive(value: Any, name: str) -> float:
    """``float(value)``, checked finite and > 0.

    Parameters
    ----------
    value : float
        The value given.
    name : str
        The argument's name, for the error message.

    Returns
    -------
    float
    """
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return v


def nonnegative(value: Any, name: str) -> float:
    """``float(value)``, checked finite and >= 0 (e.g. a step size, an exploration level).

    Parameters
    ----------
    value : float
    name : str
        The argument's name, for the error message.

    Returns
    -------
    float
    """
    v = float(value)
    if not np.isfinite(v) or v < 0:
        raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
    return v


def count(value: Any, name: str, minimum: int = 1) -> int:
    """An integer count >= ``minimum`` (steps, episodes, rollouts, a horizon H); bools refused.

    Parameters
    ----------
    value : int
    name : str
        The argument's name, for the error message.
    minimum : int
        Smallest allowed value.

    Returns
    -------
    int
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")
    return int(value)


def finite_array(value: ArrayLike, name: str) -> NDArray[np.float64]:
    """``value`` as a float array, checked free of NaN and inf.

    Parameters
    ----------
    value : array_like
    name : str
        The argument's name, for the error message.

    Returns
    -------
    ndarray
        A new float array (never a view of ``value``).
    """
    arr = np.array(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def parameters(
    theta: ArrayLike, shape: tuple[int, ...], name: str = "theta"
) -> NDArray[np.float64]:
    """A parameter array of a known shape, finite, as a new float array.

    Parameters
    ----------
    theta : array_like
        The parameters given.
    shape : tuple of int
        The shape expected, e.g. ``(P,)`` or ``(d, m)``.
    name : str
        The argument's name, for the error message.

    Returns
    -------
    ndarray, shape ``shape``
    """
    th = np.array(theta, dtype=float)
    if th.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got shape {th.shape}")
    if not np.all(np.isfinite(th)):
        raise ValueError(f"{name} contains NaN or inf")
    return th


def weight_matrix(mat: ArrayLike, size: int, name: str) -> NDArray[np.float64]:
    """A quadratic-cost weight given as a (size, size) matrix or as its diagonal (size,).

    Parameters
    ----------
    mat : array_like, shape (size, size) or (size,)
    size : int
        Its dimension (n for Q, m for R).
    name : str
        The argument's name, for the error message.

    Returns
    -------
    ndarray, shape (size, size)
    """
    a = np.asarray(mat, dtype=float)
    if a.shape == (size,):
        a = np.diag(a)
    if a.shape != (size, size):
        raise ValueError(f"{name} must have shape ({size}, {size}) or ({size},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf")
    return a


def boolean_mask(mask: ArrayLike | None, shape: tuple[int, ...], name: str = "mask") -> NDArray:
    """A boolean mask of a known shape (``False``: a parameter fixed at zero), or None.

    Parameters
    ----------
    mask : array_like of bool, optional
    shape : tuple of int
        The shape of the parameters it masks.
    name : str
        The argument's name, for the error message.

    Returns
    -------
    ndarray of bool, shape ``shape``, or None
    """
    if mask is None:
        return None
    mk = np.asarray(mask)
    if mk.dtype != bool:
        raise ValueError(f"{name} must be a boolean array, got dtype {mk.dtype}")
    if mk.shape != tuple(shape):
        raise ValueError(f"{name} must have the shape of theta {tuple(shape)}, got {mk.shape}")
    return mk
