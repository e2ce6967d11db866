"""The step rules of the gradient methods: :class:`FixedStep` and :class:`LineSearch`.

A step rule turns an estimated gradient into a new θ. Its state is a flat dict of floats
(``init()``), so a checkpoint holds it as JSON. :meth:`LineSearch.search` is a generator
that yields each trial θ and is sent its noiseless cost, which is how
:class:`fepg.train.GradientDescent` asks the task for the evaluations one at a time.
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fepg.gradients import GradientEstimate
from fepg.sde.checks import count, flag, nonnegative, positive

__all__ = ["FixedStep", "LineSearch", "checked_estimate", "drive"]


@dataclass(frozen=True)
class FixedStep:
    """θ ← θ − α_i ∇ (or − α_i ∇/‖∇‖ with ``normalize``), α_i = α / (1 + decay · i).

    Parameters
    ----------
    step_size : float
        α >= 0.
    decay : float
        >= 0; 0 keeps α fixed.
    normalize : bool
        Step along the unit gradient (α is then a distance in parameter units).
    """

    step_size: float
    decay: float = 0.0
    normalize: bool = False
    uses_noiseless_cost = False  # class attribute: no noiseless rollouts are needed

    def __post_init__(self) -> None:
        object.__setattr__(self, "step_size", nonnegative(self.step_size, "step_size"))
        object.__setattr__(self, "decay", nonnegative(self.decay, "decay"))
        flag(self.normalize, "normalize")

    def init(self) -> dict[str, float]:
        """Initial state.

        Returns
        -------
        dict of str to float
            ``{"i": 0}``: the number of updates so far (the decay's counter).
        """
        return {"i": 0.0}

    def update(
        self,
        state: dict[str, float],
        theta: NDArray[np.float64],
        gradient: NDArray[np.float64],
        cost_at_theta: float,
        evaluate: Callable[[NDArray[np.float64]], float],
    ) -> tuple[NDArray[np.float64], dict[str, float], float, None]:
        """One step (the step-rule protocol of this module).

        Parameters
        ----------
        state : dict
            From :meth:`init` or the previous update.
        theta, gradient : ndarray, shape (P,)
        cost_at_theta : float
            Unused.
        evaluate : callable
            Unused (a fixed step needs no evaluations).

        Returns
        -------
        theta : ndarray, shape (P,)
        state : dict
        step_size : float
            α_i.
        cost : None
            The cost at the new θ is not known.
        """
        alpha = self.step_size / (1.0 + self.decay * state["i"])
        direction = gradient / max(np.linalg.norm(gradient), 1e-300) if self.normalize else gradient
        return theta - alpha * direction, {"i": state["i"] + 1}, alpha, None

    def search(
        self,
        state: dict[str, float],
        theta: NDArray[np.float64],
        gradient: NDArray[np.float64],
        cost_at_theta: float | None,
    ) -> Generator[NDArray[np.float64], float, tuple]:
        """:meth:`update` as a generator that asks for no evaluation (see
        :meth:`LineSearch.search`).

        Parameters
        ----------
        state : dict
            From :meth:`init` or the previous update.
        theta, gradient : ndarray, shape (P,)
        cost_at_theta : float or None
            Unused.

        Returns
        -------
        tuple
            ``(theta, state, step_size, None)`` as :meth:`update`, as the generator's value.

        Yields
        ------
        ndarray, shape (P,)
            Nothing: a fixed step needs no trial θ, so the generator returns at once.
        """
        return self.update(state, theta, gradient, cost_at_theta, _no_evaluation)
        yield  # unreachable: makes this function a generator that evaluates nothing


@dataclass(frozen=True)
class LineSearch:
    """Backtracking line search along −∇/‖∇‖ on the noiseless cost, with a parabola.

    Evaluates the noiseless cost at distances α and 2α, fits the parabola through
    them and the current cost, evaluates its minimiser, and keeps the best point
    that lowers the cost; α then becomes that distance (so it adapts over orders
    of magnitude by itself). When nothing lowers the cost, α shrinks and the
    search retries, at most ``max_tries`` times. Exact in three evaluations for a
    quadratic cost.

    Parameters
    ----------
    step_size : float
        First trial distance α > 0 in parameter units.
    shrink : float
        Factor in (0, 1) applied to α after a failed try.
    max_tries : int
        Tries per update (>= 1) before giving up (θ then stays).
    """

    step_size: float = 1.0
    shrink: float = 0.25
    max_tries: int = 4
    uses_noiseless_cost = True  # class attribute: the search evaluates the noiseless cost

    def __post_init__(self) -> None:
        object.__setattr__(self, "step_size", positive(self.step_size, "step_size"))
        shrink = positive(self.shrink, "shrink")
        if shrink >= 1:
            raise ValueError(f"shrink must be in (0, 1), got {self.shrink!r}")
        object.__setattr__(self, "shrink", shrink)
        object.__setattr__(self, "max_tries", count(self.max_tries, "max_tries"))

    def init(self) -> dict[str, float]:
        """Initial state.

        Returns
        -------
        dict of str to float
            ``{"step_size": α}``.
        """
        return {"step_size": float(self.step_size)}

    def update(
        self,
        state: dict[str, float],
        theta: NDArray[np.float64],
        gradient: NDArray[np.float64],
        cost_at_theta: float,
        evaluate: Callable[[NDArray[np.float64]], float],
    ) -> tuple[NDArray[np.float64], dict[str, float], float, float]:
        """One search along −∇/‖∇‖ (the step-rule protocol of this module).

        Parameters
        ----------
        state : dict
            ``{"step_size": α}`` from :meth:`init` or the previous update.
        theta, gradient : ndarray, shape (P,)
        cost_at_theta : float
            The noiseless cost at θ.
        evaluate : callable
            ``evaluate(theta) -> float``, the noiseless cost (each call is a rollout).

        Returns
        -------
        theta : ndarray, shape (P,)
        state : dict
        step_size : float
            The distance moved (0 when no trial lowered the cost).
        cost : float
            The noiseless cost at the new θ.
        """
        return drive(self.search(state, theta, gradient, cost_at_theta), evaluate)

    def search(
        self,
        state: dict[str, float],
        theta: NDArray[np.float64],
        gradient: NDArray[np.float64],
        cost_at_theta: float,
    ) -> Generator[NDArray[np.float64], float, tuple]:
        """The search as a generator: it yields each trial θ and is sent its noiseless cost.

        This is how an ask/tell method (:class:`fepg.train.GradientDescent`) asks the
        task for the evaluations one at a time; :meth:`update` drives the same generator
        with a callable, so both give the same trials in the same order.

        Parameters
        ----------
        state : dict
            ``{"step_size": α}``.
        theta, gradient : ndarray, shape (P,)
        cost_at_theta : float
            The noiseless cost at θ.

        Returns
        -------
        tuple
            ``(theta, state, step_size, cost)`` as :meth:`update`, as the generator's value.

        Yields
        ------
        ndarray, shape (P,)
            The next trial θ; send its noiseless cost (a float) back.
        """
        norm = np.linalg.norm(gradient)
        if not np.isfinite(norm) or norm == 0:
            return theta, state, 0.0, cost_at_theta
        d = -gradient / norm
        alpha = state["step_size"]
        for _ in range(self.max_tries):
            c1 = yield theta + alpha * d
            c2 = yield theta + 2 * alpha * d
            trials = [(alpha, c1), (2 * alpha, c2)]
            curvature = cost_at_theta - 2 * c1 + c2
            if curvature > 0:
                star = alpha * (3 * cost_at_theta - 4 * c1 + c2) / (2 * curvature)
                if np.isfinite(star) and star > 0:
                    trials.append((star, (yield theta + star * d)))
            best_step, best_cost = min(trials, key=lambda p: p[1])
            if best_cost < cost_at_theta:
                return theta + best_step * d, {"step_size": best_step}, best_step, best_cost
            alpha *= self.shrink
        return theta, {"step_size": alpha}, 0.0, cost_at_theta


def drive(
    search: Generator[NDArray[np.float64], float, tuple],
    evaluate: Callable[[NDArray[np.float64]], float],
) -> tuple:
    """Run a step rule's :meth:`~LineSearch.search` generator, evaluating each trial θ.

    Parameters
    ----------
    search : generator
        Yields trial θ (P,), is sent their costs, returns the update's tuple.
    evaluate : callable
        ``evaluate(theta (P,)) -> float``.

    Returns
    -------
    tuple
        The generator's value, ``(theta, state, step_size, cost)``.
    """
    try:
        trial = next(search)
        while True:
            trial = search.send(evaluate(trial))
    except StopIteration as stop:
        return stop.value


def _no_evaluation(theta: NDArray[np.float64]) -> float:
    raise RuntimeError("a fixed step evaluates no cost")


def checked_estimate(estimator, batch, shape) -> GradientEstimate:
    """The estimator's output, checked once per update (O(P)): a gradient of θ's shape."""
    estimate = estimator(batch.cost, batch.score, batch.cost_grad)
    missing = [a for a in ("gradient", "value", "ess") if not hasattr(estimate, a)]
    if missing:
        raise TypeError(
            f"estimator must return a GradientEstimate, got a {type(estimate).__name__} "
            f"without {missing}"
        )
    try:
        gradient = np.asarray(estimate.gradient, dtype=float)
    except (TypeError, ValueError):
        gradient = np.array(None)
    if gradient.shape != shape:
        raise ValueError(
            f"estimator returned a gradient of shape {gradient.shape}; theta has shape {shape}"
        )
    if not np.all(np.isfinite(gradient)):
        raise ValueError("estimator returned a gradient holding NaN or inf")
    return estimate
