"""Strong and weak orders of fepg's schemes against closed forms (DESIGN.md §1).

Method: each strong-order test simulates once on the finest grid, then replays
``noise.coarsen(f)`` for coarser grids, so every step size sees the *same*
Brownian path (and the same jump events). The error at T is measured against
an exact solution built from that recorded noise (or, where no closed form
exists, against a reference whose own error is bounded below), and the order is
the least-squares slope of log(error) against log(h).

Tolerances. Slopes must lie within ±0.15 of theory. The Monte Carlo standard
error of each fitted slope (delete-a-group jackknife over the paths, printed
with -s) is 0.003–0.025, and the pre-asymptotic bias over these step ranges
is ≲ 0.08 (largest for Euler on the non-commutative problem), so ±0.15 keeps
a margin of several standard errors yet still separates order 0.5 from
order 1; each test asserts the slope's SE < 0.05, so that this argument holds.
Means are compared within 4 standard errors (two-sided p ≈ 6e-5 for a correct
implementation). Seeds are fixed, so the outcome is deterministic.

Run with ``pytest -s`` to see the measured errors and slopes.
"""

from dataclasses import replace

import numpy as np
import pytest
from _closed_forms import (
    coarsen_iterated,
    gbm_exact,
    loglog_slope,
    merton_exact,
    merton_mean,
    ou_em_moments,
    ou_exact_given_increments,
    ou_exact_moments,
    ou_jumps_exact_given_noise,
    strong_errors,
)

from fepg.sde import JumpDiffusion, PoissonJumps, simulate

T = 1.0
SLOPE_TOL = 0.15  # see module docstring
MAX_SLOPE_SE = 0.05  # the tolerance argument needs a small Monte Carlo error
N_SE = 4.0  # means agree within 4 standard errors


def _report(name, h, err, slope, se):
    levels = ", ".join(f"N={round(T / hh)}: {e:.3e}" for hh, e in zip(h, err, strict=True))
    print(f"\n{name}: slope {slope:.3f} ± {se:.3f} (MC SE)  [{levels}]")


def _levels(noise, factors):
    """(h, coarsened noise) for each coarsening factor, finest first."""
    n_fine = noise.dW.shape[1]
    return [(T * f / n_fine, noise.coarsen(f)) for f in factors]


def _assert_slope(slope, se, theory):
    assert se < MAX_SLOPE_SE, f"slope SE {se:.3f} too large for the tolerance argument"
    assert abs(slope - theory) < SLOPE_TOL, f"slope {slope:.3f}, theory {theory}"


def _assert_decreasing(err):
    assert np.all(np.diff(err) < 0), f"errors do not decrease with h: {err}"


# -- 1a. GBM: Euler–Maruyama 0.5, Milstein 1.0 ---------------------------------
GBM_A, GBM_B, GBM_X0 = 0.5, 0.8, 1.0
GBM_N_FINE = 2**9
GBM_FACTORS = (1, 2, 4, 8, 16, 32, 64)  # N = 512 ... 8
GBM_K = 4000  # paths; slope SE ≲ 0.01 (printed)


@pytest.fixture(scope="module")
def gbm():
    """dx = a x dt + b x dw, diagonal noise with dC/dx = b; fine noise and exact x_T."""
    model = JumpDiffusion(
        lambda t, x: GBM_A * x,
        lambda t, x: GBM_B * x,
        noise="diagonal",
        diffusion_derivative=lambda t, x: np.full_like(x, GBM_B),
        name="gbm",
    )
    grid = np.linspace(0.0, T, GBM_N_FINE + 1)
    fine = simulate(model, [GBM_X0], grid, GBM_K, seed=20240601, save_at="final")
    exact = gbm_exact([GBM_X0], [GBM_A], [[GBM_B]], T, fine.noise.dW)[:, 0]
    return model, fine.noise, exact


@pytest.mark.parametrize(("method", "theory"), [("euler", 0.5), ("milstein", 1.0)])
def test_strong_order_gbm(gbm, method, theory):
    """E|x_T − x0 exp((a − b²/2)T + b W_T)| ∝ h^order, W_T = Σ dW of the same path."""
    model, noise, exact = gbm
    h, per_path = [], []
    for hh, nz in _levels(noise, GBM_FACTORS):
        x = simulate(model, [GBM_X0], nz.t, method=method, noise=nz, save_at="final").x
        h.append(hh)
        per_path.append(x[:, -1, 0] - exact)
    err, slope, se = strong_errors(h, per_path)
    _report(f"GBM {method}", h, err, slope, se)
    _assert_decreasing(err[::-1])
    _assert_slope(slope, se, theory)


