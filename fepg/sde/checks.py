"""Argument checks shared by every layer of fepg (one definition each).

Each check takes the value and the argument's name, and raises ``ValueError``
(``TypeError`` for a seed of the wrong kind) with a message that names the
argument, what was expected and what was given. They return the value converted
(``float``, ``int`` or a float array), so a caller validates and converts once.
Numbers are real numbers: a bool, a string or a one-element list is refused, not
converted. :func:`output_array` checks what a user's callable returned, once.

This module imports nothing of fepg; every layer above :mod:`fepg.sde` uses it.
"""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "binds",
    "boolean_mask",
    "count",
    "finite",
    "finite_array",
    "flag",
    "method_problems",
    "nonnegative",
    "output_array",
    "parameters",
    "positive",
    "seed",
    "time_grid",
    "weight_matrix",
]


def _real(value: Any) -> float | None:
    """``float(value)`` for a real number (not a bool, a string or a sequence), else None."""
    if isinstance(value, (bool, np.bool_)):
        return None
    if isinstance(value, numbers.Real):
        return float(value)
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
        return float(value)
    return None


def positive(value: Any, name: str) -> float:
    """``float(value)``, checked a finite real number > 0 (bools and strings refused).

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
    v = _real(value)
    if v is None or not np.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return v


def nonnegative(value: Any, name: str) -> float:
    """``float(value)``, checked a finite real number >= 0 (a step size, an exploration level).

    Parameters
    ----------
    value : float
    name : str
        The argument's name, for the error message.

    Returns
    -------
    float
    """
    v = _real(value)
    if v is None or not np.isfinite(v) or v < 0:
        raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
    return v


def flag(value: Any, name: str) -> bool:
    """A switch: ``True`` or ``False`` (a numpy bool too), never a string or a number.

    ``"no"``, ``0.5`` or ``None`` would otherwise be read by their truth value.

    Parameters
    ----------
    value : bool
    name : str
        The argument's name, for the error message.

    Returns
    -------
    bool
    """
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def finite(value: Any, name: str) -> float:
    """``float(value)``, checked a finite real number of any sign (a start time, a target).

    Parameters
    ----------
    value : float
    name : str
        The argument's name, for the error message.

    Returns
    -------
    float
    """
    v = _real(value)
    if v is None or not np.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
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
    kind = np.asarray(value).dtype.kind if not isinstance(value, np.ndarray) else value.dtype.kind
    if kind not in "fiu":  # a bool, a string or an object is not converted into a number
        raise ValueError(f"{name} must be an array of numbers, got {value!r:.80}")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers, got {value!r:.80}") from None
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
    th = finite_array(theta, name)
    if th.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got shape {th.shape}")
    if not np.all(np.isfinite(th)):
        raise ValueError(f"{name} contains NaN or inf")
    return th


def weight_matrix(mat: ArrayLike, size: int, name: str) -> NDArray[np.float64]:
    """A quadratic-cost weight given as a (size, size) matrix or as its diagonal (size,).

    Checked finite and positive semi-definite (a negative weight rewards the error).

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
    try:
        a = np.array(mat, dtype=float)  # a copy: the caller may change its own array later
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of floats, got {mat!r}") from None
    if a.shape == (size,):
        a = np.diag(a)
    if a.shape != (size, size):
        raise ValueError(f"{name} must have shape ({size}, {size}) or ({size},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf")
    if size:
        lowest = float(np.linalg.eigvalsh((a + a.T) / 2).min())
        if lowest < -1e-12 * max(1.0, float(np.abs(a).max())):
            raise ValueError(
                f"{name} must be positive semi-definite (a cost weight), got an eigenvalue "
                f"{lowest:.3g} < 0"
            )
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
    mk = np.array(mask)  # a copy: the caller may change its own array later
    if mk.dtype != bool:
        raise ValueError(f"{name} must be a boolean array, got dtype {mk.dtype}")
    if mk.shape != tuple(shape):
        raise ValueError(f"{name} must have the shape of theta {tuple(shape)}, got {mk.shape}")
    return mk


