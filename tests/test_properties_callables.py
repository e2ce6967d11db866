"""Property tests: whatever a user's callable returns, a wrong shape or NaN is our error, by name.

Hypothesis draws the shape of what a drift, a diffusion, a policy (of
:func:`fepg.sde.simulate` and of :func:`fepg.systems.closed_loop_rollout`) or a
:class:`fepg.tasks.PrimitiveTask`'s ``state_cost`` returns, and the step from which it
returns it (the first call or later), or the step, path and kind (NaN, ±inf) of a
non-finite value. Every case must raise ``ValueError`` or ``FloatingPointError``
(:class:`fepg.sde.NonFiniteError`) whose message names the callable: never a numpy
broadcast error, an IndexError, or a silent result.
"""

import re

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from fepg.primitives import PointAttractor
from fepg.sde import JumpDiffusion, simulate
from fepg.systems import closed_loop_rollout
from fepg.tasks import PrimitiveTask

K, N = 3, 2  # paths and states of the SDE cases
T = np.linspace(0.0, 1.0, 6)  # 5 steps
FAST = settings(max_examples=40, deadline=None)

shapes = st.lists(st.integers(0, 4), max_size=3).map(tuple)
steps = st.integers(0, T.size - 2)
rows = st.integers(0, K - 1)
non_finite = st.sampled_from([np.nan, np.inf, -np.inf])
not_arrays = st.sampled_from([None, "u", [1.0, [2.0]]])
NUMPY_WORDS = ("broadcast", "operands could not", "matmul", "index", "setting an array element")


def assert_named(info, name):
    """The error is ours, names the callable and is not a numpy message passed through."""
    assert isinstance(info.value, (ValueError, FloatingPointError))
    message = str(info.value)
    assert re.search(name, message), message
    assert not any(word in message for word in NUMPY_WORDS), message


def output(shape_or_value):
    return np.ones(shape_or_value) if isinstance(shape_or_value, tuple) else shape_or_value


def run(model, **kw):
    with np.errstate(all="ignore"):
        return simulate(model, np.ones(N), T, K, seed=0, **kw)


# -- simulate: drift, diffusion, policy ---------------------------------------------------------
@FAST
@given(value=st.one_of(shapes, not_arrays), start=steps)
def test_a_drift_of_the_wrong_shape_is_named(value, start):
    assume(value != (K, N))

    def drift(t, x):
        return output(value) if t >= T[start] else -x

    with pytest.raises((ValueError, FloatingPointError)) as info:
        run(JumpDiffusion(drift, 0.1 * np.eye(N), noise="additive"))
    assert_named(info, r"\bdrift\b")


@FAST
@given(step=steps, row=rows, bad=non_finite)
def test_a_non_finite_drift_is_named(step, row, bad):
    def drift(t, x):
        f = -x.copy()
        if t == T[step]:
            f[row] = bad
        return f

    with pytest.raises((ValueError, FloatingPointError)) as info:
        run(JumpDiffusion(drift, 0.1 * np.eye(N), noise="additive"))
    assert_named(info, r"\bdrift\b")


@FAST
@given(value=st.one_of(shapes, not_arrays), start=steps)
def test_a_diffusion_of_the_wrong_shape_is_named(value, start):
    # (K, n, m) is right for any m on the first call, and for the first call's m = 1 later
    right = isinstance(value, tuple) and len(value) == 3 and value[:2] == (K, N)
    assume(not (right and (start == 0 or value[2] == 1)))

    def diffusion(t, x):
        return output(value) if t >= T[start] else np.full((K, N, 1), 0.1)

    with pytest.raises((ValueError, FloatingPointError)) as info:
        run(JumpDiffusion(lambda t, x: -x, diffusion))
    assert_named(info, r"\bdiffusion\b")


@FAST
@given(step=steps, row=rows, bad=non_finite)
def test_a_non_finite_diffusion_is_named(step, row, bad):
    def diffusion(t, x):
        c = np.full((x.shape[0], N, 1), 0.1)
        if t == T[step]:
            c[row] = bad
        return c

    with pytest.raises((ValueError, FloatingPointError)) as info:
        run(JumpDiffusion(lambda t, x: -x, diffusion))
    assert_named(info, r"\bdiffusion\b")


def controlled():
    return JumpDiffusion(
        lambda t, x, u: -x + u.sum(axis=1, keepdims=True), 0.1 * np.eye(N), noise="additive"
    )


