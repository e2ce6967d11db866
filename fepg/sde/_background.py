"""Drawing a chunk's Brownian increments on a second thread while the chunk is integrated.

numpy's generators release the GIL while they fill an array, so a thread that draws the
increments of steps ``k, k+1, ...`` runs on another core while the integration, which
holds the GIL for its many small numpy calls, advances through the steps already drawn.
The time of a run then approaches the larger of drawing and integrating instead of their
sum (``benchmarks/bench_sde.py``).

The numbers are those of :func:`~fepg.sde._noise.draw_noise`: each block of
:data:`~fepg.sde.BLOCK_PATHS` paths has its own generator, consumed by this one thread in
the same C order, only in pieces of a few steps (:func:`~fepg.sde._noise.fill_increments`).
Only the Brownian increments are drawn this way: chunks with jumps or iterated integrals,
or whose paths cut a block, are drawn before integrating (:func:`draws_in_background`).
"""

from __future__ import annotations

import os
import threading
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from . import checks
from ._noise import (
    _DRAW_ELEMENTS,
    _DW,
    BLOCK_PATHS,
    Noise,
    _stream,
    fill_increments,
    increment_scale,
)

__all__ = ["MIN_NUMBERS", "BackgroundDraw", "Setting", "background_setting", "draws_in_background"]

Setting = Literal["auto", "on", "off"]

MIN_NUMBERS = 1 << 17
"""Normals a chunk must draw before the default uses a thread (about a millisecond)."""


def background_setting(background_draw: bool | None, executor: object) -> Setting:
    """``simulate``'s ``background_draw`` as a setting for its chunks.

    Parameters
    ----------
    background_draw : bool or None
        The argument (None: the default).
    executor : Executor or None
        ``simulate``'s executor: its workers use the cores, so the default is off.

    Returns
    -------
    {"auto", "on", "off"}
        "auto": a thread for chunks of at least :data:`MIN_NUMBERS` normals.
    """
    if background_draw is None:
        return "auto" if executor is None and _usable_cores() >= 2 else "off"
    return "on" if checks.flag(background_draw, "background_draw") else "off"


def _usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def draws_in_background(
    setting: Setting,
    start: int,
    stop: int,
    n_total: int,
    m: int,
    n_steps: int,
    *,
    has_jumps: bool,
    needs_iterated: bool,
) -> bool:
    """Whether paths ``start .. stop-1`` draw their increments with :class:`BackgroundDraw`.

    Only Brownian increments are drawn on the thread, so the model must have no jumps
    and the scheme need no iterated integrals; the paths must be whole blocks (the last
    block of the run may be short), with at least one Brownian motion and two steps
    (with one there is nothing to overlap).

    Parameters
    ----------
    setting : {"auto", "on", "off"}
        From :func:`background_setting`.
    start, stop : int
        The chunk's paths, numbered in the whole run.
    n_total : int
        Paths of the run.
    m : int
        Brownian motions.
    n_steps : int
        N.
    has_jumps : bool
        The model has Poisson jumps.
    needs_iterated : bool
        The scheme needs iterated integrals.

    Returns
    -------
    bool
    """
    if setting == "off" or has_jumps or needs_iterated or m == 0 or n_steps < 2:
        return False
    if start % BLOCK_PATHS or (stop % BLOCK_PATHS and stop != n_total):
        return False
    return setting == "on" or (stop - start) * n_steps * m >= MIN_NUMBERS


class BackgroundDraw:
    """The Brownian increments of one chunk, drawn by a thread in steps of a few.

    Parameters
    ----------
    root : numpy.random.SeedSequence
        Root of the run.
    t : ndarray, shape (N+1,)
        The time grid.
    start, stop : int
        The chunk's paths (whole blocks, :func:`draws_in_background`).
    m : int
        Brownian motions.

    Attributes
    ----------
    noise : Noise
        The chunk's noise, ``dW`` (K, N, m) a view of :attr:`dw`; its steps ``k >=``
        :attr:`drawn` are not written yet.
    dw : ndarray, shape (N, K, m)
        The time-major, C-contiguous buffer the thread writes.
    drawn : int
        Steps ``0 .. drawn-1`` are complete (only grows).
    """

    def __init__(
        self,
        root: np.random.SeedSequence,
        t: NDArray[np.float64],
        start: int,
        stop: int,
        m: int,
    ) -> None:
        n_steps, n = t.size - 1, stop - start
        self.dw = np.empty((n_steps, n, m))
        self.noise = Noise(
            t=t,
            dW=self.dw.transpose(1, 0, 2),
            dN=np.zeros((n, n_steps, 0), dtype=np.int64),
        )
        self.drawn = 0
        self._label = f"paths {start}..{stop - 1}"
        self._scale = increment_scale(np.diff(t))
        self._blocks = []  # (generator, its paths' view of the buffer), made here, used there
        for lo in range(start, stop, BLOCK_PATHS):
            hi = min(lo + BLOCK_PATHS, stop)
            view = self.dw if (lo, hi) == (start, stop) else self.dw[:, lo - start : hi - start]
            self._blocks.append((_stream(root, lo // BLOCK_PATHS, _DW), view))
        # steps per published piece: one fill call per block (a Python round trip each)
        self._steps = max(1, _DRAW_ELEMENTS // max(1, min(n, BLOCK_PATHS) * m))
        self._ready = threading.Condition()
        self._stop = False
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._draw, name="fepg-draw", daemon=True)
        self._thread.start()

    def _draw(self) -> None:
        n_steps = self.dw.shape[0]
        try:
            for lo in range(0, n_steps, self._steps):
                if self._stop:
                    return
                hi = min(lo + self._steps, n_steps)
                for rng, view in self._blocks:
                    fill_increments(rng, self._scale, view, lo, hi, few_calls=True)
                with self._ready:
                    self.drawn = hi
                    self._ready.notify()
        except BaseException as exc:
            with self._ready:
                self._error = exc
                self._ready.notify()

    def wait(self, k: int) -> int:
        """Block until steps ``0 .. k-1`` are drawn.

        Parameters
        ----------
        k : int
            Steps needed, 1 <= k <= N.

        Returns
        -------
        int
            :attr:`drawn`, at least ``k``.

        Raises
        ------
        RuntimeError
            If drawing failed (the thread's exception is its cause).
        """
        if self.drawn < k:
            with self._ready:
                while self.drawn < k and self._error is None:
                    self._ready.wait()
            if self.drawn < k:
                raise RuntimeError(
                    f"drawing the Brownian increments of {self._label} failed at step "
                    f"{self.drawn}: {type(self._error).__name__}: {self._error}"
                ) from self._error
        return self.drawn

    def close(self) -> None:
        """Stop the thread after its current piece (when the run ended early) and join it."""
        self._stop = True
        self._thread.join()
