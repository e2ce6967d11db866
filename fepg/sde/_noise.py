"""Recorded noise: Brownian increments, Poisson counts, jump events, iterated integrals.

Random numbers are drawn in *blocks* of :data:`BLOCK_PATHS` paths (the last
block of a run holds the remainder). Block ``b`` of a seed uses its own streams,
``SeedSequence(entropy, spawn_key=(b, kind))``, one per kind of noise, and is
always drawn whole. Hence results for a seed do not depend on how the paths are
split into chunks; chunks made of whole blocks draw nothing twice.

Increments are drawn *time-major* (step, path, component), so a scheme reads
the increments of one step from contiguous memory; ``Noise.dW`` is the
(K, N, m) view of that storage. Batches of different sizes share the same
streams, but their numbers differ (a block's draw order interleaves its paths).

A :class:`Noise` can be passed back to :func:`fepg.sde.simulate` to reproduce
paths exactly (common random numbers).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from . import checks
from ._levy import iterated_ito_integrals

__all__ = [
    "BLOCK_PATHS",
    "JumpEvents",
    "Noise",
    "SeedLike",
    "brownian_increments",
    "concatenate",
    "draw_brownian_increments",
    "draw_noise",
    "root_seed",
]

BLOCK_PATHS = 1024
"""Paths per random-number block (the unit of chunk-invariant seeding)."""


_DW, _COUNTS, _TIMES, _MARKS, _BRIDGE, _LEVY = range(6)

SeedLike = int | np.random.Generator | np.random.SeedSequence | None


def root_seed(seed: SeedLike) -> np.random.SeedSequence:
    """Turn a seed, Generator or SeedSequence into the root SeedSequence of a run.

    Parameters
    ----------
    seed : int, Generator, SeedSequence or None
        The run's randomness (None: fresh entropy).

    Returns
    -------
    numpy.random.SeedSequence
        The root from which every block's streams are spawned.
    """
    seed = checks.seed(seed)
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, np.random.Generator):
        return np.random.SeedSequence(seed.integers(0, 2**63, size=4).tolist())
    return np.random.SeedSequence(seed)


def _stream(root: np.random.SeedSequence, *key: int) -> np.random.Generator:
    """The generator of one (block, kind[, group]) of a run."""
    ss = np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, *key))
    return np.random.Generator(np.random.PCG64(ss))


def brownian_increments(
    rng: np.random.Generator, dt: NDArray[np.float64], out: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Fill ``out`` with Brownian increments N(0, dt[k]) drawn time-major, in place.

    The numbers are those of ``rng.normal(0.0, scale, out.shape)`` with
    ``scale = sqrt(dt[0])`` on a uniform grid (steps equal to 1e-12 relative) and
    ``sqrt(dt)[:, None, None]`` otherwise: the same standard normals in the same
    (C) order, each multiplied by its scale once. They are drawn into ``out``
    (``standard_normal(out=...)``) a few steps at a time and each piece is scaled
    while it is in cache, so nothing is allocated and memory is crossed once.

    Parameters
    ----------
    rng : numpy.random.Generator
        The stream; consumed in the C order of ``out``.
    dt : ndarray, shape (N,)
        Step lengths.
    out : ndarray, shape (N, P, m)
        Where to write; each ``out[k]`` must be C-contiguous (e.g. ``buffer[:, lo:hi]``
        of a C-contiguous (N, K, m) buffer), the whole need not be.

    Returns
    -------
    ndarray, shape (N, P, m)
        ``out``.
    """
    fill_increments(rng, increment_scale(dt), out, 0, out.shape[0])
    return out


def increment_scale(dt: NDArray[np.float64]) -> NDArray[np.float64]:
    """The standard deviation of each step's increments, shape (N,).

    ``sqrt(dt[0])`` for every step on a uniform grid (steps equal to 1e-12 relative),
    so that rounding in ``np.diff`` of a ``linspace`` does not change the numbers;
    ``sqrt(dt)`` otherwise.
    """
    if not dt.size:
        return np.sqrt(dt)
    uniform = np.ptp(dt) <= 1e-12 * dt[0]
    return np.full(dt.size, np.sqrt(dt[0])) if uniform else np.sqrt(dt)


