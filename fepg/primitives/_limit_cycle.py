"""Limit-cycle attractor (rhythmic movement primitive), free-energy paper eqs. 27–28."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde.checks import positive

from ._base import MovementPrimitive
from ._basis import von_mises_basis, von_mises_features
from ._coupling import CouplingTerm
from ._demonstration import demonstration, fit_forcing

__all__ = ["LimitCycle"]


class LimitCycle(MovementPrimitive):
    r"""Rhythmic dynamic movement primitive as a controlled SDE, linear in θ.

    Canonical system: the phase and the Hopf-like amplitude oscillator

    .. math::

        \tau \dot\varphi = 1, \qquad
        \tau \dot v_1 = -\mu \frac{\rho - r}{\rho} v_1 - v_2, \qquad
        \tau \dot v_2 = -\mu \frac{\rho - r}{\rho} v_2 + v_1, \qquad
        \rho = \sqrt{v_1^2 + v_2^2},

    which converges to the circle of radius r (period 2πτ) from any start but the
    origin (an unstable fixed point, where the drift is set to 0). Transformation
    system as for the point attractor, with the anchor g as set point and

    .. math::

        f_d(\varphi) = \frac{\sum_i K_i(\varphi)\theta_{d,i}}{\sum_i K_i(\varphi)}\, r,
        \qquad K_i(\varphi) = \exp(h_i (\cos(\varphi - c_i) - 1)),

    centres evenly spaced on [0, 2π). State ``(φ, v₁, v₂, z_1..z_D, y_1..y_D)``.

    Parameters
    ----------
    n_basis : int
        Kernels per DOF (>= 1).
    n_dofs : int
        Degrees of freedom D sharing the canonical system.
    tau : float
        Time constant τ > 0; the period is 2πτ.
    goal : float or array_like, shape (D,)
        Anchor g of the oscillation.
    start : float or array_like, shape (D,), optional
        Start position y₀ (default: the anchor).
    amplitude : float
        r > 0: radius of the oscillator's limit cycle and scale of the forcing.
    mu : float
        Attraction rate μ > 0 of the amplitude oscillator.
    alpha_z, beta_z : float
        Spring-damper gains; defaults 25 and α_z/4.
    overlap : float
        Height at which neighbouring kernels cross, in (0, 1).
    exploration : float or array_like, shape (P, P), optional
        Parameter-noise std or covariance per unit time (see PointAttractor).
    coupling : CouplingTerm or sequence of CouplingTerm, optional
        Accelerations C(y, ẏ) added to ÿ (see PointAttractor).
    """

    n_canonical = 3

    def __init__(
        self,
        n_basis: int = 20,
        n_dofs: int = 1,
        *,
        tau: float = 1.0 / (2.0 * np.pi),
        goal: float | ArrayLike = 0.0,
        start: float | ArrayLike | None = None,
        amplitude: float = 1.0,
        mu: float = 1.0,
        alpha_z: float = 25.0,
        beta_z: float | None = None,
        overlap: float = 0.5,
        exploration: float | ArrayLike | None = None,
        coupling: CouplingTerm | Iterable[CouplingTerm] | None = None,
    ) -> None:
        self.centres, self.widths = von_mises_basis(n_basis, overlap)
        self.overlap = overlap
        self._amplitude = positive(amplitude, "amplitude")
        self.mu = positive(mu, "mu")
        self._v0 = None
        start = goal if start is None else start
        super().__init__(n_dofs, n_basis, tau, goal, start, alpha_z, beta_z, exploration, coupling)

    @property
    def amplitude(self) -> float:
        """r > 0: oscillator radius and forcing scale (the output's deviation ∝ r)."""
        return self._amplitude

    @amplitude.setter
    def amplitude(self, value: float) -> None:
        self._amplitude = positive(value, "amplitude")

    @property
    def v0(self) -> NDArray[np.float64]:
        """Initial oscillator state (v₁, v₂), shape (2,); default (r, 0), on the cycle."""
        return np.array([self._amplitude, 0.0]) if self._v0 is None else self._v0.copy()

    @v0.setter
    def v0(self, value: ArrayLike | None) -> None:
        if value is None:
            self._v0 = None
            return
        arr = np.asarray(value, dtype=float)
        if arr.shape != (2,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"v0 must be a finite array of shape (2,) or None, got {value!r}")
        self._v0 = arr.copy()

    def _canonical_key(self) -> tuple:
        return (self._tau, self.mu, self._amplitude, self.v0.tobytes())

    def forcing_scale(self) -> NDArray[np.float64]:
        """a_d = r for every DOF.

        Returns
        -------
        ndarray, shape (D,)
            The forcing scale of each degree of freedom.
        """
        return np.full(self.n_dofs, self._amplitude)

    def canonical_drift(self, xc):
        """(φ̇, v̇₁, v̇₂) of the phase and the Hopf-like oscillator.

        Parameters
        ----------
        xc : ndarray, shape (K, c)
            Canonical states.

        Returns
        -------
        ndarray, shape (K, 3)
            Their time derivatives.
        """
        v1, v2 = xc[:, 1], xc[:, 2]
        rho = np.hypot(v1, v2)
        with np.errstate(divide="ignore", invalid="ignore"):
            pull = np.where(rho > 0, -self.mu * (rho - self._amplitude) / rho, 0.0)
        out = np.empty_like(xc)
        out[:, 0] = 1.0 / self._tau
        out[:, 1] = (pull * v1 - v2) / self._tau
        out[:, 2] = (pull * v2 + v1) / self._tau
        return out

    def canonical_initial_state(self):
        """φ = 0 and (v₁, v₂) = ``v0`` (default (r, 0): on the cycle of the current r).

        Returns
        -------
        ndarray, shape (3,)
            (φ, v₁, v₂) at t = 0.
        """
        return np.array([0.0, *self.v0])

    def features(self, xc):
        """Φ(φ) = K(φ) / Σ K(φ); the scale r is in ``forcing_scale``.

        Parameters
        ----------
        xc : ndarray, shape (K, c)
            Canonical states.

        Returns
        -------
        ndarray, shape (K, n_basis)
            The normalised von Mises features.
        """
        return von_mises_features(xc[:, 0], self.centres, self.widths)

    def _forcing_one(self, xc):
        log_k = self.widths * (np.cos(xc[0] - self.centres) - 1.0)
        w = np.exp(log_k - log_k.max())
        return (self._theta @ w) * (self._amplitude / w.sum())

    def fit(
        self,
        t: ArrayLike,
        y: ArrayLike,
        frequency: float,
        yd: ArrayLike | None = None,
        ydd: ArrayLike | None = None,
        *,
        regularization: float = 1e-8,
    ) -> LimitCycle:
        """Imitate one period of a rhythmic demonstration of known frequency.

        Sets τ = 1 / (2π frequency), the anchor g to the mean of y over the
        samples, φ(t) = (t − t₀)/τ, and θ by ridge regression on the forcing
        target (as :meth:`PointAttractor.fit`).

        Parameters
        ----------
        t : array_like, shape (T,)
            Sample times covering (about) one period.
        y : array_like, shape (T,) or (T, D)
            Positions.
        frequency : float
            Frequency in Hz (periods per unit time).
        yd, ydd : array_like, shape like y, optional
            Velocities and accelerations; finite differences when omitted.
        regularization : float
            Relative ridge weight (>= 0).

        Returns
        -------
        LimitCycle
            self, fitted.
        """
        t, y, yd, ydd = demonstration(t, y, yd, ydd, self.n_dofs, regularization)
        self.tau = 1.0 / (2.0 * np.pi * positive(frequency, "frequency"))
        self._set_goal(y.mean(axis=0))
        self._start = y[0].copy()
        phase = np.mod((t - t[0]) / self._tau, 2 * np.pi)
        canonical = np.column_stack([phase, np.zeros((t.size, 2))])
        fit_forcing(self, canonical, y, yd, ydd, regularization)
        return self
