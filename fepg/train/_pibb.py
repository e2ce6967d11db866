r"""PI^BB (Stulp & Sigaud 2012): reward-weighted averaging of parameter samples.

Stulp & Sigaud, "Policy improvement methods: between black-box optimization and
episodic reinforcement learning" (2012) and "Path integral policy improvement with
covariance matrix adaptation" (ICML 2012). Each update samples θ_i ~ N(μ, Σ),
i = 1..K, and weights them with the PI² ("PI-BB") weighting of their costs J_i::

    w_i ∝ exp(−h (J_i − min_j J_j) / (max_j J_j − min_j J_j)),   Σ_i w_i = 1
    (uniform weights when all costs are equal)
    μ' = Σ_i w_i θ_i

and the covariance is kept, decayed or adapted (``covariance_update``)::

    "decay":  Σ' = λ² Σ
    "adapt":  Σ' = (1 − β) Σ + β Σ_i w_i (θ_i − μ)(θ_i − μ)ᵀ    (about the *old* μ, as PI²-CMA)
    "fixed":  Σ' = Σ

with every variance then raised to at least ``min_std²`` (the lower bound against
premature convergence; diagonal only when ``covariance="diagonal"``).

Defaults are those of dmpbbo's ``dmpbbo/bbo/updaters.py`` (F. Stulp's reference
implementation; ``UpdaterCovarDecay`` and ``UpdaterCovarAdaptation``): eliteness
h = 10, weighting ``"PI-BB"``, covariance decay factor λ = 0.8 (Σ ← λ² Σ), adaptation
learning rate β = 1; dmpbbo's ``diagonal_min`` lower bound is off by default, as
``min_std = 0`` here. The default update is ``"decay"``; K = 10 per update is a setting
of this package.

Zero temperature: ``eliteness=math.inf`` is the h → ∞ limit, all the weight on the
lowest cost (shared equally by ties), so μ' is the best sample itself.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde import SeedLike
from fepg.sde.checks import positive
from fepg.tasks import ParameterRollouts

from ._ask_tell import GaussianSearch, eliteness_value, min_std_bound, told

__all__ = ["PIBB", "PIBB_COVARIANCE_UPDATES", "pibb_weights"]

PIBB_COVARIANCE_UPDATES: tuple[str, ...] = ("decay", "adapt", "fixed")
"""The covariance updates of :class:`PIBB`."""


def pibb_weights(costs: ArrayLike, eliteness: float) -> NDArray[np.float64]:
    """The PI-BB weights w_i ∝ exp(−h (J_i − min J)/(max J − min J)), summing to 1.

    Parameters
    ----------
    costs : array_like, shape (K,)
        J_i, finite.
    eliteness : float
        h > 0, or ``math.inf`` for all the weight on the lowest cost(s).

    Returns
    -------
    ndarray, shape (K,)
        Uniform when all costs are equal.
    """
    c = np.asarray(costs, dtype=float)
    with np.errstate(over="ignore"):
        lo, span = c.min(), c.max() - c.min()
    if not np.isfinite(span):  # finite costs whose span overflows: the weights are scale-free
        c = c / np.abs(c).max()
        lo, span = c.min(), c.max() - c.min()
    if span == 0:
        return np.full(c.shape, 1.0 / c.size)
    if math.isinf(eliteness):
        w = (c == lo).astype(float)
    else:
        w = np.exp(-eliteness * (c - lo) / span)
    return w / w.sum()


class PIBB(GaussianSearch):
    """PI^BB: the reward-weighted average of Gaussian samples, covariance decayed or adapted.

    Parameters
    ----------
    theta0 : array_like, shape (P,)
        μ₀, the start.
    exploration : float or array_like, shape (P,)
        Σ₀ = diag(exploration²), every entry > 0.
    n_rollouts : int
        K >= 2 samples (rollouts) per update; default 10.
    eliteness : float
        h > 0 (``math.inf``: greedy); default 10 (dmpbbo).
    covariance_update : {"decay", "adapt", "fixed"}
        Default ``"decay"``.
    decay : float
        λ in (0, 1], Σ ← λ² Σ for ``"decay"``; default 0.8 (dmpbbo).
    learning_rate : float
        β in (0, 1] of ``"adapt"``; default 1 (dmpbbo).
    min_std : float or array_like, shape (P,)
        Lower bound >= 0 of every standard deviation after an update; default 0.
    covariance : {"diagonal", "full"}
        The shape of Σ; default ``"diagonal"``.
    seed : int, Generator, SeedSequence or None
        Seed of the method's own Generator.
    """

    weights = staticmethod(pibb_weights)

    def __init__(
        self,
        theta0: ArrayLike,
        exploration: ArrayLike,
        *,
        n_rollouts: int = 10,
        eliteness: float = 10.0,
        covariance_update: Literal["decay", "adapt", "fixed"] = "decay",
        decay: float = 0.8,
        learning_rate: float = 1.0,
        min_std: ArrayLike = 0.0,
        covariance: Literal["diagonal", "full"] = "diagonal",
        seed: SeedLike = None,
    ) -> None:
        super().__init__(theta0, exploration, n_rollouts, covariance, seed)
        self.eliteness = eliteness_value(eliteness)
        if covariance_update not in PIBB_COVARIANCE_UPDATES:
            raise ValueError(
                f"covariance_update must be one of {PIBB_COVARIANCE_UPDATES}, "
                f"got {covariance_update!r}"
            )
        self.covariance_update = covariance_update
        lam = positive(decay, "decay")
        if lam > 1:
            raise ValueError(f"decay must be in (0, 1], got {decay!r}")
        beta = positive(learning_rate, "learning_rate")
        if beta > 1:
            raise ValueError(f"learning_rate must be in (0, 1], got {learning_rate!r}")
        self.decay, self.learning_rate = lam, beta
        self.min_std = min_std_bound(min_std, self.n_params)

    def __repr__(self) -> str:
        return (
            f"PIBB(n_rollouts={self.n_rollouts}, eliteness={self.eliteness}, "
            f"covariance_update={self.covariance_update!r}, decay={self.decay}, "
            f"learning_rate={self.learning_rate}, min_std={self.min_std.tolist()}, "
            f"covariance={self.covariance!r})"
        )

    def _tell(self, request: ParameterRollouts, costs: ArrayLike) -> dict[str, float]:
        """Reward-weighted averaging and the covariance update (module docstring).

        Parameters
        ----------
        request : ParameterRollouts
            The samples evaluated.
        costs : array_like, shape (K,)
            Their rollouts' total costs.

        Returns
        -------
        dict of str to float
            ``"std"`` (root mean square of the new standard deviations) and ``"ess"``
            (1 / Σ w_i², the effective number of samples).
        """
        th, c = told(request, costs, self.n_rollouts, self.n_params)
        w = pibb_weights(c, self.eliteness)
        mean = w @ th
        if self.covariance_update == "decay":
            cov = self.decay**2 * self._cov
        elif self.covariance_update == "adapt":
            dev = th - self._mean
            cov = (1 - self.learning_rate) * self._cov + self.learning_rate * (dev.T * w) @ dev
        else:
            cov = self._cov
        self._set(mean, cov, self.min_std**2)
        return {**self._diagnostics(), "ess": float(1.0 / (w @ w))}