# -- 1b. additive-noise OU: Euler–Maruyama 1.0 ---------------------------------
OU_A, OU_SIGMA, OU_X0 = 1.0, 0.5, 1.0
OU_N_FINE = 2**11
OU_FACTORS = (8, 16, 32, 64, 128)  # N = 256 ... 16
OU_K = 2000  # paths


def test_strong_order_euler_additive_ou():
    """dx = −a x dt + σ dw: EM has strong order 1 with additive noise.

    Reference: the exact solution x_T = x0 e^{−aT} + σ ∫ e^{−a(T−s)} dW(s),
    conditioned on the 2^11 recorded fine increments. Its remainder is Gaussian
    and independent of every increment, so the RMS error against the exact
    solution is sqrt(E|x_EM − ref|² + resid_var) exactly (Pythagoras); the
    remainder's sd (≈ σ a h_fine sqrt(T/12) ≈ 5e-5) is asserted below 10% of the
    smallest measured error anyway, so the correction is negligible.
    """
    model = JumpDiffusion(lambda t, x: -OU_A * x, np.array([[OU_SIGMA]]), noise="additive")
    grid = np.linspace(0.0, T, OU_N_FINE + 1)
    fine = simulate(model, [OU_X0], grid, OU_K, seed=20240602, save_at="final")
    ref, resid_sd = ou_exact_given_increments(OU_X0, OU_A, OU_SIGMA, grid, fine.noise.dW)
    h, per_path = [], []
    for hh, nz in _levels(fine.noise, OU_FACTORS):
        x = simulate(model, [OU_X0], nz.t, method="euler", noise=nz, save_at="final").x
        h.append(hh)
        per_path.append(x[:, -1, 0] - ref)
    err, slope, se = strong_errors(h, per_path, p=2, offset=resid_sd**2)
    _report("OU euler (RMS)", h, err, slope, se)
    print(f"reference remainder sd {resid_sd:.2e}")
    assert resid_sd < 0.1 * err.min()
    _assert_decreasing(err[::-1])
    _assert_slope(slope, se, 1.0)


# -- 1c. SRI2: strong order 1 -------------------------------------------------
def _noncommutative_model():
    """2 states, 2 Brownian motions, state-dependent general C (K, 2, 2).

    Columns b¹ = (0.4 cos x₂, 0.3), b² = (0.2, 0.5 sin x₁):
    L¹b² = (0, 0.2 cos x₁ cos x₂) ≠ L²b¹ = (−0.2 sin x₁ sin x₂, 0), so the noise
    is non-commutative and the Lévy areas in I decide between order 0.5 and 1.
    """

    def drift(t, x):
        return np.stack([-0.5 * x[:, 0] + np.sin(x[:, 1]), -x[:, 1] + 0.3 * np.cos(x[:, 0])], 1)

    def diffusion(t, x):
        c = np.empty((x.shape[0], 2, 2))
        c[:, 0, 0] = 0.4 * np.cos(x[:, 1])
        c[:, 0, 1] = 0.2
        c[:, 1, 0] = 0.3
        c[:, 1, 1] = 0.5 * np.sin(x[:, 0])
        return c

    return JumpDiffusion(drift, diffusion, noise="general", name="noncommutative")


NC_X0 = np.array([0.5, 1.0])
NC_N_FINE = 2**11
NC_FACTORS = (8, 16, 32, 64, 128)  # N = 256 ... 16, all ≥ 8× coarser than the reference
NC_K = 1000  # paths; slope SE ≈ 0.01 (printed)


def _coarse_with_levy(noise, factor, keep_levy=True):
    """Coarsened noise with its iterated integrals rebuilt from the fine ones (exactly)."""
    coarse = noise.coarsen(factor)
    # fepg's coarsening of I against this file's independent formula
    np.testing.assert_allclose(
        coarse.I, coarsen_iterated(noise.dW, noise.I, factor), rtol=0, atol=1e-13
    )
    iterated = coarse.I
    if not keep_levy:  # only the symmetric part ½(ΔW_i ΔW_j − h δ_ij): no Lévy area
        iterated = 0.5 * (iterated + np.swapaxes(iterated, 2, 3))
    return replace(coarse, I=iterated)


