"""``run_online(RecedingHorizon(...), ..., checkpoint=)`` and ``run_online(JumpSignRule(...),
..., checkpoint=)``: a run interrupted (by KeyboardInterrupt from inside, which ends the run
with ``stopped == "interrupted"``, or by a smaller budget) and resumed gives, bit for bit, the
thetas, costs, states, controls and history (but the wall times) of one uninterrupted run;
a checkpoint of another configuration, a damaged one and an unfixed seed are refused.
``closed_loop_rollout(..., prefix=)`` is what lets the trajectory continue mid-way."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from fepg.sde.files import FileFormatError, read_npz, write_npz
from fepg.systems import JumpToy, TwoLinkArm, closed_loop_rollout
from fepg.tasks import arm_tracking, car_tracking, jump_task
from fepg.train import JumpSignRule, RecedingHorizon, run_online

ARM, CAR = arm_tracking(), car_tracking()
N, EVERY, STOP = 200, 50, 137  # interrupted at step 137: the checkpoint holds 100 steps
STEP_CURVES = ("step_costs", "step_tracking", "step_thetas")  # RecedingHorizon's, per step


LEARNER_OPTIONS = ("step_size", "exploration", "s0")


def online(task=ARM, n_steps=N, **options):
    """PGSD on the arm with exploration (or ``options``' estimator and settings): the
    learner's options go to :class:`RecedingHorizon`, the rest to :func:`run_online`."""
    estimator = options.pop("estimator", task.signed_derivative())
    settings = {"step_size": 0.4, "seed": 3, "exploration": 0.01, **options}
    learner = RecedingHorizon(
        estimator, **{k: settings.pop(k) for k in LEARNER_OPTIONS if k in settings}
    )
    return run_online(learner, task, task.theta0, n_steps=n_steps, **settings)


CASES = {
    # the arm: PGSD with exploration noise (ξ then ε per step)
    "arm-pgsd": (ARM, {}),
    # the car: closed-loop true gradient, a control cost (needs u_{k-H-1}) and a mask
    "car-true-gradient": (
        CAR,
        {"estimator": CAR.model_gradient(), "step_size": 1.0, "exploration": 0.0},
    ),
}


def assert_same_run(a, b):
    for name in ("thetas", "costs", "tracking", "states", "controls"):
        assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.history.keys() == b.history.keys()
    for key in a.history:
        if key != "seconds":
            assert_array_equal(a.history[key], b.history[key], err_msg=key)


class Interrupting:
    """The task's feature map, raising KeyboardInterrupt when asked for step ``stop``."""

    def __init__(self, features, dt, stop):
        self._features, self._dt, self._stop = features, dt, stop

    def __call__(self, t, s):
        if np.ndim(s) == 1 and round(float(t) / self._dt) == self._stop:
            raise KeyboardInterrupt
        return self._features(t, s)

    def __getattr__(self, name):
        return getattr(self._features, name)


# -- run_online -------------------------------------------------------------------------------
@pytest.mark.parametrize("case", CASES)
def test_online_run_interrupted_and_resumed_is_the_uninterrupted_run(case, tmp_path):
    task, options = CASES[case]
    path = tmp_path / "online.npz"
    whole = online(task, **options)
    broken = dataclasses.replace(task, features=Interrupting(task.features, task.dt, STOP))
    interrupted = online(broken, checkpoint=path, checkpoint_every=EVERY, **options)
    assert interrupted.stopped == "interrupted"
    assert interrupted.controls.shape[0] == STOP  # the run so far, up to the interrupt
    assert read_npz(path, kind="checkpoint")["state/controls"].shape[0] == STOP // EVERY * EVERY
    resumed = online(task, checkpoint=path, checkpoint_every=EVERY, **options)
    assert_same_run(resumed, whole)
    assert np.all(np.diff(resumed.history["seconds"]) >= 0)


def test_online_run_resumed_to_a_larger_budget_is_the_run_to_that_budget(tmp_path):
    path = tmp_path / "online"
    first = online(n_steps=120, checkpoint=path)  # written after its last step
    assert_same_run(first, online(n_steps=120))
    resumed = online(n_steps=N, checkpoint=path)
    whole = online(n_steps=N)
    assert_same_run(resumed, whole)
    assert_array_equal(resumed.history["seconds"][: first.n_updates], first.history["seconds"])
    # resuming a finished run does no further work
    again = online(n_steps=N, checkpoint=path)
    assert_same_run(again, whole)
    assert_array_equal(again.history["seconds"], resumed.history["seconds"])


def test_online_checkpoint_is_plain_npz_with_the_generator_as_json(tmp_path):
    path = tmp_path / "online.npz"
    result = online(n_steps=60, checkpoint=path, checkpoint_every=25)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["online.npz"]
    with np.load(path, allow_pickle=False) as data:
        assert_array_equal(data["state/states"], result.states)
        assert_array_equal(data["state/controls"], result.controls)
        assert_array_equal(data["thetas"], result.thetas)  # per update
        assert_array_equal(data["state/step_thetas"], result.history["step_thetas"])  # per step
        for key, values in result.history.items():
            if key not in STEP_CURVES:
                assert_array_equal(data[f"history/{key}"], values)
        meta = json.loads(str(data["meta"]))
    assert meta["counters"]["steps"] == 60
    # the per-step curves are the learner's state (θ) or recomputed from it (the costs)
    assert sorted(meta["history"]) == sorted(k for k in result.history if k not in STEP_CURVES)
    assert meta["state"]["rng"]["bit_generator"] == "PCG64"
    assert isinstance(meta["state"]["rng"]["state"]["state"], int)


@pytest.mark.parametrize(
    "change",
    [
        {"seed": 4},
        {"step_size": 0.3},
        {"exploration": 0.02},
        {"estimator": ARM.model_gradient()},
        {"task": arm_tracking(horizon=4)},
        {"task": arm_tracking(arm=TwoLinkArm(dt=0.004))},
        {"s0": ARM.s0 + 0.01},
    ],
    ids=["seed", "step_size", "exploration", "estimator", "horizon", "system", "s0"],
)
def test_online_checkpoint_of_another_configuration_is_refused(tmp_path, change):
    path = tmp_path / "online.npz"
    online(n_steps=30, checkpoint=path)
    change = dict(change)
    task = change.pop("task", ARM)
    with pytest.raises(ValueError, match=r"online\.npz was written by another configuration"):
        online(task, n_steps=60, checkpoint=path, **change)


def test_online_checkpoint_of_another_theta0_is_refused(tmp_path):
    path = tmp_path / "online.npz"
    online(n_steps=30, checkpoint=path)
    pgsd = RecedingHorizon(ARM.signed_derivative(), step_size=0.4, exploration=0.01)
    with pytest.raises(ValueError, match=r"another configuration.*theta0"):
        run_online(pgsd, ARM, 1.1 * ARM.theta0, n_steps=60, seed=3, checkpoint=path)


def test_online_checkpoint_of_more_steps_than_n_steps_is_refused(tmp_path):
    path = tmp_path / "online.npz"
    online(n_steps=60, checkpoint=path)
    with pytest.raises(ValueError, match=r"online\.npz holds 60 steps, more than n_steps = 40"):
        online(n_steps=40, checkpoint=path)


@pytest.mark.parametrize(
    ("damage", "problem"),
    [
        # edits that still parse are refused by the checksum, which names the field
        (lambda d: d.pop("state/xi"), r"checksum does not match \(field state/xi removed"),
        (
            lambda d: d.update({"state/step_thetas": d["state/step_thetas"][:-1]}),
            r"checksum does not match \(field state/step_thetas changed",
        ),
        (
            lambda d: d.update({"state/states": np.full_like(d["state/states"], np.nan)}),
            r"checksum does not match \(field state/states changed",
        ),
        (lambda d: d.pop("history/grad_norm"), r"history/grad_norm"),
        (lambda d: d.update(meta=np.array("{not json")), r"JSONDecodeError"),
    ],
    ids=["missing", "shape", "nan", "history", "meta"],
)
def test_a_damaged_online_checkpoint_is_a_file_format_error(tmp_path, damage, problem):
    path = tmp_path / "online.npz"
    online(n_steps=30, checkpoint=path)
    data = read_npz(path, kind="checkpoint")
    damage(data)
    write_npz(path, {k: v for k, v in data.items() if k != "format"}, kind="checkpoint")
    with pytest.raises(FileFormatError, match=rf"checkpoint .*online\.npz is damaged: .*{problem}"):
        online(n_steps=60, checkpoint=path)


def test_a_damaged_generator_state_is_a_file_format_error(tmp_path):
    path = tmp_path / "online.npz"
    online(n_steps=30, checkpoint=path)
    data = read_npz(path, kind="checkpoint")
    meta = json.loads(str(data["meta"]))
    meta["state"]["rng"] = {"bit_generator": "MT19937", "state": {}}
    data["meta"] = np.array(json.dumps(meta))
    write_npz(path, {k: v for k, v in data.items() if k != "format"}, kind="checkpoint")
    with pytest.raises(FileFormatError, match=r"damaged: .*checksum .*\(field meta\.state changed"):
        online(n_steps=60, checkpoint=path)


def test_online_checkpoint_refusals(tmp_path):
    with pytest.raises(ValueError, match="fixed seed"):
        online(checkpoint=tmp_path / "a", seed=None)
    with pytest.raises(ValueError, match="int or SeedSequence, got a Generator"):
        online(checkpoint=tmp_path / "b", seed=np.random.default_rng(3))
    with pytest.raises(FileNotFoundError, match=r"checkpoint .*c\.npz: the folder .*no"):
        online(checkpoint=tmp_path / "no" / "c")
    with pytest.raises(ValueError, match="checkpoint_every"):
        online(checkpoint=tmp_path / "d", checkpoint_every=0)
    assert not list(tmp_path.iterdir())


def test_a_seed_sequence_seed_resumes(tmp_path):
    seed = np.random.SeedSequence(11)
    path = tmp_path / "online"
    online(n_steps=60, seed=seed, checkpoint=path)
    assert_same_run(online(n_steps=N, seed=seed, checkpoint=path), online(n_steps=N, seed=11))


# -- closed_loop_rollout(prefix=) ------------------------------------------------------------
@pytest.mark.parametrize("batch", [False, True])
def test_a_rollout_continued_from_its_prefix_is_the_whole_rollout(batch):
    policy = ARM.policy(ARM.theta0)
    s0 = np.tile(ARM.s0, (3, 1)) if batch else ARM.s0
    if batch:
        thetas = np.stack([ARM.theta0] * 3)
        policy = ARM.policy(thetas)
    options = {"exploration": 0.05, "t0": 0.2}
    whole = closed_loop_rollout(ARM.system, policy, s0, 40, seed=5, **options)
    rng = np.random.default_rng(5)
    head = closed_loop_rollout(ARM.system, policy, s0, 15, seed=rng, **options)
    rest = closed_loop_rollout(ARM.system, policy, s0, 40, seed=rng, prefix=head, **options)
    for a, b in zip(rest, whole, strict=True):
        assert_array_equal(a, b)
    full = closed_loop_rollout(ARM.system, policy, s0, 40, seed=rng, prefix=whole, **options)
    assert_array_equal(full.states, whole.states)  # nothing left to roll out


def test_a_bad_prefix_is_refused_naming_it():
    policy = ARM.policy(ARM.theta0)
    head = closed_loop_rollout(ARM.system, policy, ARM.s0, 10, seed=1)
    with pytest.raises(ValueError, match=r"prefix must hold k <= 5 steps"):
        closed_loop_rollout(ARM.system, policy, ARM.s0, 5, seed=1, prefix=head)
    with pytest.raises(ValueError, match=r"prefix\.states\[0\] must equal s0"):
        closed_loop_rollout(ARM.system, policy, ARM.s0 + 1, 20, seed=1, prefix=head)
    with pytest.raises(TypeError, match="prefix must be a Trajectory"):
        closed_loop_rollout(ARM.system, policy, ARM.s0, 20, seed=1, prefix=head.states)


# -- JumpSignRule ----------------------------------------------------------------------------
JUMP = jump_task(n_train=300, seed=1)


def jump(task=JUMP, **options):
    """The jump's sign rule, one trial per training state (``n_steps``: all of them)."""
    learner = JumpSignRule(
        step_size=options.pop("step_size", 0.002), states=options.pop("states", None)
    )
    settings = {"seed": 5, "n_steps": len(task.train_states), **options}
    return run_online(learner, task, task.theta0, **settings)


def assert_same_jump(a, b):
    for name in ("thetas", "costs", "controls"):
        assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.history.keys() == b.history.keys()
    for key in a.history:
        if key != "seconds":
            assert_array_equal(a.history[key], b.history[key], err_msg=key)


def test_jump_interrupted_and_resumed_is_the_uninterrupted_run(tmp_path, monkeypatch):
    whole = jump()
    assert 0 < whole.costs.sum() < whole.costs.size  # some failures, some successes
    calls, outcome = [0], JumpToy.outcome

    def interrupted(self, s, u, seed=None):
        calls[0] += 1
        if calls[0] > STOP:
            raise KeyboardInterrupt
        return outcome(self, s, u, seed=seed)

    path = tmp_path / "jump.npz"
    monkeypatch.setattr(JumpToy, "outcome", interrupted)
    stopped = jump(checkpoint=path, checkpoint_every=EVERY)
    monkeypatch.undo()
    assert stopped.stopped == "interrupted" and stopped.controls.shape == (STOP,)
    assert read_npz(path, kind="checkpoint")["state/controls"].shape == (STOP // EVERY * EVERY,)
    assert_same_jump(jump(checkpoint=path, checkpoint_every=EVERY), whole)


def test_jump_resumed_with_more_training_states_is_the_longer_run(tmp_path):
    # the states of n trials are the first n of a larger jump_task's (as fepg run jump uses)
    path = tmp_path / "jump"
    first = jump(jump_task(n_train=130, seed=1), checkpoint=path)
    resumed = jump(checkpoint=path)
    assert_same_jump(resumed, jump())
    assert_array_equal(resumed.thetas[:131], first.thetas)
    assert_same_jump(jump(checkpoint=path), resumed)  # finished: nothing more to do


def test_jump_checkpoint_refusals(tmp_path):
    path = tmp_path / "jump.npz"
    jump(jump_task(n_train=50, seed=1), checkpoint=path)
    with pytest.raises(ValueError, match=r"another configuration .*step_size"):
        jump(checkpoint=path, step_size=0.003)
    with pytest.raises(ValueError, match=r"another configuration .*seed"):
        jump(checkpoint=path, seed=6)
    with pytest.raises(ValueError, match=r"another configuration .*toy"):
        jump(jump_task(n_train=300, seed=1, toy=JumpToy(u_noise=0.0)), checkpoint=path)
    with pytest.raises(ValueError, match=r"jump\.npz was written for other training states"):
        jump(jump_task(n_train=300, seed=2), checkpoint=path)
    with pytest.raises(ValueError, match=r"jump\.npz holds 50 steps, more than n_steps = 20"):
        jump(jump_task(n_train=20, seed=1), checkpoint=path)
    with pytest.raises(ValueError, match="fixed seed"):
        jump(checkpoint=tmp_path / "other", seed=None)
    data = read_npz(path, kind="checkpoint")
    data["state/controls"] = data["state/controls"][:-1]
    write_npz(path, {k: v for k, v in data.items() if k != "format"}, kind="checkpoint")
    with pytest.raises(
        FileFormatError, match=r"jump\.npz is damaged: .*field state/controls changed"
    ):
        jump(checkpoint=path)
