r"""PoWER (Kober & Peters 2009) in its episodic, parameter-space form, on ask/tell.

Kober & Peters, "Policy search for motor primitives in robotics" (NIPS 2008 / 2009;
Machine Learning 84, 2011): an EM-style, reward-weighted update with importance
sampling over the best rollouts seen so far. Each update samples θ_i = μ + σ ∘ ε_i,
ε_i ~ N(0, I), i = 1..K, adds them with their costs J_i to a pool, keeps in the pool
the samples of the last ``memory`` updates (all of them when ``memory=None``, as the
paper), and updates from the n_b = ``n_best`` samples of lowest cost in the pool (the
paper's "importance sampling" over the σ best rollouts; ties by age, then order)::

    R_j = exp(−h (J_j − min_b J) / (max_b J − min_b J)),   j among the n_b best
    μ'  = μ + Σ_j R_j (θ_j − μ) / Σ_j R_j

PoWER needs positive returns ("rewards must behave like an improper probability");
costs are turned into returns R_j ∈ [e^{−h}, 1] by the normalised exponential of PI^BB
(:func:`fepg.train.pibb_weights`, min and max over the n_b samples used; all R_j = 1
when their costs are equal). ``eliteness=math.inf`` gives all the weight to the
lowest cost. Since Σ_j w_j = 1 with w_j = R_j / Σ R, μ' = Σ_j w_j θ_j.

The exploration is fixed (``std_update="fixed"``, σ = exploration, the paper's basic form)
or adapted by the same weighting about the old mean (``"adapt"``, as the variance
update of Kober's reference code)::

    σ'² = Σ_j R_j (θ_j − μ)² / Σ_j R_j,     then σ' >= min_std.

Defaults: K = 10 rollouts per update, n_b = 10 (the σ of Kober & Peters' examples),
h = 10 (as PI^BB), memory None (the whole history), ``std_update="fixed"``,
min_std = 0.

Exact limits: with equal costs (or h → 0) the weights are uniform and μ' is the mean
of the n_b samples used; with ``n_best=1`` or h = ∞, μ' is the best sample of the
pool; with ``memory=1`` and n_b = K, the update is PI^BB's mean update.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde import SeedLike
from fepg.sde.checks import count
from fepg.tasks import ParameterRollouts

from ._ask_tell import (
    DiagonalSearch,
    eliteness_value,
    generator,
    min_std_bound,
    start,
    state_array,
    told,
)
from ._pibb import pibb_weights

__all__ = ["POWER_STD_UPDATES", "PoWER"]

POWER_STD_UPDATES: tuple[str, ...] = ("fixed", "adapt")
"""The exploration updates of :class:`PoWER`."""


class PoWER(DiagonalSearch):
    """PoWER: reward-weighted mean update over the best samples of the recent updates.

    Parameters
    ----------
    theta0 : array_like, shape (P,)
        μ₀, the start.
    exploration : float or array_like, shape (P,)
        σ₀ > 0 in every entry (diagonal exploration).
    n_rollouts : int
        K >= 1 samples (rollouts) per update; default 10.
    n_best : int
        n_b >= 1 samples of lowest cost in the pool used by each update; default 10.
    eliteness : float
        h > 0 of the cost-to-return transform (``math.inf``: greedy); default 10.
    memory : int or None
        >= 1: the pool holds the samples of the last ``memory`` updates (1: only the
        current batch); None (default): every sample so far.
    std_update : {"fixed", "adapt"}
        Keep σ, or reweight it (module docstring); default ``"fixed"``.
    min_std : float or array_like, shape (P,)
        Lower bound >= 0 of σ after an ``"adapt"`` update; default 0.
    seed : int, Generator, SeedSequence or None
        Seed of the method's own Generator.
    """

    def __init__(
        self,
        theta0: ArrayLike,
        exploration: ArrayLike,
        *,
        n_rollouts: int = 10,
        n_best: int = 10,
        eliteness: float = 10.0,
        memory: int | None = None,
        std_update: Literal["fixed", "adapt"] = "fixed",
        min_std: ArrayLike = 0.0,
        seed: SeedLike = None,
    ) -> None:
        self._mean, self._std = start(theta0, exploration)
        self.n_rollouts = count(n_rollouts, "n_rollouts")
        self.n_best = count(n_best, "n_best")
        self.eliteness = eliteness_value(eliteness)
        self.memory = None if memory is None else count(memory, "memory")
        if std_update not in POWER_STD_UPDATES:
            raise ValueError(f"std_update must be one of {POWER_STD_UPDATES}, got {std_update!r}")
        self.std_update = std_update
        self.min_std = min_std_bound(min_std, self.n_params)
        self._rng = generator(seed)
        self._pool: list[tuple[NDArray, NDArray]] = []  # (thetas, costs) per update

    def __repr__(self) -> str:
        return (
            f"PoWER(n_rollouts={self.n_rollouts}, n_best={self.n_best}, "
            f"eliteness={self.eliteness}, memory={self.memory}, "
            f"std_update={self.std_update!r}, min_std={self.min_std.tolist()})"
        )

    def _state(self) -> dict:
        """The method's state, without pickle: arrays and JSON-able values.

        Returns
        -------
        dict
            ``"mean"`` (P,), ``"std"`` (P,), ``"rng"`` (the Generator's
            ``bit_generator.state``), ``"pool_thetas"`` (B, K, P) and ``"pool_costs"``
            (B, K): the B batches in the pool.
        """
        k, p = self.n_rollouts, self.n_params
        return {
            **super()._state(),
            "pool_thetas": np.array([t for t, _ in self._pool]).reshape(-1, k, p),
            "pool_costs": np.array([c for _, c in self._pool]).reshape(-1, k),
        }

    def _load_state(self, state: dict) -> None:
        """Continue from a state of :meth:`state` (of a method of the same settings).

        Parameters
        ----------
        state : dict
            ``"mean"`` (P,), ``"std"`` (P,), ``"rng"``, ``"pool_thetas"`` (B, K, P),
            ``"pool_costs"`` (B, K).
        """
        k, p = self.n_rollouts, self.n_params
        b = int(np.shape(state.get("pool_costs", np.zeros((0, k))))[0])
        pool_th = state_array(state, "pool_thetas", (b, k, p))
        pool_c = state_array(state, "pool_costs", (b, k))
        super()._load_state(state)
        self._pool = list(zip(pool_th, pool_c, strict=True))

    def _ask(self) -> ParameterRollouts:
        """K samples θ_i = μ + σ ∘ ε_i.

        Returns
        -------
        ndarray, shape (K, P)
            K parameter vectors to roll out.
        """
        eps = self._rng.standard_normal((self.n_rollouts, self.n_params))
        return ParameterRollouts(self._mean + eps * self._std)

    def _tell(self, request: ParameterRollouts, costs: ArrayLike) -> dict[str, float]:
        """Add the batch to the pool and take the reward-weighted step (module docstring).

        Parameters
        ----------
        request : ParameterRollouts
            The samples evaluated.
        costs : array_like, shape (K,)
            Their rollouts' total costs.

        Returns
        -------
        dict of str to float
            ``"std"`` (root mean square of σ after the update), ``"ess"`` (1 / Σ w_j²
            of the normalised weights) and ``"pool"`` (samples in the pool).
        """
        th, c = told(request, costs, self.n_rollouts, self.n_params)
        self._pool.append((th, c))
        if self.memory is not None:
            del self._pool[: max(0, len(self._pool) - self.memory)]
        pool_th = np.concatenate([p[0] for p in self._pool])
        pool_c = np.concatenate([p[1] for p in self._pool])
        best = np.argsort(pool_c, kind="stable")[: self.n_best]
        w = pibb_weights(pool_c[best], self.eliteness)  # R_j / Σ R
        dev = pool_th[best] - self._mean
        mean = self._mean + w @ dev
        if self.std_update == "adapt":
            self._std = np.maximum(np.sqrt(w @ dev**2), self.min_std)
        self._mean = mean
        return {
            "std": float(np.sqrt(np.mean(self._std**2))),
            "ess": float(1.0 / (w @ w)),
            "pool": float(pool_c.size),
        }
