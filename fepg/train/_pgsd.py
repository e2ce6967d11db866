"""PGSD and true-gradient learning loops: receding-horizon online updates and episodic updates.

Both loops take a :class:`fepg.tasks.TrackingTask` (system, features, Q, R, mask and
an optional control cost) and an estimator, :class:`fepg.gradients.SignedDerivative`
(PGSD) or :class:`fepg.gradients.ModelGradient` (the true gradient from the system's
exact Jacobians). The control cost's gradient w.r.t. each u_t is exact (it needs no
model), so it is added, halved like the quadratic terms of
:func:`fepg.gradients.control_gradients`, to ``∇_{u_t} J`` of either estimator::

    G ← G + (1/H) Σ_t φ(t, s_t) (½ ∂c/∂u_t)ᵀ         (masked entries stay zero)

Only the direct dependence of the control cost on u_t is differentiated (as for the
``R u_t`` term of PGSD), not its dependence through later states and the policy.
"""

from __future__ import annotations

import json
from os import PathLike

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.gradients import ModelGradient, SignedDerivative
from fepg.sde import SeedLike
from fepg.sde.checks import count, nonnegative
from fepg.sde.checks import seed as check_seed
from fepg.sde.files import FileFormatError
from fepg.systems import Trajectory, closed_loop_rollout, multi_step_jacobians
from fepg.tasks import TrackingTask

from ._checkpoint import (
    checkpoint_file,
    history_columns,
    read_checkpoint,
    restore_generator,
    seed_key,
    write_checkpoint,
)
from ._result import History, LearningResult

__all__ = ["run_episodic", "run_online"]


class _RecordingPolicy:
    """``u = θᵀ φ(t, s)`` for one path, keeping θ and φ of every step it is asked for."""

    def __init__(self, features, theta: NDArray, n_steps: int) -> None:
        self.features, self.theta, self.k = features, theta, 0
        self.phis = np.empty((n_steps, theta.shape[0]))
        self.thetas = np.empty((n_steps + 1, *theta.shape))

    def __call__(self, t: float, s: NDArray) -> NDArray:
        k = self.k
        self.thetas[k] = self.theta
        self.phis[k] = self.features(t, s)
        self.k = k + 1
        return self.theta.T @ self.phis[k]


def _closed_loop_a(features, theta, s, a, b, t0, dt):
    """``A_k + B_k θᵀ ∂φ/∂s`` with a constant or (``state_jacobian_varies``) per-step ∂φ/∂s."""
    d, n = theta.shape[0], a.shape[-1]
    if getattr(features, "state_jacobian_varies", False):
        times = t0 + dt * np.arange(a.shape[0])
        dphi = np.asarray(features.state_jacobian(times, s))  # (T, d, n)
        if dphi.shape != (a.shape[0], d, n):  # O(1), once per window
            raise ValueError(
                f"features.state_jacobian(times, states) must return shape "
                f"({a.shape[0]}, {d}, {n}) (T, d, n), got {dphi.shape}"
            )
        return a + b @ np.einsum("dm,tdn->tmn", theta, dphi)
    dphi = np.asarray(features.state_jacobian())
    if dphi.shape != (d, n):
        raise ValueError(
            f"features.state_jacobian() must return shape ({d}, {n}), got {dphi.shape}"
        )
    return a + b @ (theta.T @ dphi)


def _window_gradient(task, estimator, theta, window, t0, prev=None) -> NDArray[np.float64]:
    """The estimator's gradient (d m,) on one window, plus the control cost's exact term."""
    s, u, ref, phi, xi = window
    if isinstance(estimator, SignedDerivative):
        grad = estimator(s, u, ref, phi, task.mask).gradient
    else:
        a, b = task.system.jacobians(s[:-1], u, xi, t0=t0)
        if estimator.closed_loop:
            a = _closed_loop_a(task.features, theta, s[:-1], a, b, t0, task.dt)
        jac = multi_step_jacobians(a, b, estimator.horizon)
        grad = estimator(s, u, ref, phi, jac, task.mask).gradient
    if task.control_cost is not None:
        g = 0.5 * task.control_cost.gradient(u, prev)
        term = phi.T @ g / estimator.horizon
        if task.mask is not None:
            term[~task.mask] = 0.0
        grad = grad + term.ravel()
    return grad


