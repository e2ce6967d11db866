"""Every loop that moves θ, and the one result type they share (:class:`LearningResult`).

- :func:`train`: rollout batches of a :class:`fepg.tasks.PrimitiveTask` turned into a
  gradient by any estimator (:class:`fepg.gradients.FreeEnergy`,
  :class:`~fepg.gradients.LikelihoodRatio`), then a step rule (:class:`FixedStep`,
  :class:`LineSearch`); resumable checkpoints.
- PGSD and the true gradient on a :class:`fepg.tasks.TrackingTask`: :func:`run_online`
  (receding horizon along one trajectory; resumable checkpoints, mid-trajectory) and
  :func:`run_episodic`.
- Parameter-space REINFORCE on a tracking task: :func:`reinforce_gradient`,
  :func:`run_reinforce` (with or without resets) and :func:`run_reinforce_online`.
- The quadruped jump's H = 1 sign rule: :func:`jump_sign_update`, :func:`learn_jump`
  (resumable checkpoints).
- Every method of the family on one ask/tell interface, run by :func:`optimize`: the
  parameter-space :class:`CEM`, :class:`PIBB`, :class:`EpisodicREPS`, :class:`CMAES`
  (needs ``cma``), :class:`ParameterGradient` (PGPE) and :class:`PoWER` (:class:`AskTell`:
  ask for K parameter vectors, one rollout each); the step-based :class:`PI2` (per-step
  parameters and costs; :func:`optimize_steps` is the same loop); and the action-space
  gradients, :class:`fepg.gradients.FreeEnergy` or :class:`~fepg.gradients.LikelihoodRatio`
  with a step rule, as :class:`GradientDescent` (ask for K noisy rollouts at θ, and for a
  line search's noiseless costs, each counted: :class:`Rollouts`).

The protocols of what the loops accept (system, feature map, task, step rule) are
:class:`System`, :class:`FeatureMap`, :class:`RolloutTask` and :class:`StepRule`.
Every closed-loop rollout goes through :func:`fepg.systems.closed_loop_rollout`.
"""

from ._ask_tell import COVARIANCES, AskTell
from ._cem import CEM
from ._cmaes import CMAES
from ._gradient_descent import REQUEST_KINDS, GradientDescent, Rollouts
from ._jump import jump_sign_update, learn_jump
from ._loop import FixedStep, LineSearch, train
from ._optimize import CostTask, optimize
from ._parameter_gradient import ParameterGradient
from ._pgsd import run_episodic, run_online
from ._pi2 import PI2, optimize_steps, pi2_weights
from ._pibb import PIBB, PIBB_COVARIANCE_UPDATES, pibb_weights
from ._power import POWER_STD_UPDATES, PoWER
from ._protocols import Estimator, FeatureMap, RolloutTask, StepRule, System
from ._reinforce import reinforce_gradient, run_reinforce, run_reinforce_online
from ._reps import EpisodicREPS, reps_weights
from ._result import LearningResult

__all__ = [
    "CEM",
    "CMAES",
    "COVARIANCES",
    "PI2",
    "PIBB",
    "PIBB_COVARIANCE_UPDATES",
    "POWER_STD_UPDATES",
    "REQUEST_KINDS",
    "AskTell",
    "CostTask",
    "EpisodicREPS",
    "Estimator",
    "FeatureMap",
    "FixedStep",
    "GradientDescent",
    "LearningResult",
    "LineSearch",
    "ParameterGradient",
    "PoWER",
    "RolloutTask",
    "Rollouts",
    "StepRule",
    "System",
    "jump_sign_update",
    "learn_jump",
    "optimize",
    "optimize_steps",
    "pi2_weights",
    "pibb_weights",
    "reinforce_gradient",
    "reps_weights",
    "run_episodic",
    "run_online",
    "run_reinforce",
    "run_reinforce_online",
    "train",
]
