"""Policy-gradient estimators (DESIGN.md §3, §4).

- :func:`girsanov_score` / :func:`score_accumulator`: the Radon–Nikodym score of
  a path, from the model's declared linear structure (``theta_jacobian``), a
  user Jacobian, :func:`linear_policy_jacobian` or :func:`casadi_theta_jacobian`.
- :class:`LikelihoodRatio` / :func:`likelihood_ratio`: ∇E[L] with baselines.
- :class:`FreeEnergy` / :func:`free_energy`: risk-sensitive ∇ξ with log-sum-exp
  weights, score centring, ρ normalised by the cost range, ESS.
- Policy Gradient with the Signed Derivative (DESIGN.md §6): :func:`validate_sign_matrix`,
  :func:`control_gradients`, :class:`SignedDerivative`, :class:`ModelGradient` (the true
  gradient from exact Jacobians), :class:`ArmFeatures`, :func:`run_online`,
  :func:`run_episodic`; the car's :class:`CarFeatures` and :class:`ControlCost`.
"""

from ._arm_features import ARM_SIGN_MATRIX, ARM_STATE_WEIGHTS, ARM_TERMS, ArmFeatures
from ._car_features import CAR_FEATURE_NAMES, CAR_SIGN_MATRIX, CAR_STATE_WEIGHTS, CarFeatures
from ._control_costs import ControlCost
from ._estimators import (
    FreeEnergy,
    GradientEstimate,
    LikelihoodRatio,
    free_energy,
    likelihood_ratio,
)
from ._jump_sign import JumpRecord, jump_sign_update, learn_jump
from ._pgsd_loops import LearningRecord, rollout_policy, run_episodic, run_online
from ._reinforce import (
    ReinforceRecord,
    reinforce_estimate,
    reinforce_gradient,
    run_reinforce,
    run_reinforce_online,
)
from ._score import (
    SingularMeasureError,
    casadi_theta_jacobian,
    girsanov_score,
    linear_policy_jacobian,
    score_accumulator,
    step_score,
)
from ._signed import (
    ModelGradient,
    SignedDerivative,
    SignValidation,
    apply_mask,
    check_mask,
    check_sign_matrix,
    control_gradients,
    dominant_sign_matrix,
    policy_gradient,
    step_costs,
    validate_sign_matrix,
)

__all__ = [
    "ARM_SIGN_MATRIX",
    "ARM_STATE_WEIGHTS",
    "ARM_TERMS",
    "CAR_FEATURE_NAMES",
    "CAR_SIGN_MATRIX",
    "CAR_STATE_WEIGHTS",
    "ArmFeatures",
    "CarFeatures",
    "ControlCost",
    "FreeEnergy",
    "GradientEstimate",
    "JumpRecord",
    "LearningRecord",
    "LikelihoodRatio",
    "ModelGradient",
    "ReinforceRecord",
    "SignValidation",
    "SignedDerivative",
    "SingularMeasureError",
    "apply_mask",
    "casadi_theta_jacobian",
    "check_mask",
    "check_sign_matrix",
    "control_gradients",
    "dominant_sign_matrix",
    "free_energy",
    "girsanov_score",
    "jump_sign_update",
    "learn_jump",
    "likelihood_ratio",
    "linear_policy_jacobian",
    "policy_gradient",
    "reinforce_estimate",
    "reinforce_gradient",
    "rollout_policy",
    "run_episodic",
    "run_online",
    "run_reinforce",
    "run_reinforce_online",
    "score_accumulator",
    "step_costs",
    "step_score",
    "validate_sign_matrix",
]
