"""REINFORCE with Gaussian parameter noise: the PGSD paper's comparator on the arm (§IV-A).

The policy is the linear ``u = θᵀ φ(t, s)`` of :class:`fepg.train.RecedingHorizon`. As in the
paper ("for algorithms that require a stochastic policy, we added Gaussian
noise to the parameters"), exploration perturbs the *parameters*, once per
episode: episode i runs ``θ_i = θ + σ ε_i``, ``ε_i ~ N(0, I)`` of shape (d, m),
for L steps and costs ``J_i = Σ_{t=0}^{L−1} C(s_{t+1}, u_t)`` with
``C(s, u) = (s − s*)ᵀ Q (s − s*) + uᵀ R u`` (each control is charged the state it
leads to, so the last control counts too). The REINFORCE / likelihood-ratio
estimate of ``∇_θ E_ε[J(θ + σ ε)]`` is :class:`fepg.gradients.LikelihoodRatio` with the
score ε_i / σ of N(θ, σ²I) at θ_i (:func:`fepg.gradients.parameter_noise_score`):

    ĝ = 1/(K σ) Σ_i (J_i − b_i) ε_i,    b_i = mean_{j≠i} J_j  (``"leave_one_out"``),

unbiased because b_i does not depend on ε_i. For a J quadratic in θ the smoothed
objective differs from J by a constant, so ĝ is then unbiased for the exact ∇J(θ)
(tested in closed form). Parameter noise rather than per-step action noise is the paper's choice and
keeps the score's variance independent of the episode length.

:class:`Reinforce` steps ``θ ← θ − α ĝ`` in two modes:

- ``resets=False`` ("without resets"): every episode starts at the lap start
  ``s0`` at t = 0 and lasts ``episode_steps`` (one lap by default).
- ``resets=True`` ("with resets", the advantage the paper grants REINFORCE: the
  ability to reset to previous states observed along the trajectory): an
  ongoing *nominal* trajectory runs the current θ without parameter noise; at
  update j it is at state ``s_j`` at time ``t_j``, the K perturbed episodes of
  L = ``episode_steps`` steps all restart from ``(s_j, t_j)`` (the reference
  time-shifted to ``t_j``, periodic over the lap), and the nominal trajectory
  advances the same L steps. Every episode of an update sharing its start state
  keeps the baseline meaningful.

In both modes a nominal (noise-free-parameter) rollout runs alongside the K
episodes in the same batched ``system.step`` call, so an update consumes K + 1
rollouts of L steps. Its costs are the learning curve: without resets, the mean
step cost of each update's nominal rollout; with resets, the per-step cost of the
ongoing nominal trajectory, which the result keeps whole.

:class:`OnlineReinforce` is REINFORCE on one ongoing trajectory with no resets
and no simulator at all, the setting of the online PGSD loop: the K episodes of an
update are K consecutive L-step pieces of the single trajectory, each run with its
own perturbed θ_i and starting where the previous one ended. Its learning curve is
the per-step cost of that trajectory, on the same time axis as :class:`RecedingHorizon`.
The episodes of an update start from different states, so the baseline removes
less of J_i's variance: this is what the resets buy.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.gradients import GradientEstimate, LikelihoodRatio, parameter_noise_score, step_costs
from fepg.sde import SeedLike
from fepg.sde.checks import count, finite, flag, nonnegative, positive
from fepg.sde.checks import seed as check_seed
from fepg.systems import closed_loop_rollout
from fepg.tasks import TrackingTask

__all__ = ["OnlineReinforce", "Reinforce", "reinforce_gradient"]


def _check(estimator, task, theta, exploration, n_rollouts, name="theta"):
    if not isinstance(estimator, LikelihoodRatio):
        raise TypeError(f"estimator must be a LikelihoodRatio, got {type(estimator).__name__}")
    if not isinstance(task, TrackingTask):
        raise TypeError(f"task must be a TrackingTask, got {type(task).__name__}")
    if task.control_cost is not None:
        raise ValueError(
            f"the {task.name} task has a control cost, which the REINFORCE loops do not charge "
            "(their episode cost is the quadratic C(s, u) only); build the task without one"
        )
    return (
        task.check_theta(theta, name),
        positive(exploration, "exploration"),
        count(n_rollouts, "n_rollouts", minimum=2),
    )


def _parameter_noise(rng, task, shape):
    """ε ~ N(0, I) of the given shape, zero on the entries the task's mask fixes at zero."""
    eps = rng.standard_normal(shape)
    if task.mask is not None:
        eps[..., ~task.mask] = 0.0
    return eps