@pytest.fixture(scope="module")
def noncommutative():
    """Fine SRI2 reference on 2^11 steps; its noise carries fine I from fepg."""
    model = _noncommutative_model()
    grid = np.linspace(0.0, T, NC_N_FINE + 1)
    fine = simulate(model, NC_X0, grid, NC_K, seed=20240603, method="sri2", save_at="final")
    return model, fine.noise, fine.x[:, -1]


def test_coarsened_iterated_integrals_are_consistent(noncommutative):
    """Checks of coarsen_iterated itself: I + Iᵀ = ΔW ΔWᵀ − h·1 on every coarse step
    (Itô's product rule), and coarsening in two stages equals coarsening at once."""
    _, noise, _ = noncommutative
    for f in (2, 16):
        nz = _coarse_with_levy(noise, f)
        h = nz.t[1] - nz.t[0]
        sym = nz.I + np.swapaxes(nz.I, 2, 3)
        expected = np.einsum("kni,knj->knij", nz.dW, nz.dW) - h * np.eye(2)
        np.testing.assert_allclose(sym, expected, atol=1e-12)
    two_stage = coarsen_iterated(noise.coarsen(4).dW, coarsen_iterated(noise.dW, noise.I, 4), 8)
    np.testing.assert_allclose(two_stage, coarsen_iterated(noise.dW, noise.I, 32), atol=1e-12)


def test_strong_order_sri2_noncommutative(noncommutative):
    """SRI2 → order 1 with the exact coarse I; without Lévy areas (and EM) only ≈ 0.5.

    Reference: SRI2 on the 2^11-step grid with the same fine noise. The coarse
    iterated integrals are the exact functionals of the fine data
    (``coarsen_iterated``), so the coarse runs and the reference see one and the
    same noise. The reference's own error is ≈ 1/8 of the error on the finest
    test grid (order 1, ratio of step sizes ≥ 8), which can bias the fitted
    slope by at most ≈ 0.05.
    """
    model, noise, ref = noncommutative
    n_fine = noise.dW.shape[1]
    results = {}
    for label, method, keep in (
        ("sri2", "sri2", True),
        ("sri2 no Lévy area", "sri2", False),
        ("euler", "euler", True),
    ):
        h, per_path = [], []
        for f in NC_FACTORS:
            nz = _coarse_with_levy(noise, f, keep)
            x = simulate(model, NC_X0, nz.t, method=method, noise=nz, save_at="final").x
            h.append(T * f / n_fine)
            per_path.append(np.linalg.norm(x[:, -1] - ref, axis=1))
        err, slope, se = strong_errors(h, per_path)
        _report(f"non-commutative {label}", h, err, slope, se)
        results[label] = (err, slope, se)
    err, slope, se = results["sri2"]
    _assert_decreasing(err[::-1])
    _assert_slope(slope, se, 1.0)
    # power: the same test rejects order 1 when the Lévy areas are wrong (theory 0.5;
    # an O(h) part still visible at coarse steps lifts the fitted slope a little)
    assert results["sri2 no Lévy area"][1] < 0.8
    _assert_slope(results["euler"][1], results["euler"][2], 0.5)


SRI_GBM_A, SRI_GBM_B = 0.5, np.array([0.6, 0.4])
SRI_GBM_N_FINE = 2**9
SRI_GBM_FACTORS = (1, 2, 4, 8, 16, 32, 64)  # N = 512 ... 8
SRI_GBM_K = 2000  # paths