def _check(estimator, task, theta0, step_size):
    if not isinstance(estimator, (SignedDerivative, ModelGradient)):
        raise TypeError(
            f"estimator must be a SignedDerivative or ModelGradient, got {type(estimator).__name__}"
        )
    if not isinstance(task, TrackingTask):
        raise TypeError(
            f"task must be a TrackingTask (PGSD and the true gradient need its system, sign "
            f"matrix S and reference), got {type(task).__name__}, which has no sign matrix"
        )
    if isinstance(estimator, ModelGradient) and estimator.closed_loop:
        if not hasattr(task.features, "state_jacobian"):
            raise TypeError("closed_loop ModelGradient needs features with a state_jacobian()")
    n, m = task.system.n_states, task.system.n_controls
    if estimator.Q.shape[0] != n or estimator.R.shape[0] != m:
        raise ValueError(
            f"estimator's Q {estimator.Q.shape} and R {estimator.R.shape} do not fit the "
            f"{task.name} task's {n} states and {m} controls"
        )
    return task.check_theta(theta0, "theta0"), nonnegative(step_size, "step_size")


def run_online(
    estimator: SignedDerivative | ModelGradient,
    task: TrackingTask,
    theta0: ArrayLike,
    *,
    step_size: float,
    n_steps: int,
    seed: SeedLike = None,
    exploration: float = 0.0,
    s0: ArrayLike | None = None,
    checkpoint: str | PathLike | None = None,
    checkpoint_every: int = 500,
) -> LearningResult:
    """Receding-horizon PGSD (or true-gradient PG) along one ongoing trajectory.

    At step k: ``u_k = θᵀ φ(t_k, s_k) + exploration · ε_k``, ``s_{k+1} =
    step(t_k, s_k, u_k, ξ_k)`` (:func:`fepg.systems.closed_loop_rollout`: ξ_k, then
    ε_k); once H+1 states exist, θ ← θ − α G on the window ``s_{k+1−H} .. s_{k+1}``
    (Algorithm 1 with the latest H steps), masked entries kept at zero.

    Parameters
    ----------
    estimator : SignedDerivative or ModelGradient
        Carries S (or uses the system's exact Jacobians), Q, R and H
        (``task.signed_derivative()``, ``task.model_gradient()``).
    task : TrackingTask
        System, features, mask and control cost (e.g. :func:`fepg.tasks.arm_tracking`).
        With a control cost, the window's first control has its change measured from
        the control before the window.
    theta0 : array_like, shape (d, m)
        E.g. ``task.theta0``.
    step_size : float
        α >= 0.
    n_steps : int
        N, the length of the trajectory.
    seed : int, Generator, SeedSequence or None
        Noise of the system (ξ) and of the exploration, drawn from one generator,
        ``numpy.random.default_rng(seed)``. With ``checkpoint``: an int or SeedSequence.
    exploration : float
        Standard deviation of Gaussian noise added to the controls.
    s0 : array_like, shape (n,), optional
        Initial state; the reference's first state by default.
    checkpoint : path, optional
        ``.npz`` (appended when missing) written atomically every ``checkpoint_every``
        steps and after the last, and resumed from if it exists: the trajectory so far
        (states (k+1, n), controls (k, m), ξ (k, n_noise)), φ (k, d), θ before each step
        and the current θ (k+1, d, m), the history and the generator's state (JSON, no
        pickle). A resumed run gives the uninterrupted run's thetas, costs, states,
        controls and history bit for bit (but the wall times), also when resumed with a
        larger ``n_steps`` (N is the budget, not part of the configuration). A checkpoint
        of another configuration (task, estimator, step_size, seed, exploration, s0,
        θ₀) is refused with the settings that differ named, one of more than N steps
        too.
    checkpoint_every : int
        >= 1, steps between checkpoints (each one writes the whole run so far).

    Returns
    -------
    LearningResult
        ``costs`` (N,): C_k = e_kᵀ Q e_k + u_kᵀ R u_k (+ the control cost c_k) with the
        task's Q and R; ``tracking`` the e_kᵀ Q e_k part; ``thetas`` (N+1, d, m) θ
        before each step and after the last; ``states`` (N+1, n), ``controls`` (N, m);
        ``history`` per update (one per step from step H−1 on) with ``"step"``.

    Raises
    ------
    FloatingPointError
        If the state diverges (lower ``step_size``).
    """
    theta, step_size = _check(estimator, task, theta0, step_size)
    n_steps = count(n_steps, "n_steps")
    exploration = nonnegative(exploration, "exploration")
    every = count(checkpoint_every, "checkpoint_every")
    file = None if checkpoint is None else checkpoint_file(checkpoint, seed, generator=False)
    h, dt = estimator.horizon, task.dt
    start = task.start_state(s0)
    rng = np.random.default_rng(check_seed(seed))
    refs = task.targets(n_steps)
    policy = _RecordingPolicy(task.features, theta, n_steps)
    history = History(*_ONLINE_FIELDS)
    config, prefix = None, None
    if file is not None:
        config = json.dumps(
            {"loop": "run_online", "estimator": repr(estimator), "task": task.fingerprint(),
             "theta0": theta.tolist(), "step_size": step_size, "seed": seed_key(seed),
             "exploration": exploration, "s0": start.tolist()}, sort_keys=True
        )  # fmt: skip
        if file.exists():
            prefix = _load_online(file, config, n_steps, h, policy, history, rng, task)

    def learn(k: int, traj: Trajectory) -> None:
        if k + 1 >= h:
            w, wu = slice(k + 1 - h, k + 2), slice(k + 1 - h, k + 1)
            window = (traj.states[w], traj.controls[wu], refs[w], policy.phis[wu], traj.xi[wu])
            prev = traj.controls[k - h] if k >= h else None
            grad = _window_gradient(task, estimator, policy.theta, window, (k + 1 - h) * dt, prev)
            policy.theta = policy.theta - step_size * grad.reshape(theta.shape)
            history.append(
                rollouts=1, steps=k + 1, step=k, grad_norm=float(np.linalg.norm(grad)),
                step_size=step_size,
            )  # fmt: skip
        if file is not None and ((k + 1) % every == 0 or k + 1 == n_steps):
            _save_online(file, config, k + 1, traj, policy, history, rng)

    try:
        traj = closed_loop_rollout(
            task.system, policy, start, n_steps, seed=rng, exploration=exploration,
            on_step=learn, prefix=prefix,
        )  # fmt: skip
    except FloatingPointError as exc:
        raise FloatingPointError(f"{exc}; lower step_size") from None
    policy.thetas[-1] = policy.theta
    return LearningResult(
        thetas=policy.thetas,
        costs=task.step_costs(traj.states, traj.controls),
        history=history.arrays(),
        tracking=task.step_costs(traj.states, traj.controls, tracking=True),
        states=traj.states,
        controls=traj.controls,
    )


