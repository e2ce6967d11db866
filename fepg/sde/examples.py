"""Ready-made jump diffusions with closed-form moments, for demos, tests and notebooks."""

from __future__ import annotations

import numpy as np

from ._model import JumpDiffusion, PoissonJumps
from .checks import finite, nonnegative

__all__ = ["merton_jump_diffusion"]


def merton_jump_diffusion(
    a: float, b: float, rate: float, mu_j: float, sigma_j: float
) -> JumpDiffusion:
    """Merton's jump diffusion ``dx = a x dt + b x dw + x (Y − 1) dP``, ``log Y ~ N(μ_J, σ_J²)``.

    Parameters
    ----------
    a : float
        Drift rate.
    b : float
        Volatility.
    rate : float
        Intensity λ of the Poisson process P.
    mu_j, sigma_j : float
        Mean and standard deviation of the log jump size.

    Returns
    -------
    JumpDiffusion
        One state, one Brownian motion, one Poisson process, diagonal noise (with the
        diffusion's derivative, for Milstein). ``E[x_T] = x_0 exp(aT + λT (E[Y] − 1))``.
    """
    a, b, mu_j = finite(a, "a"), finite(b, "b"), finite(mu_j, "mu_j")
    rate, sigma_j = nonnegative(rate, "rate"), nonnegative(sigma_j, "sigma_j")
    jumps = PoissonJumps(
        [rate],
        lambda t, x, y: x[:, :, None] * (y[:, None, :] - 1.0),
        marks=lambda rng, size: rng.lognormal(mu_j, sigma_j, size),
    )
    return JumpDiffusion(
        lambda t, x: a * x,
        lambda t, x: b * x,
        jumps,
        noise="diagonal",
        diffusion_derivative=lambda t, x: np.full_like(x, b),
        name="merton",
    )