def test_strong_order_sri2_gbm_two_noises():
    """dx = a x dt + x (b₁ dW₁ + b₂ dW₂) with general noise, against the closed form
    x_T = x0 exp((a − (b₁² + b₂²)/2)T + b₁W₁ + b₂W₂): SRI2 order 1.

    Commutative noise (L¹b² = L²b¹ = b₁b₂x), so only the symmetric part of I —
    fixed by dW — matters; the coarse I are still the exact fine-grid sums.
    """
    b = SRI_GBM_B
    model = JumpDiffusion(lambda t, x: SRI_GBM_A * x, lambda t, x: x[:, :, None] * b, name="gbm2")
    grid = np.linspace(0.0, T, SRI_GBM_N_FINE + 1)
    fine = simulate(model, [1.0], grid, SRI_GBM_K, seed=20240604, method="sri2", save_at="final")
    exact = gbm_exact([1.0], [SRI_GBM_A], b[None, :], T, fine.noise.dW)[:, 0]
    h, per_path = [], []
    for f in SRI_GBM_FACTORS:
        nz = _coarse_with_levy(fine.noise, f)
        x = simulate(model, [1.0], nz.t, method="sri2", noise=nz, save_at="final").x
        h.append(T * f / SRI_GBM_N_FINE)
        per_path.append(x[:, -1, 0] - exact)
    err, slope, se = strong_errors(h, per_path)
    _report("GBM 2 noises sri2", h, err, slope, se)
    _assert_decreasing(err[::-1])
    _assert_slope(slope, se, 1.0)


# -- 2. weak order of Euler–Maruyama on OU -------------------------------------
WEAK_N = (16, 32, 64, 128, 256, 512)


def test_weak_order_euler_ou_exact_moments():
    """No Monte Carlo: the EM chain x_{k+1} = (1 − a h) x_k + σ ΔW_k is linear-Gaussian,
    so its mean x0 (1 − ah)^N and variance σ²h(1 − (1 − ah)^{2N})/(1 − (1 − ah)²) are
    exact. The biases against the exact OU moments have slope 1 in h.

    Tolerance ±0.1: nothing is random; the fitted slope deviates from 1 only by
    the relative O(ah) ≤ 1/16 higher-order terms.
    """
    m_exact, v_exact = ou_exact_moments(OU_X0, OU_A, OU_SIGMA, T)
    h = np.array([T / n for n in WEAK_N])
    moments = [ou_em_moments(OU_X0, OU_A, OU_SIGMA, T, n) for n in WEAK_N]
    bias = {
        "mean": [abs(m - m_exact) for m, _ in moments],
        "variance": [abs(v - v_exact) for _, v in moments],
        "second moment": [abs(m**2 + v - m_exact**2 - v_exact) for m, v in moments],
    }
    for name, b in bias.items():
        slope = loglog_slope(h, b)
        print(f"\nOU EM weak bias of the {name}: slope {slope:.4f}, biases {np.round(b, 8)}")
        assert abs(slope - 1.0) < 0.1


WEAK_MC_N = 8  # coarse on purpose: the discrete and continuous moments differ by ≈ 10 SE
WEAK_MC_K = 20000  # paths: SE(mean) ≈ 2.4e-3, SE(var) ≈ 1.2e-3


def test_euler_ou_sample_moments_match_exact_discrete_chain():
    """Simulated x_T (K = 20000, N = 8) has the EM chain's exact mean and variance.

    The chain is Gaussian, so SE(mean) = sqrt(v/K) and SE(sample variance) =
    v sqrt(2/(K − 1)) exactly. Power check: the same sample rejects the
    *continuous* OU mean, which is ≈ 10 SE away at h = 1/8.
    """
    model = JumpDiffusion(lambda t, x: -OU_A * x, np.array([[OU_SIGMA]]), noise="additive")
    grid = np.linspace(0.0, T, WEAK_MC_N + 1)
    x_T = simulate(model, [OU_X0], grid, WEAK_MC_K, seed=20240605, save_at="final").x[:, -1, 0]
    m_n, v_n = ou_em_moments(OU_X0, OU_A, OU_SIGMA, T, WEAK_MC_N)
    se_mean = np.sqrt(v_n / WEAK_MC_K)
    se_var = v_n * np.sqrt(2.0 / (WEAK_MC_K - 1))
    z_mean = (x_T.mean() - m_n) / se_mean
    z_var = (x_T.var(ddof=1) - v_n) / se_var
    m_cont, _ = ou_exact_moments(OU_X0, OU_A, OU_SIGMA, T)
    z_cont = (x_T.mean() - m_cont) / se_mean
    print(
        f"\nOU EM N={WEAK_MC_N}: z(mean) {z_mean:.2f}, z(var) {z_var:.2f}, "
        f"z(mean vs continuous OU) {z_cont:.1f}"
    )
    assert abs(z_mean) < N_SE
    assert abs(z_var) < N_SE
    assert abs(z_cont) > N_SE


