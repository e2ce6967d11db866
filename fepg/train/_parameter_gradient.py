r"""Gradient descent on the Gaussian-smoothed cost, on the ask/tell interface (PGPE).

Sehnke et al., "Parameter-exploring policy gradients" (2010). Each update samples
θ_i = μ + σ ∘ ε_i, ε_i ~ N(0, I) (with ``PGPE(symmetric=True)`` the pairs μ ± σ ∘ ε_i,
all the + rows first), estimates (∇_μ J_σ, ∇_σ J_σ) of J_σ(μ, σ) = E_ε[J(μ + σ ∘ ε)]
with :class:`fepg.gradients.PGPE` and steps::

    μ' = μ − α_i g_μ,          α_i = α / (1 + decay · i)   (i = updates so far)
    σ' = max(σ − α_σ g_σ, min_std, 1e-12)                  (σ fixed when α_σ = 0)

Defaults: α_σ = 0 (σ fixed, as the plain "parameter-space" gradient), decay = 0 and
K = 20 rollouts per update are settings of this package; α has no default (its scale
is the problem's).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.gradients import PGPE
from fepg.sde import SeedLike
from fepg.sde.checks import count, nonnegative, positive
from fepg.tasks import ParameterRollouts

from ._ask_tell import generator, min_std_bound, rng_state, set_rng_state, start, state_array, told
from ._method import MethodBase

__all__ = ["ParameterGradient"]


class ParameterGradient(MethodBase):
    """PGPE's gradient of the smoothed cost, followed with a (decaying) fixed step.

    Parameters
    ----------
    estimator : fepg.gradients.PGPE
        The estimator (its ``symmetric`` decides the sampling; its ``baseline``).
    theta0 : array_like, shape (P,)
        μ₀, the start.
    exploration : float or array_like, shape (P,)
        σ₀ > 0 in every entry.
    step_size : float
        α > 0 of the mean's step.
    n_rollouts : int
        K >= 2 rollouts per update (even when symmetric: K/2 pairs); default 20.
    decay : float
        >= 0; α_i = α / (1 + decay · i); default 0.
    std_step_size : float
        α_σ >= 0 of the σ step; default 0 (σ fixed).
    min_std : float or array_like, shape (P,)
        Lower bound >= 0 of σ when it is stepped; default 0.
    seed : int, Generator, SeedSequence or None
        Seed of the method's own Generator.
    """

    def __init__(
        self,
        estimator: PGPE,
        theta0: ArrayLike,
        exploration: ArrayLike,
        *,
        step_size: float,
        n_rollouts: int = 20,
        decay: float = 0.0,
        std_step_size: float = 0.0,
        min_std: ArrayLike = 0.0,
        seed: SeedLike = None,
    ) -> None:
        if not isinstance(estimator, PGPE):
            raise TypeError(
                f"estimator must be a fepg.gradients.PGPE, got {type(estimator).__name__}"
            )
        self.estimator = estimator
        self._mean, self._std = start(theta0, exploration)
        self.step_size = positive(step_size, "step_size")
        self.n_rollouts = count(n_rollouts, "n_rollouts", minimum=2)
        if estimator.symmetric and self.n_rollouts % 2:
            raise ValueError(
                f"n_rollouts must be even with a symmetric PGPE (pairs), got {n_rollouts!r}"
            )
        self.decay = nonnegative(decay, "decay")
        self.std_step_size = nonnegative(std_step_size, "std_step_size")
        self.min_std = min_std_bound(min_std, self._mean.size)
        self._rng = generator(seed)
        self._updates = 0

    def __repr__(self) -> str:
        return (
            f"ParameterGradient({self.estimator!r}, step_size={self.step_size}, "
            f"n_rollouts={self.n_rollouts}, decay={self.decay}, "
            f"std_step_size={self.std_step_size}, min_std={self.min_std.tolist()})"
        )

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
            ``"mean"`` (P,), ``"std"`` (P,), ``"updates"`` (updates made, for the step
            size's decay) and ``"rng"`` (the Generator's ``bit_generator.state``).
        """
        return {"mean": self.mean, "std": self.std, "updates": self._updates,
                "rng": rng_state(self._rng)}  # fmt: skip

    def _load_state(self, state: dict) -> None:
        """Continue from a state of :meth:`state` (of a method of the same settings).

        Parameters
        ----------
        state : dict
            ``"mean"`` (P,), ``"std"`` (P,), ``"updates"``, ``"rng"``.
        """
        p = self._mean.size
        mean, std = state_array(state, "mean", (p,)), state_array(state, "std", (p,))
        updates = state.get("updates")
        if isinstance(updates, bool) or not isinstance(updates, int) or updates < 0:
            raise ValueError(f"state['updates'] must be an int >= 0, got {updates!r}")
        set_rng_state(self._rng, state.get("rng"))
        self._mean, self._std, self._updates = mean, std, updates

    def _ask(self) -> ParameterRollouts:
        """θ_i = μ + σ ∘ ε_i (symmetric: μ + σ ∘ ε_i, then μ − σ ∘ ε_i).

        Returns
        -------
        ndarray, shape (K, P)
            K parameter vectors to roll out.
        """
        p = self._mean.size
        if self.estimator.symmetric:
            eps = self._rng.standard_normal((self.n_rollouts // 2, p))
            plus, minus = self._mean + self._std * eps, self._mean - self._std * eps
            return ParameterRollouts(np.vstack([plus, minus]))
        return ParameterRollouts(
            self._mean + self._std * self._rng.standard_normal((self.n_rollouts, p))
        )

    def _tell(self, request: ParameterRollouts, costs: ArrayLike) -> dict[str, float]:
        """One gradient step (module docstring); ε is recovered from ``thetas``.

        Parameters
        ----------
        request : ParameterRollouts
            The parameters evaluated (symmetric: the + rows, then the − rows).
        costs : array_like, shape (K,)
            Their rollouts' total costs.

        Returns
        -------
        dict of str to float
            ``"step_size"`` (α_i), ``"grad_norm"`` (‖g_μ‖) and ``"std"`` (root mean
            square of σ).
        """
        th, c = told(request, costs, self.n_rollouts, self._mean.size)
        if self.estimator.symmetric:
            half = self.n_rollouts // 2
            eps = (th[:half] - th[half:]) / (2 * self._std)
            c = np.stack([c[:half], c[half:]], axis=1)
        else:
            eps = (th - self._mean) / self._std
        g = self.estimator(c, eps, self._std).gradient
        p = self._mean.size
        alpha = self.step_size / (1.0 + self.decay * self._updates)
        with np.errstate(over="ignore"):
            mean = self._mean - alpha * g[:p]
        if not np.all(np.isfinite(mean)):
            raise FloatingPointError(
                f"the step of update {self._updates} made the mean NaN or inf (|g| up to "
                f"{np.abs(g[:p]).max():.3g}); lower step_size or rescale the task's cost"
            )
        self._mean = mean
        if self.std_step_size > 0:
            self._std = np.maximum(self._std - self.std_step_size * g[p:], self.min_std)
            self._std = np.maximum(self._std, 1e-12)
        self._updates += 1
        return {
            "step_size": alpha,
            "grad_norm": _norm(g[:p]),
            "std": float(np.sqrt(np.mean(self._std**2))),
        }


def _norm(g: NDArray[np.float64]) -> float:
    """‖g‖ without overflow for entries near the float64 limit."""
    scale = float(np.abs(g).max()) if g.size else 0.0
    return 0.0 if scale == 0 else scale * float(np.linalg.norm(g / scale))
