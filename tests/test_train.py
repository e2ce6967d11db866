"""``fepg.train`` on the free-energy paper's two tasks (DESIGN.md §4–§5), checkpoints, bad input.

Budgets count every rollout the way ``train`` does: the K noisy rollouts of each
update, the line search's noiseless evaluations and the one noiseless rollout of
the starting cost; the monitoring rollout of the learning curve is not counted.
"""

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.stats import spearmanr

from fepg.gradients import FreeEnergy, LikelihoodRatio
from fepg.tasks import PrimitiveTask, rhythmic_task, via_point_task
from fepg.train import FixedStep, GradientDescent, LearningResult, LineSearch, optimize, train

FE = FreeEnergy(rho=1.0, rho_scale="range")
K = 10
P_STAR, T_STAR = 0.2, 0.3
VIA_BUDGET = 200  # rollouts for the via point (the line search solves it in ~14)
RHYTHMIC_BUDGET = 500  # rollouts for the sinusoid (seeds 0-4: RMS 0.027-0.040 of 1)
FIXED = FixedStep(step_size=100.0, decay=0.1, normalize=True)  # |θ*| ≈ 430 on the via point
HISTORY_FIELDS = (
    "update", "rollouts", "steps", "cost", "metric", "mean_cost", "grad_norm", "step_size",
    "seconds", "objective", "ess",
)  # fmt: skip
"""What ``train`` (that is, ``optimize``) records per update (``result.history``)."""
MANY = 10**6  # a budget never reached: the callback of ``updates(n)`` ends those runs


def stop_after(n):
    return lambda update, theta, record: update >= n


def updates(n):
    """The keywords of a run of exactly n updates (``n_updates`` is gone: a callback stops it)."""
    return {"max_rollouts": MANY, "callback": stop_after(n)}


def via_point_error(task, theta):
    """|y(t*) − p*| of the noiseless rollout, read off the path (not the task's metric)."""
    paths = task.noiseless_paths(theta)
    index = int(np.flatnonzero(np.isclose(paths.t, T_STAR))[0])
    return abs(paths.x[0, index, task.primitive.y_index.start] - P_STAR)


def rhythmic_rms(task, theta):
    """RMS of y − cos(ωt) over the last period of the noiseless rollout."""
    paths = task.noiseless_paths(theta)
    t, y = paths.t, paths.x[0, :, task.primitive.y_index.start]
    last = t >= t[-1] - 1.0  # frequency 1 Hz: one period is 1 s
    return float(np.sqrt(np.mean((y[last] - np.cos(2 * np.pi * t[last])) ** 2)))


def non_history(result):
    return {k: v for k, v in result.history.items() if k != "seconds"}


@pytest.fixture(scope="module")
def via_run():
    task = via_point_task(n_rollouts=K)
    return task, train(FE, task, np.zeros(task.n_params), max_rollouts=VIA_BUDGET, seed=0)


@pytest.fixture(scope="module")
def rhythmic_run():
    task = rhythmic_task(n_rollouts=K)
    return task, train(FE, task, np.zeros(task.n_params), max_rollouts=RHYTHMIC_BUDGET, seed=0)


# -- the paper's two experiments ------------------------------------------------------------
def test_via_point_noiseless_rollout_passes_through_p_star(via_run):
    task, result = via_run
    assert task.t[30] == pytest.approx(T_STAR)
    assert via_point_error(task, np.zeros(task.n_params)) > 0.5  # a real task to learn
    assert via_point_error(task, result.theta) < 0.01
    assert result.history["metric"][-1] == pytest.approx(via_point_error(task, result.theta))
    assert task.noiseless_metric(result.theta) == pytest.approx(via_point_error(task, result.theta))
    assert result.rollouts <= VIA_BUDGET
    assert result.stopped == "budget"


