"""A movement primitive to train with noisy rollouts: the tasks of the free-energy paper.

A task bundles a primitive (with its exploration noise), a time grid, a path
cost and the number of rollouts per update. :meth:`PrimitiveTask.rollouts` turns
θ and a seed into a :class:`Batch` (costs, Girsanov scores, ∇_θL) that any
estimator of :mod:`fepg.gradients` takes; :meth:`PrimitiveTask.noiseless_cost`
is the deterministic rollout's cost that line searches and learning curves use.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.gradients import girsanov_score
from fepg.primitives import MovementPrimitive
from fepg.sde import Paths, SeedLike
from fepg.sde.checks import (
    count,
    finite_array,
    nonnegative,
    output_array,
    time_grid,
)
from fepg.sde.checks import seed as check_seed
from fepg.sde.executors import check_executor

from ._grid_task import GridTask
from ._optimum import Optimum, quadratic_optimum
from ._requests import NoiselessCosts, NoisyRollouts, ParameterRollouts, StepCosts, StepRollouts

__all__ = ["Batch", "PrimitiveTask"]

_IN_RANGE = 1e-10
"""Relative residual of g_k − c_k c_k⁺ g_k below which :meth:`PrimitiveTask.score` uses its
closed form; anything larger is left to ``girsanov_score`` and its own (looser) tolerance."""


@dataclass(frozen=True)
class Batch:
    """K rollouts at one θ.

    Attributes
    ----------
    cost : ndarray, shape (K,)
        Cost of each rollout: state cost plus control cost.
    score : ndarray, shape (K, P)
        Girsanov score of each rollout (causal: truncated at ``until``).
    cost_grad : ndarray, shape (K, P)
        Explicit ∇_θL (the control cost).
    paths : Paths
        The K rollouts (every state stored, noise recorded).
    """

    cost: NDArray[np.float64]
    score: NDArray[np.float64]
    cost_grad: NDArray[np.float64]
    paths: Paths


@dataclass
class PrimitiveTask(GridTask):
    """A movement primitive to train with rollouts.

    Parameters
    ----------
    primitive : MovementPrimitive
        Its ``exploration`` is the rollouts' parameter noise (must be set).
    t : ndarray, shape (N+1,)
        Time grid of every rollout.
    state_cost : callable
        ``state_cost(paths) -> (K,)``: the cost of the paths, without the control cost.
    control_weight : float
        Weight c of the control cost c · ½ θᵀθ · Δt summed over the N steps.
    n_rollouts : int
        Rollouts per update K.
    until : int, optional
        The cost depends on the path only up to this grid index: the score is
        truncated there (the causal estimator); None uses the whole path.
    metric : callable, optional
        ``metric(paths) -> (K,)`` a task-specific error for reports (e.g. the via
        point error); defaults to the state cost.
    name : str
    settings : dict
        The factory's arguments (recorded in checkpoints, so that a checkpoint
        is only resumed with the same task).
    step_cost : callable, optional
        ``step_cost(paths) -> (K, N)``: the state cost charged to each step (step k
        to the control that moves the state from grid point k to k + 1), whose rows
        sum to ``state_cost(paths)``; with it the task answers
        :class:`StepRollouts` (step-based methods, PI2).
    """

    primitive: MovementPrimitive
    t: NDArray[np.float64]
    state_cost: Callable[[Paths], NDArray[np.float64]]
    control_weight: float = 0.0
    n_rollouts: int = 10
    until: int | None = None
    metric: Callable[[Paths], NDArray[np.float64]] | None = None
    name: str = "task"
    settings: dict = field(default_factory=dict)
    step_cost: Callable[[Paths], NDArray[np.float64]] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise TypeError(f"name must be a str, got {type(self.name).__name__}")
        if not isinstance(self.primitive, MovementPrimitive):
            raise TypeError(
                f"primitive must be a MovementPrimitive (PointAttractor, LimitCycle), got "
                f"{type(self.primitive).__name__}"
            )
        self.t = time_grid(self.t, "t")
        if self.primitive.exploration is None:
            raise ValueError(f"{self.name}: the primitive needs exploration noise to learn")
        for name in ("state_cost", "metric", "step_cost"):
            fn = getattr(self, name)
            if not (callable(fn) or (name != "state_cost" and fn is None)):
                shape = "(K, N)" if name == "step_cost" else "(K,)"
                raise TypeError(f"{name} must be callable (paths) -> {shape}, got {fn!r}")
        self.control_weight = nonnegative(self.control_weight, "control_weight")
        self.n_rollouts = count(self.n_rollouts, "n_rollouts", minimum=2)
        if self.until is not None:
            self.until = count(self.until, "until", minimum=0)
            if self.until > self.t.size - 1:
                raise ValueError(
                    f"until must be a grid index in [0, {self.t.size - 1}] (N = {self.t.size - 1} "
                    f"steps), got {self.until}"
                )

    @property
    def requests(self) -> tuple[type, ...]:
        """The requests the task answers: noisy rollouts at θ, one rollout per θ,
        noiseless costs, and per-step parameters when it has a ``step_cost``."""
        answered = (NoisyRollouts, ParameterRollouts, NoiselessCosts)
        return answered + ((StepRollouts,) if self.step_cost is not None else ())

    @property
    def n_params(self) -> int:
        """P, the number of parameters."""
        return self.primitive.n_params

    def control_cost(self, theta: NDArray[np.float64]) -> float:
        """c · ½ θᵀθ · T (½ θᵀθ Δt summed over the steps).

        Parameters
        ----------
        theta : ndarray, shape (P,)
            The parameters θ.

        Returns
        -------
        float
            The control cost.
        """
        return 0.5 * self.control_weight * float(theta @ theta) * self.duration

    def fingerprint(self) -> dict:
        """What identifies this task in a checkpoint.

        Returns
        -------
        dict
            JSON-able settings.
        """
        prim = self.primitive
        return {
            "name": self.name,
            "settings": {k: repr(v) for k, v in sorted(self.settings.items())},
            "primitive": type(prim).__name__,
            "n_basis": prim.n_basis,
            "n_dofs": prim.n_dofs,
            "tau": prim.tau,
            "goal": prim.goal.tolist(),
            "start": prim.start.tolist(),
            "grid": [float(self.t[0]), float(self.t[-1]), int(self.t.size)],
            "control_weight": self.control_weight,
            "n_rollouts": self.n_rollouts,
            "until": self.until,
        }

    def _state_cost(self, paths: Paths, k: int) -> NDArray[np.float64]:
        return output_array(self.state_cost(paths), (k,), f"{self.name}: state_cost")

    def rollouts(
        self,
        theta: ArrayLike,
        seed: int | np.random.Generator | np.random.SeedSequence | None,
        n_rollouts: int | None = None,
        *,
        executor: Executor | None = None,
    ) -> Batch:
        """K noisy rollouts at θ with their costs, scores and ∇_θL.

        The rollouts are :meth:`MovementPrimitive.rollout` (the linear filter where it
        applies, else ``simulate`` step by step: the same paths for the same seed) and
        the scores :meth:`score`.

        Parameters
        ----------
        theta : array_like, shape (P,)
        seed : int, Generator, SeedSequence or None
            The noise of the K rollouts (as :func:`fepg.sde.simulate`).
        n_rollouts : int, optional
            K; :attr:`n_rollouts` by default.
        executor : concurrent.futures.Executor, optional
            Where the rollouts run step by step (the filter does not apply,
            :meth:`~fepg.primitives.MovementPrimitive.why_not_filter`), ``simulate``
            sends their blocks of paths to it (``simulate(..., executor=executor)``: the
            same bits as without it). Where the linear filter applies it computes the
            whole batch here in one vectorised pass, faster than sending it anywhere, and
            an executor is refused (ValueError) rather than ignored.

        Returns
        -------
        Batch
        """
        theta = self.check_theta(theta)
        k = self.n_rollouts if n_rollouts is None else count(n_rollouts, "n_rollouts")
        executor = check_executor(executor)
        if executor is not None and self.why_not_executor(NoisyRollouts, k):
            raise ValueError(f"executor: {self.why_not_executor(NoisyRollouts, k)}")
        self.primitive.set_params(theta)
        if executor is None:
            paths = self.primitive.rollout(self.t, k, seed=seed)
        else:
            paths = self.primitive.rollout(self.t, k, seed=seed, executor=executor)
        cost = self._state_cost(paths, k) + self.control_cost(theta)
        score = self.score(paths)
        grad = np.broadcast_to(self.control_weight * self.duration * theta, score.shape)
        return Batch(cost=cost, score=score, cost_grad=np.array(grad), paths=paths)

    def why_not_executor(self, kind: type, n_rollouts: int | None = None) -> str:
        """Why an executor would not be used to answer a request ("" when it would).

        Parameters
        ----------
        kind : type
            A request type (:class:`NoisyRollouts` is the one whose answer can use one).
        n_rollouts : int, optional
            K, for the message; the task's by default.

        Returns
        -------
        str
            The reason, or "" for noisy rollouts of a primitive simulated step by step.
        """
        k = self.n_rollouts if n_rollouts is None else n_rollouts
        if kind is not NoisyRollouts:
            return f"the {self.name} task answers {kind.__name__} here, without an executor"
        if not self.primitive.why_not_filter():
            return (
                f"the {self.name} task's {k} rollouts are one vectorised pass of the linear "
                "filter here, which an executor cannot speed up; pass executor=None (an "
                "executor pays off for many runs at once, or for a primitive simulated step "
                "by step)"
            )
        return ""

    def score(self, paths: Paths) -> NDArray[np.float64]:
        """The causal Girsanov score of rollouts of the primitive, shape (K, P).

        ``girsanov_score(primitive, paths, until=until)`` (the free-energy paper's
        Lemma 1), all steps at once. Given the phase, J_θF = G_k and C_k = G_k L have
        non-zero rows only at z (g_k and c_k, shape (D, P)), so C_k⁺ J_θF = c_k⁺ g_k and the
        score is Σ_{k < until} (c_k⁺ g_k)ᵀ ΔW_k where the range condition g_k = c_k c_k⁺ g_k
        holds on every step (relative residual <= 1e-10); the pseudo-inverses of the
        N small blocks are one stacked call, since every rollout shares the phase.
        Coupling terms change the drift only, not G or C, so the closed form holds for
        them too. Paths that do not share one canonical trajectory or a failed check go
        through
        :func:`fepg.gradients.girsanov_score` itself (which then raises, e.g.
        :class:`~fepg.gradients.SingularMeasureError`).

        Parameters
        ----------
        paths : Paths
            Rollouts of :attr:`primitive` at its current θ, every state stored and
            the noise recorded (as :meth:`rollouts` makes them).

        Returns
        -------
        ndarray, shape (K, P)
        """
        prim = self.primitive
        stop = self.n_steps if self.until is None else self.until
        x = getattr(paths, "x", None)
        usable = (
            getattr(paths, "noise", None) is not None
            and getattr(paths, "method", None) == "euler"
            and np.shape(x)[1:] == (self.t.size, prim.n_states)
            and np.shape(paths.dW)[1:] == (self.n_steps, prim.n_params)
        )
        if usable and stop > 0:
            canonical = x[:, :stop, : prim.n_canonical]
            usable = bool((canonical == canonical[:1]).all())
        if not usable:
            return girsanov_score(prim, paths, until=self.until)
        if stop == 0:
            return np.zeros((paths.n_paths, prim.n_params))
        states = x[0, :stop]  # (S, n): the shared phase decides G and C
        g = prim.G(states)[:, prim.z_index]  # (S, D, P)
        c = prim.noise_matrix(states)[:, prim.z_index]  # (S, D, P)
        proj = np.linalg.pinv(c) @ g  # (S, P, P): C⁺ J_θF restricted to the z rows
        residual = np.abs(g - c @ proj).max(axis=1)  # (S, P)
        scale = np.abs(g).max(axis=(1, 2))
        scale[scale == 0] = 1.0
        out = np.einsum("ksp,spq->kq", paths.dW[:, :stop], proj)
        if (residual > _IN_RANGE * scale[:, None]).any() or not np.all(np.isfinite(out)):
            return girsanov_score(prim, paths, until=self.until)
        return out

    def noiseless_paths(self, theta: ArrayLike) -> Paths:
        """One deterministic (Euler, exploration off) rollout at θ, as Paths with K = 1.

        Uses :meth:`MovementPrimitive.deterministic_states` (the same recursion as
        ``simulate`` without noise, up to round-off, with the phase cached).

        Parameters
        ----------
        theta : array_like, shape (P,)
            The parameters θ.

        Returns
        -------
        Paths
            The rollout.
        """
        return self._noiseless_paths(self.check_theta(theta))

    def _noiseless_paths(self, theta: NDArray[np.float64]) -> Paths:
        """:meth:`noiseless_paths` of a θ already checked."""
        self.primitive.set_params(theta)
        x = self.primitive.deterministic_states(self.t)[None]
        return Paths(t=self.t, x=x, u=None, noise=None, grid=self.t, method="euler")

    _noiseless_rollout = _noiseless_paths  # the hooks of GridTask's noiseless_*

    def _rollout_cost(self, paths: Paths, theta: NDArray[np.float64]) -> float:
        return float(self._state_cost(paths, 1)[0]) + self.control_cost(theta)

    def _rollout_metric(self, paths: Paths) -> float:
        return self._metric(paths)

    def _metric(self, paths: Paths) -> float:
        if self.metric is None:
            return float(self._state_cost(paths, 1)[0])
        return float(output_array(self.metric(paths), (1,), f"{self.name}: metric")[0])

    def costs(self, thetas: ArrayLike, seed: SeedLike = None) -> NDArray[np.float64]:
        """The cost of one deterministic rollout per θ_i: the parameter-space regime.

        The answer to :class:`ParameterRollouts`, for the parameter-space methods (PI^BB, CEM,
        CMA-ES, ...): the exploration is the sampling of the θ_i themselves, so each θ_i
        is rolled out once *without* the primitive's exploration noise (as PI^BB and
        CMA-ES on DMPs in dmpbbo: deterministic rollouts of the sampled θ_i), and its
        cost is that of :meth:`noiseless_cost`, state cost plus c · ½ θ_iᵀθ_i · T. All
        K rollouts run at once (:meth:`MovementPrimitive.deterministic_states_batch`: the
        linear filter, or with coupling terms one ``simulate`` call whose paths each carry
        their own θ_i).

        Parameters
        ----------
        thetas : array_like, shape (K, P)
            One parameter vector per rollout, K >= 1.
        seed : int, Generator, SeedSequence or None
            Checked and unused: the rollouts are deterministic (the argument is that of the
            answer to :class:`ParameterRollouts`).

        Returns
        -------
        ndarray, shape (K,)
        """
        check_seed(seed)
        th = finite_array(thetas, "thetas")
        if th.ndim != 2 or th.shape[0] < 1 or th.shape[1] != self.n_params:
            raise ValueError(
                f"thetas must have shape (K, {self.n_params}) (one θ per row, K >= 1), "
                f"got shape {th.shape}"
            )
        k = th.shape[0]
        x = self.primitive.deterministic_states_batch(self.t, th)
        paths = Paths(t=self.t, x=x, u=None, noise=None, grid=self.t, method="euler")
        control = 0.5 * self.control_weight * self.duration * np.einsum("kp,kp->k", th, th)
        return self._state_cost(paths, k) + control

    def optimum(self) -> Optimum:
        """θ* and J*, the exact minimiser and minimum of :meth:`noiseless_cost`.

        Given the phase the noiseless trajectory is affine in θ, so a state cost quadratic
        in the states (the via point, a tracking error) plus the control cost makes the
        noiseless cost an exact quadratic; it is identified from one batch of
        :meth:`costs` (1 + P + P(P+1)/2 parameter vectors), checked on random points, and
        minimised by one linear solve (twice: the second pass probes on the scale of the
        first θ*, to keep the round-off small).

        Returns
        -------
        Optimum
            ``theta`` (P,), ``cost`` J*, ``metric`` (:meth:`noiseless_metric` at θ*).

        Raises
        ------
        ValueError
            The noiseless cost is not quadratic in θ (e.g. a coupling term or a state cost
            that is not quadratic), or has no finite minimiser.
        """
        theta, _, _ = quadratic_optimum(self.costs, self.n_params, scale=1.0)
        scale = max(1.0, float(np.abs(theta).max()) / 2)
        theta, _, _ = quadratic_optimum(self.costs, self.n_params, scale=scale)
        cost, metric = self.noiseless_summary(theta)
        how = "exact: the noiseless cost is quadratic in θ (identified and minimised)"
        return Optimum(theta=theta, cost=cost, metric=metric, how=how)

    def step_rollouts(self, thetas: ArrayLike, seed: SeedLike = None) -> StepCosts:
        """Per-step costs of one deterministic rollout per row of per-step parameters (PI2).

        Rollout i applies θ_{i,t} at step t: the Euler recursion
        s_{t+1} = s_t + Δt_t (F(s_t) + G(s_t) θ_{i,t}) from :meth:`~fepg.primitives.
        MovementPrimitive.reset`, without the primitive's exploration (the exploration is
        the per-step sampling of θ itself, as :meth:`costs`). Step t is charged
        ``step_cost`` plus the control cost c · ½ θ_{i,t}ᵀθ_{i,t} Δt_t, so with θ constant
        in t a row sums to :meth:`noiseless_cost` (to round-off). The basis of step t is
        the rows of G(s_t) at the transformation system, (D, P): PI2 projects on them.

        Parameters
        ----------
        thetas : array_like, shape (K, N, P)
            θ_{i,t}, one per rollout and step.
        seed : int, Generator, SeedSequence or None
            Checked and unused: the rollouts are deterministic.

        Returns
        -------
        StepCosts
            ``costs`` (K, N) and ``basis`` (K, N, D, P).
        """
        check_seed(seed)
        if self.step_cost is None:
            raise ValueError(
                f"{self.name}: step_rollouts needs the task's step_cost (the state cost of each "
                "step); build the task with one"
            )
        th = finite_array(thetas, "thetas")
        n, p = self.n_steps, self.n_params
        if th.ndim != 3 or th.shape[0] < 1 or th.shape[1:] != (n, p):
            raise ValueError(
                f"thetas must have shape (K, {n}, {p}) (one θ per rollout and step), "
                f"got shape {th.shape}"
            )
        prim, k = self.primitive, th.shape[0]
        dt = np.diff(self.t)
        x = np.empty((k, n + 1, prim.n_states))
        x[:, 0] = prim.reset()
        basis = np.empty((k, n, len(range(prim.n_states)[prim.z_index]), p))
        for t in range(n):  # a loop over steps; each step is one batched product over paths
            s = x[:, t]
            g = prim.G(s)  # (K, n, P)
            basis[:, t] = g[:, prim.z_index]
            x[:, t + 1] = s + dt[t] * (prim.F(s) + np.einsum("knp,kp->kn", g, th[:, t]))
        paths = Paths(t=self.t, x=x, u=None, noise=None, grid=self.t, method="euler")
        state = output_array(self.step_cost(paths), (k, n), f"{self.name}: step_cost")
        control = 0.5 * self.control_weight * dt * np.einsum("ktp,ktp->kt", th, th)
        return StepCosts(state + control, basis)
