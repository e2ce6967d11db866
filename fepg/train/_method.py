r"""The one protocol of every method that moves θ over episodes, and the base that enforces it.

A method, in the style of pycma's ``OOOptimizer`` (``ask``/``tell``/``stop``/``result``):

- ``asks``: the request types it may ask for (:mod:`fepg.tasks` requests:
  :class:`~fepg.tasks.ParameterRollouts`, :class:`~fepg.tasks.StepRollouts`,
  :class:`~fepg.tasks.NoisyRollouts`, :class:`~fepg.tasks.NoiselessCosts`), so that a loop
  refuses a method a task cannot answer before the first rollout;
- ``ask() -> request``: what to evaluate next. Asking again before the answer is told
  returns the same request (nothing is drawn twice);
- ``tell(request, answer) -> dict | None``: the task's answer to the last ask, told
  once; returns the update's diagnostics (a flat dict of floats, the same keys at every
  update), or None while the update still needs evaluations (a line search). A tell
  without an ask, of another request, or a second tell of one ask is refused;
- ``mean`` (P,): the current estimate of θ;
- ``stop() -> str | None``: the method's own termination criterion, if met;
- ``state() -> dict`` / ``load_state(state)``: the method between updates as arrays and
  JSON-able values (no pickle), so a checkpoint resumes it to the identical run.
"""

from __future__ import annotations

import json
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from fepg.tasks import ParameterRollouts, Request

__all__ = ["Method", "MethodBase", "ask_tell_error"]


@runtime_checkable
class Method(Protocol):
    """What :func:`fepg.train.optimize` runs (module docstring)."""

    asks: tuple[type[Request], ...]

    @property
    def mean(self) -> NDArray[np.float64]:
        """The current estimate of θ, shape (P,)."""
        ...

    def ask(self) -> Request:
        """The request to answer next."""
        ...

    def tell(self, request: Request, answer: Any) -> dict[str, float] | None:
        """Hand over the task's answer to the last :meth:`ask`.

        Parameters
        ----------
        request : Request
            The request of the last ask.
        answer : object
            The task's answer (see the request type).

        Returns
        -------
        dict of str to float or None
            The update's diagnostics, or None while the update needs more evaluations.
        """
        ...

    def stop(self) -> str | None:
        """The method's own termination reason, None while it goes on."""
        ...

    def state(self) -> dict:
        """The method's state between updates (arrays and JSON-able values)."""
        ...

    def load_state(self, state: dict) -> None:
        """Continue from a :meth:`state`.

        Parameters
        ----------
        state : dict
            From :meth:`state` of a method of the same settings.
        """
        ...


def ask_tell_error(method: object, problem: str) -> RuntimeError:
    """The one-line error of a broken ask/tell sequence, naming ``tell`` and ``ask``."""
    return RuntimeError(
        f"{type(method).__name__}.tell(request, answer) {problem}: each ask() is told "
        "exactly once, with the request it returned"
    )


class MethodBase:
    """The ask/tell bookkeeping shared by the methods: subclasses write ``_ask()`` and
    ``_tell(request, answer)``; :meth:`ask` and :meth:`tell` enforce the protocol."""

    asks: ClassVar[tuple[type[Request], ...]] = (ParameterRollouts,)
    _pending: Request | None = None
    _rng: np.random.Generator

    def ask(self) -> Request:
        """The request to evaluate next (the same one until it is told).

        Returns
        -------
        Request
            For the parameter-space methods a :class:`fepg.tasks.ParameterRollouts` of K
            parameter vectors, one rollout each.
        """
        if self._pending is None:
            # what state() reports while pending (a fresh dict; made JSON-able only if asked)
            self._rng_before = self._rng.bit_generator.state
            self._pending = self._ask()
        return self._pending

    def tell(self, request: Request, answer: Any) -> dict[str, float] | None:
        """Update from the task's answer to the last :meth:`ask`.

        Parameters
        ----------
        request : Request
            The request the last :meth:`ask` returned.
        answer : object
            Its answer: costs (K,) for :class:`fepg.tasks.ParameterRollouts`.

        Returns
        -------
        dict of str to float
            The update's diagnostics (see the method).
        """
        if self._pending is None:
            raise ask_tell_error(self, "without a pending ask() (or a second time)")
        if request is not self._pending:
            raise ask_tell_error(self, "with a request that is not the one of the last ask()")
        info = self._tell(request, answer)  # a bad answer raises and leaves the ask pending
        self._pending = None
        return info

    def state(self) -> dict:
        """The method's state, without pickle: arrays and JSON-able values.

        While an ask is pending (asked, not told) it is the state before that ask, so a
        method loaded from it asks the same request again.

        Returns
        -------
        dict
            The method's own entries (see its class), among them ``"rng"``, the state of
            its Generator.
        """
        state = self._state()
        if self._pending is not None:
            state["rng"] = json.loads(json.dumps(self._rng_before))
        return state

    def load_state(self, state: dict) -> None:
        """Continue from a :meth:`state` of a method of the same settings (a pending ask
        is dropped).

        Parameters
        ----------
        state : dict
            From :meth:`state`.
        """
        self._load_state(state)
        self._pending = None

    def stop(self) -> str | None:
        """The method's own termination reason: none (it runs until the budget is spent).

        Returns
        -------
        None
        """
        return None

    def _state(self) -> dict:
        raise NotImplementedError

    def _load_state(self, state: dict) -> None:
        raise NotImplementedError

    def _ask(self) -> Request:
        raise NotImplementedError

    def _tell(self, request: Request, answer: Any) -> dict[str, float] | None:
        raise NotImplementedError
