"""``optimize(..., checkpoint=)``: a run interrupted after U updates and resumed to 2U
gives, bit for bit, the thetas and history (but the wall times) of one run to 2U: every
method is resumed from its ``state()`` (CMAES's rebuilds its strategy by re-asking its
recorded populations, checked bit for bit; an altered state is refused)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from fepg.gradients import PGPE, FreeEnergy, LikelihoodRatio
from fepg.sde.files import FileFormatError, read_npz, write_npz
from fepg.tasks import linear_quadratic_task, via_point_task
from fepg.train import (
    CEM,
    CMAES,
    PI2,
    PIBB,
    EpisodicREPS,
    FixedStep,
    GradientDescent,
    LineSearch,
    ParameterGradient,
    PoWER,
    optimize,
)

LQ = linear_quadratic_task()
VIA = via_point_task(duration=0.5, n_rollouts=4)
U = 3


def cmaes(seed=1, exploration=1.0):
    pytest.importorskip("cma")
    return CMAES([0.0], exploration, n_rollouts=10, seed=seed)


# name: (make() -> method, task, rollouts per update)
CASES = {
    "CMAES": (cmaes, LQ, 10),
    "CEM": (lambda: CEM([0.0], 1.0, n_rollouts=10, smoothing=0.5, seed=1), LQ, 10),
    "PIBB": (
        lambda: PIBB([0.0], 1.0, n_rollouts=10, covariance_update="adapt", seed=1),
        LQ,
        10,
    ),
    "EpisodicREPS": (lambda: EpisodicREPS([0.0], 1.0, n_rollouts=10, seed=1), LQ, 10),
    "PoWER": (lambda: PoWER([0.0], 1.0, n_rollouts=10, n_best=8, seed=1), LQ, 10),
    "ParameterGradient": (
        lambda: ParameterGradient(PGPE(), [-1.0], 0.2, step_size=0.01, decay=1.0, seed=1),
        LQ,
        20,
    ),
    "PI2": (lambda: PI2([0.0], 0.3, n_steps=LQ.n_steps, n_rollouts=10, seed=1), LQ, 10),
    "GradientDescent": (
        lambda: GradientDescent(
            FreeEnergy(), np.zeros(VIA.n_params), n_rollouts=4, step=FixedStep(0.05)
        ),
        VIA,
        4,
    ),
}


def _same_run(a, b):
    np.testing.assert_array_equal(a.thetas, b.thetas)
    assert a.history.keys() == b.history.keys()
    for key in a.history:
        if key != "seconds":
            np.testing.assert_array_equal(a.history[key], b.history[key], err_msg=key)


@pytest.mark.parametrize("name", CASES)
def test_interrupted_and_resumed_is_the_uninterrupted_run(name, tmp_path):
    make, task, per = CASES[name]
    whole = optimize(make(), task, max_rollouts=2 * U * per, seed=7, monitor=False)
    assert whole.n_updates == 2 * U
    path = tmp_path / "run.npz"
    first = optimize(make(), task, max_rollouts=U * per, seed=7, monitor=False, checkpoint=path)
    assert first.n_updates == U and path.exists()
    resumed = optimize(make(), task, max_rollouts=2 * U * per, seed=7, monitor=False,
                       checkpoint=path)  # fmt: skip
    _same_run(resumed, whole)
    np.testing.assert_array_equal(resumed.thetas[: U + 1], first.thetas)
    assert np.all(np.diff(resumed.history["seconds"][U - 1 :]) >= 0)


def test_the_line_search_resumes_with_its_counted_evaluations(tmp_path):
    def make():
        return GradientDescent(LikelihoodRatio(), np.zeros(VIA.n_params), n_rollouts=4,
                               step=LineSearch(50.0))  # fmt: skip

    whole = optimize(make(), VIA, max_rollouts=40, seed=3, monitor=False)
    half = int(whole.history["rollouts"][1])
    path = tmp_path / "ls"
    optimize(make(), VIA, max_rollouts=half, seed=3, monitor=False, checkpoint=path)
    resumed = optimize(make(), VIA, max_rollouts=40, seed=3, monitor=False, checkpoint=path)
    _same_run(resumed, whole)


def test_another_configuration_is_refused_with_both_named(tmp_path):
    path = tmp_path / "c.npz"
    optimize(CEM([0.0], 1.0, n_rollouts=10, seed=1), LQ, max_rollouts=20, seed=7, checkpoint=path)
    with pytest.raises(ValueError, match=r"another configuration.*elite_fraction=0\.5"):
        optimize(CEM([0.0], 1.0, n_rollouts=10, elite_fraction=0.5, seed=1), LQ,
                 max_rollouts=40, seed=7, checkpoint=path)  # fmt: skip
    with pytest.raises(ValueError, match=r"another configuration.*seed"):
        optimize(CEM([0.0], 1.0, n_rollouts=10, seed=1), LQ, max_rollouts=40, seed=8,
                 checkpoint=path)  # fmt: skip
    with pytest.raises(ValueError, match=r"another configuration.*start\.rng"):
        optimize(CEM([0.0], 1.0, n_rollouts=10, seed=2), LQ, max_rollouts=40, seed=7,
                 checkpoint=path)  # fmt: skip
    with pytest.raises(ValueError, match=r"another configuration.*exploration"):  # another task
        optimize(CEM([0.0], 1.0, n_rollouts=10, seed=1), linear_quadratic_task(exploration=0.5),
                 max_rollouts=40, seed=7, checkpoint=path)  # fmt: skip


def test_refusals(tmp_path):
    with pytest.raises(ValueError, match="fixed seed"):
        optimize(CEM([0.0], 1.0, seed=1), LQ, max_rollouts=40, seed=None,
                 checkpoint=tmp_path / "a")  # fmt: skip
    # every method has state() and load_state(state): one without is refused (no replay),
    # checkpointed or not, before any rollout
    for checkpoint in (tmp_path / "b", None):
        with pytest.raises(TypeError, match=r"Half lacks \['load_state'\]"):
            optimize(Half(), LQ, max_rollouts=40, seed=0, checkpoint=checkpoint)
        with pytest.raises(TypeError, match=r"Stateless lacks \['state', 'load_state'\]"):
            optimize(Stateless(CASES["GradientDescent"][0]()), VIA, max_rollouts=40, seed=0,
                     checkpoint=checkpoint)  # fmt: skip
    with pytest.raises(FileNotFoundError, match="does not exist"):
        optimize(CEM([0.0], 1.0, seed=1), LQ, max_rollouts=40, seed=0,
                 checkpoint=tmp_path / "no" / "c")  # fmt: skip
    assert not list(tmp_path.iterdir())


class Half:
    """A method with state() but no load_state(state)."""

    def __init__(self):
        cem = CEM([0.0], 1.0, n_rollouts=10, seed=1)
        self.asks, self.mean, self.stop = cem.asks, cem.mean, cem.stop
        self.ask, self.tell, self.state = cem.ask, cem.tell, cem.state


def test_a_damaged_checkpoint_is_a_file_format_error(tmp_path):
    path = tmp_path / "d.npz"
    optimize(PoWER([0.0], 1.0, n_rollouts=10, seed=1), LQ, max_rollouts=20, seed=7,
             checkpoint=path)  # fmt: skip
    data = read_npz(path, kind="checkpoint")
    data["state/pool_costs"] = data["state/pool_costs"][:, :3]
    write_npz(path, data, kind="checkpoint")
    with pytest.raises(FileFormatError, match=r"damaged.*pool_costs"):
        optimize(PoWER([0.0], 1.0, n_rollouts=10, seed=1), LQ, max_rollouts=40, seed=7,
                 checkpoint=path)  # fmt: skip


@pytest.mark.parametrize("name", CASES)
def test_the_state_is_json_and_arrays_and_round_trips(name):
    make, task, _ = CASES[name]
    method = make()
    optimize(method, task, max_rollouts=CASES[name][2], seed=0, monitor=False)
    state = method.state()
    json.dumps({k: v for k, v in state.items() if not isinstance(v, np.ndarray)})
    other = make()
    other.load_state(state)
    np.testing.assert_array_equal(other.mean, method.mean)
    a, b = method.ask(), other.ask()
    assert type(a) is type(b)
    np.testing.assert_array_equal(a.parameters, b.parameters)


# ---- methods without state() and load_state(state) are refused; interrupted runs -------


class Stateless:
    """A method of the family with its state() and load_state(state) hidden (before the
    redesign optimize resumed such a method by replay; now it is refused)."""

    def __init__(self, method):
        self._method = method
        self.asks = method.asks

    def __repr__(self):
        return f"Stateless({self._method!r})"

    @property
    def mean(self):
        return self._method.mean

    def ask(self):
        return self._method.ask()

    def tell(self, asked, answer):
        return self._method.tell(asked, answer)

    def stop(self):
        return self._method.stop()


class Interrupting:
    """The task, raising KeyboardInterrupt once ``costs`` or ``step_rollouts`` has
    answered ``calls`` requests (a run killed after that many updates: its checkpoint
    holds them all)."""

    def __init__(self, task, calls):
        self._task, self.calls = task, calls

    def __getattr__(self, name):
        return getattr(self._task, name)

    def _count(self):
        if self.calls == 0:
            raise KeyboardInterrupt("interrupted")
        self.calls -= 1

    def costs(self, thetas, seed):
        self._count()
        return self._task.costs(thetas, seed)

    def step_rollouts(self, thetas, seed):
        self._count()
        return self._task.step_rollouts(thetas, seed)


def _same_result(a, b):
    _same_run(a, b)
    np.testing.assert_array_equal(a.costs, b.costs)


RESUMED = {
    "CMAES": (cmaes, 10),  # its state() is what rebuilds the strategy
    "PI2": (CASES["PI2"][0], 10),  # (K, N, P) asks
}


@pytest.mark.parametrize("name", RESUMED)
def test_a_run_to_a_smaller_budget_resumes_to_the_uninterrupted_run(name, tmp_path):
    make, per = RESUMED[name]
    whole = optimize(make(), LQ, max_rollouts=2 * U * per, seed=7)
    assert whole.n_updates == 2 * U and np.all(np.isfinite(whole.costs))
    path = tmp_path / "run.npz"
    first = optimize(make(), LQ, max_rollouts=U * per + per // 2, seed=7, checkpoint=path)
    assert first.n_updates == U and first.stopped == "budget"
    with np.load(path, allow_pickle=False) as data:  # plain arrays, no pickle
        if name == "CMAES":  # U populations of (K, P = 1) and their costs
            assert data["state/populations"].shape == (U, per, 1)
            assert data["state/costs"].shape == (U, per)
        else:
            assert data["state/mean"].shape == data["state/std"].shape == (1,)
    resumed = optimize(make(), LQ, max_rollouts=2 * U * per, seed=7, checkpoint=path)
    _same_result(resumed, whole)
    np.testing.assert_array_equal(resumed.history["rollouts"], per * np.arange(1, 2 * U + 1))
    # resumed again (the checkpoint now holds all 2U), to a larger budget
    again = optimize(make(), LQ, max_rollouts=3 * U * per, seed=7, checkpoint=path)
    _same_result(again, optimize(make(), LQ, max_rollouts=3 * U * per, seed=7))


@pytest.mark.parametrize("name", RESUMED)
def test_a_run_interrupted_by_an_exception_resumes_bit_for_bit(name, tmp_path):
    make, per = RESUMED[name]
    whole = optimize(make(), LQ, max_rollouts=2 * U * per, seed=7)
    path = tmp_path / "run"
    first = optimize(make(), Interrupting(LQ, U), max_rollouts=2 * U * per, seed=7,
                     checkpoint=path)  # fmt: skip
    assert first.stopped == "interrupted" and first.n_updates == U
    # U more answers are enough: resuming from the state asks the task for none
    resumed = optimize(make(), Interrupting(LQ, U), max_rollouts=2 * U * per, seed=7,
                       checkpoint=path)  # fmt: skip
    _same_result(resumed, whole)


def test_a_cmaes_of_another_seed_std0_or_start_is_refused(tmp_path):
    path = tmp_path / "c.npz"
    optimize(cmaes(), LQ, max_rollouts=30, seed=7, checkpoint=path)
    before = path.read_bytes()
    # another exploration is another configuration (the method's repr); another seed another start
    with pytest.raises(ValueError, match=r"another configuration.*exploration=2\.0"):
        optimize(cmaes(exploration=2.0), LQ, max_rollouts=60, seed=7, checkpoint=path)
    with pytest.raises(ValueError, match=r"another configuration.*start\.rng"):
        optimize(cmaes(seed=2), LQ, max_rollouts=60, seed=7, checkpoint=path)
    # another θ₀ is in neither: the state's first population is not what it asks
    with pytest.raises(ValueError, match=r"state\['populations'\]\[0\] is not what this CMAES "
                       r"asks at update 0"):  # fmt: skip
        optimize(CMAES([0.5], 1.0, n_rollouts=10, seed=1), LQ, max_rollouts=60, seed=7,
                 checkpoint=path)  # fmt: skip
    assert path.read_bytes() == before  # nothing written


def _cmaes_after(updates):
    """A CMAES told ``updates`` populations, by hand (no ask pending at the end)."""
    method = cmaes()
    for i in range(updates):
        request = method.ask()
        method.tell(request, LQ.costs(request.thetas, i))
    return method


def test_cmaes_state_resumes_bit_for_bit():
    method = _cmaes_after(5)
    state = method.state()
    assert state["populations"].shape == (5, 10, 1) and state["costs"].shape == (5, 10)
    json.dumps(state["rng"])
    other = cmaes()
    other.load_state(state)
    again = other.state()  # (before an ask: a pending ask has drawn from the Generator)
    for key in ("populations", "costs"):
        assert again[key].tobytes() == state[key].tobytes()
    assert again["rng"] == state["rng"]
    assert other.mean.tobytes() == method.mean.tobytes()
    assert other.ask().thetas.tobytes() == method.ask().thetas.tobytes()
    # and the two go on identically
    costs = LQ.costs(method.ask().thetas, 0)
    method.tell(method.ask(), costs)
    other.tell(other.ask(), costs)
    assert other.mean.tobytes() == method.mean.tobytes()
    assert other.ask().thetas.tobytes() == method.ask().thetas.tobytes()


def _altered(state, change):
    state = {k: (v.copy() if isinstance(v, np.ndarray) else json.loads(json.dumps(v)))
             for k, v in state.items()}  # fmt: skip
    change(state)
    return state


def _nudge_population(state):  # the third generation's first parameter vector
    state["populations"][2, 0, 0] = np.nextafter(state["populations"][2, 0, 0], np.inf)


def _best_cost(state):  # a cost told at generation 1 made the best: the next mean differs
    state["costs"][1, 2] = -1e9


def _rng(state):
    state["rng"]["state"]["state"] += 1


def _truncate(state):
    state["costs"] = state["costs"][:-1]


def _nan(state):
    state["costs"][0, 0] = np.nan


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (_nudge_population, r"state\['populations'\]\[2\] is not what this CMAES asks at "
                            r"update 2.*altered"),
        (_best_cost, r"state\['populations'\]\[2\] is not what this CMAES asks at update 2"),
        (_rng, r"state\['rng'\] is not the Generator's state"),
        (_truncate, r"must have shapes \(U, 10, 1\) and \(U, 10\), got \(5, 10, 1\) and "
                    r"\(4, 10\)"),
        (_nan, r"must be finite"),
    ],
    ids=["population", "cost", "rng", "shapes", "nan"],
)  # fmt: skip
def test_cmaes_refuses_an_altered_state(change, match):
    state = _cmaes_after(5).state()
    with pytest.raises(ValueError, match=match):
        cmaes().load_state(_altered(state, change))


def _forge(path, change):
    data = read_npz(path, kind="checkpoint")
    change(data)
    write_npz(path, data, kind="checkpoint")


def test_a_forged_cmaes_checkpoint_is_refused_naming_the_generation(tmp_path):
    path = tmp_path / "f.npz"
    optimize(cmaes(), LQ, max_rollouts=50, seed=7, checkpoint=path)
    good = read_npz(path, kind="checkpoint")

    def ask(data):  # the third generation's first parameter vector
        data["state/populations"] = data["state/populations"].copy()
        _nudge_population({"populations": data["state/populations"]})

    # a forged file is refused by its checksum first (the state check itself is
    # test_cmaes_refuses_an_altered_state), naming the field
    _forge(path, ask)
    with pytest.raises(ValueError, match=r"checksum does not match \(field state/populations"):
        optimize(cmaes(), LQ, max_rollouts=100, seed=7, checkpoint=path)

    def answer(data):
        data.update(good)
        data["state/costs"] = data["state/costs"].copy()
        _best_cost({"costs": data["state/costs"]})

    _forge(path, answer)
    with pytest.raises(ValueError, match=r"checksum does not match \(field state/costs"):
        optimize(cmaes(), LQ, max_rollouts=100, seed=7, checkpoint=path)


def test_a_damaged_cmaes_state_is_a_file_format_error(tmp_path):
    path = tmp_path / "d.npz"
    optimize(cmaes(), LQ, max_rollouts=30, seed=7, checkpoint=path)
    _forge(path, lambda data: data.update({"state/populations": data["state/populations"][:-1]}))
    with pytest.raises(FileFormatError, match=rf"{re.escape(str(path))} is damaged.*populations"):
        optimize(cmaes(), LQ, max_rollouts=60, seed=7, checkpoint=path)
    _forge(path, lambda data: data.pop("state/costs"))
    with pytest.raises(FileFormatError, match=r"damaged.*costs"):
        optimize(cmaes(), LQ, max_rollouts=60, seed=7, checkpoint=path)
