"""The argument checks of :func:`fepg.sde.simulate`: start states, path counts, ``save_at``
and replayed noise, each refused with a message naming the argument."""

from __future__ import annotations

import os

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import checks
from ._noise import Noise

__all__ = [
    "check_memory",
    "check_noise",
    "check_save_at",
    "check_x0",
    "initial_states",
    "machine_memory",
    "resolve_n_paths",
]

_GIB = 2**30


def check_x0(x0: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(x0, dtype=float)
    if arr.ndim not in (1, 2) or arr.shape[-1] == 0:
        raise ValueError(f"x0 must have shape (n,) or (K, n), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("x0 contains NaN or inf")
    return arr


def resolve_n_paths(n_paths, x0, noise) -> int:
    if n_paths is None:
        if noise is not None:
            return noise.n_paths
        if x0.ndim == 2:
            return x0.shape[0]
        raise TypeError("n_paths is required when x0 has shape (n,) and no noise is given")
    n_paths = checks.count(n_paths, "n_paths")
    if noise is not None and noise.n_paths != n_paths:
        raise ValueError(f"noise holds {noise.n_paths} paths but n_paths is {n_paths}")
    return int(n_paths)


def initial_states(x0, start, stop) -> NDArray[np.float64]:
    if x0.ndim == 1:
        return np.repeat(x0[None, :], stop - start, axis=0)
    return x0[start:stop].copy()


def check_save_at(save_at, n_steps) -> NDArray[np.int64]:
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


def check_noise(noise, grid, dims, k_total, needs_iterated, method) -> None:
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
    # one sum (no temporary); only when it is not finite, which entries are
    if not np.isfinite(np.add.reduce(noise.dW, axis=None)) and not np.isfinite(noise.dW).all():
        raise ValueError("noise.dW contains NaN or inf")
    if noise.dN.size and (noise.dN.dtype.kind not in "iu" or noise.dN.min() < 0):
        raise ValueError("noise.dN must hold counts: integers >= 0")
    if dims.q and noise.events is None:
        raise ValueError("the model has jumps but the noise has no jump events")
    if needs_iterated and noise.I is None:
        raise ValueError(
            f"method {method!r} needs iterated integrals noise.I; record the noise with "
            f"method={method!r} or build Noise(..., I=...)"
        )


def machine_memory() -> int | None:
    """The machine's physical memory in bytes, or None where the system does not say."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):
        return None


def check_memory(
    k_total: int,
    chunk_size: int,
    n_steps: int,
    n_saved: int,
    dims: tuple[int, int, int, int],
    record_noise: bool,
    stores_controls: bool,
) -> None:
    """Refuse a run whose arrays cannot fit in the machine's memory, before allocating any.

    What is kept (K × S × n stored states; with ``record_noise`` the K × N × (m + q)
    noise; with every state stored and a policy the K × N × p controls) plus one chunk's
    working arrays (its noise, drawn whole, and a few states), 8 bytes a number; with
    several chunks the stored states are gathered into one array at the end (twice).
    ``dims`` is (n, m, q, p), lower bounds before the model is probed.
    """
    memory = machine_memory()
    if memory is None:
        return
    n, m, q, p = dims
    states = k_total * n_saved * n
    noise = k_total * n_steps * (m + q) if record_noise else 0
    controls = k_total * n_steps * p if stores_controls else 0
    gathered = states if k_total > chunk_size else 0
    chunk = min(chunk_size, k_total)
    working = chunk * n_steps * (m + q) + 4 * chunk * n
    need = 8 * (states + noise + controls + gathered + working)
    if need <= memory:
        return
    parts = [f"{n_saved} stored point(s) × n = {n} per path"]
    if noise:
        parts.append(f"the noise of {n_steps} steps (record_noise=True)")
    hint = "fewer paths" + (", fewer stored points (save_at='final')" if n_saved > 1 else "")
    hint += ", record_noise=False" if noise else ""
    raise ValueError(
        f"n_paths = {k_total}: the run would need about {need / _GIB:.3g} GiB "
        f"({', '.join(parts)}, 8 bytes a number), more than this machine's "
        f"{memory / _GIB:.3g} GiB of memory; simulate {hint}, or sum what you need with "
        "accumulate"
    )
