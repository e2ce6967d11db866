"""The settings of a movement primitive: its sizes, θ, goal, start, τ and exploration.

A mutable container with checked setters; the SDE it parametrises is :class:`MovementPrimitive`.
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde.checks import count, positive

__all__ = ["PrimitiveSettings"]


class PrimitiveSettings:
    """Sizes, θ, goal, start, τ and exploration of a primitive, each checked when set.

    Subclasses provide ``n_canonical`` (class attribute), ``forcing_scale()``, ``name`` and
    ``_set_exploration_model(chol)`` (what the exploration changes in the SDE).
    """

    n_canonical: int

    def _init_settings(
        self,
        n_dofs: int,
        n_basis: int,
        tau: float,
        goal: ArrayLike,
        start: ArrayLike,
        alpha_z: float,
        beta_z: float | None,
    ) -> None:
        self.n_dofs = count(n_dofs, "n_dofs")
        self.n_basis = count(n_basis, "n_basis")
        self._tau = positive(tau, "tau")
        self.alpha_z = positive(alpha_z, "alpha_z")
        self.beta_z = self.alpha_z / 4.0 if beta_z is None else positive(beta_z, "beta_z")
        self._goal = self._dof_vector(goal, "goal")
        self._goal_version, self._linear_key = 0, None  # cache key of the affine drift
        self._start = self._dof_vector(start, "start")
        self._theta = np.zeros((self.n_dofs, self.n_basis))
        self.start_velocity = np.zeros(self.n_dofs)  # ẏ₀ used by reset(); fit sets it
        c, d = self.n_canonical, self.n_dofs
        self.z_index = slice(c, c + d)
        self.y_index = slice(c + d, c + 2 * d)

    # -- sizes and parameters ----------------------------------------------------
    @property
    def n_states(self) -> int:
        """State dimension n = n_canonical + 2 D."""
        return self.n_canonical + 2 * self.n_dofs

    @property
    def n_params(self) -> int:
        """Number of parameters P = D · n_basis."""
        return self.n_dofs * self.n_basis

    def get_params(self) -> NDArray[np.float64]:
        """θ as a flat vector, DOF-major (θ_1, then θ_2, ...).

        Returns
        -------
        ndarray, shape (P,)
            A copy of θ.
        """
        return self._theta.ravel().copy()

    def set_params(self, theta: ArrayLike) -> None:
        """Set θ from a flat vector (or an array of shape (D, n_basis)).

        Parameters
        ----------
        theta : array_like, shape (P,) or (D, n_basis)
            The new parameters, DOF-major.
        """
        arr = np.asarray(theta, dtype=float)
        shapes = ((self.n_params,), (self.n_dofs, self.n_basis))
        if arr.shape not in shapes:
            raise ValueError(
                f"theta must have shape ({self.n_params},) or (n_dofs, n_basis) = "
                f"({self.n_dofs}, {self.n_basis}), got shape {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError("theta contains NaN or inf")
        self._theta = arr.reshape(self.n_dofs, self.n_basis).copy()

    theta = property(get_params, set_params, doc="θ, flat, shape (P,).")

    def _dof_vector(self, value: ArrayLike, name: str) -> NDArray[np.float64]:
        arr = (
            np.broadcast_to(np.asarray(value, dtype=float), (self.n_dofs,))
            if np.ndim(value) == 0
            else np.asarray(value, dtype=float)
        )
        if arr.shape != (self.n_dofs,):
            raise ValueError(
                f"{name} must be a scalar or have shape ({self.n_dofs},) (one per DOF), "
                f"got shape {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contains NaN or inf")
        return arr.copy()

    @property
    def goal(self) -> NDArray[np.float64]:
        """Goal (point attractor) or anchor (limit cycle) g, shape (D,)."""
        return self._goal.copy()

    @goal.setter
    def goal(self, value: ArrayLike) -> None:
        self._set_goal(self._dof_vector(value, "goal"))
        self._check_scale()

    def _set_goal(self, goal: NDArray[np.float64]) -> None:
        self._goal = goal
        self._goal_version += 1

    @property
    def start(self) -> NDArray[np.float64]:
        """Start position y₀, shape (D,)."""
        return self._start.copy()

    @start.setter
    def start(self, value: ArrayLike) -> None:
        self._start = self._dof_vector(value, "start")
        self._check_scale()

    @property
    def tau(self) -> float:
        """Time constant τ > 0 (temporal scaling: the movement takes time ∝ τ)."""
        return self._tau

    @tau.setter
    def tau(self, value: float) -> None:
        self._tau = positive(value, "tau")

    @property
    def exploration(self) -> NDArray[np.float64] | None:
        """Covariance Σ (P, P) per unit time of the parameter noise ε, or None.

        Set it to a standard deviation σ (Σ = σ² I), a covariance (P, P), or None / 0
        (deterministic); it always reads back as the covariance Σ.
        """
        return None if self._chol is None else self._chol @ self._chol.T

    @exploration.setter
    def exploration(self, value: float | ArrayLike | None) -> None:
        p = self.n_params
        zero = np.ndim(value) == 0 and not isinstance(value, (bool, str, np.bool_)) and value == 0
        if value is None or zero:
            chol = None
        elif np.ndim(value) == 0:
            chol = np.eye(p) * positive(value, "exploration")
        else:
            cov = np.asarray(value, dtype=float)
            if cov.shape != (p, p):
                raise ValueError(
                    f"exploration must be a std (scalar) or a covariance of shape ({p}, {p}), "
                    f"got shape {cov.shape}"
                )
            if not np.allclose(cov, cov.T) or np.linalg.eigvalsh(cov).min() < -1e-12:
                raise ValueError("exploration covariance must be symmetric positive semi-definite")
            lam, vec = np.linalg.eigh(cov)
            chol = vec * np.sqrt(np.clip(lam, 0.0, None))
        self._chol = chol
        self._set_exploration_model(chol)

    def _check_scale(self) -> None:
        zero = np.flatnonzero(self.forcing_scale() == 0)
        if zero.size:
            warnings.warn(
                f"{self.name}: the forcing scale of DOF(s) {zero.tolist()} is 0, so θ has no "
                "effect there (with scaling='goal' this happens when goal == start); "
                "use scaling='none' or a fixed amplitude to shape a movement that returns to "
                "its start",
                stacklevel=3,
            )
