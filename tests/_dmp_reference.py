"""Independent reference implementation of the movement primitives of DESIGN.md §5.

Written from the equations (and the documented kernel placement), not from
``fepg.primitives``: plain loops over DOFs and kernels, no softmax trick, no
shared helpers. The tests compare fepg against these functions.

State layout (documented in ``fepg.primitives._base``):
point attractor ``(x, z_1..z_D, y_1..y_D)``, limit cycle ``(φ, v₁, v₂, z_1..z_D, y_1..y_D)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp


# -- kernels -------------------------------------------------------------------
def gaussian_centres_widths(n_basis: int, alpha: float, overlap: float):
    """c_i = exp(−α i/(B−1)); neighbours cross at height ``overlap`` at their midpoint.

    exp(−½ h (gap/2)²) = overlap  ⇔  h = −8 ln(overlap)/gap²; the last kernel reuses
    the gap to its left neighbour. B = 1: one kernel at 1 of unit width.
    """
    if n_basis == 1:
        return np.array([1.0]), np.array([1.0])
    c = np.array([np.exp(-alpha * i / (n_basis - 1)) for i in range(n_basis)])
    gaps = [abs(c[i + 1] - c[i]) for i in range(n_basis - 1)]
    gaps.append(gaps[-1])
    h = np.array([-8.0 * np.log(overlap) / g**2 for g in gaps])
    return c, h


def von_mises_centres_widths(n_basis: int, overlap: float):
    """c_i = 2π i/B; exp(h (cos(π/B) − 1)) = overlap at the midpoint between neighbours."""
    c = np.array([2.0 * np.pi * i / n_basis for i in range(n_basis)])
    h = np.full(n_basis, np.log(overlap) / (np.cos(np.pi / n_basis) - 1.0))
    return c, h


def point_features(x: float, c, h) -> np.ndarray:
    """Φ(x) = K(x) x / Σ K(x), K_i = exp(−½ h_i (x − c_i)²), for a scalar phase x."""
    k = np.array([np.exp(-0.5 * hi * (x - ci) ** 2) for ci, hi in zip(c, h, strict=True)])
    return k * x / k.sum()


def von_mises_features(phi: float, c, h) -> np.ndarray:
    """Φ(φ) = K(φ)/Σ K(φ), K_i = exp(h_i (cos(φ − c_i) − 1))."""
    k = np.array([np.exp(hi * (np.cos(phi - ci) - 1.0)) for ci, hi in zip(c, h, strict=True)])
    return k / k.sum()


# -- primitives as plain ODE right-hand sides -------------------------------------
@dataclass
class PointRef:
    """Discrete DMP: τẋ = −αx, τż = α_z(β_z(g−y) − z) + a Φ(x)ᵀθ, τẏ = z."""

    theta: np.ndarray  # (D, B)
    tau: float
    goal: np.ndarray  # (D,)
    scale: np.ndarray  # (D,) a_d, e.g. g − y₀
    alpha: float
    alpha_z: float = 25.0
    beta_z: float = 25.0 / 4.0
    overlap: float = 0.5

    def __post_init__(self):
        self.theta = np.atleast_2d(np.asarray(self.theta, dtype=float))
        self.goal = np.atleast_1d(np.asarray(self.goal, dtype=float))
        self.scale = np.atleast_1d(np.asarray(self.scale, dtype=float))
        self.c, self.h = gaussian_centres_widths(self.theta.shape[1], self.alpha, self.overlap)

    @property
    def n_dofs(self) -> int:
        return self.theta.shape[0]

    def features(self, s) -> np.ndarray:
        return point_features(s[0], self.c, self.h)

    def canonical_rhs(self, s) -> list[float]:
        return [-self.alpha * s[0] / self.tau]

    def rhs(self, t, s):
        """ds/dt for one state s (1-d array)."""
        d = self.n_dofs
        nc = len(s) - 2 * d
        phi = self.features(s)
        out = list(self.canonical_rhs(s))
        for i in range(d):
            z, y = s[nc + i], s[nc + d + i]
            f = self.scale[i] * float(phi @ self.theta[i])
            out.append((self.alpha_z * (self.beta_z * (self.goal[i] - y) - z) + f) / self.tau)
        for i in range(d):
            out.append(s[nc + i] / self.tau)
        return np.array(out)

    def G(self, s) -> np.ndarray:
        """∂(ds/dt)/∂θ (θ flat, DOF-major), shape (n, D·B)."""
        d, b = self.theta.shape
        nc = len(s) - 2 * d
        phi = self.features(s)
        out = np.zeros((len(s), d * b))
        for i in range(d):
            out[nc + i, i * b : (i + 1) * b] = self.scale[i] * phi / self.tau
        return out


@dataclass
class LimitCycleRef(PointRef):
    """Rhythmic DMP: τφ̇ = 1, Hopf oscillator (v₁, v₂), forcing a Φ(φ)ᵀθ with a = r."""

    amplitude: float = 1.0
    mu: float = 1.0

    def __post_init__(self):
        super().__post_init__()
        self.c, self.h = von_mises_centres_widths(self.theta.shape[1], self.overlap)

    def features(self, s) -> np.ndarray:
        return von_mises_features(s[0], self.c, self.h)

    def canonical_rhs(self, s) -> list[float]:
        v1, v2 = s[1], s[2]
        rho = np.sqrt(v1**2 + v2**2)
        pull = -self.mu * (rho - self.amplitude) / rho
        return [1.0 / self.tau, (pull * v1 - v2) / self.tau, (pull * v2 + v1) / self.tau]


# -- integrators ---------------------------------------------------------------
def euler(ref: PointRef, s0, t) -> np.ndarray:
    """Explicit Euler s_{k+1} = s_k + h_k f(s_k), shape (len(t), n)."""
    out = np.empty((len(t), len(s0)))
    out[0] = s0
    for k in range(len(t) - 1):
        out[k + 1] = out[k] + (t[k + 1] - t[k]) * ref.rhs(t[k], out[k])
    return out


def accurate(ref: PointRef, s0, t) -> np.ndarray:
    """scipy DOP853 with rtol = atol = 1e-12 on the grid t, shape (len(t), n)."""
    sol = solve_ivp(
        ref.rhs,
        (t[0], t[-1]),
        np.asarray(s0, float),
        method="DOP853",
        t_eval=t,
        rtol=1e-12,
        atol=1e-12,
    )
    assert sol.success, sol.message
    return sol.y.T


def minimum_jerk(t, y0, g, duration=1.0):
    """y, ẏ, ÿ of y0 + (g − y0)(10s³ − 15s⁴ + 6s⁵), s = t/duration."""
    s = np.asarray(t, float) / duration
    d = np.asarray(g, float) - np.asarray(y0, float)
    y = y0 + d * (10 * s**3 - 15 * s**4 + 6 * s**5)
    yd = d * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    ydd = d * (60 * s - 180 * s**2 + 120 * s**3) / duration**2
    return y, yd, ydd
