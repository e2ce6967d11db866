"""What the features of a linear policy have: the protocol a user's own feature map meets.

:class:`FeatureMap` is the supported extension point for features; :func:`check_feature_map`
says which of its members an object lacks or gets wrong.
"""

from __future__ import annotations

import inspect
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde.checks import binds, count, flag, method_problems

__all__ = ["FeatureMap", "check_feature_map"]


@runtime_checkable
class FeatureMap(Protocol):
    """``φ(t, s)`` of a linear policy ``u = θᵀ φ(t, s)``, with the reference it tracks.

    The supported way to bring one's own features to fepg (e.g.
    :class:`fepg.tasks.TrackingTask` with one's own system): the tasks and loops use
    only the members below, e.g. :class:`fepg.tasks.ArmFeatures`. :func:`check_feature_map`
    names every member an object lacks or gets wrong; ``isinstance(obj, FeatureMap)``
    only tests that the names exist.

    Attributes
    ----------
    state_jacobian_varies : bool, optional
        A class attribute: True when ∂φ/∂s depends on t or s (the loops then call
        ``state_jacobian(times, states)`` along a trajectory); False or absent for a
        constant ∂φ/∂s (``state_jacobian()``).

    Notes
    -----
    Members and shapes (K states, n the state size, d the number of features):

    - ``φ(t, s)`` (``__call__``): t a float with s (n,) -> (d,); t (K,) with s (K, n)
      -> (K, d).
    - ``targets(t)``: the reference s*(t); t a float -> (n,), t (T,) -> (T, n).
    - ``state_jacobian(t=0.0, s=None)``: ∂φ/∂s, (d, n); or (K, d, n) for t (K,) and
      s (K, n).
    """

    def __call__(self, t: ArrayLike, s: ArrayLike) -> NDArray[np.float64]:
        """t (K,), s (K, n) -> (K, d); or t float, s (n,) -> (d,).

        Parameters
        ----------
        t : float or array_like, shape (K,)
            Times, shared or one per state.
        s : array_like, shape (K, n) or (n,)
            States.

        Returns
        -------
        ndarray, shape (K, d) (or (d,) for a 1-d ``s``)
            The features φ(t, s).
        """
        ...

    def targets(self, t: ArrayLike) -> NDArray[np.float64]:
        """The reference s*(t).

        Parameters
        ----------
        t : array_like, shape (T,)
            Times.

        Returns
        -------
        ndarray, shape (T, n)
            The desired states.
        """
        ...

    def state_jacobian(self, t: ArrayLike = 0.0, s: ArrayLike | None = None) -> NDArray:
        """∂φ/∂s: (d, n), or (K, d, n) for times t (K,) and states s (K, n).

        The loops call ``state_jacobian()`` when the class attribute
        ``state_jacobian_varies`` is false or absent (a constant Jacobian), and
        ``state_jacobian(times, states)`` along a trajectory when it is true.

        Parameters
        ----------
        t : float or array_like, shape (K,)
            Times.
        s : array_like, shape (K, n), optional
            States (may be ignored by maps whose Jacobian is constant in s).

        Returns
        -------
        ndarray, shape (d, n) or (K, d, n)
        """
        ...


