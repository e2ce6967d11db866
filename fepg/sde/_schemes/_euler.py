"""Euler–Maruyama: x' = x + F dt + C dW + sum of jumps evaluated at x."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from .._model import _checked
from ._base import Scheme, StepFunction, StepInputs, event_jumps

__all__ = [
    "ConstantNoise",
    "Euler",
    "constant_noise",
    "diffusion_term",
    "euler_diffusion_step",
    "euler_stepper",
    "general_noise_term",
]

_WINDOW_ELEMENTS = 1 << 17
"""Constant additive noise: ``C dW`` is computed for at most this many numbers (1 MiB)
of consecutive steps at a time, in one matrix product."""

_WINDOW_FLOPS = 1 << 17
"""...and for at most this many multiplications (rows x n x m), below the 4 x 65536 from
which OpenBLAS splits a product over threads (which then compete with other processes)."""


def general_noise_term(c: NDArray[np.float64], dw: NDArray[np.float64]) -> NDArray[np.float64]:
    """``C dW`` per path for general noise.

    When ``c`` has stride 0 along the paths (one matrix for every path, e.g. an
    ``np.broadcast_to`` view) this is one matrix product ``dW @ C[0].T``, as for
    additive noise; otherwise ``einsum("knm,km->kn", order="F")`` (the F order lets
    einsum run its inner loop over the K paths instead of over the m columns).

    Parameters
    ----------
    c : ndarray, shape (K, n, m)
        The diffusion of each path.
    dw : ndarray, shape (K, m)
        The Brownian increments of the step.

    Returns
    -------
    ndarray, shape (K, n)
    """
    if c.strides[0] == 0:  # C.T made C-contiguous, as apply_diffusion does for additive noise
        return dw @ np.ascontiguousarray(c[0].T)
    return np.einsum("knm,km->kn", c, dw, order="F")


def diffusion_term(model, t, x, dw):
    """``C(t, x) dW`` for a batch in the model's declared noise form, shape (K, n).

    General noise by :func:`general_noise_term`, the other forms by
    ``model.apply_diffusion``.
    """
    c = model.diffusion_at(t, x)
    if model.noise != "general":
        return model.apply_diffusion(c, dw)
    if c.shape[-1] != dw.shape[1]:
        model.apply_diffusion(c, dw)  # raises the model's error naming m
    return general_noise_term(c, dw)


class ConstantNoise:
    """``C dW`` of a constant additive C over one chunk, a window of steps at a time.

    The window holding step k covers steps ``lo .. hi - 1`` with ``lo`` the multiple
    of :attr:`span` at or below k, computed by one ``matmul`` of the window's
    (steps x K, m) increments with ``C.T``. :meth:`Euler.step` and Euler's stepper
    read the same windows (the instance is kept in ``StepInputs.cache``), so they
    agree bit for bit whatever the BLAS does with the number of rows.

    Parameters
    ----------
    dw : ndarray, shape (N, K, m)
        The chunk's increments, C-contiguous (``StepInputs.dw``).
    c_t : ndarray, shape (m, n)
        ``C.T``, C-contiguous.
    wait : callable, optional
        ``wait(k)`` blocks until ``dw[:k]`` is drawn (``StepInputs.wait``).
    """

    def __init__(
        self,
        dw: NDArray[np.float64],
        c_t: NDArray[np.float64],
        wait: Callable[[int], int] | None = None,
    ) -> None:
        n_steps, k_paths, m = dw.shape
        n = c_t.shape[1]
        rows = min(_WINDOW_ELEMENTS // max(1, n), _WINDOW_FLOPS // max(1, n * m))
        self.span = max(1, min(n_steps, rows // max(1, k_paths)))
        self.n_steps, self.k_paths, self.c_t = n_steps, k_paths, c_t
        self._dw_rows = dw.reshape(n_steps * k_paths, m)  # a view: dw is C-contiguous
        self._rows = np.empty((self.span * k_paths, n))
        self.window = self._rows.reshape(self.span, k_paths, n)
        """``window[k - lo]`` is ``C dW`` of step k, for ``lo <= k < hi``."""
        self.lo = self.hi = 0
        self._wait = wait

    def load(self, k: int) -> None:
        """Compute the window that holds step ``k``."""
        lo = k - k % self.span
        hi = min(lo + self.span, self.n_steps)
        kp = self.k_paths
        if self._wait is not None:
            self._wait(hi)
        np.matmul(self._dw_rows[lo * kp : hi * kp], self.c_t, out=self._rows[: (hi - lo) * kp])
        self.lo, self.hi = lo, hi

    def term(self, k: int) -> NDArray[np.float64]:
        """``C dW`` of step ``k``, shape (K, n) (a view into the window)."""
        if not self.lo <= k < self.hi:
            self.load(k)
        return self.window[k - self.lo]


def constant_noise(inputs: StepInputs) -> ConstantNoise | None:
    """The chunk's :class:`ConstantNoise` (made once, kept in ``inputs.cache``), or None
    unless the model has a constant additive C and m > 0."""
    model = inputs.model
    if model.constant_diffusion is None or not inputs.dw.shape[2]:
        return None
    windows = inputs.cache.get(ConstantNoise)
    if windows is None:
        windows = inputs.cache[ConstantNoise] = ConstantNoise(
            inputs.dw, model._constant_diffusion_t, inputs.wait
        )
    return windows


def euler_diffusion_step(model, t, dt, x, u, dw, out=None, noise_term=None):
    """``((F(t, x, u) dt) + x) + C(t, x) dw`` for a batch, written into ``out`` when given.

    ``noise_term``: ``C dw`` when already computed (:class:`ConstantNoise`), else it is
    :func:`diffusion_term`.
    """
    # (u is None exactly when the drift takes (t, x): simulate checked it)
    f = model.drift(t, x) if u is None else model.drift(t, x, u)
    if f.__class__ is not np.ndarray or f.shape != x.shape:  # O(1): drift_at's check, inlined
        f = _checked(f, x.shape, f"{model.name} drift")
    # never modify the user's drift array in place (it may be cached)
    x_next = np.multiply(f, dt, out=out)
    x_next += x
    if dw.shape[1]:  # m = 0: an ODE, nothing to add
        x_next += diffusion_term(model, t, x, dw) if noise_term is None else noise_term
    return x_next


def euler_stepper(inputs: StepInputs) -> StepFunction:
    """The Euler step of a chunk without jump events, with its invariant work hoisted.

    The operations of :func:`euler_diffusion_step` with the noise term of
    :meth:`Euler.step`, in the same order (``((F dt) + x) + C dW``, so the same
    numbers bit for bit), minus the Python overhead that does not depend on the step:
    the model's attributes are looked up once, and a constant additive C reads ``C dW``
    from the chunk's :class:`ConstantNoise` windows.

    Parameters
    ----------
    inputs : StepInputs
        The model and the chunk's noise; ``inputs.dw`` has shape (N, K, m).

    Returns
    -------
    callable
        ``step(k, t, dt, x, u, out=None) -> x_next``, shapes as in :meth:`Scheme.step`.
    """
    model, dw = inputs.model, inputs.dw
    drift, takes_control, name = model.drift, model.takes_control, f"{model.name} drift"
    m = dw.shape[2]
    multiply, ndarray = np.multiply, np.ndarray
    # The variants below share their first lines (inlined: a call per step costs).
    if m == 0:  # an ODE

        def step(k, t, dt, x, u, out=None):
            f = drift(t, x, u) if takes_control else drift(t, x)
            if f.__class__ is not ndarray or f.shape != x.shape:  # O(1), as drift_at
                f = _checked(f, x.shape, name)
            x_next = multiply(f, dt, out=out)  # never modify the user's drift in place
            x_next += x
            return x_next

        return step

    windows = constant_noise(inputs)
    if windows is not None:
        window = windows.window

        def step(k, t, dt, x, u, out=None):
            if not windows.lo <= k < windows.hi:
                windows.load(k)
            f = drift(t, x, u) if takes_control else drift(t, x)
            if f.__class__ is not ndarray or f.shape != x.shape:
                f = _checked(f, x.shape, name)
            x_next = multiply(f, dt, out=out)
            x_next += x
            x_next += window[k - windows.lo]
            return x_next

        return step

    diffusion_at, apply_diffusion = model.diffusion_at, model.apply_diffusion
    if model.noise == "general":

        def step(k, t, dt, x, u, out=None):
            f = drift(t, x, u) if takes_control else drift(t, x)
            if f.__class__ is not ndarray or f.shape != x.shape:
                f = _checked(f, x.shape, name)
            x_next = multiply(f, dt, out=out)
            x_next += x
            c = diffusion_at(t, x)
            if c.shape[-1] != m:
                apply_diffusion(c, dw[k])  # raises the model's error naming m
            x_next += general_noise_term(c, dw[k])
            return x_next

        return step

    def step(k, t, dt, x, u, out=None):
        f = drift(t, x, u) if takes_control else drift(t, x)
        if f.__class__ is not ndarray or f.shape != x.shape:
            f = _checked(f, x.shape, name)
        x_next = multiply(f, dt, out=out)
        x_next += x
        x_next += apply_diffusion(diffusion_at(t, x), dw[k])
        return x_next

    return step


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

    def stepper(self, inputs: StepInputs) -> StepFunction:
        """:func:`euler_stepper` for a chunk without jump events, else :meth:`step` bound.

        Parameters
        ----------
        inputs : StepInputs
            The model and the chunk's recorded noise.

        Returns
        -------
        callable
            ``(k, t, dt, x, u, out) -> x_next``.
        """
        if inputs.event_rows is None:
            return euler_stepper(inputs)
        return super().stepper(inputs)

    def step(self, inputs: StepInputs, k, t, dt, x, u, out=None):
        model = inputs.model
        windows = constant_noise(inputs)
        term = None if windows is None else windows.term(k)
        x_next = euler_diffusion_step(model, t, dt, x, u, inputs.dw[k], out, term)
        rows = None if inputs.event_rows is None else inputs.events_in_step(k)
        if rows is not None:
            events = inputs.noise.events
            paths = events.path[rows]
            np.add.at(x_next, paths, event_jumps(model, events, rows, t, x[paths]))
        return x_next
