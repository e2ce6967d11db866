"""One table of bad inputs across every layer: each is refused by our error, naming the argument.

Every case is what a new user might plausibly pass: a negative, zero, NaN or boolean
number, a wrong shape, a callable returning the wrong thing, paths or files of another
kind. Each must raise the listed exception type (never a raw numpy broadcast error, an
IndexError or an AttributeError) with a message naming the offending argument or
callable — and none may be accepted in silence. Files are built with
:func:`fepg.sde.files.write_npz` where the file must be well-formed but wrong inside.
"""

import contextlib
import io
import zipfile
from functools import cache

import numpy as np
import pytest

from fepg.cli import main as cli_main
from fepg.gradients import (
    FreeEnergy,
    LikelihoodRatio,
    SignedDerivative,
    dominant_sign_matrix,
    girsanov_score,
    likelihood_ratio,
    step_costs,
    validate_sign_matrix,
)
from fepg.primitives import LimitCycle, PointAttractor, gaussian_basis, gaussian_features
from fepg.sde import (
    FileFormatError,
    JumpDiffusion,
    Noise,
    NonFiniteError,
    Paths,
    PoissonJumps,
    simulate,
)
from fepg.sde.examples import merton_jump_diffusion
from fepg.sde.files import write_npz
from fepg.systems import (
    JumpToy,
    LissajousPath,
    TwoLinkArm,
    closed_loop_rollout,
    multi_step_jacobians,
    riccati_gains,
)
from fepg.tasks import (
    ARM_SIGN_MATRIX,
    ARM_STATE_WEIGHTS,
    NoiselessCosts,
    NoisyRollouts,
    ParameterRollouts,
    PrimitiveTask,
    StepRollouts,
    TrackingTask,
    jump_task,
    rhythmic_task,
    via_point_task,
)
from fepg.train import FixedStep, JumpSignRule, run_online, train

T = np.linspace(0.0, 1.0, 11)
K = 10


# -- small models and objects the cases share ----------------------------------------------
def ou(drift=None, **kw):
    return JumpDiffusion(drift or (lambda t, x: -x), np.eye(1), noise="additive", **kw)


def controlled():
    return JumpDiffusion(lambda t, x, u: -x + u, np.eye(1), noise="additive")


@cache
def arm():
    return TwoLinkArm()


def primitive_paths(n_basis=3, n_dofs=1):
    prim = PointAttractor(n_basis, n_dofs, exploration=1.0)
    return prim, prim.rollout(T, 5, seed=0)


def primitive_task(**kw):
    prim = PointAttractor(3, exploration=1.0)
    kw.setdefault("state_cost", lambda paths: paths.x[:, -1, 2] ** 2)
    return PrimitiveTask(prim, kw.pop("t", T), **kw)


class FewRowsFeatures:
    """A feature map that forgets the batch: one row whatever the number of states."""

    def __call__(self, t, s):
        return np.zeros(7) if np.ndim(s) == 1 else np.zeros((1, 7))

    def targets(self, t):
        return np.zeros((*np.shape(t), 4))


class ArmLikeFeatures(FewRowsFeatures):
    """A feature map that gets the batch right."""

    def __call__(self, t, s):
        return np.zeros((*np.shape(s)[:-1], 7))


def tracking_task_with(features, **kw):
    return TrackingTask(
        "arm", arm(), features, ARM_SIGN_MATRIX, ARM_STATE_WEIGHTS, np.zeros(2), 5,
        np.zeros((7, 2)), 10, **kw,
    )  # fmt: skip


class ShrinkingStep:
    """A step rule whose update loses entries of θ."""

    uses_noiseless_cost = False

    def init(self):
        return {}

    def update(self, state, theta, gradient, cost_at_theta, evaluate):
        return theta[:3], state, 0.0, None

    def search(self, state, theta, gradient, cost_at_theta):
        return self.update(state, theta, gradient, cost_at_theta, None)
        yield  # a generator that asks for no evaluation (as FixedStep.search)


class StringCosts:
    """A task whose costs are words: its ``costs`` returns strings."""

    requests = (ParameterRollouts,)

    def costs(self, thetas, seed):
        return ["cheap"] * len(thetas)


def wrong_gradient(cost, score, cost_grad):
    """An estimator whose gradient has 3 entries for a θ of 10."""
    return LikelihoodRatio()(cost, score[:, :3], None if cost_grad is None else cost_grad[:, :3])


