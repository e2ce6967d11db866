"""What a discrete-time system of fepg has: the protocol a user's own system meets.

:class:`System` is the supported extension point for systems; :func:`check_system` says
which of its members an object lacks or gets wrong.
"""

from __future__ import annotations

import numbers
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde.checks import flag, method_problems

__all__ = ["System", "check_system"]


@runtime_checkable
class System(Protocol):
    """A discrete-time controlled system ``s_{k+1} = T(t_k, s_k, u_k, ξ_k)``.

    The supported way to bring one's own model to fepg: every loop, LQR and
    rollout of fepg (:func:`closed_loop_rollout`, :func:`tracking_lqr`,
    :func:`multi_step_jacobians` on its ``jacobians``, :class:`fepg.tasks.TrackingTask`)
    uses only these members. A CasADi model gets all of them (and ``rollout``,
    ``sde()``) from :func:`casadi_system`; a class written by hand is checked by
    :func:`check_system`, which names every member missing or of the wrong type or
    shape. ``isinstance(obj, System)`` only tests that the names exist.

    Attributes
    ----------
    dt : float
        Step length [s], > 0; step k is at ``t0 + k dt``.
    n_states : int
        n >= 1, the size of s.
    n_controls : int
        m >= 1, the size of u.
    n_noise : int
        The size of the standard normal step noise ξ (>= 0; 0 for a deterministic
        system).

    Notes
    -----
    Members and shapes (K states of a batch, T steps of a trajectory):

    - ``step(t, s, u, xi=None)``: t a float or (K,), s (K, n), u (K, m), xi
      (K, n_noise) or omitted (zero) -> (K, n); a single state s (n,) with u (m,)
      -> (n,) (:func:`closed_loop_rollout` then passes xi of shape (1, n_noise)).
    - ``jacobians(states, controls, xi=None, t0=0.0)``: states (T, n), controls (T, m),
      xi (T, n_noise) or omitted -> ``(A, B)``, A (T, n, n) = ∂s_{k+1}/∂s_k and
      B (T, n, m) = ∂s_{k+1}/∂u_k; the loops pass ``t0`` positionally.

    :func:`iterative_lqr` also calls ``rollout(s0, controls, xi, t0)`` -> (T+1, n),
    which :class:`DiscreteSystem` has.
    """

    dt: float
    n_states: int
    n_controls: int
    n_noise: int

    def step(
        self, t: ArrayLike, s: ArrayLike, u: ArrayLike, xi: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """``s_{k+1}`` from t, s (K, n), u (K, m), ξ (K, n_noise).

        Parameters
        ----------
        t : float or array_like, shape (K,)
            Time of the step (used by time-varying systems only).
        s : array_like, shape (K, n) or (n,)
            States.
        u : array_like, shape (K, m) or (m,)
            Controls, one row per state.
        xi : array_like, shape (K, n_noise), optional
            Standard normal step noise; zero when omitted.

        Returns
        -------
        ndarray, shape (K, n) (or (n,) for a 1-d ``s``)
            The next states.
        """
        ...

    def jacobians(
        self, states: ArrayLike, controls: ArrayLike, xi: ArrayLike | None = None, t0: float = 0.0
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """One-step Jacobians A (T, n, n) and B (T, n, m) along a trajectory.

        Parameters
        ----------
        states : array_like, shape (T, n)
            ``s_0 .. s_{T-1}`` (a rollout without its final state).
        controls : array_like, shape (T, m)
            ``u_0 .. u_{T-1}``.
        xi : array_like, shape (T, n_noise), optional
            The noise of each step; zero when omitted.
        t0 : float
            Time of step 0 (step k at ``t0 + k dt``); the loops pass it positionally.

        Returns
        -------
        A : ndarray, shape (T, n, n)
            ``∂s_{k+1}/∂s_k``.
        B : ndarray, shape (T, n, m)
            ``∂s_{k+1}/∂u_k``.
        """
        ...


_STEP = "step(t, s, u, xi=None) -> s_next: s (K, n), u (K, m), xi (K, n_noise) -> (K, n)"
_JACOBIANS = (
    "jacobians(states, controls, xi=None, t0=0.0) -> (A, B): states (T, n), controls (T, m) "
    "-> A (T, n, n), B (T, n, m)"
)


def _integer(value: Any) -> bool:
    return isinstance(value, (numbers.Integral, np.integer)) and not isinstance(
        value, (bool, np.bool_)
    )


def _sizes(system: Any, problems: list[str]) -> tuple[float, int, int, int] | None:
    """dt, n, m, n_noise, checked; None (with the problems listed) when one is wrong."""
    specs = (
        ("dt", "a finite float > 0, the step length"),
        ("n_states", "an int >= 1, the size n of s"),
        ("n_controls", "an int >= 1, the size m of u"),
        ("n_noise", "an int >= 0, the size of the step noise ξ"),
    )
    values = []
    for attr, want in specs:
        if not hasattr(system, attr):
            problems.append(f"missing attribute {attr} ({want})")
            values.append(None)
            continue
        v = getattr(system, attr)
        if attr == "dt":
            real = isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))
            ok = real and bool(np.isfinite(v)) and v > 0
        else:
            ok = _integer(v) and v >= (0 if attr == "n_noise" else 1)
        if not ok:
            problems.append(f"{attr} must be {want}, got {type(v).__name__} {v!r}")
            values.append(None)
        else:
            values.append(v)
    if any(v is None for v in values):
        return None
    dt, n, m, q = values
    return float(dt), int(n), int(m), int(q)