def _rollouts(task, thetas, s0, t0, n_steps, rng, common_noise):
    """K closed-loop rollouts of ``u = θ_iᵀ φ(t, s)`` as one batch: thetas (K, d, m), s0 (n,)."""
    start = np.broadcast_to(s0, (thetas.shape[0], s0.shape[0]))
    return closed_loop_rollout(
        task.system, task.policy(thetas), start, n_steps, seed=rng, t0=t0,
        common_noise=common_noise,
    )  # fmt: skip


def _episode_costs(task, states, controls, t0):
    """``J_i = Σ_t C(s_{t+1}, u_t)``: states (K, L+1, n), controls (K, L, m) -> (K,)."""
    k, steps, m = controls.shape
    n = states.shape[-1]
    refs = task.targets(steps, t0)
    c = step_costs(
        states[:, 1:].reshape(-1, n), controls.reshape(-1, m), np.tile(refs[1:], (k, 1)),
        task.Q, task.R,
    )  # fmt: skip
    return c.reshape(k, steps).sum(axis=1)


def reinforce_gradient(
    estimator: LikelihoodRatio,
    task: TrackingTask,
    theta: ArrayLike,
    *,
    exploration: float,
    n_rollouts: int,
    episode_steps: int,
    seed: SeedLike = None,
    s0: ArrayLike | None = None,
    t0: float = 0.0,
    common_noise: bool = False,
) -> GradientEstimate:
    """One REINFORCE estimate: K perturbed episodes of L steps from ``(s0, t0)``.

    Parameters
    ----------
    estimator : LikelihoodRatio
        Its baseline is used (``LikelihoodRatio()``: leave-one-out).
    task : TrackingTask
        System, features (with the reference) and the cost's Q and R.
    theta : array_like, shape (d, m)
    exploration : float
        σ > 0, the standard deviation of the parameter noise.
    n_rollouts : int
        K >= 2 episodes.
    episode_steps : int
        L, steps per episode.
    seed : int, Generator, SeedSequence or None
        Draws ε (K, d, m) first, then the system noise ξ step by step.
    s0 : array_like, shape (n,), optional
        Start state; ``task.s0`` by default.
    t0 : float
        Start time (the reference is read at ``t0 + k dt``).
    common_noise : bool
        Give all K episodes the same ξ (common random numbers; lower variance,
        not available on a real robot).

    Returns
    -------
    GradientEstimate
        ``gradient.reshape(d, m)`` is ĝ; ``per_sample`` (K, d m) the terms
        ``(J_i − b_i) ε_i / σ``; ``value`` the mean episode cost.
    """
    th, sig, k = _check(estimator, task, theta, exploration, n_rollouts)
    steps = count(episode_steps, "episode_steps")
    t0 = finite(t0, "t0")
    s = task.start_state(s0)
    rng = np.random.default_rng(check_seed(seed))
    eps = _parameter_noise(rng, task, (k, *th.shape))
    try:
        traj = _rollouts(task, th + sig * eps, s, float(t0), steps, rng, common_noise)
    except FloatingPointError as exc:
        raise FloatingPointError(
            f"a perturbed episode diverged ({exc}); lower exploration"
        ) from None
    costs = _episode_costs(task, traj.states, traj.controls, float(t0))
    return estimator(costs, parameter_noise_score(eps, sig))


