"""Point attractor (discrete movement primitive), free-energy paper eq. 26."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde.checks import positive

from ._base import MovementPrimitive
from ._basis import gaussian_basis, gaussian_features
from ._coupling import CouplingTerm
from ._demonstration import demonstration, fit_forcing

__all__ = ["ALPHA_ONE_PERCENT", "PointAttractor"]

ALPHA_ONE_PERCENT = float(np.log(100.0))
"""Canonical decay rate for which x(τ) = 1% of x(0)."""


class PointAttractor(MovementPrimitive):
    r"""Discrete dynamic movement primitive as a controlled SDE, linear in θ.

    .. math::

        \tau \dot x = -\alpha x, \qquad
        \tau \dot z_d = \alpha_z (\beta_z (g_d - y_d) - z_d) + f_d(x), \qquad
        \tau \dot y_d = z_d,

        f_d(x) = \frac{\sum_i K_i(x) \theta_{d,i}}{\sum_i K_i(x)}\, x\, a_d, \qquad
        K_i(x) = \exp(-\tfrac12 h_i (x - c_i)^2),

    with state ``(x, z_1..z_D, y_1..y_D)``. Centres are evenly spaced in time along
    ``x(t) = exp(-α t / τ)`` and widths set by ``overlap`` (see
    :func:`~fepg.primitives.gaussian_basis`).

    Parameters
    ----------
    n_basis : int
        Kernels per DOF (>= 1).
    n_dofs : int
        Degrees of freedom D sharing the canonical system.
    tau : float
        Time constant τ > 0: the phase has decayed to 1% at t = τ (default α).
    goal, start : float or array_like, shape (D,)
        Goal g and start y₀.
    alpha : float, optional
        Canonical decay rate; default ln 100 (x(τ) = 0.01).
    alpha_z, beta_z : float
        Spring-damper gains; defaults 25 and α_z/4 (critically damped).
    scaling : {"goal", "none"} or float or array_like, shape (D,)
        Forcing scale a_d: ``"goal"`` gives ``g − y₀`` as in the paper; ``"none"``
        gives 1; a number gives a fixed amplitude. With ``"goal"`` and g = y₀ the
        forcing vanishes identically: the primitive stays at rest, θ has no effect
        (a warning says so) and :meth:`fit` refuses. Use ``"none"`` or an amplitude
        for movements that return to their start.
    overlap : float
        Height at which neighbouring kernels cross, in (0, 1).
    exploration : float or array_like, shape (P, P), optional
        Standard deviation σ (Σ = σ² I) or covariance Σ per unit time of the
        parameter noise: the drift becomes F + G(θ + ε) with ε dt = L dW. None or 0
        gives deterministic rollouts.
    coupling : CouplingTerm or sequence of CouplingTerm, optional
        Accelerations C(y, ẏ) added to ÿ (e.g. :class:`ObstacleAvoidance2D`,
        :class:`VelocityLimit`); the rollouts are then simulated step by step.
    """

    n_canonical = 1

    def __init__(
        self,
        n_basis: int = 10,
        n_dofs: int = 1,
        *,
        tau: float = 1.0,
        goal: float | ArrayLike = 1.0,
        start: float | ArrayLike = 0.0,
        alpha: float | None = None,
        alpha_z: float = 25.0,
        beta_z: float | None = None,
        scaling: Literal["goal", "none"] | float | ArrayLike = "goal",
        overlap: float = 0.5,
        exploration: float | ArrayLike | None = None,
        coupling: CouplingTerm | Iterable[CouplingTerm] | None = None,
    ) -> None:
        self.alpha = ALPHA_ONE_PERCENT if alpha is None else positive(alpha, "alpha")
        self.centres, self.widths = gaussian_basis(n_basis, self.alpha, overlap)
        self._neg_half_widths = -0.5 * self.widths
        self.overlap = overlap
        self._scaling = scaling
        super().__init__(n_dofs, n_basis, tau, goal, start, alpha_z, beta_z, exploration, coupling)
        self.scaling = scaling

    @property
    def scaling(self):
        """The forcing-scale rule ("goal", "none" or fixed amplitudes)."""
        return self._scaling

    @scaling.setter
    def scaling(self, value) -> None:
        if isinstance(value, str):
            if value not in ("goal", "none"):
                raise ValueError(f"scaling must be 'goal', 'none' or amplitudes, got {value!r}")
            self._scaling = value
        else:
            self._scaling = self._dof_vector(value, "scaling")
        self._check_scale()

    def forcing_scale(self) -> NDArray[np.float64]:
        """a_d: g − y₀, 1, or the fixed amplitude.

        Returns
        -------
        ndarray, shape (D,)
            The forcing scale of each degree of freedom.
        """
        if isinstance(self._scaling, str):
            if self._scaling == "goal":
                return self._goal - self._start
            return np.ones(self.n_dofs)
        return self._scaling

    def canonical_drift(self, xc):
        """τ ẋ = −α x.

        Parameters
        ----------
        xc : ndarray, shape (K, c)
            Canonical states.

        Returns
        -------
        ndarray, shape (K, 1)
            ẋ.
        """
        return -self.alpha * xc / self._tau

    def _canonical_key(self) -> tuple:
        return (self._tau, self.alpha)

    def canonical_matrix(self):
        """The canonical system is linear: M = [[−α/τ]].

        Returns
        -------
        ndarray, shape (1, 1)
            M, with ẋ = M x.
        """
        return np.array([[-self.alpha / self._tau]])

    def canonical_initial_state(self):
        """x(0) = 1.

        Returns
        -------
        ndarray, shape (1,)
            The canonical state at t = 0.
        """
        return np.ones(1)

    def phase(self, t: ArrayLike) -> NDArray[np.float64]:
        """The exact canonical trajectory x(t) = exp(−α t / τ).

        Parameters
        ----------
        t : array_like
            Times.

        Returns
        -------
        ndarray, shape of ``t``
            x(t).
        """
        return np.exp(-self.alpha * np.asarray(t, dtype=float) / self._tau)

    def features(self, xc):
        """Φ(x) = K(x) x / Σ K(x).

        Parameters
        ----------
        xc : ndarray, shape (K, c)
            Canonical states.

        Returns
        -------
        ndarray, shape (K, n_basis)
            The features.
        """
        x = xc[:, 0]
        return gaussian_features(x, self.centres, self.widths) * x[:, None]

    def _forcing_one(self, xc):
        # one phase value: 1-d arithmetic, the normalisation folded into a scalar; the
        # log-kernels are <= 0, so only a total underflow needs the shift by their max
        x = float(xc[0])
        log_k = self._neg_half_widths * (x - self.centres) ** 2
        w = np.exp(log_k)
        total = float(w.sum())
        if total < 1e-250:
            w = np.exp(log_k - log_k.max())
            total = float(w.sum())
        return (self._theta @ w) * (x / total) * self.forcing_scale()

    def fit(
        self,
        t: ArrayLike,
        y: ArrayLike,
        yd: ArrayLike | None = None,
        ydd: ArrayLike | None = None,
        *,
        regularization: float = 1e-8,
    ) -> PointAttractor:
        """Imitate a demonstration by ridge regression on the forcing target.

        Sets start = y(t₀), goal = y(t_end), τ = t_end − t₀ and θ. The ridge
        term ``regularization · tr(ΦᵀΦ)/B`` keeps the problem well posed when the
        kernels outnumber the samples or some kernel sees no data.

        Parameters
        ----------
        t : array_like, shape (T,)
            Sample times (strictly increasing).
        y : array_like, shape (T,) or (T, D)
            Positions.
        yd, ydd : array_like, shape like y, optional
            Velocities and accelerations; finite differences of y when omitted.
        regularization : float
            Relative ridge weight (>= 0).

        Returns
        -------
        PointAttractor
            self, fitted.
        """
        t, y, yd, ydd = demonstration(t, y, yd, ydd, self.n_dofs, regularization)
        if isinstance(self._scaling, str) and self._scaling == "goal" and np.any(y[0] == y[-1]):
            raise ValueError(
                f"cannot fit with scaling='goal': the demonstration ends where it starts for "
                f"DOF(s) {np.flatnonzero(y[0] == y[-1]).tolist()}, so the forcing scale "
                "g − y₀ is 0; use scaling='none' or a fixed amplitude"
            )
        self._start = y[0].copy()
        self._set_goal(y[-1].copy())
        self.tau = t[-1] - t[0]
        phase = self.phase(t - t[0])[:, None]
        fit_forcing(self, phase, y, yd, ydd, regularization)
        return self
