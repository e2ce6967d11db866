"""Shared fixtures: small models with known structure."""

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

import matplotlib.pyplot as plt

from fepg.sde import JumpDiffusion
from fepg.sde.examples import merton_jump_diffusion


@pytest.fixture
def ou_additive():
    """3-d OU with full drift and full constant noise matrix."""
    a = np.array([[1.0, 0.3, 0.0], [-0.2, 0.8, 0.1], [0.0, 0.4, 1.2]])
    c = np.array([[0.3, 0.1, 0.0], [0.0, 0.2, 0.1], [0.05, 0.0, 0.3]])
    return JumpDiffusion(lambda t, x: -x @ a.T, c, noise="additive", name="ou3")


@pytest.fixture
def merton():
    """GBM with log-normal multiplicative jumps (Merton): a = 0.1, b = 0.3, λ = 1.5,
    log Y ~ N(−0.05, 0.2²)."""
    return merton_jump_diffusion(0.1, 0.3, 1.5, -0.05, 0.2)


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
