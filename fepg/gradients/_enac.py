r"""Episodic Natural Actor-Critic (eNAC, Peters & Schaal 2008): the natural gradient by regression.

Regress each rollout's cost on its score and a constant (the compatible function
approximation of the episodic case)::

    L_i ≈ S_iᵀ w + v,        S_i = Σ_t ∇_θ log π(u_t | s_t)     (least squares over i)

In the population, E[S] = 0 gives w = E[S Sᵀ]⁻¹ E[S L] = F⁻¹ ∇J, the natural gradient,
and v = E[L] = J: the intercept is the baseline the regression chooses. The batch
estimate is ordinary least squares: consistent, bias O(1/K).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fepg.sde.checks import finite_array

from ._estimators import GradientEstimate

__all__ = ["EpisodicNAC"]


@dataclass(frozen=True)
class EpisodicNAC:
    """eNAC: least squares of the costs on ``[score, 1]``; the slope is the natural gradient.

    No settings: the estimator is the plain least-squares solution (K >= P + 2 rollouts
    and a full-rank design are needed).
    """

    def __call__(self, cost: ArrayLike, score: ArrayLike) -> GradientEstimate:
        """Estimate F⁻¹∇J (and J) from rollout costs and rollout scores.

        Parameters
        ----------
        cost : array_like, shape (K,)
            Rollout costs L_i (discounted returns to minimise), finite.
        score : array_like, shape (K, P)
            Rollout scores S_i = Σ_t ∇_θ log π(u_t | s_t), finite; K >= P + 2.

        Returns
        -------
        GradientEstimate
            ``gradient`` w (P,), ``value`` the intercept v (an estimate of J);
            ``per_sample`` (K, P) the terms w + K [(XᵀX)⁻¹ x_i e_i]_{1..P} (X the
            design [S, 1], e the residuals), whose mean is w since Xᵀe = 0, so
            ``stderr`` is the heteroskedasticity-robust (sandwich, HC0 · K/(K−1))
            standard error; ``value_stderr`` likewise for v; equal weights, ``ess`` K.

        Raises
        ------
        ValueError
            If the shapes disagree, K < P + 2, an input holds NaN or inf, or the design
            is rank deficient (a score entry constant over the batch).
        """
        y = finite_array(cost, "cost")
        s = finite_array(score, "score")
        if y.ndim != 1:
            raise ValueError(f"cost must have shape (K,), got shape {y.shape}")
        k = y.size
        if s.ndim != 2 or s.shape[0] != k or s.shape[1] < 1:
            raise ValueError(f"score must have shape ({k}, P), got shape {s.shape}")
        p = s.shape[1]
        if k < p + 2:
            raise ValueError(f"eNAC needs K >= P + 2 = {p + 2} rollouts, got K = {k}")
        x = np.hstack([s, np.ones((k, 1))])
        gram = x.T @ x
        if np.linalg.matrix_rank(gram) < p + 1:
            raise ValueError(
                "the design [score, 1] is rank deficient: a score entry (or a combination) "
                "is constant over the batch"
            )
        coef = np.linalg.solve(gram, x.T @ y)
        resid = y - x @ coef
        influence = k * np.linalg.solve(gram, (x * resid[:, None]).T).T  # (K, P+1)
        per = coef + influence
        se = per.std(0, ddof=1) / np.sqrt(k)
        return GradientEstimate(
            gradient=coef[:p],
            stderr=se[:p],
            value=float(coef[p]),
            value_stderr=float(se[p]),
            ess=float(k),
            n_paths=k,
            per_sample=per[:, :p],
            weights=np.full(k, 1.0 / k),
        )