def test_rhythmic_output_follows_the_cosine_over_the_last_period(rhythmic_run):
    task, result = rhythmic_run
    amplitude = 1.0  # of the target cos(ωt)
    assert rhythmic_rms(task, np.zeros(task.n_params)) > 0.5 * amplitude
    assert rhythmic_rms(task, result.theta) < 0.05 * amplitude
    assert result.history["metric"][-1] == pytest.approx(rhythmic_rms(task, result.theta))
    assert task.noiseless_metric(result.theta) == pytest.approx(rhythmic_rms(task, result.theta))


@pytest.mark.parametrize("run", ["via_run", "rhythmic_run"])
def test_learning_curves_decrease(run, request):
    task, result = request.getfixturevalue(run)
    curve = result.history["cost"]
    assert curve.size >= 10
    assert curve[-1] < curve[0]
    rank_corr = spearmanr(np.arange(curve.size), curve)[0]
    assert rank_corr < -0.5, rank_corr
    # the line search only accepts points that lower the noiseless cost
    assert np.all(np.diff(curve) <= 0)
    assert curve[0] < task.noiseless_cost(np.zeros(task.n_params))


def test_likelihood_ratio_learns_the_via_point():
    task = via_point_task(n_rollouts=K)
    result = train(LikelihoodRatio(), task, np.zeros(task.n_params), max_rollouts=200, seed=0)
    assert via_point_error(task, result.theta) < 0.01


def test_likelihood_ratio_learns_the_sinusoid_roughly():
    """Weaker: 300 rollouts, RMS below 10% of the amplitude (seeds 0-2: 0.034-0.054)."""
    task = rhythmic_task(n_rollouts=K)
    result = train(LikelihoodRatio(), task, np.zeros(task.n_params), max_rollouts=300, seed=0)
    assert rhythmic_rms(task, result.theta) < 0.1
    assert result.history["cost"][-1] < result.history["cost"][0]


def test_fixed_normalised_step_learns_the_via_point_roughly():
    """Weaker: 500 rollouts, error below 10% of the initial (seeds 0-9: at most 5.2%)."""
    task = via_point_task(n_rollouts=K)
    theta0 = np.zeros(task.n_params)
    result = train(FE, task, theta0, max_rollouts=500, step=FIXED, seed=0)
    h = result.history
    n = h["update"].size
    assert via_point_error(task, result.theta) < 0.1 * via_point_error(task, theta0)
    assert h["cost"][-1] < 0.1 * h["cost"][0]
    # γ_i = γ / (1 + decay·i); a normalised step moves θ by exactly γ; no evaluations
    assert_allclose(h["step_size"], 100.0 / (1.0 + 0.1 * np.arange(n)))
    # a fixed step needs no noiseless rollout: only the K noisy ones count
    assert_array_equal(h["rollouts"], K * np.arange(1, n + 1))
    first = train(FE, task, theta0, max_rollouts=K, step=FIXED, seed=0)  # one update
    assert first.n_updates == 1
    assert np.linalg.norm(first.theta - theta0) == pytest.approx(100.0)


def test_same_seed_same_run_other_seed_other_run():
    task = via_point_task(n_rollouts=K)
    a = train(FE, task, np.zeros(10), max_rollouts=3 * K, step=FIXED, seed=5)
    b = train(FE, via_point_task(n_rollouts=K), np.zeros(10), max_rollouts=3 * K, step=FIXED,
              seed=5)  # fmt: skip
    c = train(FE, task, np.zeros(10), max_rollouts=3 * K, step=FIXED, seed=6)
    assert a.n_updates == b.n_updates == c.n_updates == 3
    assert_array_equal(a.theta, b.theta)
    assert not np.array_equal(a.theta, c.theta)


def test_seed_sequence_gives_the_run_of_its_int():
    task = via_point_task(n_rollouts=K)
    a = train(FE, task, np.zeros(10), seed=7, **updates(3))
    b = train(FE, task, np.zeros(10), seed=np.random.SeedSequence(7), **updates(3))
    assert a.n_updates == 3
    assert_array_equal(a.thetas, b.thetas)
    for key in HISTORY_FIELDS:
        if key != "seconds":
            assert_array_equal(a.history[key], b.history[key], err_msg=key)


