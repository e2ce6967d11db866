"""What the linear-quadratic task's rollouts record: the noise drawn and the rollouts.

Containers only; the task that fills them is :class:`fepg.tasks.LinearQuadraticTask`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fepg.sde.checks import finite_array

__all__ = ["LinearQuadraticNoise", "LinearQuadraticRollouts"]


@dataclass(frozen=True)
class LinearQuadraticNoise:
    """The standard normal draws of K rollouts: replaying them gives common random numbers.

    Attributes
    ----------
    eps : ndarray, shape (K, N)
        ε_t of the policy u_t = k s_t + σ ε_t.
    system : ndarray, shape (K, N)
        ξ_t of the system; the disturbance is w_t = s_w ξ_t.
    start : ndarray, shape (K,)
        z of the start s_0 = μ₀ + s₀ z.
    """

    eps: NDArray[np.float64]
    system: NDArray[np.float64]
    start: NDArray[np.float64]

    def __post_init__(self) -> None:
        eps = finite_array(self.eps, "noise.eps")
        xi = finite_array(self.system, "noise.system")
        z = finite_array(self.start, "noise.start")
        if eps.ndim != 2 or eps.shape[0] < 1 or eps.shape[1] < 1:
            raise ValueError(f"noise.eps must have shape (K, N), got shape {eps.shape}")
        if xi.shape != eps.shape:
            raise ValueError(
                f"noise.system must have the shape of noise.eps {eps.shape}, got shape {xi.shape}"
            )
        if z.shape != (eps.shape[0],):
            raise ValueError(f"noise.start must have shape ({eps.shape[0]},), got shape {z.shape}")
        object.__setattr__(self, "eps", eps)
        object.__setattr__(self, "system", xi)
        object.__setattr__(self, "start", z)

    @property
    def n_rollouts(self) -> int:
        """K, the number of rollouts recorded."""
        return int(self.start.shape[0])

    @property
    def n_steps(self) -> int:
        """N, the number of steps of each rollout."""
        return int(self.eps.shape[1])


@dataclass(frozen=True)
class LinearQuadraticRollouts:
    """K rollouts of a :class:`LinearQuadraticTask`.

    Attributes
    ----------
    gain : ndarray, shape (K,) or (K, N)
        The gain k of each rollout (all equal unless per-rollout gains were given), or
        of each rollout and step when per-step gains were given.
    exploration : float
        The policy's exploration σ.
    states : ndarray, shape (K, N+1)
        s_0 .. s_N.
    controls : ndarray, shape (K, N)
        u_0 .. u_{N−1}.
    step_costs : ndarray, shape (K, N)
        *Discounted* step costs γ^t (q s_t² + r u_t²), indexed by the control; the last
        column also holds the terminal cost γ^N q_N s_N² (which u_{N−1} influences), so
        ``step_costs.sum(1)`` is each rollout's total cost, whose mean estimates J(k).
    disturbance : ndarray, shape (K, N)
        The system noise w_t = s_w ξ_t added to s_{t+1}.
    noise : LinearQuadraticNoise
        The draws; ``task.simulate(k', K, noise=rollouts.noise)`` replays them at k'.
    """

    gain: NDArray[np.float64]
    exploration: float
    states: NDArray[np.float64]
    controls: NDArray[np.float64]
    step_costs: NDArray[np.float64]
    disturbance: NDArray[np.float64]
    noise: LinearQuadraticNoise

    @property
    def eps(self) -> NDArray[np.float64]:
        """The exploration draws ε_t of u_t = k s_t + σ ε_t, shape (K, N)."""
        return self.noise.eps

    @property
    def cost(self) -> NDArray[np.float64]:
        """Total discounted cost of each rollout, shape (K,)."""
        return self.step_costs.sum(axis=1)

    @property
    def step_scores(self) -> NDArray[np.float64]:
        """Per-step policy scores ∂ log π(u_t|s_t)/∂k = ε_t s_t / σ, shape (K, N).

        Raises
        ------
        ValueError
            If σ = 0 (a deterministic policy has no score).
        """
        if self.exploration == 0:
            raise ValueError(
                "the policy scores need exploration > 0; these rollouts have exploration = 0"
            )
        return self.noise.eps * self.states[:, :-1] / self.exploration

    @property
    def score(self) -> NDArray[np.float64]:
        """Score of each whole rollout, Σ_t ε_t s_t / σ, shape (K, 1) (P = 1)."""
        return self.step_scores.sum(axis=1)[:, None]
