r"""Action-space gradient estimators on the ask/tell interface: :class:`GradientDescent`.

The free-energy and likelihood-ratio gradients (:mod:`fepg.gradients`) explore in the
action space: they need K noisy rollouts *at one θ*, with the Girsanov score of each
(a :class:`fepg.tasks.Batch`), not one rollout per sampled θ. :class:`GradientDescent`
puts such an estimator and a step rule on the same ask/tell interface as the
parameter-space methods, so :func:`fepg.train.optimize` runs every method of the family.
Its :meth:`~GradientDescent.ask` returns

- :class:`fepg.tasks.NoisyRollouts` (θ, K): K noisy rollouts at θ, answered with the
  task's ``rollouts(theta, seed, n_rollouts=K)`` (a Batch); one per update;
- :class:`fepg.tasks.NoiselessCosts` (θ (1, P)): the noiseless cost at θ (a line search's
  trial, or its starting cost), answered with ``[task.noiseless_cost(theta)]``; counted
  as a rollout.

The update is exactly that of :func:`fepg.train.train`: θ ← step(θ, ∇̂) with the
estimate ∇̂ = estimator(cost, score, cost_grad) of the batch — the likelihood ratio
∇̂ = (1/K) Σ_i (L_i − b_i) ∇log p_θ(τ_i) (Williams 1992, with the baseline b of
:class:`~fepg.gradients.LikelihoodRatio`), or the free energy's exp(−ρL)-weighted average of
the scores (the free-energy paper, Theorem 1) — and, for :class:`FixedStep`,
θ' = θ − α/(1 + decay·i) ∇̂; for :class:`LineSearch` the parabolic search along −∇̂/‖∇̂‖ on
the noiseless cost. Default step: ``LineSearch()`` (it finds the problem's scale itself;
a :class:`FixedStep` α has the scale of the problem and must be tuned).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Generator
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.gradients import GradientEstimate
from fepg.sde.checks import count, finite_array
from fepg.tasks import NoiselessCosts, NoisyRollouts, Request

from ._ask_tell import state_array
from ._method import ask_tell_error
from ._steps import LineSearch, checked_estimate

__all__ = ["GradientDescent"]


class GradientDescent:
    """An action-space gradient estimator and a step rule, as an ask/tell method.

    Parameters
    ----------
    estimator : callable
        ``estimator(cost (K,), score (K, P), cost_grad (K, P)) -> GradientEstimate``:
        :class:`fepg.gradients.FreeEnergy`, :class:`~fepg.gradients.LikelihoodRatio`.
    theta0 : array_like, shape (P,)
        The start θ₀.
    n_rollouts : int
        K >= 1 noisy rollouts per update.
    step : FixedStep or LineSearch, optional
        The step rule (it needs a ``search`` generator, as both have); default
        ``LineSearch()``. A :class:`LineSearch` asks for the noiseless cost at θ₀ and
        at each trial point, each counted as a rollout.

    Attributes
    ----------
    n_rollouts : int
        K.
    n_updates : int
        Updates completed.
    """

    def __init__(
        self,
        estimator: Callable[..., GradientEstimate],
        theta0: ArrayLike,
        *,
        n_rollouts: int,
        step: Any = None,
    ) -> None:
        if not callable(estimator):
            raise TypeError(
                f"estimator must be callable (cost, score, cost_grad), got {estimator!r}"
            )
        step = LineSearch() if step is None else step
        if not (callable(getattr(step, "init", None)) and callable(getattr(step, "search", None))):
            raise TypeError(
                f"step must be a step rule with init() and search() (FixedStep(α), "
                f"LineSearch()), got {step!r}"
            )
        theta = finite_array(theta0, "theta0")
        if theta.ndim != 1 or theta.size < 1:
            raise ValueError(f"theta0 must have shape (P,) with P >= 1, got shape {theta.shape}")
        self.estimator = estimator
        self.step = step
        self.n_rollouts = count(n_rollouts, "n_rollouts")
        self.n_updates = 0
        self._theta = theta
        self._state: dict = self.step.init()
        self._cost: float | None = None
        self._info: dict[str, float] | None = None
        self._start()

    def _start(self) -> None:
        """(Re)build the coroutine from θ, the step rule's state and the cost at θ."""
        self._boundary = True  # the pending request is the first of an update
        self._protocol = self._updates(self._state, self._cost)
        self._request: Request = next(self._protocol)

    def __repr__(self) -> str:
        return (
            f"GradientDescent({self.estimator!r}, n_rollouts={self.n_rollouts}, step={self.step!r})"
        )

    def state(self) -> dict:
        """The method's state at an update boundary, without pickle.

        Returns
        -------
        dict
            ``"theta"`` (P,), ``"step_state"`` (the step rule's state, a dict of
            floats), ``"cost"`` (the noiseless cost at θ, or None when unknown) and
            ``"n_updates"``.

        Raises
        ------
        RuntimeError
            In the middle of an update (a line search waiting for a trial's cost).
        """
        if not self._boundary:
            raise RuntimeError(
                "GradientDescent.state() is only defined between updates, not while a line "
                "search waits for a cost"
            )
        return {
            "theta": self._theta.copy(),
            "step_state": json.loads(json.dumps(self._state)),
            "cost": self._cost,
            "n_updates": self.n_updates,
        }

    def load_state(self, state: dict) -> None:
        """Continue from a state of :meth:`state` (of a method of the same settings).

        Parameters
        ----------
        state : dict
            ``"theta"`` (P,), ``"step_state"``, ``"cost"``, ``"n_updates"``.
        """
        theta = state_array(state, "theta", self._theta.shape)
        step_state, cost, n = state.get("step_state"), state.get("cost"), state.get("n_updates")
        if not isinstance(step_state, dict):
            raise ValueError(f"state['step_state'] must be a dict, got {step_state!r}")
        if cost is not None and (isinstance(cost, bool) or not isinstance(cost, int | float)):
            raise ValueError(f"state['cost'] must be a number or None, got {cost!r}")
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise ValueError(f"state['n_updates'] must be an int >= 0, got {n!r}")
        self._theta, self._state, self.n_updates = theta, dict(step_state), n
        self._cost = None if cost is None else float(cost)
        self._info = None
        self._start()

    @property
    def mean(self) -> NDArray[np.float64]:
        """The current θ, shape (P,) (a copy)."""
        return self._theta.copy()

    @property
    def asks(self) -> tuple[type[Request], ...]:
        """:class:`fepg.tasks.NoisyRollouts`, and :class:`fepg.tasks.NoiselessCosts` for a
        step rule that evaluates costs (:class:`LineSearch`)."""
        if getattr(self.step, "uses_noiseless_cost", True):
            return (NoisyRollouts, NoiselessCosts)
        return (NoisyRollouts,)

    def stop(self) -> str | None:
        """No termination criterion of its own: it runs until the budget is spent.

        Returns
        -------
        None
        """
        return None

    def ask(self) -> Request:
        """The rollouts wanted next (the same request until it is told).

        Returns
        -------
        NoisyRollouts or NoiselessCosts
            K noisy rollouts at θ, or a noiseless cost to evaluate.
        """
        return self._request

    def tell(self, request: Request, answer: Any) -> dict[str, float] | None:
        """Hand over the task's answer to the last :meth:`ask`.

        Parameters
        ----------
        request : NoisyRollouts or NoiselessCosts
            The request answered (that of the last :meth:`ask`).
        answer : Batch or array_like, shape (M,)
            A :class:`fepg.tasks.Batch` of K rollouts for :class:`~fepg.tasks.NoisyRollouts`;
            the noiseless costs for :class:`~fepg.tasks.NoiselessCosts`.

        Returns
        -------
        dict of str to float or None
            After the answer that completes an update: its diagnostics ``"objective"``,
            ``"grad_norm"``, ``"ess"``, ``"step_size"``; None while the update still
            needs evaluations.
        """
        if request is not self._request:
            raise ask_tell_error(self, "with a request that is not the one of the last ask()")
        if isinstance(request, NoisyRollouts):
            missing = [a for a in ("cost", "score", "cost_grad") if not hasattr(answer, a)]
            if missing:
                raise TypeError(
                    f"the answer to a NoisyRollouts request must be a fepg.tasks.Batch, got a "
                    f"{type(answer).__name__} without {missing}"
                )
            k = np.shape(answer.cost)
            if k != (request.n_rollouts,):
                raise ValueError(
                    f"the answer holds costs of shape {k}; the request asked for "
                    f"{request.n_rollouts} rollouts"
                )
        else:
            # +inf is a trial the budget could not pay for (fepg.train.optimize): no better
            if not (isinstance(answer, np.ndarray) and answer.dtype == np.float64):
                answer = np.asarray(answer, dtype=float)
            if not (answer > -np.inf).all():  # NaN or -inf
                raise ValueError("answer: noiseless costs must be numbers or +inf, got NaN or -inf")
            if answer.shape != (request.n_rollouts,):
                raise ValueError(
                    f"answer must hold {request.n_rollouts} noiseless costs, got shape "
                    f"{answer.shape}"
                )
        self._info = None
        self._request = self._protocol.send(answer)
        return self._info

    def _updates(self, state: dict, cost: float | None) -> Generator[Request, Any, None]:
        """The method as a coroutine from θ, the step state and the cost at θ: yields
        requests, is sent their answers."""
        if cost is None and getattr(self.step, "uses_noiseless_cost", True):
            cost = float((yield NoiselessCosts(self._theta[None]))[0])
            self._cost = cost
        while True:
            self._boundary = True
            batch = yield NoisyRollouts(self._theta, self.n_rollouts)
            self._boundary = False
            estimate = checked_estimate(self.estimator, batch, self._theta.shape)
            search = self.step.search(state, self._theta, estimate.gradient, cost)
            try:
                trial = next(search)
                while True:
                    answer = yield NoiselessCosts(np.asarray(trial)[None])
                    trial = search.send(float(answer[0]))
            except StopIteration as stop:
                theta, state, step_size, new_cost = stop.value
            theta = np.asarray(theta, dtype=float)
            if theta.shape != self._theta.shape or not np.all(np.isfinite(theta)):
                raise ValueError(
                    f"the step rule returned theta of shape {theta.shape}; theta has shape "
                    f"{self._theta.shape} and must stay finite"
                )
            self._theta, cost = theta, new_cost
            self._state, self._cost = state, new_cost
            self.n_updates += 1
            self._info = {
                "objective": float(estimate.value),
                "grad_norm": float(np.linalg.norm(estimate.gradient)),
                "ess": float(estimate.ess),
                "step_size": float(step_size),
            }