# -- 3. Merton jump diffusion --------------------------------------------------
M_A, M_B, M_LAM, M_MU, M_DELTA, M_X0 = 0.1, 0.4, 2.0, -0.1, 0.3, 1.0
M_N_FINE = 2**9
M_FACTORS = (1, 2, 4, 8, 16, 32, 64)  # N = 512 ... 8
M_K = 4000  # paths; ≈ 8000 jump events in all


def _merton_model():
    """dx = a x dt + b x dw + x (Y − 1) dP, Y ~ LogNormal(μ, δ²), rate λ."""
    jumps = PoissonJumps(
        [M_LAM],
        lambda t, x, y: x[:, :, None] * (y[:, None, :] - 1.0),
        marks=lambda rng, size: rng.lognormal(M_MU, M_DELTA, size),
    )
    return JumpDiffusion(lambda t, x: M_A * x, lambda t, x: M_B * x, jumps, noise="diagonal")


@pytest.fixture(scope="module")
def merton():
    model = _merton_model()
    grid = np.linspace(0.0, T, M_N_FINE + 1)
    fine = simulate(
        model, [M_X0], grid, M_K, seed=20240606, method="jump_adapted_euler", save_at="final"
    )
    exact = merton_exact(M_X0, M_A, M_B, T, fine.noise.dW, fine.noise.events, M_K)
    return model, fine.noise, exact


def _merton_errors(merton, method):
    model, noise, exact = merton
    h, per_path = [], []
    for hh, nz in _levels(noise, M_FACTORS):
        for field in ("path", "time", "mark"):  # the jumps stay identical
            assert np.array_equal(getattr(nz.events, field), getattr(noise.events, field))
        x = simulate(model, [M_X0], nz.t, method=method, noise=nz, save_at="final").x
        h.append(hh)
        per_path.append(x[:, -1, 0] - exact)
    err, slope, se = strong_errors(h, per_path)
    _report(f"Merton {method}", h, err, slope, se)
    return err, slope, se


def test_strong_order_jump_adapted_euler_merton(merton):
    """E|x_T − x0 exp((a − b²/2)T + b W_T) Π Y_j| ∝ h^0.5 with the recorded W and marks."""
    err, slope, se = _merton_errors(merton, "jump_adapted_euler")
    _assert_decreasing(err[::-1])
    _assert_slope(slope, se, 0.5)


def test_plain_euler_converges_on_merton(merton):
    """Plain Euler applies each jump at the start-of-step state: still convergent.

    Weaker assertion (no theory claimed beyond convergence): errors decrease
    with h, fitted slope > 0.35, and the finest error is < 1/4 of the coarsest.
    """
    err, slope, _ = _merton_errors(merton, "euler")
    _assert_decreasing(err[::-1])
    assert slope > 0.35
    assert err[0] < 0.25 * err[-1]


MM_N = 64
MM_K = 20000  # paths: SE of the mean ≈ 0.004


def test_merton_mean_matches_closed_form():
    """E x_T = x0 exp(aT + λT(E[Y] − 1)), E[Y] = exp(μ + δ²/2), within 4 SE, for both
    the jump-adapted Euler x_T (N = 64) and the exact x_T built from the recorded
    noise (which checks the recorded Poisson counts and marks).

    The EM discretisation bias of the mean is ≤ x0 e^{aT} a²T h/2 ≈ 1e-4 at
    h = 1/64, i.e. < 0.03 SE, so it cannot decide the test.
    """
    grid = np.linspace(0.0, T, MM_N + 1)
    paths = simulate(
        _merton_model(),
        [M_X0],
        grid,
        MM_K,
        seed=20240607,
        method="jump_adapted_euler",
        save_at="final",
    )
    closed = merton_mean(M_X0, M_A, M_LAM, T, M_MU, M_DELTA)
    exact = merton_exact(M_X0, M_A, M_B, T, paths.noise.dW, paths.noise.events, MM_K)
    for name, x_T in (("jump-adapted euler", paths.x[:, -1, 0]), ("exact from noise", exact)):
        se = x_T.std(ddof=1) / np.sqrt(MM_K)
        z = (x_T.mean() - closed) / se
        print(f"\nMerton E[x_T] {name}: {x_T.mean():.5f} vs {closed:.5f} (z = {z:.2f})")
        assert abs(z) < N_SE
    n_events = len(paths.noise.events)
    z_events = (n_events - M_LAM * T * MM_K) / np.sqrt(M_LAM * T * MM_K)  # Poisson count
    assert abs(z_events) < N_SE