# -- files ------------------------------------------------------------------------------------
def paths_file(tmp):
    simulate(ou(), [1.0], T, 3, seed=0).save(tmp / "run")
    return tmp / "run.npz"


def truncated_file(tmp):
    data = paths_file(tmp).read_bytes()
    (tmp / "cut.npz").write_bytes(data[: len(data) // 2])
    return tmp / "cut.npz"


def text_file(tmp):
    (tmp / "notes.npz").write_text("not an archive\n")
    return tmp / "notes.npz"


def foreign_zip(tmp):
    with zipfile.ZipFile(tmp / "other.npz", "w") as z:
        z.writestr("readme.txt", "a zip, but not of numpy arrays")
    return tmp / "other.npz"


def paths_entries(**changes):
    entries = {"t": T, "x": np.zeros((3, 11, 1)), "grid": T, "method": np.array("euler")}
    return entries | changes


def paths_file_with(tmp, **changes):
    return write_npz(tmp / "bad", paths_entries(**changes), kind="paths")


def checkpoint_file(tmp):
    return write_npz(tmp / "ck", {"thetas": np.zeros((1, 10))}, kind="checkpoint")


def checkpoint_of_another_task(tmp):
    train(FreeEnergy(), via_point_task(n_rollouts=2), np.zeros(10), max_rollouts=2, seed=0,
          checkpoint=tmp / "ck", step=FixedStep(0.0))  # fmt: skip
    return tmp / "ck"


# -- the command line, in process (the subprocess table is tests/test_cli_errors.py) ---------
class CLIError(Exception):
    """What the CLI printed to stderr when it exited, with its status."""


def cli(*args):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = cli_main(list(args))
        except SystemExit as exc:
            code = exc.code
    if code:
        raise CLIError(f"exit {code}: {err.getvalue().strip()}")


# -- the table ----------------------------------------------------------------------------------
CASES = [
    # fepg.sde
    pytest.param(
        lambda tmp: simulate(ou(), [1.0], T, True, seed=0),
        ValueError,
        r"n_paths must be an int >= 1, got True",
        id="sde-n_paths-bool",
    ),
    pytest.param(
        lambda tmp: simulate(ou(), [1.0], T, 3, seed=-1),
        ValueError,
        r"seed must be an int >= 0, got -1",
        id="sde-seed-negative",
    ),
    pytest.param(
        lambda tmp: simulate(ou(), [1.0], T, 3, seed=1.5),
        TypeError,
        r"seed must be None, an int",
        id="sde-seed-float",
    ),
    pytest.param(
        lambda tmp: simulate(ou(), [1.0], [0.0, 1.0, 0.5], 3),
        ValueError,
        r"t must be strictly increasing",
        id="sde-grid-decreasing",
    ),
    pytest.param(
        lambda tmp: simulate(ou(), [1.0], T, 3, chunk_size=0),
        ValueError,
        r"chunk_size must be an int >= 1",
        id="sde-chunk_size-zero",
    ),
    pytest.param(
        lambda tmp: simulate(
            controlled(), [1.0], T, K, seed=0, policy=lambda t, x: np.zeros((4, 1))
        ),
        ValueError,
        r"policy must return an array of shape \(10, p\), got shape \(4, 1\)",
        id="sde-policy-fewer-rows-than-paths",
    ),
    pytest.param(
        lambda tmp: simulate(
            controlled(),
            [1.0],
            T,
            K,
            seed=0,
            policy=lambda t, x: np.zeros((K, 1 if t < 0.5 else 2)),
        ),
        ValueError,
        r"policy must return an array of shape \(10, 1\), got shape \(10, 2\) "
        r"at step 5",
        id="sde-policy-shape-changes",
    ),
    pytest.param(
        lambda tmp: simulate(
            controlled(), [1.0], T, K, seed=0, policy=lambda t, x: x * (np.nan if t > 0.5 else 1.0)
        ),
        NonFiniteError,
        r"the policy returned NaN or inf",
        id="sde-policy-nan-later",
    ),
    pytest.param(
        lambda tmp: simulate(ou(lambda t, x: np.zeros((4, 1))), [1.0], T, K, seed=0),
        ValueError,
        r"drift must return an array of shape \(10, 1\), got shape \(4, 1\)",
        id="sde-drift-fixed-rows",
    ),
    pytest.param(
        lambda tmp: simulate(ou(lambda t, x: x[:1] if t > 0.5 else -x), [1.0], T, K, seed=0),
        ValueError,
        r"drift must return an array of shape \(10, 1\), got shape \(1, 1\)",
        id="sde-drift-one-row-later",
    ),
    pytest.param(
        lambda tmp: simulate(ou(lambda t, x: x / 0.0), [1.0], T, K, seed=0),
        ValueError,
        r"drift returned NaN or inf at t = 0",
        id="sde-drift-inf-first-call",
    ),
    pytest.param(
        lambda tmp: simulate(
            ou(), [1.0], T, 3, seed=0, accumulate={"c": lambda s: np.ones(3 if s.k == 0 else 2)}
        ),
        ValueError,
        r"accumulate\['c'\] returned shape \(2,\) at step 1",
        id="sde-accumulate-shape-changes",
    ),
    pytest.param(
        lambda tmp: simulate(
            ou(), [1.0], T, 3, seed=0, accumulate={"c": lambda s: np.full(3, np.nan)}
        ),
        ValueError,
        r"accumulate\['c'\] returned NaN or inf",
        id="sde-accumulate-nan",
    ),
    pytest.param(
        lambda tmp: simulate(
            JumpDiffusion(
                lambda t, x: -x,
                np.eye(1),
                PoissonJumps(
                    [50.0],
                    lambda t, x, y: x[:, :, None] * y[:, None],
                    marks=lambda rng, n: np.full(n, np.nan),
                ),
                noise="additive",
            ),
            [1.0],
            T,
            3,
            seed=0,
        ),
        ValueError,
        r"marks sampler returned NaN or inf",
        id="sde-marks-nan",
    ),
    pytest.param(
        lambda tmp: merton_jump_diffusion(0.1, 0.2, 1.0, 0.0, -0.1),
        ValueError,
        r"sigma_j must be finite and >= 0",
        id="sde-merton-sigma-negative",
    ),
    pytest.param(lambda tmp: ou(name=3), TypeError, r"name must be a str", id="sde-model-name"),
    pytest.param(
        lambda tmp: simulate(ou(), [1.0], T, 3, seed=0).noise.coarsen(True),
        ValueError,
        r"factor must be an int >= 1, got True",
        id="sde-coarsen-bool",
    ),
    pytest.param(
        lambda tmp: simulate(
            ou(), [1.0], T, noise=Noise(T, np.full((3, 10, 1), np.nan), np.zeros((3, 10, 0), int))
        ),
        ValueError,
        r"noise\.dW contains NaN or inf",
        id="sde-replayed-noise-nan",
    ),
    pytest.param(
        lambda tmp: simulate(ou(), [1.0], T, 3, seed=0, record_noise="no"),
        ValueError,
        r"record_noise must be True or False, got 'no'",
        id="sde-record-noise-string",
    ),
    # fepg.primitives
    pytest.param(
        lambda tmp: PointAttractor(tau="1"),
        ValueError,
        r"tau must be finite and > 0, got '1'",
        id="primitives-tau-string",
    ),
    pytest.param(
        lambda tmp: PointAttractor(exploration=True),
        ValueError,
        r"exploration must be finite and > 0, got True",
        id="primitives-exploration-bool",
    ),
    pytest.param(
        lambda tmp: gaussian_basis(5, np.nan),
        ValueError,
        r"alpha must be finite and > 0, got nan",
        id="primitives-basis-alpha-nan",
    ),
    pytest.param(
        lambda tmp: gaussian_features(np.ones((3, 1)), np.ones(2), np.ones(2)),
        ValueError,
        r"x must have shape \(K,\)",
        id="primitives-features-2d-phase",
    ),
    pytest.param(
        lambda tmp: PointAttractor(3).F(np.ones((2, 5))),
        ValueError,
        r"x must be a batch of PointAttractor states of shape \(K, 3\), "
        r"got shape \(2, 5\)",
        id="primitives-F-other-states",
    ),
    pytest.param(
        lambda tmp: LimitCycle(overlap="wide"),
        ValueError,
        r"overlap must lie in \(0, 1\), got 'wide'",
        id="primitives-overlap-string",
    ),
    pytest.param(
        lambda tmp: PointAttractor(3).deterministic_states([0.0, np.nan, 1.0]),
        ValueError,
        r"t contains NaN or inf",
        id="primitives-deterministic-grid-nan",
    ),
    # fepg.gradients
    pytest.param(
        lambda tmp: girsanov_score(primitive_paths()[0], primitive_paths(3, 2)[1]),
        ValueError,
        r"paths with n = 5 states.* do not fit the model PointAttractor: "
        r".*shape \(K, 3\)",
        id="gradients-paths-of-another-primitive-n",
    ),
    pytest.param(
        lambda tmp: girsanov_score(primitive_paths()[0], primitive_paths(4)[1]),
        ValueError,
        r"paths with n = 3 states, m = 4 Brownian motions.* do not fit the "
        r"model PointAttractor, which has m = 3",
        id="gradients-paths-of-another-primitive-m",
    ),
    pytest.param(
        lambda tmp: girsanov_score(
            primitive_paths()[0],
            primitive_paths()[1],
            jacobian=lambda t, x, u: np.full((*x.shape, 3), np.nan),
        ),
        ValueError,
        r"jacobian .* returned NaN or inf",
        id="gradients-jacobian-nan",
    ),
    pytest.param(
        lambda tmp: girsanov_score(primitive_paths()[0], "paths.npz"),
        TypeError,
        r"paths must be a Paths",
        id="gradients-paths-not-paths",
    ),
    pytest.param(
        lambda tmp: FreeEnergy(rho=True),
        ValueError,
        r"rho must be finite and > 0, got True",
        id="gradients-rho-bool",
    ),
    pytest.param(
        lambda tmp: likelihood_ratio(["a", "b"], np.ones((2, 2))),
        ValueError,
        r"cost must be an array of floats",
        id="gradients-cost-strings",
    ),
    pytest.param(
        lambda tmp: SignedDerivative(np.eye(2), -np.ones(2), np.eye(2)),
        ValueError,
        r"Q must be positive semi-definite",
        id="gradients-Q-negative",
    ),
    pytest.param(
        lambda tmp: step_costs(
            np.ones((3, 2)), np.ones((4, 2)), np.ones((3, 2)), np.eye(2), np.eye(2)
        ),
        ValueError,
        r"controls must have shape \(3, m\)",
        id="gradients-step-costs-rows",
    ),
    pytest.param(
        lambda tmp: validate_sign_matrix(np.ones((3, 2, 2, 2)), np.eye(2), min_scale=-1),
        ValueError,
        r"min_scale must be finite and > 0",
        id="gradients-min-scale",
    ),
    pytest.param(
        lambda tmp: dominant_sign_matrix(np.full((3, 2, 2, 2), np.nan)),
        ValueError,
        r"jacobians has no finite \(t, h\) entry",
        id="gradients-dominant-all-nan",
    ),
    # fepg.systems
    pytest.param(
        lambda tmp: closed_loop_rollout(arm(), lambda t, s: np.zeros(2), np.zeros(4), 3, seed=-1),
        ValueError,
        r"seed must be an int >= 0, got -1",
        id="systems-rollout-seed",
    ),
    pytest.param(
        lambda tmp: closed_loop_rollout(arm(), lambda t, s: np.zeros(2), np.zeros(4), 3, t0=np.nan),
        ValueError,
        r"t0 must be a finite number, got nan",
        id="systems-rollout-t0-nan",
    ),
    pytest.param(
        lambda tmp: closed_loop_rollout(arm(), lambda t, s: np.zeros((2, 2)), np.zeros((5, 4)), 3),
        ValueError,
        r"policy must return shape \(5, 2\), got shape \(2, 2\)",
        id="systems-rollout-policy-fewer-rows",
    ),
    pytest.param(
        lambda tmp: closed_loop_rollout("arm", lambda t, s: np.zeros(2), np.zeros(4), 3),
        TypeError,
        r"system must be a DiscreteSystem",
        id="systems-rollout-not-a-system",
    ),
    pytest.param(
        lambda tmp: TwoLinkArm(dt=True),
        ValueError,
        r"dt must be finite and > 0, got True",
        id="systems-arm-dt-bool",
    ),
    pytest.param(
        lambda tmp: arm().step(np.nan, np.zeros(4), np.zeros(2)),
        ValueError,
        r"t must be finite, got nan",
        id="systems-step-time-nan",
    ),
    pytest.param(
        lambda tmp: multi_step_jacobians(np.full((3, 2, 2), np.nan), np.ones((3, 2, 1)), 2),
        ValueError,
        r"A contains NaN or inf",
        id="systems-multi-step-nan",
    ),
    pytest.param(
        lambda tmp: riccati_gains(np.ones((3, 2, 2)), np.ones((3, 2, 1)), np.eye(2), -np.eye(1)),
        ValueError,
        r"R must be positive semi-definite",
        id="systems-riccati-R-negative",
    ),
    pytest.param(
        lambda tmp: LissajousPath(amplitudes=(np.nan, 0.6)),
        ValueError,
        r"amplitudes must be a finite number, got nan",
        id="systems-lissajous-nan",
    ),
    pytest.param(
        lambda tmp: JumpToy(pitch_range=(0.0, 0.1, 0.2)),
        ValueError,
        r"pitch_range must be \(lo, hi\)",
        id="systems-jump-toy-range",
    ),
    pytest.param(
        lambda tmp: JumpToy().outcome(np.full((3, 4), 0.05), np.zeros(2)),
        ValueError,
        r"u must be a float or have shape \(3,\)",
        id="systems-jump-toy-u-rows",
    ),
    # fepg.tasks
    pytest.param(
        lambda tmp: primitive_task(t=[0.0, 1.0, 0.5]),
        ValueError,
        r"t must be strictly increasing",
        id="tasks-grid-decreasing",
    ),
    pytest.param(
        lambda tmp: primitive_task(control_weight=-1.0),
        ValueError,
        r"control_weight must be finite and >= 0, got -1.0",
        id="tasks-control-weight",
    ),
    pytest.param(
        lambda tmp: primitive_task(until=99),
        ValueError,
        r"until must be a grid index in \[0, 10\]",
        id="tasks-until-beyond-grid",
    ),
    pytest.param(
        lambda tmp: primitive_task(state_cost=3.0),
        TypeError,
        r"state_cost must be callable",
        id="tasks-state-cost-not-callable",
    ),
    pytest.param(
        lambda tmp: primitive_task(state_cost=lambda p: np.ones((p.n_paths, 1))).rollouts(
            np.zeros(3), 0
        ),
        ValueError,
        r"state_cost must return an array of shape \(10,\), "
        r"got shape \(10, 1\)",
        id="tasks-state-cost-column",
    ),
    pytest.param(
        lambda tmp: primitive_task(metric=lambda p: np.zeros(0)).noiseless_metric(np.zeros(3)),
        ValueError,
        r"metric must return an array of shape \(1,\), got shape \(0,\)",
        id="tasks-metric-empty",
    ),
    pytest.param(
        lambda tmp: primitive_task().rollouts(np.zeros(3), 0, n_rollouts=0),
        ValueError,
        r"n_rollouts must be an int >= 1, got 0",
        id="tasks-rollouts-zero",
    ),
    pytest.param(
        lambda tmp: via_point_task(t_star=np.nan),
        ValueError,
        r"t_star must be a finite number, got nan",
        id="tasks-via-t-star-nan",
    ),
    pytest.param(
        lambda tmp: via_point_task(via_weight=-1.0),
        ValueError,
        r"via_weight must be finite and > 0",
        id="tasks-via-weight-negative",
    ),
    pytest.param(
        lambda tmp: via_point_task(causal="yes"),
        ValueError,
        r"causal must be True or False, got 'yes'",
        id="tasks-via-causal-string",
    ),
    pytest.param(
        lambda tmp: rhythmic_task(periods=0.001),
        ValueError,
        r"periods \* steps_per_period must give at least one step",
        id="tasks-no-step",
    ),
    pytest.param(
        lambda tmp: jump_task(seed=-1),
        ValueError,
        r"seed must be an int >= 0, got -1",
        id="tasks-jump-seed",
    ),
    pytest.param(
        lambda tmp: ParameterRollouts(np.zeros(3)),
        ValueError,
        r"thetas must have shape \(K, P\), K, P >= 1, got shape \(3,\)",
        id="tasks-parameter-rollouts-1d",
    ),
    pytest.param(
        lambda tmp: StepRollouts(np.zeros((2, 3))),
        ValueError,
        r"thetas must have shape \(K, N, P\), all >= 1, got shape \(2, 3\)",
        id="tasks-step-rollouts-2d",
    ),
    pytest.param(
        lambda tmp: NoisyRollouts(np.zeros(3), 0),
        ValueError,
        r"n_rollouts must be an int >= 1, got 0",
        id="tasks-noisy-rollouts-zero",
    ),
    pytest.param(
        lambda tmp: NoiselessCosts(np.array([[0.0, np.nan]])),
        ValueError,
        r"thetas contains NaN or inf",
        id="tasks-noiseless-costs-nan",
    ),
    pytest.param(
        lambda tmp: ParameterRollouts(np.zeros((2, 3))).answer_from(StringCosts(), None),
        TypeError,
        r"StringCosts\.costs must return real numbers of shape \(2,\), got list",
        id="tasks-answer-from-strings",
    ),
    pytest.param(
        lambda tmp: tracking_task_with(FewRowsFeatures()),
        ValueError,
        r"features \(of K = 2 states\) must return an array of shape \(2, 7\), got shape "
        r"\(1, 7\)",
        id="tasks-features-fewer-rows",
    ),
    pytest.param(
        lambda tmp: tracking_task_with(ArmLikeFeatures(), feedforward=lambda t: np.zeros((2, 3))),
        ValueError,
        r"feedforward \(of 2 times\) must return an array of shape \(2, 2\), got shape \(2, 3\)",
        id="tasks-feedforward-shape",
    ),
    # fepg.train
    pytest.param(
        lambda tmp: train(
            FreeEnergy(),
            via_point_task(n_rollouts=2),
            np.zeros(10),
            max_rollouts=2,
            step=ShrinkingStep(),
        ),
        ValueError,
        r"the step rule returned theta of shape \(3,\); theta has shape \(10,\)",
        id="train-step-rule-shrinks-theta",
    ),
    pytest.param(
        lambda tmp: train(
            wrong_gradient,
            via_point_task(n_rollouts=2),
            np.zeros(10),
            max_rollouts=2,
            step=FixedStep(0.1),
        ),
        ValueError,
        r"estimator returned a gradient of shape \(3,\); "
        r"theta has shape \(10,\)",
        id="train-estimator-gradient-shape",
    ),
    pytest.param(
        lambda tmp: train(FreeEnergy(), "via point", np.zeros(10), max_rollouts=2, n_rollouts=2),
        TypeError,
        r"str declares no requests: a task has a class attribute requests",
        id="train-task-not-a-task",
    ),
    pytest.param(
        lambda tmp: train(FreeEnergy(), via_point_task(), np.zeros(10), max_rollouts=2, callback=3),
        TypeError,
        r"callback must be callable",
        id="train-callback",
    ),
    pytest.param(
        lambda tmp: FixedStep(step_size=True),
        ValueError,
        r"step_size must be finite and >= 0, got True",
        id="train-step-size-bool",
    ),
    pytest.param(
        lambda tmp: train(
            FreeEnergy(),
            via_point_task(),
            np.zeros(10),
            max_rollouts=2,
            seed=0,
            checkpoint=tmp / "missing" / "ck",
        ),
        FileNotFoundError,
        r"checkpoint .*ck.npz: the folder .*missing does not exist",
        id="train-checkpoint-folder-missing",
    ),
    pytest.param(
        lambda tmp: train(
            FreeEnergy(),
            via_point_task(p_star=0.5, n_rollouts=2),
            np.zeros(10),
            max_rollouts=4,
            seed=0,
            checkpoint=checkpoint_of_another_task(tmp),
            step=FixedStep(0.0),
        ),
        ValueError,
        r"checkpoint .* another configuration .*task\.settings\.p_star: "
        r"'0\.2' there, '0\.5' here",
        id="train-checkpoint-of-another-task",
    ),
    pytest.param(
        lambda tmp: run_online(
            JumpSignRule(step_size=0.1),
            jump_task(n_train=3, n_test=3),
            np.zeros(5),
            n_steps=3,
            seed="7",
        ),
        TypeError,
        r"seed must be None, an int",
        id="train-jump-seed-string",
    ),
    pytest.param(
        lambda tmp: JumpSignRule.update(np.zeros(5), np.ones(5), True, 0.1),
        ValueError,
        r"outcome must be -1, 0 or 1, got True",
        id="train-jump-outcome-bool",
    ),
    # files
    pytest.param(
        lambda tmp: Paths.load(truncated_file(tmp)),
        FileFormatError,
        r"cut\.npz is not an \.npz archive",
        id="file-truncated",
    ),
    pytest.param(
        lambda tmp: Paths.load(text_file(tmp)),
        FileFormatError,
        r"notes\.npz is not an \.npz archive",
        id="file-text",
    ),
    pytest.param(
        lambda tmp: Paths.load(foreign_zip(tmp)),
        FileFormatError,
        r"other\.npz is not a fepg file",
        id="file-zip-not-npz",
    ),
    pytest.param(
        lambda tmp: train(
            FreeEnergy(),
            via_point_task(),
            np.zeros(10),
            max_rollouts=2,
            seed=0,
            checkpoint=paths_file(tmp),
        ),
        FileFormatError,
        r"run\.npz holds 'fepg/paths/1'; expected 'fepg/checkpoint/1'",
        id="file-paths-loaded-as-checkpoint",
    ),
    pytest.param(
        lambda tmp: Paths.load(checkpoint_file(tmp)),
        FileFormatError,
        r"ck\.npz holds 'fepg/checkpoint/1'; expected 'fepg/paths/1'",
        id="file-checkpoint-loaded-as-paths",
    ),
    pytest.param(
        lambda tmp: Paths.load(paths_file_with(tmp, x=np.zeros((3, 5, 1)))),
        FileFormatError,
        r"bad\.npz: inconsistent Paths: x must have shape \(K, 11, n\)",
        id="file-x-disagrees-with-grid",
    ),
    pytest.param(
        lambda tmp: Paths.load(paths_file_with(tmp, x=np.zeros((3, 11, 1), dtype=int))),
        FileFormatError,
        r"entry 'x' has dtype int64",
        id="file-x-integer",
    ),
    pytest.param(
        lambda tmp: Paths.load(
            paths_file_with(
                tmp,
                **{
                    "noise/dW": np.zeros((3, 10, 1)),
                    "noise/dN": np.zeros((3, 10, 1), dtype=int),
                    "events/path": np.array([7]),
                    "events/step": np.array([0]),
                    "events/counter": np.array([0]),
                    "events/time": np.zeros(1),
                    "events/mark": np.ones(1),
                    "events/w_offset": np.zeros((1, 1)),
                },
            )
        ),
        FileFormatError,
        r"events\.path must lie in \[0, 3\)",
        id="file-event-of-no-path",
    ),
    pytest.param(
        lambda tmp: train(
            FreeEnergy(),
            via_point_task(),
            np.zeros(10),
            max_rollouts=2,
            seed=0,
            checkpoint=checkpoint_file(tmp),
        ),
        FileFormatError,
        r"checkpoint .*ck\.npz is damaged: KeyError\('meta'\)",
        id="file-checkpoint-without-meta",
    ),
    # the command line
    pytest.param(
        lambda tmp: cli("demo", "--seed", "-1"),
        CLIError,
        r"exit 2: fepg demo: error: argument --seed: must be >= 0, got -1 "
        r"\(see 'fepg demo --help'\)$",
        id="cli-seed-negative",
    ),
    pytest.param(
        lambda tmp: cli("demo", "--paths", "1.5"),
        CLIError,
        r"exit 2: .*argument --paths: expected an integer, got '1\.5'",
        id="cli-paths-float",
    ),
    pytest.param(
        lambda tmp: cli("frob"),
        CLIError,
        r"exit 2: .*invalid choice: 'frob'",
        id="cli-unknown-command",
    ),
    pytest.param(
        lambda tmp: cli("demo", "--out", str(paths_file(tmp))),
        CLIError,
        r"exit 2: .*argument --out: .*run\.npz' exists and is not a folder",
        id="cli-out-is-a-file",
    ),
]


@pytest.mark.parametrize(("make", "exc", "match"), CASES)
def test_bad_input_is_refused_by_name(make, exc, match, tmp_path):
    with np.errstate(all="ignore"), pytest.raises(exc, match=match) as info:
        make(tmp_path)
    message = str(info.value)
    assert "\n" not in message, f"the message spans several lines: {message!r}"
    for numpy_words in ("could not broadcast", "operands could not", "matmul:", "index out of"):
        assert numpy_words not in message


def test_the_table_spans_every_layer():
    layers = {case.id.split("-")[0] for case in CASES}
    assert layers == {"sde", "primitives", "gradients", "systems", "tasks", "train", "file", "cli"}
    assert len(CASES) >= 40