@FAST
@given(value=st.one_of(shapes, not_arrays), start=steps)
def test_a_policy_of_the_wrong_shape_is_named(value, start):
    # (K, p) is right for any p on the first call, and for the first call's p = 1 later
    right = isinstance(value, tuple) and len(value) == 2 and value[0] == K
    assume(not (right and (start == 0 or value[1] == 1)))

    def policy(t, x):
        return output(value) if t >= T[start] else np.zeros((K, 1))

    with pytest.raises((ValueError, FloatingPointError)) as info:
        run(controlled(), policy=policy)
    assert_named(info, r"\bpolicy\b")


@FAST
@given(step=steps, row=rows, bad=non_finite)
def test_a_non_finite_policy_is_named(step, row, bad):
    def policy(t, x):
        u = np.zeros((x.shape[0], 1))
        if t == T[step]:
            u[row] = bad
        return u

    with pytest.raises((ValueError, FloatingPointError)) as info:
        run(controlled(), policy=policy)
    assert_named(info, r"\bpolicy\b")


# -- closed_loop_rollout ------------------------------------------------------------------------
class Line:
    """A small linear system with the DiscreteSystem interface: s' = s + dt (A s + B u) + √dt ξ."""

    dt, n_states, n_controls, n_noise = 0.1, 2, 1, 1
    a = np.array([[0.0, 1.0], [-1.0, -0.5]])
    b = np.array([0.0, 1.0])

    def step(self, t, s, u, xi=None):
        s, u = np.atleast_2d(s), np.atleast_2d(u)
        xi = np.zeros((s.shape[0], 1)) if xi is None else np.atleast_2d(xi)
        out = s + self.dt * (s @ self.a.T + u * self.b) + np.sqrt(self.dt) * xi * [0.0, 0.1]
        return out


@FAST
@given(value=st.one_of(shapes, not_arrays), start=st.integers(0, 4), batch=st.booleans())
def test_a_rollout_policy_of_the_wrong_shape_is_named(value, start, batch):
    want = (K, 1) if batch else (1,)
    assume(value != want)

    def policy(t, s):
        return output(value) if t >= start * Line.dt - 1e-12 else np.zeros(want)

    s0 = np.zeros((K, 2)) if batch else np.zeros(2)
    with pytest.raises((ValueError, FloatingPointError)) as info:
        closed_loop_rollout(Line(), policy, s0, 5, seed=0)
    assert_named(info, r"\bpolicy\b")


@FAST
@given(step=st.integers(0, 4), row=rows, bad=non_finite, exploration=st.sampled_from([0.0, 0.3]))
def test_a_non_finite_rollout_policy_is_named(step, row, bad, exploration):
    def policy(t, s):
        u = np.zeros((s.shape[0], 1))
        if abs(t - step * Line.dt) < 1e-12:
            u[row] = bad
        return u

    with pytest.raises((ValueError, FloatingPointError)) as info:
        closed_loop_rollout(Line(), policy, np.zeros((K, 2)), 5, seed=0, exploration=exploration)
    assert_named(info, r"\bpolicy\b")


# -- a PrimitiveTask's state_cost ---------------------------------------------------------------
def task_with(state_cost):
    primitive = PointAttractor(3, exploration=1.0)
    return PrimitiveTask(primitive, np.linspace(0.0, 1.0, 11), state_cost, n_rollouts=2)


@FAST
@given(value=st.one_of(shapes, not_arrays), noiseless=st.booleans())
def test_a_state_cost_of_the_wrong_shape_is_named(value, noiseless):
    k = 1 if noiseless else 2
    assume(value != (k,))
    task = task_with(lambda paths: output(value))
    with pytest.raises(ValueError) as info:
        task.noiseless_cost(np.zeros(3)) if noiseless else task.rollouts(np.zeros(3), 0)
    assert_named(info, r"\bstate_cost\b")


@FAST
@given(row=st.integers(0, 1), bad=non_finite, noiseless=st.booleans())
def test_a_non_finite_state_cost_is_named(row, bad, noiseless):
    def state_cost(paths):
        cost = np.ones(paths.n_paths)
        cost[min(row, paths.n_paths - 1)] = bad
        return cost

    task = task_with(state_cost)
    with pytest.raises(ValueError) as info:
        task.noiseless_cost(np.zeros(3)) if noiseless else task.rollouts(np.zeros(3), 0)
    assert_named(info, r"\bstate_cost\b")
