r"""Episodic REPS (Peters, Mülling & Altün 2010): a KL-bounded reweighting of samples.

Relative entropy policy search, in the episodic (parameter-space) form of Deisenroth,
Neumann & Peters, "A survey on policy search for robotics" (2013). Each update samples
θ_i ~ N(μ, Σ), i = 1..K, with costs J_i, and finds the distribution p over the
samples of lowest expected cost whose relative entropy to the sampling distribution q
(uniform on the samples) is at most ε::

    min_p Σ_i p_i J_i   subject to   KL(p ‖ q) = Σ_i p_i log(K p_i) <= ε,   Σ_i p_i = 1.

Its solution is p_i = w_i ∝ exp(−(J_i − min J)/η), the temperature η > 0 minimising
the dual (c_i = J_i − min J >= 0; the constant min J is dropped)::

    g(η) = η ε + η log( (1/K) Σ_i exp(−c_i / η) ),      g′(η) = ε − KL(w_η ‖ q),

so at the minimiser KL(w ‖ q) = ε. g is convex, and its minimiser is found from the
sign of g′ alone: on the costs scaled to [0, 1], bisection in log η̃ keeps a bracket
η̃_lo < η̃_hi with KL(w_η̃_lo ‖ q) > ε >= KL(w_η̃_hi ‖ q), from [1e-12, 2/ε] (at η̃ = 2/ε,
KL <= 1/η̃ = ε/2) until log(η̃_hi / η̃_lo) <= 1e-10, and returns the weights at η̃_hi. The
KL is computed from those very weights (not from values of g, which near its flat
minimum carry the round-off of η log Σ exp), as a sum of nonnegative terms::

    KL(w ‖ q) = (1/K) Σ_i φ(K w_i),      φ(t) = t log t − t + 1 >= 0

(φ(t) = t log1p(t − 1) − (t − 1) where |t − 1| <= 1/2; the sum is KL(w/Σw ‖ q) to second
order in Σw − 1, and 0 for equal weights). Hence:

- the weights meet KL(w ‖ q) <= ε exactly as computed, for every ε > 0 (were round-off
  ever to put the bracket's upper end above ε, the weights would be uniform, KL 0);
- the bound is nearly active: KL decreases along log η with slope
  s = Var_w(J) / (η² KL), and KL(w_η̃_lo ‖ q) > ε, so KL(w ‖ q) >= ε (1 − s·1e-10) up to
  the round-off of the two KL values; η is the smallest temperature that meets the
  bound (the largest improvement) to within a factor e^{1e-10}.

The bracket's lower end is the one other stop: if the KL there is <= ε already (costs
within ~1e-9 of the span of their minimum), its weights are returned. When
ε >= log(K / #argmin J), the KL of the greedy weights (as computed), the bound does not
bind and the weights are greedy.

The new Gaussian is the weighted maximum-likelihood fit::

    μ' = Σ_i w_i θ_i,      Σ' = Σ_i w_i (θ_i − μ')(θ_i − μ')ᵀ / (1 − Σ_i w_i²)

(the weighted covariance with the bias correction for weights summing to 1; diagonal
part only when diagonal; every variance then at least ``min_std²``).

ε → 0 does not move the mean: η → ∞ and w → uniform, and since KL(w ‖ q) <= ε,
Pinsker's inequality bounds ‖w − q‖₁ <= √(2ε), so |μ' − θ̄| <= √(2ε) max_i |θ_i − θ̄|
(θ̄ the sample mean), entry by entry.

Defaults (settings of this package; the paper fixes none): ε = 0.5, K = 20, min_std = 0.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import xlogy

from fepg.sde import SeedLike
from fepg.sde.checks import finite_array, positive
from fepg.tasks import ParameterRollouts

from ._ask_tell import GaussianSearch, min_std_bound, told

__all__ = ["EpisodicREPS", "reps_weights"]

_ETA_MIN = 1e-12  # the bracket of η̃ (costs scaled to [0, 1]): [_ETA_MIN, 2/ε]
_LOG_ETA_TOL = 1e-10  # the bisection stops when log(η̃_hi / η̃_lo) <= this


def _kl_to_uniform(w: NDArray[np.float64]) -> float:
    """KL(w ‖ uniform) = Σ_i φ(K w_i) / K, φ(t) = t log t − t + 1 (module docstring)."""
    if np.all(w == w[0]):
        return 0.0  # equal weights are the uniform distribution
    t = w.size * w
    r = t - 1.0
    near = np.abs(r) <= 0.5  # t log1p(r) − r: no loss to cancellation in t log t − t
    phi = np.empty_like(t)
    phi[near] = t[near] * np.log1p(r[near]) - r[near]
    phi[~near] = xlogy(t[~near], t[~near]) - r[~near]
    return float(np.sum(np.maximum(phi, 0.0)) / w.size)


def _boltzmann(x: NDArray[np.float64], eta: float) -> NDArray[np.float64]:
    """w ∝ exp(−x/η̃), x >= 0 with min x = 0 (so the largest term is exactly 1)."""
    e = np.exp(-x / eta)
    return e / e.sum()


def reps_weights(costs: ArrayLike, epsilon: float) -> tuple[NDArray[np.float64], float]:
    """The REPS weights w ∝ exp(−(J − min J)/η), η minimising the dual (module docstring).

    Parameters
    ----------
    costs : array_like, shape (K,)
        J_i, finite, K >= 1.
    epsilon : float
        ε > 0, the bound of KL(w ‖ uniform).

    Returns
    -------
    weights : ndarray, shape (K,)
        Summing to 1, with KL(w ‖ uniform) <= ε as computed (module docstring); uniform
        when all costs are equal, greedy when the bound does not bind (ε >= log(K /
        #argmin J)).
    eta : float
        The temperature η in cost units (inf for uniform weights, 0 for greedy weights).
    """
    c = finite_array(costs, "costs")
    if c.ndim != 1 or c.size < 1:
        raise ValueError(f"costs must have shape (K,) with K >= 1, got shape {c.shape}")
    eps = positive(epsilon, "epsilon")
    k = c.size
    uniform = np.full(k, 1.0 / k)
    with np.errstate(over="ignore"):
        span = float(c.max() - c.min())
    scale = 1.0
    if not math.isfinite(span):  # finite costs whose span overflows: w is scale-free
        scale = float(np.abs(c).max())
        c = c / scale
        span = float(c.max() - c.min())
    if span == 0:
        return uniform, math.inf
    x = (c - c.min()) / span
    span *= scale  # η in cost units (inf where that overflows)
    best = x == 0
    greedy = best / best.sum()
    if _kl_to_uniform(greedy) <= eps:
        return greedy, 0.0
    # bisection on the sign of g′(η̃) = ε − KL(w_η̃ ‖ q) in log η̃, keeping
    # KL(w_lo) > ε >= KL(w_hi) as computed; the weights returned are w_hi themselves
    lo, hi = math.log(_ETA_MIN), math.log(2.0 / eps)
    w_hi = _boltzmann(x, math.exp(hi))
    if _kl_to_uniform(w_hi) > eps:  # only by round-off when ε is below ~1e-30
        return uniform, math.inf
    w_lo = _boltzmann(x, _ETA_MIN)
    if _kl_to_uniform(w_lo) <= eps:  # near-ties at the minimum: the bracket's end
        return w_lo, _ETA_MIN * span
    while hi - lo > _LOG_ETA_TOL:
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:
            break
        w = _boltzmann(x, math.exp(mid))
        if _kl_to_uniform(w) > eps:
            lo = mid
        else:
            hi, w_hi = mid, w
    return w_hi, math.exp(hi) * span


class EpisodicREPS(GaussianSearch):
    """Episodic REPS: KL-bounded weights of the samples, then a weighted Gaussian fit.

    Parameters
    ----------
    theta0 : array_like, shape (P,)
        μ₀, the start.
    exploration : float or array_like, shape (P,)
        Σ₀ = diag(exploration²), every entry > 0.
    n_rollouts : int
        K >= 2 samples (rollouts) per update; default 20.
    epsilon : float
        ε > 0, the bound of KL(w ‖ uniform); default 0.5.
    min_std : float or array_like, shape (P,)
        Lower bound >= 0 of every standard deviation after an update; default 0.
    covariance : {"diagonal", "full"}
        The shape of Σ; default ``"diagonal"``.
    seed : int, Generator, SeedSequence or None
        Seed of the method's own Generator.
    """

    weights = staticmethod(reps_weights)

    def __init__(
        self,
        theta0: ArrayLike,
        exploration: ArrayLike,
        *,
        n_rollouts: int = 20,
        epsilon: float = 0.5,
        min_std: ArrayLike = 0.0,
        covariance: Literal["diagonal", "full"] = "diagonal",
        seed: SeedLike = None,
    ) -> None:
        super().__init__(theta0, exploration, n_rollouts, covariance, seed)
        self.epsilon = positive(epsilon, "epsilon")
        self.min_std = min_std_bound(min_std, self.n_params)

    def __repr__(self) -> str:
        return (
            f"EpisodicREPS(n_rollouts={self.n_rollouts}, epsilon={self.epsilon}, "
            f"min_std={self.min_std.tolist()}, covariance={self.covariance!r})"
        )

    def _tell(self, request: ParameterRollouts, costs: ArrayLike) -> dict[str, float]:
        """The KL-bounded weights and the weighted maximum-likelihood Gaussian.

        Parameters
        ----------
        request : ParameterRollouts
            The samples evaluated.
        costs : array_like, shape (K,)
            Their rollouts' total costs.

        Returns
        -------
        dict of str to float
            ``"std"`` (root mean square of the new standard deviations), ``"eta"`` (η),
            ``"kl"`` (KL(w ‖ uniform), at most ε, always) and
            ``"ess"`` (1 / Σ w_i²).
        """
        th, c = told(request, costs, self.n_rollouts, self.n_params)
        w, eta = reps_weights(c, self.epsilon)
        mean = w @ th
        dev = th - mean
        sq = float(w @ w)
        cov = (dev.T * w) @ dev / (1 - sq) if sq < 1 else np.zeros_like(self._cov)
        self._set(mean, cov, self.min_std**2)
        return {
            **self._diagnostics(),
            "eta": eta,
            "kl": _kl_to_uniform(w),
            "ess": 1.0 / sq,
        }
