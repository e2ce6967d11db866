"""The PGSD paper's quadruped-jump problem (§IV-C) on :class:`fepg.systems.JumpToy`.

The toy is the model; the task is what is learned on it: a linear policy
``u = θᵀ φ(s)`` of the weight shift, trained one trial per state and judged by its
success rate on states it has not seen.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde.checks import count, parameters
from fepg.systems import JUMP_SUCCESS, JumpToy

__all__ = ["JumpTask", "jump_success_rate", "jump_task"]


def jump_success_rate(
    toy: JumpToy,
    theta: ArrayLike,
    states: ArrayLike,
    seed: int | np.random.Generator | np.random.SeedSequence | None = None,
) -> float:
    """Fraction of successful jumps of the fixed policy ``u = θᵀ φ(s)``.

    Parameters
    ----------
    toy : JumpToy
    theta : array_like, shape (d,)
    states : array_like, shape (N, 4)
    seed : int, Generator, SeedSequence or None
        Execution noise, one draw per state.

    Returns
    -------
    float
    """
    if not isinstance(toy, JumpToy):
        raise TypeError(f"toy must be a JumpToy, got {type(toy).__name__}")
    th = parameters(theta, (toy.n_features,))
    sb, _ = toy.check_states(states)
    return float(np.mean(toy.outcome(sb, toy.features(sb) @ th, seed=seed) == JUMP_SUCCESS))


@dataclass(frozen=True)
class JumpTask:
    """Training and test states of the jump toy, and the start θ₀ = 0 (no weight shift).

    Attributes
    ----------
    toy : JumpToy
        The model the trials run on.
    train_states : ndarray, shape (N, 4)
        One trial each, in order.
    test_states : ndarray, shape (M, 4)
        Unseen states for :meth:`success_rate`.
    theta0 : ndarray, shape (d,)
        Start parameters (d = ``toy.n_features``); zeros when not given.
    """

    toy: JumpToy
    train_states: NDArray[np.float64]
    test_states: NDArray[np.float64]
    theta0: NDArray[np.float64] = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if not isinstance(self.toy, JumpToy):
            raise TypeError(f"toy must be a JumpToy, got {type(self.toy).__name__}")
        for name in ("train_states", "test_states"):
            states = np.asarray(getattr(self, name), dtype=float)
            if states.ndim != 2 or states.shape[1] != 4 or states.shape[0] == 0:
                raise ValueError(f"{name} must have shape (N, 4), N >= 1, got {states.shape}")
            if not np.all(np.isfinite(states)):
                raise ValueError(f"{name} contains NaN or inf")
            object.__setattr__(self, name, states)
        d = self.toy.n_features
        theta0 = np.zeros(d) if self.theta0 is None else parameters(self.theta0, (d,), "theta0")
        object.__setattr__(self, "theta0", theta0)

    def fingerprint(self) -> dict:
        """What identifies the task in a checkpoint: the toy (the training states are
        checked trial by trial, so a longer run may resume a shorter one's).

        Returns
        -------
        dict
            ``{"kind": "JumpTask", "toy": repr(toy)}``.
        """
        return {"kind": "JumpTask", "toy": repr(self.toy)}

    def success_rate(
        self, theta: ArrayLike, seed: int | np.random.Generator | None = None
    ) -> float:
        """:func:`jump_success_rate` of θ on the test states.

        Parameters
        ----------
        theta : array_like, shape (d,)
            Parameters of the policy ``u = θᵀ φ(s)``.
        seed : int, Generator or None
            Execution noise, one draw per test state.

        Returns
        -------
        float
            Fraction of the M test states whose jump succeeds.
        """
        return jump_success_rate(self.toy, theta, self.test_states, seed=seed)


def jump_task(
    *,
    n_train: int = 100,
    n_test: int = 2000,
    seed: int = 0,
    toy: JumpToy | None = None,
) -> JumpTask:
    """The jump problem: ``n_train`` training and ``n_test`` test states of the toy.

    Parameters
    ----------
    n_train, n_test : int
        Numbers of states.
    seed : int
        Training states from ``seed``, test states from ``seed + 999`` (disjoint draws).
    toy : JumpToy, optional
        ``JumpToy()`` by default.

    Returns
    -------
    JumpTask
    """
    toy = JumpToy() if toy is None else toy
    if not isinstance(toy, JumpToy):
        raise TypeError(f"toy must be a JumpToy, got {type(toy).__name__}")
    seed = count(seed, "seed", minimum=0)
    train = toy.sample_states(count(n_train, "n_train"), seed=seed)
    test = toy.sample_states(count(n_test, "n_test"), seed=seed + 999)
    return JumpTask(toy, train, test)
