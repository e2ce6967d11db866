"""The H = 1 signed-derivative rule of the PGSD paper's quadruped jump (§IV-C).

The toy (a model, :class:`fepg.systems.JumpToy`) has the sign structure PGSD
needs: peak pitch decreases with the weight shift u for every state, so the
sign matrix is S = −1 and the one-step update is θ ← θ + α · outcome · φ(s).
The problem (training and test states) is :func:`fepg.tasks.jump_task`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde.checks import finite_array, nonnegative, parameters
from fepg.systems import JUMP_FLIPPED, JUMP_SHORT, JUMP_SUCCESS
from fepg.tasks import JumpTask

from ._checkpoint import ConfigurationError

__all__ = ["JumpSignRule", "jump_sign_update"]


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


class JumpSignRule:
    """One trial per training state, in order, with the H = 1 sign rule after each.

    Run it with :func:`fepg.train.run_online`: ``n_steps`` trials (at most the number of
    training states), θ₀ e.g. ``task.theta0``. It can be checkpointed: a resumed run gives
    the uninterrupted run's numbers bit for bit, also with more training states than the
    checkpoint's run had, provided its i states are the first i of ``states``.

    Parameters
    ----------
    step_size : float
        α >= 0 (m per unit feature).
    states : array_like, shape (N, 4), optional
        Training states; ``task.train_states`` by default.

    Notes
    -----
    Execution noise: one draw per trial from the run's generator. The result's ``thetas``
    (N+1, d) are θ before each trial and after the last; ``costs`` (N,) the failures (1
    for a short or flipped jump, 0 for a success); ``controls`` (N,) the commanded u
    (before execution noise); the history adds ``"outcome"`` (N,), the outcome codes.
    """

    fields = ("rollouts", "steps", "outcome", "grad_norm", "step_size")

    update = staticmethod(jump_sign_update)

    def __init__(self, *, step_size: float, states: ArrayLike | None = None) -> None:
        self.step_size = nonnegative(step_size, "step_size")
        self.states = None if states is None else np.array(states, dtype=float)
        self.steps_done = 0

    def __repr__(self) -> str:
        return f"JumpSignRule(step_size={self.step_size})"

    def begin(self, task: JumpTask, theta0: ArrayLike, n_steps: int, rng) -> None:
        """Check the fit and set up ``n_steps`` trials.

        Parameters
        ----------
        task : JumpTask
            The toy and its training states (:func:`fepg.tasks.jump_task`).
        theta0 : array_like, shape (d,)
            E.g. ``task.theta0`` (no weight shift).
        n_steps : int
            Trials, at most the number of training states.
        rng : numpy.random.Generator
            The execution noise.
        """
        if not isinstance(task, JumpTask):
            raise TypeError(f"task must be a JumpTask, got {type(task).__name__}")
        toy = task.toy
        theta = parameters(theta0, (toy.n_features,), "theta0")
        sb, _ = toy.check_states(task.train_states if self.states is None else self.states)
        if n_steps > sb.shape[0]:
            raise ValueError(
                f"n_steps: the jump has {sb.shape[0]} training states, one trial each; got "
                f"n_steps = {n_steps}"
            )
        self.toy, self.rng, self.sb, self.n_trials = toy, rng, sb, n_steps
        self.theta_shape = theta.shape
        self.phis = toy.features(sb)
        self.thetas, self.controls, self.outcomes = [theta], np.empty(n_steps), []
        self.steps_done = 0

    def state(self) -> dict:
        """The trials so far: ``controls`` (i,), ``states`` (i, 4) and ``outcomes`` (i,).

        Returns
        -------
        dict
        """
        i = self.steps_done
        return {"controls": self.controls[:i].copy(), "states": self.sb[:i].copy(),
                "outcomes": np.array(self.outcomes[:i], dtype=float)}  # fmt: skip

    def load_state(self, state: dict) -> None:
        """Continue from a :meth:`state` (with ``"thetas"`` (i+1, d) and ``"steps"`` i).

        Parameters
        ----------
        state : dict
            From :meth:`state`, and the checkpoint's θ so far.
        """
        i, d = int(state["steps"]), self.theta_shape[0]
        thetas = np.asarray(state["thetas"], dtype=float)
        done = np.asarray(state["controls"], dtype=float)
        trials = np.asarray(state["states"], dtype=float)
        if thetas.shape != (i + 1, d) or done.shape != (i,) or trials.shape != (i, 4):
            raise ValueError(
                f"{i} trials need thetas ({i + 1}, {d}), controls ({i},) and states ({i}, 4), "
                f"got {thetas.shape}, {done.shape}, {trials.shape}"
            )
        codes = np.asarray(state["outcomes"], dtype=float)
        if (
            codes.shape != (i,)
            or not np.isin(codes, (JUMP_SHORT, JUMP_SUCCESS, JUMP_FLIPPED)).all()
        ):
            raise ValueError(f"outcomes must hold {i} codes of -1, 0 or 1, got {codes.shape}")
        if not np.all(np.isfinite(done)):
            raise ValueError("controls hold NaN or inf")
        if not np.array_equal(trials, self.sb[:i]):
            raise ConfigurationError(
                f"was written for other training states: its {i} states are not the first {i} given"
            )
        self.controls[:i], self.thetas, self.steps_done = done, list(thetas), i
        self.outcomes = [int(c) for c in codes]

    def run(self, report) -> None:
        """Make the trials.

        Parameters
        ----------
        report : callable
            ``report(record) -> bool`` after every trial; True stops.
        """
        for i in range(self.steps_done, self.n_trials):
            theta, phi = self.thetas[-1], self.phis[i]
            self.controls[i] = theta @ phi
            outcome = int(self.toy.outcome(self.sb[i], self.controls[i], seed=self.rng))
            self.thetas.append(jump_sign_update(theta, phi, outcome, self.step_size))
            self.outcomes.append(outcome)
            self.steps_done = i + 1
            record = {"rollouts": i + 1, "steps": i + 1, "outcome": outcome,
                      "grad_norm": abs(outcome) * float(np.linalg.norm(phi)),
                      "step_size": self.step_size}  # fmt: skip
            if report(record):
                return

    @property
    def theta(self) -> NDArray[np.float64]:
        """The current θ, shape (d,) (a copy)."""
        return np.array(self.thetas[-1])

    def outcome(self) -> dict:
        """The trials so far as :class:`fepg.train.LearningResult` fields.

        Returns
        -------
        dict
        """
        i = self.steps_done
        failures = (np.array(self.outcomes[:i]) != JUMP_SUCCESS).astype(float)
        return {"thetas": np.array(self.thetas), "costs": failures,
                "controls": self.controls[:i].copy()}  # fmt: skip