class Reinforce:
    """REINFORCE with parameter noise: θ ← θ − α ĝ once per K episodes (module docstring).

    The reference is the one carried by the task's features (``targets(t)``). Each update
    rolls out K perturbed episodes and the nominal θ alongside, K + 1 rollouts of L steps
    in one batch; run it with :func:`fepg.train.run_online`, whose ``n_steps`` counts
    every simulated step: U updates need U (K + 1) L.

    Parameters
    ----------
    estimator : LikelihoodRatio
        The estimator of ĝ from the episode costs (its baseline).
    step_size : float
        α >= 0 (ĝ is of a *summed* episode cost, so α scales like 1/L).
    exploration : float
        σ > 0, the parameter noise.
    n_rollouts : int
        K >= 2 perturbed episodes per update; default 10.
    episode_steps : int, optional
        L; one lap (``task.lap_steps``) by default.
    resets : bool
        True: episodes restart from the current state of the ongoing nominal
        trajectory at its current (time-shifted) reference time; False: every
        episode starts at ``s0``, t = 0.
    common_noise : bool
        All K + 1 rollouts of an update share ξ.
    s0 : array_like, shape (n,), optional
        Lap start; ``task.s0`` by default.

    Notes
    -----
    Per update: ε (K, d, m), then ξ of the K + 1 rollouts step by step. Without resets
    the result's ``costs`` and ``tracking`` (U,) are the mean step cost
    ``C_k = e_kᵀ Q e_k + u_kᵀ R u_k`` (k = 0 .. L − 1, as :class:`EpisodeGradient`) of the
    nominal rollout of θ at each update, ``states`` (L+1, n) and ``controls`` (L, m) the
    last nominal rollout. With resets: ``costs`` and ``tracking`` (U L,) per step of the
    ongoing nominal trajectory, ``states`` (U L + 1, n) and ``controls`` (U L, m) all of it.
    The history adds ``"cost"`` (the nominal mean step cost), ``"tracking"``,
    ``"episode_costs"`` (U, K) the J_i and ``"start_time"`` (U,).
    """

    fields = ("rollouts", "steps", "cost", "tracking", "grad_norm", "step_size")

    def __init__(
        self,
        estimator: LikelihoodRatio,
        *,
        step_size: float,
        exploration: float,
        n_rollouts: int = 10,
        episode_steps: int | None = None,
        resets: bool = False,
        common_noise: bool = False,
        s0: ArrayLike | None = None,
    ) -> None:
        if not isinstance(estimator, LikelihoodRatio):
            raise TypeError(f"estimator must be a LikelihoodRatio, got {type(estimator).__name__}")
        self.estimator = estimator
        self.step_size = nonnegative(step_size, "step_size")
        self.exploration = positive(exploration, "exploration")
        self.n_rollouts = count(n_rollouts, "n_rollouts", minimum=2)
        self.episode_steps = (
            None if episode_steps is None else count(episode_steps, "episode_steps")
        )
        self.resets, self.common_noise = flag(resets, "resets"), flag(common_noise, "common_noise")
        self.s0 = None if s0 is None else np.array(s0, dtype=float)
        self.steps_done = 0

    def __repr__(self) -> str:
        return (
            f"Reinforce({self.estimator!r}, step_size={self.step_size}, "
            f"exploration={self.exploration}, n_rollouts={self.n_rollouts}, "
            f"episode_steps={self.episode_steps}, resets={self.resets}, "
            f"common_noise={self.common_noise})"
        )

    def begin(self, task: TrackingTask, theta0: ArrayLike, n_steps: int, rng) -> None:
        """Check the fit and set up the updates the budget buys.

        Parameters
        ----------
        task : TrackingTask
            Without a control cost.
        theta0 : array_like, shape (d, m)
            The start.
        n_steps : int
            The budget, at least one update's (K + 1) L steps.
        rng : numpy.random.Generator
            The source of ε and ξ.
        """
        theta, _, k = _check(
            self.estimator, task, theta0, self.exploration, self.n_rollouts, "theta0"
        )
        steps = count(
            task.lap_steps if self.episode_steps is None else self.episode_steps, "episode_steps"
        )
        per = (k + 1) * steps
        if n_steps < per:
            raise ValueError(
                f"n_steps: one update of Reinforce needs (n_rollouts + 1) * episode_steps = "
                f"{per} steps, got n_steps = {n_steps}"
            )
        self.task, self.rng, self.steps, self.n_updates = task, rng, steps, n_steps // per
        self.theta_shape = theta.shape
        self.s, self.t = task.start_state(self.s0), 0.0
        self.thetas, self.episode_costs, self.starts, self.segments = [theta], [], [], []
        self.steps_done = 0

    def run(self, report) -> None:
        """Make the updates.

        Parameters
        ----------
        report : callable
            ``report(record) -> bool`` after every update; True stops.
        """
        task, k, sig, steps = self.task, self.n_rollouts, self.exploration, self.steps
        for j in range(len(self.segments), self.n_updates):
            theta = self.thetas[-1]
            eps = _parameter_noise(self.rng, task, (k, *theta.shape))
            batch = np.concatenate([theta[None], theta + sig * eps])
            try:
                traj = _rollouts(task, batch, self.s, self.t, steps, self.rng, self.common_noise)
            except FloatingPointError as exc:
                raise FloatingPointError(
                    f"a rollout diverged at update {j} ({exc}); lower step_size or exploration"
                ) from None
            nominal = (traj.states[0], traj.controls[0])
            cost = task.step_costs(*nominal, self.t)
            tracking = task.step_costs(*nominal, self.t, tracking=True)
            self.segments.append((nominal, cost, tracking))
            self.starts.append(self.t)
            self.episode_costs.append(
                _episode_costs(task, traj.states[1:], traj.controls[1:], self.t)
            )
            grad = self.estimator(self.episode_costs[-1], parameter_noise_score(eps, sig)).gradient
            self.thetas.append(theta - self.step_size * grad.reshape(theta.shape))
            if self.resets:
                self.s, self.t = traj.states[0, -1], self.t + steps * task.dt
            self.steps_done = (j + 1) * (k + 1) * steps
            record = {
                "rollouts": (j + 1) * (k + 1),
                "steps": self.steps_done,
                "cost": cost.mean(),
                "tracking": tracking.mean(),
                "grad_norm": float(np.linalg.norm(grad)),
                "step_size": self.step_size,
            }
            if report(record):
                return

    @property
    def theta(self) -> NDArray[np.float64]:
        """The current θ, shape (d, m) (a copy)."""
        return np.array(self.thetas[-1])

    def outcome(self) -> dict:
        """The updates so far as :class:`fepg.train.LearningResult` fields.

        Returns
        -------
        dict
        """
        segs, k = self.segments, self.n_rollouts
        extra = {
            "episode_costs": np.array(self.episode_costs).reshape(-1, k),
            "start_time": np.array(self.starts, dtype=float),
        }
        out = {"thetas": np.array(self.thetas), "history": extra}
        if not segs:
            return {**out, "costs": np.empty(0), "tracking": np.empty(0)}
        costs = np.array([seg[1].mean() for seg in segs])
        tracking = np.array([seg[2].mean() for seg in segs])
        if self.resets:  # the nominal trajectory goes on: its per-step curves too
            states = np.concatenate([segs[0][0][0][:1]] + [seg[0][0][1:] for seg in segs])
            extra["step_costs"] = np.concatenate([seg[1] for seg in segs])
            extra["step_tracking"] = np.concatenate([seg[2] for seg in segs])
            controls = np.concatenate([seg[0][1] for seg in segs])
            return {**out, "costs": costs, "tracking": tracking, "states": states,
                    "controls": controls}  # fmt: skip
        return {
            **out,
            "costs": np.array([seg[1].mean() for seg in segs]),
            "tracking": np.array([seg[2].mean() for seg in segs]),
            "states": segs[-1][0][0],
            "controls": segs[-1][0][1],
        }


