"""Noise drawing: Poisson statistics, the Brownian bridge at jump times, coarsening."""

import numpy as np
import pytest
from scipy import stats

from fepg.sde import JumpDiffusion, PoissonJumps, simulate


def jump_model(rates, marks=None):
    if marks is None:
        amp = lambda t, x: np.ones(x.shape + (len(rates),))  # noqa: E731
    else:
        amp = lambda t, x, y: np.ones(x.shape + (len(rates),))  # noqa: E731
    return JumpDiffusion(
        lambda t, x: 0 * x,
        np.array([[1.0, 0.5]]),
        PoissonJumps(rates, amp, marks),
        noise="additive",
    )


def test_poisson_counts_have_the_right_rates():
    rates = np.array([0.5, 4.0])
    t = np.linspace(0, 2.0, 41)
    k = 20000
    paths = simulate(jump_model(rates), [0.0], t, k, seed=0)
    totals = paths.dN.sum(axis=1)  # (K, q) ~ Poisson(rate T)
    mean = totals.mean(axis=0)
    se = np.sqrt(rates * 2.0 / k)  # Poisson: variance = mean
    assert np.all(np.abs(mean - rates * 2.0) < 4 * se)
    # independent counters: correlation within 4/sqrt(K)
    r = np.corrcoef(totals.T)[0, 1]
    assert abs(r) < 4 / np.sqrt(k)


def test_event_times_are_uniform_within_steps_and_marks_recorded():
    t = np.linspace(0, 1.0, 11)
    paths = simulate(
        jump_model([3.0], marks=lambda rng, s: rng.exponential(2.0, s)), [0.0], t, 5000, seed=1
    )
    ev = paths.noise.events
    frac = (ev.time - t[ev.step]) / np.diff(t)[ev.step]
    # Kolmogorov–Smirnov at the 0.1% level: fails by chance once in 1000 seeds
    assert stats.kstest(frac, "uniform").pvalue > 1e-3
    assert stats.kstest(ev.mark, "expon", args=(0, 2.0)).pvalue > 1e-3
    # events are sorted by (path, step, time)
    key = np.lexsort((ev.time, ev.step, ev.path))
    np.testing.assert_array_equal(key, np.arange(len(ev)))


def test_brownian_bridge_at_event_times():
    """W(tau) - W(t_k) given the step increment: mean f dW, variance f (1 - f) h."""
    t = np.linspace(0, 1.0, 3)
    paths = simulate(jump_model([40.0]), [0.0], t, 4000, seed=2)
    ev = paths.noise.events
    # events of one step are dependent; keep the last of each (path, step): independent
    last = np.append((ev.path[1:] != ev.path[:-1]) | (ev.step[1:] != ev.step[:-1]), True)
    ev = ev.take(np.flatnonzero(last))
    h = np.diff(t)[ev.step]
    f = (ev.time - t[ev.step]) / h
    dw = paths.dW[ev.path, ev.step]  # (E, m)
    resid = (ev.w_offset - f[:, None] * dw) / np.sqrt(f * (1 - f) * h)[:, None]
    n = resid.shape[0]  # 8000 (path, step) groups: mean s.e. 1/sqrt(n), variance s.e. sqrt(2/n)
    assert np.all(np.abs(resid.mean(axis=0)) < 4 / np.sqrt(n))
    assert np.all(np.abs(resid.var(axis=0) - 1) < 4 * np.sqrt(2 / n))
    # residual is independent of the increment itself
    for j in range(2):
        assert abs(np.corrcoef(resid[:, j], dw[:, j])[0, 1]) < 4 / np.sqrt(n)


def test_bridge_increments_between_events_in_one_step():
    """Several events in a step: consecutive bridge increments are independent."""
    t = np.array([0.0, 1.0])
    paths = simulate(jump_model([5.0]), [0.0], t, 20000, seed=3)
    ev = paths.noise.events
    same = (ev.path[1:] == ev.path[:-1]) & (ev.step[1:] == ev.step[:-1])
    i = np.flatnonzero(same)
    # increments W(tau_{r+1}) - W(tau_r) over (tau_r, tau_{r+1}) are N(0, gap), unconditionally
    gap = ev.time[i + 1] - ev.time[i]
    z = (ev.w_offset[i + 1, 0] - ev.w_offset[i, 0]) / np.sqrt(gap)
    assert stats.kstest(z, "norm").pvalue > 1e-3


def test_coarsen_keeps_the_brownian_path():
    t = np.linspace(0, 1, 65)
    paths = simulate(jump_model([6.0]), [0.0], t, 200, seed=4)
    fine = paths.noise
    coarse = fine.coarsen(8)
    assert coarse.dW.shape == (200, 8, 2)
    np.testing.assert_allclose(coarse.dW.sum(axis=1), fine.dW.sum(axis=1), atol=1e-13)
    w_fine = np.concatenate([np.zeros((200, 1, 2)), np.cumsum(fine.dW, axis=1)], axis=1)
    w_coarse = np.concatenate([np.zeros((200, 1, 2)), np.cumsum(coarse.dW, axis=1)], axis=1)
    np.testing.assert_allclose(w_coarse, w_fine[:, ::8], atol=1e-13)
    ev_f, ev_c = fine.events, coarse.events
    # the Brownian value at each event is the same on both grids
    wf = w_fine[ev_f.path, ev_f.step] + ev_f.w_offset
    wc = w_coarse[ev_c.path, ev_c.step] + ev_c.w_offset
    np.testing.assert_allclose(wc, wf, atol=1e-13)
    assert np.all((ev_c.time >= coarse.t[ev_c.step]) & (ev_c.time < coarse.t[ev_c.step + 1]))
    with pytest.raises(ValueError, match="factor must be a positive divisor of N=64"):
        fine.coarsen(3)


def test_noise_select_renumbers_paths():
    t = np.linspace(0, 1, 11)
    paths = simulate(jump_model([2.0]), [0.0], t, 50, seed=5)
    sub = paths.noise.select(np.array([40, 3, 17]))
    np.testing.assert_array_equal(sub.dW, paths.dW[[40, 3, 17]])
    for new, old in enumerate([40, 3, 17]):
        a = sub.events.time[sub.events.path == new]
        b = paths.noise.events.time[paths.noise.events.path == old]
        np.testing.assert_array_equal(a, b)
