"""Coupling terms: accelerations added to a primitive's transformation system.

A coupling term C(y, ẏ) changes the transformation system of every DOF to

    τ ż = α_z (β_z (g − y) − z) + f + τ² C(y, ẏ),     τ ẏ = z,

so that C is an acceleration (ÿ gains C whatever τ is). It does not depend on θ: the
primitive stays linear in θ (the Girsanov score and every estimator apply unchanged),
but not linear in the state, so its rollouts are simulated step by step.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde.checks import positive

__all__ = ["CouplingTerm", "ObstacleAvoidance2D", "VelocityLimit"]


@runtime_checkable
class CouplingTerm(Protocol):
    """What a coupling term has: one method, the acceleration it adds."""

    def acceleration(self, y: NDArray[np.float64], yd: NDArray[np.float64]) -> NDArray[np.float64]:
        """The acceleration C added to ÿ of every DOF.

        Parameters
        ----------
        y, yd : ndarray, shape (K, D)
            Positions and velocities of K paths.

        Returns
        -------
        ndarray, shape (K, D)
            C(y, ẏ).
        """
        ...


class ObstacleAvoidance2D:
    """Steering around a point obstacle in the plane (Hoffmann et al., ICRA 2009).

    .. math::

        C(y, \\dot y) = \\gamma\\, R\\, \\dot y\\, \\varphi\\, e^{-\\beta \\varphi},

    with φ ∈ [0, π] the angle between the velocity and the direction to the obstacle
    o − y, and R the rotation by 90° that turns ẏ away from the obstacle. The term
    vanishes at rest and when moving away from the obstacle (φ large); it also vanishes
    when heading straight at it (φ = 0), as in the original.

    Parameters
    ----------
    obstacle : array_like, shape (2,)
        Position o of the obstacle.
    gamma : float
        Gain γ > 0 (1000, the original's).
    beta : float
        Decay β > 0 with the angle (20/π, the original's).
    """

    def __init__(self, obstacle: ArrayLike, gamma: float = 1000.0, beta: float = 20.0 / np.pi):
        o = np.asarray(obstacle, dtype=float)
        if o.shape != (2,) or not np.all(np.isfinite(o)):
            raise ValueError(f"obstacle must be a finite point of shape (2,), got {obstacle!r}")
        self.obstacle = o
        self.gamma = positive(gamma, "gamma")
        self.beta = positive(beta, "beta")

    def __repr__(self) -> str:
        o, g, b = self.obstacle.tolist(), self.gamma, self.beta
        return f"ObstacleAvoidance2D(obstacle={o}, gamma={g:g}, beta={b:g})"

    def acceleration(self, y: NDArray[np.float64], yd: NDArray[np.float64]) -> NDArray[np.float64]:
        """C(y, ẏ) for K paths of a 2-DOF primitive.

        Parameters
        ----------
        y, yd : ndarray, shape (K, 2)
            Positions and velocities.

        Returns
        -------
        ndarray, shape (K, 2)
        """
        if y.shape[-1] != 2:
            raise ValueError(
                f"ObstacleAvoidance2D couples a 2-DOF primitive (planar), got {y.shape[-1]} DOFs"
            )
        to_obstacle = self.obstacle - y
        speed = np.hypot(yd[:, 0], yd[:, 1])
        distance = np.hypot(to_obstacle[:, 0], to_obstacle[:, 1])
        norm = speed * distance
        moving = norm > 0
        cos = np.einsum("kd,kd->k", to_obstacle, yd) / np.where(moving, norm, 1.0)
        phi = np.arccos(np.clip(cos, -1.0, 1.0))
        turned = np.stack([-yd[:, 1], yd[:, 0]], axis=1)  # ẏ rotated by +90°
        # the rotation that turns away: the one whose direction points from the obstacle
        side = np.sign(np.einsum("kd,kd->k", turned, to_obstacle))
        strength = np.where(moving, self.gamma * phi * np.exp(-self.beta * phi), 0.0)
        return -(side * strength)[:, None] * turned


class VelocityLimit:
    """A soft speed limit: a braking acceleration once the speed exceeds ``max_speed``.

    .. math::

        C(y, \\dot y) = -k\\, (|\\dot y| - v_{max})_+ \\, \\dot y / |\\dot y|,

    with ‖ẏ‖ the Euclidean speed over the DOFs.

    Parameters
    ----------
    max_speed : float
        v_max > 0.
    gain : float
        k > 0, in 1/s (the rate at which excess speed is removed).
    """

    def __init__(self, max_speed: float, gain: float = 50.0):
        self.max_speed = positive(max_speed, "max_speed")
        self.gain = positive(gain, "gain")

    def __repr__(self) -> str:
        return f"VelocityLimit(max_speed={self.max_speed:g}, gain={self.gain:g})"

    def acceleration(self, y: NDArray[np.float64], yd: NDArray[np.float64]) -> NDArray[np.float64]:
        """C(y, ẏ) for K paths.

        Parameters
        ----------
        y, yd : ndarray, shape (K, D)
            Positions and velocities.

        Returns
        -------
        ndarray, shape (K, D)
        """
        speed = np.sqrt(np.einsum("kd,kd->k", yd, yd))
        excess = np.clip(speed - self.max_speed, 0.0, None)
        scale = np.where(speed > 0, excess / np.where(speed > 0, speed, 1.0), 0.0)
        return -self.gain * scale[:, None] * yd
