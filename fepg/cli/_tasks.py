"""What ``fepg run`` and ``fepg list`` know: the tasks, the methods of each, their defaults.

A :class:`Recipe` says how one method runs on one task: the loop (``"train"``:
:func:`fepg.train.train`, checkpointed; ``"optimize"``: :func:`fepg.train.optimize`;
``"online"``: :func:`fepg.train.run_online` with :class:`~fepg.train.RecedingHorizon`;
``"jump"``: the same loop with :class:`~fepg.train.JumpSignRule`),
the unit of its budget and its default budget.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from fepg.harness import CHOSEN, METHODS, TASK_LABELS

__all__ = ["COMPARE_TASKS", "RECIPES", "TASKS", "Recipe", "compare_methods"]


@dataclass(frozen=True)
class Recipe:
    """How one method runs on one task.

    Attributes
    ----------
    loop : str
        ``"train"``, ``"optimize"``, ``"online"`` or ``"jump"``.
    unit : str
        ``"rollouts"``, ``"steps"`` or ``"trials"``: what the budget counts.
    budget : int
        The default budget in that unit.
    settings : dict
        The method's options (step sizes, σ₀, ...).
    about : str
        One line for ``fepg list``.
    harness : str
        The harness's name of the method (``fepg.harness.METHODS``), or "".
    """

    loop: str
    unit: str
    budget: int
    settings: dict = field(default_factory=dict)
    about: str = ""
    harness: str = ""


TASKS = {
    "via-point": "point attractor through p* = 0.2 at t* = 0.3 s (free-energy paper, Fig. 1)",
    "rhythmic": "limit cycle tracking cos(2πt), two periods (free-energy paper, Fig. 2)",
    "arm": "two-link arm on a Lissajous lap, θ₀ = PD (PGSD paper)",
    "car": "RC car on a figure-eight track, θ₀ = PD (PGSD paper)",
    "jump": "the quadruped-jump toy: weight shift before a step, H = 1 sign rule",
    "lq": "scalar discounted linear-quadratic problem with closed forms, gain k₀ = -0.5",
}
COMPARE_TASKS = TASK_LABELS  # the harness's tasks, by their slugs (one spelling everywhere)


def compare_methods(task: str) -> list[str]:
    """The method slugs ``fepg compare`` runs on a task (those the harness tuned on it).

    Parameters
    ----------
    task : str
        A key of :data:`COMPARE_TASKS`.

    Returns
    -------
    list of str
    """
    return [slug for slug in METHODS if (slug, task) in CHOSEN]


def _family(task: str, unit: str, budget: int) -> dict[str, Recipe]:
    """The harness's episodic methods on a task, with its tuned settings."""
    out = {}
    for slug in compare_methods(task):
        spec = METHODS[slug]
        if spec.kind == "online":
            continue
        out[slug] = Recipe(
            "optimize",
            unit,
            budget,
            dict(CHOSEN[slug, task]),
            f"{spec.label} (fepg.train.optimize), the harness's tuned setting",
            slug,
        )
    return out


def _primitive(budget: int) -> dict[str, Recipe]:
    return {
        "free-energy": Recipe(
            "train",
            "rollouts",
            budget,
            {"rho": 1.0, "rho_scale": "range"},
            "free-energy gradient with the line search (fepg.train.train)",
        ),
        "likelihood-ratio": Recipe(
            "train",
            "rollouts",
            budget,
            {},
            "likelihood-ratio gradient with the line search (fepg.train.train)",
        ),
    }


RECIPES: dict[str, dict[str, Recipe]] = {
    "via-point": {**_primitive(100), **_family("via-point", "rollouts", 200)},
    "rhythmic": {**_primitive(600), **_family("rhythmic", "rollouts", 600)},
    "arm": {
        "pgsd": Recipe(
            "online",
            "steps",
            2000,
            {"step_size": CHOSEN["pgsd", "arm"]["step_size"]},
            "PGSD along one trajectory (fepg.train.run_online), the harness's step",
            "pgsd",
        ),
        "true-gradient": Recipe(
            "online",
            "steps",
            2000,
            {"step_size": CHOSEN["true-gradient", "arm"]["step_size"]},
            "true gradient along one trajectory (run_online), the harness's step",
            "true-gradient",
        ),
        **_family("arm", "steps", 50_000),
    },
    "car": {
        "pgsd": Recipe(
            "online",
            "steps",
            1335,
            {"step_size": 0.02},
            "PGSD along one trajectory (fepg.train.run_online), 3 laps",
        ),
        "true-gradient": Recipe(
            "online",
            "steps",
            1335,
            {"step_size": 4.0},
            "true gradient along one trajectory (run_online), 3 laps",
        ),
    },
    "jump": {
        "sign-rule": Recipe(
            "jump",
            "trials",
            300,
            {"step_size": 0.002},
            "the H = 1 sign rule, one trial per state (run_online, JumpSignRule)",
        ),
    },
    "lq": {
        "likelihood-ratio": Recipe(
            "optimize",
            "rollouts",
            2000,
            {"estimator": "likelihood ratio", "step_size": 0.03, "decay": 0.05, "n_rollouts": 20},
            "GradientDescent(LikelihoodRatio()), FixedStep(0.03, decay=0.05), K = 20",
        ),
        "free-energy": Recipe(
            "optimize",
            "rollouts",
            2000,
            {
                "estimator": "free energy",
                "rho": 0.1,
                "step_size": 0.03,
                "decay": 0.05,
                "n_rollouts": 20,
            },
            "GradientDescent(FreeEnergy(rho=0.1)), FixedStep(0.03, decay=0.05), K = 20",
        ),
    },
}