_ONLINE_FIELDS = ("rollouts", "steps", "step", "grad_norm", "step_size")


def _save_online(file, config, k, traj, policy, history, rng) -> None:
    """The checkpoint after step k − 1: the first k steps, θ, the history, the generator."""
    records = history.arrays()
    meta = {"config": config, "steps": k, "rng": rng.bit_generator.state,
            "history": list(records)}  # fmt: skip
    arrays = {
        "states": traj.states[: k + 1], "controls": traj.controls[:k], "xi": traj.xi[:k],
        "phis": policy.phis[:k], "thetas": np.concatenate([policy.thetas[:k], [policy.theta]]),
        **{f"history/{name}": v for name, v in records.items()},
    }  # fmt: skip
    write_checkpoint(file, meta, arrays)


def _load_online(file, config, n_steps, h, policy, history, rng, task) -> Trajectory:
    """Restore a checkpoint of this configuration into the policy, the history and the
    generator; the trajectory so far (the rollout's ``prefix``)."""
    data, meta = read_checkpoint(
        file, config, "another task, estimator, step_size, seed, exploration, s0 or theta0"
    )
    try:
        k = int(meta["steps"])
        d, m = policy.thetas.shape[1:]
        n, q = task.system.n_states, task.system.n_noise
        shapes = {"states": (k + 1, n), "controls": (k, m), "xi": (k, q), "phis": (k, d),
                  "thetas": (k + 1, d, m)}  # fmt: skip
        arrays = {}
        for name, shape in shapes.items():
            a = np.asarray(data[name], dtype=float)
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise ValueError(f"{name} must hold finite numbers of shape {shape}, got {a.shape}")
            arrays[name] = a
        columns = history_columns(data, meta["history"], max(0, k + 1 - h))
        if "seconds" not in columns:
            raise KeyError("history/seconds")
        restore_generator(rng, meta["rng"])
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(f"checkpoint {file} is damaged: {exc!r}") from None
    if k > n_steps:
        raise ValueError(
            f"checkpoint {file} holds {k} steps, more than n_steps = {n_steps}: resume it with "
            f"n_steps >= {k}"
        )
    policy.k = k
    policy.phis[:k], policy.thetas[:k] = arrays["phis"], arrays["thetas"][:k]
    policy.theta = arrays["thetas"][k]
    history.restore(columns)
    return Trajectory(arrays["states"], arrays["controls"], arrays["xi"])


