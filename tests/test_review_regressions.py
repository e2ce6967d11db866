"""Regression tests for defects found in review (each failed before its fix)."""

import numpy as np
import pytest

from fepg.cli import main
from fepg.gradients import girsanov_score
from fepg.primitives import PointAttractor
from fepg.sde import JumpDiffusion, PoissonJumps, simulate


def test_select_with_repeated_rows_replays_each_copy():
    jumps = PoissonJumps([3.0], lambda t, x: np.full(x.shape + (1,), 0.5))
    model = JumpDiffusion(lambda t, x: -x, np.eye(1), jumps, noise="additive")
    t = np.linspace(0, 1, 21)
    paths = simulate(model, [1.0], t, 5, seed=4, method="jump_adapted_euler")
    noise = paths.noise.select(np.array([2, 2, 0]))
    assert len(noise.events) == noise.dN.sum()
    again = simulate(model, [1.0], t, noise=noise, method="jump_adapted_euler")
    np.testing.assert_array_equal(again.x, paths.x[[2, 2, 0]])


def test_changing_alpha_changes_the_simulated_phase():
    prim = PointAttractor(5)
    t = np.linspace(0, 1, 101)
    simulate(prim, prim.reset(), t, 2)  # fills the drift's cache
    prim.alpha = 2.0
    sim = simulate(prim, prim.reset(), t, 2).x[0]
    np.testing.assert_allclose(sim, prim.deterministic_states(t), rtol=0, atol=1e-12)
    assert sim[-1, 0] == pytest.approx((1 - 2.0 * 0.01) ** 100, rel=1e-12)  # Euler, new alpha


def test_fit_with_fixed_amplitudes_and_several_dofs():
    t = np.linspace(0, 1, 101)
    y = np.column_stack([np.cos(2 * np.pi * t), np.sin(2 * np.pi * t)])
    prim = PointAttractor(20, 2, scaling=[1.0, 2.0]).fit(t, y)
    assert np.all(np.isfinite(prim.get_params()))


def test_fit_refuses_transposed_velocities():
    t = np.linspace(0, 1, 50)
    y = np.column_stack([t**2, t**3])
    with pytest.raises(ValueError, match=r"yd must have the shape of y \(50, 2\), got \(2, 50\)"):
        PointAttractor(10, 2).fit(t, y, yd=np.gradient(y, t, axis=0).T)


def test_score_until_zero_with_a_control():
    model = JumpDiffusion(lambda t, x, u: u, np.eye(1), noise="additive")
    jac = lambda t, x, u: np.ones((x.shape[0], 1, 1)) * u[:, None, :]  # noqa: E731
    paths = simulate(model, [0.0], np.linspace(0, 1, 5), 3, seed=0, policy=lambda t, x: x + 1)
    np.testing.assert_array_equal(girsanov_score(model, paths, jacobian=jac, until=0), 0.0)


def test_score_refuses_non_euler_paths():
    model = JumpDiffusion(lambda t, x: -x, np.eye(1), noise="additive")
    model.theta_jacobian = lambda t, x, u: np.ones((x.shape[0], 1, 1))
    paths = simulate(model, [0.0], np.linspace(0, 1, 5), 3, seed=0, method="milstein")
    with pytest.raises(ValueError, match="method='milstein'"):
        girsanov_score(model, paths)


def test_cli_defaults_to_the_demo_with_options(tmp_path):
    code = main(["--out", str(tmp_path), "--paths", "500", "--steps", "20", "--no-learning"])
    assert code == 0 and (tmp_path / "summary.json").exists()
