"""fepg: continuous-time stochastic control and policy search.

Subpackages, each importing only those above it::

    fepg.sde          dx = F dt + C dw + h dP for K paths at once, every increment kept
                      simulate, JumpDiffusion, PoissonJumps, Paths, Noise, root_seed;
                      fepg.sde.checks (shared argument checks), fepg.sde.examples
    fepg.primitives   movement primitives as controlled SDEs, linear in θ
                      PointAttractor, LimitCycle, gaussian_features, von_mises_features
    fepg.systems      CasADi models with exact Jacobians, LQR, the one closed-loop rollout
                      TwoLinkArm, RCCar, JumpToy, multi_step_jacobians, tracking_lqr,
                      iterative_lqr, closed_loop_rollout
    fepg.gradients    estimators: data in, GradientEstimate out
                      girsanov_score, LikelihoodRatio, FreeEnergy, parameter_noise_score,
                      SignedDerivative, ModelGradient, validate_sign_matrix
    fepg.tasks        ready problems
                      via_point_task, rhythmic_task, arm_tracking, car_tracking, jump_task
    fepg.train        every method that moves θ, two loops, one LearningResult
                      optimize (CEM, PIBB, CMAES, PI2, GradientDescent, ...), train,
                      run_online (RecedingHorizon, Reinforce, JumpSignRule, ...)
    fepg.plot         figures of paths, primitives, sign validation and learning curves
    fepg.cli          the ``fepg`` command

Conventions (names, argument order, shapes) are in ``CONTRIBUTING.md``.
"""

__all__ = ["__version__"]

__version__ = "0.1.0"
