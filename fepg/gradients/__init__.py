"""Policy-gradient estimators (DESIGN.md §3, §4).

- :func:`girsanov_score` / :func:`score_accumulator`: the Radon–Nikodym score of
  a path, from the model's declared linear structure (``theta_jacobian``), a
  user Jacobian, :func:`linear_policy_jacobian` or :func:`casadi_theta_jacobian`.
- :class:`LikelihoodRatio` / :func:`likelihood_ratio`: ∇E[L] with baselines.
- :class:`FreeEnergy` / :func:`free_energy`: risk-sensitive ∇ξ with log-sum-exp
  weights, score centring, ρ normalised by the cost range, ESS.
"""

from ._estimators import (
    FreeEnergy,
    GradientEstimate,
    LikelihoodRatio,
    free_energy,
    likelihood_ratio,
)
from ._score import (
    SingularMeasureError,
    casadi_theta_jacobian,
    girsanov_score,
    linear_policy_jacobian,
    score_accumulator,
    step_score,
)

__all__ = [
    "FreeEnergy",
    "GradientEstimate",
    "LikelihoodRatio",
    "SingularMeasureError",
    "casadi_theta_jacobian",
    "free_energy",
    "girsanov_score",
    "likelihood_ratio",
    "linear_policy_jacobian",
    "score_accumulator",
    "step_score",
]
