"""The streaming loop's protocol, learner by learner (:func:`fepg.train.run_online`).

For every learner: a callback returning True stops the run at once (``stopped ==
"callback"``, the run so far, which is bit for bit the start of the uninterrupted run and
the run with a budget of exactly those updates); a spent budget ends it with ``stopped ==
"budget"``; a budget below one update is refused naming ``n_steps``. The learners without
``state()`` refuse ``checkpoint=``; a diverging run raises :class:`DivergedError` with the
run so far; :class:`RecedingHorizon` and :class:`JumpSignRule` resume a checkpoint of a
shorter run bit for bit and refuse one of another setting, naming it.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from fepg.gradients import LikelihoodRatio
from fepg.tasks import arm_tracking, jump_task
from fepg.train import (
    DivergedError,
    EpisodeGradient,
    JumpSignRule,
    LearningResult,
    OnlineReinforce,
    RecedingHorizon,
    Reinforce,
    run_online,
)

ARM = arm_tracking()  # no control cost: every learner fits it
H = ARM.horizon
JUMP = jump_task(n_train=40, seed=1)
K, L = 3, 10  # REINFORCE's episodes per update and steps per episode; EpisodeGradient's L
FIELDS = ("thetas", "costs", "tracking", "states", "controls")
STEP_CURVES = ("step_costs", "step_tracking", "step_thetas")  # per step, not per update


class Case:
    """A learner on its task: the steps its first update needs and each further one.

    Every learner's ``thetas`` (U+1, ...) and ``costs`` (U,) are per update.
    ``per_step``: θ is also kept before every step, in ``history["step_thetas"]``
    (RecedingHorizon), and the per-step curves ``history["step_costs"]`` cover every step.
    ``ongoing``: ``states`` and ``controls`` are one ongoing trajectory (a prefix of a
    longer run's), else the last episode's. ``cost_steps``: the history also holds the
    per-step curves of the ongoing trajectory (``cost_steps`` of them per update), each
    update's cost their mean.
    """

    def __init__(self, make, task, first, per, *, per_step=False, ongoing=False, cost_steps=0):
        self.make, self.task, self.first, self.per = make, task, first, per
        self.per_step, self.ongoing, self.cost_steps = per_step, ongoing, cost_steps

    def steps(self, updates):
        """The steps ``updates`` updates take."""
        return self.first + (updates - 1) * self.per

    def n_step_costs(self, updates):
        """The length of ``history["step_costs"]`` after ``updates`` updates (0: none)."""
        if self.per_step:
            return self.steps(updates)
        return updates * self.cost_steps

    def run(self, n_steps, seed=3, **options):
        return run_online(self.make(), self.task, self.task.theta0, n_steps=n_steps, seed=seed,
                          **options)  # fmt: skip


def assert_per_update(result, case, updates):
    """``thetas`` (U+1, ...), ``costs`` and ``tracking`` (U,), and the per-step curves."""
    assert result.thetas.shape == (updates + 1, *np.shape(case.task.theta0))
    assert result.costs.shape == (updates,)
    if result.tracking is not None:
        assert result.tracking.shape == (updates,)
    n = case.n_step_costs(updates)
    if not n:
        assert not any(key in STEP_CURVES for key in result.history)
        return
    step_costs, step_tracking = result.history["step_costs"], result.history["step_tracking"]
    assert step_costs.shape == step_tracking.shape == (n,)
    if case.per_step:  # update u is the one at step H - 1 + u, θ after it the next step's
        step_thetas = result.history["step_thetas"]
        assert step_thetas.shape == (n + 1, *np.shape(case.task.theta0))
        assert_array_equal(result.costs, step_costs[H - 1 :])
        assert_array_equal(result.tracking, step_tracking[H - 1 :])
        assert_array_equal(result.costs, step_costs[result.history["step"].astype(int)])
        assert_array_equal(result.thetas, step_thetas[[0, *range(H, n + 1)]])
    else:  # an update's cost: the mean step cost of its cost_steps steps
        assert_array_equal(result.costs, step_costs.reshape(updates, -1).mean(1))
        assert_array_equal(result.tracking, step_tracking.reshape(updates, -1).mean(1))

    def run(self, n_steps, seed=3, **options):
        return run_online(self.make(), self.task, self.task.theta0, n_steps=n_steps, seed=seed,
                          **options)  # fmt: skip


CASES = {
    "receding-pgsd": Case(
        lambda: RecedingHorizon(ARM.signed_derivative(), step_size=0.4, exploration=0.01),
        ARM,
        H,
        1,
        per_step=True,
        ongoing=True,
    ),
    "receding-true-gradient": Case(
        lambda: RecedingHorizon(ARM.model_gradient(), step_size=400.0, exploration=0.01),
        ARM,
        H,
        1,
        per_step=True,
        ongoing=True,
    ),
    "episode-gradient": Case(
        lambda: EpisodeGradient(
            ARM.signed_derivative(), step_size=0.01, episode_steps=L, exploration=0.01
        ),
        ARM,
        L,
        L,
    ),
    "reinforce": Case(
        lambda: Reinforce(
            LikelihoodRatio(), step_size=0.05, exploration=0.05, n_rollouts=K, episode_steps=L
        ),
        ARM,
        (K + 1) * L,
        (K + 1) * L,
    ),
    "reinforce-resets": Case(
        lambda: Reinforce(
            LikelihoodRatio(),
            step_size=0.05,
            exploration=0.05,
            n_rollouts=K,
            episode_steps=L,
            resets=True,
        ),
        ARM,
        (K + 1) * L,
        (K + 1) * L,
        ongoing=True,
        cost_steps=L,
    ),
    "online-reinforce": Case(
        lambda: OnlineReinforce(
            LikelihoodRatio(), step_size=0.01, exploration=0.05, n_rollouts=K, episode_steps=L
        ),
        ARM,
        K * L,
        K * L,
        ongoing=True,
        cost_steps=K * L,
    ),
    "jump-sign-rule": Case(lambda: JumpSignRule(step_size=0.002), JUMP, 1, 1),
}
UNCHECKPOINTED = ("episode-gradient", "reinforce", "reinforce-resets", "online-reinforce")


def assert_same(a, b, fields=FIELDS):
    for name in fields:
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            assert_array_equal(x, y, err_msg=name)
    assert a.history.keys() == b.history.keys()
    for key in a.history:
        if key != "seconds":
            assert_array_equal(a.history[key], b.history[key], err_msg=key)


def assert_starts(part, whole, updates, case):
    """``part`` (``updates`` updates) is the first ``updates`` updates of ``whole``."""
    fields = ["thetas", "costs", "tracking"] + (["states", "controls"] if case.ongoing else [])
    for name in fields:
        x, y = getattr(part, name), getattr(whole, name)
        if x is not None:
            assert_array_equal(x, y[: len(x)], err_msg=name)
    assert part.history.keys() == whole.history.keys()
    for key in part.history:
        if key in STEP_CURVES:  # per step: a prefix of the longer trajectory's
            x = part.history[key]
            assert len(x) == case.n_step_costs(updates) + (key == "step_thetas")
            assert_array_equal(x, whole.history[key][: len(x)], err_msg=key)
        elif key != "seconds":
            assert_array_equal(part.history[key], whole.history[key][:updates], err_msg=key)


# -- the budget and the callback -------------------------------------------------------------
@pytest.mark.parametrize("name", CASES)
def test_a_spent_budget_stops_the_run(name):
    case = CASES[name]
    result = case.run(case.steps(4))
    assert isinstance(result, LearningResult) and result.stopped == "budget"
    assert result.n_updates == 4 and result.steps == case.steps(4)
    assert_array_equal(result.history["steps"], [case.steps(u) for u in (1, 2, 3, 4)])
    assert_per_update(result, case, 4)
    assert np.all(np.isfinite(result.thetas)) and np.all(np.isfinite(result.costs))


@pytest.mark.parametrize("name", CASES)
def test_a_callback_returning_true_stops_after_that_update(name):
    case = CASES[name]
    calls = []

    def stop_after_two(update, theta, record):
        calls.append((update, theta, record))
        return update >= 2

    stopped = case.run(case.steps(4), callback=stop_after_two)
    assert stopped.stopped == "callback"
    assert [c[0] for c in calls] == [1, 2]
    assert stopped.n_updates == 2 and stopped.steps == case.steps(2)
    assert {len(v) for k, v in stopped.history.items() if k not in STEP_CURVES} == {2}
    assert_per_update(stopped, case, 2)
    # the callback saw θ after each update and the update's record
    for update, theta, record in calls:
        assert_array_equal(theta, stopped.thetas[update])
        if case.per_step:  # θ before the step after the update's
            assert_array_equal(theta, stopped.history["step_thetas"][case.steps(update)])
        for key, value in record.items():
            assert stopped.history[key][update - 1] == value, key
    # bit for bit the start of the uninterrupted run, and the run of exactly 2 updates
    whole = case.run(case.steps(4))
    assert whole.stopped == "budget" and whole.n_updates == 4
    assert_starts(stopped, whole, 2, case)
    exact = case.run(case.steps(2))
    assert exact.stopped == "budget"
    assert_same(stopped, exact)


@pytest.mark.parametrize("name", CASES)
def test_a_budget_below_one_update_is_refused(name):
    case = CASES[name]
    with pytest.raises(ValueError, match=r"^n_steps"):
        case.run(case.steps(1) - 1)
    one = case.run(case.steps(1))  # exactly one update's steps
    assert one.stopped == "budget" and one.n_updates == 1


@pytest.mark.parametrize("name", UNCHECKPOINTED)
def test_learners_without_a_state_refuse_a_checkpoint(name, tmp_path):
    case = CASES[name]
    kind = type(case.make()).__name__
    with pytest.raises(TypeError, match=rf"^checkpoint: {kind} cannot be checkpointed"):
        case.run(case.steps(2), checkpoint=tmp_path / "run")
    assert not list(tmp_path.iterdir())


# -- divergence --------------------------------------------------------------------------------
@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize(
    ("gradient", "step_size"),
    [("signed", 1e4), ("signed", 1e8), ("true", 1e6)],  # the true gradient's Jacobians blow up
)
def test_a_diverging_receding_horizon_run_raises_with_the_run_so_far(gradient, step_size):
    estimator = ARM.signed_derivative() if gradient == "signed" else ARM.model_gradient()
    learner = RecedingHorizon(estimator, step_size=step_size)
    with pytest.raises(DivergedError, match="lower step_size") as info:
        run_online(learner, ARM, ARM.theta0, n_steps=300, seed=0)
    assert isinstance(info.value, FloatingPointError)
    result = info.value.result
    assert isinstance(result, LearningResult)
    assert result.stopped.startswith("diverged") and "lower step_size" in result.stopped
    assert 0 < result.n_updates and result.steps < 300
    assert np.all(np.isfinite(result.thetas))
    assert np.all(np.isfinite(result.states))


# -- checkpoints: RecedingHorizon and JumpSignRule -----------------------------------------------
CHECKPOINTED = ("receding-pgsd", "receding-true-gradient", "jump-sign-rule")


@pytest.mark.parametrize("name", CHECKPOINTED)
def test_a_run_stopped_by_its_callback_resumes_bit_for_bit(name, tmp_path):
    case = CASES[name]
    path = tmp_path / "run.npz"
    n = case.steps(6)
    first = case.run(n, checkpoint=path, callback=lambda u, theta, record: u >= 2)
    assert first.stopped == "callback" and path.exists()
    resumed = case.run(n, checkpoint=path)
    whole = case.run(n)
    assert resumed.stopped == "budget"
    assert_same(resumed, whole)
    assert_array_equal(resumed.history["seconds"][:2], first.history["seconds"])


@pytest.mark.parametrize("name", CHECKPOINTED)
def test_a_checkpoint_of_a_shorter_run_resumes_to_a_larger_budget(name, tmp_path):
    case = CASES[name]
    path = tmp_path / "run"
    short = case.run(case.steps(3), checkpoint=path, checkpoint_every=2)
    assert_same(short, case.run(case.steps(3)))
    resumed = case.run(case.steps(8), checkpoint=path, checkpoint_every=2)
    assert_same(resumed, case.run(case.steps(8)))
    assert_starts(short, resumed, 3, case)
    again = case.run(case.steps(8), checkpoint=path)  # finished: nothing more to do
    assert_same(again, resumed)
    assert_array_equal(again.history["seconds"], resumed.history["seconds"])


@pytest.mark.parametrize(
    ("name", "other", "difference"),
    [
        (
            "receding-pgsd",
            lambda: RecedingHorizon(ARM.signed_derivative(), step_size=0.3, exploration=0.01),
            r"step_size=0\.4.* there, .*step_size=0\.3.* here",
        ),
        (
            "receding-pgsd",
            lambda: RecedingHorizon(ARM.signed_derivative(), step_size=0.4, exploration=0.02),
            r"exploration=0\.01.* there, .*exploration=0\.02.* here",
        ),
        (
            "receding-pgsd",
            lambda: RecedingHorizon(ARM.model_gradient(), step_size=0.4, exploration=0.01),
            r"SignedDerivative.* there, .*ModelGradient.* here",
        ),
        (
            "jump-sign-rule",
            lambda: JumpSignRule(step_size=0.003),
            r"step_size=0\.002.* there, .*step_size=0\.003.* here",
        ),
    ],
    ids=["step_size", "exploration", "estimator", "jump-step_size"],
)
def test_a_checkpoint_of_another_learner_setting_is_refused(name, other, difference, tmp_path):
    case = CASES[name]
    path = tmp_path / "run.npz"
    case.run(case.steps(2), checkpoint=path)
    with pytest.raises(
        ValueError, match=rf"(?s)run\.npz was written by another configuration.*learner: .*"
        rf"{difference}",
    ):  # fmt: skip
        run_online(other(), case.task, case.task.theta0, n_steps=case.steps(4), seed=3,
                   checkpoint=path)  # fmt: skip
