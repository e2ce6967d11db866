"""The family harness's tasks, budgets, targets and method registry (grids, tuned settings).

Every method has a grid of :data:`N_CONFIGS` = 12 settings per task (``Method.grids``):
an episodic method 3 values of its own setting × the batch size K ∈ :data:`BATCH_SIZES`
(``n_rollouts``, rollouts per update), an online method 12 step sizes. ``CHOSEN`` holds the
settings the harness chose on the tuning seeds 1001..1003 in its last full run, the batch
size K included (recorded in ``benchmarks/results/bench_family.txt``, "Chosen settings").
A method without a ``CHOSEN`` entry for a task is ranked by ``bench_family.py`` but not
listed by ``fepg compare``.

The targets (:data:`TARGET`): on the via-point and rhythmic tasks the attainable optimum is
known (``task.optimum()``), so a run's progress is measured against it, the metric m*
at the cost's minimiser θ* (:func:`optimum_metric`); the arm has no known optimum and
keeps the relative target m ≤ τ m(θ₀).
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fepg.gradients import PGPE, FreeEnergy, LikelihoodRatio
from fepg.sde import SeedLike
from fepg.tasks import arm_tracking, episodic_tracking, rhythmic_task, via_point_task
from fepg.train import (
    CEM,
    CMAES,
    PI2,
    PIBB,
    EpisodicREPS,
    FixedStep,
    GradientDescent,
    LineSearch,
    ParameterGradient,
    PoWER,
)

__all__ = [
    "BATCH_SIZES",
    "BUDGETS",
    "CHOSEN",
    "DECAY",
    "EPISODE",
    "EVAL_SEEDS",
    "HAVE_CMA",
    "LOOSE",
    "METHODS",
    "N_CONFIGS",
    "ONLINE_EVERY",
    "ONLINE_STEPS",
    "QUICK_BUDGETS",
    "QUICK_ONLINE_STEPS",
    "TARGET",
    "TASKS",
    "TASK_LABELS",
    "THRESHOLD",
    "TUNING_SEEDS",
    "UNIT",
    "K",
    "Method",
    "grid",
    "make_task",
    "optimum_metric",
    "setting_label",
    "theta0",
]

K = 10  # rollouts per update of a setting that does not name n_rollouts (CHOSEN's)
BATCH_SIZES = (3, 5, 10, 20)  # the tuned batch sizes K (n_rollouts) of every episodic method
N_CONFIGS = 12  # tuning configurations per method and task, every method alike
DECAY = 0.1  # FixedStep decay of the gradient methods: α_i = α / (1 + 0.1 i)
THRESHOLD = 0.01  # the strict target: within 1% of the attainable improvement (or of m(θ₀))
LOOSE = 0.1  # the loose target: within 10%
TUNING_SEEDS = (1001, 1002, 1003)
EVAL_SEEDS = tuple(range(10))
TASKS = ("via-point", "rhythmic", "arm")  # the slugs of fepg run and fepg compare
TASK_LABELS = {"via-point": "via point", "rhythmic": "rhythmic", "arm": "arm"}  # in tables
EPISODE = 500  # steps of an arm episode (one lap)
UNIT = {"via-point": "rollouts", "rhythmic": "rollouts", "arm": "steps"}
# budgets in the task's unit; the arm's 150 000 steps are 300 episodes; the online loops
# run ONLINE_STEPS of them (they converge within ~2000 steps: bench_pgsd_arm.py)
BUDGETS = {"via-point": 1000, "rhythmic": 2000, "arm": 300 * EPISODE}
QUICK_BUDGETS = {"via-point": 300, "rhythmic": 300, "arm": 40 * EPISODE}
ONLINE_STEPS, QUICK_ONLINE_STEPS, ONLINE_EVERY = 5000, 1000, 100
# what a task's targets are measured against: "optimum" (m − m* ≤ τ (m(θ₀) − m*), m* the
# metric at the task's exact optimum) or "relative" (m ≤ τ m(θ₀): no known optimum)
TARGET = {"via-point": "optimum", "rhythmic": "optimum", "arm": "relative"}

try:
    import cma  # noqa: F401

    HAVE_CMA = True
except ImportError:
    HAVE_CMA = False


def make_task(name: str, exploration: float | None = None) -> Any:
    """The task of one job.

    Parameters
    ----------
    name : str
        One of :data:`TASKS`.
    exploration : float, optional
        The action-space σ of the gradient methods; the task's default when None.

    Returns
    -------
    PrimitiveTask or EpisodicTracking
        With K = 10 rollouts per update.
    """
    options = {} if exploration is None else {"exploration": exploration}
    if name == "via-point":
        return via_point_task(n_rollouts=K, **options)
    if name == "rhythmic":
        return rhythmic_task(n_rollouts=K, **options)
    if name == "arm":
        return episodic_tracking(arm_tracking("pd"), n_rollouts=K, **options)
    raise ValueError(f"unknown task {name!r}; expected one of {TASKS}")


@functools.cache
def optimum_metric(name: str) -> float | None:
    """m*, the task's noiseless metric at its exact optimum θ*, computed once per process.

    Parameters
    ----------
    name : str
        One of :data:`TASKS`.

    Returns
    -------
    float or None
        ``make_task(name).optimum().metric`` where :data:`TARGET` says ``"optimum"`` (θ*
        minimises the noiseless cost, so a run may end with a metric below m*); None for a
        task without a known optimum (the arm).
    """
    if TARGET[name] != "optimum":
        return None
    return float(make_task(name).optimum().metric)


def theta0(task: Any) -> np.ndarray:
    """The start of a task's learning runs: ``task.theta0`` where it has one, else zeros.

    Parameters
    ----------
    task : PrimitiveTask or EpisodicTracking

    Returns
    -------
    ndarray, shape (P,)
    """
    return task.theta0 if hasattr(task, "theta0") else np.zeros(task.n_params)


def grid(**axes: Any) -> list[dict]:
    """Every combination of the axes, as a list of dicts.

    Parameters
    ----------
    **axes : sequence
        The values of each option.

    Returns
    -------
    list of dict
        One dict per combination, the last axis varying fastest.
    """
    names = list(axes)
    return [dict(zip(names, values, strict=True)) for values in itertools.product(*axes.values())]


@dataclass(frozen=True)
class Method:
    """How one method runs: its kind, its regime, and its grid of settings per task.

    An episodic method (``"gradient"`` or ``"ask_tell"``) is a method factory
    (``factory``) and a grid of settings per task: a job builds
    ``factory(θ₀, **setting)`` (with ``seed=`` the job's seed where the factory takes
    one), the same way :func:`fepg.harness.sweep` builds the methods of a user's sweep.

    Attributes
    ----------
    kind : str
        ``"gradient"`` (:class:`fepg.train.GradientDescent`), ``"ask_tell"`` or
        ``"online"`` (:func:`fepg.train.run_online`).
    grids : dict
        Task name -> list of settings (dicts).
    regime : str
        ``"a"`` (own noisy rollouts only) or ``"b"`` (noiseless costs counted).
    make : object
        Gradient: the estimator; ask/tell: ``(θ₀, setting, seed) -> method``, the
        factory called with the setting's keywords (made from ``factory`` when not
        given); online: ``"signed"`` or ``"model"``.
    label : str
        The method's name in tables and figures (the key is its slug, as ``fepg run
        --method`` spells it).
    uses : str
        What the method learns from.
    factory : callable or None
        The method factory ``factory(theta0, **setting) -> fepg.train.Method`` of an
        episodic method: ask/tell, given (a class or a ``functools.partial`` of one, with
        K = 10 rollouts per update bound, which a setting's ``n_rollouts`` overrides,
        taking ``seed``); gradient, made from the estimator and the regime
        (``GradientDescent`` with ``FixedStep(step_size, decay=0.1)`` in regime (a),
        ``LineSearch(step_size)`` in (b)). None online.
    task_args : tuple of str
        Attributes of the job's task passed to ``factory`` as keywords of the same name
        (PI2's ``n_steps``).
    """

    kind: str
    grids: dict
    regime: str = "a"
    make: object = None
    label: str = ""
    uses: str = "its own noisy rollouts"
    factory: Callable[..., Any] | None = None
    task_args: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.kind == "gradient" and self.factory is None:
            made = functools.partial(_gradient_descent, self.make, line_search=self.regime == "b")
            object.__setattr__(self, "factory", made)
        elif self.kind == "ask_tell" and self.make is None and self.factory is not None:
            object.__setattr__(self, "make", functools.partial(_with_setting, self.factory))

    @property
    def task_keys(self) -> tuple[str, ...]:
        """The keys of a setting that configure the task, not the method.

        A gradient method's ``exploration`` is the task's action-space σ
        (``make_task(task, exploration)``); every other key goes to ``factory``.

        Returns
        -------
        tuple of str
        """
        return ("exploration",) if self.kind == "gradient" else ()

    def applies(self, task: str) -> bool:
        """Whether the method runs on ``task`` (it has a grid for it).

        Parameters
        ----------
        task : str
            A task name.

        Returns
        -------
        bool
        """
        return task in self.grids


def _gradient_descent(
    estimator: Any,
    theta0: ArrayLike,
    *,
    step_size: float,
    n_rollouts: int = K,
    line_search: bool = False,
) -> GradientDescent:
    """The gradient methods' factory: K rollouts per update (10 unless given),
    ``FixedStep(step_size, decay=0.1)`` or ``LineSearch(step_size)``."""
    step = LineSearch(step_size) if line_search else FixedStep(step_size, decay=DECAY)
    return GradientDescent(estimator, theta0, n_rollouts=n_rollouts, step=step)


def _pgpe(
    theta0: ArrayLike,
    exploration: ArrayLike,
    *,
    step_size: float,
    n_rollouts: int = K,
    seed: SeedLike = None,
) -> ParameterGradient:
    """PGPE's factory: ``ParameterGradient(PGPE(), ...)``, K rollouts per update (10)."""
    return ParameterGradient(PGPE(), theta0, exploration, step_size=step_size,
                             n_rollouts=n_rollouts, seed=seed)  # fmt: skip


def _with_setting(
    factory: Callable[..., Any], theta0: ArrayLike, setting: dict, seed: SeedLike
) -> Any:
    """``factory(θ₀, **setting, seed=seed)``: an ask/tell method's ``make``."""
    return factory(theta0, **setting, seed=seed)


# the settings of the previous full tuning (6 settings per method at K = 10, 2026-12-16):
# the grids hold each method's second option at these values (``_tuned``)
_HELD = {
    "via-point": {
        "free-energy-fixed": {"exploration": 5.0, "step_size": 15.0},
        "likelihood-ratio-fixed": {"exploration": 5.0, "step_size": 15.0},
        "free-energy-line-search": {"exploration": 15.0, "step_size": 30.0},
        "likelihood-ratio-line-search": {"exploration": 15.0, "step_size": 30.0},
        "pibb": {"exploration": 300.0, "covariance_update": "decay"},
        "cem": {"exploration": 300.0, "elite_fraction": 0.2},
        "cmaes": {"exploration": 100.0},
        "reps": {"exploration": 300.0, "epsilon": 1.0},
        "power": {"exploration": 300.0, "std_update": "adapt"},
        "pgpe": {"exploration": 100.0, "step_size": 3.0},
    },
    "rhythmic": {
        "free-energy-fixed": {"exploration": 1.5, "step_size": 1e5},
        "likelihood-ratio-fixed": {"exploration": 1.5, "step_size": 1e5},
        "free-energy-line-search": {"exploration": 1.5, "step_size": 30.0},
        "likelihood-ratio-line-search": {"exploration": 1.5, "step_size": 100.0},
        "pibb": {"exploration": 100.0, "covariance_update": "decay"},
        "cem": {"exploration": 100.0, "elite_fraction": 0.5},
        "cmaes": {"exploration": 10.0},
        "reps": {"exploration": 100.0, "epsilon": 0.5},
        "power": {"exploration": 10.0, "std_update": "fixed"},
        "pgpe": {"exploration": 10.0, "step_size": 3000.0},
    },
    "arm": {
        "free-energy-fixed": {"exploration": 0.5, "step_size": 1.0},
        "likelihood-ratio-fixed": {"exploration": 2.0, "step_size": 1.0},
        "pibb": {"exploration": 3.0, "covariance_update": "adapt"},
        "cem": {"exploration": 1.0, "elite_fraction": 0.2},
        "cmaes": {"exploration": 1.0},
        "reps": {"exploration": 3.0, "epsilon": 1.0},
        "power": {"exploration": 1.0, "std_update": "fixed"},
        "pgpe": {"exploration": 0.3, "step_size": 10.0},
        "pgsd": {"step_size": 1.6},
        "true-gradient": {"step_size": 400.0},
    },
}

# the "Chosen settings" of benchmarks/results/bench_family.txt (tuned on seeds 1001..1003
# over 3 settings x K in BATCH_SIZES, full budgets, 2026-12-23): each method's setting
# where the harness is not re-tuned (fepg run, fepg compare)
_CHOSEN = {
    "via-point": {
        "free-energy-fixed": {"step_size": 15.0, "exploration": 5.0, "n_rollouts": 5},
        "likelihood-ratio-fixed": {"step_size": 5.0, "exploration": 5.0, "n_rollouts": 5},
        "free-energy-line-search": {"step_size": 300.0, "exploration": 15.0, "n_rollouts": 3},
        "likelihood-ratio-line-search": {"step_size": 100.0, "exploration": 15.0, "n_rollouts": 3},
        "pibb": {"exploration": 300.0, "covariance_update": "decay", "n_rollouts": 3},
        "pi2": {"exploration": 100.0, "n_rollouts": 10},
        "cem": {"exploration": 1000.0, "elite_fraction": 0.4, "n_rollouts": 5},
        "cmaes": {"exploration": 30.0, "n_rollouts": 10},
        "reps": {"exploration": 1000.0, "epsilon": 1.0, "n_rollouts": 3},
        "power": {"exploration": 300.0, "std_update": "adapt", "n_rollouts": 3},
        "pgpe": {"step_size": 0.3, "exploration": 100.0, "n_rollouts": 3},
    },
    "rhythmic": {
        "free-energy-fixed": {"step_size": 100000.0, "exploration": 1.5, "n_rollouts": 10},
        "likelihood-ratio-fixed": {"step_size": 100000.0, "exploration": 1.5, "n_rollouts": 10},
        "free-energy-line-search": {"step_size": 10.0, "exploration": 1.5, "n_rollouts": 10},
        "likelihood-ratio-line-search": {"step_size": 100.0, "exploration": 1.5, "n_rollouts": 10},
        "pibb": {"exploration": 100.0, "covariance_update": "decay", "n_rollouts": 20},
        "pi2": {"exploration": 100.0, "n_rollouts": 5},
        "cem": {"exploration": 100.0, "elite_fraction": 0.5, "n_rollouts": 20},
        "cmaes": {"exploration": 30.0, "n_rollouts": 5},
        "reps": {"exploration": 100.0, "epsilon": 0.5, "n_rollouts": 20},
        "power": {"exploration": 10.0, "std_update": "fixed", "n_rollouts": 10},
        "pgpe": {"step_size": 3000.0, "exploration": 10.0, "n_rollouts": 5},
    },
    "arm": {
        "free-energy-fixed": {"step_size": 1.0, "exploration": 0.5, "n_rollouts": 5},
        "likelihood-ratio-fixed": {"step_size": 1.0, "exploration": 2.0, "n_rollouts": 5},
        "pibb": {"exploration": 3.0, "covariance_update": "adapt", "n_rollouts": 10},
        "cem": {"exploration": 1.0, "elite_fraction": 0.2, "n_rollouts": 20},
        "cmaes": {"exploration": 0.3, "n_rollouts": 5},
        "reps": {"exploration": 3.0, "epsilon": 1.0, "n_rollouts": 10},
        "power": {"exploration": 3.0, "std_update": "fixed", "n_rollouts": 3},
        "pgpe": {"step_size": 100.0, "exploration": 0.3, "n_rollouts": 20},
        "pgsd": {"step_size": 0.8},
        "true-gradient": {"step_size": 100.0},
    },
}

_STD = {
    "via-point": (100.0, 300.0, 1000.0),
    "rhythmic": (10.0, 30.0, 100.0),
    "arm": (0.3, 1.0, 3.0),
}
_CMA_STD = {"via-point": (30.0, 100.0, 300.0), "rhythmic": (3.0, 10.0, 30.0),
            "arm": (0.3, 1.0, 3.0)}  # fmt: skip
_PI2_STD = {"via-point": (100.0, 300.0, 1000.0), "rhythmic": (30.0, 100.0, 300.0)}
_FIXED_STEP = {"via-point": (5.0, 15.0, 45.0), "rhythmic": (1e4, 3e4, 1e5),
               "arm": (0.1, 0.3, 1.0)}  # fmt: skip
_SEARCH_STEP = {"via-point": (30.0, 100.0, 300.0), "rhythmic": (10.0, 30.0, 100.0),
                "arm": (0.1, 0.3, 1.0)}  # fmt: skip
_PGPE_STEP = {"via-point": (0.3, 1.0, 3.0), "rhythmic": (300.0, 1000.0, 3000.0),
              "arm": (1.0, 10.0, 100.0)}  # fmt: skip
_PRIMITIVE_TASKS = ("via-point", "rhythmic")


def _factor_sqrt2(first: float) -> tuple[float, ...]:
    """12 step sizes on a factor-√2 grid from ``first`` (3 significant digits)."""
    return tuple(float(f"{first * 2 ** (i / 2):.3g}") for i in range(N_CONFIGS))


def _tuned(slug: str, own: dict, fixed: tuple[str, ...] = (), tasks=TASKS) -> dict:
    """A method's grid per task: 3 values of its own setting × K ∈ BATCH_SIZES.

    ``own`` maps the setting's name to its 3 values per task; ``fixed`` names the options
    held at the value the previous full tuning (6 settings at K = 10, ``_HELD``) chose.
    """
    out = {}
    for t in tasks:
        held = {k: _HELD[t][slug][k] for k in fixed}
        axes = {**{k: v[t] for k, v in own.items()}, **{k: (v,) for k, v in held.items()}}
        out[t] = grid(**axes, n_rollouts=BATCH_SIZES)
    return out


def _two_elites(grids: dict) -> dict:
    """CEM's grids with at least 2 elites per update: elite_fraction ≥ 2 / K (at K = 3 and 5
    a fraction of 0.2 keeps one elite, whose covariance is 0: CEM refuses it)."""
    return {t: [{**s, "elite_fraction": max(s["elite_fraction"], 2 / s["n_rollouts"])}
                for s in settings] for t, settings in grids.items()}  # fmt: skip


def _pi2(
    theta0: ArrayLike,
    exploration: ArrayLike,
    *,
    n_steps: int,
    n_rollouts: int = K,
    seed: SeedLike = None,
) -> PI2:
    """PI2's factory: ``PI2(θ₀, exploration, n_steps, n_rollouts=K, seed=seed)``, the task's
    ``n_steps`` passed by the job (``Method.task_args``), PI2's defaults otherwise."""
    return PI2(theta0, exploration, n_steps, n_rollouts=n_rollouts, seed=seed)


_FE = FreeEnergy(rho=1.0, rho_scale="range")
_LR = LikelihoodRatio()
_SEARCH_USES = "its own noisy rollouts and noiseless costs (counted)"
METHODS = {
    "free-energy-fixed": Method("gradient", _tuned("free-energy-fixed",
        {"step_size": _FIXED_STEP}, ("exploration",)), make=_FE),
    "likelihood-ratio-fixed": Method("gradient", _tuned("likelihood-ratio-fixed",
        {"step_size": _FIXED_STEP}, ("exploration",)), make=_LR),
    "free-energy-line-search": Method("gradient", _tuned("free-energy-line-search",
        {"step_size": _SEARCH_STEP}, ("exploration",), _PRIMITIVE_TASKS), regime="b",
        make=_FE, uses=_SEARCH_USES),
    "likelihood-ratio-line-search": Method("gradient", _tuned("likelihood-ratio-line-search",
        {"step_size": _SEARCH_STEP}, ("exploration",), _PRIMITIVE_TASKS), regime="b",
        make=_LR, uses=_SEARCH_USES),
    "pibb": Method("ask_tell", _tuned("pibb", {"exploration": _STD}, ("covariance_update",)),
        factory=functools.partial(PIBB, n_rollouts=K)),
    "pi2": Method("ask_tell", _tuned("pi2", {"exploration": _PI2_STD}, (), _PRIMITIVE_TASKS),
        factory=_pi2, task_args=("n_steps",),
        uses="its own noisy rollouts, each step's cost (step_rollouts)"),
    "cem": Method("ask_tell", _two_elites(_tuned("cem", {"exploration": _STD},
        ("elite_fraction",))), factory=functools.partial(CEM, n_rollouts=K)),
    "cmaes": Method("ask_tell", _tuned("cmaes", {"exploration": _CMA_STD}),
        factory=functools.partial(CMAES, n_rollouts=K)),
    "reps": Method("ask_tell", _tuned("reps", {"exploration": _STD}, ("epsilon",)),
        factory=functools.partial(EpisodicREPS, n_rollouts=K)),
    "power": Method("ask_tell", _tuned("power", {"exploration": _STD}, ("std_update",)),
        factory=functools.partial(PoWER, n_rollouts=K)),
    "pgpe": Method("ask_tell", _tuned("pgpe", {"step_size": _PGPE_STEP}, ("exploration",)),
        factory=_pgpe),
    "pgsd": Method("online", {"arm": grid(step_size=_factor_sqrt2(0.1))},
        make="signed", uses="one noisy trajectory and the model's sign matrix S"),
    "true-gradient": Method("online", {"arm": grid(step_size=_factor_sqrt2(50.0))},
        make="model", uses="one noisy trajectory and the model's exact Jacobians"),
}  # fmt: skip
_LABELS = {
    "free-energy-fixed": "free energy", "likelihood-ratio-fixed": "likelihood ratio",
    "free-energy-line-search": "free energy, line search",
    "likelihood-ratio-line-search": "likelihood ratio, line search", "pibb": "PI^BB",
    "pi2": "PI2", "cem": "CEM", "cmaes": "CMA-ES", "reps": "REPS", "power": "PoWER",
    "pgpe": "PGPE", "pgsd": "PGSD (online)", "true-gradient": "true gradient (online)",
}  # fmt: skip
METHODS = {slug: replace(m, label=_LABELS[slug]) for slug, m in METHODS.items()}
if not HAVE_CMA:
    del METHODS["cmaes"]

CHOSEN = {(m, t): s for t, by in _CHOSEN.items() for m, s in by.items() if m in METHODS}


def setting_label(setting: dict) -> str:
    """A setting as ``"name value, ..."`` (floats with ``:g``).

    Parameters
    ----------
    setting : dict

    Returns
    -------
    str
    """
    return ", ".join(f"{k} {v:g}" if isinstance(v, float) else f"{k} {v}"
                     for k, v in setting.items())  # fmt: skip
