"""Rollouts of a movement primitive without a Python loop over time steps.

Given the phase, a primitive's transformation system is linear (``_filter``), so

- a deterministic rollout is a linear combination of 3 + B responses that depend
  only on the grid, τ and the gains: to the constant goal input h_k, to a unit z₀,
  to a unit y₀ and to each basis input h_k Φ_{k,b}. They are computed once per grid
  and setting (cached with the phase); a rollout at θ is then one small product,

      (z, y)_k = α_z β_z g · S_k + z₀ · Z_k + y₀ · Y_k + a Σ_b θ_b R_{b,k};

- a noisy rollout adds the filter's response to the exploration noise
  n_k = (C_k ΔW_k)_z of every path, with ΔW the increments ``simulate`` draws for
  the same seed (:func:`fepg.sde.draw_brownian_increments`).

The step-by-step ``fepg.sde.simulate`` stays the reference: these functions give its
states to round-off, and :meth:`MovementPrimitive.rollout` falls back to it wherever
the filter does not apply (see :meth:`MovementPrimitive.why_not_filter`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fepg.sde import Noise, Paths, SeedLike, draw_brownian_increments
from fepg.sde.checks import time_grid

from ._filter import transformation_response

__all__ = ["deterministic_rollouts", "filter_rollout", "phase_data"]


def phase_data(prim, t):
    """(grid, canonical (N+1, c), Φ (N+1, B), h (N,), responses (2, N+1, 3+B)), cached.

    The cache is keyed on the grid, what the canonical system depends on and the
    spring-damper gains; a new grid is checked (``time_grid``) once, when cached.
    """
    t = np.asarray(t, dtype=float)
    key = (t.tobytes(), prim._canonical_key(), prim.alpha_z, prim.beta_z)
    cache = getattr(prim, "_phase_cache", None)
    if cache is not None and cache[0] == key and prim._phase_cacheable:
        return cache[1]
    grid = time_grid(t, "t")
    canonical = prim.canonical_trajectory(grid)
    phi = prim.features(canonical)  # (N+1, B)
    h = np.diff(grid) / prim.tau
    n_basis = prim.n_basis
    drive = np.zeros((h.size, 3 + n_basis, 1))
    drive[:, 0, 0] = h  # the constant input of the goal term, per unit α_z β_z g
    drive[:, 3:, 0] = h[:, None] * phi[:-1]
    z0 = np.zeros((3 + n_basis, 1))
    y0 = np.zeros((3 + n_basis, 1))
    z0[1], y0[2] = 1.0, 1.0
    z, y = transformation_response(h, prim.alpha_z, prim.beta_z, drive, z0, y0)
    responses = np.stack([z[:, :, 0], y[:, :, 0]])  # (2, N+1, 3+B)
    data = (grid, canonical, phi, h, responses)
    prim._phase_cache = (key, data)
    return data


def _coefficients(prim, theta: NDArray[np.float64], x0: NDArray[np.float64]) -> NDArray:
    """Weights of the 3 + B responses per rollout and DOF, shape (K, D, 3+B)."""
    k, d = theta.shape[0], prim.n_dofs
    coef = np.empty((k, d, 3 + prim.n_basis))
    coef[:, :, 0] = prim.alpha_z * prim.beta_z * prim._goal
    coef[:, :, 1] = x0[prim.z_index]
    coef[:, :, 2] = x0[prim.y_index]
    coef[:, :, 3:] = theta.reshape(k, d, prim.n_basis) * prim.forcing_scale()[:, None]
    return coef


def _transformation_states(prim, responses, theta, x0):
    """Deterministic z and y of K rollouts (one θ each), shape (K, N+1, D) each."""
    coef = _coefficients(prim, theta, x0)
    z = (coef @ responses[0].T).transpose(0, 2, 1)
    y = (coef @ responses[1].T).transpose(0, 2, 1)
    return z, y


def deterministic_rollouts(prim, t, thetas: NDArray[np.float64]) -> NDArray[np.float64]:
    """Noise-free Euler rollouts from ``prim.reset()``, one per θ_i, shape (K, N+1, n).

    Parameters
    ----------
    prim : MovementPrimitive
        With the linear transformation system (``linear_given_phase``).
    t : array_like, shape (N+1,)
        Time grid.
    thetas : ndarray, shape (K, P)
        Checked parameters, one row per rollout.
    """
    _, canonical, _, _, responses = phase_data(prim, t)
    z, y = _transformation_states(prim, responses, thetas, prim.reset())
    c = prim.n_canonical
    out = np.empty((thetas.shape[0], canonical.shape[0], prim.n_states))
    out[:, :, :c] = canonical
    out[:, :, prim.z_index] = z
    out[:, :, prim.y_index] = y
    return out


def _noise_rows(prim, phi: NDArray[np.float64]) -> NDArray[np.float64]:
    """The z rows of C_k = G_k L, shape (N, D, P): row d is (a_d / τ) Φ_kᵀ L_(block d)."""
    n_basis, chol = prim.n_basis, prim._chol
    scale = prim.forcing_scale()
    base = phi[:-1] / prim.tau
    rows = np.empty((base.shape[0], prim.n_dofs, prim.n_params))
    for d in range(prim.n_dofs):  # D is small; every step and path at once
        rows[:, d] = (scale[d] * base) @ chol[d * n_basis : (d + 1) * n_basis]
    return rows


def _save_indices(save_at, n_steps: int):
    """Grid indices to store, as simulate reads ``save_at``; None when it would refuse it."""
    if isinstance(save_at, str):
        return {"all": np.arange(n_steps + 1), "final": np.array([n_steps])}.get(save_at)
    idx = np.asarray(save_at)
    if idx.ndim != 1 or idx.size == 0 or not np.issubdtype(idx.dtype, np.integer):
        return None
    if idx.min() < 0 or idx.max() > n_steps or np.any(np.diff(idx) <= 0):
        return None
    return idx.astype(np.int64)


def _replayable(noise, grid, n_paths: int, m: int) -> bool:
    """Whether ``noise`` is one simulate would replay on this model without complaint."""
    return (
        isinstance(noise, Noise)
        and noise.events is None
        and noise.I is None
        and noise.t.shape == grid.shape
        and bool(np.allclose(noise.t, grid, rtol=1e-12, atol=0))
        and noise.dW.shape == (n_paths, grid.size - 1, m)
        and noise.dN.shape == (n_paths, grid.size - 1, 0)
    )


def filter_rollout(
    prim,
    t,
    n_paths: int,
    seed: SeedLike,
    *,
    noise: Noise | None = None,
    save_at="all",
    record_noise: bool = True,
    on_nonfinite: str = "raise",
) -> Paths | None:
    """``simulate(prim, prim.reset(), t, n_paths, ...)`` by the linear filter.

    Returns the same :class:`~fepg.sde.Paths` as the Euler scheme (the same recorded
    increments, the states to round-off), or None where ``simulate`` would raise or
    flag something (bad ``save_at`` or replayed noise, a non-finite state): the
    caller then runs ``simulate`` itself, which reports it.

    Parameters
    ----------
    prim : MovementPrimitive
        With the linear transformation system (``linear_given_phase``).
    t : array_like, shape (N+1,)
        Time grid.
    n_paths : int
        K, checked.
    seed : int, Generator, SeedSequence or None
        Exploration noise, as for ``simulate`` (ignored when ``noise`` is given).
    noise : Noise, optional
        Recorded noise to replay.
    save_at, record_noise, on_nonfinite
        As for :func:`fepg.sde.simulate`.
    """
    grid, canonical, phi, h, responses = phase_data(prim, t)
    n_steps = grid.size - 1
    save_idx = _save_indices(save_at, n_steps)
    m = 0 if prim._chol is None else prim.n_params
    ok = save_idx is not None and isinstance(record_noise, bool)
    ok = ok and isinstance(on_nonfinite, str) and on_nonfinite in ("raise", "flag")
    if not ok or (noise is not None and not _replayable(noise, grid, n_paths, m)):
        return None
    if noise is None:
        dw_tm = draw_brownian_increments(seed, grid, n_paths, m)  # (N, K, m)
        noise = Noise(
            t=grid, dW=dw_tm.transpose(1, 0, 2), dN=np.zeros((n_paths, n_steps, 0), dtype=np.int64)
        )
    else:
        dw_tm = noise.dW.transpose(1, 0, 2)
    with np.errstate(over="ignore", invalid="ignore"):  # non-finite: simulate reports it
        return _assemble(prim, grid, canonical, phi, h, responses, dw_tm, noise, n_paths, m,
                         save_idx, record_noise, on_nonfinite)  # fmt: skip


def _assemble(prim, grid, canonical, phi, h, responses, dw_tm, noise, n_paths, m, save_idx,
              record_noise, on_nonfinite) -> Paths | None:  # fmt: skip
    """The states of :func:`filter_rollout` and their Paths (None if not finite)."""
    n_steps = grid.size - 1
    z_det, y_det = _transformation_states(prim, responses, prim._theta.reshape(1, -1), prim.reset())
    c, zi, yi = prim.n_canonical, prim.z_index, prim.y_index
    if m == 0:  # no exploration: K equal paths, computed once
        if not (np.isfinite(z_det).all() and np.isfinite(y_det).all()):
            return None
        row = np.empty((n_steps + 1, prim.n_states))
        row[:, :c], row[:, zi], row[:, yi] = canonical, z_det[0], y_det[0]
        x = np.empty((n_paths, *row.shape))
        x[...] = row
    else:
        drive = np.einsum("nkp,ndp->nkd", dw_tm, _noise_rows(prim, phi))
        z, y = transformation_response(h, prim.alpha_z, prim.beta_z, drive)
        z += z_det.transpose(1, 0, 2)
        y += y_det.transpose(1, 0, 2)
        if not (np.isfinite(z).all() and np.isfinite(y).all()):
            return None
        x = np.empty((n_paths, n_steps + 1, prim.n_states))
        x[:, :, :c] = canonical
        x[:, :, zi] = z.transpose(1, 0, 2)
        x[:, :, yi] = y.transpose(1, 0, 2)
    if save_idx.size != n_steps + 1:
        x = x[:, save_idx]
    return Paths(
        t=grid[save_idx],
        x=x,
        u=None,
        noise=noise if record_noise else None,
        grid=grid,
        totals={},
        nonfinite_step=None if on_nonfinite == "raise" else np.full(n_paths, -1),
        method="euler",
    )
