"""Bad input raises a clear error, naming the argument, before any simulation."""

import numpy as np
import pytest

from fepg.sde import JumpDiffusion, PoissonJumps, simulate

T = np.linspace(0.0, 1.0, 11)


def calls_counter():
    calls = {"n": 0}

    def drift(t, x):
        calls["n"] += 1
        return -x

    return drift, calls


def ok_model(**kw):
    return JumpDiffusion(lambda t, x: -x, lambda t, x: 0.1 * np.ones(x.shape + (2,)), **kw)


@pytest.mark.parametrize(
    ("drift", "diffusion", "noise", "match"),
    [
        (
            lambda t, x: x[:, :1],
            lambda t, x: np.ones(x.shape + (1,)),
            "general",
            r"drift must return an array of shape \(4, 2\), got shape \(4, 1\)",
        ),
        (
            lambda t, x: -x,
            lambda t, x: np.ones((x.shape[0], 3, 1)),
            "general",
            r"diffusion \(general\) must return an array of shape \(4, 2, 'm'\), "
            r"got shape \(4, 3, 1\)",
        ),
        (
            lambda t, x: -x,
            lambda t, x: np.ones((x.shape[0], 1)),
            "diagonal",
            r"diffusion \(diagonal\) must return an array of shape \(4, 2\), got shape \(4, 1\)",
        ),
        (
            lambda t, x: -x,
            np.ones((3, 2)),
            "additive",
            r"diffusion \(additive\) must return an array of shape \(2, 'm'\), got shape \(3, 2\)",
        ),
        (lambda t, x: "nope", np.ones((2, 2)), "additive", r"drift must return an array"),
    ],
)
def test_wrong_function_shapes(drift, diffusion, noise, match):
    model = JumpDiffusion(drift, diffusion, noise=noise)
    with pytest.raises(ValueError, match=match):
        simulate(model, [1.0, 2.0], T, 4, seed=0)


def test_wrong_jump_amplitude_shape():
    jumps = PoissonJumps([1.0, 2.0], lambda t, x: np.ones(x.shape + (1,)))
    model = JumpDiffusion(lambda t, x: -x, np.eye(2), jumps, noise="additive")
    with pytest.raises(
        ValueError, match=r"jump amplitude must return .* \(4, 2, 2\), got shape \(4, 2, 1\)"
    ):
        simulate(model, [1.0, 2.0], T, 4, seed=0)


@pytest.mark.parametrize(
    ("rates", "match"),
    [
        ([-1.0], "rates must be finite and >= 0"),
        ([np.nan], "rates must be finite"),
        ([np.inf, 1.0], "rates must be finite"),
        ([[1.0]], r"rates must have shape \(q,\)"),
        ([], r"rates must have shape \(q,\)"),
    ],
)
def test_bad_rates(rates, match):
    with pytest.raises(ValueError, match=match):
        PoissonJumps(rates, lambda t, x: x[:, :, None])


def test_marks_and_amplitude_must_agree():
    with pytest.raises(TypeError, match="amplitude must take \\(t, x, marks\\)"):
        PoissonJumps([1.0], lambda t, x: x[:, :, None], marks=lambda r, s: r.random(s))
    with pytest.raises(TypeError, match="no marks sampler"):
        PoissonJumps([1.0], lambda t, x, y: x[:, :, None])


@pytest.mark.parametrize(
    ("t", "match"),
    [
        (np.array([0.0, 0.5, 0.5, 1.0]), r"strictly increasing; t\[1\] = 0.5 >= t\[2\] = 0.5"),
        (np.array([0.0, 1.0, 0.5]), "strictly increasing"),
        (np.array([0.0, np.nan, 1.0]), "t contains NaN or inf"),
        (np.array([0.0]), "at least 2 points"),
        (np.zeros((2, 2)), "1-d grid"),
    ],
)
def test_bad_time_grid(t, match):
    drift, calls = calls_counter()
    model = JumpDiffusion(drift, np.eye(1), noise="additive")
    with pytest.raises(ValueError, match=match):
        simulate(model, [1.0], t, 3)
    assert calls["n"] == 0  # rejected before any evaluation


@pytest.mark.parametrize(
    ("x0", "match"),
    [
        ([np.nan], "x0 contains NaN or inf"),
        ([[np.inf]], "x0 contains NaN or inf"),
        (np.zeros((2, 2, 2)), r"x0 must have shape \(n,\) or \(K, n\)"),
    ],
)
def test_bad_initial_state(x0, match):
    model = JumpDiffusion(lambda t, x: -x, np.eye(1), noise="additive")
    with pytest.raises(ValueError, match=match):
        simulate(model, x0, T, 2)


def test_unknown_method_and_keyword():
    with pytest.raises(ValueError, match=r"unknown method 'rk4'; choose one of \["):
        simulate(ok_model(), [1.0, 2.0], T, 2, method="rk4")
    with pytest.raises(TypeError, match="unexpected keyword argument 'step_size'"):
        simulate(ok_model(), [1.0, 2.0], T, 2, step_size=0.1)
    with pytest.raises(ValueError, match="noise must be one of"):
        JumpDiffusion(lambda t, x: x, np.eye(1), noise="scalar")


