r"""PGPE (Sehnke et al. 2010): policy gradients with parameter-based exploration.

Each rollout runs a deterministic policy with parameters θ_i = μ + σ ∘ ε_i,
ε_i ~ N(0, I), and PGPE follows the gradient of the Gaussian-smoothed cost
J_σ(μ, σ) = E_ε[J(μ + σ ∘ ε)] with respect to μ *and* σ. With the scores of the
Gaussian, ∂/∂μ log N = ε/σ and ∂/∂σ log N = (ε² − 1)/σ (elementwise)::

    plain:      g_μ = mean_i (L_i − b_i) ε_i / σ,         g_σ = mean_i (L_i − b_i)(ε_i² − 1)/σ
    symmetric:  g_μ = mean_i (L⁺_i − L⁻_i)/2 · ε_i / σ,   g_σ = mean_i (L̄_i − b_i)(ε_i² − 1)/σ

where the symmetric (antithetic) version rolls out μ + σ ∘ ε_i and μ − σ ∘ ε_i, and
L̄_i = (L⁺_i + L⁻_i)/2. The antithetic difference needs no baseline for μ (a
constant cancels) and removes the even part of J from g_μ. Both versions are exactly
unbiased for ∇_μ J_σ and ∇_σ J_σ with the leave-one-out baseline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde.checks import finite_array, flag

from ._estimators import GradientEstimate

__all__ = ["PGPE", "PGPE_BASELINES", "pgpe_parameters"]

PGPE_BASELINES: tuple[str, ...] = ("leave_one_out", "batch_mean", "none")
"""The baselines of :class:`PGPE`."""


def _mean_std(mean: ArrayLike, std: ArrayLike) -> tuple[NDArray, NDArray]:
    mu = finite_array(mean, "mean")
    if mu.ndim != 1 or mu.size < 1:
        raise ValueError(f"mean must have shape (P,), got shape {mu.shape}")
    sd = finite_array(std, "std")
    if sd.ndim == 0:
        sd = np.full(mu.shape, float(sd))
    if sd.shape != mu.shape:
        raise ValueError(f"std must be a number or have shape {mu.shape}, got shape {sd.shape}")
    if np.any(sd <= 0):
        raise ValueError(f"std must be > 0 in every entry, got {sd.tolist()}")
    return mu, sd


def pgpe_parameters(
    mean: ArrayLike, std: ArrayLike, noise: ArrayLike, *, symmetric: bool = False
) -> NDArray[np.float64]:
    """The parameters to roll out: μ + σ ∘ ε_i (and μ − σ ∘ ε_i when symmetric).

    Parameters
    ----------
    mean : array_like, shape (P,)
        μ.
    std : float or array_like, shape (P,)
        σ > 0.
    noise : array_like, shape (K, P)
        Standard normal ε_i.
    symmetric : bool
        Also return the mirrored parameters.

    Returns
    -------
    ndarray, shape (K, P) or, when symmetric, (K, 2, P)
        Row i: θ_i (or [μ + σ∘ε_i, μ − σ∘ε_i]).
    """
    mu, sd = _mean_std(mean, std)
    eps = finite_array(noise, "noise")
    if eps.ndim != 2 or eps.shape[1] != mu.size:
        raise ValueError(f"noise must have shape (K, {mu.size}), got shape {eps.shape}")
    flag(symmetric, "symmetric")
    plus = mu + sd * eps
    if not symmetric:
        return plus
    return np.stack([plus, mu - sd * eps], axis=1)


@dataclass(frozen=True)
class PGPE:
    """The PGPE gradient of the smoothed cost with respect to (μ, σ).

    Parameters
    ----------
    symmetric : bool
        False (default): one rollout per ε_i, costs (K,). True: symmetric sampling,
        costs (K, 2) at μ ± σ∘ε_i.
    baseline : {"leave_one_out", "batch_mean", "none"}
        b_i for the σ-gradient (and, when not symmetric, the μ-gradient), from the
        costs L_i (or L̄_i): ``"leave_one_out"`` (default) the mean of the other rows
        (exactly unbiased), ``"batch_mean"`` the batch mean (bias O(1/K)), ``"none"`` 0.
    """

    symmetric: bool = False
    baseline: Literal["leave_one_out", "batch_mean", "none"] = "leave_one_out"

    def __post_init__(self) -> None:
        flag(self.symmetric, "symmetric")
        if self.baseline not in PGPE_BASELINES:
            raise ValueError(f"baseline must be one of {PGPE_BASELINES}, got {self.baseline!r}")

    def __call__(self, cost: ArrayLike, noise: ArrayLike, std: ArrayLike) -> GradientEstimate:
        """Estimate (∇_μ J_σ, ∇_σ J_σ) from the costs of the perturbed parameters.

        Parameters
        ----------
        cost : array_like, shape (K,) or, when symmetric, (K, 2)
            L_i at μ + σ∘ε_i (and, column 1, at μ − σ∘ε_i), K >= 2, finite.
        noise : array_like, shape (K, P)
            The ε_i the parameters were made from (:func:`pgpe_parameters`).
        std : float or array_like, shape (P,)
            σ > 0.

        Returns
        -------
        GradientEstimate
            ``gradient`` (2P,): [∂J_σ/∂μ (P), ∂J_σ/∂σ (P)]; ``per_sample`` (K, 2P) the
            per-row terms, ``stderr`` their standard error (ddof = 1); ``value`` the
            mean cost (an estimate of J_σ); ``n_paths`` K (2K when symmetric).

        Raises
        ------
        ValueError
            If the shapes disagree, K < 2, σ <= 0 or an input holds NaN or inf.
        """
        eps = finite_array(noise, "noise")
        if eps.ndim != 2 or eps.shape[0] < 2 or eps.shape[1] < 1:
            raise ValueError(f"noise must have shape (K, P) with K >= 2, got {eps.shape}")
        k, p = eps.shape
        _, sd = _mean_std(np.zeros(p), std)
        c = finite_array(cost, "cost")
        want = (k, 2) if self.symmetric else (k,)
        if c.shape != want:
            raise ValueError(f"cost must have shape {want}, got shape {c.shape}")
        # finite costs whose products would overflow: the estimate is linear in the costs,
        # so it is computed on costs scaled by a power of two and scaled back (exactly)
        big = float(np.abs(c).max()) if c.size else 0.0
        shift = math.frexp(big)[1] - 400 if big > 2.0**400 else 0  # squares stay finite
        if shift:
            c = np.ldexp(c, -shift)
        row = c.mean(1) if self.symmetric else c
        if self.baseline == "none":
            b = np.zeros(k)
        elif self.baseline == "leave_one_out":
            b = (row.sum() - row) / (k - 1)
        else:
            b = np.full(k, row.mean())
        centred = (row - b)[:, None]
        if self.symmetric:
            g_mu = ((c[:, 0] - c[:, 1]) / 2)[:, None] * eps / sd
        else:
            g_mu = centred * eps / sd
        g_sd = centred * (eps**2 - 1) / sd
        terms = np.hstack([g_mu, g_sd])
        out = [terms.mean(0), terms.std(0, ddof=1) / np.sqrt(k), row.mean(),
               row.std(ddof=1) / np.sqrt(k), terms]  # fmt: skip
        if shift:
            with np.errstate(over="ignore"):
                out = [np.ldexp(a, shift) for a in out]
            if not all(np.all(np.isfinite(a)) for a in out):
                raise FloatingPointError(
                    f"cost: the PGPE estimate of costs as large as {big:.3g} overflows float64; "
                    "rescale the task's cost"
                )
        gradient, stderr, value, value_stderr, terms = out
        return GradientEstimate(
            gradient=gradient,
            stderr=stderr,
            value=float(value),
            value_stderr=float(value_stderr),
            ess=float(k),
            n_paths=c.size,
            per_sample=terms,
            weights=np.full(k, 1.0 / k),
        )