# -- 3b. the jump-adapted scheme keeps the diffusion scheme's order ------------
JO_A, JO_SIGMA, JO_LAM, JO_DELTA, JO_X0 = 1.0, 0.5, 3.0, 0.4, 1.0
JO_N_FINE = 2**11
JO_FACTORS = (4, 8, 16, 32, 64)  # N = 512 ... 32
JO_K = 2000  # paths; ≈ 6000 jump events


def test_jump_adapted_euler_keeps_order_one_with_additive_noise():
    """dx = −a x dt + σ dw + x (Y − 1) dP: additive noise, state-dependent jumps.

    Jump-adapted Euler keeps EM's additive-noise order 1 (DESIGN.md §1); plain
    Euler, which evaluates the jump at x(t_k) instead of x(τ−) (they differ by
    σ(W(τ) − W(t_k)) = O(√h)), drops to order 0.5. Unlike Merton's model, whose
    jumps commute with the GBM flow, this problem is sensitive to the jump times
    and to the Brownian path at them (``JumpEvents.w_offset``).

    Reference: the exact solution conditioned on the fine noise (grid increments
    and the Brownian path at the jump times). Its remainder is independent of
    the recorded noise, so the jump-adapted RMS error is exact with the
    remainder's variance added (see ``ou_jumps_exact_given_noise``); the
    remainder's sd is also asserted < 10% of every error.

    Plain Euler is measured by the mean absolute error: two jumps in one step
    cost it an O(1) error with probability O(h), which makes its RMS error
    heavy-tailed (slope SE ≈ 0.08 with these K). By the triangle inequality its
    error against the exact solution is within the remainder's sd (≈ 6e-5, vs
    errors ≥ 6e-3) of the one measured. Its fitted slope still carries an O(h)
    part at these step sizes (≈ 0.55–0.6 over seeds), so it is only asserted
    to be well below 1: this shows that the test can tell the two schemes apart.
    """
    jumps = PoissonJumps(
        [JO_LAM],
        lambda t, x, y: x[:, :, None] * (y[:, None, :] - 1.0),
        marks=lambda rng, size: rng.lognormal(0.0, JO_DELTA, size),
    )
    model = JumpDiffusion(lambda t, x: -JO_A * x, np.array([[JO_SIGMA]]), jumps, noise="additive")
    grid = np.linspace(0.0, T, JO_N_FINE + 1)
    fine = simulate(
        model, [JO_X0], grid, JO_K, seed=20240608, method="jump_adapted_euler", save_at="final"
    )
    ref, resid_var = ou_jumps_exact_given_noise(JO_X0, JO_A, JO_SIGMA, fine.noise)
    resid_sd = float(np.sqrt(resid_var.mean()))
    # the reference itself: E x_T = x0 e^{−aT} E[Π Y] = x0 exp(−aT + λT(E[Y] − 1))
    closed = merton_mean(JO_X0, -JO_A, JO_LAM, T, 0.0, JO_DELTA)
    z_ref = (ref.mean() - closed) / (ref.std(ddof=1) / np.sqrt(JO_K))
    print(f"\nOU with jumps: E[reference] {ref.mean():.4f} vs {closed:.4f} (z = {z_ref:.2f})")
    assert abs(z_ref) < N_SE
    print(f"reference remainder sd {resid_sd:.2e}")
    fits = {}
    for method, p, offset in (("jump_adapted_euler", 2, resid_sd**2), ("euler", 1, 0.0)):
        h, per_path = [], []
        for hh, nz in _levels(fine.noise, JO_FACTORS):
            x = simulate(model, [JO_X0], nz.t, method=method, noise=nz, save_at="final").x
            h.append(hh)
            per_path.append(x[:, -1, 0] - ref)
        err, slope, se = strong_errors(h, per_path, p=p, offset=offset)
        _report(f"OU with jumps {method} ({'RMS' if p == 2 else 'mean abs'})", h, err, slope, se)
        _assert_decreasing(err[::-1])
        assert resid_sd < 0.1 * err.min()
        fits[method] = (slope, se)
    _assert_slope(*fits["jump_adapted_euler"], 1.0)
    assert fits["euler"][1] < MAX_SLOPE_SE
    assert fits["euler"][0] < 0.75