def test_replayed_noise_must_match_the_model_and_grid():
    paths = simulate(ok_model(), [1.0, 2.0], T, 3, seed=0)
    one_noise = JumpDiffusion(lambda t, x: -x, lambda t, x: np.ones(x.shape + (1,)))
    with pytest.raises(
        ValueError, match=r"noise.dW must have shape \(3, 10, 1\) \(K, N, m\), got \(3, 10, 2\)"
    ):
        simulate(one_noise, [1.0, 2.0], T, noise=paths.noise)
    with pytest.raises(ValueError, match="different time grid"):
        simulate(ok_model(), [1.0, 2.0], np.linspace(0, 2, 11), noise=paths.noise)
    with pytest.raises(ValueError, match="noise holds 3 paths but n_paths is 5"):
        simulate(ok_model(), [1.0, 2.0], T, 5, noise=paths.noise)
    jumps = PoissonJumps([1.0], lambda t, x: np.ones(x.shape + (1,)))
    with_jumps = JumpDiffusion(lambda t, x: -x, lambda t, x: np.ones(x.shape + (2,)), jumps)
    with pytest.raises(ValueError, match=r"noise.dN must have shape \(3, 10, 1\)"):
        simulate(with_jumps, [1.0, 2.0], T, noise=paths.noise)


def test_policy_and_control_mismatches():
    controlled = JumpDiffusion(lambda t, x, u: -x + u, np.eye(1), noise="additive")
    with pytest.raises(TypeError, match="drift takes \\(t, x, u\\) but no policy was given"):
        simulate(controlled, [1.0], T, 2)
    with pytest.raises(TypeError, match="a policy was given but drift takes only \\(t, x\\)"):
        simulate(ok_model(), [1.0, 2.0], T, 2, policy=lambda t, x: x)
    with pytest.raises(
        ValueError, match=r"policy must return an array of shape \(2, p\), got shape \(2,\)"
    ):
        simulate(controlled, [1.0], T, 2, policy=lambda t, x: x[:, 0])


@pytest.mark.parametrize(
    ("kw", "exc", "match"),
    [
        ({"n_paths": 0}, ValueError, "n_paths must be an int >= 1, got 0"),
        ({"n_paths": 2.5}, ValueError, "n_paths must be an int >= 1, got 2.5"),
        ({"chunk_size": 0}, ValueError, "chunk_size must be an int >= 1"),
        ({"save_at": "middle"}, ValueError, "save_at must be 'all', 'final'"),
        ({"save_at": [3, 2]}, ValueError, "save_at indices must increase strictly"),
        ({"save_at": [0, 11]}, ValueError, r"within \[0, 10\]"),
        ({"on_nonfinite": "warn"}, ValueError, "on_nonfinite must be 'raise' or 'flag'"),
        ({"seed": "abc"}, TypeError, "seed must be None, an int"),
        ({"seed": -1}, ValueError, "seed must be an int >= 0, got -1"),
        ({"accumulate": {"c": 3}}, TypeError, r"accumulate\['c'\] must be callable"),
    ],
)
def test_bad_options(kw, exc, match):
    args = {"n_paths": 2} | kw
    with pytest.raises(exc, match=match):
        simulate(ok_model(), [1.0, 2.0], T, **args)


def test_accumulator_shape_is_checked():
    with pytest.raises(
        ValueError, match=r"accumulate\['c'\] must return an array with leading dimension K=2"
    ):
        simulate(ok_model(), [1.0, 2.0], T, 2, seed=0, accumulate={"c": lambda s: 1.0})


def test_marks_sampler_shape_is_checked():
    jumps = PoissonJumps(
        [50.0], lambda t, x, y: np.ones(x.shape + (1,)), marks=lambda rng, s: np.ones(3)
    )
    model = JumpDiffusion(lambda t, x: -x, np.eye(1), jumps, noise="additive")
    with pytest.raises(ValueError, match="marks sampler must return shape"):
        simulate(model, [1.0], T, 5, seed=0)


def test_model_constructor_checks():
    with pytest.raises(TypeError, match="drift must be callable"):
        JumpDiffusion(3.0, np.eye(1), noise="additive")
    with pytest.raises(TypeError, match="diffusion must be callable for noise='general'"):
        JumpDiffusion(lambda t, x: x, np.eye(1))
    with pytest.raises(ValueError, match="additive diffusion matrix contains NaN"):
        JumpDiffusion(lambda t, x: x, np.array([[np.nan]]), noise="additive")
    with pytest.raises(TypeError, match=r"drift must take \(t, x\) or \(t, x, u\)"):
        JumpDiffusion(lambda x: x, np.eye(1), noise="additive")
    with pytest.raises(ValueError, match="diffusion_derivative is only used with noise='diagonal'"):
        JumpDiffusion(
            lambda t, x: x, np.eye(1), noise="additive", diffusion_derivative=lambda t, x: x
        )
    with pytest.raises(TypeError, match="jumps must be a PoissonJumps"):
        JumpDiffusion(lambda t, x: x, np.eye(1), jumps=[1.0], noise="additive")
