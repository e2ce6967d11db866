"""``simulate``: where a model, its noise and a scheme meet."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._model import Dimensions, JumpDiffusion
from ._noise import Noise, SeedLike, concatenate, draw_noise, root_seed
from ._paths import Paths
from ._schemes import SCHEMES, StepInputs

__all__ = ["NonFiniteError", "Policy", "Step", "simulate"]

Policy = Callable[[float, NDArray[np.float64]], ArrayLike]

_CHECK_EVERY = 16
"""With every state stored, NaN/inf are looked for once per window of this many
steps (one reduction), then located exactly to the first bad step."""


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
    """

    def __init__(self, path: int, step: int, time: float, method: str) -> None:
        self.path, self.step, self.time = path, step, time
        super().__init__(
            f"path {path} became non-finite (NaN or inf) in step {step} "
            f"(t = {time:.6g} -> next grid point) with method {method!r}; "
            "pass on_nonfinite='flag' to mark such paths instead of raising"
        )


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
        paths are chunked (see :mod:`fepg.sde._noise`).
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
        On NaN/inf raise :class:`NonFiniteError` naming path and step, or record
        the first bad step per path in ``Paths.nonfinite_step``.

    Returns
    -------
    Paths
        ``t`` (S,), ``x`` (K, S, n), ``u`` (K, N, p), ``noise`` with ``dW``
        (K, N, m) and ``dN`` (K, N, q), ``totals``.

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
    grid = _check_grid(t)
    n_steps = grid.size - 1
    x0 = _check_x0(x0)
    k_total = _resolve_n_paths(n_paths, x0, noise)
    if x0.ndim == 2 and x0.shape[0] != k_total:
        raise ValueError(f"x0 has {x0.shape[0]} rows but n_paths is {k_total}")
    if policy is not None and not callable(policy):
        raise TypeError(f"policy must be callable (t, x) -> u, got {type(policy).__name__}")
    if on_nonfinite not in ("raise", "flag"):
        raise ValueError(f"on_nonfinite must be 'raise' or 'flag', got {on_nonfinite!r}")
    save_idx = _check_save_at(save_at, n_steps)
    if chunk_size is None:
        chunk_size = k_total
    if not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1:
        raise ValueError(f"chunk_size must be a positive int, got {chunk_size!r}")
    accumulate = dict(accumulate or {})
    for name, fn in accumulate.items():
        if not callable(fn):
            raise TypeError(f"accumulate[{name!r}] must be callable (Step) -> array")

    probe_x = _initial_states(x0, 0, min(k_total, 4))
    probe_u = None
    if policy is not None:
        probe_u = _check_policy_output(policy(grid[0], probe_x), probe_x.shape[0])
    dims = model.probe(grid[0], probe_x, probe_u)
    if noise is not None:
        _check_noise(noise, grid, dims, k_total, scheme_cls.needs_iterated_integrals, method)
    root = root_seed(seed) if noise is None else None
    rates = None if model.jumps is None else model.jumps.rates
    marks = None if model.jumps is None else model.jumps.marks

    scheme = scheme_cls()
    parts = []
    for start in range(0, k_total, chunk_size):
        stop = min(start + chunk_size, k_total)
        if noise is not None:
            whole = (start, stop) == (0, k_total)
            chunk_noise = noise if whole else noise.select(slice(start, stop))
        else:
            chunk_noise = draw_noise(
                root,
                grid,
                start,
                stop,
                k_total,
                dims.m,
                rates,
                marks,
                scheme_cls.needs_iterated_integrals,
            )
        xs, us, totals, bad = _integrate_chunk(
            model,
            scheme,
            grid,
            _initial_states(x0, start, stop),
            chunk_noise,
            dims,
            policy,
            save_idx,
            accumulate,
            on_nonfinite,
            start,
        )
        parts.append((xs, us, chunk_noise if record_noise else None, totals, bad))
        chunk_noise = None  # free this chunk's noise before the next one is drawn
    return _assemble(parts, grid, save_idx, noise, record_noise, method, policy is not None)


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
    inputs = StepInputs.build(model, noise)
    totals = {}
    bad_step = np.full(k, -1) if on_nonfinite == "flag" else None
    for j in range(n_steps):
        tj = grid[j]
        u = None
        if policy is not None:
            u = np.asarray(policy(tj, x), dtype=float)
            if us is not None:
                us[j] = u
        slot = slot_of[j + 1]
        out = xs[slot] if slot >= 0 else None
        x_next = scheme.step(inputs, j, tj, dt[j], x, u, out)
        if not save_all:
            if not np.isfinite(np.add.reduce(x_next, axis=None)):
                _on_nonfinite(x_next, j, tj, bad_step, offset, scheme.name)
        elif (j + 1) % _CHECK_EVERY == 0 or j + 1 == n_steps:
            # stored states: one reduction over the last window of steps, then locate
            lo = j + 1 - ((j % _CHECK_EVERY) + 1)
            if out is not None and x_next is not out:
                out[...] = x_next
            if not np.isfinite(np.add.reduce(xs[lo + 1 : j + 2], axis=None)):
                for i in range(lo, j + 1):
                    _on_nonfinite(xs[i + 1], i, grid[i], bad_step, offset, scheme.name)
        if accumulate:
            step = Step(j, tj, dt[j], x, x_next, u, inputs.dw[j], inputs.dn[j])
            for name, fn in accumulate.items():
                value = np.asarray(fn(step), dtype=float)
                if j == 0:
                    if value.ndim == 0 or value.shape[0] != k:
                        raise ValueError(
                            f"accumulate[{name!r}] must return an array with leading "
                            f"dimension K={k}, got shape {value.shape}"
                        )
                    totals[name] = value.copy()
                else:
                    totals[name] += value
        if out is not None and x_next is not out:
            out[...] = x_next
        x = x_next
    return xs, us, totals, bad_step


