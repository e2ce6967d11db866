"""Regression tests for defects found in the review of the restructuring (issues 9, 10)."""

from __future__ import annotations

import numpy as np
import pytest

from fepg.gradients import FreeEnergy, LikelihoodRatio, SignedDerivative, central_difference_seeds
from fepg.sde import JumpDiffusion, Paths, simulate
from fepg.tasks import arm_tracking, car_tracking, via_point_task
from fepg.train import (
    OnlineReinforce,
    RecedingHorizon,
    Reinforce,
    reinforce_gradient,
    run_online,
    train,
)


@pytest.fixture(scope="module")
def car():
    return car_tracking(control_cost=False)  # REINFORCE charges no control cost


def test_reinforce_never_moves_masked_parameters(car):
    # ε was drawn on every entry, so entries the mask fixes at zero drifted (by ~1e-7)
    masked = ~car.mask
    learner = Reinforce(
        LikelihoodRatio(), step_size=1e-3, exploration=0.01, n_rollouts=4, episode_steps=20
    )
    rec = run_online(learner, car, car.theta0, n_steps=2 * (4 + 1) * 20, seed=0)
    assert rec.n_updates == 2
    assert np.all(rec.thetas[:, masked] == 0)
    learner = OnlineReinforce(
        LikelihoodRatio(), step_size=1e-3, exploration=0.01, n_rollouts=2, episode_steps=20
    )
    rec = run_online(learner, car, car.theta0, n_steps=80, seed=0)
    assert np.all(rec.thetas[:, masked] == 0)
    est = reinforce_gradient(
        LikelihoodRatio(), car, car.theta0, exploration=0.01, n_rollouts=4, episode_steps=20,
        seed=0,
    )  # fmt: skip
    assert np.all(est.gradient.reshape(car.theta_shape)[masked] == 0)


def test_n_updates_counts_updates_not_steps():
    task = arm_tracking()
    learner = RecedingHorizon(task.signed_derivative(), step_size=0.1)
    rec = run_online(learner, task, task.theta0, n_steps=10, seed=0)
    assert rec.history["step_thetas"].shape[0] == 11  # θ before every step and after the last
    assert rec.n_updates == 10 - task.horizon + 1 == len(rec.history["step"])
    assert rec.thetas.shape[0] == rec.n_updates + 1 == 7  # θ before the first update and after each
    assert rec.costs.shape == (rec.n_updates,) and rec.history["step_costs"].shape == (10,)


def test_checkpoint_needs_a_fixed_seed(tmp_path):
    task = via_point_task()
    with pytest.raises(ValueError, match="fixed seed"):
        train(FreeEnergy(rho=1.0), task, np.zeros(10), max_rollouts=50, seed=None,
              checkpoint=tmp_path / "run")  # fmt: skip


def test_free_energy_stores_rho_as_a_float_so_checkpoints_resume(tmp_path):
    assert repr(FreeEnergy(rho=1)) == repr(FreeEnergy(rho=1.0))
    task = via_point_task()

    def stop_after(n):  # train has no n_updates: a callback stops the run
        return lambda update, theta, record: update >= n

    train(FreeEnergy(rho=1), task, np.zeros(10), max_rollouts=10**6, seed=0,
          checkpoint=tmp_path / "c", callback=stop_after(1))  # fmt: skip
    res = train(FreeEnergy(rho=1.0), task, np.zeros(10), max_rollouts=10**6, seed=0,
                checkpoint=tmp_path / "c", callback=stop_after(2))  # fmt: skip
    assert res.n_updates == 2


def test_central_difference_seeds_repeat_for_the_same_seed_sequence():
    seq = np.random.SeedSequence(5)
    first = central_difference_seeds(seq, 2, common=False)
    second = central_difference_seeds(seq, 2, common=False)
    for (a, b), (c, d) in zip(first, second, strict=True):
        assert a.generate_state(2).tolist() == c.generate_state(2).tolist()
        assert b.generate_state(2).tolist() == d.generate_state(2).tolist()


def test_paths_files_of_the_previous_format_still_load(tmp_path):
    ou = JumpDiffusion(lambda t, x: -x, np.array([[0.5]]), noise="additive")
    p = simulate(ou, [1.0], np.linspace(0, 1, 11), 3, seed=0)
    # the untagged layout of fepg before files were tagged: a plain np.savez
    np.savez(tmp_path / "old.npz", t=p.t, x=p.x, grid=p.grid, method=np.array(p.method),
             **{"noise/dW": p.noise.dW, "noise/dN": p.noise.dN})  # fmt: skip
    q = Paths.load(tmp_path / "old.npz")
    np.testing.assert_array_equal(q.x, p.x)
    np.testing.assert_array_equal(q.dW, p.dW)


def test_signed_derivative_blames_the_weight_that_does_not_fit():
    with pytest.raises(ValueError, match=r"^Q must have shape \(2, 2\)"):
        SignedDerivative(np.array([[1.0], [1.0]]), Q=[1.0, 1.0, 1.0], R=[0.1])


def test_the_ambiguous_baseline_name_mean_is_refused_with_its_new_names():
    # LikelihoodRatio("mean") was the leave-one-out mean; reinforce_estimate's "mean" the
    # batch mean. One name may not silently change meaning: "mean" now says what to use.
    with pytest.raises(ValueError, match=r"'leave_one_out'.*'batch_mean'"):
        LikelihoodRatio("mean")
    cost, score = np.array([1.0, 2.0, 4.0]), np.array([[1.0], [-1.0], [0.5]])
    batch = LikelihoodRatio("batch_mean")(cost, score).gradient
    np.testing.assert_allclose(batch, ((cost - cost.mean())[:, None] * score).mean(0))
