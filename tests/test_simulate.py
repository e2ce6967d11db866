"""simulate(): shapes, replay, chunk invariance, storage options, accumulators."""

import numpy as np
import pytest

from fepg.sde import BLOCK_PATHS, JumpDiffusion, Paths, simulate


def grid(n=50, t1=1.0):
    return np.linspace(0.0, t1, n + 1)


def test_shapes_and_recorded_noise(merton):
    paths = simulate(merton, [1.0], grid(40), 7, seed=3)
    assert paths.x.shape == (7, 41, 1)
    assert paths.dW.shape == (7, 40, 1)
    assert paths.dN.shape == (7, 40, 1)
    assert paths.t.shape == (41,)
    assert paths.u is None
    ev = paths.noise.events
    assert len(ev) == paths.dN.sum()
    # every event lies inside its step
    t = paths.grid
    assert np.all((ev.time >= t[ev.step]) & (ev.time < t[ev.step + 1]))


@pytest.mark.parametrize("method", ["euler", "jump_adapted_euler"])
def test_replay_reproduces_paths_exactly(merton, method):
    a = simulate(merton, [1.0], grid(), 300, seed=11, method=method)
    b = simulate(merton, [1.0], grid(), noise=a.noise, method=method)
    np.testing.assert_array_equal(a.x, b.x)


@pytest.mark.parametrize("method", ["euler", "jump_adapted_euler", "sri2"])
def test_chunking_does_not_change_results(method):
    # Jumps only for the schemes that support them; sri2 gets a general-noise model.
    if method == "sri2":
        model = JumpDiffusion(
            lambda t, x: -x,
            lambda t, x: np.stack([0.2 * x, 0.1 + 0 * x], axis=2),
            noise="general",
        )
    else:
        from fepg.sde import PoissonJumps

        model = JumpDiffusion(
            lambda t, x: -x,
            lambda t, x: 0.2 + 0.1 * x,
            PoissonJumps([3.0], lambda t, x: np.full(x.shape + (1,), 0.5)),
            noise="diagonal",
        )
    k = 2 * BLOCK_PATHS + 77  # three blocks, the last one partial
    whole = simulate(model, [1.0], grid(20), k, seed=5, method=method)
    for chunk in (BLOCK_PATHS, 700, 2 * BLOCK_PATHS):
        part = simulate(model, [1.0], grid(20), k, seed=5, method=method, chunk_size=chunk)
        np.testing.assert_array_equal(whole.x, part.x)
        np.testing.assert_array_equal(whole.dW, part.dW)


def test_generator_and_int_seeds_are_reproducible(ou_additive):
    a = simulate(ou_additive, np.ones(3), grid(), 20, seed=np.random.default_rng(4))
    b = simulate(ou_additive, np.ones(3), grid(), 20, seed=np.random.default_rng(4))
    c = simulate(ou_additive, np.ones(3), grid(), 20, seed=5)
    np.testing.assert_array_equal(a.x, b.x)
    assert not np.allclose(a.x, c.x)


def test_policy_is_closed_loop_and_recorded(controlled):
    gain = -2.0
    paths = simulate(controlled, [1.0], grid(30), 50, seed=0, policy=lambda t, x: gain * x)
    assert paths.u.shape == (50, 30, 1)
    np.testing.assert_allclose(paths.u, gain * paths.x[:, :-1])
    # the closed-loop chain is x' = x + (-x + gain x) dt + 0.2 dW
    dt = paths.grid[1] - paths.grid[0]
    expected = paths.x[:, :-1] * (1 + (gain - 1) * dt) + 0.2 * paths.dW
    np.testing.assert_allclose(paths.x[:, 1:], expected, rtol=0, atol=1e-13)


def test_save_at_and_accumulators_match_full_storage(ou_additive):
    t = grid(60)
    full = simulate(ou_additive, np.ones(3), t, 40, seed=2)
    cost = {"running": lambda s: (s.x**2).sum(axis=1) * s.dt, "score": lambda s: s.dW}
    part = simulate(
        ou_additive,
        np.ones(3),
        t,
        40,
        seed=2,
        save_at="final",
        accumulate=cost,
        record_noise=False,
        chunk_size=16,
    )
    assert part.x.shape == (40, 1, 3) and part.noise is None
    np.testing.assert_array_equal(part.x[:, 0], full.x[:, -1])
    expected = ((full.x[:, :-1] ** 2).sum(axis=2) * np.diff(t)).sum(axis=1)
    np.testing.assert_allclose(part.totals["running"], expected, rtol=1e-12)
    np.testing.assert_allclose(part.totals["score"], full.dW.sum(axis=1), rtol=1e-12)
    some = simulate(ou_additive, np.ones(3), t, 40, seed=2, save_at=[0, 10, 60])
    np.testing.assert_array_equal(some.x, full.x[:, [0, 10, 60]])
    np.testing.assert_array_equal(some.t, t[[0, 10, 60]])


