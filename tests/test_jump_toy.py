"""The quadruped front-leg jump toy and the PGSD paper's H = 1 sign rule (§IV-C).

Measured with the default :class:`JumpToy`, θ₀ = 0 (no weight shift), α = 0.002,
training on 100 states (one trial each), success rate on 2000 fresh states:
θ₀ 0.23 (the rest fall short); learned 0.89–0.97 over 5 training seeds after
28–37 failures (0.93 on the seed asserted). With α = 0.001: 0.74–0.89 after 100
trials, 0.89–0.95 after 200. The least-squares linear fit of the success-band
centres reaches ≈ 0.94, the ceiling of the linear policy under the noise.
"""

from __future__ import annotations

import numpy as np
import pytest

from fepg.systems import JUMP_FLIPPED, JUMP_SHORT, JUMP_SUCCESS, JumpToy
from fepg.tasks import JumpTask, jump_success_rate, jump_task
from fepg.train import JumpSignRule, LearningResult, run_online


def train_jump(task, theta0, *, step_size, seed=None, states=None):
    """One trial per training state (``states`` or the task's): n_steps = their number."""
    n_steps = len(task.train_states if states is None else states)
    return run_online(
        JumpSignRule(step_size=step_size, states=states), task, theta0, n_steps=n_steps, seed=seed
    )


@pytest.fixture(scope="module")
def toy():
    return JumpToy()


def test_learns_to_jump_from_unseen_states(toy):
    task = jump_task(n_train=100, n_test=2000, seed=0, toy=toy)
    train, test = task.train_states, task.test_states
    np.testing.assert_array_equal(train, toy.sample_states(100, seed=0))
    np.testing.assert_array_equal(test, toy.sample_states(2000, seed=999))
    assert not np.isin(test, train).any()
    theta0 = task.theta0
    np.testing.assert_array_equal(theta0, np.zeros(toy.n_features))
    base = jump_success_rate(toy, theta0, test, seed=2)
    rec = train_jump(task, theta0, step_size=0.002, seed=100)
    assert rec.stopped == "budget" and rec.steps == 100 and rec.n_updates == 100
    learned = jump_success_rate(toy, rec.theta, test, seed=2)
    assert task.success_rate(rec.theta, seed=2) == learned
    assert isinstance(rec, LearningResult)
    outcomes = rec.history["outcome"]
    assert rec.thetas.shape == (101, 5) and outcomes.shape == (100,)
    assert base < 0.35
    assert learned > 0.6 and learned > base + 0.3
    assert int(rec.costs.sum()) < 60  # failures
    np.testing.assert_array_equal(rec.costs, outcomes != JUMP_SUCCESS)
    # only failures moved θ
    moved = np.any(np.diff(rec.thetas, axis=0) != 0, axis=1)
    np.testing.assert_array_equal(moved, outcomes != JUMP_SUCCESS)
    # the commanded u is θᵀφ(s) before each trial
    np.testing.assert_allclose(
        rec.controls, np.einsum("nd,nd->n", rec.thetas[:-1], toy.features(train)), rtol=1e-12
    )


def test_reproducible(toy):
    task = jump_task(n_train=30, n_test=1, seed=5, toy=toy)
    np.testing.assert_array_equal(task.train_states, toy.sample_states(30, seed=5))
    a = train_jump(task, np.zeros(5), step_size=0.002, seed=1)
    b = train_jump(task, np.zeros(5), step_size=0.002, seed=1)
    np.testing.assert_array_equal(a.thetas, b.thetas)
    # states= overrides the task's training states
    other = JumpTask(toy, np.zeros((1, 4)), np.zeros((1, 4)))
    c = train_jump(other, np.zeros(5), states=task.train_states, step_size=0.002, seed=1)
    np.testing.assert_array_equal(c.thetas, a.thetas)
    np.testing.assert_array_equal(toy.sample_states(4, seed=3), toy.sample_states(4, seed=3))


