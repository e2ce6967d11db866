"""One interface for the whole family: every method through ``optimize``.

:class:`fepg.train.GradientDescent` puts an estimator and a step rule on the ask/tell
interface; ``train`` is ``optimize`` of it (bit for bit: the same rollouts, the same
line-search trials in the same order, every evaluation counted the same way). The
protocol (``fepg.train.Method``): a method's requests the task does not answer are refused
before the first rollout; ``ask()`` is idempotent until told; a tell without an ask, a
second tell of one ask or the tell of another request is refused, the state unchanged;
``optimize`` says why it stopped.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from fepg.gradients import PGPE, FreeEnergy, LikelihoodRatio
from fepg.sde import root_seed
from fepg.tasks import (
    NoiselessCosts,
    NoisyRollouts,
    ParameterRollouts,
    StepCosts,
    StepRollouts,
    arm_tracking,
    episodic_tracking,
    linear_quadratic_task,
    rhythmic_task,
    via_point_task,
)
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
    train,
)

K = 4
VIA = via_point_task(n_rollouts=K, duration=0.5)


@pytest.mark.parametrize(
    "estimator", [FreeEnergy(rho=1.0, rho_scale="range"), LikelihoodRatio()], ids=["FE", "LR"]
)
@pytest.mark.parametrize(
    "step",
    [FixedStep(30.0, decay=0.1, normalize=True), FixedStep(5.0), LineSearch(step_size=50.0)],
    ids=["fixed-normalised", "fixed", "line-search"],
)
def test_optimize_makes_the_updates_of_train(estimator, step):
    theta0 = np.zeros(VIA.n_params)
    reference = train(estimator, VIA, theta0, max_rollouts=10**6, step=step, seed=3,
                      callback=lambda update, theta, record: update >= 6)  # fmt: skip
    assert reference.n_updates == 6 and reference.stopped == "callback"
    budget = int(reference.history["rollouts"][-1])
    method = GradientDescent(estimator, theta0, n_rollouts=K, step=step)
    result = optimize(method, VIA, max_rollouts=budget, seed=3)
    assert result.n_updates == 6
    np.testing.assert_array_equal(result.thetas, reference.thetas)
    np.testing.assert_array_equal(result.history["rollouts"], reference.history["rollouts"])
    np.testing.assert_array_equal(result.costs, reference.costs)
    assert result.history.keys() == reference.history.keys()
    for key in ("grad_norm", "step_size", "ess", "objective"):
        np.testing.assert_array_equal(result.history[key], reference.history[key])


def test_a_line_search_counts_every_evaluation():
    theta0 = np.zeros(VIA.n_params)
    method = GradientDescent(LikelihoodRatio(), theta0, n_rollouts=K, step=LineSearch(50.0))
    asked = method.ask()  # the starting cost first: one noiseless rollout
    assert isinstance(asked, NoiselessCosts) and not asked.noisy and asked.n_rollouts == 1
    np.testing.assert_array_equal(asked.thetas, theta0[None])
    assert method.asks == (NoisyRollouts, NoiselessCosts)
    result = optimize(method, VIA, max_rollouts=200, seed=0)
    per_update = np.diff(np.concatenate([[1], result.history["rollouts"]]))
    # K noisy rollouts plus 2 or 3 trials per try (at most 4 tries) per update
    assert np.all(per_update >= K + 2) and np.all(per_update <= K + 12)
    assert result.history["rollouts"][-1] <= 200


def test_a_fixed_step_asks_only_for_noisy_rollouts():
    method = GradientDescent(
        FreeEnergy(), np.zeros(VIA.n_params), n_rollouts=K, step=FixedStep(1.0)
    )  # (the default step is now LineSearch())
    assert method.asks == (NoisyRollouts,)
    asked = method.ask()
    assert isinstance(asked, NoisyRollouts) and asked.noisy and asked.n_rollouts == K
    result = optimize(method, VIA, max_rollouts=5 * K, seed=0)
    np.testing.assert_array_equal(result.history["rollouts"], K * np.arange(1, 6))
    assert method.n_updates == 5


def test_pi2_runs_through_optimize():
    """optimize_steps is gone: optimize runs PI2, the loop of its asks and tells by hand."""
    lq = linear_quadratic_task()
    a = optimize(PI2([0.0], 0.3, n_steps=lq.n_steps, seed=1), lq, max_rollouts=100, seed=2)
    assert a.n_updates == 10 and a.stopped == "budget"
    pi2, root = PI2([0.0], 0.3, n_steps=lq.n_steps, seed=1), root_seed(2)
    thetas = [pi2.mean]
    for i in range(10):  # the i-th noisy request draws from the child i of root_seed(seed)
        request = pi2.ask()
        assert isinstance(request, StepRollouts) and request.thetas.shape == (10, lq.n_steps, 1)
        seed = np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, i))
        answer = lq.step_rollouts(request.thetas, seed)
        assert isinstance(answer, StepCosts) and answer.costs.shape == (10, lq.n_steps)
        pi2.tell(request, answer)
        thetas.append(pi2.mean)
    np.testing.assert_array_equal(a.thetas, np.array(thetas))
    np.testing.assert_array_equal(a.history["rollouts"], 10 * np.arange(1, 11))


@pytest.mark.parametrize("make", [via_point_task, rhythmic_task], ids=["via_point", "rhythmic"])
def test_pi2_runs_on_the_primitive_tasks(make):
    task = make(n_rollouts=K)
    assert StepRollouts in task.requests
    theta0 = np.zeros(task.n_params)
    pi2 = PI2(theta0, 20.0, n_steps=task.n_steps, n_rollouts=K, seed=0)
    result = optimize(pi2, task, max_rollouts=20 * K, seed=0)
    assert result.n_updates == 20
    assert result.costs[-1] < task.noiseless_cost(theta0)  # it learns


def test_requests_the_task_cannot_answer_are_named():
    lq = linear_quadratic_task()  # no Batch of action-space rollouts: a different API
    method = GradientDescent(FreeEnergy(), [0.0], n_rollouts=K, step=FixedStep(0.1))
    lq_without = type("Costs", (), {"costs": lq.costs, "requests": (ParameterRollouts,)})()
    with pytest.raises(TypeError, match=r"^GradientDescent asks for NoisyRollouts "
                       r"\(task\.rollouts\), which the Costs task does not answer \(it answers "
                       r"ParameterRollouts\)$"):  # fmt: skip
        optimize(method, lq_without, max_rollouts=100, seed=0)
    pi2 = PI2([0.0], 0.3, n_steps=lq.n_steps, seed=1)
    with pytest.raises(TypeError, match=r"^PI2 asks for StepRollouts \(task\.step_rollouts\), "
                       r"which the Costs task does not answer"):  # fmt: skip
        optimize(pi2, lq_without, max_rollouts=100, seed=0)
    # a task that declares nothing, or a request it has no method for
    with pytest.raises(TypeError, match=r"declares no requests"):
        optimize(CEM([0.0], 1.0, seed=0), type("Bare", (), {"costs": lq.costs})(),
                 max_rollouts=100, seed=0)  # fmt: skip
    liar = type("Liar", (), {"costs": lq.costs, "requests": (ParameterRollouts, StepRollouts)})()
    with pytest.raises(TypeError, match=r"Liar\.requests holds StepRollouts, but Liar has no "
                       r"step_rollouts"):  # fmt: skip
        optimize(CEM([0.0], 1.0, seed=0), liar, max_rollouts=100, seed=0)


def test_gradient_descent_refuses_bad_input():
    theta0 = np.zeros(VIA.n_params)
    with pytest.raises(TypeError, match="estimator must be callable"):
        GradientDescent("free energy", theta0, n_rollouts=K)
    with pytest.raises(TypeError, match="step must be a step rule"):
        GradientDescent(FreeEnergy(), theta0, n_rollouts=K, step=0.1)
    with pytest.raises(ValueError, match="n_rollouts"):
        GradientDescent(FreeEnergy(), theta0, n_rollouts=0)
    with pytest.raises(ValueError, match="theta0"):
        GradientDescent(FreeEnergy(), np.zeros((2, 3)), n_rollouts=K)
    method = GradientDescent(FreeEnergy(), theta0, n_rollouts=K, step=LineSearch())
    with pytest.raises(RuntimeError, match=r"tell\(request, answer\) with a request that is not "
                       r"the one of the last ask\(\)"):  # fmt: skip
        method.tell(NoiselessCosts(theta0[None]), [1.0])
    with pytest.raises(ValueError, match="answer must hold 1 noiseless costs"):
        method.tell(method.ask(), [1.0, 2.0])
    method.tell(method.ask(), [VIA.noiseless_cost(theta0)])
    with pytest.raises(TypeError, match=r"must be a fepg\.tasks\.Batch"):
        method.tell(method.ask(), np.zeros(K))


def test_the_interface_runs_every_kind_of_method_on_one_task():
    """Parameter-space, step-free gradient and line-search methods on the rhythmic task."""
    task = rhythmic_task(n_rollouts=K)
    theta0 = np.zeros(task.n_params)
    methods = [
        CEM(theta0, 30.0, n_rollouts=K, elite_fraction=0.5, seed=0),
        GradientDescent(FreeEnergy(), theta0, n_rollouts=K, step=FixedStep(10.0, normalize=True)),
        GradientDescent(LikelihoodRatio(), theta0, n_rollouts=K, step=LineSearch(10.0)),
    ]
    for method in methods:
        result = optimize(method, task, max_rollouts=40, seed=0)
        assert result.n_updates >= 2
        assert result.costs[-1] < task.noiseless_cost(theta0)  # each one learns


# The action-space gradients as optimisers on the LQ task (tolerance 0.15|k*| as in
# test_family_lq.py, whose docstring derives it). K = 20, k0 = −0.5 (near k = 0 the
# sampled gradient is too large for a fixed step), FixedStep(0.03, decay=0.05), 4000
# rollouts; the step and decay were chosen on seeds 500..509 from
# {(0.01, 0.005), (0.02, 0.02), (0.03, 0.05)} and are checked here on seeds 100..109.
# The free energy at ρ = 0.1 descends the free energy, whose minimiser k_ρ (from the
# closed form) is within 1e-3 of k*; it is checked against k_ρ.
@pytest.mark.parametrize(
    "estimator", [LikelihoodRatio(), FreeEnergy(rho=0.1)], ids=["likelihood ratio", "free energy"]
)
def test_gradient_descent_reaches_the_optimal_gain_on_nine_of_ten_seeds(estimator):
    from scipy.optimize import minimize_scalar

    lq = linear_quadratic_task()
    k_star = lq.optimal_gain()
    if isinstance(estimator, FreeEnergy):
        k_star = minimize_scalar(
            lambda k: lq.free_energy(k, 0.1), bounds=(-2.5, -0.5), method="bounded"
        ).x
    errors = []
    for s in range(10):
        method = GradientDescent(estimator, [-0.5], n_rollouts=20, step=FixedStep(0.03, decay=0.05))
        result = optimize(method, lq, max_rollouts=4000, seed=100 + s, monitor=False)
        assert result.rollouts == 4000
        errors.append(abs(result.theta[0] - k_star))
    tol = 0.15 * abs(lq.optimal_gain())
    assert sum(e <= tol for e in errors) >= 9, np.round(errors, 3)


def test_the_lq_task_answers_action_space_requests():
    lq = linear_quadratic_task()
    batch = lq.rollouts([-1.0], 4, n_rollouts=6)
    sim = lq.simulate(-1.0, 6, 4)
    np.testing.assert_array_equal(batch.cost, sim.cost)
    np.testing.assert_array_equal(batch.score, sim.score)
    assert batch.cost_grad.shape == (6, 1) and not batch.cost_grad.any()
    with pytest.raises(ValueError, match="n_rollouts must be given"):
        lq.rollouts([-1.0], 4)
    with pytest.raises(ValueError, match=r"theta must have shape \(1,\)"):
        lq.rollouts([-1.0, 2.0], 4, n_rollouts=3)


def test_pgsd_on_a_task_without_a_sign_matrix_is_refused():
    from fepg.tasks import arm_tracking
    from fepg.train import RecedingHorizon, run_online

    arm = arm_tracking("pd")
    with pytest.raises(TypeError, match="no sign matrix"):
        run_online(
            RecedingHorizon(arm.signed_derivative(), step_size=0.1), VIA, arm.theta0, n_steps=10
        )


def test_optimize_shows_a_progress_bar_only_when_asked(capsys):
    lq = linear_quadratic_task()
    optimize(CEM([0.0], 1.0, n_rollouts=10, seed=0), lq, max_rollouts=30, seed=0, progress=True)
    err = capsys.readouterr().err
    assert "CEM" in err and "/30" in err and "cost=" in err
    optimize(CEM([0.0], 1.0, n_rollouts=10, seed=0), lq, max_rollouts=30, seed=0)
    assert capsys.readouterr().err == ""  # stderr is not a terminal here


# ---- the typed requests (they replace Rollouts(kind, ...) and its kind validation) ------
@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: ParameterRollouts(np.zeros(3)), r"thetas must have shape \(K, P\).*\(3,\)"),
        (lambda: ParameterRollouts(np.zeros((0, 3))), r"thetas must have shape \(K, P\)"),
        (lambda: ParameterRollouts([[np.nan]]), r"thetas.*NaN or inf"),
        (lambda: StepRollouts(np.zeros((2, 3))), r"thetas must have shape \(K, N, P\)"),
        (lambda: StepRollouts(np.zeros((2, 0, 1))), r"thetas must have shape \(K, N, P\)"),
        (lambda: NoisyRollouts(np.zeros((2, 3)), 4), r"theta must have shape \(P,\)"),
        (lambda: NoisyRollouts(np.zeros(3), 0), r"n_rollouts must be an int >= 1"),
        (lambda: NoisyRollouts(np.zeros(3), 2.5), r"n_rollouts must be an int >= 1"),
        (lambda: NoisyRollouts([np.inf], 2), r"theta.*NaN or inf"),
        (lambda: NoiselessCosts(np.zeros(3)), r"thetas must have shape \(M, P\)"),
    ],
    ids=["param-1d", "param-empty", "param-nan", "step-2d", "step-empty", "noisy-2d",
         "noisy-zero", "noisy-fraction", "noisy-inf", "noiseless-1d"],
)  # fmt: skip
def test_the_requests_check_their_parameters(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_the_requests_know_their_cost_and_noise():
    assert ParameterRollouts(np.zeros((5, 2))).n_rollouts == 5
    assert StepRollouts(np.zeros((6, 3, 2))).n_rollouts == 6
    assert NoisyRollouts(np.zeros(2), 7).n_rollouts == 7
    assert NoiselessCosts(np.zeros((2, 2))).n_rollouts == 2
    assert ParameterRollouts.noisy and StepRollouts.noisy and NoisyRollouts.noisy
    assert not NoiselessCosts.noisy
    assert [r.task_method for r in (ParameterRollouts, StepRollouts, NoisyRollouts,
                                    NoiselessCosts)] == ["costs", "step_rollouts", "rollouts",
                                                         "noiseless_cost"]  # fmt: skip


class Answering:
    """A task answering every request with a given (possibly malformed) value."""

    requests = (ParameterRollouts, StepRollouts)

    def __init__(self, out):
        self.out = out

    def costs(self, thetas, seed):
        return self.out

    def step_rollouts(self, thetas, seed):
        return self.out


@pytest.mark.parametrize(
    ("request_", "out", "exc", "match"),
    [
        (ParameterRollouts(np.zeros((3, 1))), np.zeros(2), ValueError,
         r"Answering\.costs returned shape \(2,\); expected \(3,\)"),
        (ParameterRollouts(np.zeros((3, 1))), [1.0, np.nan, 2.0], ValueError,
         r"Answering\.costs returned NaN or inf \(first at index \[1\]\)"),
        (ParameterRollouts(np.zeros((3, 1))), "abc", TypeError, r"Answering\.costs must return"),
        (StepRollouts(np.zeros((2, 4, 1))), np.zeros((2, 4)), TypeError,
         r"Answering\.step_rollouts must return a StepCosts, got ndarray"),
        (StepRollouts(np.zeros((2, 4, 1))), StepCosts(np.zeros((2, 3))), ValueError,
         r"step_rollouts\(\.\.\.\)\.costs returned shape \(2, 3\); expected \(2, 4\)"),
        (StepRollouts(np.zeros((2, 4, 1))), StepCosts(np.zeros((2, 4)), np.zeros((2, 4, 1, 2))),
         ValueError, r"basis must have shape \(2, 4, r, 1\)"),
    ],
    ids=["shape", "nan", "type", "not-step-costs", "step-shape", "basis"],
)  # fmt: skip
def test_a_malformed_answer_is_refused_naming_the_task_method(request_, out, exc, match):
    with pytest.raises(exc, match=match):
        request_.answer_from(Answering(out), None)


# ---- the protocol, for every method ---------------------------------------------------
LQ = linear_quadratic_task()

# name: (make() -> method, task)
METHODS = {
    "CEM": (lambda: CEM([0.0], 1.0, n_rollouts=10, seed=1), LQ),
    "PIBB": (lambda: PIBB([0.0], 1.0, n_rollouts=10, seed=1), LQ),
    "EpisodicREPS": (lambda: EpisodicREPS([0.0], 1.0, n_rollouts=10, seed=1), LQ),
    "PoWER": (lambda: PoWER([0.0], 1.0, n_rollouts=10, n_best=8, seed=1), LQ),
    "CMAES": (lambda: pytest.importorskip("cma") and CMAES([0.0], 1.0, n_rollouts=10, seed=1),
              LQ),
    "ParameterGradient": (lambda: ParameterGradient(PGPE(), [-1.0], 0.2, step_size=0.01,
                                                    seed=1), LQ),
    "PI2": (lambda: PI2([0.0], 0.3, n_steps=LQ.n_steps, n_rollouts=10, seed=1), LQ),
    "GradientDescent": (lambda: GradientDescent(FreeEnergy(), np.zeros(VIA.n_params),
                                                n_rollouts=K, step=FixedStep(0.05)), VIA),
    "GradientDescent(LineSearch)": (lambda: GradientDescent(
        LikelihoodRatio(), np.zeros(VIA.n_params), n_rollouts=K, step=LineSearch(50.0)), VIA),
}  # fmt: skip


def _answer(request, task):
    return request.answer_from(task, np.random.SeedSequence(0))


def _copy(request):
    """A request equal to ``request`` but another object."""
    kind = type(request)
    if kind is NoisyRollouts:
        return NoisyRollouts(request.theta.copy(), request.n_rollouts)
    return kind(request.thetas.copy())


def _same_state(a, b):
    assert a.keys() == b.keys()
    for key in a:
        if isinstance(a[key], np.ndarray):
            assert a[key].shape == b[key].shape and a[key].tobytes() == b[key].tobytes(), key
        else:
            assert a[key] == b[key], key


def _snapshot(method):
    state = method.state()
    return {k: (v.copy() if isinstance(v, np.ndarray) else repr(v)) for k, v in state.items()}


TELL_ERROR = r"\.tell\(request, answer\) .*: each ask\(\) is told exactly once, with the request"


@pytest.mark.parametrize("name", METHODS)
def test_a_tell_without_an_ask_is_refused_and_changes_nothing(name):
    make, task = METHODS[name]
    method = make()
    before = _snapshot(method)
    fresh = make()
    forged = _copy(fresh.ask())  # a request of the right type and shape, never asked of method
    with pytest.raises(RuntimeError, match=rf"^{type(method).__name__}{TELL_ERROR}"):
        method.tell(forged, _answer(forged, task))
    _same_state(_snapshot(method), before)


@pytest.mark.parametrize("name", METHODS)
def test_a_second_tell_of_one_ask_is_refused_and_changes_nothing(name):
    make, task = METHODS[name]
    method = make()
    request = method.ask()
    answer = _answer(request, task)
    method.tell(request, answer)
    before, mean = _snapshot(method), method.mean
    with pytest.raises(RuntimeError, match=rf"^{type(method).__name__}{TELL_ERROR}"):
        method.tell(request, answer)
    _same_state(_snapshot(method), before)
    np.testing.assert_array_equal(method.mean, mean)


@pytest.mark.parametrize("name", METHODS)
def test_the_tell_of_another_request_is_refused_and_changes_nothing(name):
    make, task = METHODS[name]
    method = make()
    request = method.ask()
    before = _snapshot(method)
    other = _copy(request)  # equal, but not the request asked
    with pytest.raises(RuntimeError, match=rf"^{type(method).__name__}{TELL_ERROR}"):
        method.tell(other, _answer(other, task))
    _same_state(_snapshot(method), before)
    assert method.ask() is request  # still pending, and told normally afterwards
    method.tell(request, _answer(request, task))
    assert method.ask() is not request


@pytest.mark.parametrize("name", METHODS)
def test_asking_twice_returns_the_same_request(name):
    make, task = METHODS[name]
    method = make()
    assert isinstance(method.asks, tuple) and method.asks
    first = method.ask()
    state = _snapshot(method)
    assert method.ask() is first  # nothing drawn twice
    _same_state(_snapshot(method), state)
    assert type(first) in method.asks
    method.tell(first, _answer(first, task))
    second = method.ask()
    assert second is not first and method.ask() is second


@pytest.mark.parametrize("name", METHODS)
def test_optimize_stops_on_the_callback_or_the_budget(name):
    make, task = METHODS[name]
    whole = optimize(make(), task, max_rollouts=200, seed=0, monitor=False)
    assert whole.stopped == "budget" and whole.n_updates >= 3
    calls = []

    def callback(update, theta, record):
        calls.append(update)
        return update == 2

    stopped = optimize(make(), task, max_rollouts=200, seed=0, monitor=False, callback=callback)
    assert stopped.stopped == "callback" and stopped.n_updates == 2 and calls == [1, 2]
    np.testing.assert_array_equal(stopped.thetas, whole.thetas[:3])


class Converging:
    """CEM with a stop criterion met after two updates."""

    def __init__(self):
        self._cem = CEM([0.0], 1.0, n_rollouts=10, seed=1)
        self.asks, self.ask, self.state, self.load_state = (
            self._cem.asks,
            self._cem.ask,
            self._cem.state,
            self._cem.load_state,
        )
        self.told = 0

    @property
    def mean(self):
        return self._cem.mean

    def tell(self, request, answer):
        self.told += 1
        return self._cem.tell(request, answer)

    def stop(self):
        return "converged" if self.told >= 2 else None


def test_optimize_stops_on_the_method_s_criterion():
    result = optimize(Converging(), LQ, max_rollouts=200, seed=0)
    assert result.stopped == "method: converged" and result.n_updates == 2


def test_a_request_the_task_does_not_answer_is_refused_before_the_first_rollout():
    task = episodic_tracking(arm_tracking())
    assert StepRollouts not in task.requests
    pi2 = PI2(np.zeros(task.n_params), 0.1, n_steps=10, seed=0)
    with pytest.raises(
        TypeError,
        match=r"^PI2 asks for StepRollouts \(task\.step_rollouts\), "
        r"which the \S+ task does not answer \(it answers .*ParameterRollouts",
    ):
        optimize(pi2, task, max_rollouts=100, seed=0)


def test_an_unanswered_request_runs_no_rollout():
    calls = []

    class Counting:
        requests = (ParameterRollouts,)

        def costs(self, thetas, seed):
            calls.append(1)
            return np.zeros(len(thetas))

    pi2 = PI2([0.0], 0.3, n_steps=5, seed=0)
    with pytest.raises(TypeError) as info:
        optimize(pi2, Counting(), max_rollouts=100, seed=0)
    message = str(info.value)
    assert "\n" not in message  # one line, naming both
    assert message.startswith("PI2 asks for StepRollouts") and "Counting task" in message
    assert calls == []
    # the task is fine for a method that asks what it answers
    optimize(CEM([0.0], 1.0, n_rollouts=10, seed=0), Counting(), max_rollouts=10, seed=0)
    assert calls == [1]


def test_an_executor_for_tasks_that_take_none_is_refused():
    assert "executor" not in __import__("inspect").signature(LQ.costs).parameters
    with ThreadPoolExecutor(2) as pool:
        with pytest.raises(ValueError, match=r"^executor: .*ParameterRollouts.*costs\(\).*no "
                           r"executor"):  # fmt: skip
            optimize(CEM([0.0], 1.0, n_rollouts=10, seed=0), LQ, max_rollouts=20, seed=0,
                     executor=pool)  # fmt: skip
