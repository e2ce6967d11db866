"""The one closed-loop rollout of a discrete system under a feedback policy.

Every loop of fepg that runs a :class:`DiscreteSystem` under a policy (the LQR
check, the PGSD and REINFORCE loops, the tasks' evaluations) calls
:func:`closed_loop_rollout`, so all of them draw their noise in the same order:
per step k, first the system noise ξ_k ~ N(0, I) (``n_noise`` per path, or one
draw shared by all paths with ``common_noise``), then, with ``exploration > 0``, the
control noise ε_k ~ N(0, I) (``m`` per path). The same seed therefore gives the same
noise to a learning run and to a rollout of its policy (common random numbers).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde.checks import count, finite, flag, nonnegative
from fepg.sde.checks import seed as check_seed

__all__ = ["Policy", "Trajectory", "closed_loop_rollout"]

Policy = Callable[[float, NDArray[np.float64]], ArrayLike]
"""A feedback law ``policy(t, s) -> u``: s (n,) -> (m,), or a batch s (K, n) -> (K, m)."""


class Trajectory(NamedTuple):
    """A closed-loop rollout (a batch of K when ``s0`` was (K, n)).

    Attributes
    ----------
    states : ndarray, shape (N+1, n) or (K, N+1, n)
    controls : ndarray, shape (N, m) or (K, N, m)
        The controls applied (exploration noise included).
    xi : ndarray, shape (N, n_noise) or (K, N, n_noise)
        The system's standard normal step noise.
    """

    states: NDArray[np.float64]
    controls: NDArray[np.float64]
    xi: NDArray[np.float64]


def closed_loop_rollout(
    system: Any,
    policy: Policy,
    s0: ArrayLike,
    n_steps: int,
    *,
    seed: int | np.random.Generator | np.random.SeedSequence | None = None,
    t0: float = 0.0,
    exploration: float = 0.0,
    common_noise: bool = False,
    system_noise: bool = True,
    on_step: Callable[[int, Trajectory], None] | None = None,
    prefix: Trajectory | None = None,
) -> Trajectory:
    """Roll out ``u_k = policy(t_k, s_k) + σ ε_k`` and ``s_{k+1} = step(t_k, s_k, u_k, ξ_k)``.

    Parameters
    ----------
    system : DiscreteSystem
        Anything with ``step(t, s, u, xi)``, ``dt``, ``n_states``, ``n_controls`` and
        ``n_noise`` (e.g. :class:`TwoLinkArm`, :class:`RCCar`).
    policy : callable
        ``policy(t, s) -> u``, with s shaped like ``s0``: (n,) -> (m,) or (K, n) -> (K, m).
        Its output is checked for shape and finiteness at every step.
    s0 : array_like, shape (n,) or (K, n)
        Initial state(s); a 2-d ``s0`` rolls out K paths as one batch.
    n_steps : int
        N >= 1 steps.
    seed : int, Generator, SeedSequence or None
        Source of ξ and ε (drawn in the order of the module docstring).
    t0 : float
        Time of s0; step k is at ``t_k = t0 + k dt``.
    exploration : float
        Standard deviation of the Gaussian noise added to the controls (>= 0).
    common_noise : bool
        All K paths share one ξ_k per step (common random numbers).
    system_noise : bool
        False: ξ_k = 0 at every step and none is drawn (a noiseless rollout when
        ``exploration`` is 0 too; ``xi`` is then all zeros).
    on_step : callable, optional
        ``on_step(k, trajectory)`` after step k, with the buffers filled up to
        ``states[..., k + 1]`` (an online learner updates its policy here).
    prefix : Trajectory, optional
        The first k steps of this rollout, already made (0 <= k <= N): ``states``
        (k+1, n), ``controls`` (k, m) and ``xi`` (k, n_noise) (batched like ``s0``),
        ``states[0]`` equal to ``s0``. They are copied into the result and the rollout
        continues at step k (``t_k = t0 + k dt``; ``on_step`` from k on). Given the
        generator (``seed``) in the state it had after step k−1, the continuation draws
        and computes what the uninterrupted rollout does, bit for bit (how an online
        learner resumes a checkpoint).

    Returns
    -------
    Trajectory

    Raises
    ------
    FloatingPointError
        When a control or a state becomes NaN or inf (the message names the step and time).
    """
    for attr in ("step", "dt", "n_states", "n_controls", "n_noise"):
        if not hasattr(system, attr):
            raise TypeError(
                f"system must be a DiscreteSystem (with step, dt, n_states, n_controls, "
                f"n_noise), got {type(system).__name__} without {attr!r}"
            )
    if not callable(policy):
        raise TypeError(f"policy must be callable (t, s) -> u, got {type(policy).__name__}")
    if on_step is not None and not callable(on_step):
        raise TypeError(f"on_step must be callable (k, trajectory), got {type(on_step).__name__}")
    rng = np.random.default_rng(check_seed(seed))
    n_steps = count(n_steps, "n_steps")
    exploration = nonnegative(exploration, "exploration")
    t0, common_noise = finite(t0, "t0"), flag(common_noise, "common_noise")
    system_noise = flag(system_noise, "system_noise")
    s = np.array(s0, dtype=float)
    n, m, q = system.n_states, system.n_controls, system.n_noise
    if s.shape[-1:] != (n,) or s.ndim > 2:
        raise ValueError(f"s0 must have shape ({n},) or (K, {n}), got shape {s.shape}")
    if not np.all(np.isfinite(s)):
        raise ValueError("s0 contains NaN or inf")
    batch = s.shape[:-1]  # () or (K,)
    k_paths = batch[0] if batch else 1
    states = np.empty((*batch, n_steps + 1, n))
    controls = np.empty((*batch, n_steps, m))
    xis = np.empty((*batch, n_steps, q))
    states[..., 0, :] = s
    start = 0 if prefix is None else _copy_prefix(prefix, states, controls, xis)
    out = Trajectory(states, controls, xis)
    dt = system.dt
    for k in range(start, n_steps):
        t = t0 + k * dt
        if not system_noise:
            xi = np.zeros((*batch, q))
        elif common_noise and batch:
            xi = np.tile(rng.standard_normal(q), (k_paths, 1))
        else:
            xi = rng.standard_normal((*batch, q))
        xis[..., k, :] = xi
        u = policy(t, states[..., k, :])
        try:
            u = np.asarray(u, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f"policy must return an array of shape {(*batch, m)}, got a "
                f"{type(u).__name__} at t = {t}"
            ) from None
        if u.shape != (*batch, m):
            raise ValueError(
                f"policy must return shape {(*batch, m)}, got shape {u.shape} at t = {t}"
            )
        if exploration > 0:
            u = u + exploration * rng.standard_normal((*batch, m))
        if not np.all(np.isfinite(u)):
            raise FloatingPointError(f"the policy returned NaN or inf at step {k} (t = {t:.6g})")
        controls[..., k, :] = u
        states[..., k + 1, :] = system.step(t, states[..., k, :], u, xi if batch else xi[None])
        if not np.all(np.isfinite(states[..., k + 1, :])):
            raise FloatingPointError(f"the state became NaN or inf at step {k} (t = {t:.6g})")
        if on_step is not None:
            on_step(k, out)
    return out


def _copy_prefix(prefix: Any, states: NDArray, controls: NDArray, xis: NDArray) -> int:
    """Copy a rollout's first k steps into its buffers (checked against them); k."""
    try:
        s, u, xi = (np.asarray(a, dtype=float) for a in (prefix.states, prefix.controls, prefix.xi))
    except (AttributeError, TypeError, ValueError):
        raise TypeError(
            f"prefix must be a Trajectory (states, controls, xi), got {type(prefix).__name__}"
        ) from None
    batch, n_steps = states.shape[:-2], controls.shape[-2]
    k = u.shape[-2] if u.ndim == len(batch) + 2 else -1
    expected = ((*batch, k + 1, states.shape[-1]), (*batch, k, controls.shape[-1]),
                (*batch, k, xis.shape[-1]))  # fmt: skip
    if not 0 <= k <= n_steps or (s.shape, u.shape, xi.shape) != expected:
        raise ValueError(
            f"prefix must hold k <= {n_steps} steps: states (k+1, n), controls (k, m), xi "
            f"(k, n_noise) batched like s0 {states.shape[:-2]}, got states {s.shape}, "
            f"controls {u.shape}, xi {xi.shape}"
        )
    if not np.array_equal(s[..., 0, :], states[..., 0, :]):
        raise ValueError("prefix.states[0] must equal s0 (the prefix is of another rollout)")
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(u)) and np.all(np.isfinite(xi))):
        raise ValueError("prefix contains NaN or inf")
    states[..., : k + 1, :], controls[..., :k, :], xis[..., :k, :] = s, u, xi
    return k