def test_monitoring_changes_neither_learning_nor_the_count():
    """train has no monitor argument any more: it is optimize's, on train's method."""
    task = via_point_task(n_rollouts=K)
    on = train(FE, task, np.zeros(10), seed=2, **updates(4))
    off = optimize(GradientDescent(FE, np.zeros(10), n_rollouts=K), task, seed=2, monitor=False,
                   **updates(4))  # fmt: skip
    assert on.n_updates == off.n_updates == 4
    assert_array_equal(on.thetas, off.thetas)
    assert_array_equal(on.history["rollouts"], off.history["rollouts"])
    assert np.all(np.isnan(off.history["cost"]))
    assert np.all(np.isnan(off.history["metric"]))
    assert np.all(np.isfinite(on.history["cost"]))


def test_history_has_every_field_once_per_update(via_run):
    task, result = via_run
    assert isinstance(result, LearningResult)
    n = result.history["update"].size
    assert set(result.history) == set(HISTORY_FIELDS)
    assert all(v.shape == (n,) for v in result.history.values())
    assert_array_equal(result.history["update"], np.arange(n))
    assert result.stopped == "budget"
    assert result.n_updates == n
    assert result.rollouts == result.history["rollouts"][-1]
    assert result.seconds == result.history["seconds"][-1]
    # every rollout simulates the task's len(t) − 1 steps
    assert task.n_steps == task.t.size - 1
    assert_array_equal(result.history["steps"], result.history["rollouts"] * (task.t.size - 1))
    assert result.steps == result.history["steps"][-1]
    # the learning curve is the noiseless cost; θ is kept before each update and after the last
    assert_array_equal(result.costs, result.history["cost"])
    assert np.all(np.isfinite(result.history["mean_cost"]))
    assert result.thetas.shape == (n + 1, task.n_params)
    assert_array_equal(result.thetas[0], np.zeros(task.n_params))
    assert_array_equal(result.thetas[-1], result.theta)
    assert np.all(np.diff(result.history["rollouts"]) >= K)
    assert np.all(np.diff(result.history["seconds"]) >= 0)
    assert np.all((result.history["ess"] >= 1) & (result.history["ess"] <= K + 1e-9))


# -- checkpoints ------------------------------------------------------------------------------
@pytest.mark.parametrize("step", [LineSearch(), FIXED], ids=["line_search", "fixed"])
@pytest.mark.parametrize("interrupt", ["max_rollouts", "callback"])
def test_resumed_run_repeats_the_uninterrupted_one(tmp_path, step, interrupt):
    path = tmp_path / "run.npz"
    kwargs = {"step": step, "seed": 3}
    # the budgets of exactly 3 and 6 updates (a line search's evaluations vary per update)
    reference = train(FE, via_point_task(), np.zeros(10), **updates(6), **kwargs)
    three, six = (int(reference.history["rollouts"][i]) for i in (2, 5))
    if interrupt == "max_rollouts":
        first = train(FE, via_point_task(), np.zeros(10), max_rollouts=three, checkpoint=path,
                      **kwargs)  # fmt: skip
        assert first.stopped == "budget"
    else:
        first = train(
            FE, via_point_task(), np.zeros(10), max_rollouts=six, checkpoint=path,
            callback=stop_after(3), **kwargs,
        )  # fmt: skip
        assert first.stopped == "callback"
    assert first.history["update"].size == 3
    # a fresh task object, as in a new process
    resumed = train(FE, via_point_task(), np.zeros(10), max_rollouts=six, checkpoint=path,
                    **kwargs)  # fmt: skip
    whole = train(FE, via_point_task(), np.zeros(10), max_rollouts=six, **kwargs)
    assert whole.history["update"].size == 6
    assert_array_equal(whole.thetas, reference.thetas)
    assert_array_equal(resumed.theta, whole.theta)
    assert_array_equal(resumed.thetas, whole.thetas)
    assert set(resumed.history) == set(HISTORY_FIELDS)
    for key in HISTORY_FIELDS:
        if key != "seconds":
            assert_array_equal(resumed.history[key], whole.history[key], err_msg=key)
    assert_array_equal(resumed.history["seconds"][:3], first.history["seconds"])
    # resuming a finished run does no further work
    again = train(FE, via_point_task(), np.zeros(10), max_rollouts=six, checkpoint=path,
                  **kwargs)  # fmt: skip
    assert_array_equal(again.theta, whole.theta)
    assert_array_equal(again.history["seconds"], resumed.history["seconds"])


