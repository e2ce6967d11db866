"""The scheme contract and the per-chunk inputs a scheme steps with.

A scheme is mostly data (which noise forms it supports, whether it handles
jumps, its orders) plus one ``step`` method. The contract for implementers:

1. ``check(model)`` refuses, with an actionable message, any model the scheme
   cannot integrate; :func:`fepg.sde.simulate` calls it before drawing noise.
2. ``step(inputs, k, t, dt, x, u, out=None)`` advances the whole batch ``x``
   (K, n) from ``t`` to ``t + dt`` with the recorded noise of step ``k`` and
   returns the new states, in ``out`` when the scheme supports writing there
   (optional: returning a new array is always allowed). It must not modify
   ``x`` in place (``x`` may be a stored state).
3. The control ``u`` is held constant over the step (sample and hold).
4. Optionally, ``stepper(inputs)`` returns the step function of one chunk,
   ``step(k, t, dt, x, u, out=None)``, which :func:`fepg.sde.simulate` calls for
   k = 0, 1, ..., N-1 in order. It must give the numbers of ``step`` bit for bit;
   it exists so a scheme can do per-chunk work once (the base class just binds
   ``step`` to the inputs).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from .._model import JumpDiffusion
from .._noise import JumpEvents, Noise

__all__ = ["Scheme", "StepFunction", "StepInputs", "event_jumps"]

StepFunction = Callable[..., NDArray[np.float64]]
"""``step(k, t, dt, x, u, out=None) -> x_next`` of one chunk (see :meth:`Scheme.stepper`)."""


@dataclass
class StepInputs:
    """What a scheme needs for one chunk of paths.

    Attributes
    ----------
    model : JumpDiffusion
    noise : Noise
        The chunk's noise; ``dW`` has shape (K, N, m).
    dw : ndarray, shape (N, K, m)
        The increments, time-major and contiguous: ``dw[k]`` is step k.
    dn : ndarray of int, shape (N, K, q)
        Poisson counts, time-major.
    iterated : ndarray, shape (N, K, m, m), or None
        Iterated Itô integrals, time-major.
    event_rows : list of ndarray or None
        ``event_rows[k]``: indices into ``noise.events`` of the events in step k,
        sorted by (path, time).
    cache : dict
        Per-chunk work a scheme computes once and shares between :meth:`Scheme.step`
        and its stepper (e.g. Euler's ``C dW`` for a window of steps), so that both
        read the same numbers.
    wait : callable or None
        ``wait(k)`` blocks until ``dw[:k]`` is drawn and returns how many steps are
        (``fepg.sde._background``); None when all the noise is there. Code that reads
        increments of steps after the current one (a window) must call it first.
    """

    model: JumpDiffusion
    noise: Noise
    dw: NDArray[np.float64]
    dn: NDArray[np.int64]
    iterated: NDArray[np.float64] | None
    event_rows: list[NDArray[np.int64]] | None
    cache: dict = field(default_factory=dict, repr=False)
    wait: Callable[[int], int] | None = None

    @classmethod
    def build(
        cls, model: JumpDiffusion, noise: Noise, wait: Callable[[int], int] | None = None
    ) -> StepInputs:
        rows = None
        ev = noise.events
        if ev is not None and len(ev):
            order = np.lexsort((ev.time, ev.path, ev.step))
            bounds = np.searchsorted(ev.step[order], np.arange(noise.dW.shape[1] + 1))
            rows = [order[bounds[k] : bounds[k + 1]] for k in range(bounds.size - 1)]

        def time_major(a):  # no copy when the noise was drawn here (already time-major)
            return None if a is None else np.ascontiguousarray(np.swapaxes(a, 0, 1))

        return cls(
            model=model,
            noise=noise,
            dw=time_major(noise.dW),
            dn=time_major(noise.dN),
            iterated=time_major(noise.I),
            event_rows=rows,
            wait=wait,
        )

    def events_in_step(self, k: int) -> NDArray[np.int64] | None:
        """Indices of the events in step k, or None when there are none."""
        if self.event_rows is None:
            return None
        rows = self.event_rows[k]
        return rows if rows.size else None


class Scheme(ABC):
    """Base class of the batched one-step schemes."""

    name: ClassVar[str]
    noise_forms: ClassVar[frozenset[str]]
    supports_jumps: ClassVar[bool]
    strong_order: ClassVar[float]
    weak_order: ClassVar[float]
    needs_iterated_integrals: ClassVar[bool] = False

    @classmethod
    def check(cls, model: JumpDiffusion) -> None:
        """Raise ``ValueError`` when this scheme cannot integrate ``model``.

        Parameters
        ----------
        model : JumpDiffusion
            The model to integrate.
        """
        if model.noise not in cls.noise_forms:
            raise ValueError(
                f"method {cls.name!r} supports noise forms {sorted(cls.noise_forms)}, "
                f"but {model.name} declares noise={model.noise!r}"
            )
        if model.jumps is not None and not cls.supports_jumps:
            raise ValueError(
                f"method {cls.name!r} does not handle Poisson jumps; use 'euler' or "
                "'jump_adapted_euler' for jump diffusions"
            )

    def stepper(self, inputs: StepInputs) -> StepFunction:
        """The step function of one chunk: ``step(k, t, dt, x, u, out=None) -> x_next``.

        It is called for k = 0, 1, ..., N-1 in order and returns what
        :meth:`step` returns, bit for bit; a scheme may override this to move
        per-chunk work out of the loop over steps. This base version binds
        :meth:`step` to ``inputs``.

        Parameters
        ----------
        inputs : StepInputs
            The model and the chunk's recorded noise, ``dw`` of shape (N, K, m).

        Returns
        -------
        callable
            ``step(k, t, dt, x, u, out=None)`` with the arguments of :meth:`step`
            after ``inputs``: ``x`` (K, n), ``u`` (K, p) or None, ``out`` (K, n) or
            None; returns the states at ``t + dt``, shape (K, n).
        """
        scheme_step = self.step

        def step(k, t, dt, x, u, out=None):
            return scheme_step(inputs, k, t, dt, x, u, out)

        return step

    @abstractmethod
    def step(
        self,
        inputs: StepInputs,
        k: int,
        t: float,
        dt: float,
        x: NDArray[np.float64],
        u: NDArray[np.float64] | None,
        out: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """Advance the batch ``x`` (K, n) over step ``k``; return the new states.

        Subclasses without a docstring of their own inherit this one.

        Parameters
        ----------
        inputs : StepInputs
            The model and the chunk's recorded noise; step ``k`` reads
            ``inputs.dw[k]`` (K, m) and, where the scheme uses them, the events
            of step k and ``inputs.iterated[k]`` (K, m, m).
        k : int
            Step index (from ``t[k]`` to ``t[k+1]``).
        t : float
            Start time of the step.
        dt : float
            Length of the step.
        x : ndarray, shape (K, n)
            States at ``t``; never modified in place.
        u : ndarray, shape (K, p), or None
            Controls held over the step; None when the drift takes only ``(t, x)``.
        out : ndarray, shape (K, n), optional
            Where to write the new states. Schemes that cannot write there
            ignore it and return a new array.

        Returns
        -------
        ndarray, shape (K, n)
            States at ``t + dt`` (``out`` when the scheme wrote into it).
        """


def event_jumps(
    model: JumpDiffusion,
    events: JumpEvents,
    rows: NDArray[np.int64],
    t: float,
    states: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Jump sizes of the events ``rows``, event i evaluated at ``states[i]``.

    Parameters
    ----------
    model : JumpDiffusion
    events : JumpEvents
    rows : ndarray of int, shape (E,)
        Indices into ``events``.
    t : float
        Time argument passed to the amplitude.
    states : ndarray, shape (E, n)
        Pre-jump state of each event's path.

    Returns
    -------
    ndarray, shape (E, n)
    """
    counters = events.counter[rows]
    jumps = model.jumps
    marks = None
    if jumps.marks is not None:
        marks = np.full((rows.size, jumps.q), np.nan)
        marks[np.arange(rows.size), counters] = events.mark[rows]
    h = np.asarray(jumps.jump_sizes(t, states, marks))
    expected = (rows.size, states.shape[1], jumps.q)
    if h.shape != expected:  # O(1): the amplitude sees a new number of rows every step
        raise ValueError(
            f"{model.name} jump amplitude must return an array of shape {expected} for the "
            f"{rows.size} events of a step (E, n, q), got shape {h.shape}"
        )
    return h[np.arange(rows.size), :, counters]