def fill_increments(
    rng: np.random.Generator,
    scale: NDArray[np.float64],
    out: NDArray[np.float64],
    lo: int,
    hi: int,
    *,
    few_calls: bool = False,
) -> None:
    """Draw steps ``lo .. hi-1`` of ``out`` (N, P, m), continuing ``rng``'s stream.

    Filling steps 0..a-1, then a..b-1, ... gives the numbers of one fill of 0..N-1:
    the stream is consumed in the C order of ``out`` whatever the pieces, and each
    number is scaled by itself. A C-contiguous ``out`` is drawn straight into, about
    :data:`_DRAW_ELEMENTS` normals per call. Otherwise each ``out[k]`` must be
    C-contiguous and is drawn one step per call, or, with ``few_calls``, pieces are drawn
    into a scratch array and copied to ``out`` while in cache: a pass more over memory,
    but fewer calls (for a thread that must take the GIL for each).
    """
    per_step = out[0].size if out.shape[0] else 0
    span = max(1, _DRAW_ELEMENTS // max(1, per_step))
    scratch = None
    if not out.flags.c_contiguous:
        if few_calls:
            scratch = np.empty((min(span, max(hi - lo, 0)), *out.shape[1:]))
        else:
            span = 1
    for a in range(lo, hi, span):
        b = min(a + span, hi)
        piece = out[a:b] if scratch is None else scratch[: b - a]
        rng.standard_normal(out=piece)
        piece *= scale[a:b, None, None]
        if scratch is not None:
            out[a:b] = piece


_DRAW_ELEMENTS = 1 << 16
"""Normals drawn and scaled per piece by :func:`brownian_increments` (512 KiB)."""


def draw_brownian_increments(
    seed: SeedLike, t: NDArray[np.float64], n_paths: int, m: int
) -> NDArray[np.float64]:
    """The Brownian increments :func:`simulate` draws for a seed, time-major.

    ``simulate(model, x0, t, n_paths, seed=seed)`` of a model with m Brownian motions
    records exactly these numbers as ``paths.dW`` (its (K, N, m) view of this (N, K, m)
    array): block b of :data:`BLOCK_PATHS` paths from its own stream of ``root_seed(seed)``.
    For code that integrates the same noise another way (the primitives' linear filter).

    Parameters
    ----------
    seed : int, Generator, SeedSequence or None
        As for :func:`simulate`.
    t : ndarray, shape (N+1,)
        The time grid (strictly increasing).
    n_paths : int
        K >= 1.
    m : int
        Brownian dimension >= 0 (0 draws nothing).

    Returns
    -------
    ndarray, shape (N, K, m)
    """
    root = root_seed(seed)
    grid = checks.time_grid(t)
    n_paths = checks.count(n_paths, "n_paths")
    m = checks.count(m, "m", minimum=0)
    dt = np.diff(grid)
    out = np.empty((dt.size, n_paths, m))
    if m == 0:
        return out
    for block, lo in enumerate(range(0, n_paths, BLOCK_PATHS)):
        brownian_increments(_stream(root, block, _DW), dt, out[:, lo : lo + BLOCK_PATHS])
    return out


@dataclass(frozen=True)
class JumpEvents:
    """Jump events of a batch, one row per event, sorted by (path, step, time).

    Attributes
    ----------
    path, step, counter : ndarray of int, shape (E,)
        Which path, grid step and Poisson counter each event belongs to.
    time : ndarray, shape (E,)
        Absolute event time, inside ``[t[step], t[step + 1])``.
    mark : ndarray, shape (E,)
        The event's random mark (1.0 when the model has no marks).
    w_offset : ndarray, shape (E, m)
        ``W(time) - W(t[step])``: the Brownian path at the event, consistent
        with the step's recorded increment (a Brownian bridge).
    """

    path: NDArray[np.int64]
    step: NDArray[np.int64]
    counter: NDArray[np.int64]
    time: NDArray[np.float64]
    mark: NDArray[np.float64]
    w_offset: NDArray[np.float64]

    def __len__(self) -> int:
        return self.path.size

    def take(self, index: NDArray[np.int64]) -> JumpEvents:
        """Rows ``index`` of every field.

        Parameters
        ----------
        index : ndarray of int, shape (E',)
            The events to keep.

        Returns
        -------
        JumpEvents
            Those events.
        """
        return JumpEvents(*(getattr(self, f)[index] for f in _EVENT_FIELDS))


_EVENT_FIELDS = ("path", "step", "counter", "time", "mark", "w_offset")


@dataclass(frozen=True)
class Noise:
    """All random inputs of a batch of paths on a time grid.

    Attributes
    ----------
    t : ndarray, shape (N+1,)
        Time grid the increments belong to.
    dW : ndarray, shape (K, N, m)
        Brownian increments ``W(t[k+1]) - W(t[k])``.
    dN : ndarray of int, shape (K, N, q)
        Poisson counts per step and counter (q = 0 without jumps).
    events : JumpEvents or None
        Jump times, marks and the Brownian path at them (None without jumps).
    I : ndarray, shape (K, N, m, m), or None
        Iterated Itô integrals ``I_(i,j)`` per step, for strong order 1 schemes.
    """

    t: NDArray[np.float64]
    dW: NDArray[np.float64]
    dN: NDArray[np.int64]
    events: JumpEvents | None = None
    I: NDArray[np.float64] | None = None  # noqa: E741 - the standard name

    @property
    def n_paths(self) -> int:
        """Number of paths K."""
        return self.dW.shape[0]

    def select(self, rows: slice | NDArray[np.int64]) -> Noise:
        """Noise of a subset of paths (renumbered from 0), e.g. one chunk.

        Parameters
        ----------
        rows : slice or ndarray of int
            The paths to keep.

        Returns
        -------
        Noise
            Their noise.
        """
        idx = np.atleast_1d(np.arange(self.n_paths)[rows])
        events = None
        if self.events is not None:
            # events are sorted by (path, step, time): each path's events are one run
            ev = self.events
            counts = np.bincount(ev.path, minlength=self.n_paths)
            starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
            per_row = counts[idx]  # a path selected twice gets its events twice
            owner = np.repeat(np.arange(idx.size), per_row)
            offset = np.arange(per_row.sum()) - np.repeat(np.cumsum(per_row) - per_row, per_row)
            take = np.repeat(starts[idx], per_row) + offset
            events = replace(ev.take(take), path=owner)
        return Noise(
            t=self.t,
            dW=_take_paths(self.dW, idx),
            dN=_take_paths(self.dN, idx),
            events=events,
            I=None if self.I is None else _take_paths(self.I, idx),
        )

    def coarsen(self, factor: int) -> Noise:
        """The same Brownian path and jumps on a grid with ``factor`` times fewer steps.

        Increments are summed, jump events keep their times and marks and get
        their Brownian offsets re-referenced to the coarse steps. Iterated
        integrals, when recorded, are combined exactly: over a coarse step made
        of fine steps b, ``I_(i,j) = sum_b I_(i,j)(b) + sum_b (W_i(b) - W_i(start)) dW_j(b)``
        with ``W_i(b)`` at the start of fine step b (split the double integral at
        the fine grid points).

        Parameters
        ----------
        factor : int
            Must divide N.

        Returns
        -------
        Noise
            The noise on the coarse grid, N / factor steps.
        """
        n_steps = self.dW.shape[1]
        factor = checks.count(factor, "factor")
        if n_steps % factor:
            raise ValueError(f"factor must be a positive divisor of N={n_steps}, got {factor!r}")
        k, _, m = self.dW.shape
        n_coarse = n_steps // factor
        dw = self.dW.reshape(k, n_coarse, factor, m).sum(axis=2)
        dn = self.dN.reshape(k, n_coarse, factor, -1).sum(axis=2)
        events = None
        if self.events is not None:
            ev = self.events
            w = np.concatenate([np.zeros((k, 1, m)), np.cumsum(self.dW, axis=1)], axis=1)
            coarse_step = ev.step // factor
            w_offset = w[ev.path, ev.step] + ev.w_offset - w[ev.path, coarse_step * factor]
            events = replace(ev, step=coarse_step, w_offset=w_offset)
        iterated = None
        if self.I is not None:
            fine = self.dW.reshape(k, n_coarse, factor, m)
            w_before = np.cumsum(fine, axis=2) - fine  # W(b) - W(start of coarse step)
            iterated = self.I.reshape(k, n_coarse, factor, m, m).sum(axis=2)
            iterated += np.einsum("kcbi,kcbj->kcij", w_before, fine)
        return Noise(t=self.t[::factor], dW=dw, dN=dn, events=events, I=iterated)


def _take_paths(a: NDArray, idx: NDArray[np.int64]) -> NDArray:
    """Rows ``idx`` of a (K, N, ...) array, stored time-major."""
    if idx.size and np.all(np.diff(idx) == 1):
        return a[idx[0] : idx[-1] + 1]  # a view
    return np.swapaxes(np.swapaxes(a, 0, 1)[:, idx], 0, 1)


def draw_noise(
    root: np.random.SeedSequence,
    t: NDArray[np.float64],
    start: int,
    stop: int,
    n_total: int,
    m: int,
    rates: NDArray[np.float64] | None,
    mark_sampler=None,
    levy: bool = False,
) -> Noise:
    """Draw the noise of paths ``start .. stop-1`` of a run of ``n_total`` paths.

    Parameters
    ----------
    root : SeedSequence
        Root of the run (see :func:`root_seed`).
    t : ndarray, shape (N+1,)
        Time grid.
    start, stop : int
        Path range; paths are numbered globally so that chunks agree.
    n_total : int
        Number of paths of the whole run (fixes the size of the last block).
    m : int
        Number of Brownian motions.
    rates : ndarray, shape (q,), or None
        Poisson intensities.
    mark_sampler : callable(rng, size) -> ndarray (size,), optional
        Draws one mark per event; marks are 1 when omitted.
    levy : bool
        Also draw iterated Itô integrals for strong order 1 schemes (Wiktorsson's
        method, :func:`~fepg.sde.iterated_ito_integrals`, from the stream ``_LEVY`` of each
        block).

    Returns
    -------
    Noise
        With ``dW`` of shape (stop - start, N, m).
    """
    first, last = start // BLOCK_PATHS, (stop - 1) // BLOCK_PATHS
    if first == last:
        lo = first * BLOCK_PATHS
        size = min(n_total - lo, BLOCK_PATHS)
        part = _draw_block(root, first, t, size, m, rates, mark_sampler, levy)
        keep = slice(start - lo, stop - lo)
        return part if keep == slice(0, size) else part.select(keep)
    # Several blocks: draw each whole block straight into one time-major buffer (a
    # block cut by the chunk is drawn apart and its part copied), so the peak memory
    # is the chunk plus at most one block, and whole blocks are never copied.
    n_steps, n = t.size - 1, stop - start
    q = 0 if rates is None else rates.size
    dw = np.empty((n_steps, n, m))
    dn = np.empty((n_steps, n, q), dtype=np.int64)
    iterated = np.empty((n_steps, n, m, m)) if levy else None
    events = []
    for block in range(first, last + 1):
        lo = block * BLOCK_PATHS
        size = min(n_total - lo, BLOCK_PATHS)
        keep = slice(max(start - lo, 0), min(stop - lo, size))
        dst = slice(lo + keep.start - start, lo + keep.stop - start)
        if keep == slice(0, size):
            part = _draw_block(root, block, t, size, m, rates, mark_sampler, levy, dw[:, dst])
        else:
            part = _draw_block(root, block, t, size, m, rates, mark_sampler, levy).select(keep)
            dw[:, dst] = np.swapaxes(part.dW, 0, 1)
        dn[:, dst] = np.swapaxes(part.dN, 0, 1)
        if levy:
            iterated[:, dst] = np.swapaxes(part.I, 0, 1)
        if part.events is not None:
            events.append(replace(part.events, path=part.events.path + dst.start))
        del part
    merged = None
    if events:
        merged = JumpEvents(
            **{f: np.concatenate([getattr(e, f) for e in events]) for f in _EVENT_FIELDS}
        )
    return Noise(
        t=t,
        dW=np.swapaxes(dw, 0, 1),
        dN=np.swapaxes(dn, 0, 1),
        events=merged,
        I=None if iterated is None else np.swapaxes(iterated, 0, 1),
    )


def _draw_block(root, block, t, n_paths, m, rates, mark_sampler, levy, out=None) -> Noise:
    """The noise of one block, its increments written into ``out`` (N, n_paths, m) if given."""
    dt = np.diff(t)
    n_steps = dt.size
    dw_tm = np.empty((n_steps, n_paths, m)) if out is None else out
    brownian_increments(_stream(root, block, _DW), dt, dw_tm)
    dw = dw_tm.transpose(1, 0, 2)
    iterated = _iterated_integrals(root, block, dw_tm, dt) if levy else None
    q = 0 if rates is None else rates.size
    if q:
        lam = dt[:, None, None] * rates[None, None, :]
        dn_tm = _stream(root, block, _COUNTS).poisson(lam, size=(n_steps, n_paths, q))
        dn = dn_tm.astype(np.int64).transpose(1, 0, 2)
        events = _draw_events(root, block, t, dw, dn, mark_sampler)
    else:
        dn = np.zeros((n_paths, n_steps, 0), dtype=np.int64)
        events = None
    return Noise(t=t, dW=dw, dN=dn, events=events, I=iterated)


def _iterated_integrals(root, block, dw_tm, dt) -> NDArray[np.float64]:
    """Iterated Itô integrals I_(i,j), shape (K, N, m, m), of one block, from its increments.

    :func:`~fepg.sde.iterated_ito_integrals` (Wiktorsson's method) over all steps
    and paths at once, drawing from the block's ``_LEVY`` stream, with the default number
    of terms for the smallest step of the grid (strong order 1 accuracy on every step).
    """
    n_steps, n_paths, m = dw_tm.shape
    if m == 0:  # a deterministic model: nothing to integrate
        return np.zeros((n_paths, n_steps, 0, 0))
    iterated = iterated_ito_integrals(dw_tm, dt[:, None], _stream(root, block, _LEVY))
    return iterated.transpose(1, 0, 2, 3)


def _draw_events(root, block, t, dw, dn, mark_sampler) -> JumpEvents:
    m = dw.shape[2]
    path, step, counter = np.nonzero(dn)
    reps = dn[path, step, counter]
    path, step, counter = (np.repeat(a, reps) for a in (path, step, counter))
    n_events = path.size
    dt = np.diff(t)
    frac = _stream(root, block, _TIMES).random(n_events)
    time = t[step] + frac * dt[step]
    order = np.lexsort((time, step, path))
    path, step, counter, time = path[order], step[order], counter[order], time[order]
    if mark_sampler is None:
        mark = np.ones(n_events)
    else:
        mark = np.asarray(mark_sampler(_stream(root, block, _MARKS), n_events), dtype=float)
        if mark.shape != (n_events,):
            raise ValueError(f"marks sampler must return shape ({n_events},), got {mark.shape}")
        if not np.all(np.isfinite(mark)):
            raise ValueError("marks sampler returned NaN or inf")
    w_offset = _bridge(root, block, t, dw, path, step, time, m)
    return JumpEvents(path, step, counter, time, mark, w_offset)


def _bridge(root, block, t, dw, path, step, time, m) -> NDArray[np.float64]:
    """W(time) - W(t[step]) for sorted events, conditioned on the step's increment.

    For the R events of one (path, step) the R + 1 sub-intervals get independent
    Z_j ~ N(0, l_j); ``Z_j - l_j/h (sum Z - dW)`` then has exactly the law of the
    Brownian increments given their sum dW.
    """
    n_events = path.size
    if n_events == 0:
        return np.zeros((0, m))
    new_group = np.ones(n_events, dtype=bool)
    new_group[1:] = (path[1:] != path[:-1]) | (step[1:] != step[:-1])
    group = np.cumsum(new_group) - 1
    starts = np.flatnonzero(new_group)
    n_groups = starts.size
    prev = np.empty(n_events)
    prev[1:] = time[:-1]
    prev[new_group] = t[step[new_group]]
    length_event = time - prev
    ends = np.append(starts[1:], n_events) - 1
    h = np.diff(t)[step[starts]]
    length_final = t[step[starts] + 1] - time[ends]
    z = _stream(root, block, _BRIDGE).standard_normal((n_events + n_groups, m))
    z_event = z[np.arange(n_events) + group] * np.sqrt(length_event)[:, None]
    z_final = z[ends + 1 + np.arange(n_groups)] * np.sqrt(length_final)[:, None]
    total = np.add.reduceat(z_event, starts, axis=0) + z_final
    correction = (total - dw[path[starts], step[starts]]) / h[:, None]
    inc = z_event - length_event[:, None] * correction[group]
    csum = np.cumsum(inc, axis=0)
    before_group = np.zeros((n_groups, m))
    before_group[1:] = csum[starts[1:] - 1]
    return csum - before_group[group]


def _stack_paths(arrays: list[NDArray]) -> NDArray:
    """Concatenate (K_i, N, ...) arrays along paths, keeping time-major storage."""
    tm = np.concatenate([np.swapaxes(a, 0, 1) for a in arrays], axis=1)
    return np.swapaxes(tm, 0, 1)


def concatenate(parts: list[Noise]) -> Noise:
    """Stack the noise of consecutive path ranges into one batch."""
    offsets = np.cumsum([0] + [p.n_paths for p in parts])
    events = None
    if parts[0].events is not None:
        evs = [p.events for p in parts]
        fields = {f: np.concatenate([getattr(e, f) for e in evs]) for f in _EVENT_FIELDS}
        fields["path"] = np.concatenate([e.path + o for e, o in zip(evs, offsets, strict=False)])
        events = JumpEvents(**fields)
    has_i = parts[0].I is not None
    return Noise(
        t=parts[0].t,
        dW=_stack_paths([p.dW for p in parts]),
        dN=_stack_paths([p.dN for p in parts]),
        events=events,
        I=_stack_paths([p.I for p in parts]) if has_i else None,
    )
