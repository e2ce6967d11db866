"""Scheme contracts: declared capabilities, refusals, the SRI2 tableau's order conditions."""

import numpy as np
import pytest

from fepg.sde import SCHEMES, SRI2, JumpDiffusion, PoissonJumps, simulate


def test_every_scheme_declares_its_capabilities():
    for name, cls in SCHEMES.items():
        assert cls.name == name
        assert cls.noise_forms <= {"general", "diagonal", "additive"}
        assert isinstance(cls.supports_jumps, bool)
        assert cls.strong_order in (0.5, 1.0) and cls.weak_order == 1.0


def test_sri2_tableau_satisfies_strong_order_one_conditions():
    """Rößler (2010), Theorem 6.4: order conditions of strong order 1 for Itô SRI methods."""
    e = np.ones(3)
    a, b1, b2 = SRI2.alpha, SRI2.beta1, SRI2.beta2
    A1, B1 = SRI2.A1, SRI2.B1
    assert a @ e == pytest.approx(1.0)
    assert b1 @ e == pytest.approx(1.0)
    assert b2 @ e == pytest.approx(0.0)
    assert b2 @ (B1 @ e) == pytest.approx(1.0)
    assert b2 @ (A1 @ e) == pytest.approx(0.0)
    assert b2 @ (B1 @ e) ** 2 == pytest.approx(0.0)
    assert b2 @ (B1 @ (B1 @ e)) == pytest.approx(0.0)
    # explicit: strictly lower-triangular stage matrices
    for mat in (SRI2.A0, A1, B1):
        assert np.all(np.triu(mat) == 0)
    # c0 = A0 e and c1 = A1 e (consistent stage times)
    np.testing.assert_array_equal(SRI2.c0, SRI2.A0 @ e)
    np.testing.assert_array_equal(SRI2.c1, A1 @ e)


def jumpy():
    return JumpDiffusion(
        lambda t, x: -x,
        lambda t, x: 0.1 * x,
        PoissonJumps([1.0], lambda t, x: np.ones(x.shape + (1,))),
        noise="diagonal",
        diffusion_derivative=lambda t, x: 0.1 + 0 * x,
    )


@pytest.mark.parametrize("method", ["milstein", "sri2"])
def test_schemes_without_jump_support_refuse_jumps(method):
    with pytest.raises(ValueError, match=f"method '{method}' does not handle Poisson jumps"):
        simulate(jumpy(), [1.0], np.linspace(0, 1, 5), 3, method=method)


def test_milstein_refuses_general_noise_and_missing_derivative():
    general = JumpDiffusion(lambda t, x: -x, lambda t, x: np.ones(x.shape + (2,)))
    with pytest.raises(ValueError, match="supports noise forms"):
        simulate(general, [1.0], np.linspace(0, 1, 5), 3, method="milstein")
    diag = JumpDiffusion(lambda t, x: -x, lambda t, x: 0.1 * x, noise="diagonal")
    with pytest.raises(ValueError, match="diffusion_derivative"):
        simulate(diag, [1.0], np.linspace(0, 1, 5), 3, method="milstein")


def test_sri2_refuses_replayed_noise_without_iterated_integrals():
    model = JumpDiffusion(lambda t, x: -x, lambda t, x: np.ones(x.shape + (2,)))
    paths = simulate(model, [1.0], np.linspace(0, 1, 5), 3, seed=0)  # euler: no I recorded
    with pytest.raises(ValueError, match="needs iterated integrals"):
        simulate(model, [1.0], np.linspace(0, 1, 5), noise=paths.noise, method="sri2")


def test_sri2_replay_and_iterated_integrals():
    model = JumpDiffusion(
        lambda t, x: -x, lambda t, x: np.stack([0.2 * x, 0.1 * np.sin(x)], axis=2)
    )
    t = np.linspace(0, 1, 21)
    big = simulate(model, [1.0, 0.5], t, 70, seed=9, method="sri2")
    again = simulate(model, [1.0, 0.5], t, noise=big.noise, method="sri2")
    np.testing.assert_array_equal(again.x, big.x)
    # iterated integrals: I + I^T = dW dW^T - h Id (Itô)
    i_sym = big.noise.I + np.swapaxes(big.noise.I, 2, 3)
    dw = big.dW
    expected = dw[..., :, None] * dw[..., None, :] - np.diff(t)[None, :, None, None] * np.eye(2)
    np.testing.assert_allclose(i_sym, expected, atol=1e-12)


def test_additive_noise_milstein_equals_euler(ou_additive):
    t = np.linspace(0, 1, 30)
    eul = simulate(ou_additive, np.ones(3), t, 10, seed=1)
    mil = simulate(ou_additive, np.ones(3), t, noise=eul.noise, method="milstein")
    np.testing.assert_allclose(mil.x, eul.x, rtol=0, atol=1e-14)
