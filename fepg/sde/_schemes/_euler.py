"""Euler–Maruyama: x' = x + F dt + C dW + sum of jumps evaluated at x (DESIGN.md §1)."""

from __future__ import annotations

import numpy as np

from .._model import _checked
from ._base import Scheme, StepInputs, event_jumps

__all__ = ["Euler", "euler_diffusion_step"]


def euler_diffusion_step(model, t, dt, x, u, dw, out=None):
    """x + F(t, x, u) dt + C(t, x) dw for a batch, written into ``out`` when given."""
    # (u is None exactly when the drift takes (t, x): simulate checked it)
    f = model.drift(t, x) if u is None else model.drift(t, x, u)
    if f.__class__ is not np.ndarray or f.shape != x.shape:  # O(1): drift_at's check, inlined
        f = _checked(f, x.shape, f"{model.name} drift")
    # never modify the user's drift array in place (it may be cached)
    x_next = np.multiply(f, dt, out=out)
    x_next += x
    if dw.shape[1]:  # m = 0: an ODE, nothing to add
        x_next += model.apply_diffusion(model.diffusion_at(t, x), dw)
    return x_next


class Euler(Scheme):
    """Euler–Maruyama, batched over paths.

    ``x_{k+1} = x_k + F(t_k, x_k, u_k) dt + C(t_k, x_k) dW_k + h(t_k, x_k) dP_k``.
    Jumps in a step are all evaluated at the state at the start of the step.
    Strong order 0.5 (1.0 with additive noise and no jumps), weak order 1.
    """

    name = "euler"
    noise_forms = frozenset({"general", "diagonal", "additive"})
    supports_jumps = True
    strong_order = 0.5
    weak_order = 1.0

    def step(self, inputs: StepInputs, k, t, dt, x, u, out=None):
        model = inputs.model
        x_next = euler_diffusion_step(model, t, dt, x, u, inputs.dw[k], out)
        rows = None if inputs.event_rows is None else inputs.events_in_step(k)
        if rows is not None:
            events = inputs.noise.events
            paths = events.path[rows]
            np.add.at(x_next, paths, event_jumps(model, events, rows, t, x[paths]))
        return x_next
