"""The 14-parameter feature map of the PGSD arm experiment (paper §IV-A), PD start."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

# == the arm experiment's sign matrix and weights ============================================

ARM_SIGN_MATRIX: NDArray[np.float64] = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0], [0.0, 1.0]])
"""S of the arm (states q1, q2, q̇1, q̇2; torques τ1, τ2): each joint's angle and velocity
are driven by its own torque, with + sign."""

ARM_STATE_WEIGHTS: NDArray[np.float64] = np.array([1.0, 1.0, 0.01, 0.01])
"""diag Q of the arm's tracking cost (angle errors weigh 100x velocity errors)."""

# == the arm's features ====================================================================

ARM_TERMS: tuple[str, ...] = ("bias", "sin", "cos")


@dataclass(frozen=True)
class ArmFeatures:
    """Feature map of the two-link arm (PGSD paper §IV-A), scaled so θ entries are O(1).

    ``φ(s, t) = (kp (q* − q), kd (q̇* − q̇), acc_scale q̈*, extra terms)`` with
    the reference at step ``k = round(t / dt) mod N`` (the reference covers one
    lap of N steps and repeats). The extra terms are chosen from ``"bias"``
    (``bias_scale``), ``"sin"``/``"cos"`` (``bias_scale · sin/cos(2π t / period)``).
    The default ``terms=("bias",)`` gives d = 7 features, θ of shape (7, 2): 14
    parameters as in the paper. The paper's seventh feature is the periodic
    ``sin(2πt/t_total)``; with gravity the feedforward torque has a large mean
    that a bias captures and a sine cannot (least-squares fit of the
    inverse-dynamics torque on the default reference: rms residual 11.8 N m
    with ``("sin",)``, 1.5 N m with ``("bias",)``, 0.24 N m with
    ``("bias", "sin", "cos")``), so the default swaps it for a bias.

    The scales make one step α of PGSD move every torque term comparably: with
    the defaults the PD initialisation has θ entries in [−5.2, 7] on the default
    arm and reference. ``bias_scale`` also sets how fast the learned bias
    integrates the tracking error (its update is ∝ bias_scale²): 10 makes the
    online loop oscillate in its first lap at α = 0.1, 3 does not.

    With θ = :meth:`pd_theta`, ``u = Kp (q* − q) + Kd (q̇* − q̇) + τ̂_ff(t)`` with
    ``Kp = kp I``, ``Kd = kd I`` and τ̂_ff the least-squares fit of the
    inverse-dynamics feedforward on the acceleration and extra features.

    Attributes
    ----------
    q, qd, qdd : ndarray, shape (N, 2)
        Reference joint angles, velocities and accelerations of one lap.
    dt : float
        Step of the reference (the system's dt).
    kp, kd : float
        Scales of the angle and velocity deviations (the PD gains at θ = I).
    acc_scale, bias_scale : float
        Scales of q̈* and of the extra terms.
    terms : tuple of str
        Extra features, from :data:`ARM_TERMS`.
    """

    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    qdd: NDArray[np.float64]
    dt: float
    kp: float = 40.0
    kd: float = 8.0
    acc_scale: float = 0.2
    bias_scale: float = 3.0
    terms: tuple[str, ...] = ("bias",)

    def __post_init__(self) -> None:
        for name in ("q", "qd", "qdd"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 2:
                raise ValueError(f"{name} must have shape (N, 2) with N >= 2, got {arr.shape}")
            object.__setattr__(self, name, arr)
        if not (self.q.shape == self.qd.shape == self.qdd.shape):
            raise ValueError("q, qd and qdd must have the same shape")
        for name in ("dt", "kp", "kd", "acc_scale", "bias_scale"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        bad = [t for t in self.terms if t not in ARM_TERMS]
        if bad or len(set(self.terms)) != len(self.terms):
            raise ValueError(f"terms must be distinct names from {ARM_TERMS}, got {self.terms!r}")

    @classmethod
    def from_reference(cls, reference: Any, dt: float, **kwargs: Any) -> ArmFeatures:
        """From a :class:`fepg.systems.JointReference` of one lap (``t = dt * arange(N)``)."""
        return cls(q=reference.q, qd=reference.qd, qdd=reference.qdd, dt=dt, **kwargs)

    @property
    def n_steps(self) -> int:
        """N, steps per lap."""
        return self.q.shape[0]

    @property
    def period(self) -> float:
        """Lap time N dt."""
        return self.n_steps * self.dt

    @property
    def n_features(self) -> int:
        """d = 6 + number of extra terms."""
        return 6 + len(self.terms)

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the d features."""
        return ("dq1", "dq2", "dqd1", "dqd2", "qdd1", "qdd2", *self.terms)

    def index(self, t: ArrayLike) -> NDArray[np.int64]:
        """Reference step of times t (periodic): shape of t."""
        return np.round(np.asarray(t, dtype=float) / self.dt).astype(int) % self.n_steps

    def targets(self, t: ArrayLike) -> NDArray[np.float64]:
        """Desired states ``(q*, q̇*)`` at times t (K,) -> (K, 4) (or (4,) for a scalar)."""
        k = self.index(t)
        return np.concatenate([self.q[k], self.qd[k]], axis=-1)

    def _extra(self, t: NDArray) -> NDArray[np.float64]:
        arg = 2 * np.pi * t / self.period
        cols = {"bias": np.ones_like(t), "sin": np.sin(arg), "cos": np.cos(arg)}
        return self.bias_scale * np.stack([cols[name] for name in self.terms], axis=-1)

    def __call__(self, s: ArrayLike, t: ArrayLike) -> NDArray[np.float64]:
        """Features: s (n,) or (K, 4), t float or (K,) -> (d,) or (K, d)."""
        sb = np.asarray(s, dtype=float)
        if sb.shape[-1:] != (4,) or sb.ndim > 2:
            raise ValueError(f"s must have shape (4,) or (K, 4), got shape {sb.shape}")
        single = sb.ndim == 1
        sb = np.atleast_2d(sb)
        tt = np.broadcast_to(np.asarray(t, dtype=float), (sb.shape[0],))
        k = self.index(tt)
        out = np.concatenate(
            [
                self.kp * (self.q[k] - sb[:, :2]),
                self.kd * (self.qd[k] - sb[:, 2:]),
                self.acc_scale * self.qdd[k],
                self._extra(tt),
            ],
            axis=1,
        )
        return out[0] if single else out

    def state_jacobian(self) -> NDArray[np.float64]:
        """``∂φ/∂s`` (d, 4), constant: −kp on the angles, −kd on the velocities."""
        out = np.zeros((self.n_features, 4))
        out[:2, :2] = -self.kp * np.eye(2)
        out[2:4, 2:] = -self.kd * np.eye(2)
        return out

    def pd_theta(self, feedforward: ArrayLike | None = None) -> NDArray[np.float64]:
        """θ (d, 2) of the PD controller with a fitted feedforward.

        Parameters
        ----------
        feedforward : array_like, shape (N, 2), optional
            Torques along the reference (``arm.inverse_dynamics(q, qd, qdd)``);
            the acceleration and extra rows of θ are their least-squares fit.
            Omitted: those rows are zero (pure PD).

        Returns
        -------
        ndarray, shape (d, 2)
        """
        theta = np.zeros((self.n_features, 2))
        theta[:2] = np.eye(2)
        theta[2:4] = np.eye(2)
        if feedforward is not None:
            ff = np.asarray(feedforward, dtype=float)
            if ff.shape != (self.n_steps, 2):
                raise ValueError(f"feedforward must have shape ({self.n_steps}, 2), got {ff.shape}")
            t = self.dt * np.arange(self.n_steps)
            x = np.concatenate([self.acc_scale * self.qdd, self._extra(t)], axis=1)
            theta[4:] = np.linalg.lstsq(x, ff, rcond=None)[0]
        return theta
