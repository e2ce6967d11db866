"""Drawing the increments on a second thread (``simulate(background_draw=...)``).

The thread must change nothing but the time: the same seed gives bit-identical paths and
noise with the thread, without it and under any chunking; a run that fails stops and
joins its thread; a thread that fails surfaces its error instead of hanging.
"""

from __future__ import annotations

import os
import threading

import numpy as np
import pytest

from fepg.sde import BLOCK_PATHS, JumpDiffusion, NonFiniteError, PoissonJumps, simulate

A = np.array([[1.0, 0.5, -0.3], [-0.2, 0.8, 0.4], [0.3, -0.6, 1.2]])
C = np.array([[0.5, 0.1, 0.0], [0.2, 0.4, -0.1], [-0.1, 0.3, 0.6]])
X0 = np.ones(3)


def _drift(t, x):
    return -(x @ A.T)


MODELS = {
    "additive": JumpDiffusion(_drift, C, noise="additive"),
    "general": JumpDiffusion(
        _drift, lambda t, x: C[None] * (1.0 + 0.1 * np.tanh(x))[:, :, None], noise="general"
    ),
    "diagonal": JumpDiffusion(
        _drift,
        lambda t, x: 0.3 * np.cos(x),
        noise="diagonal",
        diffusion_derivative=lambda t, x: -0.3 * np.sin(x),
    ),
}
UNIFORM = np.linspace(0.0, 1.0, 201)
NONUNIFORM = np.sort(np.r_[0.0, np.random.default_rng(3).random(150), 1.0])


def _draw_threads() -> list[threading.Thread]:
    return [th for th in threading.enumerate() if th.name == "fepg-draw"]


def _same(a, b) -> None:
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.dW, b.dW)
    assert a.dW.shape == b.dW.shape and a.dN.shape == b.dN.shape


@pytest.mark.parametrize("kind", sorted(MODELS))
@pytest.mark.parametrize("grid", [UNIFORM, NONUNIFORM], ids=["uniform", "nonuniform"])
@pytest.mark.parametrize("n_paths", [700, 2 * BLOCK_PATHS + 300])
def test_the_thread_gives_the_numbers_of_drawing_first(kind, grid, n_paths):
    model = MODELS[kind]
    first = simulate(model, X0, grid, n_paths, seed=11, background_draw=False)
    threaded = simulate(model, X0, grid, n_paths, seed=11, background_draw=True)
    _same(first, threaded)
    # chunks of whole blocks each run their own thread; a chunk that cuts a block draws first
    for chunk in (BLOCK_PATHS, 2 * BLOCK_PATHS, 1500):
        _same(first, simulate(model, X0, grid, n_paths, seed=11, chunk_size=chunk,
                              background_draw=True))  # fmt: skip


@pytest.mark.parametrize("method", ["milstein", "sri2"])
def test_other_schemes_without_iterated_integrals_agree(method):
    model = MODELS["diagonal"]
    first = simulate(model, X0, UNIFORM, 600, seed=4, method=method, background_draw=False)
    _same(first, simulate(model, X0, UNIFORM, 600, seed=4, method=method, background_draw=True))


def test_policy_accumulators_and_final_states_agree():
    model = JumpDiffusion(lambda t, x, u: -x + u, C, noise="additive")

    def policy(t, x):
        return -0.5 * x

    acc = {"cost": lambda s: (s.x**2).sum(axis=1) * s.dt, "dw": lambda s: s.dW}
    kw = {"policy": policy, "accumulate": acc, "save_at": "final", "record_noise": False}
    runs = [
        simulate(model, X0, UNIFORM, 1500, seed=2, background_draw=flag, **kw)
        for flag in (False, True)
    ]
    np.testing.assert_array_equal(runs[0].x, runs[1].x)
    for name in acc:
        np.testing.assert_array_equal(runs[0].totals[name], runs[1].totals[name])


def test_jumps_draw_first_and_agree():
    jumps = PoissonJumps(rates=[2.0], amplitude=lambda t, x: np.full((x.shape[0], 3, 1), 0.1))
    model = JumpDiffusion(_drift, C, noise="additive", jumps=jumps)
    first = simulate(model, X0, UNIFORM, 500, seed=8, background_draw=False)
    _same(first, simulate(model, X0, UNIFORM, 500, seed=8, background_draw=True))


def test_the_default_uses_the_thread_for_a_large_chunk_only(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    seen = []

    def spy(step):
        if step.k == 1:
            seen.append(bool(_draw_threads()))
        return np.zeros(step.x.shape[0])

    grid = np.linspace(0.0, 1.0, 1001)  # 1000 steps x 3: 2^17 normals from 44 paths on
    simulate(MODELS["additive"], X0, grid, 1000, seed=0, accumulate={"s": spy})
    simulate(MODELS["additive"], X0, grid, 10, seed=0, accumulate={"s": spy})
    simulate(MODELS["additive"], X0, grid, 1000, seed=0, accumulate={"s": spy},
             background_draw=False)  # fmt: skip
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0})
    simulate(MODELS["additive"], X0, grid, 1000, seed=0, accumulate={"s": spy})
    assert seen == [True, False, False, False]


def test_a_run_that_fails_stops_and_joins_its_thread():
    def drift(t, x):
        return np.where(t > 0.3, np.nan, -x)

    model = JumpDiffusion(drift, C, noise="additive")
    with pytest.raises(NonFiniteError):
        simulate(model, X0, np.linspace(0.0, 1.0, 2001), 2000, seed=1, background_draw=True)
    assert not _draw_threads()


class _FailingGenerator(np.random.Generator):
    """Fails on its second fill, as a thread that runs out of memory would."""

    calls = 0

    def standard_normal(self, *args, **kwargs):
        type(self).calls += 1
        if type(self).calls > 1:
            raise MemoryError("no room")
        return super().standard_normal(*args, **kwargs)


def test_a_thread_that_fails_raises_naming_the_paths(monkeypatch):
    monkeypatch.setattr(np.random, "Generator", _FailingGenerator)
    grid = np.linspace(0.0, 1.0, 1001)
    with pytest.raises(RuntimeError, match=r"paths 0\.\.999 failed at step \d+: MemoryError"):
        simulate(MODELS["additive"], X0, grid, 1000, seed=1, background_draw=True)
    assert not _draw_threads()


def test_background_draw_must_be_a_bool():
    with pytest.raises(ValueError, match="background_draw must be True or False"):
        simulate(MODELS["additive"], X0, UNIFORM, 10, seed=0, background_draw="yes")
