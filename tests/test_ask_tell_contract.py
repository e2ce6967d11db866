"""The ask/tell contract: what a method cannot mean is refused, and nothing refused moves it.

- Settings that cannot work are refused at construction (a string as a number, a CEM
  whose elites cannot have a covariance).
- Finite costs give finite updates, however large (the weights are scale-free; PGPE's
  estimate is linear in the costs).
- A NaN from a task's monitoring method is refused naming the method.
- Any interleaving of ask, tell (of the pending request, of an old one, of a foreign one,
  a second time) and state is either a valid run or refused with a RuntimeError, and the
  method's state after it is that of the valid calls alone (hypothesis).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fepg.gradients import PGPE, FreeEnergy
from fepg.tasks import NoisyRollouts, ParameterRollouts, StepCosts, linear_quadratic_task
from fepg.train import (
    CEM,
    CMAES,
    PI2,
    PIBB,
    EpisodicREPS,
    FixedStep,
    GradientDescent,
    ParameterGradient,
    PoWER,
    optimize,
)

Z = np.zeros(3)


def parameter_methods():
    return {
        "pibb": lambda: PIBB(Z, 1.0, n_rollouts=6, seed=1),
        "cem": lambda: CEM(Z, 1.0, n_rollouts=6, elite_fraction=0.5, seed=1),
        "reps": lambda: EpisodicREPS(Z, 1.0, n_rollouts=6, seed=1),
        "power": lambda: PoWER(Z, 1.0, n_rollouts=6, seed=1),
        "pgpe": lambda: ParameterGradient(PGPE(), Z, 1.0, step_size=0.1, n_rollouts=6, seed=1),
        "cmaes": lambda: CMAES(Z, 1.0, n_rollouts=6, seed=1),
    }


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: PIBB(Z, "1"), "exploration must be an array of numbers"),
        (lambda: PIBB(Z, True), "exploration must be an array of numbers"),
        (lambda: CEM(Z, [1.0, "2", 3.0]), "exploration must be an array of numbers"),
        (lambda: CEM(Z, 1.0, n_rollouts=2, elite_fraction=0.2), "keeps 1 elite"),
        (lambda: PI2(Z, "0.5", 10), "exploration must be an array of numbers"),
    ],
)
def test_settings_that_cannot_work_are_refused(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_cem_with_one_elite_is_accepted_where_its_covariance_cannot_collapse():
    CEM(Z, 1.0, n_rollouts=2, elite_fraction=0.2, extra_std=0.1)
    CEM(Z, 1.0, n_rollouts=2, elite_fraction=0.2, smoothing=0.5)


HUGE = np.array([1e308, -1e308, 0.0, 1e300, -5e307, 2.0])


@pytest.mark.filterwarnings("error")  # an overflow inside would be a RuntimeWarning
@pytest.mark.parametrize("name", list(parameter_methods()))
def test_finite_costs_however_large_give_a_finite_update(name):
    method = parameter_methods()[name]()
    request = method.ask()
    info = method.tell(request, HUGE)
    assert np.all(np.isfinite(method.mean)), name
    assert all(np.isfinite(v) or np.isinf(v) for v in info.values())  # numbers, never NaN


@pytest.mark.filterwarnings("error")
def test_pi2_with_step_costs_whose_sums_overflow_stays_finite():
    pi2 = PI2(Z, 1.0, 4, n_rollouts=3, seed=0)
    request = pi2.ask()
    costs = np.full((3, 4), 1e308) * np.array([[1.0], [-1.0], [0.5]])
    pi2.tell(request, StepCosts(costs))
    assert np.all(np.isfinite(pi2.mean))


def test_a_gradient_method_refuses_a_batch_of_another_size():
    lq = linear_quadratic_task()
    method = GradientDescent(FreeEnergy(rho=0.1), [-0.5], n_rollouts=4, step=FixedStep(0.01))
    request = method.ask()
    assert isinstance(request, NoisyRollouts)
    batch = lq.rollouts(request.theta, 0, n_rollouts=3)
    with pytest.raises(ValueError, match=r"the request asked for 4 rollouts"):
        method.tell(request, batch)
    assert method.ask() is request  # still pending, nothing moved


class NaNCost:
    """The LQ task with a noiseless cost that is NaN."""

    requests = (ParameterRollouts,)

    def __init__(self):
        self.lq = linear_quadratic_task()

    def costs(self, thetas, seed=None):
        return self.lq.costs(thetas, seed)

    def noiseless_cost(self, theta):
        return float("nan")


def test_a_nan_from_the_tasks_monitoring_is_refused_naming_the_method():
    with pytest.raises(ValueError, match=r"NaNCost\.noiseless_cost returned NaN"):
        optimize(PIBB([0.0], 1.0, n_rollouts=4, seed=0), NaNCost(), max_rollouts=8, seed=0)


def states_equal(a: dict, b: dict) -> bool:
    if set(a) != set(b):
        return False
    for key in a:
        x, y = a[key], b[key]
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            if not np.array_equal(np.asarray(x), np.asarray(y)):
                return False
        elif x != y:
            return False
    return True


OPS = st.lists(st.sampled_from(["ask", "tell", "tell_old", "tell_foreign", "state"]),
               max_size=12)  # fmt: skip


@settings(max_examples=40, deadline=None)
@given(name=st.sampled_from(list(parameter_methods())), ops=OPS)
def test_any_interleaving_is_a_valid_run_or_refused_without_a_change(name, ops):
    make = parameter_methods()[name]
    method, reference = make(), make()
    rng = np.random.default_rng(0)
    old, pending = None, None
    for op in ops:
        if op == "ask":
            request = method.ask()
            assert pending is None or request is pending  # asking again draws nothing
            pending = request
            reference.ask()
        elif op == "state":
            method.state()
        else:
            costs = rng.standard_normal(6)
            request = {"tell": pending, "tell_old": old,
                       "tell_foreign": ParameterRollouts(np.zeros((6, 3)))}[op]  # fmt: skip
            valid = op == "tell" and pending is not None
            before = method.state()
            if valid:
                method.tell(request, costs)
                reference.tell(reference.ask(), costs)
                old, pending = pending, None
            else:
                with pytest.raises(RuntimeError, match=r"tell\(request, answer\).*ask\(\)"):
                    method.tell(request, costs)
                assert states_equal(method.state(), before), (name, op)
    assert states_equal(method.state(), reference.state()), (name, ops)
    assert np.array_equal(method.mean, reference.mean)