def test_checkpoint_is_plain_npz_without_pickles(tmp_path):
    path = tmp_path / "run.npz"
    result = train(FE, via_point_task(), np.zeros(10), checkpoint=path, seed=1, **updates(2))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.npz"]  # no temporary left
    with np.load(path, allow_pickle=False) as data:
        assert_array_equal(data["thetas"], result.thetas)
        assert data["thetas"].shape[0] - 1 == 2  # two updates
        for key in HISTORY_FIELDS:
            assert_array_equal(data[f"history/{key}"], result.history[key])
        assert_array_equal(data["state/theta"], result.theta)  # the method's state()
        meta = json.loads(str(data["meta"]))
    assert {"config", "state", "counters", "history"} <= set(meta)
    assert set(meta["history"]) == set(HISTORY_FIELDS)
    assert meta["state"]["n_updates"] == 2
    assert meta["counters"]["used"] == result.rollouts


@pytest.mark.parametrize(
    "change",
    [
        {"seed": 1},
        {"estimator": FreeEnergy(rho=2.0, rho_scale="range")},
        {"estimator": LikelihoodRatio()},
        {"step": FIXED},
        {"step": LineSearch(step_size=2.0)},
        {"task": via_point_task(n_rollouts=5)},
        {"task": rhythmic_task(), "theta0": np.zeros(20)},
    ],
    ids=["seed", "rho", "estimator", "step", "step_setting", "n_rollouts", "task"],
)
def test_checkpoint_of_another_configuration_is_refused(tmp_path, change):
    path = tmp_path / "run.npz"
    train(FE, via_point_task(), np.zeros(10), checkpoint=path, seed=0, **updates(1))
    args = {"estimator": FE, "task": via_point_task(), "theta0": np.zeros(10), "seed": 0}
    args.update(change)
    with pytest.raises(ValueError, match="another configuration"):
        train(
            args["estimator"], args["task"], args["theta0"], checkpoint=path,
            seed=args["seed"], step=args.get("step"), **updates(2),
        )  # fmt: skip


def test_checkpoint_of_another_task_setting_is_refused(tmp_path):
    path = tmp_path / "run.npz"
    train(FE, via_point_task(p_star=0.2), np.zeros(10), checkpoint=path, seed=0, **updates(1))
    with pytest.raises(ValueError, match="another configuration"):
        train(FE, via_point_task(p_star=0.5), np.zeros(10), checkpoint=path, seed=0, **updates(2))


# -- stopping, budgets, progress --------------------------------------------------------------
def test_callback_returning_true_stops_early():
    calls = []

    def callback(update, theta, record):
        calls.append((update, theta, dict(record)))
        theta[:] = np.nan  # a copy: must not reach the training loop
        return True if update == 3 else None

    result = train(FE, via_point_task(), np.zeros(10), max_rollouts=MANY, callback=callback,
                   seed=0)  # fmt: skip
    assert result.history["update"].size == 3
    assert result.stopped == "callback"
    assert [c[0] for c in calls] == [1, 2, 3]  # updates done so far
    assert [c[2]["update"] for c in calls] == [0, 1, 2]
    assert np.all(np.isfinite(result.theta))
    assert calls[-1][2]["rollouts"] == result.rollouts


