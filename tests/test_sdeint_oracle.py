"""sdeint as the oracle: fepg's batched schemes equal sdeint run path by path.

sdeint (``itoEuler``, ``itoSRI2``) integrates one path at a time with
``f(y, t)`` of shape (d,) and ``G(y, t)`` of shape (d, m); fepg integrates a
batch with ``F(t, x)`` of shape (K, n) and ``C(t, x)`` of shape (K, n, m). Fed
the same recorded increments ``dW`` and iterated integrals ``I`` on the same
uniform grid, both evaluate the same formulas, so they must agree to rounding:
the tolerance 1e-12 (states are O(1), 64 steps) leaves room only for the
different order of floating-point operations (einsum vs dot), ~1e-15 per step.

Each test uses 3 paths (the oracle loops over paths in Python) and a fixed seed.
"""

import numpy as np
import pytest
import sdeint

from fepg.sde import JumpDiffusion, Noise, simulate

RTOL = ATOL = 1e-12
N_PATHS = 3  # sdeint is run path by path
X0 = np.array([0.5, -0.3])
GRID = np.linspace(0.2, 1.2, 65)  # uniform (sdeint requires it), t0 != 0 on purpose


# -- a non-commutative 2-state, 2-noise model ---------------------------------
# columns b¹ = (0.4 cos x₂ + 0.1 x₁, 0.3), b² = (0.2 sin x₁, 0.5 cos x₁ + 0.2 x₂):
# L¹b² ≠ L²b¹, so the Lévy areas in I matter to SRI2 (a wrong I would show).
def _drift_1(x1, x2, t):
    return -0.5 * x1 + np.sin(x2) + 0.3 * np.sin(3.0 * t) * x2


def _drift_2(x1, x2, t):
    return -x2 + 0.3 * np.cos(x1) + 0.2 * t


def _diffusion(x1, x2, t):
    """The 4 entries C_ij, each of x's shape; time enters through (1 + 0.5 t)."""
    s = 1.0 + 0.5 * t
    return (
        (0.4 * np.cos(x2) + 0.1 * x1) * s,
        0.2 * np.sin(x1),
        0.3 * np.ones_like(x1),
        (0.5 * np.cos(x1) + 0.2 * x2) * s,
    )


def _fepg_model(time_dependent: bool) -> JumpDiffusion:
    def tt(t):
        return t if time_dependent else 0.0

    def drift(t, x):
        return np.stack([_drift_1(x[:, 0], x[:, 1], tt(t)), _drift_2(x[:, 0], x[:, 1], tt(t))], 1)

    def diffusion(t, x):
        c11, c12, c21, c22 = _diffusion(x[:, 0], x[:, 1], tt(t))
        return np.stack([np.stack([c11, c12], -1), np.stack([c21, c22], -1)], 1)

    return JumpDiffusion(drift, diffusion, noise="general", name="noncommutative")


def _sdeint_fg(time_dependent: bool):
    def tt(t):
        return t if time_dependent else 0.0

    def f(y, t):
        return np.array([_drift_1(y[0], y[1], tt(t)), _drift_2(y[0], y[1], tt(t))])

    def G(y, t):
        c11, c12, c21, c22 = _diffusion(y[0], y[1], tt(t))
        return np.array([[c11, c12], [c21, c22]])

    return f, G


def _oracle(method, f, G, x0, grid, noise):
    """sdeint path by path with fepg's recorded noise; shape (K, N+1, n)."""
    out = []
    for k in range(noise.n_paths):
        if method == "euler":
            out.append(sdeint.itoEuler(f, G, x0, grid, dW=noise.dW[k]))
        else:
            out.append(sdeint.itoSRI2(f, G, x0, grid, dW=noise.dW[k], I=noise.I[k]))
    return np.stack(out)


@pytest.mark.parametrize("time_dependent", [False, True], ids=["autonomous", "t-dependent"])
@pytest.mark.parametrize("method", ["euler", "sri2"])
def test_general_noise_matches_sdeint(method, time_dependent):
    """Non-commutative general noise; with ``t-dependent`` both drift and C depend on t.

    The t-dependent case checks the stage times: SRI2 evaluates the drift of
    stage 2 and the diffusion of stages 2, 3 at t + h (c⁽⁰⁾ = (0, 1, 0),
    c⁽¹⁾ = (0, 1, 1)), exactly as ``sdeint.itoSRI2``.
    """
    model = _fepg_model(time_dependent)
    paths = simulate(model, X0, GRID, N_PATHS, seed=11, method=method)
    assert paths.x.shape == (N_PATHS, GRID.size, 2)
    expected = _oracle(method, *_sdeint_fg(time_dependent), X0, GRID, paths.noise)
    err = np.max(np.abs(paths.x - expected))
    print(f"\n{method} general t-dep={time_dependent}: max |fepg - sdeint| = {err:.2e}")
    np.testing.assert_allclose(paths.x, expected, rtol=RTOL, atol=ATOL)


