r"""A task from any controlled SDE: a user's model, a parametrised policy and a cost.

:class:`SDETask` makes a task of a controlled jump diffusion (a :class:`fepg.sde.JumpDiffusion`
whose drift takes a control, ``drift(t, x, u)``), a policy u = π_θ(t, x) and a cost of the
states, so that every episodic method of :mod:`fepg.train` runs on it through
``optimize(method, task, ...)``: the likelihood-ratio and free-energy gradients
(``GradientDescent``, which asks for noisy rollouts at θ with their Girsanov scores) and the
parameter-space methods (PI^BB, CEM, CMA-ES, REPS, PoWER, PGPE, which ask for one rollout per
sampled θ).

The mathematics, and why the task is built this way:

- **Exploration in the control channel.** A drift affine in the control, F(t, x, u) =
  f(t, x) + B(t, x) u, is driven by u = π_θ(t, x) + ε with white noise ε dt = L dW_e, W_e a
  Brownian motion of its own (p components, independent of the model's w). The noisy
  rollouts are then the SDE

      dx = F(t, x, π_θ(t, x)) dt + [C(t, x), B(t, x) L] d(w, w_e) + h dP,

  in which θ moves only the drift, by J_θF = B ∂π/∂θ. For L invertible every column of
  J_θF lies in the range of B L, so the Girsanov score
  s = Σ_k (J_θF_k)ᵀ (C̃_k C̃_kᵀ)⁺ C̃_k ΔW̃_k of the combined noise C̃ = [C, B L] exists
  (:func:`fepg.gradients.score_accumulator`), whatever noise the model has of its own. Under
  Euler–Maruyama this is the score of the discrete transition density, so the estimators
  are unbiased for the simulated chain; the step is the same as holding the control
  π_θ(t_k, x_k) + ε_k over step k with ε_k ~ N(0, L Lᵀ / Δt_k). White noise in the control
  has no continuous-time meaning for a drift that is not affine in u (and its noise matrix
  B would then depend on θ), so exploration > 0 needs an affine drift: it is checked at the
  start state, and refused otherwise.
- **No exploration (exploration = 0).** The score then comes from the model's own noise
  C, and exists only where the columns of J_θF = (∂F/∂u) ∂π/∂θ lie in the range of C. The
  task checks this at the start state and refuses with
  :class:`~fepg.gradients.SingularMeasureError` when they do not (the path measures are
  then singular: no likelihood-ratio gradient exists); later steps are checked by the
  score itself, which raises the same error. Here the drift may be any function of u when
  ``control_jacobian`` (∂F/∂u) is given.
- **Parameter-space rollouts.** :meth:`SDETask.costs` rolls each θ_i out once with the
  model's own noise (and jumps) but without the exploration: these methods explore by
  sampling θ. The answer is noisy (:class:`ParameterRollouts` is a noisy request: the loop
  hands it a fresh seed); row i draws the noise of path i of
  ``simulate(..., n_paths=K, seed=seed)``, so the rows of one call share common random
  numbers whatever θ they hold. For a model without noise of its own they are
  deterministic. The K rollouts are one ``simulate`` call: the state is augmented with θ
  (dθ = 0), so every path carries its own θ, in any chunk and on any executor.
- **Noiseless rollouts.** :meth:`SDETask.noiseless_cost` is the deterministic Euler chain
  x_{k+1} = x_k + F(t_k, x_k, π_θ(t_k, x_k)) Δt_k: the model's noise, its jumps and the
  exploration off.
- **The cost sees the states only.** ``cost(paths)`` gets the states (``paths.x``, no
  controls, no noise). A cost of the controls u_k = π_θ(t_k, x_k) depends on θ besides
  through the path, and the estimators need that dependence, ∇_θL, explicitly: it is
  ``control_weight`` R, the cost Σ_k ½ u_kᵀ R u_k Δt_k of the policy's control (the
  exploration's white noise has no finite energy and is not charged), whose
  ∇_θL = Σ_k Δt_k (∂π/∂θ)ᵀ R u_k the task supplies in ``Batch.cost_grad``.

The three answers optimise related but different objectives: the gradient methods descend
E[L] under the model's noise and the exploration, the parameter-space methods E[L] under
the model's noise alone (smoothed by their own sampling of θ); the monitoring curve of
:func:`fepg.train.optimize` is the noiseless cost.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Executor
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.gradients import SingularMeasureError, score_accumulator
from fepg.sde import JumpDiffusion, Paths, PoissonJumps, SeedLike, Step, simulate
from fepg.sde.checks import (
    count,
    finite_array,
    output_array,
    parameters,
    time_grid,
)
from fepg.sde.checks import seed as check_seed
from fepg.sde.executors import check_executor

from ._grid_task import GridTask
from ._primitive_task import Batch
from ._requests import NoiselessCosts, NoisyRollouts, ParameterRollouts
from ._sde_model import (
    AugmentedDiffusion,
    AugmentedDrift,
    ControlChannel,
    ControlCostGradient,
    ControlCostRate,
    Controls,
    DriftJacobian,
    JumpAmplitude,
    MarkedJumpAmplitude,
    callable_name,
    control_weight_matrix,
    exploration_matrix,
)

__all__ = ["SDETask"]

Features = Callable[[float, NDArray[np.float64]], ArrayLike]
PolicyFn = Callable[[float, NDArray[np.float64], NDArray[np.float64]], ArrayLike]
PathCost = Callable[[Paths], ArrayLike]

_AFFINE_TOL = 1e-7
"""Relative residual of F(t, x, u) − F(t, x, 0) − B u above which a drift is not affine in u."""

_PROBE_ROWS = 3
"""Rows of the start-state batch every user callable is first called on (a callable that
ignores K is then caught: its output has the wrong number of rows)."""


class SDETask(GridTask):
    r"""A controlled SDE, a parametrised policy and a cost, as a task for every episodic method.

    The model's state x (n,) is driven by u = π_θ(t, x) (p,), with θ of P parameters; see
    the module docstring for the exploration, the noise of each answer and why.

    Parameters
    ----------
    model : JumpDiffusion
        The controlled SDE: ``drift(t, x, u)`` with x (K, n), u (K, p), returning (K, n);
        any diffusion form and jumps (their rates and sizes must not depend on θ).
    x0 : array_like, shape (n,)
        The start state of every rollout.
    t : array_like, shape (N+1,)
        The time grid of every rollout (Euler–Maruyama, the scheme whose transition
        density the score is).
    cost : callable
        ``cost(paths) -> (K,)``: the state cost of K rollouts, from ``paths.x``
        (K, N+1, n) and ``paths.t`` (N+1,) (the paths carry no controls and no noise: a
        cost of the controls is ``control_weight``).
    features : callable, optional
        ``features(t, x) -> Φ (K, p, P)`` of the linear policy u = Φ(t, x) θ (then
        ∂π/∂θ = Φ). Give either ``features`` or ``policy``.
    policy : callable, optional
        ``policy(t, x, theta) -> u (K, p)``, with ``theta`` (K, P) (a row per path): any
        policy, with its Jacobian ``policy_jacobian``.
    policy_jacobian : callable, optional
        ``policy_jacobian(t, x, theta) -> ∂π/∂θ (K, p, P)``, for ``policy``. Without it the
        task has no score: it answers the parameter-space requests only.
    theta0 : array_like, shape (P,), optional
        The start θ₀ (``task.theta0``); zeros by default with ``features``, required with
        ``policy`` (it gives P).
    exploration : float or array_like, shape (p,) or (p, p)
        The exploration ε dt = L dW_e of the noisy rollouts in the control channel: σ
        (L = σ I), stds (p,) (L diagonal) or L itself; 0 (default): none, the score then
        comes from the model's own noise. Not used by :meth:`costs` or the noiseless cost.
    control_weight : float or array_like, shape (p,) or (p, p)
        R >= 0 of the control cost Σ_k ½ u_kᵀ R u_k Δt_k, u_k = π_θ(t_k, x_k), added to
        ``cost``; r means r I, a vector the diagonal.
    control_jacobian : callable, optional
        ``control_jacobian(t, x, u) -> ∂F/∂u (K, n, p)``; default the exact differences
        F(t, x, e_j) − F(t, x, 0) of a drift affine in u (checked affine at the start
        state; the drift is then also called on (p + 1) K stacked rows). With
        exploration = 0 it lets the drift be any function of u.
    n_rollouts : int
        K >= 2, the rollouts of :meth:`rollouts` by default.
    metric : callable, optional
        ``metric(paths) -> (K,)``, a task-specific error for reports (from the states, as
        ``cost``); the state cost by default.
    name : str
        Used in messages and the checkpoint fingerprint.

    Attributes
    ----------
    model : JumpDiffusion
    t : ndarray, shape (N+1,)
    x0 : ndarray, shape (n,)
    exploration : ndarray, shape (p, p)
        L (zeros without exploration).
    control_weight : ndarray, shape (p, p)
        R (zeros without a control cost).
    n_rollouts : int
    name : str

    Raises
    ------
    TypeError
        A model whose drift takes no control, a callable that is not one.
    ValueError
        An argument of the wrong shape or value (named, with the shape expected and given),
        a callable that returns the wrong shape at the start state, a drift that is not
        affine in u where an affine one is needed.
    SingularMeasureError
        The Girsanov score does not exist at the start state: J_θF leaves the range of
        the noise of the noisy rollouts (the model's and the exploration's).

    Notes
    -----
    Every user callable is first called at construction, on a batch of copies of ``x0``
    at ``t[0]`` with θ₀ (shapes checked, NaN refused), and the noiseless rollout at θ₀ is
    run once to check ``cost`` and ``metric``; during runs they get O(1) shape checks per
    step and :func:`fepg.sde.simulate` reports a NaN state naming the step.

    Examples
    --------
    >>> import numpy as np
    >>> from fepg.sde import JumpDiffusion
    >>> from fepg.tasks import SDETask
    >>> model = JumpDiffusion(lambda t, x, u: 0.5 * x + u, np.array([[0.2]]), noise="additive")
    >>> task = SDETask(model, [1.0], np.linspace(0, 1, 51),
    ...                lambda paths: paths.x[:, -1, 0] ** 2,
    ...                features=lambda t, x: x[:, None, :], exploration=0.5)
    >>> task.rollouts([-1.0], seed=0, n_rollouts=8).score.shape
    (8, 1)
    """

    def __init__(
        self,
        model: JumpDiffusion,
        x0: ArrayLike,
        t: ArrayLike,
        cost: PathCost,
        *,
        features: Features | None = None,
        policy: PolicyFn | None = None,
        policy_jacobian: PolicyFn | None = None,
        theta0: ArrayLike | None = None,
        exploration: ArrayLike = 0.0,
        control_weight: ArrayLike = 0.0,
        control_jacobian: Callable[..., ArrayLike] | None = None,
        n_rollouts: int = 10,
        metric: PathCost | None = None,
        name: str = "sde",
    ) -> None:
        if not isinstance(name, str):
            raise TypeError(f"name must be a str, got {type(name).__name__}")
        self.name = name
        if not isinstance(model, JumpDiffusion):
            raise TypeError(f"model must be a fepg.sde.JumpDiffusion, got {type(model).__name__}")
        if not model.takes_control:
            raise TypeError(
                f"{name}: the drift of model {model.name!r} takes only (t, x); a task needs a "
                "controlled SDE whose drift takes the control, drift(t, x, u)"
            )
        self.model = model
        x = finite_array(x0, "x0")
        if x.ndim != 1 or x.size < 1:
            raise ValueError(f"x0 must have shape (n,), n >= 1, got shape {x.shape}")
        self.x0, self.t = x, time_grid(t, "t")
        for label, fn in (("cost", cost), ("metric", metric)):
            if not (callable(fn) or (label == "metric" and fn is None)):
                raise TypeError(f"{label} must be callable (paths) -> (K,), got {fn!r}")
        self.cost, self.metric = cost, metric
        for label, fn in (("features", features), ("policy", policy),
                          ("policy_jacobian", policy_jacobian),
                          ("control_jacobian", control_jacobian)):  # fmt: skip
            if fn is not None and not callable(fn):
                raise TypeError(f"{label} must be callable, got {type(fn).__name__}")
        if (features is None) == (policy is None):
            raise TypeError(
                "give either features=(t, x) -> (K, p, P) (the linear policy u = Φ θ) or "
                "policy=(t, x, theta) -> (K, p) with policy_jacobian, not "
                + ("both" if features is not None else "neither")
            )
        if features is not None and policy_jacobian is not None:
            raise TypeError("policy_jacobian goes with policy; features are their own Jacobian")
        self.n_rollouts = count(n_rollouts, "n_rollouts", minimum=2)
        n, t0, rows = x.size, float(self.t[0]), _PROBE_ROWS
        states = np.tile(x, (rows, 1))
        if features is not None:
            phi = _start_output(features(t0, states), "features", "(K, p, P) = (3, p, P)",
                                3, states)  # fmt: skip
            p, n_params = phi.shape[1], phi.shape[2]
            theta = np.zeros(n_params) if theta0 is None else parameters(theta0, (n_params,),
                                                                         "theta0")  # fmt: skip
        else:
            if theta0 is None:
                raise TypeError("theta0 is required with policy (it gives P, the parameters)")
            theta = finite_array(theta0, "theta0")
            if theta.ndim != 1 or theta.size < 1:
                raise ValueError(f"theta0 must have shape (P,), P >= 1, got shape {theta.shape}")
            n_params = theta.size
            u = _start_output(policy(t0, states, np.tile(theta, (rows, 1))), "policy",
                              "(K, p) = (3, p)", 2, states)  # fmt: skip
            p = u.shape[1]
        self._theta0 = theta
        self._controls = Controls(n, p, n_params, features, policy, policy_jacobian)
        thetas = np.tile(theta, (rows, 1))
        u = self._controls.control(t0, states, thetas)
        if policy_jacobian is not None:
            output_array(policy_jacobian(t0, states, thetas), (rows, p, n_params),
                         "policy_jacobian")  # fmt: skip
        dims = model.probe(t0, states, u, check_finite=True)
        if dims.n != n:
            raise ValueError(f"x0 has n = {n} states but model {model.name!r} has {dims.n}")
        self.n_states, self.n_controls, self.n_params = n, p, n_params
        self._dims = dims
        self._exploration = exploration_matrix(exploration, p)
        self._weight = control_weight_matrix(control_weight, p)
        self.exploration = np.zeros((p, p)) if self._exploration is None else self._exploration
        self.control_weight = np.zeros((p, p)) if self._weight is None else self._weight
        self.control_jacobian = control_jacobian
        self._channel = ControlChannel(model, p, control_jacobian)
        if control_jacobian is not None:
            output_array(control_jacobian(t0, states, u), (rows, n, p), "control_jacobian")
        if self._exploration is not None or control_jacobian is None:
            self._check_affine(t0, states)
        self._build_models()
        self._check_score(t0, states, u)
        self.noiseless_summary(theta)  # cost and metric checked once, on the noiseless rollout

    # -- construction ---------------------------------------------------------------------
    def _check_affine(self, t0: float, states: NDArray[np.float64]) -> None:
        """F(t0, x0, u) − F(t0, x0, 0) = B u for a few controls u, or a ValueError."""
        rng = np.random.default_rng(0)
        k, p = states.shape[0], self.n_controls
        u = rng.standard_normal((k, p)) * (1.0 + np.abs(self._controls.control(
            t0, states, np.tile(self._theta0, (k, 1)))))  # fmt: skip
        f_u = self.model.drift_at(t0, states, u)
        f_0 = self.model.drift_at(t0, states, np.zeros((k, p)))
        b = self._channel(t0, states, None)
        residual = np.abs(f_u - f_0 - np.einsum("knp,kp->kn", b, u)).max()
        scale = max(np.abs(f_u).max(), np.abs(f_0).max(), np.abs(b).max(), 1e-300)
        if residual > _AFFINE_TOL * scale:
            why = (
                "exploration in the control channel needs a drift F = f(t, x) + B(t, x) u"
                if self._exploration is not None
                else "the default ∂F/∂u (differences F(t, x, e_j) − F(t, x, 0)) is exact "
                "only for a drift affine in u; give control_jacobian=(t, x, u) -> (K, n, p)"
            )
            raise ValueError(
                f"{self.name}: the drift of model {self.model.name!r} is not affine in u at "
                f"t = {t0:.6g}, x = x0 (|F(t, x, u) − F(t, x, 0) − B u| = {residual:.3g} for "
                f"B = F(t, x, e_j) − F(t, x, 0)): {why}"
            )

    def _build_models(self) -> None:
        """The augmented models z = (x, θ): model noise only, with exploration, noiseless."""
        model, n, n_params = self.model, self.n_states, self.n_params
        drift = AugmentedDrift(model, n)
        jumps = None
        if model.jumps is not None:
            label = f"{model.name} jump amplitude"
            kind = JumpAmplitude if model.jumps.marks is None else MarkedJumpAmplitude
            jumps = PoissonJumps(model.jumps.rates, kind(model.jumps, n, label),
                                 model.jumps.marks)  # fmt: skip
        name = f"{model.name} (state and θ)"
        if model.constant_diffusion is not None:
            c = model.constant_diffusion
            own = JumpDiffusion(drift, np.vstack([c, np.zeros((n_params, c.shape[1]))]),
                                jumps, noise="additive", name=name)  # fmt: skip
        else:
            own = JumpDiffusion(drift, AugmentedDiffusion(model, n, self._channel, None), jumps,
                                name=name)  # fmt: skip
        self._own_model = own
        if self._exploration is None:
            self._noisy_model = own
        else:
            diffusion = AugmentedDiffusion(model, n, self._channel, self._exploration)
            self._noisy_model = JumpDiffusion(drift, diffusion, jumps, name=name)
        self._noiseless_model = JumpDiffusion(drift, np.zeros((n + n_params, 0)),
                                              noise="additive", name=name)  # fmt: skip
        self._jacobian = None
        if self._controls.features is not None or self._controls.policy_jacobian is not None:
            self._jacobian = DriftJacobian(self._controls, self._channel)

    def _check_score(self, t0: float, states: NDArray[np.float64], u: NDArray) -> None:
        """The score's range condition at the start state (SingularMeasureError if it fails)."""
        if self._jacobian is None:
            if self._exploration is not None:
                raise ValueError(
                    f"{self.name}: exploration is used only by the noisy rollouts, which need "
                    "the score and so policy_jacobian=(t, x, theta) -> (K, p, P)"
                )
            return
        z = np.hstack([states, np.tile(self._theta0, (states.shape[0], 1))])
        m = self._noisy_model.probe(t0, z, u).m
        step = Step(0, t0, float(self.t[1] - self.t[0]), z, z, u, np.zeros((z.shape[0], m)),
                    np.zeros((z.shape[0], self._dims.q), dtype=np.int64))  # fmt: skip
        try:
            score_accumulator(self._noisy_model, self._jacobian)(step)
        except SingularMeasureError as exc:
            noise = (
                "the model's own noise C (exploration = 0)"
                if self._exploration is None
                else "the noise [C, B L] of the model and the exploration"
            )
            raise SingularMeasureError(
                f"{self.name}: the Girsanov score does not exist at the start state: J_θF = "
                f"(∂F/∂u)(∂π/∂θ) is not in the range of {noise} ({exc}); give exploration "
                "with L invertible (noise in the control channel), or a model whose noise "
                "reaches every direction the control moves"
            ) from None

    # -- what the task is -------------------------------------------------------------------
    @property
    def requests(self) -> tuple[type, ...]:
        """The requests answered: noisy rollouts at θ (when the task has a score), one
        rollout per θ, noiseless costs."""
        if self._jacobian is None:
            return (ParameterRollouts, NoiselessCosts)
        return (NoisyRollouts, ParameterRollouts, NoiselessCosts)

    @property
    def theta0(self) -> NDArray[np.float64]:
        """The start θ₀, shape (P,) (a copy)."""
        return self._theta0.copy()

    def fingerprint(self) -> dict:
        """What identifies this task in a checkpoint.

        The callables are named by module and qualified name (two lambdas of one module
        are not told apart: give such tasks their own ``name``).

        Returns
        -------
        dict
            JSON-able settings.
        """
        c = self._controls
        return {
            "kind": "SDETask",
            "name": self.name,
            "model": self.model.name,
            "dims": [self.n_states, self._dims.m, self.n_controls, self._dims.q],
            "n_params": self.n_params,
            "x0": self.x0.tolist(),
            "grid": [float(self.t[0]), float(self.t[-1]), int(self.t.size)],
            "exploration": self.exploration.tolist(),
            "control_weight": self.control_weight.tolist(),
            "n_rollouts": self.n_rollouts,
            "theta0": self._theta0.tolist(),
            "callables": {
                "drift": callable_name(self.model.drift),
                "cost": callable_name(self.cost),
                "metric": callable_name(self.metric),
                "features": callable_name(c.features),
                "policy": callable_name(c.policy),
                "policy_jacobian": callable_name(c.policy_jacobian),
                "control_jacobian": callable_name(self.control_jacobian),
            },
        }

    def why_not_executor(self, kind: type, n_rollouts: int | None = None) -> str:
        """Why an executor would not be used to answer a request ("" when it would).

        Parameters
        ----------
        kind : type
            A request type.
        n_rollouts : int, optional
            K, for the message (unused: the answers that take an executor use it for any K).

        Returns
        -------
        str
            "" for :class:`NoisyRollouts` and :class:`ParameterRollouts` (``simulate`` sends
            their blocks of paths to the executor); the reason for the others.
        """
        if kind in (NoisyRollouts, ParameterRollouts) and kind in self.requests:
            return ""
        if kind is NoiselessCosts:
            return (
                f"the {self.name} task's noiseless cost is one deterministic rollout, "
                "computed here without an executor"
            )
        return f"the {self.name} task does not answer {getattr(kind, '__name__', kind)}"

    # -- rollouts ---------------------------------------------------------------------------
    def _augmented(self, thetas: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.hstack([np.tile(self.x0, (thetas.shape[0], 1)), thetas])

    def _state_paths(self, paths: Paths, *, full: bool) -> Paths:
        """The user's view of augmented paths: x (K, S, n); with ``full`` also u, noise, totals."""
        x = np.ascontiguousarray(paths.x[:, :, : self.n_states])
        if not full:
            return Paths(t=paths.t, x=x, u=None, noise=None, grid=paths.grid, method=paths.method)
        return Paths(t=paths.t, x=x, u=paths.u, noise=paths.noise, grid=paths.grid,
                     totals=paths.totals, nonfinite_step=paths.nonfinite_step,
                     method=paths.method)  # fmt: skip

    def _costs_of(self, paths: Paths, k: int) -> NDArray[np.float64]:
        view = self._state_paths(paths, full=False)
        out = output_array(self.cost(view), (k,), f"{self.name}: cost")
        if self._weight is not None:
            out = out + paths.totals["control_cost"]
        return out

    def _metric_of(self, paths: Paths, k: int) -> NDArray[np.float64]:
        view = self._state_paths(paths, full=False)
        if self.metric is None:
            return output_array(self.cost(view), (k,), f"{self.name}: cost")
        return output_array(self.metric(view), (k,), f"{self.name}: metric")

    def _accumulate(self, gradient: bool) -> dict[str, Any]:
        out: dict[str, Any] = {}
        if self._weight is not None:
            out["control_cost"] = ControlCostRate(self._weight)
            if gradient:
                out["control_cost_grad"] = ControlCostGradient(self._controls, self._weight)
        return out

    def rollouts(
        self,
        theta: ArrayLike,
        seed: SeedLike,
        n_rollouts: int | None = None,
        *,
        executor: Executor | None = None,
    ) -> Batch:
        """K noisy rollouts at θ with their costs, Girsanov scores and ∇_θL.

        The model's noise, its jumps and the exploration (u = π_θ + ε, ε dt = L dW_e) on,
        one ``simulate`` call (Euler–Maruyama).

        Parameters
        ----------
        theta : array_like, shape (P,)
            The parameters θ.
        seed : int, Generator, SeedSequence or None
            The noise of the K rollouts (as :func:`fepg.sde.simulate`).
        n_rollouts : int, optional
            K; :attr:`n_rollouts` by default.
        executor : concurrent.futures.Executor, optional
            ``simulate`` sends the blocks of paths to it (the same numbers as without it).

        Returns
        -------
        Batch
            ``cost`` (K,): ``cost(paths)`` plus the control cost; ``score`` (K, P): the
            Girsanov score Σ_k (J_θF_k)ᵀ (C̃_k C̃_kᵀ)⁺ C̃_k ΔW̃_k with C̃ = [C, B L];
            ``cost_grad`` (K, P): Σ_k Δt_k (∂π/∂θ)ᵀ R u_k (zeros without a control cost);
            ``paths``: x (K, N+1, n), u (K, N, p) the policy's controls π_θ(t_k, x_k), the
            noise with dW (K, N, m + p) (the model's m Brownian motions, then the
            exploration's p) and dN (K, N, q), ``totals["score"]``.

        Raises
        ------
        SingularMeasureError
            J_θF leaves the range of the noise at some step of a rollout.
        TypeError
            The task has no score (a ``policy`` without ``policy_jacobian``).
        """
        if self._jacobian is None:
            raise TypeError(
                f"{self.name}: noisy rollouts need the score, and so policy_jacobian=(t, x, "
                "theta) -> (K, p, P); this task answers only ParameterRollouts and "
                "NoiselessCosts"
            )
        theta = self.check_theta(theta)
        k = self.n_rollouts if n_rollouts is None else count(n_rollouts, "n_rollouts")
        executor = check_executor(executor)
        accumulate = self._accumulate(gradient=True)
        accumulate["score"] = score_accumulator(self._noisy_model, self._jacobian)
        paths = simulate(self._noisy_model, self._augmented(theta[None])[0], self.t, k,
                         seed=seed, policy=self._controls, accumulate=accumulate,
                         executor=executor)  # fmt: skip
        cost = self._costs_of(paths, k)
        score = paths.totals["score"]
        if self._weight is None:
            grad = np.zeros((k, self.n_params))
        else:
            grad = paths.totals["control_cost_grad"]
        return Batch(cost=cost, score=score, cost_grad=grad,
                     paths=self._state_paths(paths, full=True))  # fmt: skip

    def costs(
        self, thetas: ArrayLike, seed: SeedLike = None, *, executor: Executor | None = None
    ) -> NDArray[np.float64]:
        """The cost of one rollout per θ_i, with the model's noise and without exploration.

        The answer to :class:`ParameterRollouts`, for the parameter-space methods: they
        explore by sampling the θ_i, so the exploration is off; the model's own noise and
        jumps are on (deterministic rollouts for a model without noise). Row i draws the
        noise of path i of ``simulate(..., n_paths=K, seed=seed)`` (the rows share common
        random numbers whatever θ they hold). All K rollouts are one ``simulate`` call of
        the state augmented with θ (dθ = 0).

        Parameters
        ----------
        thetas : array_like, shape (K, P)
            One parameter vector per rollout, K >= 1.
        seed : int, Generator, SeedSequence or None
            The model's noise of the K rollouts.
        executor : concurrent.futures.Executor, optional
            ``simulate`` sends the blocks of paths to it (the same numbers as without it).

        Returns
        -------
        ndarray, shape (K,)
            ``cost(paths)`` plus the control cost of each rollout.
        """
        check_seed(seed)
        th = finite_array(thetas, "thetas")
        if th.ndim != 2 or th.shape[0] < 1 or th.shape[1] != self.n_params:
            raise ValueError(
                f"thetas must have shape (K, {self.n_params}) (one θ per row, K >= 1), got "
                f"shape {th.shape}"
            )
        executor = check_executor(executor)
        paths = simulate(self._own_model, self._augmented(th), self.t, seed=seed,
                         policy=self._controls, accumulate=self._accumulate(gradient=False),
                         record_noise=False, executor=executor)  # fmt: skip
        return self._costs_of(paths, th.shape[0])

    def _noiseless(self, theta: NDArray[np.float64]) -> Paths:
        return simulate(self._noiseless_model, self._augmented(theta[None])[0], self.t, 1,
                        seed=0, policy=self._controls, accumulate=self._accumulate(False),
                        record_noise=False)  # fmt: skip

    def noiseless_paths(self, theta: ArrayLike) -> Paths:
        """The deterministic rollout at θ (the model's noise, jumps and exploration off).

        Parameters
        ----------
        theta : array_like, shape (P,)
            The parameters θ.

        Returns
        -------
        Paths
            K = 1: x (1, N+1, n) and u (1, N, p), no noise.
        """
        return self._state_paths(self._noiseless(self.check_theta(theta)), full=True)

    def _noiseless_rollout(self, theta: NDArray[np.float64]) -> Paths:  # GridTask's hooks
        return self._noiseless(theta)

    def _rollout_cost(self, paths: Paths, theta: NDArray[np.float64]) -> float:
        return float(self._costs_of(paths, 1)[0])

    def _rollout_metric(self, paths: Paths) -> float:
        return float(self._metric_of(paths, 1)[0])


def _start_output(value: Any, name: str, want: str, ndim: int, states: NDArray) -> NDArray:
    """A user callable's first output, on the start-state batch, checked in full."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = None
    k = states.shape[0]
    if arr is None or arr.ndim != ndim or arr.shape[0] != k or 0 in arr.shape:
        got = "a " + type(value).__name__ if arr is None else f"shape {arr.shape}"
        raise ValueError(
            f"{name} must return shape {want} for x of shape {states.shape} (K = {k} copies of "
            f"x0), got {got}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} returned NaN or inf at the start state")
    return arr
