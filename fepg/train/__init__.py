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
- Every method of the family behind one protocol (:class:`Method`: ``asks``, ``ask``,
  ``tell``, ``stop``, ``state``, ``load_state``), run by :func:`optimize`: the
  parameter-space :class:`CEM`, :class:`PIBB`, :class:`EpisodicREPS`, :class:`CMAES`
  (needs ``cma``), :class:`ParameterGradient` (PGPE) and :class:`PoWER` (they ask for
  :class:`fepg.tasks.ParameterRollouts`, one rollout per parameter vector); the step-based
  :class:`PI2` (:class:`fepg.tasks.StepRollouts`: per-step parameters, answered with
  per-step costs and the policy's basis); and the action-space gradients,
  :class:`fepg.gradients.FreeEnergy` or :class:`~fepg.gradients.LikelihoodRatio` with a
  step rule (:class:`FixedStep`, :class:`LineSearch`), as :class:`GradientDescent`
  (:class:`fepg.tasks.NoisyRollouts` at θ, and :class:`fepg.tasks.NoiselessCosts` for a
  line search, each counted); :func:`train` is its short form.

The protocols of the systems and feature maps the loops accept are :class:`System` and
:class:`FeatureMap`.
Every closed-loop rollout goes through :func:`fepg.systems.closed_loop_rollout`.
"""

from ._cem import CEM
from ._cmaes import CMAES
from ._gradient_descent import GradientDescent
from ._jump import jump_sign_update, learn_jump
from ._loop import train
from ._method import Method
from ._optimize import optimize
from ._parameter_gradient import ParameterGradient
from ._pgsd import run_episodic, run_online
from ._pi2 import PI2, pi2_weights
from ._pibb import PIBB, pibb_weights
from ._power import PoWER
from ._protocols import FeatureMap, System
from ._reinforce import reinforce_gradient, run_reinforce, run_reinforce_online
from ._reps import EpisodicREPS, reps_weights
from ._result import DivergedError, LearningResult
from ._steps import FixedStep, LineSearch

__all__ = [
    "CEM",
    "CMAES",
    "PI2",
    "PIBB",
    "DivergedError",
    "EpisodicREPS",
    "FeatureMap",
    "FixedStep",
    "GradientDescent",
    "LearningResult",
    "LineSearch",
    "Method",
    "ParameterGradient",
    "PoWER",
    "System",
    "jump_sign_update",
    "learn_jump",
    "optimize",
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