def test_callback_returning_false_does_not_stop():
    result = train(FE, via_point_task(), np.zeros(10), max_rollouts=4 * K, step=FIXED, seed=0,
                   callback=lambda *a: False)  # fmt: skip
    assert result.history["update"].size == 4
    assert result.stopped == "budget"


@pytest.mark.parametrize("budget", [11, 25, 100, 203])
def test_max_rollouts_is_never_exceeded_with_a_fixed_step(budget):
    result = train(FE, via_point_task(), np.zeros(10), max_rollouts=budget, step=FIXED, seed=0)
    assert result.history["rollouts"][-1] <= budget
    assert budget - result.history["rollouts"][-1] < K  # and another update did not fit


@pytest.mark.parametrize(("seed", "budget"), [(0, 200), (2, 200), (0, 14), (0, 30), (1, 57)])
def test_max_rollouts_is_never_exceeded_with_the_line_search(seed, budget):
    """The line search's evaluations count too: none may go beyond the budget."""
    calls, batches = [], []
    task = via_point_task()
    cost, rollouts = task.noiseless_cost, task.rollouts
    task.noiseless_cost = lambda theta: calls.append(1) or cost(theta)
    task.rollouts = lambda *a, **kw: batches.append(1) or rollouts(*a, **kw)
    # train's method without the (uncounted) monitoring rollouts: only counted ones are called
    method = GradientDescent(FE, np.zeros(10), n_rollouts=K)
    result = optimize(method, task, max_rollouts=budget, seed=seed, monitor=False)
    assert result.history["update"].size >= 1
    assert result.history["rollouts"][-1] <= budget
    # counted = evaluated: the starting cost, K per update and every line-search trial
    assert len(calls) + K * len(batches) == result.rollouts
    assert len(batches) == result.history["update"].size


def test_max_rollouts_below_one_update_does_nothing():
    result = train(FE, via_point_task(), np.zeros(10), max_rollouts=K, seed=0)
    assert result.history["update"].size == 0
    assert_array_equal(result.theta, np.zeros(10))


def test_a_progress_bar_is_shown_on_stderr_when_asked(capsys):
    train(FE, via_point_task(), np.zeros(10), max_rollouts=60, progress=True)
    out, err = capsys.readouterr()
    assert out == ""
    # the bar is optimize's, named after train's method
    assert "GradientDescent" in err and "rollouts" in err and "cost=" in err
    assert "/60" in err  # the rollout budget is the bar's total


def test_progress_is_off_by_default(capsys):
    train(FE, via_point_task(), np.zeros(10), max_rollouts=3 * K, step=FIXED, seed=0)
    assert capsys.readouterr() == ("", "")


# -- bad input ----------------------------------------------------------------------------
def task_with_state_cost(state_cost):
    base = via_point_task()
    return PrimitiveTask(base.primitive, base.t, state_cost, n_rollouts=K, name="bad task")


@pytest.mark.parametrize("theta0", [np.zeros(9), np.zeros(11), np.zeros((1, 10))])
def test_theta_of_the_wrong_shape_is_refused(theta0):
    # the shape the task needs, (10,), is named (as before the redesign)
    with pytest.raises(ValueError, match=r"theta0 must have shape \(10,\)"):
        train(FE, via_point_task(), theta0, max_rollouts=K, seed=0)


def test_non_finite_theta_is_refused():
    with pytest.raises(ValueError, match="NaN or inf"):
        train(FE, via_point_task(), np.full(10, np.nan), max_rollouts=K, seed=0)


def test_a_run_without_max_rollouts_is_refused():
    with pytest.raises(TypeError, match="max_rollouts"):
        train(FE, via_point_task(), np.zeros(10))