def seed(value: Any, name: str = "seed") -> Any:
    """A seed (:data:`fepg.sde.SeedLike`): None, an int >= 0, a Generator or a SeedSequence.

    Parameters
    ----------
    value : int, numpy.random.Generator, numpy.random.SeedSequence or None
    name : str
        The argument's name, for the error message.

    Returns
    -------
    object
        ``value`` unchanged (an ``int`` for a numpy integer), to pass to
        ``numpy.random.default_rng`` or :func:`fepg.sde.root_seed`.

    Raises
    ------
    ValueError
        A negative int.
    TypeError
        Anything else (a bool, a float, a string).
    """
    if value is None or isinstance(value, (np.random.Generator, np.random.SeedSequence)):
        return value
    if isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)):
        if value < 0:
            raise ValueError(f"{name} must be an int >= 0, got {value!r}")
        return int(value)
    raise TypeError(
        f"{name} must be None, an int, a numpy Generator or SeedSequence, got "
        f"{type(value).__name__} {value!r}"
    )


def time_grid(t: ArrayLike, name: str = "t", min_points: int = 2) -> NDArray[np.float64]:
    """A time grid: 1-d, at least ``min_points`` finite, strictly increasing times.

    Parameters
    ----------
    t : array_like, shape (N+1,)
    name : str
        The argument's name, for the error message.
    min_points : int
        Fewest times allowed.

    Returns
    -------
    ndarray, shape (N+1,)
    """
    try:
        grid = np.array(t, dtype=float)  # a copy: the caller may change its own array later
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 1-d array of times, got {t!r}") from None
    if grid.ndim != 1 or grid.size < min_points:
        raise ValueError(
            f"{name} must be a 1-d grid with at least {min_points} points, got shape {grid.shape}"
        )
    if not np.all(np.isfinite(grid)):
        raise ValueError(f"{name} contains NaN or inf")
    steps = np.diff(grid)
    if np.any(steps <= 0):
        bad = int(np.flatnonzero(steps <= 0)[0])
        raise ValueError(
            f"{name} must be strictly increasing; {name}[{bad}] = {float(grid[bad])!r} >= "
            f"{name}[{bad + 1}] = {float(grid[bad + 1])!r}"
        )
    return grid


def output_array(
    value: Any, shape: tuple[Any, ...], name: str, *, finite: bool = True
) -> NDArray[np.float64]:
    """What a user's callable returned, as a float array of a known shape, checked finite.

    Call it on the first call of a run (or on every call when that is cheap next to the
    callable itself): a wrong number of rows is then a message naming the callable,
    not a numpy broadcast error later.

    Parameters
    ----------
    value : array_like
        The callable's return value.
    shape : tuple
        The shape expected; an entry that is not an int (e.g. ``"P"``) matches any size.
    name : str
        What returned it, e.g. ``"policy"`` or ``"via point: state_cost"``.
    finite : bool
        Also refuse NaN and inf.

    Returns
    -------
    ndarray, shape ``shape``
    """
    want = tuple(shape)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        what = type(value).__name__
        raise ValueError(f"{name} must return an array of shape {want}, got a {what}") from None
    fits = arr.ndim == len(want) and all(
        not isinstance(w, (int, np.integer)) or got == w
        for got, w in zip(arr.shape, want, strict=True)
    )
    if not fits:
        raise ValueError(f"{name} must return an array of shape {want}, got shape {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} returned NaN or inf")
    return arr


def binds(fn: Any, *args: Any) -> bool:
    """Whether ``fn`` accepts these positional arguments (True when it cannot be told).

    Parameters
    ----------
    fn : callable
    *args
        The positional arguments of the call.

    Returns
    -------
    bool
    """
    import inspect

    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return True
    try:
        sig.bind(*args)
    except TypeError:
        return False
    return True


def method_problems(obj: Any, specs: Any) -> tuple[list[str], bool]:
    """What is wrong with an object's methods against a protocol's, one line each.

    Parameters
    ----------
    obj : object
        The object checked (a user's system, feature map, ...).
    specs : iterable of (str, str, list of tuple)
        ``(name, description, calls)``: the method's name, its signature as the message
        shows it (``"step(t, s, u, xi) -> (K, n)"``), and argument tuples it must accept.

    Returns
    -------
    problems : list of str
        One line per missing, non-callable or ill-signed method.
    ok : bool
        Whether every method is there and accepts its calls.
    """
    import inspect

    problems: list[str] = []
    for attr, want, calls in specs:
        fn = getattr(obj, attr, None)
        if fn is None:
            problems.append(f"missing method {want}")
        elif not callable(fn):
            problems.append(f"{attr} must be a method {want}, got {type(fn).__name__}")
        elif not all(binds(fn, *a) for a in calls):
            problems.append(
                f"{attr} must accept {want.split(' -> ')[0]}, it is {attr}{inspect.signature(fn)}"
            )
    return problems, not problems