def _output(value: Any, shape: tuple[Any, ...], call: str) -> tuple[NDArray | None, str | None]:
    """A probe call's output as an array of ``shape`` ("d" matches any size), or the problem."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None, f"{call} must return an array of shape {shape}, got a {type(value).__name__}"
    fits = arr.ndim == len(shape) and all(
        not isinstance(w, int) or got == w for got, w in zip(arr.shape, shape, strict=True)
    )
    if not fits:
        return None, f"{call} must return shape {shape}, got shape {arr.shape}"
    if not np.all(np.isfinite(arr)):
        return None, f"{call} returned NaN or inf"
    return arr, None


def _probe(features: Any, n_states: int | None) -> list[str]:
    """Call the members as the tasks and loops do; the problems of their outputs."""
    problems: list[str] = []

    def run(call: str, fn: Any, shape: tuple[Any, ...]) -> NDArray | None:
        try:
            value = fn()
        except Exception as exc:  # any failure of the user's method is reported, not raised
            problems.append(f"{call} raised {type(exc).__name__}: {exc}")
            return None
        arr, problem = _output(value, shape, call)
        if problem:
            problems.append(problem)
        return arr

    want_n = "n" if n_states is None else n_states
    s0 = run("targets(0.0)", lambda: features.targets(0.0), (want_n,))
    run("targets(t (2,))", lambda: features.targets(np.zeros(2)), (2, want_n))
    if s0 is None:
        return problems
    n = s0.shape[0]
    two = np.stack([s0, s0])
    phi = run(f"φ(0.0, s ({n},))", lambda: features(0.0, s0), ("d",))
    d = "d" if phi is None else phi.shape[0]
    run(f"φ(t (2,), s (2, {n}))", lambda: features(np.zeros(2), two), (2, d))
    varies = getattr(features, "state_jacobian_varies", False)
    if varies:
        run(
            f"state_jacobian(t (2,), s (2, {n}))",
            lambda: features.state_jacobian(np.zeros(2), two),
            (2, d, n),
        )
    else:
        run("state_jacobian()", lambda: features.state_jacobian(), (d, n))
    return problems


def check_feature_map(features: Any, *, probe: bool = True, n_states: int | None = None) -> None:
    """Check that an object meets :class:`FeatureMap`; raise naming every member it gets wrong.

    Checks that the object is callable as ``φ(t, s)``, has ``targets(t)`` and
    ``state_jacobian(t=0.0, s=None)``, and that ``state_jacobian_varies``, if present, is
    a bool. With ``probe``, it then calls them as the tasks and loops do, at t = 0 on the
    reference state s*(0) = ``targets(0.0)``, alone and as a batch of 2, and checks the
    shapes of what they return: ``targets`` (n,) and (2, n), ``φ`` (d,) and (2, d),
    ``state_jacobian`` (d, n) (or (2, d, n) when ``state_jacobian_varies``); all finite.

    Parameters
    ----------
    features : object
        The feature map to check, e.g. an instance of the user's own class.
    probe : bool
        Also call the members and check their outputs' shapes.
    n_states : int, optional
        The state size n of the system the features are for (e.g.
        ``system.n_states``); checked against ``targets``.

    Raises
    ------
    TypeError
        Listing every missing or ill-typed member and every output of the wrong
        shape, one per line.
    """
    probe = flag(probe, "probe")
    if n_states is not None:
        n_states = count(n_states, "n_states")
    problems: list[str] = []
    members_ok = True
    if not callable(features):
        problems.append("φ(t, s) -> (K, d): the object is not callable (it needs __call__)")
        members_ok = False
    elif not binds(features, 0.0, None):
        problems.append(f"__call__ must accept φ(t, s), it is {inspect.signature(features)}")
        members_ok = False
    found, ok = method_problems(
        features,
        (
            ("targets", "targets(t) -> s*(t): t (T,) -> (T, n)", [(0.0,)]),
            (
                "state_jacobian",
                "state_jacobian(t=0.0, s=None) -> ∂φ/∂s: (d, n), or (K, d, n) for t (K,), s (K, n)",
                [(), (0.0, None)],
            ),
        ),
    )
    problems += found
    members_ok = members_ok and ok
    varies = getattr(features, "state_jacobian_varies", False)
    if not isinstance(varies, (bool, np.bool_)):
        problems.append(
            f"state_jacobian_varies must be a bool, got {type(varies).__name__} {varies!r}"
        )
        members_ok = False
    if probe and members_ok:
        problems += _probe(features, n_states)
    if problems:
        lines = "\n".join(f"  - {p}" for p in problems)
        raise TypeError(
            f"{type(features).__name__} does not meet the fepg.tasks.FeatureMap protocol:\n{lines}"
        )