def _on_nonfinite(x_next, j, tj, bad_step, offset, method):
    bad = ~np.isfinite(x_next).all(axis=1)
    if not bad.any():  # the sum overflowed although every entry is finite
        return
    if bad_step is None:
        raise NonFiniteError(offset + int(np.flatnonzero(bad)[0]), j, float(tj), method)
    new = bad & (bad_step < 0)
    bad_step[new] = j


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


# -- argument checks -----------------------------------------------------------
def _check_grid(t: ArrayLike) -> NDArray[np.float64]:
    grid = np.asarray(t, dtype=float)
    if grid.ndim != 1 or grid.size < 2:
        raise ValueError(f"t must be a 1-d grid with at least 2 points, got shape {grid.shape}")
    if not np.all(np.isfinite(grid)):
        raise ValueError("t contains NaN or inf")
    steps = np.diff(grid)
    if np.any(steps <= 0):
        bad = int(np.flatnonzero(steps <= 0)[0])
        raise ValueError(
            f"t must be strictly increasing; t[{bad}] = {float(grid[bad])!r} >= t[{bad + 1}] = "
            f"{float(grid[bad + 1])!r}"
        )
    return grid


def _check_x0(x0: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(x0, dtype=float)
    if arr.ndim not in (1, 2) or arr.shape[-1] == 0:
        raise ValueError(f"x0 must have shape (n,) or (K, n), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("x0 contains NaN or inf")
    return arr


def _resolve_n_paths(n_paths, x0, noise) -> int:
    if n_paths is None:
        if noise is not None:
            return noise.n_paths
        if x0.ndim == 2:
            return x0.shape[0]
        raise TypeError("n_paths is required when x0 has shape (n,) and no noise is given")
    if isinstance(n_paths, bool) or not isinstance(n_paths, (int, np.integer)) or n_paths < 1:
        raise ValueError(f"n_paths must be a positive int, got {n_paths!r}")
    if noise is not None and noise.n_paths != n_paths:
        raise ValueError(f"noise holds {noise.n_paths} paths but n_paths is {n_paths}")
    return int(n_paths)


def _initial_states(x0, start, stop) -> NDArray[np.float64]:
    if x0.ndim == 1:
        return np.repeat(x0[None, :], stop - start, axis=0)
    return x0[start:stop].copy()


def _check_policy_output(u, k) -> NDArray[np.float64]:
    arr = np.asarray(u, dtype=float)
    if arr.ndim != 2 or arr.shape[0] != k:
        raise ValueError(f"policy must return an array of shape ({k}, p), got shape {arr.shape}")
    return arr


def _check_save_at(save_at, n_steps) -> NDArray[np.int64]:
    if isinstance(save_at, str):
        if save_at == "all":
            return np.arange(n_steps + 1)
        if save_at == "final":
            return np.array([n_steps])
        raise ValueError(f"save_at must be 'all', 'final' or grid indices, got {save_at!r}")
    idx = np.asarray(save_at)
    if idx.ndim != 1 or idx.size == 0 or not np.issubdtype(idx.dtype, np.integer):
        raise ValueError(f"save_at indices must be a 1-d array of ints, got {save_at!r}")
    if idx.min() < 0 or idx.max() > n_steps or np.any(np.diff(idx) <= 0):
        raise ValueError(f"save_at indices must increase strictly within [0, {n_steps}]")
    return idx.astype(np.int64)


def _check_noise(noise, grid, dims, k_total, needs_iterated, method) -> None:
    if not isinstance(noise, Noise):
        raise TypeError(f"noise must be a Noise (e.g. paths.noise), got {type(noise).__name__}")
    if noise.t.shape != grid.shape or not np.allclose(noise.t, grid, rtol=1e-12, atol=0):
        raise ValueError("noise was recorded on a different time grid than t")
    expected = (k_total, grid.size - 1, dims.m)
    if noise.dW.shape != expected:
        raise ValueError(f"noise.dW must have shape {expected} (K, N, m), got {noise.dW.shape}")
    if noise.dN.shape != (*expected[:2], dims.q):
        raise ValueError(
            f"noise.dN must have shape {(*expected[:2], dims.q)} (K, N, q), got {noise.dN.shape}"
        )
    if dims.q and noise.events is None:
        raise ValueError("the model has jumps but the noise has no jump events")
    if needs_iterated and noise.I is None:
        raise ValueError(
            f"method {method!r} needs iterated integrals noise.I; record the noise with "
            f"method={method!r} or build Noise(..., I=...)"
        )
