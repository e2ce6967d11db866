r"""The cross-entropy method (Rubinstein 1999; Mannor, Rubinstein & Gat 2003) on ask/tell.

The search distribution is a Gaussian N(μ, Σ), Σ diagonal (default) or full. Each
update samples K parameter vectors θ_i ~ N(μ, Σ), keeps the n_e = ⌈ρ_e K⌉ with the
lowest costs (the elites E; ties broken by sample order) and refits the Gaussian to
them by maximum likelihood, smoothed (Rubinstein & Kroese 2004, §3.4 "smoothed
updating") and with optional extra noise (Szita & Lőrincz 2006, "noisy CEM")::

    μ_E = (1/n_e) Σ_{i∈E} θ_i
    Σ_E = (1/n_e) Σ_{i∈E} (θ_i − μ_E)(θ_i − μ_E)ᵀ
    μ'  = α μ_E + (1 − α) μ
    Σ'  = α Σ_E + (1 − α) Σ + diag(extra_std²)      (diagonal part only when diagonal)

Defaults: ρ_e = 0.2 (the "ρ" of Mannor et al. 2003 and Rubinstein & Kroese), α = 1 (no
smoothing), no extra noise; K = 20 per update is a setting of this package, not a
reference value.

Elite fraction 1 keeps the mean: every sample is an elite and μ' = α θ̄ + (1 − α) μ,
where θ̄ = (1/K) Σ_i θ_i is the sample mean, so E[μ'] = μ for θ_i ~ N(μ, Σ) whatever
the costs; exactly, samples symmetric about μ (θ̄ = μ) leave μ unchanged.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from fepg.sde import SeedLike
from fepg.sde.checks import finite, positive
from fepg.tasks import ParameterRollouts

from ._ask_tell import GaussianSearch, min_std_bound, told

__all__ = ["CEM"]


class CEM(GaussianSearch):
    """The cross-entropy method: a Gaussian refitted to the elite fraction of its samples.

    Parameters
    ----------
    theta0 : array_like, shape (P,)
        μ₀, the start.
    exploration : float or array_like, shape (P,)
        Σ₀ = diag(exploration²), every entry > 0.
    n_rollouts : int
        K >= 2 samples (rollouts) per update; default 20.
    elite_fraction : float
        ρ_e in (0, 1]; n_e = ⌈ρ_e K⌉ elites; default 0.2.
    smoothing : float
        α in (0, 1]: the weight of the elite fit (1: none); default 1.
    extra_std : float or array_like, shape (P,)
        Standard deviation >= 0 of the noise added to Σ after each refit; default 0.
    covariance : {"diagonal", "full"}
        The shape of Σ; default ``"diagonal"``.
    seed : int, Generator, SeedSequence or None
        Seed of the method's own Generator.
    """

    def __init__(
        self,
        theta0: ArrayLike,
        exploration: ArrayLike,
        *,
        n_rollouts: int = 20,
        elite_fraction: float = 0.2,
        smoothing: float = 1.0,
        extra_std: ArrayLike = 0.0,
        covariance: Literal["diagonal", "full"] = "diagonal",
        seed: SeedLike = None,
    ) -> None:
        super().__init__(theta0, exploration, n_rollouts, covariance, seed)
        rho = finite(elite_fraction, "elite_fraction")
        if not 0 < rho <= 1:
            raise ValueError(f"elite_fraction must be in (0, 1], got {elite_fraction!r}")
        alpha = positive(smoothing, "smoothing")
        if alpha > 1:
            raise ValueError(f"smoothing must be in (0, 1], got {smoothing!r}")
        self.elite_fraction = rho
        self.smoothing = alpha
        self.extra_std = min_std_bound(extra_std, self.n_params)
        # ⌈ρ K⌉ with a guard against 0.2 * 20 = 4.000000000000001
        self.n_elite = max(1, min(self.n_rollouts, math.ceil(rho * self.n_rollouts - 1e-9)))
        if self.n_elite < 2 and alpha == 1 and not np.any(self.extra_std > 0):
            raise ValueError(
                f"elite_fraction {rho} of n_rollouts {self.n_rollouts} keeps {self.n_elite} "
                "elite, whose covariance is 0: the search would collapse after one update; "
                "give n_rollouts * elite_fraction >= 2, smoothing < 1 or extra_std > 0"
            )

    def __repr__(self) -> str:
        return (
            f"CEM(n_rollouts={self.n_rollouts}, elite_fraction={self.elite_fraction}, "
            f"smoothing={self.smoothing}, extra_std={self.extra_std.tolist()}, "
            f"covariance={self.covariance!r})"
        )

    def _tell(self, request: ParameterRollouts, costs: ArrayLike) -> dict[str, float]:
        """Refit N(μ, Σ) to the elites (module docstring).

        Parameters
        ----------
        request : ParameterRollouts
            The samples evaluated.
        costs : array_like, shape (K,)
            Their rollouts' total costs.

        Returns
        -------
        dict of str to float
            ``"std"``: the root mean square of the new standard deviations.
        """
        th, c = told(request, costs, self.n_rollouts, self.n_params)
        elite = th[np.argsort(c, kind="stable")[: self.n_elite]]
        mu_e = elite.mean(axis=0)
        dev = elite - mu_e
        cov_e = dev.T @ dev / self.n_elite
        a = self.smoothing
        mean = a * mu_e + (1 - a) * self._mean
        cov = a * cov_e + (1 - a) * self._cov + np.diag(self.extra_std**2)
        self._set(mean, cov)
        return self._diagnostics()
