"""What a step's callables return, checked in O(1), and the report of a non-finite state.

:func:`~fepg.sde.simulate` calls these in its step loop: the policy's and the
accumulators' outputs are checked for shape every step, and a state that turns NaN or
inf is either raised as :class:`NonFiniteError`, with the input that caused it when it
can be told, or flagged per path.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ._schemes._base import event_jumps

__all__ = [
    "NonFiniteError",
    "accumulator_output",
    "nonfinite_culprit",
    "on_nonfinite_state",
    "policy_output",
]


class NonFiniteError(FloatingPointError):
    """A path produced NaN or inf.

    Parameters
    ----------
    path : int
        Index of the first bad path in the batch.
    step : int
        Step whose result was non-finite (from ``t[step]`` to ``t[step + 1]``).
    time : float
        ``t[step]``.
    method : str
        The scheme in use.
    reason : str, optional
        What was not finite there, when known (e.g. "the policy returned NaN or inf at
        the path's state"), found by evaluating the coefficients once more after the fact.
    """

    def __init__(self, path: int, step: int, time: float, method: str, reason: str = "") -> None:
        self.path, self.step, self.time, self.reason = path, step, time, reason
        self.method = method
        why = f": {reason}" if reason else ""
        super().__init__(
            f"path {path} became non-finite (NaN or inf) in step {step} "
            f"(t = {time:.6g} -> next grid point) with method {method!r}{why}; "
            "pass on_nonfinite='flag' to mark such paths instead of raising"
        )

    def __reduce__(self):
        # rebuilt from its fields (not from the message): it crosses process boundaries
        return (
            type(self),
            (self.path, self.step, self.time, self.method, self.reason),
            self.__dict__,
        )


def accumulator_output(value, name, k, total, j) -> NDArray[np.float64]:
    """An accumulator's output: (K, ...) at step 0, the shape of its total after (O(1))."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"accumulate[{name!r}] must return an array with leading dimension K={k}, got a "
            f"{type(value).__name__} at step {j}"
        ) from None
    if total is None:
        if arr.ndim == 0 or arr.shape[0] != k:
            raise ValueError(
                f"accumulate[{name!r}] must return an array with leading dimension K={k}, "
                f"got shape {arr.shape}"
            )
    elif arr.shape != total.shape:
        raise ValueError(
            f"accumulate[{name!r}] returned shape {arr.shape} at step {j}, but shape "
            f"{total.shape} at step 0: the shape must stay the same"
        )
    return arr


def policy_output(value, k, p, j, tj) -> NDArray[np.float64]:
    """The policy's control (K, p), checked in O(1) (p None: any width, the first call)."""
    try:
        u = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        want = f"({k}, {'p' if p is None else p})"
        raise ValueError(
            f"policy must return an array of shape {want}, got a {type(value).__name__} at "
            f"step {j} (t = {tj:.6g})"
        ) from None
    if u.ndim != 2 or u.shape[0] != k or (p is not None and u.shape[1] != p):
        want = f"({k}, {'p' if p is None else p})"
        at = "" if p is None else f" at step {j} (t = {tj:.6g})"
        raise ValueError(f"policy must return an array of shape {want}, got shape {u.shape}{at}")
    return u


def on_nonfinite_state(x_next, j, tj, bad_step, offset, method, explain=None):
    """After a window's reduction was not finite: raise for the first bad path of step j
    (``bad_step`` None, ``explain(j, row)`` naming the cause) or flag its bad paths."""
    bad = ~np.isfinite(x_next).all(axis=1)
    if not bad.any():  # the sum overflowed although every entry is finite
        return
    if bad_step is None:
        row = int(np.flatnonzero(bad)[0])
        reason = explain(j, row) if explain is not None else ""
        raise NonFiniteError(offset + row, j, float(tj), method, reason)
    new = bad & (bad_step < 0)
    bad_step[new] = j


def nonfinite_culprit(model, inputs, j, tj, x, u, row, has_policy) -> str:
    """Which input of step j was NaN or inf for path ``row`` (after a failure only).

    The coefficients are evaluated once more on the whole chunk at the step's start
    (the state there is finite); a callable that fails now is simply not blamed.
    """
    name = model.name
    with np.errstate(all="ignore"):
        try:
            if has_policy and u is not None and not np.all(np.isfinite(u[row])):
                return "the policy returned NaN or inf at the path's state"
            if not np.all(np.isfinite(inputs.dw[j][row])):
                return "the replayed noise holds NaN or inf (dW)"
            f = np.asarray(model.drift_at(tj, x, u), dtype=float)
            if not np.all(np.isfinite(f[row])):
                return f"the drift of {name} returned NaN or inf at the path's state"
            c = np.asarray(model.diffusion_at(tj, x), dtype=float)
            if not np.all(np.isfinite(c if model.noise == "additive" else c[row])):
                return f"the diffusion of {name} returned NaN or inf at the path's state"
            if model.diffusion_derivative is not None:
                d = np.asarray(model.diffusion_derivative(tj, x), dtype=float)
                if not np.all(np.isfinite(d[row])):
                    return f"the diffusion_derivative of {name} returned NaN or inf"
            ev, rows = inputs.noise.events, inputs.events_in_step(j)
            if model.jumps is not None and rows is not None:
                mine = rows[ev.path[rows] == row]
                if mine.size and not np.all(np.isfinite(ev.mark[mine])):
                    return f"the marks sampler of {name} returned NaN or inf"
                if mine.size:
                    h = np.asarray(
                        event_jumps(model, ev, mine, tj, np.repeat(x[row : row + 1], mine.size, 0))
                    )
                    if not np.all(np.isfinite(h)):
                        return f"the jump amplitude of {name} returned NaN or inf"
        except Exception:  # a diagnosis only: the NonFiniteError is raised anyway
            return ""
    return (
        "every coefficient is finite at the start of the step, so the step itself "
        "overflowed (the path diverges, or the grid is too coarse)"
    )
