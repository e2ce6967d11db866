"""The H = 1 signed-derivative rule of the PGSD paper's quadruped jump (§IV-C).

The toy (a model, :class:`fepg.systems.JumpToy`) has the sign structure PGSD
needs: peak pitch decreases with the weight shift u for every state, so the
sign matrix is S = −1 and the one-step update is θ ← θ + α · outcome · φ(s).
The problem (training and test states) is :func:`fepg.tasks.jump_task`.
"""

from __future__ import annotations

import json
from os import PathLike

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde import SeedLike
from fepg.sde.checks import count, finite_array, nonnegative, parameters
from fepg.sde.checks import seed as check_seed
from fepg.sde.files import FileFormatError
from fepg.systems import JUMP_FLIPPED, JUMP_SHORT, JUMP_SUCCESS
from fepg.tasks import JumpTask

from ._checkpoint import (
    checkpoint_file,
    history_columns,
    read_checkpoint,
    restore_generator,
    seed_key,
    write_checkpoint,
)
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
    checkpoint: str | PathLike | None = None,
    checkpoint_every: int = 100,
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
        Execution noise, one draw per trial, from one generator
        ``numpy.random.default_rng(seed)``. With ``checkpoint``: an int or SeedSequence.
    states : array_like, shape (N, 4), optional
        Training states; ``task.train_states`` by default.
    checkpoint : path, optional
        ``.npz`` (appended when missing) written atomically every ``checkpoint_every``
        trials and after the last, and resumed from if it exists: the i trials' states
        (i, 4), controls (i,), θ (i+1, d), the history and the generator's state (JSON,
        no pickle). A resumed run gives the uninterrupted run's thetas, costs, controls
        and history bit for bit (but the wall times), also with more training states
        than the checkpoint's run had, provided its i states are the first i of
        ``states``. A checkpoint of another configuration (the toy, step_size, seed,
        θ₀), of other states or of more than N trials is refused, the difference named.
    checkpoint_every : int
        >= 1, trials between checkpoints.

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
    every = count(checkpoint_every, "checkpoint_every")
    file = None if checkpoint is None else checkpoint_file(checkpoint, seed, generator=False)
    rng = np.random.default_rng(check_seed(seed))
    phis = toy.features(sb)
    thetas, controls = [theta], np.empty(sb.shape[0])
    history = History(*_JUMP_FIELDS)
    config, done = None, 0
    if file is not None:
        config = json.dumps(
            {"loop": "learn_jump", "toy": repr(toy), "theta0": theta.tolist(),
             "step_size": step_size, "seed": seed_key(seed)}, sort_keys=True
        )  # fmt: skip
        if file.exists():
            done, thetas = _load_jump(file, config, sb, controls, history, rng)
    for i in range(done, sb.shape[0]):
        controls[i] = thetas[-1] @ phis[i]
        outcome = int(toy.outcome(sb[i], controls[i], seed=rng))
        thetas.append(jump_sign_update(thetas[-1], phis[i], outcome, step_size))
        history.append(
            rollouts=i + 1, steps=i + 1, outcome=outcome,
            grad_norm=abs(outcome) * float(np.linalg.norm(phis[i])), step_size=step_size,
        )  # fmt: skip
        if file is not None and ((i + 1) % every == 0 or i + 1 == sb.shape[0]):
            records = history.arrays()
            meta = {"config": config, "trials": i + 1, "rng": rng.bit_generator.state,
                    "history": list(records)}  # fmt: skip
            write_checkpoint(file, meta, {
                "thetas": np.array(thetas), "controls": controls[: i + 1],
                "states": sb[: i + 1], **{f"history/{k}": v for k, v in records.items()},
            })  # fmt: skip
    records = history.arrays()
    return LearningResult(
        thetas=np.array(thetas),
        costs=(records["outcome"] != JUMP_SUCCESS).astype(float),
        history=records,
        controls=controls,
    )


_JUMP_FIELDS = ("rollouts", "steps", "outcome", "grad_norm", "step_size")


def _load_jump(file, config, sb, controls, history, rng):
    """Restore a checkpoint of this configuration (controls, history, generator); the
    trials done and θ before each and after the last."""
    data, meta = read_checkpoint(file, config, "another toy, step_size, seed or theta0")
    d = len(json.loads(config)["theta0"])
    try:
        i = int(meta["trials"])
        thetas = np.asarray(data["thetas"], dtype=float)
        done = np.asarray(data["controls"], dtype=float)
        trials = np.asarray(data["states"], dtype=float)
        if thetas.shape != (i + 1, d) or done.shape != (i,) or trials.shape != (i, 4):
            raise ValueError(
                f"{i} trials need thetas ({i + 1}, {d}), controls ({i},) and states ({i}, 4), "
                f"got {thetas.shape}, {done.shape}, {trials.shape}"
            )
        if not (np.all(np.isfinite(thetas)) and np.all(np.isfinite(done))):
            raise ValueError("thetas or controls hold NaN or inf")
        columns = history_columns(data, meta["history"], i)
        if "seconds" not in columns:
            raise KeyError("history/seconds")
        restore_generator(rng, meta["rng"])
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(f"checkpoint {file} is damaged: {exc!r}") from None
    if i > sb.shape[0]:
        raise ValueError(
            f"checkpoint {file} holds {i} trials, more than the {sb.shape[0]} training states"
        )
    if not np.array_equal(trials, sb[:i]):
        raise ValueError(
            f"checkpoint {file} was written for other training states: its {i} states are "
            f"not the first {i} given"
        )
    controls[:i] = done
    history.restore(columns)
    return i, list(thetas)
