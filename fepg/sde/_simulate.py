"""``simulate``: where a model, its noise and a scheme meet."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import checks
from ._background import BackgroundDraw, Setting, background_setting, draws_in_background
from ._model import Dimensions, JumpDiffusion
from ._noise import BLOCK_PATHS, Noise, SeedLike, concatenate, draw_noise, root_seed
from ._paths import Paths
from ._schemes import SCHEMES, StepInputs
from ._simulate_inputs import (
    check_memory,
    check_noise,
    check_save_at,
    check_x0,
    initial_states,
    resolve_n_paths,
)
from ._step_checks import (
    accumulator_output,
    nonfinite_culprit,
    on_nonfinite_state,
    policy_output,
)
from .executors import check_executor, dumps, progress_flag, run_chunks

__all__ = ["Policy", "Step", "simulate"]

Policy = Callable[[float, NDArray[np.float64]], ArrayLike]

_TASK_BLOCKS = 8
"""With an executor and no ``chunk_size``: at most this many blocks per task (and at
least 8 tasks when there are that many blocks)."""

_CHECK_EVERY = 16
"""With every state stored, NaN/inf are looked for once per window of this many
steps (one reduction), then located exactly to the first bad step."""


@dataclass(frozen=True)
class Step:
    """What an ``accumulate`` function sees on each step of a chunk of paths.

    Attributes
    ----------
    k : int
        Step index (from ``t[k]`` to ``t[k+1]``).
    t, dt : float
        Start time and length of the step.
    x, x_next : ndarray, shape (K, n)
        State at the start and at the end of the step.
    u : ndarray, shape (K, p), or None
        Control held over the step.
    dW : ndarray, shape (K, m)
        Brownian increment of the step.
    dN : ndarray of int, shape (K, q)
        Poisson counts of the step.
    """

    k: int
    t: float
    dt: float
    x: NDArray[np.float64]
    x_next: NDArray[np.float64]
    u: NDArray[np.float64] | None
    dW: NDArray[np.float64]
    dN: NDArray[np.int64]


def simulate(
    model: JumpDiffusion,
    x0: ArrayLike,
    t: ArrayLike,
    n_paths: int | None = None,
    *,
    seed: SeedLike = None,
    method: str = "euler",
    policy: Policy | None = None,
    noise: Noise | None = None,
    save_at: Literal["all", "final"] | ArrayLike = "all",
    accumulate: Mapping[str, Callable[[Step], ArrayLike]] | None = None,
    chunk_size: int | None = None,
    record_noise: bool = True,
    on_nonfinite: Literal["raise", "flag"] = "raise",
    executor: Executor | None = None,
    progress: bool | None = None,
    background_draw: bool | None = None,
) -> Paths:
    """Simulate K paths of a jump diffusion together, recording all noise.

    Parameters
    ----------
    model : JumpDiffusion
        The SDE.
    x0 : array_like, shape (n,) or (K, n)
        Initial state, shared by all paths or one per path.
    t : array_like, shape (N+1,)
        Strictly increasing, finite time grid (need not be uniform).
    n_paths : int, optional
        K; inferred from ``x0`` of shape (K, n) or from ``noise`` when omitted.
    seed : int, Generator, SeedSequence or None
        Randomness of the run. The same seed gives the same numbers however the
        paths are chunked: each block of 1024 paths draws from its own stream of the
        seed (a ``SeedSequence`` with the block in its spawn key), whatever the chunk
        size or executor.
    method : {"euler", "jump_adapted_euler", "milstein", "sri2"}
        The scheme; each refuses models it cannot integrate.
    policy : callable, optional
        ``policy(t, x) -> u`` of shape (K, p), evaluated at the start of every
        step (closed loop); the control is held over the step.
    noise : Noise, optional
        Recorded noise to replay (e.g. ``paths.noise``) instead of drawing new.
    save_at : "all", "final" or array of int
        Grid indices whose states are stored.
    accumulate : mapping of str to callable, optional
        ``fn(step: Step) -> array (K, ...)`` summed over all steps on the fly,
        returned in ``Paths.totals`` (e.g. a running cost or a score).
    chunk_size : int, optional
        Simulate at most this many paths at a time (bounded memory). Multiples of
        :data:`~fepg.sde.BLOCK_PATHS` draw no random numbers twice.
    record_noise : bool
        Keep the noise in the result (needed for replay and estimators).
    on_nonfinite : {"raise", "flag"}
        On NaN/inf raise :class:`NonFiniteError` naming path, step and (when it can
        tell) the callable that returned NaN or inf, or record the first bad step per
        path in ``Paths.nonfinite_step``. With ``"raise"`` the outputs of the first
        evaluation (drift, diffusion, jumps, policy) are also checked finite, and the
        ``accumulate`` totals at the end.
    executor : concurrent.futures.Executor, optional
        Run the chunks of paths on it (a ``ProcessPoolExecutor``, loky's
        ``get_reusable_executor()``, ``distributed.Client(...).get_executor()``) instead
        of here, one chunk per task. Without ``chunk_size`` a task is at most
        8 blocks of :data:`~fepg.sde.BLOCK_PATHS` paths (fewer, down to one block, so
        that there are at least 8 tasks). The result is bit for bit the serial one.
    progress : bool, optional
        Show a progress bar (tqdm, on standard error) over the chunks when there are
        several; by default only when standard error is a terminal.
    background_draw : bool, optional
        Draw the Brownian increments on a second thread while the paths are integrated
        (numpy's generators release the GIL, so the two overlap on two cores); the
        numbers are the same either way. It applies to chunks without jumps or
        iterated integrals whose paths are whole blocks of
        :data:`~fepg.sde.BLOCK_PATHS` (true for the default ``chunk_size``); others
        draw first. By default on when this process may use two cores or more, no
        ``executor`` is given (its workers already use the cores) and a chunk draws at
        least 2^17 numbers; False never starts a thread.

    Returns
    -------
    Paths
        ``t`` (S,), ``x`` (K, S, n), ``u`` (K, N, p), ``noise`` with ``dW``
        (K, N, m) and ``dN`` (K, N, q), ``totals``.

    Notes
    -----
    The user's callables are checked in full once per run: the first evaluation is on
    the whole first chunk of paths (shapes, and finiteness with ``on_nonfinite="raise"``);
    after it, every step checks only the shape of the policy's and the accumulators'
    outputs (O(1) per step).

    With an executor, each block of paths draws its noise from its own streams (see
    ``seed`` above) on the worker that integrates it, and results are gathered
    in the order of the paths, so a seed gives the same numbers for any executor,
    worker count and ``chunk_size``. The model, policy and accumulators are serialised
    once (with cloudpickle: lambdas work with a standard-library process pool too); one
    that cannot be is named before anything runs. Each task sends back only what is
    kept: with ``save_at="final"`` and ``record_noise=False``, the final states and the
    ``accumulate`` totals, O(K) numbers in all; with ``record_noise=True`` also its
    noise, O(K N m). An exception raised on a worker is re-raised as it is (e.g.
    :class:`NonFiniteError`, with the global path index); a task that never returns (a
    dead worker, a restarted cluster) raises :class:`~fepg.sde.ExecutorError` naming
    its paths and blocks.

    Examples
    --------
    >>> import numpy as np
    >>> from fepg.sde import JumpDiffusion, simulate
    >>> ou = JumpDiffusion(lambda t, x: -x, np.eye(1) * 0.5, noise="additive")
    >>> paths = simulate(ou, [1.0], np.linspace(0, 1, 101), 1000, seed=0)
    >>> paths.x.shape, paths.dW.shape
    ((1000, 101, 1), (1000, 100, 1))
    """
    if not isinstance(model, JumpDiffusion):
        raise TypeError(f"model must be a JumpDiffusion, got {type(model).__name__}")
    if method not in SCHEMES:
        raise ValueError(f"unknown method {method!r}; choose one of {sorted(SCHEMES)}")
    scheme_cls = SCHEMES[method]
    scheme_cls.check(model)
    grid = checks.time_grid(t, "t")
    n_steps = grid.size - 1
    x0 = check_x0(x0)
    k_total = resolve_n_paths(n_paths, x0, noise)
    if x0.ndim == 2 and x0.shape[0] != k_total:
        raise ValueError(f"x0 has {x0.shape[0]} rows but n_paths is {k_total}")
    if policy is not None and not callable(policy):
        raise TypeError(f"policy must be callable (t, x) -> u, got {type(policy).__name__}")
    record_noise = checks.flag(record_noise, "record_noise")
    if on_nonfinite not in ("raise", "flag"):
        raise ValueError(f"on_nonfinite must be 'raise' or 'flag', got {on_nonfinite!r}")
    save_idx = check_save_at(save_at, n_steps)
    chunk_size_given = chunk_size
    chunk_size = k_total if chunk_size is None else checks.count(chunk_size, "chunk_size")
    accumulate = dict(accumulate or {})
    for name, fn in accumulate.items():
        if not callable(fn):
            raise TypeError(f"accumulate[{name!r}] must be callable (Step) -> array")

    executor = check_executor(executor)
    show = progress_flag(progress)
    background = background_setting(background_draw, executor)
    if executor is not None and chunk_size_given is None:
        n_blocks = -(-k_total // BLOCK_PATHS)
        chunk_size = BLOCK_PATHS * max(1, min(_TASK_BLOCKS, n_blocks // 8))

    # the memory the run keeps, before anything is allocated (m, q, p at least 1, 0, 0 here)
    n_x = x0.shape[-1]
    fresh_noise = record_noise and noise is None
    check_memory(k_total, chunk_size, n_steps, save_idx.size, (n_x, 1, 0, 0), fresh_noise, False)

    # every callable once, on the whole first chunk (a fixed number of rows is caught here)
    strict = on_nonfinite == "raise"
    probe_x = initial_states(x0, 0, min(k_total, chunk_size))
    probe_u = None
    if policy is not None:
        probe_u = policy_output(policy(grid[0], probe_x), probe_x.shape[0], None, 0, grid[0])
        if strict and not np.all(np.isfinite(probe_u)):
            raise ValueError(f"policy returned NaN or inf at t = {grid[0]:.6g} (its first call)")
    dims = model.probe(grid[0], probe_x, probe_u, check_finite=strict)
    del probe_x, probe_u
    stores_controls = policy is not None and save_idx.size == n_steps + 1
    check_memory(k_total, chunk_size, n_steps, save_idx.size, (dims.n, dims.m, dims.q, dims.p),
                 fresh_noise, stores_controls)  # fmt: skip
    if noise is not None:
        check_noise(noise, grid, dims, k_total, scheme_cls.needs_iterated_integrals, method)
    job = _Job(
        model,
        method,
        grid,
        dims,
        policy,
        save_idx,
        accumulate,
        on_nonfinite,
        record_noise,
        root_seed(seed) if noise is None else None,
        k_total,
        background,
    )
    bounds = [(a, min(a + chunk_size, k_total)) for a in range(0, k_total, chunk_size)]
    chunks = []
    for start, stop in bounds:
        rows = x0 if x0.ndim == 1 else x0[start:stop]
        if noise is None:
            part = None
        elif (start, stop) == (0, k_total):
            part = noise
        else:
            part = noise.select(slice(start, stop))
        chunks.append((start, stop, rows, part))
    shared = None
    if executor is not None:
        shared = dumps(job, _callables(model, policy, accumulate), executor)
    bar = None
    if show and len(bounds) > 1:
        from tqdm.auto import tqdm

        bar = tqdm(total=k_total, unit="paths", desc=f"simulate ({method})", leave=False)
    try:
        parts = run_chunks(
            _simulate_chunk,
            job,
            shared,
            chunks,
            [_label(start, stop) for start, stop in bounds],
            executor,
            on_done=None if bar is None else lambda i: bar.update(bounds[i][1] - bounds[i][0]),
        )
    finally:
        if bar is not None:
            bar.close()
    return _assemble(parts, grid, save_idx, noise, record_noise, method, policy is not None)


@dataclass(frozen=True)
class _Job:
    """What every chunk of a run shares (sent once to an executor)."""

    model: JumpDiffusion
    method: str
    grid: NDArray[np.float64]
    dims: Dimensions
    policy: Policy | None
    save_idx: NDArray[np.int64]
    accumulate: dict[str, Callable[[Step], ArrayLike]]
    on_nonfinite: str
    record_noise: bool
    root: np.random.SeedSequence | None
    k_total: int
    background: Setting


def _simulate_chunk(job: _Job, start: int, stop: int, x0, noise: Noise | None):
    """Paths ``start .. stop-1`` of a run: draw their noise (unless given), integrate.

    The same function runs here and on an executor's workers, so the numbers agree.
    """
    model, scheme_cls = job.model, SCHEMES[job.method]
    background = None
    if noise is None and draws_in_background(
        job.background,
        start,
        stop,
        job.k_total,
        job.dims.m,
        job.grid.size - 1,
        has_jumps=model.jumps is not None,
        needs_iterated=scheme_cls.needs_iterated_integrals,
    ):
        background = BackgroundDraw(job.root, job.grid, start, stop, job.dims.m)
        noise = background.noise
    elif noise is None:
        jumps = model.jumps
        noise = draw_noise(
            job.root,
            job.grid,
            start,
            stop,
            job.k_total,
            job.dims.m,
            None if jumps is None else jumps.rates,
            None if jumps is None else jumps.marks,
            scheme_cls.needs_iterated_integrals,
        )
    x = np.repeat(x0[None, :], stop - start, axis=0) if x0.ndim == 1 else x0.copy()
    try:
        xs, us, totals, bad = _integrate_chunk(
            model,
            scheme_cls(),
            job.grid,
            x,
            noise,
            job.dims,
            job.policy,
            job.save_idx,
            job.accumulate,
            job.on_nonfinite,
            start,
            background,
        )
    finally:
        if background is not None:
            background.close()  # at once after a full run; stops a run that failed early
    return xs, us, noise if job.record_noise else None, totals, bad


def _label(start: int, stop: int) -> str:
    first, last = start // BLOCK_PATHS, (stop - 1) // BLOCK_PATHS
    blocks = f"block {first}" if first == last else f"blocks {first}..{last}"
    return f"paths {start}..{stop - 1} ({blocks})"


def _callables(model: JumpDiffusion, policy, accumulate) -> dict[str, Any]:
    """The user's callables under the names an error should give them."""
    name = f"model {model.name!r}"
    parts: dict[str, Any] = {
        f"the drift of {name}": model.drift,
        f"the diffusion of {name}": model.diffusion,
    }
    if model.diffusion_derivative is not None:
        parts[f"the diffusion_derivative of {name}"] = model.diffusion_derivative
    if model.jumps is not None:
        parts[f"the jump amplitude of {name}"] = model.jumps.amplitude
        if model.jumps.marks is not None:
            parts[f"the marks sampler of {name}"] = model.jumps.marks
    if policy is not None:
        parts["policy"] = policy
    for key, fn in accumulate.items():
        parts[f"accumulate[{key!r}]"] = fn
    parts[name] = model
    return parts


def _integrate_chunk(
    model,
    scheme,
    grid,
    x,
    noise,
    dims: Dimensions,
    policy,
    save_idx,
    accumulate,
    on_nonfinite,
    offset,
    background=None,
):
    n_steps = grid.size - 1
    k = x.shape[0]
    dt = np.diff(grid)
    save_all = save_idx.size == n_steps + 1
    slot_of = np.full(n_steps + 1, -1)
    slot_of[save_idx] = np.arange(save_idx.size)
    xs = np.empty((save_idx.size, k, dims.n))  # time-major: each stored state is contiguous
    us = np.empty((n_steps, k, dims.p)) if (policy is not None and save_all) else None
    if slot_of[0] >= 0:
        xs[0] = x
    if background is None:
        inputs, ready = StepInputs.build(model, noise), n_steps
    else:
        inputs, ready = StepInputs.build(model, noise, background.wait), 0
        if not np.may_share_memory(inputs.dw, background.dw):  # never read a copy
            raise RuntimeError("the background draw's buffer was copied")
    totals = {}
    bad_step = np.full(k, -1) if on_nonfinite == "flag" else None
    u = None

    def explain(i: int, row: int) -> str:
        # only after a failure: the step's inputs, from storage or the current step
        if save_all:
            x_i, u_i = xs[i], None if us is None else us[i]
        else:
            x_i, u_i = x, u
        return nonfinite_culprit(model, inputs, i, grid[i], x_i, u_i, row, policy is not None)

    u_shape = (k, dims.p)
    step_fn = scheme.stepper(inputs)
    times, steps = list(grid[:-1]), list(dt)  # the same float64 scalars as grid[j], dt[j]
    if save_all:
        dest = list(xs[1:])  # each step writes its stored state in place
    else:
        dest = [xs[slot] if slot >= 0 else None for slot in slot_of[1:].tolist()]
    wait = inputs.wait
    for j in range(n_steps):
        if j >= ready:  # with a background draw: its steps up to j at least
            ready = wait(j + 1)
        tj = times[j]
        if policy is not None:
            u = policy(tj, x)
            if u.__class__ is not np.ndarray or u.shape != u_shape or u.dtype != np.float64:
                u = policy_output(u, k, dims.p, j, tj)  # convert, or say what is wrong
            if us is not None:
                us[j] = u
        out = dest[j]
        x_next = step_fn(j, tj, steps[j], x, u, out)
        if out is not None and x_next is not out:
            out[...] = x_next
        if not save_all:
            if not np.isfinite(np.add.reduce(x_next, axis=None)):
                on_nonfinite_state(x_next, j, tj, bad_step, offset, scheme.name, explain)
        elif (j + 1) % _CHECK_EVERY == 0 or j + 1 == n_steps:
            # stored states: one reduction over the last window of steps, then locate
            lo = j + 1 - ((j % _CHECK_EVERY) + 1)
            if not np.isfinite(np.add.reduce(xs[lo + 1 : j + 2], axis=None)):
                for i in range(lo, j + 1):
                    on_nonfinite_state(
                        xs[i + 1], i, grid[i], bad_step, offset, scheme.name, explain
                    )
        if accumulate:
            step = Step(j, tj, steps[j], x, x_next, u, inputs.dw[j], inputs.dn[j])
            for name, fn in accumulate.items():
                value = accumulator_output(fn(step), name, k, totals.get(name), j)
                if j == 0:
                    totals[name] = value.copy()
                else:
                    totals[name] += value
        x = x_next
    if bad_step is None:  # on_nonfinite="raise": no NaN may hide in a total either
        for name, total in totals.items():
            if not np.all(np.isfinite(total)):
                rows = np.flatnonzero(~np.isfinite(total.reshape(k, -1)).all(axis=1))
                raise ValueError(
                    f"accumulate[{name!r}] returned NaN or inf: its total over the run is not "
                    f"finite for paths {(offset + rows[:10]).tolist()}"
                )
    return xs, us, totals, bad_step


def _assemble(parts, grid, save_idx, noise, record_noise, method, has_policy) -> Paths:
    if len(parts) == 1:
        xs, us, chunk_noise, totals, bad = parts[0]
        x = np.moveaxis(xs, 0, 1)
        u = None if us is None else np.moveaxis(us, 0, 1)
        out_noise = chunk_noise
    else:
        x = np.concatenate([np.moveaxis(p[0], 0, 1) for p in parts])
        u = None
        if parts[0][1] is not None:
            u = np.concatenate([np.moveaxis(p[1], 0, 1) for p in parts])
        out_noise = noise if noise is not None else None
        if out_noise is None and record_noise:
            out_noise = concatenate([p[2] for p in parts])
        totals = {name: np.concatenate([p[3][name] for p in parts]) for name in parts[0][3]}
        bad = None if parts[0][4] is None else np.concatenate([p[4] for p in parts])
    return Paths(
        t=grid[save_idx],
        x=x,
        u=u,
        noise=out_noise if record_noise else None,
        grid=grid,
        totals=totals,
        nonfinite_step=bad,
        method=method,
    )
