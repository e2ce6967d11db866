r"""What a learning method asks a task for: four small request types, and their answers.

A method of :mod:`fepg.train` asks for rollouts with one of these requests; a task
declares which it answers in its class attribute ``requests`` (a tuple of the request
types) and answers each with the method named here. Every request knows how many
rollouts its answer costs (``n_rollouts``, counted by the loop) and whether the answer
is noisy (then the loop hands it a fresh seed):

======================  =====================================  ==========================
request                 the task answers with                  answer
======================  =====================================  ==========================
:class:`ParameterRollouts`  ``task.costs(thetas (K, P), seed)``    costs (K,), one rollout
                                                                   per row
:class:`StepRollouts`   ``task.step_rollouts(thetas (K, N, P),  :class:`StepCosts`: costs
                        seed)``                                (K, N) and the policy's
                                                               basis
:class:`NoisyRollouts`  ``task.rollouts(theta (P,), seed,       a :class:`Batch`: K noisy
                        n_rollouts=K)``                        rollouts at θ, scored
:class:`NoiselessCosts` ``task.noiseless_cost(theta (P,))``    costs (M,), one per row,
                        per row                                each counted
======================  =====================================  ==========================

:meth:`Request.answer_from` calls the task and checks the answer (shape, finiteness),
naming the task's method and what it returned, so a method never sees a malformed one.
"""

from __future__ import annotations

import inspect
import math
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from fepg.sde.checks import count, finite_array

__all__ = [
    "REQUEST_TYPES",
    "NoiselessCosts",
    "NoisyRollouts",
    "ParameterRollouts",
    "Request",
    "StepCosts",
    "StepRollouts",
    "answered_requests",
]


class Request:
    """Base of the four requests (not instantiated itself).

    Attributes
    ----------
    n_rollouts : int
        The rollouts the answer costs (every one counted by the loop).
    noisy : bool
        Whether the answer draws noise (the loop then hands the task a fresh seed).
    task_method : str
        The task method that answers it.
    """

    n_rollouts: int
    noisy: ClassVar[bool] = True
    task_method: ClassVar[str] = ""

    @property
    def parameters(self) -> NDArray[np.float64]:
        """The parameters of the request as one array (what a checkpoint records)."""
        raise NotImplementedError

    def answer_from(self, task: Any, seed: Any, executor: Executor | None = None) -> Any:
        """The task's answer to this request, checked.

        Parameters
        ----------
        task : object
            A task whose ``requests`` include this request's type.
        seed : SeedSequence or None
            The answer's noise (ignored by noiseless requests).
        executor : concurrent.futures.Executor, optional
            Passed to the task's method as ``executor=`` (it must take the keyword).

        Returns
        -------
        object
            The checked answer (see the module docstring).
        """
        method = getattr(task, self.task_method, None)
        if not callable(method):
            raise TypeError(
                f"{type(self).__name__} needs task.{self.task_method}(...); "
                f"{type(task).__name__} has none"
            )
        options = {} if executor is None else {"executor": executor}
        return self._answer(task, method, seed, options)

    def _answer(self, task: Any, method: Any, seed: Any, options: dict) -> Any:
        raise NotImplementedError

    @classmethod
    def takes_executor(cls, task: Any) -> bool:
        """Whether ``task``'s method answering this request takes an ``executor`` keyword.

        Parameters
        ----------
        task : object
            A task.

        Returns
        -------
        bool
        """
        method = getattr(task, cls.task_method, None)
        if not callable(method):
            return False
        try:
            return "executor" in inspect.signature(method).parameters
        except (TypeError, ValueError):
            return False


def _parameters(value: Any, name: str) -> NDArray[np.float64]:
    """A request's parameters: a float copy, finite (a light :func:`finite_array`: requests
    are made at every update, mostly from arrays a method just computed)."""
    if isinstance(value, np.ndarray) and value.dtype == np.float64:
        a = value.copy()
    else:
        a = finite_array(value, name)
    if not np.isfinite(a).all():
        raise ValueError(f"{name} contains NaN or inf")
    return a