def run_episodic(
    estimator: SignedDerivative | ModelGradient,
    task: TrackingTask,
    theta0: ArrayLike,
    *,
    step_size: float,
    n_updates: int,
    episode_steps: int,
    seed: SeedLike = None,
    exploration: float = 0.0,
    s0: ArrayLike | None = None,
) -> LearningResult:
    """Episodic PGSD: roll out a whole episode with θ fixed, then one update.

    The gradient of an episode is the estimator's over the full trajectory (horizon
    sums truncated at its end); every episode starts at ``s0``, t = 0.

    Parameters
    ----------
    estimator : SignedDerivative or ModelGradient
        As :func:`run_online` (the control cost: over the whole episode, u_0 without a
        change term).
    task : TrackingTask
        As :func:`run_online`.
    theta0 : array_like, shape (d, m)
        As :func:`run_online`.
    step_size : float
        As :func:`run_online`.
    n_updates : int
        U, one per episode.
    episode_steps : int
        L, steps per episode.
    seed : int, Generator, SeedSequence or None
        As :func:`run_online`.
    exploration : float
        As :func:`run_online`.
    s0 : array_like, shape (n,), optional
        As :func:`run_online`.

    Returns
    -------
    LearningResult
        ``costs`` (U,): mean step cost of each episode (with the control cost);
        ``tracking`` its state part; ``thetas`` (U+1, d, m); ``states`` and ``controls``
        of the last episode.
    """
    theta, step_size = _check(estimator, task, theta0, step_size)
    n_updates, steps = count(n_updates, "n_updates"), count(episode_steps, "episode_steps")
    s_init = task.start_state(s0)
    rng = np.random.default_rng(check_seed(seed))
    refs = task.targets(steps)
    thetas = [theta]
    costs, tracking = np.empty(n_updates), np.empty(n_updates)
    history = History("rollouts", "steps", "grad_norm", "step_size")
    for e in range(n_updates):
        policy = _RecordingPolicy(task.features, theta, steps)
        try:
            traj = closed_loop_rollout(
                task.system, policy, s_init, steps, seed=rng, exploration=exploration
            )
        except FloatingPointError as exc:
            raise FloatingPointError(f"{exc} in episode {e}; lower step_size") from None
        costs[e] = task.step_costs(traj.states, traj.controls).mean()
        tracking[e] = task.step_costs(traj.states, traj.controls, tracking=True).mean()
        window = (traj.states, traj.controls, refs, policy.phis, traj.xi)
        grad = _window_gradient(task, estimator, theta, window, 0.0)
        theta = theta - step_size * grad.reshape(theta.shape)
        thetas.append(theta)
        history.append(
            rollouts=e + 1, steps=(e + 1) * steps, grad_norm=float(np.linalg.norm(grad)),
            step_size=step_size,
        )  # fmt: skip
    return LearningResult(
        thetas=np.array(thetas),
        costs=costs,
        history=history.arrays(),
        tracking=tracking,
        states=traj.states,
        controls=traj.controls,
    )
