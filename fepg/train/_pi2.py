r"""PI2 (Theodorou, Buchli & Schaal 2010), the step-based method of the family.

Theodorou, Buchli & Schaal, "A generalized path integral control approach to
reinforcement learning", JMLR 11 (2010), Table 1. The policy is u_t = g_tᵀ(θ + ε_t)
with exploration ε_{i,t} ~ N(0, σ² I) in parameter space, drawn afresh at every
step t of every rollout i. From the per-step costs C_{i,t} of K rollouts::

    S_{i,t} = Σ_{t′ ≥ t} C_{i,t′}                                   (cost to go)
    P_{i,t} = exp(−h (S_{i,t} − min_j S_{j,t}) / (max_j S_{j,t} − min_j S_{j,t})),
              normalised over i (uniform at a step where all S_{i,t} are equal)
    δθ_t    = Σ_i P_{i,t} M_{i,t} ε_{i,t}
    δθ      = Σ_{t<N} (N − t) δθ_t / Σ_{t<N} (N − t)        (time average, weights N − t)
    θ′      = θ + δθ,        σ′ = λ σ

with h = 10 (the reference implementation's exponent; dmpbbo's eliteness) and the
paper's weighting by the number of remaining steps N − t. The projection
M_{i,t} = g_tᵀ (g_t g_tᵀ)⁺ g_t projects the exploration on the span of the rows g_t
through which θ enters the controls at step t (for one row, g_t g_tᵀ / (g_tᵀ g_t), the
paper's M_t): the task passes them with the costs (:class:`fepg.tasks.StepCosts`
``basis``; for a movement primitive the rows of G(s_t) at the transformation system).
Without a basis (one gain, P = 1, u = k s: M = 1 wherever s_t ≠ 0) it is the identity.
The per-basis activation weights of the paper's time average are 1.

Ask/tell. PI2 asks for one θ and K rollouts with per-step parameters,
:class:`fepg.tasks.StepRollouts` (θ_{i,t} = θ + ε_{i,t}, shape (K, N, P)); it is told
their per-step costs and basis (:class:`fepg.tasks.StepCosts`: the index t of a step
cost is that of the control it charges, a terminal cost in the last column), and
recovers ε_{i,t} = θ_{i,t} − θ. Tasks answer it with ``step_rollouts(thetas, seed)``
(:meth:`fepg.tasks.LinearQuadraticTask.step_rollouts`,
:meth:`fepg.tasks.PrimitiveTask.step_rollouts`).

Defaults: h = 10, λ = 1 (σ fixed, as the paper), K = 10 rollouts per update (a setting
of this package), min_std = 0.

Exact limit: when all costs are equal, P_{i,t} = 1/K and δθ is exactly the
(N − t)-weighted time average of the sample means ε̄_t = (1/K) Σ_i ε_{i,t}, zero in
expectation.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde import SeedLike
from fepg.sde.checks import count, finite_array, positive
from fepg.tasks import StepCosts, StepRollouts

from ._ask_tell import DiagonalSearch, eliteness_value, generator, min_std_bound, start

__all__ = ["PI2", "pi2_weights", "projected_exploration"]


def pi2_weights(step_costs: ArrayLike, eliteness: float) -> NDArray[np.float64]:
    """The per-step PI2 weights P_{i,t} of the costs to go (module docstring).

    Parameters
    ----------
    step_costs : array_like, shape (K, N)
        C_{i,t}, finite.
    eliteness : float
        h > 0, or ``math.inf`` (all the weight on the lowest cost to go, ties shared).

    Returns
    -------
    ndarray, shape (K, N)
        Each column sums to 1; uniform in a column whose costs to go are equal.
    """
    c = np.asarray(step_costs, dtype=float)
    with np.errstate(over="ignore"):
        to_go = np.cumsum(c[:, ::-1], axis=1)[:, ::-1]
        finite = np.all(np.isfinite(to_go)) and np.all(np.isfinite(np.ptp(to_go, axis=0)))
    if not finite:  # finite costs whose sums overflow: the weights are scale-free
        c = c / np.abs(c).max()
        to_go = np.cumsum(c[:, ::-1], axis=1)[:, ::-1]
    lo = to_go.min(axis=0)
    span = to_go.max(axis=0) - lo
    flat = span == 0
    x = (to_go - lo) / np.where(flat, 1.0, span)
    w = (x == 0).astype(float) if math.isinf(eliteness) else np.exp(-eliteness * x)
    w[:, flat] = 1.0
    return w / w.sum(axis=0)


def projected_exploration(eps: ArrayLike, basis: ArrayLike | None) -> NDArray[np.float64]:
    """M_{i,t} ε_{i,t}: each step's exploration projected on the span of its basis rows.

    Parameters
    ----------
    eps : array_like, shape (K, N, P)
        The exploration ε_{i,t}.
    basis : array_like, shape (K, N, r, P), or None
        The rows g_{i,t}; None: no projection.

    Returns
    -------
    ndarray, shape (K, N, P)
        g_tᵀ (g_t g_tᵀ)⁺ g_t ε_{i,t} (zero where g_t = 0).
    """
    e = np.asarray(eps, dtype=float)
    if basis is None:
        return e
    g = np.asarray(basis, dtype=float)
    # g⁺ g is the orthogonal projector on the row space of g; pinv handles rank r' < r
    proj = np.linalg.pinv(g) @ g  # (K, N, P, P)
    return np.einsum("ktpq,ktq->ktp", proj, e)


class PI2(DiagonalSearch):
    """PI2: per-step cost-to-go weighting of per-step parameter noise (module docstring).

    Parameters
    ----------
    theta0 : array_like, shape (P,)
        θ₀, the start.
    exploration : float or array_like, shape (P,)
        σ₀ > 0 in every entry: the std of ε_{i,t}.
    n_steps : int
        N >= 1, the steps of every rollout (the task's).
    n_rollouts : int
        K >= 1 rollouts per update; default 10.
    eliteness : float
        h > 0 (``math.inf``: greedy per step); default 10.
    decay : float
        λ in (0, 1]: σ ← max(λ σ, min_std) after each update; default 1.
    min_std : float or array_like, shape (P,)
        Lower bound >= 0 of σ; default 0.
    seed : int, Generator, SeedSequence or None
        Seed of the method's own Generator.
    """

    weights = staticmethod(pi2_weights)

    def __init__(
        self,
        theta0: ArrayLike,
        exploration: ArrayLike,
        n_steps: int,
        *,
        n_rollouts: int = 10,
        eliteness: float = 10.0,
        decay: float = 1.0,
        min_std: ArrayLike = 0.0,
        seed: SeedLike = None,
    ) -> None:
        self._mean, self._std = start(theta0, exploration)
        self.n_steps = count(n_steps, "n_steps")
        self.n_rollouts = count(n_rollouts, "n_rollouts")
        self.eliteness = eliteness_value(eliteness)
        lam = positive(decay, "decay")
        if lam > 1:
            raise ValueError(f"decay must be in (0, 1], got {decay!r}")
        self.decay = lam
        self.min_std = min_std_bound(min_std, self._mean.size)
        self._rng = generator(seed)
        weights = np.arange(self.n_steps, 0, -1, dtype=float)  # N − t, t = 0 .. N−1
        self._time_weights = weights / weights.sum()

    def __repr__(self) -> str:
        return (
            f"PI2(n_steps={self.n_steps}, n_rollouts={self.n_rollouts}, "
            f"eliteness={self.eliteness}, decay={self.decay}, min_std={self.min_std.tolist()})"
        )

    asks = (StepRollouts,)

    def _ask(self) -> StepRollouts:
        """Per-step parameters θ_{i,t} = θ + σ ∘ ξ_{i,t}, ξ ~ N(0, I), shape (K, N, P)."""
        xi = self._rng.standard_normal((self.n_rollouts, self.n_steps, self.n_params))
        return StepRollouts(self._mean + xi * self._std)

    def _tell(self, request: StepRollouts, answer: StepCosts) -> dict[str, float]:
        """The PI2 update from the per-step costs (and basis) of the last ask's rollouts.

        Returns ``"std"`` (root mean square of σ), ``"step_norm"`` (``|δθ|``) and
        ``"ess"`` (the mean over steps of 1 / Σ_i P_{i,t}²).
        """
        shape = (self.n_rollouts, self.n_steps, self.n_params)
        th = request.thetas
        if th.shape != shape:
            raise ValueError(
                f"thetas must have shape {shape} (n_rollouts, n_steps, P), got shape {th.shape}"
            )
        if not isinstance(answer, StepCosts):
            raise TypeError(
                f"PI2 is told a fepg.tasks.StepCosts (costs and basis), got {type(answer).__name__}"
            )
        c = finite_array(answer.costs, "costs")
        if c.shape != shape[:2]:
            raise ValueError(
                f"costs must have shape {shape[:2]} (n_rollouts, n_steps), got shape {c.shape}"
            )
        w = pi2_weights(c, self.eliteness)  # (K, N)
        eps = projected_exploration(th - self._mean, answer.basis)
        per_step = np.einsum("kt,ktp->tp", w, eps)  # δθ_t, (N, P)
        step = self._time_weights @ per_step
        self._mean = self._mean + step
        self._std = np.maximum(self.decay * self._std, self.min_std)
        return {
            "std": float(np.sqrt(np.mean(self._std**2))),
            "step_norm": float(np.linalg.norm(step)),
            "ess": float(np.mean(1.0 / (w**2).sum(axis=0))),
        }