def test_per_path_initial_states(ou_additive):
    x0 = np.arange(12.0).reshape(4, 3)
    paths = simulate(ou_additive, x0, grid(), seed=0)
    np.testing.assert_array_equal(paths.x[:, 0], x0)


def test_nonuniform_grid_uses_each_step():
    model = JumpDiffusion(lambda t, x: np.ones_like(x), np.zeros((1, 1)), noise="additive")
    t = np.array([0.0, 0.1, 0.5, 0.6, 2.0])
    paths = simulate(model, [0.0], t, 2, seed=0)
    np.testing.assert_allclose(paths.x[0, :, 0], t)
    # increments have variance dt_k: check the scaling on many paths
    many = simulate(model, [0.0], t, 20000, seed=1)
    var = many.dW[:, :, 0].var(axis=0)
    # 20000 paths: the relative s.e. of a variance is sqrt(2/K) = 1%; allow 4 s.e.
    np.testing.assert_allclose(var, np.diff(t), rtol=0.04)


def test_nonfinite_path_is_reported_with_index_and_step():
    # dx = x^2 dt blows up at t = 1/x0; only paths started at 2 explode on [0, 1]
    model = JumpDiffusion(lambda t, x: x**2, np.zeros((1, 1)), noise="additive")
    x0 = np.array([[0.1], [0.1], [2.0], [0.1]])
    t = np.linspace(0, 1, 201)
    with (
        np.errstate(over="ignore"),
        pytest.raises(
            FloatingPointError, match=r"path 2 became non-finite \(NaN or inf\) in step \d+"
        ),
    ):
        simulate(model, x0, t, seed=0)
    with np.errstate(over="ignore", invalid="ignore"):
        flagged = simulate(model, x0, t, seed=0, on_nonfinite="flag")
    assert flagged.nonfinite.tolist() == [False, False, True, False]
    step = flagged.nonfinite_step[2]
    assert np.all(np.isfinite(flagged.x[2, : step + 1]))
    assert not np.isfinite(flagged.x[2, step + 1]).all()


def test_save_and_load_roundtrip_without_pickle(tmp_path, merton):
    paths = simulate(merton, [1.0], grid(), 30, seed=1, accumulate={"c": lambda s: s.x[:, 0]})
    f = tmp_path / "paths.npz"
    paths.save(f)
    back = Paths.load(f)
    np.testing.assert_array_equal(back.x, paths.x)
    np.testing.assert_array_equal(back.dW, paths.dW)
    np.testing.assert_array_equal(back.noise.events.mark, paths.noise.events.mark)
    np.testing.assert_array_equal(back.totals["c"], paths.totals["c"])
    again = simulate(merton, [1.0], grid(), noise=back.noise)
    np.testing.assert_array_equal(again.x, paths.x)
    with np.load(f, allow_pickle=False) as data:
        assert all(data[k].dtype != object for k in data.files)


def test_deterministic_model_without_brownian_motion():
    """m = 0: an ODE. Euler has global error O(h), SRI2 (Heun without noise) O(h²)."""
    model = JumpDiffusion(lambda t, x: -x, np.zeros((1, 0)), noise="additive")
    errors = {"euler": [], "sri2": []}
    for n in (20, 40, 80):
        for method in errors:
            paths = simulate(model, [1.0], np.linspace(0, 1, n + 1), 2, method=method)
            assert paths.dW.shape == (2, n, 0)
            errors[method].append(abs(paths.x[0, -1, 0] - np.exp(-1.0)))
    # halving h divides the error by 2^order; deterministic, so a tight band
    assert np.allclose(np.diff(np.log2(errors["euler"])), -1.0, atol=0.05)
    assert np.allclose(np.diff(np.log2(errors["sri2"])), -2.0, atol=0.1)


@pytest.mark.parametrize("save_at", ["all", "final", [0, 5, 200]])
def test_nonfinite_step_is_exact_whatever_is_stored(save_at):
    """All storage modes report the same first bad step (the windowed check is exact)."""
    model = JumpDiffusion(lambda t, x: x**2, np.zeros((1, 0)), noise="additive")
    x0 = np.array([[0.1], [3.0], [2.0]])
    t = np.linspace(0, 1, 201)
    with np.errstate(over="ignore", invalid="ignore"):
        flagged = simulate(model, x0, t, on_nonfinite="flag", save_at=save_at)
        reference = simulate(model, x0, t, on_nonfinite="flag", save_at="final")
        with pytest.raises(FloatingPointError) as info:
            simulate(model, x0, t, save_at=save_at)
    np.testing.assert_array_equal(flagged.nonfinite_step, reference.nonfinite_step)
    assert flagged.nonfinite_step[0] == -1 and flagged.nonfinite_step[1] < flagged.nonfinite_step[2]
    assert info.value.path == 1 and info.value.step == flagged.nonfinite_step[1]
