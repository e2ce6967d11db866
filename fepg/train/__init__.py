"""Every method that moves θ, the two loops that run them, and their one result type.

- The episodic loop :func:`optimize` runs any :class:`Method` (``asks``, ``ask``,
  ``tell``, ``stop``, ``state``, ``load_state``): the parameter-space :class:`CEM`,
  :class:`PIBB`, :class:`EpisodicREPS`, :class:`CMAES` (needs ``cma``),
  :class:`ParameterGradient` (PGPE, REINFORCE over episodes) and :class:`PoWER`, which ask
  for :class:`fepg.tasks.ParameterRollouts` (one rollout per parameter vector); the
  step-based :class:`PI2` (:class:`fepg.tasks.StepRollouts`: per-step parameters, answered
  with per-step costs and the policy's basis); and the action-space gradients,
  :class:`fepg.gradients.FreeEnergy` or :class:`~fepg.gradients.LikelihoodRatio` with a
  step rule (:class:`FixedStep`, :class:`LineSearch`), as :class:`GradientDescent`
  (:class:`fepg.tasks.NoisyRollouts` at θ and, for a line search,
  :class:`fepg.tasks.NoiselessCosts`, each counted). :func:`train` is its short form.
- The streaming loop :func:`run_online` runs any :class:`Learner` along one stream of
  experience from one generator: PGSD and the true gradient along one trajectory
  (:class:`RecedingHorizon`) or one update per episode (:class:`EpisodeGradient`);
  parameter-space REINFORCE with or without resets to the ongoing trajectory
  (:class:`Reinforce`; one estimate: :func:`reinforce_gradient`) and along the
  trajectory itself (:class:`OnlineReinforce`); the quadruped jump's H = 1 sign rule
  (:class:`JumpSignRule`).

Both loops take ``seed``, ``callback(update, theta, record)``, ``checkpoint`` and
``progress`` and return a :class:`LearningResult` (``stopped`` says why it ended; a
divergence raises :class:`DivergedError`, which carries the run so far). Every
closed-loop rollout goes through :func:`fepg.systems.closed_loop_rollout`.
"""

from ._cem import CEM
from ._cmaes import CMAES
from ._gradient_descent import GradientDescent
from ._jump import JumpSignRule
from ._loop import train
from ._method import Method
from ._online import Learner, run_online
from ._optimize import optimize
from ._parameter_gradient import ParameterGradient
from ._pgsd import EpisodeGradient, RecedingHorizon
from ._pi2 import PI2
from ._pibb import PIBB
from ._power import PoWER
from ._reinforce import OnlineReinforce, Reinforce, reinforce_gradient
from ._reps import EpisodicREPS
from ._result import DivergedError, LearningResult
from ._steps import FixedStep, LineSearch

__all__ = [
    "CEM",
    "CMAES",
    "PI2",
    "PIBB",
    "DivergedError",
    "EpisodeGradient",
    "EpisodicREPS",
    "FixedStep",
    "GradientDescent",
    "JumpSignRule",
    "Learner",
    "LearningResult",
    "LineSearch",
    "Method",
    "OnlineReinforce",
    "ParameterGradient",
    "PoWER",
    "RecedingHorizon",
    "Reinforce",
    "optimize",
    "reinforce_gradient",
    "run_online",
    "train",
]
