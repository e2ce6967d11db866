"""PGSD and the true gradient as learners: receding-horizon updates and one per episode.

Both learners (:class:`RecedingHorizon`, :class:`EpisodeGradient`, run by
:func:`fepg.train.run_online`) take a :class:`fepg.tasks.TrackingTask` (system, features,
Q, R, mask and an optional control cost) and an estimator, :class:`fepg.gradients.SignedDerivative`
(PGSD) or :class:`fepg.gradients.ModelGradient` (the true gradient from the system's
exact Jacobians). The control cost's gradient w.r.t. each u_t is exact (it needs no
model), so it is added, halved like the quadratic terms of
:func:`fepg.gradients.control_gradients`, to ``∇_{u_t} J`` of either estimator::

    G ← G + (1/H) Σ_t φ(t, s_t) (½ ∂c/∂u_t)ᵀ         (masked entries stay zero)

Only the direct dependence of the control cost on u_t is differentiated (as for the
``R u_t`` term of PGSD), not its dependence through later states and the policy.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.gradients import ModelGradient, SignedDerivative
from fepg.sde.checks import count, nonnegative
from fepg.systems import Trajectory, closed_loop_rollout, multi_step_jacobians
from fepg.tasks import TrackingTask

from ._result import Halt

__all__ = ["EpisodeGradient", "RecedingHorizon"]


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
        # entries past the window's end are never read: 0 there, so one check covers the rest
        jac = multi_step_jacobians(a, b, estimator.horizon, fill=0.0)
        if not np.isfinite(jac).all():
            # the trajectory has run away (a step size too large): a divergence, not bad input
            raise FloatingPointError(
                f"the Jacobians of the window starting at t = {t0:.6g} overflowed to NaN or inf "
                "(the trajectory diverged)"
            )
        grad = estimator(s, u, ref, phi, jac, task.mask).gradient
    if task.control_cost is not None:
        g = 0.5 * task.control_cost.gradient(u, prev)
        term = phi.T @ g / estimator.horizon
        if task.mask is not None:
            term[~task.mask] = 0.0
        grad = grad + term.ravel()
    return grad


def _check(estimator, task, theta0):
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
    return task.check_theta(theta0, "theta0")


def _window_estimator(estimator: object) -> SignedDerivative | ModelGradient:
    """The estimator of a PGSD learner, checked: a SignedDerivative or ModelGradient."""
    if not isinstance(estimator, (SignedDerivative, ModelGradient)):
        raise TypeError(
            f"estimator must be a SignedDerivative or ModelGradient, got {type(estimator).__name__}"
        )
    return estimator


class RecedingHorizon:
    """PGSD (or the true gradient) along one ongoing trajectory, updating at every step.

    At step k: ``u_k = θᵀ φ(t_k, s_k) + exploration · ε_k``, ``s_{k+1} =
    step(t_k, s_k, u_k, ξ_k)`` (:func:`fepg.systems.closed_loop_rollout`: ξ_k, then
    ε_k); once H+1 states exist, θ ← θ − α G on the window ``s_{k+1−H} .. s_{k+1}``
    (Algorithm 1 with the latest H steps), masked entries kept at zero. With a control
    cost, the window's first control has its change measured from the control before the
    window. Run it with :func:`fepg.train.run_online` (``n_steps``: the trajectory's
    length N); it can be checkpointed mid-trajectory.

    Parameters
    ----------
    estimator : SignedDerivative or ModelGradient
        Carries S (or uses the system's exact Jacobians), Q, R and H
        (``task.signed_derivative()``, ``task.model_gradient()``).
    step_size : float
        α >= 0.
    exploration : float
        Standard deviation of Gaussian noise added to the controls; default 0.
    s0 : array_like, shape (n,), optional
        Initial state; the reference's first state by default.

    Notes
    -----
    The result's ``costs`` (N,) are C_k = e_kᵀ Q e_k + u_kᵀ R u_k (+ the control cost c_k)
    with the task's Q and R; ``tracking`` the e_kᵀ Q e_k part; ``thetas`` (N+1, d, m) θ
    before each step and after the last; ``states`` (N+1, n), ``controls`` (N, m); the
    history has one record per update (one per step from step H−1 on) with ``"step"``.
    """

    fields = ("rollouts", "steps", "step", "grad_norm", "step_size")

    def __init__(
        self,
        estimator: SignedDerivative | ModelGradient,
        *,
        step_size: float,
        exploration: float = 0.0,
        s0: ArrayLike | None = None,
    ) -> None:
        self.estimator = _window_estimator(estimator)
        self.step_size = nonnegative(step_size, "step_size")
        self.exploration = nonnegative(exploration, "exploration")
        self.s0 = None if s0 is None else np.array(s0, dtype=float)
        self.steps_done = 0

    def __repr__(self) -> str:
        s0 = None if self.s0 is None else self.s0.tolist()
        return (
            f"RecedingHorizon({self.estimator!r}, step_size={self.step_size}, "
            f"exploration={self.exploration}, s0={s0})"
        )

    def begin(self, task: TrackingTask, theta0: ArrayLike, n_steps: int, rng) -> None:
        """Check the fit and set up a trajectory of ``n_steps`` steps.

        Parameters
        ----------
        task : TrackingTask
            System, features, mask and control cost (e.g. :func:`fepg.tasks.arm_tracking`).
        theta0 : array_like, shape (d, m)
            E.g. ``task.theta0``.
        n_steps : int
            N, the length of the trajectory.
        rng : numpy.random.Generator
            The source of ξ and ε.
        """
        theta = _check(self.estimator, task, theta0)
        h = self.estimator.horizon
        if n_steps < h:
            raise ValueError(
                f"n_steps: the first update of RecedingHorizon needs H = {h} steps, got "
                f"n_steps = {n_steps}"
            )
        self.task, self.rng, self.n_steps = task, rng, n_steps
        self.theta_shape = theta.shape
        self.start = task.start_state(self.s0)
        self.refs = task.targets(n_steps)
        self.policy = _RecordingPolicy(task.features, theta, n_steps)
        self.policy.thetas[0] = theta
        self.prefix: Trajectory | None = None
        self.traj: Trajectory | None = None
        self.steps_done = 0

    def state(self) -> dict:
        """The trajectory so far: ``states`` (k+1, n), ``controls`` (k, m), ``xi``
        (k, n_noise), ``phis`` (k, d) and ``step_thetas`` (k+1, d, m).

        Returns
        -------
        dict
        """
        k, traj = self.steps_done, self.traj
        if traj is None:
            traj = self.prefix if self.prefix is not None else Trajectory(
                self.start[None], np.empty((0, self.task.system.n_controls)),
                np.empty((0, self.task.system.n_noise)),
            )  # fmt: skip
        return {"states": np.array(traj.states[: k + 1]), "controls": np.array(traj.controls[:k]),
                "xi": np.array(traj.xi[:k]), "phis": self.policy.phis[:k].copy(),
                "step_thetas": self._step_thetas()}  # fmt: skip

    def _step_thetas(self) -> NDArray[np.float64]:
        """θ before each of the k steps done and after the last, (k+1, d, m)."""
        k = self.steps_done
        return np.concatenate([self.policy.thetas[:k], [self.policy.theta]])

    @property
    def theta(self) -> NDArray[np.float64]:
        """The current θ, shape (d, m) (a copy)."""
        return np.array(self.policy.theta)

    def load_state(self, state: dict) -> None:
        """Continue from a :meth:`state` (with ``"steps"`` k).

        Parameters
        ----------
        state : dict
            From :meth:`state`, and the checkpoint's θ so far.
        """
        k = int(state["steps"])
        d, m = self.theta_shape
        n, q = self.task.system.n_states, self.task.system.n_noise
        shapes = {"states": (k + 1, n), "controls": (k, m), "xi": (k, q), "phis": (k, d),
                  "step_thetas": (k + 1, d, m)}  # fmt: skip
        arrays = {}
        for name, shape in shapes.items():
            a = np.asarray(state[name], dtype=float)
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise ValueError(f"{name} must hold finite numbers of shape {shape}, got {a.shape}")
            arrays[name] = a
        h, steps = self.estimator.horizon, arrays["step_thetas"]
        per_update = np.concatenate([steps[:1], steps[h : k + 1]])
        thetas = np.asarray(state["thetas"], dtype=float)
        if thetas.shape != per_update.shape or not np.array_equal(thetas, per_update):
            raise ValueError("thetas disagree with state/step_thetas at the updates")
        policy = self.policy
        policy.k = k
        policy.phis[:k], policy.thetas[:k] = arrays["phis"], arrays["step_thetas"][:k]
        policy.theta = arrays["step_thetas"][k]
        self.prefix = Trajectory(arrays["states"], arrays["controls"], arrays["xi"])
        self.steps_done = k

    def run(self, report) -> None:
        """Roll the trajectory out to N steps, updating θ at every step from H − 1 on.

        Parameters
        ----------
        report : callable
            ``report(record) -> bool`` after every update; True stops.
        """
        task, estimator, policy = self.task, self.estimator, self.policy
        h, dt, refs = estimator.horizon, task.dt, self.refs
        shape = self.theta_shape

        def learn(k: int, traj: Trajectory) -> None:
            self.traj, self.steps_done = traj, k + 1
            if k + 1 >= h:
                w, wu = slice(k + 1 - h, k + 2), slice(k + 1 - h, k + 1)
                window = (traj.states[w], traj.controls[wu], refs[w], policy.phis[wu], traj.xi[wu])
                prev = traj.controls[k - h] if k >= h else None
                grad = _window_gradient(
                    task, estimator, policy.theta, window, (k + 1 - h) * dt, prev
                )
                new = policy.theta - self.step_size * grad.reshape(shape)
                if not np.all(np.isfinite(new)):
                    raise FloatingPointError(f"the update at step {k} made θ NaN or inf")
                policy.theta = new
                norm = float(np.linalg.norm(grad))
                record = {"rollouts": 1, "steps": k + 1, "step": k, "grad_norm": norm,
                          "step_size": self.step_size}  # fmt: skip
                if report(record):
                    raise Halt

        if self.steps_done >= self.n_steps:
            return
        try:
            closed_loop_rollout(
                task.system, policy, self.start, self.n_steps, seed=self.rng,
                exploration=self.exploration, on_step=learn, prefix=self.prefix,
            )  # fmt: skip
        except Halt:
            pass
        except FloatingPointError as exc:
            raise FloatingPointError(f"{exc}; lower step_size") from None

    def outcome(self) -> dict:
        """The trajectory so far as :class:`fepg.train.LearningResult` fields.

        Returns
        -------
        dict
        """
        k, h = self.steps_done, self.estimator.horizon
        s = self.state()
        steps = s["step_thetas"]
        step_costs = self.task.step_costs(s["states"], s["controls"]) if k else np.empty(0)
        step_tracking = (self.task.step_costs(s["states"], s["controls"], tracking=True)
                         if k else np.empty(0))  # fmt: skip
        # update u (from step H−1 on) is the one at step H−1+u: θ after it is θ before the
        # next step, and its cost is the step's C_k
        return {"thetas": np.concatenate([steps[:1], steps[h : k + 1]]),
                "costs": step_costs[h - 1 :], "tracking": step_tracking[h - 1 :],
                "states": s["states"], "controls": s["controls"],
                "history": {"step_costs": step_costs, "step_tracking": step_tracking,
                            "step_thetas": steps}}  # fmt: skip


class EpisodeGradient:
    """PGSD (or the true gradient) with one update per episode: θ fixed within each.

    Each episode of L steps starts at ``s0``, t = 0, and its gradient is the estimator's
    over the whole trajectory (horizon sums truncated at its end; the control cost over
    the whole episode, u_0 without a change term). Run it with
    :func:`fepg.train.run_online`: ``n_steps`` = U · L for U updates.

    Parameters
    ----------
    estimator : SignedDerivative or ModelGradient
        As :class:`RecedingHorizon`.
    step_size : float
        α >= 0.
    episode_steps : int
        L, steps per episode.
    exploration : float
        As :class:`RecedingHorizon`.
    s0 : array_like, shape (n,), optional
        As :class:`RecedingHorizon`.

    Notes
    -----
    The result's ``costs`` (U,) are the mean step cost of each episode (with the control
    cost), ``tracking`` their state part, ``thetas`` (U+1, d, m), ``states`` and
    ``controls`` those of the last episode.
    """

    fields = ("rollouts", "steps", "grad_norm", "step_size")

    def __init__(
        self,
        estimator: SignedDerivative | ModelGradient,
        *,
        step_size: float,
        episode_steps: int,
        exploration: float = 0.0,
        s0: ArrayLike | None = None,
    ) -> None:
        self.estimator = _window_estimator(estimator)
        self.step_size = nonnegative(step_size, "step_size")
        self.episode_steps = count(episode_steps, "episode_steps")
        self.exploration = nonnegative(exploration, "exploration")
        self.s0 = None if s0 is None else np.array(s0, dtype=float)
        self.steps_done = 0

    def __repr__(self) -> str:
        return (
            f"EpisodeGradient({self.estimator!r}, step_size={self.step_size}, "
            f"episode_steps={self.episode_steps}, exploration={self.exploration})"
        )

    def begin(self, task: TrackingTask, theta0: ArrayLike, n_steps: int, rng) -> None:
        """Check the fit and set up ``n_steps // episode_steps`` episodes.

        Parameters
        ----------
        task : TrackingTask
            As :class:`RecedingHorizon`.
        theta0 : array_like, shape (d, m)
            E.g. ``task.theta0``.
        n_steps : int
            The budget: at least one episode.
        rng : numpy.random.Generator
            The source of ξ and ε.
        """
        theta = _check(self.estimator, task, theta0)
        if n_steps < self.episode_steps:
            raise ValueError(
                f"n_steps: one update of EpisodeGradient needs an episode of "
                f"{self.episode_steps} steps, got n_steps = {n_steps}"
            )
        self.task, self.rng = task, rng
        self.theta_shape = theta.shape
        self.n_updates = n_steps // self.episode_steps
        self.start = task.start_state(self.s0)
        self.refs = task.targets(self.episode_steps)
        self.thetas, self.costs, self.tracking = [theta], [], []
        self.traj: Trajectory | None = None
        self.steps_done = 0

    def run(self, report) -> None:
        """Run the episodes, one update after each.

        Parameters
        ----------
        report : callable
            ``report(record) -> bool`` after every update; True stops.
        """
        task, steps = self.task, self.episode_steps
        for e in range(len(self.costs), self.n_updates):
            theta = self.thetas[-1]
            policy = _RecordingPolicy(task.features, theta, steps)
            try:
                traj = closed_loop_rollout(
                    task.system, policy, self.start, steps, seed=self.rng,
                    exploration=self.exploration,
                )  # fmt: skip
            except FloatingPointError as exc:
                raise FloatingPointError(f"{exc} in episode {e}; lower step_size") from None
            self.costs.append(task.step_costs(traj.states, traj.controls).mean())
            self.tracking.append(task.step_costs(traj.states, traj.controls, tracking=True).mean())
            window = (traj.states, traj.controls, self.refs, policy.phis, traj.xi)
            grad = _window_gradient(task, self.estimator, theta, window, 0.0)
            self.thetas.append(theta - self.step_size * grad.reshape(theta.shape))
            self.traj, self.steps_done = traj, (e + 1) * steps
            norm = float(np.linalg.norm(grad))
            record = {"rollouts": e + 1, "steps": (e + 1) * steps, "grad_norm": norm,
                      "step_size": self.step_size}  # fmt: skip
            if report(record):
                return

    @property
    def theta(self) -> NDArray[np.float64]:
        """The current θ, shape (d, m) (a copy)."""
        return np.array(self.thetas[-1])

    def outcome(self) -> dict:
        """The episodes so far as :class:`fepg.train.LearningResult` fields.

        Returns
        -------
        dict
        """
        traj = self.traj
        return {"thetas": np.array(self.thetas), "costs": np.array(self.costs, dtype=float),
                "tracking": np.array(self.tracking, dtype=float),
                "states": None if traj is None else traj.states,
                "controls": None if traj is None else traj.controls}  # fmt: skip
