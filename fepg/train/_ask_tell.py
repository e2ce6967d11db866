r"""What the parameter-space methods of the policy-search family share.

A parameter-space method (:class:`fepg.train.Method`, in the style of ``cma``) asks for K
parameter vectors, one rollout each (:class:`fepg.tasks.ParameterRollouts`), is told the
total cost of each of those rollouts and updates its search distribution; ``tell``
returns the update's diagnostics (a flat dict of floats, the same keys at every update;
:func:`fepg.train.optimize` records them in the history). ``mean`` (P,) is its current
estimate of θ; ``n_rollouts`` is K, the rows of every ask.

A method takes a ``seed`` (int, Generator, SeedSequence or None) at construction and
draws its samples from its own Generator only, so the same seed gives the same run.
Its settings are keyword-only and checked at construction with :mod:`fepg.sde.checks`;
an unknown option is a ``TypeError`` naming it.

The Gaussian search distribution N(μ, Σ) shared by :class:`CEM`, :class:`PIBB` and
:class:`EpisodicREPS` samples θ_i = μ + Σ^{1/2} ε_i, ε_i ~ N(0, I) (Σ^{1/2} the symmetric
square root; ``std`` for a diagonal Σ).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde import SeedLike, root_seed
from fepg.sde.checks import count, finite_array, nonnegative, positive
from fepg.tasks import ParameterRollouts

from ._method import MethodBase
from ._rng import rng_state, set_rng_state

__all__ = ["COVARIANCES"]

COVARIANCES: tuple[str, ...] = ("diagonal", "full")
"""The covariance shapes of the Gaussian search distributions."""


def generator(seed: SeedLike) -> np.random.Generator:
    """The method's own Generator (PCG64) from any seed-like value."""
    return np.random.Generator(np.random.PCG64(root_seed(seed)))


def start(theta0: ArrayLike, exploration: ArrayLike) -> tuple[NDArray, NDArray]:
    """θ₀ (P,) and σ₀ (P,) checked: finite, P >= 1, σ₀ > 0 in every entry."""
    mu = finite_array(theta0, "theta0")
    if mu.ndim != 1 or mu.size < 1:
        raise ValueError(f"theta0 must have shape (P,) with P >= 1, got shape {mu.shape}")
    sd = finite_array(exploration, "exploration")
    if sd.ndim == 0:
        sd = np.full(mu.shape, float(sd))
    if sd.shape != mu.shape:
        raise ValueError(
            f"exploration must be a number or have shape {mu.shape}, got shape {sd.shape}"
        )
    if np.any(sd <= 0):
        raise ValueError(f"exploration must be > 0 in every entry, got {sd.tolist()}")
    return mu, sd


def told(
    request: ParameterRollouts, costs: ArrayLike, n_rollouts: int, n_params: int
) -> tuple[NDArray, NDArray]:
    """The request's ``thetas`` (K, P) and ``costs`` (K,) checked finite and of the
    method's K and P."""
    th = request.thetas
    if th.shape != (n_rollouts, n_params):
        raise ValueError(
            f"thetas must have shape ({n_rollouts}, {n_params}) (n_rollouts, P), "
            f"got shape {th.shape}"
        )
    c = finite_array(costs, "costs")
    if c.shape != (n_rollouts,):
        raise ValueError(f"costs must have shape ({n_rollouts},), got shape {c.shape}")
    return th, c


def state_array(state: dict, key: str, shape: tuple[int, ...]) -> NDArray[np.float64]:
    """``state[key]`` as a finite float array of ``shape`` (a copy); else a ValueError."""
    if not isinstance(state, dict) or key not in state:
        raise ValueError(f"the state has no entry {key!r}")
    value = np.array(state[key], dtype=float)
    if value.shape != shape or not np.all(np.isfinite(value)):
        raise ValueError(f"state[{key!r}] must be finite of shape {shape}, got shape {value.shape}")
    return value


def eliteness_value(eliteness: float) -> float:
    """The eliteness h of the exponential weights: > 0, or ``math.inf`` (greedy)."""
    if isinstance(eliteness, float) and eliteness == math.inf:
        return math.inf
    return positive(eliteness, "eliteness")


class DiagonalSearch(MethodBase):
    """μ and a diagonal σ (P,), read-only from outside: what PoWER and PI2 keep."""

    _mean: NDArray[np.float64]
    _std: NDArray[np.float64]
    _rng: np.random.Generator

    @property
    def n_params(self) -> int:
        """P, the number of parameters."""
        return int(self._mean.size)

    @property
    def mean(self) -> NDArray[np.float64]:
        """μ, shape (P,) (a copy)."""
        return self._mean.copy()

    @property
    def std(self) -> NDArray[np.float64]:
        """σ, shape (P,) (a copy)."""
        return self._std.copy()

    def _state(self) -> dict:
        """The method's state, without pickle: arrays and JSON-able values.

        Returns
        -------
        dict
            ``"mean"`` (P,), ``"std"`` (P,) and ``"rng"`` (the Generator's
            ``bit_generator.state``, a JSON-able dict).
        """
        return {"mean": self._mean.copy(), "std": self._std.copy(), "rng": rng_state(self._rng)}

    def _load_state(self, state: dict) -> None:
        """Continue from a state of :meth:`state` (of a method of the same settings).

        Parameters
        ----------
        state : dict
            ``"mean"`` (P,), ``"std"`` (P,), ``"rng"``.
        """
        p = self.n_params
        mean, std = state_array(state, "mean", (p,)), state_array(state, "std", (p,))
        set_rng_state(self._rng, state.get("rng"))
        self._mean, self._std = mean, std


