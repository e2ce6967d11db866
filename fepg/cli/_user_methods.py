"""The methods ``fepg run`` and ``fepg compare`` run on a user's task: each method of the
family with its own defaults, the requests it makes, and how it is built."""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._common import UsageError

__all__ = [
    "DEFAULT_METHODS",
    "REQUIRED",
    "USER_BUDGET",
    "USER_EXPLORATION",
    "USER_METHODS",
    "UserMethod",
    "request_names",
    "runnable_methods",
]

USER_BUDGET = 200
"""The default budget of a user task, in rollouts."""

USER_EXPLORATION = 1.0
"""σ₀ of the parameter-space methods on a user task (they have no default of their own)."""


class Required:
    """The default of a setting that has none (it must be given with ``--set``)."""

    def __repr__(self) -> str:
        return "required"


REQUIRED = Required()


@dataclass(frozen=True)
class UserMethod:
    """How one method of the family runs on a user task.

    Attributes
    ----------
    label : str
        Its name in messages (the harness's label where it has one).
    asks : tuple of type
        The requests it makes (the method's own ``asks``).
    defaults : callable
        ``defaults(task) -> dict``: every setting and its default (``required`` where
        there is none).
    make : callable
        ``make(task, theta0 (P,), settings, seed) -> method``.
    """

    label: str
    asks: tuple
    defaults: Callable[[Any], dict]
    make: Callable[[Any, np.ndarray, dict, int], Any]


def _keywords(maker: Any, skip: tuple[str, ...]) -> dict[str, Any]:
    """The settings of a constructor or dataclass and their defaults, in its order."""
    if dataclasses.is_dataclass(maker):
        return {f.name: REQUIRED if f.default is dataclasses.MISSING else f.default
                for f in dataclasses.fields(maker) if f.init and f.name not in skip}  # fmt: skip
    out = {}
    for name, p in inspect.signature(maker).parameters.items():
        if name in skip or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            continue
        out[name] = REQUIRED if p.default is p.empty else p.default
    return out


def _rollouts_of(task: Any) -> int:
    """K of a gradient method on a task: the task's ``n_rollouts``, else the harness's K."""
    from fepg.harness import K

    k = getattr(task, "n_rollouts", None)
    return int(k) if isinstance(k, (int, np.integer)) and not isinstance(k, bool) and k >= 1 else K


def _gradient(estimator: type, step: type, label: str) -> UserMethod:
    """GradientDescent(estimator(...), θ₀, n_rollouts=K, step=step(...))."""
    from fepg.train import FixedStep, GradientDescent

    own, rule = _keywords(estimator, ()), _keywords(step, ())
    probe = step(1.0) if step is FixedStep else step()
    asks = tuple(GradientDescent(estimator(), np.zeros(1), n_rollouts=1, step=probe).asks)

    def defaults(task: Any) -> dict:
        return {**own, "n_rollouts": _rollouts_of(task), **rule}

    def make(task: Any, theta0: np.ndarray, s: dict, seed: int) -> Any:
        chosen = estimator(**{k: s[k] for k in own})
        return GradientDescent(chosen, theta0, n_rollouts=s["n_rollouts"],
                               step=step(**{k: s[k] for k in rule}))  # fmt: skip

    return UserMethod(label, asks, defaults, make)


def _search(cls: type, label: str) -> UserMethod:
    """A parameter-space method ``cls(θ₀, exploration, ..., seed=seed)``; PI2 gets the
    task's ``n_steps`` too."""
    own = _keywords(cls, ("theta0", "seed", "n_steps"))
    steps = "n_steps" in inspect.signature(cls).parameters

    def defaults(task: Any) -> dict:
        return {**own, "exploration": USER_EXPLORATION}

    def make(task: Any, theta0: np.ndarray, s: dict, seed: int) -> Any:
        if not steps:
            return cls(theta0, seed=seed, **s)
        n = getattr(task, "n_steps", None)
        if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1:
            raise UsageError(
                f"{label} needs the task's n_steps (the N of its per-step parameters (K, N, P)), "
                f"an integer >= 1; {type(task).__name__} has {n!r}"
            )
        return cls(theta0, n_steps=int(n), seed=seed, **s)

    return UserMethod(label, tuple(cls.asks), defaults, make)


def _pgpe(label: str) -> UserMethod:
    """ParameterGradient(PGPE(...), θ₀, exploration, step_size=α, ..., seed=seed)."""
    from fepg.gradients import PGPE
    from fepg.train import ParameterGradient

    gradient = _keywords(PGPE, ())
    own = _keywords(ParameterGradient, ("estimator", "theta0", "seed"))

    def defaults(task: Any) -> dict:
        return {**own, "exploration": USER_EXPLORATION, **gradient}

    def make(task: Any, theta0: np.ndarray, s: dict, seed: int) -> Any:
        return ParameterGradient(PGPE(**{k: s[k] for k in gradient}), theta0, seed=seed,
                                 **{k: s[k] for k in own})  # fmt: skip

    return UserMethod(label, tuple(ParameterGradient.asks), defaults, make)


def _methods() -> dict[str, UserMethod]:
    from fepg.gradients import FreeEnergy, LikelihoodRatio
    from fepg.harness import METHODS
    from fepg.train import CEM, CMAES, PI2, PIBB, EpisodicREPS, FixedStep, LineSearch, PoWER

    labels = {"cmaes": "CMA-ES", "pi2": "PI2"}
    labels.update({slug: m.label for slug, m in METHODS.items()})
    out = {
        "free-energy-line-search": (FreeEnergy, LineSearch),
        "likelihood-ratio-line-search": (LikelihoodRatio, LineSearch),
        "free-energy-fixed": (FreeEnergy, FixedStep),
        "likelihood-ratio-fixed": (LikelihoodRatio, FixedStep),
    }
    methods = {slug: _gradient(*pair, labels[slug]) for slug, pair in out.items()}
    search = {"pibb": PIBB, "cem": CEM, "cmaes": CMAES, "reps": EpisodicREPS, "power": PoWER}
    methods.update({slug: _search(cls, labels[slug]) for slug, cls in search.items()})
    methods["pgpe"] = _pgpe(labels["pgpe"])
    methods["pi2"] = _search(PI2, labels["pi2"])
    return methods


USER_METHODS: dict[str, UserMethod] = _methods()
"""The methods ``fepg run`` runs on a user task, by slug (the harness's where it has one)."""

DEFAULT_METHODS = ("free-energy-line-search", "pibb", "pi2")
"""The default method: the first of these whose requests the task answers."""


def request_names(kinds: Any) -> str:
    return ", ".join(k.__name__ for k in kinds)


def runnable_methods(answered: tuple) -> list[str]:
    return [slug for slug, m in USER_METHODS.items() if set(m.asks) <= set(answered)]
