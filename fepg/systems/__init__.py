"""CasADi models with exact Jacobians, LQR, and the closed-loop rollout.

Each system is a discrete-time map ``s_{k+1} = T(s_k, u_k, ξ_k; ρ(t_k))`` with
explicit standard normal noise ξ, ``step(t, s, u, xi)``, and the continuous-time SDE it
discretises (:meth:`DiscreteSystem.sde`, a :class:`fepg.sde.JumpDiffusion`). CasADi gives
the exact one-step Jacobians ``A_k = ∂s_{k+1}/∂s_k``, ``B_k = ∂s_{k+1}/∂u_k``
along any trajectory in one call; :func:`multi_step_jacobians` chains them into
the ``∂s_{t'}/∂u_t`` of the signed-derivative policy gradient (PGSD paper §IV).
:func:`tracking_lqr` and :func:`iterative_lqr` give time-varying LQR controllers, and
:func:`closed_loop_rollout` runs any feedback ``policy(t, s)`` on a system (every loop of
:mod:`fepg.train` uses it, so they all draw noise the same way). :class:`JumpToy` is the
quadruped-jump model of the PGSD paper's §IV-C.

A user's own model: :func:`casadi_system` builds a :class:`DiscreteSystem` from CasADi
expressions of the drift F and diffusion G (Euler or semi-implicit step, exact
Jacobians), and :func:`check_system` says which member of the :class:`System` protocol
a hand-written class lacks or gets wrong.

>>> import numpy as np
>>> from fepg.systems import LissajousPath, TwoLinkArm, joint_reference
>>> arm = TwoLinkArm()
>>> ref = joint_reference(arm, LissajousPath(), arm.dt * np.arange(500))  # doctest: +SKIP
>>> A, B = arm.jacobians(ref.states, arm.inverse_dynamics(ref.q, ref.qd, ref.qdd))  # doctest: +SKIP

This layer imports only :mod:`fepg.sde`.
"""

from ._arm import ELBOWS, ArmParameters, TwoLinkArm
from ._car import CarParameters, RCCar
from ._discrete import INTEGRATORS, DiscreteSystem
from ._from_casadi import casadi_system
from ._jacobians import multi_step_jacobians
from ._jump_toy import (
    JUMP_FLIPPED,
    JUMP_SHORT,
    JUMP_STATE_NAMES,
    JUMP_SUCCESS,
    JumpToy,
)
from ._lqr import (
    IterativeLQR,
    TrackingLQR,
    iterative_lqr,
    riccati_gains,
    tracking_lqr,
)
from ._protocol import System, check_system
from ._reference import JointReference, LissajousPath, joint_reference
from ._rollout import Policy, Trajectory, closed_loop_rollout
from ._track import FigureEightTrack

__all__ = [
    "ELBOWS",
    "INTEGRATORS",
    "JUMP_FLIPPED",
    "JUMP_SHORT",
    "JUMP_STATE_NAMES",
    "JUMP_SUCCESS",
    "ArmParameters",
    "CarParameters",
    "DiscreteSystem",
    "FigureEightTrack",
    "IterativeLQR",
    "JointReference",
    "JumpToy",
    "LissajousPath",
    "Policy",
    "RCCar",
    "System",
    "TrackingLQR",
    "Trajectory",
    "TwoLinkArm",
    "casadi_system",
    "check_system",
    "closed_loop_rollout",
    "iterative_lqr",
    "joint_reference",
    "multi_step_jacobians",
    "riccati_gains",
    "tracking_lqr",
]
