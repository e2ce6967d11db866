"""Test doubles for the PGSD / REINFORCE / LQR tests: a linear system and set-point features.

Both follow the interfaces of :class:`fepg.systems.DiscreteSystem` and the feature maps
(:class:`fepg.tasks.ArmFeatures`) as far as the learners and controllers use them
(time first: ``step(t, s, u, xi)``, ``φ(t, s)``),
with rows as paths, so their exact answers are known.
"""

from __future__ import annotations

import numpy as np


class LinearSystem:
    """``s_{k+1} = A s_k + B u_k + c + noise · ξ_k`` (rows of s, u, ξ are paths).

    Parameters
    ----------
    b : array_like, shape (n, m)
    a : array_like, shape (n, n), optional
        Identity by default.
    offset : array_like, shape (n,), optional
        c; zero by default.
    noise : float
        Scale of the standard normal ξ (one per state).
    dt : float
        Step length (only the learners' clocks use it).

    Notes
    -----
    The one-step Jacobians are exactly A and B everywhere.
    """

    def __init__(self, b, *, a=None, offset=None, noise=0.1, dt=0.1):
        self.b = np.asarray(b, dtype=float)
        self.n_states, self.n_controls = self.b.shape
        self.a = None if a is None else np.asarray(a, dtype=float)
        self.offset = None if offset is None else np.asarray(offset, dtype=float)
        self.n_noise = self.n_states
        self.noise, self.dt = noise, dt

    def step(self, t, s, u, xi=None):
        s = np.asarray(s, dtype=float)
        xi = np.zeros_like(s) if xi is None else np.asarray(xi).reshape(s.shape)
        out = (s if self.a is None else s @ self.a.T) + np.asarray(u) @ self.b.T
        if self.offset is not None:
            out = out + self.offset
        return out + self.noise * xi

    def rollout(self, s0, controls, xi=None, t0=0.0):
        states = [np.asarray(s0, dtype=float)]
        for k, u in enumerate(controls):
            states.append(self.step(t0 + k * self.dt, states[-1], u))
        return np.array(states)

    def jacobians(self, states, controls, xi=None, t0=0.0):
        k = np.shape(states)[0]
        a = np.eye(self.n_states) if self.a is None else self.a
        return np.tile(a, (k, 1, 1)), np.tile(self.b, (k, 1, 1))


class SetpointFeatures:
    """``φ(t, s) = (s* − s, 1)`` for a constant target s*; s is (n,) or (K, n)."""

    def __init__(self, target):
        self.target = np.asarray(target, dtype=float)

    def targets(self, t):
        return np.broadcast_to(self.target, np.shape(t) + self.target.shape).copy()

    def __call__(self, t, s):
        s = np.asarray(s, dtype=float)
        return np.concatenate([self.target - s, np.ones(s.shape[:-1] + (1,))], axis=-1)

    def state_jacobian(self, t=0.0, s=None):
        """∂φ/∂s (n + 1, n): −I over a zero row (the same at every t and s)."""
        return np.vstack([-np.eye(self.target.size), np.zeros((1, self.target.size))])