def test_sign_structure(toy):
    # The peak pitch falls with u everywhere (S = −1); along increasing u the outcomes are
    # flipped, then success (inside the band), then short.
    s = toy.sample_states(50, seed=7)
    us = np.linspace(-0.2, 0.2, 401)
    pitch = np.array([toy.peak_pitch(s, u) for u in us])
    assert np.all(pitch[:-1] >= pitch[1:])  # inf (CoM behind the feet) first
    noiseless = JumpToy(u_noise=0.0)
    out = np.array([noiseless.outcome(s, u) for u in us])
    assert np.all(np.diff(out, axis=0) <= 0)  # +1 → 0 → −1, never back
    assert out[0].tolist() == [JUMP_FLIPPED] * 50 and out[-1].tolist() == [JUMP_SHORT] * 50
    band = noiseless.success_band(s)
    mid = band.mean(axis=1)
    assert np.all(band[:, 1] > band[:, 0])
    np.testing.assert_array_equal(noiseless.outcome(s, mid), JUMP_SUCCESS)
    np.testing.assert_array_equal(noiseless.outcome(s, band[:, 1] + 1e-4), JUMP_SHORT)
    np.testing.assert_array_equal(noiseless.outcome(s, band[:, 0] - 1e-4), JUMP_FLIPPED)


def test_sign_update_is_the_paper_rule(toy):
    theta, phi = np.array([0.1, 0.0, -0.2, 0.0, 0.3]), toy.features(toy.sample_states(1, seed=0)[0])
    np.testing.assert_allclose(JumpSignRule.update(theta, phi, JUMP_SHORT, 0.5), theta - 0.5 * phi)
    np.testing.assert_array_equal(JumpSignRule.update(theta, phi, JUMP_SUCCESS, 0.5), theta)
    np.testing.assert_allclose(
        JumpSignRule.update(theta, phi, JUMP_FLIPPED, 0.5), theta + 0.5 * phi
    )
    # a "fell short" step lowers u on that state (shifts further back → more pitch)
    assert JumpSignRule.update(theta, phi, JUMP_SHORT, 0.5) @ phi < theta @ phi


def test_features(toy):
    s = toy.sample_states(20, seed=1)
    phi = toy.features(s)
    assert phi.shape == (20, 5) and toy.features(s[0]).shape == (5,)
    np.testing.assert_array_equal(phi[:, 0], 1.0)
    assert np.all(np.abs(phi[:, 1:]) <= 1.0)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda t: t.features(np.zeros(3)), "shape"),
        (lambda t: t.features(np.full(4, np.nan)), "NaN"),
        (lambda t: t.peak_pitch(np.zeros((2, 4)), np.array([0.0, np.inf])), "u contains"),
        (lambda t: t.sample_states(0), "n must"),
        (lambda t: train_jump(zero_task(t), np.zeros(4), step_size=0.1), "theta"),
        (lambda t: train_jump(zero_task(t), np.zeros(5), step_size=-1.0), "step_size"),
        (
            lambda t: train_jump(zero_task(t), np.zeros(5), states=np.zeros(3), step_size=0.1),
            r"s must have shape \(4,\) or \(N, 4\)",
        ),
        (lambda t: jump_success_rate(t, np.full(5, np.nan), np.zeros((3, 4))), "NaN"),
        (lambda t: JumpSignRule.update(np.zeros(5), np.zeros(4), 1, 0.1), "same shape"),
        (lambda t: JumpSignRule.update(np.zeros(5), np.zeros(5), 2, 0.1), "outcome"),
        (lambda t: JumpToy(reach=-1.0), "reach"),
        (lambda t: JumpToy(u_noise=-0.1), "u_noise"),
        (lambda t: JumpToy(com_range=(0.1, 0.0)), "com_range"),
        (lambda t: JumpToy(height_range=(0.1, 0.5)), "reach"),
    ],
)
def test_bad_input(toy, call, match):
    with pytest.raises(ValueError, match=match):
        call(toy)


def zero_task(toy):
    """Three training (and test) states, all zero."""
    return JumpTask(toy, np.zeros((3, 4)), np.zeros((3, 4)))


def test_jump_sign_rule_needs_a_jump_task(toy):
    with pytest.raises(TypeError, match="task must be a JumpTask"):
        run_online(JumpSignRule(step_size=0.1), toy, np.zeros(5), n_steps=1)


def test_more_trials_than_training_states_are_refused(toy):
    with pytest.raises(ValueError, match=r"n_steps: the jump has 3 training states, .* = 4"):
        run_online(JumpSignRule(step_size=0.1), zero_task(toy), np.zeros(5), n_steps=4)