def _costs_array(out: Any, expected: tuple[int, ...], where: str) -> NDArray[np.float64]:
    """A task's costs checked: real numbers of the expected shape, all finite."""
    if isinstance(out, np.ndarray) and out.dtype == np.float64:
        if out.shape != expected:
            raise ValueError(f"{where} returned shape {out.shape}; expected {expected}")
        if np.isfinite(out).all():
            return out
    try:
        a = np.asarray(out, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(
            f"{where} must return real numbers of shape {expected}, got {type(out).__name__} "
            f"{out!r:.60}"
        ) from None
    if a.shape != expected:
        raise ValueError(f"{where} returned shape {a.shape}; expected {expected}")
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0].tolist()
        raise ValueError(f"{where} returned NaN or inf (first at index {bad})")
    return a


class _ParameterRows(Request):
    """What :class:`ParameterRollouts` and :class:`NoiselessCosts` share: ``thetas``
    (rows, P), one answer per row."""

    thetas: NDArray[np.float64]
    _rows: ClassVar[str] = "K"

    def __post_init__(self) -> None:
        th = _parameters(self.thetas, "thetas")
        if th.ndim != 2 or th.shape[0] < 1 or th.shape[1] < 1:
            r = self._rows
            raise ValueError(f"thetas must have shape ({r}, P), {r}, P >= 1, got shape {th.shape}")
        object.__setattr__(self, "thetas", th)

    @property
    def n_rollouts(self) -> int:  # type: ignore[override]
        """The rows: one rollout each."""
        return int(self.thetas.shape[0])

    @property
    def parameters(self) -> NDArray[np.float64]:
        """``thetas`` (rows, P)."""
        return self.thetas


@dataclass(frozen=True, eq=False)
class ParameterRollouts(_ParameterRows):
    """K parameter vectors, one rollout each: the parameter-space methods' request.

    Attributes
    ----------
    thetas : ndarray, shape (K, P)
        One θ per rollout; answered with ``task.costs(thetas, seed)``, costs (K,).
    """

    thetas: NDArray[np.float64]
    task_method: ClassVar[str] = "costs"

    def _answer(self, task, method, seed, options):
        out = method(self.thetas, seed, **options)
        where = f"{type(task).__name__}.costs"
        return _costs_array(out, (self.n_rollouts,), where)


@dataclass(frozen=True)
class StepCosts:
    """The answer to :class:`StepRollouts`: per-step costs and the policy's basis.

    Attributes
    ----------
    costs : ndarray, shape (K, N)
        C_{i,t}, the cost charged to the control of step t of rollout i (a terminal
        cost in the last column), so a row sums to the rollout's total cost.
    basis : ndarray, shape (K, N, r, P), or None
        The rows g_t through which θ enters the controls at step t (for a primitive,
        the rows of G(s_t) at the transformation system); PI2 projects each step's
        exploration on their span, M_t = g_tᵀ(g_t g_tᵀ)⁺g_t. None: the projection is
        the identity (one parameter acting through one nonzero feature).
    """

    costs: NDArray[np.float64]
    basis: NDArray[np.float64] | None = None


@dataclass(frozen=True, eq=False)
class StepRollouts(Request):
    """K rollouts with a parameter vector per step: the step-based methods' (PI2) request.

    Attributes
    ----------
    thetas : ndarray, shape (K, N, P)
        θ_{i,t} of rollout i at step t; answered with ``task.step_rollouts(thetas,
        seed)``, a :class:`StepCosts`.
    """

    thetas: NDArray[np.float64]
    task_method: ClassVar[str] = "step_rollouts"

    def __post_init__(self) -> None:
        th = _parameters(self.thetas, "thetas")
        if th.ndim != 3 or min(th.shape) < 1:
            raise ValueError(f"thetas must have shape (K, N, P), all >= 1, got shape {th.shape}")
        object.__setattr__(self, "thetas", th)

    @property
    def n_rollouts(self) -> int:  # type: ignore[override]
        """K."""
        return int(self.thetas.shape[0])

    @property
    def parameters(self) -> NDArray[np.float64]:
        """``thetas`` (K, N, P)."""
        return self.thetas

    def _answer(self, task, method, seed, options):
        out = method(self.thetas, seed, **options)
        where = f"{type(task).__name__}.step_rollouts"
        if not isinstance(out, StepCosts):
            raise TypeError(f"{where} must return a StepCosts, got {type(out).__name__}")
        k, n, p = self.thetas.shape
        costs = _costs_array(out.costs, (k, n), f"{where}(...).costs")
        basis = out.basis
        if basis is not None:
            basis = np.asarray(basis, dtype=float)
            if basis.ndim != 4 or basis.shape[:2] != (k, n) or basis.shape[3] != p:
                raise ValueError(
                    f"{where}(...).basis must have shape ({k}, {n}, r, {p}), got {basis.shape}"
                )
            if not np.all(np.isfinite(basis)):
                raise ValueError(f"{where}(...).basis holds NaN or inf")
        return StepCosts(costs, basis)