def test_n_updates_is_gone():
    with pytest.raises(TypeError, match="n_updates"):
        train(FE, via_point_task(), np.zeros(10), max_rollouts=K, n_updates=1)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        pytest.param({"max_rollouts": -5}, r"max_rollouts must be an int >= 0", id="negative"),
        pytest.param({"max_rollouts": 2.5}, r"max_rollouts must be an int >= 0", id="fractional"),
        pytest.param({"max_rollouts": 50, "n_rollouts": 0}, r"n_rollouts must be an int >= 1",
                     id="no_rollouts"),
        pytest.param({"max_rollouts": 50, "n_rollouts": 2.5}, r"n_rollouts must be an int >= 1",
                     id="fractional_rollouts"),
    ],
)  # fmt: skip
def test_invalid_counts_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        train(FE, via_point_task(), np.zeros(10), seed=0, **kwargs)


@pytest.mark.parametrize(
    ("seed", "exc", "match"),
    [(-1, ValueError, r"seed must be an int >= 0, got -1"), ("7", TypeError, "seed must be")],
)
def test_bad_seed_is_refused(seed, exc, match):
    with pytest.raises(exc, match=match):
        train(FE, via_point_task(), np.zeros(10), max_rollouts=50, seed=seed)


def test_step_that_is_not_a_step_rule_is_refused():
    with pytest.raises(TypeError, match="step"):
        train(FE, via_point_task(), np.zeros(10), max_rollouts=50, step=0.1, seed=0)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: FixedStep(step_size=-1.0), r"step_size must be finite and >= 0"),
        (lambda: FixedStep(step_size=np.nan), r"step_size must be finite and >= 0"),
        (lambda: FixedStep(step_size=1.0, decay=-0.1), r"decay must be finite and >= 0"),
        (lambda: LineSearch(step_size=0.0), r"step_size must be finite and > 0"),
        (lambda: LineSearch(step_size=-1.0), r"step_size must be finite and > 0"),
        (lambda: LineSearch(shrink=0.0), r"shrink must be"),
        (lambda: LineSearch(shrink=1.0), r"shrink must be in \(0, 1\)"),
        (lambda: LineSearch(shrink=1.5), r"shrink must be in \(0, 1\)"),
        (lambda: LineSearch(max_tries=0), r"max_tries must be an int >= 1"),
    ],
)
def test_step_rules_check_their_settings(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_step_rule_states():
    assert FixedStep(step_size=0.0).init() == {"i": 0.0}  # a zero step is allowed
    assert LineSearch(step_size=2.0).init() == {"step_size": 2.0}


def test_state_cost_of_the_wrong_length_is_refused():
    task = task_with_state_cost(lambda paths: np.ones(paths.x.shape[0] + 1))
    # the starting noiseless rollout (K = 1) is checked first, the batch (K = 10) later
    with pytest.raises(ValueError, match=r"state_cost must return an array of shape \((1|10),\)"):
        train(FE, task, np.zeros(10), max_rollouts=50, seed=0)


@pytest.mark.parametrize(
    "state_cost",
    [
        pytest.param(
            lambda paths: np.float64(1.0),
            id="scalar",
        ),
        pytest.param(
            lambda paths: np.ones((paths.x.shape[0], 1)),
            id="column",
        ),
    ],
)
def test_state_cost_of_the_wrong_shape_is_refused_clearly(state_cost):
    with pytest.raises(ValueError, match="state_cost must return an array of shape"):
        train(FE, task_with_state_cost(state_cost), np.zeros(10), max_rollouts=50, seed=0)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_cost_is_refused(bad):
    task = task_with_state_cost(lambda paths: np.full(paths.x.shape[0], bad))
    with pytest.raises(ValueError, match="NaN or inf"):
        train(FE, task, np.zeros(10), max_rollouts=50, seed=0)


def test_nan_noiseless_cost_is_refused():
    def state_cost(paths):  # NaN for the single deterministic rollout only
        k = paths.x.shape[0]
        return np.full(k, np.nan) if k == 1 else np.ones(k)

    with pytest.raises(ValueError, match="NaN"):
        train(FE, task_with_state_cost(state_cost), np.zeros(10), max_rollouts=50, seed=0)