class OnlineReinforce:
    """REINFORCE without resets along one ongoing trajectory (the online PGSD setting).

    The trajectory is cut into episodes of L steps; episode i runs ``θ + σ ε_i`` from
    wherever episode i − 1 ended, and after every K episodes ``θ ← θ − α ĝ``. Every step
    is a real step of the one system: nothing is restarted or simulated on the side.
    Run it with :func:`fepg.train.run_online` (``n_steps``: the trajectory's length N; a
    last, incomplete update is not applied).

    Parameters
    ----------
    estimator : LikelihoodRatio
        As :class:`Reinforce`.
    step_size : float
        As :class:`Reinforce`.
    exploration : float
        As :class:`Reinforce`.
    n_rollouts : int
        K >= 2 episodes per update; default 8.
    episode_steps : int
        L, steps per episode; default 50.
    s0 : array_like, shape (n,), optional
        Initial state; ``task.s0`` by default.

    Notes
    -----
    Per episode: ε_i (d, m), then ξ step by step. The result's ``costs`` and
    ``tracking`` (N,) are the per-step cost ``C_k`` of the trajectory (k = 0 .. N − 1, the
    convention of :class:`RecedingHorizon`); ``thetas`` (U+1, d, m) the unperturbed θ
    before each update and after the last; ``states`` (N+1, n) and ``controls`` (N, m) the
    whole trajectory; the history adds ``"episode_costs"`` (U, K) and ``"start_time"`` (U,).
    """

    fields = ("rollouts", "steps", "grad_norm", "step_size")

    def __init__(
        self,
        estimator: LikelihoodRatio,
        *,
        step_size: float,
        exploration: float,
        n_rollouts: int = 8,
        episode_steps: int = 50,
        s0: ArrayLike | None = None,
    ) -> None:
        if not isinstance(estimator, LikelihoodRatio):
            raise TypeError(f"estimator must be a LikelihoodRatio, got {type(estimator).__name__}")
        self.estimator = estimator
        self.step_size = nonnegative(step_size, "step_size")
        self.exploration = positive(exploration, "exploration")
        self.n_rollouts = count(n_rollouts, "n_rollouts", minimum=2)
        self.episode_steps = count(episode_steps, "episode_steps")
        self.s0 = None if s0 is None else np.array(s0, dtype=float)
        self.steps_done = 0

    def __repr__(self) -> str:
        return (
            f"OnlineReinforce({self.estimator!r}, step_size={self.step_size}, "
            f"exploration={self.exploration}, n_rollouts={self.n_rollouts}, "
            f"episode_steps={self.episode_steps})"
        )

    def begin(self, task: TrackingTask, theta0: ArrayLike, n_steps: int, rng) -> None:
        """Check the fit and set up a trajectory of ``n_steps`` steps.

        Parameters
        ----------
        task : TrackingTask
            Without a control cost.
        theta0 : array_like, shape (d, m)
            The start.
        n_steps : int
            N, the trajectory's length.
        rng : numpy.random.Generator
            The source of ε and ξ.
        """
        theta, _, k = _check(
            self.estimator, task, theta0, self.exploration, self.n_rollouts, "theta0"
        )
        if n_steps < k * self.episode_steps:
            raise ValueError(
                f"n_steps: one update of OnlineReinforce needs n_rollouts * episode_steps = "
                f"{k * self.episode_steps} steps, got n_steps = {n_steps}"
            )
        n, m = task.system.n_states, task.system.n_controls
        self.task, self.rng, self.n_total = task, rng, n_steps
        self.theta_shape = theta.shape
        self.states, self.controls = np.empty((n_steps + 1, n)), np.empty((n_steps, m))
        self.states[0] = task.start_state(self.s0)
        self.thetas, self.starts, self.episode_costs = [theta], [], []
        self.eps, self.costs_j = np.empty((k, *theta.shape)), np.empty(k)
        self.steps_done, self.episodes = 0, 0

    def run(self, report) -> None:
        """Run the trajectory episode by episode, updating after every K.

        Parameters
        ----------
        report : callable
            ``report(record) -> bool`` after every update; True stops.
        """
        task, k, sig, steps = self.task, self.n_rollouts, self.exploration, self.episode_steps
        while self.steps_done < self.n_total:
            done, theta = self.steps_done, self.thetas[-1]
            i = (done // steps) % k
            if i == 0:
                self.starts.append(done * task.dt)
            self.eps[i] = _parameter_noise(self.rng, task, theta.shape)
            length = min(steps, self.n_total - done)
            t0 = done * task.dt
            try:
                traj = _rollouts(
                    task,
                    (theta + sig * self.eps[i])[None],
                    self.states[done],
                    t0,
                    length,
                    self.rng,
                    False,
                )
            except FloatingPointError as exc:
                raise FloatingPointError(
                    f"the trajectory diverged in steps {done}..{done + length} ({exc}); "
                    "lower step_size or exploration"
                ) from None
            self.states[done + 1 : done + length + 1] = traj.states[0, 1:]
            self.controls[done : done + length] = traj.controls[0]
            self.costs_j[i] = _episode_costs(task, traj.states, traj.controls, t0)[0]
            self.steps_done = done + length
            self.episodes += 1
            if i == k - 1 and length == steps:
                self.episode_costs.append(self.costs_j.copy())
                score = parameter_noise_score(self.eps, sig)
                grad = self.estimator(self.costs_j, score).gradient
                self.thetas.append(theta - self.step_size * grad.reshape(theta.shape))
                record = {
                    "rollouts": self.episodes,
                    "steps": self.steps_done,
                    "grad_norm": float(np.linalg.norm(grad)),
                    "step_size": self.step_size,
                }
                if report(record):
                    return

    @property
    def theta(self) -> NDArray[np.float64]:
        """The current θ, shape (d, m) (a copy)."""
        return np.array(self.thetas[-1])

    def outcome(self) -> dict:
        """The trajectory so far as :class:`fepg.train.LearningResult` fields.

        Returns
        -------
        dict
        """
        n = self.steps_done
        states, controls = self.states[: n + 1], self.controls[:n]
        extra = {
            "episode_costs": np.array(self.episode_costs).reshape(-1, self.n_rollouts),
            "start_time": np.array(self.starts[: len(self.episode_costs)], dtype=float),
        }
        step_costs = self.task.step_costs(states, controls) if n else np.empty(0)
        step_tracking = self.task.step_costs(states, controls, tracking=True) if n else np.empty(0)
        extra.update(step_costs=step_costs, step_tracking=step_tracking)
        # update u used the steps of its K episodes: its cost is their mean step cost
        u, span = len(self.episode_costs), self.n_rollouts * self.episode_steps
        costs = step_costs[: u * span].reshape(u, span).mean(axis=1)
        tracking = step_tracking[: u * span].reshape(u, span).mean(axis=1)
        return {
            "thetas": np.array(self.thetas),
            "costs": costs,
            "tracking": tracking,
            "states": states,
            "controls": controls,
            "history": extra,
        }