@dataclass(frozen=True, eq=False)
class NoisyRollouts(Request):
    """K noisy rollouts at one θ, with their scores: the action-space gradients' request.

    Attributes
    ----------
    theta : ndarray, shape (P,)
        The parameters.
    n_rollouts : int
        K >= 1; answered with ``task.rollouts(theta, seed, n_rollouts=K)``, a
        :class:`Batch` (``cost`` (K,), ``score`` (K, P), ``cost_grad`` (K, P)).
    """

    theta: NDArray[np.float64]
    n_rollouts: int  # type: ignore[misc]
    task_method: ClassVar[str] = "rollouts"

    def __post_init__(self) -> None:
        th = _parameters(self.theta, "theta")
        if th.ndim != 1 or th.size < 1:
            raise ValueError(f"theta must have shape (P,), P >= 1, got shape {th.shape}")
        object.__setattr__(self, "theta", th)
        object.__setattr__(self, "n_rollouts", count(self.n_rollouts, "n_rollouts"))

    @property
    def parameters(self) -> NDArray[np.float64]:
        """``theta[None]`` (1, P)."""
        return self.theta[None]

    def _answer(self, task, method, seed, options):
        out = method(self.theta, seed, n_rollouts=self.n_rollouts, **options)
        where = f"{type(task).__name__}.rollouts"
        missing = [a for a in ("cost", "score", "cost_grad") if not hasattr(out, a)]
        if missing:
            raise TypeError(
                f"{where} must return a fepg.tasks.Batch, got a {type(out).__name__} "
                f"without {missing}"
            )
        k, p = self.n_rollouts, self.theta.size
        _costs_array(out.cost, (k,), f"{where}(...).cost")
        _costs_array(out.score, (k, p), f"{where}(...).score")
        _costs_array(out.cost_grad, (k, p), f"{where}(...).cost_grad")
        return out


@dataclass(frozen=True, eq=False)
class NoiselessCosts(_ParameterRows):
    """The noiseless cost of M parameter vectors (a line search's trials), each counted.

    Attributes
    ----------
    thetas : ndarray, shape (M, P)
        Answered with ``task.noiseless_cost(theta)`` per row, costs (M,).
    """

    thetas: NDArray[np.float64]
    noisy: ClassVar[bool] = False
    task_method: ClassVar[str] = "noiseless_cost"
    _rows: ClassVar[str] = "M"

    def _answer(self, task, method, seed, options):
        out = [method(theta) for theta in self.thetas]
        if all(type(v) is float and math.isfinite(v) for v in out):  # the common case
            return np.array(out)
        return _costs_array(out, (self.n_rollouts,), f"{type(task).__name__}.noiseless_cost")


REQUEST_TYPES: tuple[type[Request], ...] = (
    ParameterRollouts,
    StepRollouts,
    NoisyRollouts,
    NoiselessCosts,
)
"""Every request a method can make."""


def answered_requests(task: Any) -> tuple[type[Request], ...]:
    """The request types a task declares it answers (its ``requests`` attribute).

    Parameters
    ----------
    task : object
        A task.

    Returns
    -------
    tuple of type
        Its ``requests``, each checked to be a request type whose task method it has.

    Raises
    ------
    TypeError
        The task declares no ``requests``, declares something that is not a request
        type, or lacks the method of one it declares.
    """
    declared = getattr(task, "requests", None)
    name = type(task).__name__
    if not isinstance(declared, tuple) or not declared:
        raise TypeError(
            f"{name} declares no requests: a task has a class attribute requests, a tuple of "
            f"the request types it answers (of {[r.__name__ for r in REQUEST_TYPES]})"
        )
    for kind in declared:
        if kind not in REQUEST_TYPES:
            raise TypeError(f"{name}.requests holds {kind!r}, which is not a request type")
        if not callable(getattr(task, kind.task_method, None)):
            raise TypeError(
                f"{name}.requests holds {kind.__name__}, but {name} has no "
                f"{kind.task_method}(...) to answer it"
            )
    return declared
