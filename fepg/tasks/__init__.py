"""Ready problems: a model, a cost and a start, one file each.

- Movement primitives (the free-energy paper): :func:`via_point_task` (a point
  attractor through a via point) and :func:`rhythmic_task` (a limit cycle tracking a
  sinusoid), both :class:`PrimitiveTask`, whose :meth:`~PrimitiveTask.rollouts` give
  the :class:`Batch` (costs, Girsanov scores) the estimators take.
- Tracking with a linear policy (the PGSD paper): :func:`arm_tracking` (two-link arm,
  :class:`ArmFeatures`) and :func:`car_tracking` (RC car, :class:`CarFeatures`,
  :class:`ControlCost`), both :class:`TrackingTask`; :func:`episodic_tracking`
  (:class:`EpisodicTracking`) gives their episodes to the episodic methods.
- What a learning method asks a task for: :class:`ParameterRollouts`,
  :class:`StepRollouts` (answered with :class:`StepCosts`), :class:`NoisyRollouts` (answered
  with a :class:`Batch`) and :class:`NoiselessCosts`; a task lists those it answers in
  its ``requests``.
- The quadruped jump: :func:`jump_task` (:class:`JumpTask`) on the jump toy.
- A scalar discounted linear-quadratic problem with closed forms (J, ∇J, k*, the
  Fisher information, the Gaussian-smoothed J): :func:`linear_quadratic_task`
  (:class:`LinearQuadraticTask`, rollouts :class:`LinearQuadraticRollouts`, recorded
  draws :class:`LinearQuadraticNoise`), the test bed of the policy-search family.
- The user's own problem: :class:`SDETask` makes a task of any controlled SDE (a
  :class:`fepg.sde.JumpDiffusion` with ``drift(t, x, u)``), a parametrised policy and a
  cost, for the gradients and the parameter-space methods alike.

This layer imports :mod:`fepg.sde`, :mod:`fepg.primitives`, :mod:`fepg.systems` and
:mod:`fepg.gradients`, never :mod:`fepg.train`.
"""

from ._arm import (
    ARM_SIGN_MATRIX,
    ARM_STARTS,
    ARM_STATE_WEIGHTS,
    ARM_TERMS,
    ArmFeatures,
    arm_tracking,
)
from ._car import CAR_FEATURE_NAMES, CAR_SIGN_MATRIX, CAR_STATE_WEIGHTS, CarFeatures, car_tracking
from ._control_costs import ControlCost
from ._episodes import EpisodicTracking, episodic_tracking
from ._feature_map import FeatureMap, check_feature_map
from ._jump import JumpTask, jump_success_rate, jump_task
from ._linear_quadratic import LinearQuadraticTask, linear_quadratic_task
from ._linear_quadratic_data import LinearQuadraticNoise, LinearQuadraticRollouts
from ._optimum import Optimum
from ._primitive_task import Batch, PrimitiveTask
from ._requests import (
    REQUEST_TYPES,
    NoiselessCosts,
    NoisyRollouts,
    ParameterRollouts,
    Request,
    StepCosts,
    StepRollouts,
    answered_requests,
)
from ._rhythmic import rhythmic_task
from ._sde_task import SDETask
from ._tracking import TrackingTask
from ._via_point import via_point_task

__all__ = [
    "ARM_SIGN_MATRIX",
    "ARM_STARTS",
    "ARM_STATE_WEIGHTS",
    "ARM_TERMS",
    "CAR_FEATURE_NAMES",
    "CAR_SIGN_MATRIX",
    "CAR_STATE_WEIGHTS",
    "REQUEST_TYPES",
    "ArmFeatures",
    "Batch",
    "CarFeatures",
    "ControlCost",
    "EpisodicTracking",
    "FeatureMap",
    "JumpTask",
    "LinearQuadraticNoise",
    "LinearQuadraticRollouts",
    "LinearQuadraticTask",
    "NoiselessCosts",
    "NoisyRollouts",
    "Optimum",
    "ParameterRollouts",
    "PrimitiveTask",
    "Request",
    "SDETask",
    "StepCosts",
    "StepRollouts",
    "TrackingTask",
    "answered_requests",
    "arm_tracking",
    "car_tracking",
    "check_feature_map",
    "episodic_tracking",
    "jump_success_rate",
    "jump_task",
    "linear_quadratic_task",
    "rhythmic_task",
    "via_point_task",
]
