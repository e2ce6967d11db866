"""The H = 1 signed-derivative rule of the PGSD paper's quadruped jump (§IV-C).

The toy (a model, :class:`fepg.systems.JumpToy`) has the sign structure PGSD
needs: peak pitch decreases with the weight shift u for every state, so the
sign matrix is S = −1 and the one-step update is θ ← θ + α · outcome · φ(s).
The problem (training and test states) is :func:`fepg.tasks.jump_task`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde import SeedLike
from fepg.sde.checks import finite_array, nonnegative, parameters
from fepg.sde.checks import seed as check_seed
from fepg.systems import JUMP_FLIPPED, JUMP_SHORT, JUMP_SUCCESS
from fepg.tasks import JumpTask

from ._result import History, LearningResult

__all__ = ["jump_sign_update", "learn_jump"]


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
    th, ph = finite_array(theta, "theta"), finite_array(phi, "phi")
    if th.ndim != 1 or ph.shape != th.shape:
        raise ValueError(f"theta and phi must have the same shape (d,), got {th.shape}, {ph.shape}")
    codes = (JUMP_SHORT, JUMP_SUCCESS, JUMP_FLIPPED)
    if isinstance(outcome, (bool, np.bool_)) or outcome not in codes:
        raise ValueError(f"outcome must be -1, 0 or 1, got {outcome!r}")
    return th + nonnegative(step_size, "step_size") * int(outcome) * ph


def learn_jump(
    task: JumpTask,
    theta0: ArrayLike,
    *,
    step_size: float,
    seed: SeedLike = None,
    states: ArrayLike | None = None,
) -> LearningResult:
    """One trial per training state, in order, with the H = 1 sign rule after each.

    Parameters
    ----------
    task : JumpTask
        The toy and its training states (:func:`fepg.tasks.jump_task`).
    theta0 : array_like, shape (d,)
        E.g. ``task.theta0`` (no weight shift).
    step_size : float
        α >= 0 (m per unit feature).
    seed : int, Generator, SeedSequence or None
        Execution noise, one draw per trial.
    states : array_like, shape (N, 4), optional
        Training states; ``task.train_states`` by default.

    Returns
    -------
    LearningResult
        ``thetas`` (N+1, d) θ before each trial and after the last; ``costs`` (N,) the
        failures (1 for a short or flipped jump, 0 for a success); ``controls`` (N,)
        the commanded u (before execution noise); ``history`` adds ``"outcome"``
        (N,), the outcome codes.
    """
    if not isinstance(task, JumpTask):
        raise TypeError(f"task must be a JumpTask, got {type(task).__name__}")
    toy = task.toy
    theta = parameters(theta0, (toy.n_features,), "theta0")
    sb, _ = toy.check_states(task.train_states if states is None else states)
    step_size = nonnegative(step_size, "step_size")
    rng = np.random.default_rng(check_seed(seed))
    phis = toy.features(sb)
    thetas, controls = [theta], np.empty(sb.shape[0])
    history = History("rollouts", "steps", "outcome", "grad_norm", "step_size")
    for i in range(sb.shape[0]):
        controls[i] = theta @ phis[i]
        outcome = int(toy.outcome(sb[i], controls[i], seed=rng))
        theta = jump_sign_update(theta, phis[i], outcome, step_size)
        thetas.append(theta)
        history.append(
            rollouts=i + 1, steps=i + 1, outcome=outcome,
            grad_norm=abs(outcome) * float(np.linalg.norm(phis[i])), step_size=step_size,
        )  # fmt: skip
    records = history.arrays()
    return LearningResult(
        thetas=np.array(thetas),
        costs=(records["outcome"] != JUMP_SUCCESS).astype(float),
        history=records,
        controls=controls,
    )
