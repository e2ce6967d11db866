r"""The natural gradient: a vanilla estimate premultiplied by the inverse Fisher information.

The Fisher information of the trajectory distribution, F = E[S Sᵀ] with S = Σ_t s_t
the score of a rollout, is estimated from the batch's scores, damped, and solved::

    F̂ = mean_i S_i S_iᵀ                 (scores (K, P): one score per rollout)
    F̂ = mean_i Σ_t s_{i,t} s_{i,t}ᵀ     (scores (K, N, P): per-step scores)
    d  = (F̂ + λ I)⁻¹ ĝ

The two F̂ have the same expectation, because scores of different steps are
uncorrelated (E[s_t s_τᵀ] = 0, t ≠ τ); the per-step form usually has the lower
variance. d is the steepest-descent direction in the KL metric (the second-order
expansion KL(p_θ ‖ p_{θ+δ}) ≈ ½ δᵀ F δ). It is a ratio of estimates, so consistent
with bias O(1/K), not unbiased: E[d] → F⁻¹ ∇J only as K grows.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde.checks import finite_array, nonnegative

from ._estimators import GradientEstimate

__all__ = ["NaturalGradient", "fisher_information"]


def _score_terms(score: ArrayLike) -> NDArray[np.float64]:
    """Per-rollout Fisher terms M_i, shape (K, P, P)."""
    s = finite_array(score, "score")
    if s.ndim == 2 and s.shape[0] >= 2 and s.shape[1] >= 1:
        return s[:, :, None] * s[:, None, :]
    if s.ndim == 3 and s.shape[0] >= 2 and s.shape[1] >= 1 and s.shape[2] >= 1:
        return np.einsum("itp,itq->ipq", s, s)
    raise ValueError(f"score must have shape (K, P) or (K, N, P) with K >= 2, got {s.shape}")


def fisher_information(score: ArrayLike) -> NDArray[np.float64]:
    """F̂ = mean_i S_i S_iᵀ (scores (K, P)) or mean_i Σ_t s_{i,t} s_{i,t}ᵀ (scores (K, N, P)).

    Parameters
    ----------
    score : array_like, shape (K, P) or (K, N, P)
        Rollout scores, or per-step scores; K >= 2, finite.

    Returns
    -------
    ndarray, shape (P, P)
    """
    return _score_terms(score).mean(0)


@dataclass(frozen=True)
class NaturalGradient:
    """d = (F̂ + λ I)⁻¹ ĝ for a vanilla estimate ĝ of the same K rollouts.

    Parameters
    ----------
    damping : float
        δ >= 0. ``damping_scale="trace"`` (default) uses λ = δ · tr(F̂) / P, a damping
        relative to the mean eigenvalue, so it does not depend on the units of θ;
        ``"fixed"`` uses λ = δ. The default δ = 1e-3 only guards against a singular
        F̂; with δ = 0 a singular F̂ is an error.
    damping_scale : {"trace", "fixed"}
    """

    damping: float = 1e-3
    damping_scale: Literal["trace", "fixed"] = "trace"

    def __post_init__(self) -> None:
        object.__setattr__(self, "damping", nonnegative(self.damping, "damping"))
        if self.damping_scale not in ("trace", "fixed"):
            raise ValueError(
                f"damping_scale must be 'trace' or 'fixed', got {self.damping_scale!r}"
            )

    def __call__(self, score: ArrayLike, estimate: GradientEstimate) -> GradientEstimate:
        """The natural direction of ``estimate``, with delta-method standard errors.

        Parameters
        ----------
        score : array_like, shape (K, P) or (K, N, P)
            The scores of the K rollouts ``estimate`` was computed from (per rollout,
            or per step), finite.
        estimate : GradientEstimate
            The vanilla estimate ĝ (P,), e.g. from :class:`LikelihoodRatio` or
            :class:`GPOMDP`; its ``per_sample`` must have K rows.

        Returns
        -------
        GradientEstimate
            ``gradient`` d = (F̂ + λI)⁻¹ ĝ; ``per_sample`` (K, P) d + φ_i with the
            delta-method influence φ_i = A⁻¹ K wᵢ (g_i − ĝ) − A⁻¹ (M_i − F̂ + λ_i′ I) d
            (A = F̂ + λI, M_i rollout i's Fisher term, λ_i′ its share of λ), whose mean
            is d (for self-normalised weights, e.g. :class:`FreeEnergy`, φ_i omits the
            score centring's own influence; it is exact for equal weights);
            ``stderr`` their standard error; ``weights`` 1/K; ``value``,
            ``value_stderr``, ``ess`` and ``n_paths`` those of ``estimate``.

        Raises
        ------
        ValueError
            If the shapes disagree or F̂ + λI is singular.
        """
        if not isinstance(estimate, GradientEstimate):
            raise TypeError(f"estimate must be a GradientEstimate, got {type(estimate).__name__}")
        terms = _score_terms(score)
        k, p, _ = terms.shape
        g = np.asarray(estimate.gradient, dtype=float)
        per = np.asarray(estimate.per_sample, dtype=float)
        w = np.asarray(estimate.weights, dtype=float)
        if g.shape != (p,) or per.shape != (k, p) or w.shape != (k,):
            raise ValueError(
                f"estimate must come from the K = {k} rollouts of score with P = {p}: "
                f"gradient {g.shape}, per_sample {per.shape}, weights {w.shape}"
            )
        fisher = terms.mean(0)
        scale = np.trace(fisher) / p if self.damping_scale == "trace" else 1.0
        lam = self.damping * scale
        a = fisher + lam * np.eye(p)
        try:
            direction = np.linalg.solve(a, g)
        except np.linalg.LinAlgError:
            raise ValueError(
                "F̂ + λI is singular: the scores do not span every parameter direction; "
                "use damping > 0"
            ) from None
        dev = terms - fisher  # (K, P, P)
        if self.damping_scale == "trace":
            dlam = self.damping * np.trace(dev, axis1=1, axis2=2) / p
            dev = dev + dlam[:, None, None] * np.eye(p)
        rhs = k * w[:, None] * (per - g) - dev @ direction  # (K, P)
        influence = np.linalg.solve(a, rhs.T).T
        per_sample = direction + influence
        return GradientEstimate(
            gradient=direction,
            stderr=per_sample.std(0, ddof=1) / np.sqrt(k),
            value=estimate.value,
            value_stderr=estimate.value_stderr,
            ess=estimate.ess,
            n_paths=estimate.n_paths,
            per_sample=per_sample,
            weights=np.full(k, 1.0 / k),
        )
