"""Property-based checks (hypothesis): invariances that must hold for any input."""

import inspect

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import fepg.sde as sde
from fepg.sde import JumpDiffusion, PoissonJumps, simulate

MODEL = JumpDiffusion(
    lambda t, x: -x + np.sin(t),
    lambda t, x: 0.3 * np.cos(x),
    PoissonJumps(
        [2.0],
        lambda t, x, y: y[:, None, :] * np.ones(x.shape + (1,)),
        marks=lambda rng, s: rng.normal(0, 0.3, s),
    ),
    noise="diagonal",
)


@settings(max_examples=25, deadline=None)
@given(
    n_paths=st.integers(1, 2100),
    chunk=st.integers(64, 2100),
    seed=st.integers(0, 2**32 - 1),
    method=st.sampled_from(["euler", "jump_adapted_euler"]),
)
def test_any_chunking_gives_the_same_paths(n_paths, chunk, seed, method):
    t = np.linspace(0, 1, 9)
    whole = simulate(MODEL, [0.5], t, n_paths, seed=seed, method=method, save_at="final")
    split = simulate(
        MODEL, [0.5], t, n_paths, seed=seed, method=method, save_at="final", chunk_size=chunk
    )
    np.testing.assert_array_equal(whole.x, split.x)


def test_chunks_of_one_path():
    t = np.linspace(0, 1, 9)
    whole = simulate(MODEL, [0.5], t, 5, seed=3, method="jump_adapted_euler")
    split = simulate(MODEL, [0.5], t, 5, seed=3, method="jump_adapted_euler", chunk_size=1)
    np.testing.assert_array_equal(whole.x, split.x)
    np.testing.assert_array_equal(whole.noise.events.mark, split.noise.events.mark)


@settings(max_examples=25, deadline=None)
@given(factor=st.sampled_from([1, 2, 4, 8, 16]), seed=st.integers(0, 2**32 - 1))
def test_coarsening_composes(factor, seed):
    t = np.linspace(0, 1, 33)
    noise = simulate(MODEL, [0.5], t, 20, seed=seed).noise
    a = noise.coarsen(2 * factor) if 32 % (2 * factor) == 0 else None
    if a is None:
        return
    b = noise.coarsen(2).coarsen(factor)
    np.testing.assert_allclose(a.dW, b.dW, atol=1e-13)
    np.testing.assert_array_equal(a.dN, b.dN)
    np.testing.assert_allclose(a.events.w_offset, b.events.w_offset, atol=1e-13)
    np.testing.assert_array_equal(a.events.step, b.events.step)


@settings(max_examples=20, deadline=None)
@given(rows=st.lists(st.integers(0, 29), min_size=1, max_size=30, unique=True))
def test_replaying_a_selection_gives_those_paths(rows):
    t = np.linspace(0, 1, 11)
    paths = simulate(MODEL, [0.5], t, 30, seed=1, method="jump_adapted_euler")
    idx = np.array(rows)
    sub = simulate(MODEL, [0.5], t, noise=paths.noise.select(idx), method="jump_adapted_euler")
    np.testing.assert_array_equal(sub.x, paths.x[idx])


def test_public_functions_document_every_parameter():
    """numpydoc: each parameter of a public callable appears in its docstring."""
    for name in sde.__all__:
        obj = getattr(sde, name)
        if not callable(obj) or isinstance(obj, dict):
            continue
        target = obj.__init__ if inspect.isclass(obj) else obj
        doc = (obj.__doc__ or "") + (target.__doc__ or "")
        try:
            params = inspect.signature(target).parameters
        except (TypeError, ValueError):
            continue
        for p in params:
            if p in ("self", "cls", "args", "kwargs") or (inspect.isclass(obj) and _is_data(obj)):
                continue
            assert f"{p} :" in doc or f"{p}," in doc, f"{name}: parameter {p!r} undocumented"


def _is_data(cls) -> bool:
    """Dataclasses document their fields as Attributes."""
    return hasattr(cls, "__dataclass_fields__")
