"""The H = 1 signed-derivative rule of the PGSD paper's quadruped jump, on :class:`JumpToy`.

The toy itself (a model, in :mod:`fepg.systems`) has the sign structure PGSD
needs: peak pitch decreases with the weight shift u for every state, so the
sign matrix is S = −1 and the one-step update is θ ← θ + α · outcome · φ(s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.systems import JUMP_FLIPPED, JUMP_SHORT, JUMP_SUCCESS, JumpToy
from fepg.systems._jump_toy import _check_theta


def jump_sign_update(
    theta: ArrayLike, phi: ArrayLike, outcome: int, step_size: float
) -> NDArray[np.float64]:
    """The LittleDog PGSD step: ``θ − αφ`` (short), ``θ`` (success), ``θ + αφ`` (flipped).

    Parameters
    ----------
    theta, phi : array_like, shape (d,)
    outcome : int
        :data:`JUMP_SHORT`, :data:`JUMP_SUCCESS` or :data:`JUMP_FLIPPED`.
    step_size : float
        α >= 0.

    Returns
    -------
    ndarray, shape (d,)
    """
    th, ph = np.asarray(theta, dtype=float), np.asarray(phi, dtype=float)
    if th.ndim != 1 or ph.shape != th.shape:
        raise ValueError(f"theta and phi must have the same shape (d,), got {th.shape}, {ph.shape}")
    if outcome not in (JUMP_SHORT, JUMP_SUCCESS, JUMP_FLIPPED):
        raise ValueError(f"outcome must be -1, 0 or 1, got {outcome!r}")
    if not np.isfinite(step_size) or step_size < 0:
        raise ValueError(f"step_size must be finite and >= 0, got {step_size!r}")
    return th + step_size * int(outcome) * ph


@dataclass(frozen=True)
class JumpRecord:
    """A run of :func:`learn_jump`.

    Attributes
    ----------
    thetas : ndarray, shape (N+1, d)
        θ before each trial and after the last.
    controls : ndarray, shape (N,)
        Commanded u of each trial (before execution noise).
    outcomes : ndarray of int, shape (N,)
    """

    thetas: NDArray[np.float64]
    controls: NDArray[np.float64]
    outcomes: NDArray[np.int64]

    @property
    def theta(self) -> NDArray[np.float64]:
        """The final θ (d,)."""
        return self.thetas[-1]

    @property
    def n_failures(self) -> int:
        """Trials that fell short or flipped."""
        return int(np.count_nonzero(self.outcomes))


def learn_jump(
    toy: JumpToy,
    theta0: ArrayLike,
    states: ArrayLike,
    *,
    step_size: float,
    seed: int | np.random.Generator | None = None,
) -> JumpRecord:
    """One trial per state, in order, with the H = 1 sign rule after each.

    Parameters
    ----------
    toy : JumpToy
    theta0 : array_like, shape (d,)
    states : array_like, shape (N, 4)
        Training states (e.g. :meth:`JumpToy.sample_states`).
    step_size : float
        α >= 0 (m per unit feature).
    seed : int or numpy Generator, optional
        Execution noise, one draw per trial.

    Returns
    -------
    JumpRecord
    """
    theta = _check_theta(toy, theta0)
    sb, _ = toy._check_states(states)
    if not np.isfinite(step_size) or step_size < 0:
        raise ValueError(f"step_size must be finite and >= 0, got {step_size!r}")
    rng = np.random.default_rng(seed)
    phis = toy.features(sb)
    thetas, controls = [theta], np.empty(sb.shape[0])
    outcomes = np.empty(sb.shape[0], dtype=np.int64)
    for i in range(sb.shape[0]):
        controls[i] = theta @ phis[i]
        outcomes[i] = toy.outcome(sb[i], controls[i], seed=rng)
        theta = jump_sign_update(theta, phis[i], int(outcomes[i]), step_size)
        thetas.append(theta)
    return JumpRecord(np.array(thetas), controls, outcomes)