def _shape_problem(value: Any, shape: tuple[int, ...], call: str, part: str = "") -> str | None:
    """What is wrong with one output of a probe call (None when nothing is)."""
    what = f"{part} of shape {shape}" if part else f"shape {shape}"
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return f"{call} must return {what}, got a {type(value).__name__}"
    if arr.shape != shape:
        return f"{call} must return {what}, got shape {arr.shape}"
    if not np.all(np.isfinite(arr)):
        return f"{call} returned NaN or inf" + (f" in {part}" if part else "")
    return None


def _probe(system: Any, sizes: tuple[float, int, int, int], s: Any, u: Any) -> list[str]:
    """Call step and jacobians once on a point and a batch; the problems of their outputs."""
    _, n, m, q = sizes
    s0 = np.zeros(n) if s is None else np.asarray(s, dtype=float)
    u0 = np.zeros(m) if u is None else np.asarray(u, dtype=float)
    if s0.shape != (n,) or u0.shape != (m,):
        raise ValueError(
            f"s and u must have shapes ({n},) and ({m},) for this system, got {s0.shape} "
            f"and {u0.shape}"
        )
    k = 3
    ss, uu, xx = np.tile(s0, (k, 1)), np.tile(u0, (k, 1)), np.zeros((k, q))
    problems = []
    calls = [
        (
            f"step(0.0, s ({n},), u ({m},), xi (1, {q}))",
            lambda: system.step(0.0, s0, u0, np.zeros((1, q))),
            [(n,)],
        ),
        (
            f"step(0.0, s ({k}, {n}), u ({k}, {m}), xi ({k}, {q}))",
            lambda: system.step(0.0, ss, uu, xx),
            [(k, n)],
        ),
        (
            f"step(0.0, s ({k}, {n}), u ({k}, {m}))",
            lambda: system.step(0.0, ss, uu),
            [(k, n)],
        ),
        (
            f"jacobians(states ({k}, {n}), controls ({k}, {m}), xi ({k}, {q}), 0.0)",
            lambda: system.jacobians(ss, uu, xx, 0.0),
            [(k, n, n), (k, n, m)],
        ),
        (
            f"jacobians(states ({k}, {n}), controls ({k}, {m}))",
            lambda: system.jacobians(ss, uu),
            [(k, n, n), (k, n, m)],
        ),
    ]
    for call, run, shapes in calls:
        try:
            out = run()
        except Exception as exc:  # any failure of the user's method is reported, not raised
            problems.append(f"{call} raised {type(exc).__name__}: {exc}")
            continue
        if len(shapes) == 1:
            found = [_shape_problem(out, shapes[0], call)]
        elif not isinstance(out, (tuple, list)) or len(out) != 2:
            found = [f"{call} must return a tuple (A, B), got {type(out).__name__}"]
        else:
            found = [_shape_problem(v, sh, call, name) for v, sh, name in
                     zip(out, shapes, ("A", "B"), strict=True)]  # fmt: skip
        problems += [p for p in found if p]
    return problems


def check_system(
    system: Any, *, probe: bool = True, s: ArrayLike | None = None, u: ArrayLike | None = None
) -> None:
    """Check that an object meets :class:`System`; raise naming every member it gets wrong.

    Checks the attributes ``dt`` (a float > 0), ``n_states``, ``n_controls`` (ints >= 1)
    and ``n_noise`` (an int >= 0), and that ``step`` and ``jacobians`` are methods taking
    ``(t, s, u, xi=None)`` and ``(states, controls, xi=None, t0=0.0)``. With ``probe``,
    it then calls them as the loops do, on one point ``(s, u)`` and on a batch of 3 copies
    of it (ξ = 0), and checks the shapes of what they return: ``step`` -> (n,) for one
    state, (K, n) for a batch; ``jacobians`` -> A (T, n, n), B (T, n, m); all finite.

    Parameters
    ----------
    system : object
        The system to check, e.g. an instance of the user's own class.
    probe : bool
        Also call ``step`` and ``jacobians`` and check their outputs' shapes.
    s : array_like, shape (n,), optional
        The state of the probe; zero by default (pass a regular point if zero is not).
    u : array_like, shape (m,), optional
        The control of the probe; zero by default.

    Raises
    ------
    TypeError
        Listing every missing or ill-typed member and every output of the wrong
        shape, one per line.
    """
    probe = flag(probe, "probe")
    problems: list[str] = []
    sizes = _sizes(system, problems)
    found, methods_ok = method_problems(
        system,
        (
            ("step", _STEP, [(0.0, None, None, None), (0.0, None, None)]),
            ("jacobians", _JACOBIANS, [(None, None, None, 0.0), (None, None)]),
        ),
    )
    problems += found
    if probe and sizes is not None and methods_ok:
        problems += _probe(system, sizes, s, u)
    if problems:
        lines = "\n".join(f"  - {p}" for p in problems)
        raise TypeError(
            f"{type(system).__name__} does not meet the fepg.systems.System protocol:\n{lines}"
        )