def test_time_dependent_drift_is_not_evaluated_at_zero():
    """Power of the t-dependent comparison: that model differs from the autonomous one."""
    a = simulate(_fepg_model(True), X0, GRID, N_PATHS, seed=11, method="sri2").x
    b = simulate(_fepg_model(False), X0, GRID, N_PATHS, seed=11, method="sri2").x
    assert np.max(np.abs(a - b)) > 1e-2


@pytest.mark.parametrize("method", ["euler", "sri2"])
def test_chunked_batch_matches_sdeint(method):
    """Chunking the batch (chunk_size=1, 2) gives the same paths as sdeint."""
    model = _fepg_model(True)
    f, G = _sdeint_fg(True)
    for chunk in (1, 2):
        paths = simulate(model, X0, GRID, N_PATHS, seed=12, method=method, chunk_size=chunk)
        expected = _oracle(method, f, G, X0, GRID, paths.noise)
        np.testing.assert_allclose(paths.x, expected, rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("method", ["euler", "sri2"])
def test_diagonal_noise_matches_sdeint(method):
    """Diagonal noise (C = diag(b(t, x)), m = n): sdeint gets the full diagonal matrix."""

    def b(t, x):
        return np.stack([0.3 * np.cos(x[:, 0]) + 0.1 * t, 0.4 * np.sin(x[:, 1]) + 0.2], 1)

    def drift(t, x):
        return np.stack([-x[:, 0] + 0.5 * x[:, 1] * np.cos(t), -0.7 * x[:, 1] + 0.1], 1)

    model = JumpDiffusion(drift, b, noise="diagonal")
    paths = simulate(model, X0, GRID, N_PATHS, seed=13, method=method)

    def f(y, t):
        return drift(t, y[None, :])[0]

    def G(y, t):
        return np.diag(b(t, y[None, :])[0])

    expected = _oracle(method, f, G, X0, GRID, paths.noise)
    np.testing.assert_allclose(paths.x, expected, rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("method", ["euler", "sri2"])
def test_additive_noise_matches_sdeint(method):
    """Constant (n, m) = (2, 3) noise matrix with a nonlinear, t-dependent drift."""
    c = np.array([[0.3, 0.1, -0.2], [0.0, 0.25, 0.15]])

    def drift(t, x):
        return np.stack([-np.sin(x[:, 0]) + t * x[:, 1], -(x[:, 1] ** 3) + 0.1], 1)

    model = JumpDiffusion(drift, c, noise="additive")
    paths = simulate(model, X0, GRID, N_PATHS, seed=14, method=method)

    def f(y, t):
        return drift(t, y[None, :])[0]

    def G(y, t):
        return c

    expected = _oracle(method, f, G, X0, GRID, paths.noise)
    np.testing.assert_allclose(paths.x, expected, rtol=RTOL, atol=ATOL)


def test_replay_of_noise_drawn_by_sdeint():
    """A ``Noise`` built from sdeint's own ``deltaW`` and ``Ikpw`` replays exactly."""
    rng = np.random.default_rng(15)
    n_steps = GRID.size - 1
    h = GRID[1] - GRID[0]
    dw = np.stack([sdeint.deltaW(n_steps, 2, h, rng) for _ in range(N_PATHS)])
    iterated = np.stack([sdeint.Ikpw(dw[k], h, generator=rng)[1] for k in range(N_PATHS)])
    noise = Noise(t=GRID, dW=dw, dN=np.zeros((N_PATHS, n_steps, 0), dtype=np.int64), I=iterated)
    f, G = _sdeint_fg(True)
    for method in ("euler", "sri2"):
        paths = simulate(_fepg_model(True), X0, GRID, method=method, noise=noise)
        expected = _oracle(method, f, G, X0, GRID, noise)
        np.testing.assert_allclose(paths.x, expected, rtol=RTOL, atol=ATOL)


def test_oracle_detects_transposed_iterated_integrals():
    """Power of the SRI2 comparison: with I_(i,j) ↔ I_(j,i) swapped sdeint differs clearly.

    The noise is non-commutative, so the antisymmetric (Lévy area) part of I
    enters the result at O(h) per step; a scheme that read I transposed (or
    ignored it) could not pass the 1e-12 comparisons above.
    """
    paths = simulate(_fepg_model(True), X0, GRID, N_PATHS, seed=11, method="sri2")
    f, G = _sdeint_fg(True)
    swapped = Noise(
        t=GRID, dW=paths.noise.dW, dN=paths.noise.dN, I=np.swapaxes(paths.noise.I, 2, 3)
    )
    wrong = _oracle("sri2", f, G, X0, GRID, swapped)
    diff = np.max(np.abs(paths.x - wrong))
    print(f"\nsri2 with transposed I differs by {diff:.2e}")
    assert diff > 1e-4
