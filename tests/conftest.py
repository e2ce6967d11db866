"""Shared fixtures: small models with known structure."""

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

import matplotlib.pyplot as plt

from fepg.sde import JumpDiffusion, PoissonJumps


@pytest.fixture
def ou_additive():
    """3-d OU with full drift and full constant noise matrix."""
    a = np.array([[1.0, 0.3, 0.0], [-0.2, 0.8, 0.1], [0.0, 0.4, 1.2]])
    c = np.array([[0.3, 0.1, 0.0], [0.0, 0.2, 0.1], [0.05, 0.0, 0.3]])
    return JumpDiffusion(lambda t, x: -x @ a.T, c, noise="additive", name="ou3")


@pytest.fixture
def merton():
    """GBM with log-normal multiplicative jumps (Merton)."""
    jumps = PoissonJumps(
        [1.5],
        lambda t, x, y: x[:, :, None] * (y[:, None, :] - 1.0),
        marks=lambda rng, size: rng.lognormal(-0.05, 0.2, size),
    )
    return JumpDiffusion(
        lambda t, x: 0.1 * x,
        lambda t, x: 0.3 * x,
        jumps,
        noise="diagonal",
        diffusion_derivative=lambda t, x: np.full_like(x, 0.3),
        name="merton",
    )


@pytest.fixture
def controlled():
    """1-d controlled linear system dx = (-x + u) dt + 0.2 dw."""
    return JumpDiffusion(lambda t, x, u: -x + u, np.array([[0.2]]), noise="additive")


@pytest.fixture
def no_show_and_close(monkeypatch):
    """Fail a test whose helper calls plt.show(); close every figure afterwards."""

    def refuse(*args, **kwargs):
        raise AssertionError("a plotting helper called plt.show()")

    monkeypatch.setattr(plt, "show", refuse)
    yield
    plt.close("all")
