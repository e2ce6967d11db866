r"""A tracking task seen as episodes: what the episodic methods of the family need.

:class:`TrackingTask` is built for the online loops (PGSD along one ongoing trajectory).
The episodic methods (parameter-space: PI^BB, CMA-ES, CEM, REPS, PoWER, PGPE; action-space
gradients: the free energy and the likelihood ratio) need episodes instead: E steps from
the task's start state at t = 0, each charged its mean step cost

    L = (1/E) Σ_{k<E} C_k,        C_k = e_kᵀ Q e_k + u_kᵀ R u_k (+ the task's control cost),

with the system's noise ξ in every noisy episode. The parameter vector of these methods is
the free (unmasked) entries of θ (d, m), row-major: P = d·m without a mask.

- :meth:`EpisodicTracking.costs` (parameter-space): one episode per θ_i, u = θ_iᵀφ(t, s),
  the K episodes as one batch, each its own ξ;
- :meth:`EpisodicTracking.rollouts` (action-space): K episodes at one θ with Gaussian
  control exploration u_k = θᵀφ_k + σ ε_k; the Girsanov (likelihood-ratio) score of
  episode i is Σ_k φ_{i,k} ε_{i,k}ᵀ / σ (the gradient of log N(u_k; θᵀφ_k, σ² I) in θ),
  so ``LikelihoodRatio`` and ``FreeEnergy`` run on it unchanged;
- :meth:`EpisodicTracking.noiseless_cost`: the episode without ξ and without exploration.

A sampled θ can destabilise the closed loop. An episode whose state leaves the box
|s_j| <= ``state_bound`` (or becomes NaN) is *diverged*: its state is frozen where it was
last inside the box, and its cost is ``divergence_cost`` (mean step cost units) instead of
its mean step cost, so a method sees a bad rollout instead of a crash.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde import SeedLike
from fepg.sde.checks import count, finite_array, nonnegative, positive
from fepg.systems import Trajectory, closed_loop_rollout

from ._primitive_task import Batch
from ._requests import NoiselessCosts, NoisyRollouts, ParameterRollouts
from ._tracking import TrackingTask

__all__ = ["EpisodicTracking", "episodic_tracking"]


@dataclass(frozen=True)
class EpisodicTracking:
    """Episodes of a :class:`TrackingTask` for the episodic methods of the family.

    Parameters
    ----------
    task : TrackingTask
        The system, features, reference, weights and mask.
    episode_steps : int
        E >= 1 steps per episode (from ``task.s0`` at t = 0).
    exploration : float
        σ >= 0 of the control exploration of :meth:`rollouts` (N m per √step for the
        arm); must be > 0 to have a score.
    n_rollouts : int
        K, the episodes of :meth:`rollouts` by default.
    state_bound : float
        > 0; an episode whose state leaves ``|s_j| <= state_bound`` has diverged.
    divergence_cost : float
        > 0, the cost of a diverged episode (the arm's PD controller costs ~0.08).

    Attributes
    ----------
    n_params : int
        P, the free entries of θ.
    n_steps : int
        E (the history's "steps" count E per episode).
    """

    requests = (NoisyRollouts, ParameterRollouts, NoiselessCosts)

    task: TrackingTask
    episode_steps: int
    exploration: float = 0.0
    n_rollouts: int = 10
    state_bound: float = 1e3
    divergence_cost: float = 10.0

    def __post_init__(self) -> None:
        if not isinstance(self.task, TrackingTask):
            raise TypeError(f"task must be a TrackingTask, got {type(self.task).__name__}")
        object.__setattr__(self, "episode_steps", count(self.episode_steps, "episode_steps"))
        object.__setattr__(self, "exploration", nonnegative(self.exploration, "exploration"))
        object.__setattr__(self, "n_rollouts", count(self.n_rollouts, "n_rollouts"))
        object.__setattr__(self, "state_bound", positive(self.state_bound, "state_bound"))
        object.__setattr__(
            self, "divergence_cost", positive(self.divergence_cost, "divergence_cost")
        )

    # -- the parameter vector ---------------------------------------------------------------
    @property
    def free(self) -> NDArray[np.bool_]:
        """Which entries of θ (d, m) are free, shape (d, m)."""
        shape = self.task.theta_shape
        return np.ones(shape, dtype=bool) if self.task.mask is None else self.task.mask

    @property
    def n_params(self) -> int:
        """P, the number of free entries of θ."""
        return int(self.free.sum())

    @property
    def n_steps(self) -> int:
        """E, the steps of one episode."""
        return self.episode_steps

    def params(self, theta: ArrayLike) -> NDArray[np.float64]:
        """The free entries of θ as a vector, row-major.

        Parameters
        ----------
        theta : array_like, shape (d, m)
            The policy's gains.

        Returns
        -------
        ndarray, shape (P,)
            The parameter vector.
        """
        return self.task.check_theta(theta)[self.free]

    def theta(self, params: ArrayLike) -> NDArray[np.float64]:
        """θ from parameter vectors; fixed entries are 0.

        Parameters
        ----------
        params : array_like, shape (P,) or (K, P)
            Parameter vectors.

        Returns
        -------
        ndarray, shape (d, m) or (K, d, m)
            The gains.
        """
        p = finite_array(params, "params")
        if p.shape[-1:] != (self.n_params,) or p.ndim > 2:
            raise ValueError(
                f"params must have shape ({self.n_params},) or (K, {self.n_params}) (P = the "
                f"free entries of theta), got shape {p.shape}"
            )
        out = np.zeros((*p.shape[:-1], *self.task.theta_shape))
        out[..., self.free] = p
        return out

    def check_theta(self, theta: ArrayLike, name: str = "theta") -> NDArray[np.float64]:
        """A parameter vector (P,) checked: finite, of P entries (a copy).

        Parameters
        ----------
        theta : array_like, shape (P,)
            The parameter vector given.
        name : str
            The argument's name, for the error message.

        Returns
        -------
        ndarray, shape (P,)
        """
        p = finite_array(theta, name)
        if p.shape != (self.n_params,):
            raise ValueError(f"{name} must have shape ({self.n_params},), got shape {p.shape}")
        return p

    @property
    def theta0(self) -> NDArray[np.float64]:
        """The task's start θ₀ (the PD controller) as a vector (P,)."""
        return self.params(self.task.theta0)

    def fingerprint(self) -> dict:
        """The settings that define the task (for checkpoints).

        Returns
        -------
        dict
            JSON-able settings.
        """
        return {
            "kind": "EpisodicTracking",
            "task": self.task.name,
            "settings": {k: repr(v) for k, v in sorted(self.task.settings.items())},
            "episode_steps": self.episode_steps,
            "exploration": self.exploration,
            "n_rollouts": self.n_rollouts,
        }

    # -- episodes ---------------------------------------------------------------------------
    def _episodes(
        self, thetas: NDArray, seed: SeedLike, exploration: float, system_noise: bool
    ) -> tuple[Trajectory, NDArray[np.bool_]]:
        """K episodes, θ (K, d, m), from s0 at t = 0, as one batch; and which diverged (K,)."""
        s0 = np.tile(self.task.s0, (thetas.shape[0], 1))
        guarded = _Guarded(self.task.system, self.state_bound, thetas.shape[0])
        traj = closed_loop_rollout(
            guarded,
            self.task.policy(thetas),
            s0,
            self.episode_steps,
            seed=seed,
            exploration=exploration,
            system_noise=system_noise,
        )
        return traj, guarded.diverged

    def _mean_costs(self, traj: Trajectory, tracking: bool = False) -> NDArray[np.float64]:
        """The mean step cost of each episode, (K,), all K at once.

        Equal to ``task.step_costs(states_i, controls_i, tracking=...).mean()`` per episode
        (tested).
        """
        task = self.task
        e = traj.states[:, :-1] - task.targets(self.episode_steps)[:-1]  # (K, E, n)
        cost = np.einsum("kei,ij,kej->ke", e, task.Q, e)
        if not tracking:
            u = traj.controls
            cost += np.einsum("kei,ij,kej->ke", u, task.R, u)
            if task.control_cost is not None:
                # ControlCost.values works on one sequence (T, m). The episodes go through
                # it as one sequence, each preceded by a copy of its first control: the copy
                # makes the change term of the episode's first step zero (as for a sequence
                # without a previous control), and the copies' own rows are dropped.
                k, n_steps, m = u.shape
                padded = np.concatenate([u[:, :1], u], axis=1).reshape(k * (n_steps + 1), m)
                cost += task.control_cost.values(padded).reshape(k, n_steps + 1)[:, 1:]
        return cost.mean(axis=1)

    def _costs(self, traj: Trajectory, diverged: NDArray, tracking: bool = False) -> NDArray:
        return np.where(diverged, self.divergence_cost, self._mean_costs(traj, tracking))

    def costs(self, thetas: ArrayLike, seed: SeedLike = None) -> NDArray[np.float64]:
        """The mean step cost of one noisy episode per parameter vector.

        Parameters
        ----------
        thetas : array_like, shape (K, P)
            One parameter vector per episode.
        seed : int, Generator, SeedSequence or None
            The system noise ξ (every episode its own).

        Returns
        -------
        ndarray, shape (K,)
        """
        th = finite_array(thetas, "thetas")
        if th.ndim != 2 or th.shape[0] < 1 or th.shape[1] != self.n_params:
            raise ValueError(f"thetas must have shape (K, {self.n_params}), got shape {th.shape}")
        return self._costs(*self._episodes(self.theta(th), seed, 0.0, True))

    def rollouts(self, theta: ArrayLike, seed: SeedLike, n_rollouts: int | None = None) -> Batch:
        """K noisy episodes at θ with control exploration, and their scores.

        Parameters
        ----------
        theta : array_like, shape (P,)
        seed : int, Generator, SeedSequence or None
            ξ, then the exploration ε, per step (:func:`fepg.systems.closed_loop_rollout`).
        n_rollouts : int, optional
            K; :attr:`n_rollouts` by default.

        Returns
        -------
        Batch
            ``cost`` (K,), ``score`` (K, P) = Σ_k φ_k ε_kᵀ / σ on the free entries,
            ``cost_grad`` (K, P) zeros (the cost depends on θ only through the episode),
            ``paths`` the :class:`fepg.systems.Trajectory`.
        """
        if self.exploration <= 0:
            raise ValueError(
                "rollouts need exploration > 0 (the action-space score divides by σ); "
                f"got exploration={self.exploration}"
            )
        k = self.n_rollouts if n_rollouts is None else count(n_rollouts, "n_rollouts")
        p = self.check_theta(theta)
        th = self.theta(p)
        traj, diverged = self._episodes(
            np.broadcast_to(th, (k, *th.shape)), seed, self.exploration, True
        )
        e, n = self.episode_steps, self.task.system.n_states
        times = np.tile(np.arange(e) * self.task.dt, k)
        phi = self.task.features(times, traj.states[:, :-1].reshape(k * e, n)).reshape(k, e, -1)
        eps = (traj.controls - phi @ th) / self.exploration  # (K, E, m), the ε_k drawn
        score = np.einsum("ked,kem->kdm", phi, eps) / self.exploration
        cost = self._costs(traj, diverged)
        return Batch(cost, score[:, self.free], np.zeros((k, self.n_params)), traj)

    def noiseless_cost(self, theta: ArrayLike) -> float:
        """The mean step cost of the episode without noise and without exploration.

        Parameters
        ----------
        theta : array_like, shape (P,)
            The parameters θ.

        Returns
        -------
        float
            The cost.
        """
        th = self.theta(self.check_theta(theta))[None]
        return float(self._costs(*self._episodes(th, None, 0.0, False))[0])

    def noiseless_metric(self, theta: ArrayLike) -> float:
        """The mean tracking cost per step (e_kᵀ Q e_k only) of the noiseless episode.

        Parameters
        ----------
        theta : array_like, shape (P,)
            The parameters θ.

        Returns
        -------
        float
            The tracking cost.
        """
        th = self.theta(self.check_theta(theta))[None]
        return float(self._costs(*self._episodes(th, None, 0.0, False), tracking=True)[0])


class _Guarded:
    """The system with diverged paths frozen: a state outside the box keeps its last value."""

    def __init__(self, system, bound: float, n_paths: int) -> None:
        self.system, self.bound = system, bound
        self.diverged = np.zeros(n_paths, dtype=bool)
        for name in ("dt", "n_states", "n_controls", "n_noise"):
            setattr(self, name, getattr(system, name))

    def step(self, t, s, u, xi=None):
        with np.errstate(all="ignore"):
            nxt = np.asarray(self.system.step(t, s, u, xi), dtype=float)
            out = ~np.all(np.abs(nxt) <= self.bound, axis=-1)  # NaN compares False
        self.diverged |= out
        if np.any(self.diverged):
            nxt[self.diverged] = s[self.diverged]
        return nxt


def episodic_tracking(
    task: TrackingTask,
    *,
    episode_steps: int | None = None,
    exploration: float = 0.0,
    n_rollouts: int = 10,
) -> EpisodicTracking:
    """Episodes of a tracking task (:class:`EpisodicTracking`); one lap by default.

    Parameters
    ----------
    task : TrackingTask
        E.g. :func:`arm_tracking` or :func:`car_tracking`.
    episode_steps : int, optional
        E; ``task.lap_steps`` (one lap of the reference) by default.
    exploration : float
        σ of the action-space exploration of the gradient methods.
    n_rollouts : int
        K.

    Returns
    -------
    EpisodicTracking
    """
    steps = task.lap_steps if episode_steps is None else episode_steps
    return EpisodicTracking(task, steps, exploration, n_rollouts)
