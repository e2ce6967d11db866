"""Likelihood-ratio and free-energy gradient estimators from rollout costs and scores.

An estimator turns a batch of K rollouts — costs L (K,), scores s (K, P) and, when
the cost depends on θ directly, ∇_θL (K, P) — into a :class:`GradientEstimate`.
Estimators are small frozen objects (their settings) with one ``__call__``, so a
training loop takes any of them, the rest of the policy-search family included.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import logsumexp

from fepg.sde.checks import flag, positive

__all__ = [
    "BASELINES",
    "FreeEnergy",
    "GradientEstimate",
    "LikelihoodRatio",
    "free_energy",
    "likelihood_ratio",
    "parameter_noise_score",
]

BASELINES: tuple[str, ...] = ("leave_one_out", "batch_mean", "optimal", "none")
"""The baselines of :class:`LikelihoodRatio`."""


@dataclass(frozen=True)
class GradientEstimate:
    """A gradient estimate with its uncertainty.

    Attributes
    ----------
    gradient : ndarray, shape (P,)
    stderr : ndarray, shape (P,)
        Standard error of each entry (delta method for self-normalised weights
        and the batch-mean score).
    value : float
        Estimate of the objective (E[L], or the free energy ξ).
    value_stderr : float
        Standard error of ``value``.
    ess : float
        Effective sample size 1 / Σ wᵢ² (K for equal weights).
    n_paths : int
        Number of rollouts K.
    per_sample : ndarray, shape (K, P)
        The per-rollout terms g_i whose (weighted) mean is the gradient.
    weights : ndarray, shape (K,)
        The weights of those terms (1/K, or softmax(∓ρL)).
    """

    gradient: NDArray[np.float64]
    stderr: NDArray[np.float64]
    value: float
    value_stderr: float
    ess: float
    n_paths: int
    per_sample: NDArray[np.float64]
    weights: NDArray[np.float64]


def _floats(value, name: str) -> NDArray[np.float64]:
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of floats, got {value!r:.60}") from None


def _check_batch(cost, score, cost_grad):
    cost = _floats(cost, "cost")
    score = _floats(score, "score")
    if cost.ndim != 1 or cost.size < 2:
        raise ValueError(f"cost must have shape (K,) with K >= 2, got shape {cost.shape}")
    k = cost.size
    if score.ndim != 2 or score.shape[0] != k:
        raise ValueError(f"score must have shape ({k}, P), got shape {score.shape}")
    if not np.all(np.isfinite(cost)):
        bad = np.flatnonzero(~np.isfinite(cost))
        raise ValueError(f"cost is NaN or inf for rollouts {bad[:10].tolist()}")
    if not np.all(np.isfinite(score)):
        raise ValueError("score contains NaN or inf")
    if cost_grad is None:
        cost_grad = np.zeros_like(score)
    else:
        cost_grad = _floats(cost_grad, "cost_grad")
        if cost_grad.shape != score.shape:
            raise ValueError(
                f"cost_grad must have the shape of score {score.shape}, got {cost_grad.shape}"
            )
        if not np.all(np.isfinite(cost_grad)):
            raise ValueError("cost_grad contains NaN or inf")
    return cost, score, cost_grad


@dataclass(frozen=True)
class LikelihoodRatio:
    """∇E[L] = E[∇_θL] + E[(L − b) s]: REINFORCE with any score.

    With the Girsanov score of a path (:func:`girsanov_score`) this is the
    likelihood-ratio gradient of the free-energy paper's Lemma 1; with the score ``ε/σ`` of Gaussian
    parameter noise θ + σε (:func:`parameter_noise_score`) it is parameter-space
    REINFORCE (the PGSD paper's comparator).

    Parameters
    ----------
    baseline : {"leave_one_out", "batch_mean", "optimal", "none"}
        ``"leave_one_out"`` (default): b_i = mean of the *other* rollouts' costs, which
        keeps the estimator exactly unbiased; ``"batch_mean"``: the batch mean of all K costs
        (b_i depends on L_i: bias O(1/K)); ``"optimal"``: the variance-optimal
        per-parameter baseline b_j = E[s_j² L] / E[s_j²], estimated from the batch
        (bias O(1/K)); ``"none"``: b = 0.
    """

    baseline: Literal["leave_one_out", "batch_mean", "optimal", "none"] = "leave_one_out"

    def __post_init__(self) -> None:
        if self.baseline == "mean":
            raise ValueError(
                "baseline 'mean' is ambiguous and was renamed: the leave-one-out mean (what "
                "LikelihoodRatio('mean') computed before) is 'leave_one_out', the batch mean "
                "of all K costs is 'batch_mean'"
            )
        if self.baseline not in BASELINES:
            raise ValueError(f"baseline must be one of {BASELINES}, got {self.baseline!r}")

    def __call__(
        self, cost: ArrayLike, score: ArrayLike, cost_grad: ArrayLike | None = None
    ) -> GradientEstimate:
        """Estimate from costs (K,), scores (K, P) and optional ∇_θL (K, P).

        Parameters
        ----------
        cost : array_like, shape (K,)
            Rollout costs L_i, K >= 2, finite.
        score : array_like, shape (K, P)
            Scores s_i (e.g. Girsanov or ``ε/σ``), finite.
        cost_grad : array_like, shape (K, P), optional
            ∇_θL_i, the cost's explicit dependence on θ; zero when omitted.

        Returns
        -------
        GradientEstimate
            ``gradient`` = mean of ``per_sample`` g_i = ∇_θL_i + (L_i − b_i) s_i,
            ``stderr`` their standard error (ddof = 1), ``value`` = mean cost,
            equal weights 1/K and ``ess`` = K.

        Raises
        ------
        ValueError
            If the shapes disagree, K < 2 or an input holds NaN or inf.
        """
        cost, score, cost_grad = _check_batch(cost, score, cost_grad)
        k = cost.size
        if self.baseline == "none":
            b = np.zeros((k, 1))
        elif self.baseline == "leave_one_out":
            b = ((cost.sum() - cost) / (k - 1))[:, None]
        elif self.baseline == "batch_mean":
            b = np.full((k, 1), cost.mean())
        else:
            s2 = score**2
            b = ((s2 * cost[:, None]).sum(0) / np.maximum(s2.sum(0), 1e-300))[None, :]
        terms = cost_grad + (cost[:, None] - b) * score
        return GradientEstimate(
            gradient=terms.mean(0),
            stderr=terms.std(0, ddof=1) / np.sqrt(k),
            value=float(cost.mean()),
            value_stderr=float(cost.std(ddof=1) / np.sqrt(k)),
            ess=float(k),
            n_paths=k,
            per_sample=terms,
            weights=np.full(k, 1.0 / k),
        )


@dataclass(frozen=True)
class FreeEnergy:
    r"""Free-energy gradient (Lemma 2 / Theorem 1): ∇ξ = −(1/ρ) E_Q[s] + E_Q[∇_θL].

    ``risk="seeking"`` estimates ξ = −(1/ρ) log E[exp(−ρL)] with self-normalised
    weights w = softmax(−ρL); ``risk="averse"`` estimates ξ⁺ = (1/ρ) log E[exp(ρL)]
    (gradient +(1/ρ) E_Q⁺[s] + E_Q⁺[∇L], w = softmax(ρL)). All exponentials go
    through log-sum-exp, so costs of any size give finite weights.

    Parameters
    ----------
    rho : float
        Risk sensitivity ρ > 0.
    risk : {"seeking", "averse"}
    center_score : bool
        Replace sᵢ by sᵢ − s̄ (a control variate: E[s] = 0 leaves the estimator
        consistent and removes the −(1/ρ)s̄ term whose variance grows as ρ → 0).
    rho_scale : {"fixed", "range"}
        ``"range"`` uses ρ / (max L − min L) of the batch (PI²-style: ρ then
        reads as a sensitivity per cost range, so it needs no retuning when costs
        change scale).
    """

    rho: float = 1.0
    risk: Literal["seeking", "averse"] = "seeking"
    center_score: bool = True
    rho_scale: Literal["fixed", "range"] = "fixed"

    def __post_init__(self) -> None:
        object.__setattr__(self, "rho", positive(self.rho, "rho"))
        object.__setattr__(self, "center_score", flag(self.center_score, "center_score"))
        if self.risk not in ("seeking", "averse"):
            raise ValueError(f"risk must be 'seeking' or 'averse', got {self.risk!r}")
        if self.rho_scale not in ("fixed", "range"):
            raise ValueError(f"rho_scale must be 'fixed' or 'range', got {self.rho_scale!r}")

    def effective_rho(self, cost: NDArray[np.float64]) -> float:
        """ρ used for this batch (ρ, or ρ / cost range).

        Parameters
        ----------
        cost : ndarray, shape (K,)
            The batch's path costs (their range scales ρ with ``rho_scale="range"``).

        Returns
        -------
        float
            The ρ of this batch.
        """
        if self.rho_scale == "fixed":
            return float(self.rho)
        spread = float(cost.max() - cost.min())
        return float(self.rho) / spread if spread > 0 else float(self.rho)

    def __call__(
        self, cost: ArrayLike, score: ArrayLike, cost_grad: ArrayLike | None = None
    ) -> GradientEstimate:
        """Estimate from costs (K,), scores (K, P) and optional ∇_θL (K, P).

        Parameters
        ----------
        cost : array_like, shape (K,)
            Rollout costs L_i, K >= 2, finite.
        score : array_like, shape (K, P)
            Scores s_i, finite; centred over the batch when ``center_score``.
        cost_grad : array_like, shape (K, P), optional
            ∇_θL_i, the cost's explicit dependence on θ; zero when omitted.

        Returns
        -------
        GradientEstimate
            ``gradient`` = Σ wᵢ gᵢ with gᵢ = ∇_θL_i ∓ (1/ρ) sᵢ (``per_sample``) and
            w = softmax(∓ρL) (``weights``; − for ``"seeking"``), ``value`` = the
            free energy ξ (or ξ⁺), standard errors by the delta method, ``ess`` =
            1 / Σ wᵢ²; ρ is :meth:`effective_rho` of the batch.

        Raises
        ------
        ValueError
            If the shapes disagree, K < 2 or an input holds NaN or inf.
        """
        cost, score, cost_grad = _check_batch(cost, score, cost_grad)
        k = cost.size
        rho = self.effective_rho(cost)
        sign = -1.0 if self.risk == "seeking" else 1.0
        a = sign * rho * cost
        lse = logsumexp(a)
        w = np.exp(a - lse)
        value = sign * (lse - np.log(k)) / rho
        s = score - score.mean(0) if self.center_score else score
        terms = cost_grad + (sign / rho) * s
        gradient = w @ terms
        # delta method on the ratio of means (and on s̄ when centred): influence of rollout i
        influence = k * w[:, None] * (terms - gradient)
        if self.center_score:
            influence -= (sign / rho) * s
        stderr = np.sqrt((influence**2).sum(0) / (k * (k - 1)))
        # delta method: Var(log Ȳ) ≈ Var(Y) / (K Ȳ²) = (K Σw² − 1) / (K − 1), Y = e^a
        w2 = float(np.sum(w**2))
        value_stderr = float(np.sqrt(max(k * w2 - 1.0, 0.0) / (k - 1)) / rho)
        return GradientEstimate(
            gradient=gradient,
            stderr=stderr,
            value=float(value),
            value_stderr=value_stderr,
            ess=1.0 / w2,
            n_paths=k,
            per_sample=terms,
            weights=w,
        )


def likelihood_ratio(
    cost: ArrayLike,
    score: ArrayLike,
    cost_grad: ArrayLike | None = None,
    *,
    baseline: Literal["leave_one_out", "batch_mean", "optimal", "none"] = "leave_one_out",
) -> GradientEstimate:
    """``LikelihoodRatio(baseline)(cost, score, cost_grad)``: ∇E[L] and its standard error.

    Parameters
    ----------
    cost : array_like, shape (K,)
    score : array_like, shape (K, P)
    cost_grad : array_like, shape (K, P), optional
        ∇_θL of each rollout (the cost's explicit dependence on θ).
    baseline : {"leave_one_out", "batch_mean", "optimal", "none"}
        As :class:`LikelihoodRatio`.

    Returns
    -------
    GradientEstimate
    """
    return LikelihoodRatio(baseline)(cost, score, cost_grad)


def free_energy(
    cost: ArrayLike,
    score: ArrayLike,
    cost_grad: ArrayLike | None = None,
    *,
    rho: float,
    risk: Literal["seeking", "averse"] = "seeking",
    center_score: bool = True,
    rho_scale: Literal["fixed", "range"] = "fixed",
) -> GradientEstimate:
    """``FreeEnergy(...)(cost, score, cost_grad)``: ∇ξ, ξ, ESS and standard errors.

    Parameters
    ----------
    cost : array_like, shape (K,)
    score : array_like, shape (K, P)
    cost_grad : array_like, shape (K, P), optional
    rho : float
        ρ > 0.
    risk : {"seeking", "averse"}
    center_score : bool
    rho_scale : {"fixed", "range"}

    Returns
    -------
    GradientEstimate
        ∇ξ (or ∇ξ⁺), the objective estimate, ESS, weights and standard errors.
    """
    return FreeEnergy(rho, risk, center_score, rho_scale)(cost, score, cost_grad)


def parameter_noise_score(noise: ArrayLike, sigma: float) -> NDArray[np.float64]:
    """The score ``∇_θ log N(θ + σε; θ, σ² I) = ε / σ`` of Gaussian parameter noise.

    With it, :class:`LikelihoodRatio` is parameter-space REINFORCE: episode i runs
    ``θ + σ ε_i`` and ``ĝ = 1/K Σ_i (J_i − b_i) ε_i / σ``.

    Parameters
    ----------
    noise : array_like, shape (K, ...)
        The standard normal ε_i, one row (of any trailing shape, e.g. (d, m)) per episode.
    sigma : float
        σ > 0.

    Returns
    -------
    ndarray, shape (K, P)
        ε flattened per row (P = the size of one ε_i), divided by σ.
    """
    eps = _floats(noise, "noise")
    if eps.ndim < 2:
        raise ValueError(
            f"noise must have shape (K, ...) with one row per episode, got {eps.shape}"
        )
    if not np.all(np.isfinite(eps)):
        raise ValueError("noise contains NaN or inf")
    return eps.reshape(eps.shape[0], -1) / positive(sigma, "sigma")