def min_std_bound(min_std: ArrayLike, n_params: int) -> NDArray[np.float64]:
    """The lower bound of the standard deviations, (P,), each >= 0."""
    if np.ndim(min_std) == 0:
        return np.full(n_params, nonnegative(min_std, "min_std"))
    sd = finite_array(min_std, "min_std")
    if sd.shape != (n_params,) or np.any(sd < 0):
        raise ValueError(
            f"min_std must be a number >= 0 or ({n_params},) numbers >= 0, got {min_std!r}"
        )
    return sd


class GaussianSearch(MethodBase):
    """The Gaussian N(μ, Σ) shared by CEM, PI^BB and episodic REPS (not exported).

    Parameters
    ----------
    theta0 : array_like, shape (P,)
        μ₀.
    exploration : float or array_like, shape (P,)
        Σ₀ = diag(exploration²), every entry > 0.
    n_rollouts : int
        K >= 2 samples per ask.
    covariance : {"diagonal", "full"}
        The shape of Σ.
    seed : int, Generator, SeedSequence or None
        Seed of the method's own Generator.
    """

    def __init__(
        self,
        theta0: ArrayLike,
        exploration: ArrayLike,
        n_rollouts: int,
        covariance: Literal["diagonal", "full"],
        seed: SeedLike,
    ) -> None:
        mu, sd = start(theta0, exploration)
        self.n_rollouts = count(n_rollouts, "n_rollouts", minimum=2)
        if covariance not in COVARIANCES:
            raise ValueError(f"covariance must be one of {COVARIANCES}, got {covariance!r}")
        self.covariance = covariance
        self._mean = mu
        self._cov = np.diag(sd**2)
        self._rng = generator(seed)

    @property
    def n_params(self) -> int:
        """P, the number of parameters."""
        return int(self._mean.size)

    @property
    def mean(self) -> NDArray[np.float64]:
        """μ, shape (P,) (a copy)."""
        return self._mean.copy()

    @property
    def cov(self) -> NDArray[np.float64]:
        """Σ, shape (P, P) (a copy; diagonal when ``covariance="diagonal"``)."""
        return self._cov.copy()

    @property
    def std(self) -> NDArray[np.float64]:
        """The standard deviations √Σ_jj, shape (P,)."""
        return np.sqrt(np.diag(self._cov))

    def _state(self) -> dict:
        """The method's state, without pickle: arrays and JSON-able values.

        Returns
        -------
        dict
            ``"mean"`` (P,), ``"cov"`` (P, P) and ``"rng"`` (the Generator's
            ``bit_generator.state``, a JSON-able dict).
        """
        return {"mean": self.mean, "cov": self.cov, "rng": rng_state(self._rng)}

    def _load_state(self, state: dict) -> None:
        """Continue from a state of :meth:`state` (of a method of the same settings).

        Parameters
        ----------
        state : dict
            ``"mean"`` (P,), ``"cov"`` (P, P), ``"rng"``.
        """
        p = self.n_params
        mean, cov = state_array(state, "mean", (p,)), state_array(state, "cov", (p, p))
        set_rng_state(self._rng, state.get("rng"))
        self._mean, self._cov = mean, cov

    def _ask(self) -> ParameterRollouts:
        """K samples θ_i = μ + Σ^{1/2} ε_i, shape (K, P)."""
        eps = self._rng.standard_normal((self.n_rollouts, self.n_params))
        if self.covariance == "diagonal":
            return ParameterRollouts(self._mean + eps * self.std)
        lam, vec = np.linalg.eigh(self._cov)
        root = (vec * np.sqrt(np.maximum(lam, 0.0))) @ vec.T
        return ParameterRollouts(self._mean + eps @ root)

    def _set(self, mean: NDArray, cov: NDArray, min_var: NDArray | None = None) -> None:
        """New μ and Σ (symmetrised, diagonal kept when diagonal, variances >= ``min_var``)."""
        cov = (cov + cov.T) / 2
        if self.covariance == "diagonal":
            cov = np.diag(np.diag(cov))
        if min_var is not None:
            d = np.diag(cov)
            cov = cov + np.diag(np.maximum(min_var - d, 0.0))
        self._mean, self._cov = mean, cov

    def _diagnostics(self) -> dict[str, float]:
        return {"std": float(np.sqrt(np.mean(np.diag(self._cov))))}
