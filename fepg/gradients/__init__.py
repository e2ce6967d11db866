"""Policy-gradient estimators: data in (costs, scores, Jacobians), a :class:`GradientEstimate` out.

Nothing here rolls anything out or moves θ (that is :mod:`fepg.train`); this layer
imports nothing of fepg but :mod:`fepg.sde`.

- Scores (the free-energy paper's Lemma 1): :func:`girsanov_score` /
  :func:`score_accumulator`, the Radon–Nikodym score of a path, from the model's declared
  linear structure (``theta_jacobian``), a user Jacobian, :func:`linear_policy_jacobian` or
  :func:`casadi_theta_jacobian`; :func:`parameter_noise_score` (ε/σ) for parameter noise.
- Likelihood-ratio family: :class:`LikelihoodRatio` (REINFORCE with either score and
  the baselines of :data:`BASELINES`) and :class:`FreeEnergy` (the free-energy paper's
  Lemma 2 and Theorem 1: the risk-sensitive gradient with log-sum-exp weights, score
  centring, ESS).
- The rest of the policy-search family: :class:`CentralDifferences`
  (with :func:`central_difference_points` and :func:`central_difference_seeds` for common
  random numbers), :class:`GPOMDP` (costs to come, per-step baselines),
  :class:`NaturalGradient` (damped F̂⁻¹ĝ, :func:`fisher_information`),
  :class:`EpisodicNAC` (eNAC regression) and :class:`PGPE` (parameter-space exploration,
  :func:`pgpe_parameters`).
- Signed derivative (Kolter & Ng 2009): :class:`SignedDerivative` (PGSD),
  :class:`ModelGradient` (the true gradient from exact Jacobians), the pure
  :func:`control_gradients` / :func:`policy_gradient`, the quadratic :func:`step_costs`; and
  the validation of a sign matrix against exact Jacobians, :func:`validate_sign_matrix`.
"""

from ._enac import EpisodicNAC
from ._estimators import (
    BASELINES,
    FreeEnergy,
    GradientEstimate,
    LikelihoodRatio,
    free_energy,
    likelihood_ratio,
    parameter_noise_score,
)
from ._finite_differences import (
    CentralDifferences,
    central_difference_points,
    central_difference_seeds,
)
from ._gpomdp import GPOMDP, GPOMDP_BASELINES
from ._natural import NaturalGradient, fisher_information
from ._pgpe import PGPE, PGPE_BASELINES, pgpe_parameters
from ._score import (
    SingularMeasureError,
    casadi_theta_jacobian,
    girsanov_score,
    linear_policy_jacobian,
    score_accumulator,
)
from ._sign_validation import SignValidation, dominant_sign_matrix, validate_sign_matrix
from ._signed import (
    ModelGradient,
    SignedDerivative,
    check_sign_matrix,
    control_gradients,
    policy_gradient,
    step_costs,
)

__all__ = [
    "BASELINES",
    "GPOMDP",
    "GPOMDP_BASELINES",
    "PGPE",
    "PGPE_BASELINES",
    "CentralDifferences",
    "EpisodicNAC",
    "FreeEnergy",
    "GradientEstimate",
    "LikelihoodRatio",
    "ModelGradient",
    "NaturalGradient",
    "SignValidation",
    "SignedDerivative",
    "SingularMeasureError",
    "casadi_theta_jacobian",
    "central_difference_points",
    "central_difference_seeds",
    "check_sign_matrix",
    "control_gradients",
    "dominant_sign_matrix",
    "fisher_information",
    "free_energy",
    "girsanov_score",
    "likelihood_ratio",
    "linear_policy_jacobian",
    "parameter_noise_score",
    "pgpe_parameters",
    "policy_gradient",
    "score_accumulator",
    "step_costs",
    "validate_sign_matrix",
]
