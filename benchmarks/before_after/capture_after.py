"""The "after" record of `fepg.train`: the cases of ``capture_before.py``, new API.

The same cases, settings and ``<case>/<field>`` keys as ``capture_before.py`` (the API of
commit 96dab80), written with the redesigned episodic API, so that ``compare.py`` can
check them against ``before.npz`` bit for bit or to 1e-12 relative. What changed in the
calls:

- ``train(...)`` has no ``n_updates``: ``train_fe_rhythmic`` (``n_updates=5`` before) runs
  with a budget that does not bind and ``callback=lambda u, th, rec: u >= 5`` (stop after
  the 5th update);
- ``optimize_steps(pi2, ...)`` is ``optimize(pi2, ...)`` (case ``lq_pi2_optimize_steps``);
- ``train``'s history column ``noiseless_cost`` is ``cost`` now (the rename is in
  ``compare.py``'s ``FIELD_MAP``, not here), and ``metric`` is no longer recorded: for
  the ``train_*`` cases this script computes ``[task.noiseless_metric(th) for th in
  result.thetas[1:]]`` and stores it under the old key ``history/metric``;
- ``train``'s ``seed`` defaults to None now: every case passes its seed explicitly (they
  did before too);
- the streaming loops are ``run_online`` with a learner (``RecedingHorizon``,
  ``EpisodeGradient``, ``Reinforce``, ``OnlineReinforce``, ``JumpSignRule``);
- the :class:`fepg.train.LearningResult` is per update in every loop: the learners along
  one trajectory (``RecedingHorizon``, ``OnlineReinforce``, ``Reinforce(resets=True)``)
  keep the per-step ``costs`` and ``tracking`` of before in ``history/step_costs`` and
  ``history/step_tracking``, and ``RecedingHorizon`` its θ per step in
  ``history/step_thetas`` (stored under those keys, mapped in ``compare.py``'s
  ``FIELD_MAP``); their new per-update ``costs``, ``tracking`` and ``thetas`` are stored
  too and checked here against the per-step curves (:func:`check_per_update`).

Per case it stores, under ``<case>/<field>``: ``thetas``, ``costs``, every
``history/<column>`` but the wall time ``seconds``, and ``states``, ``controls`` and
``tracking`` where the :class:`fepg.train.LearningResult` has them; the one case that is
not a loop (``reinforce_gradient``) stores the fields of its
:class:`fepg.gradients.GradientEstimate`. ``_meta`` holds JSON (versions, the source,
each case's settings): it is printed by ``compare.py``, never compared.

Settings are the tests' and benchmarks' (``tests/test_family_lq.py``,
``fepg/harness/_registry.py``'s chosen settings, ``benchmarks/bench_pgsd_*.py``), so that
each run learns; the task factories' defaults unless the line says otherwise.

Run (see README.md)::

    cd /tmp && PYTHONPATH=/work/main /work/main/.venv/bin/python \\
        /work/main/benchmarks/before_after/capture_after.py --out /tmp/after.npz
    /work/main/.venv/bin/python /work/main/benchmarks/before_after/compare.py \\
        /work/main/benchmarks/before_after/before.npz /tmp/after.npz
"""

from __future__ import annotations

import os

# one BLAS thread: the same reductions in the same order on any machine and core count
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import fepg  # noqa: E402
from fepg.gradients import PGPE, FreeEnergy, LikelihoodRatio  # noqa: E402
from fepg.tasks import (  # noqa: E402
    arm_tracking,
    car_tracking,
    episodic_tracking,
    jump_task,
    linear_quadratic_task,
    rhythmic_task,
    via_point_task,
)
from fepg.train import (  # noqa: E402
    CEM,
    CMAES,
    PI2,
    PIBB,
    EpisodeGradient,
    EpisodicREPS,
    FixedStep,
    GradientDescent,
    JumpSignRule,
    LineSearch,
    OnlineReinforce,
    ParameterGradient,
    PoWER,
    RecedingHorizon,
    Reinforce,
    optimize,
    reinforce_gradient,
    run_online,
    train,
)

EXCLUDED_HISTORY = ("seconds",)  # wall time: never reproducible
FE = dict(rho=1.0, rho_scale="range")  # FreeEnergy(**FE): the paper's setting, the README's


# -- the cases ---------------------------------------------------------------------------
# name -> (settings, one line; run() -> LearningResult or GradientEstimate). Every task and
# estimator is built inside run(), so no case sees another's objects.

CASES: dict[str, tuple[str, Callable]] = {}


def case(name: str, settings: str):
    def register(run: Callable) -> Callable:
        if name in CASES:
            raise ValueError(f"case {name!r} twice")
        CASES[name] = (settings, run)
        return run

    return register


# train: the rollout-batch loop ----------------------------------------------------------

UNBOUNDED = 10**9  # a rollout budget no case reaches (train needs max_rollouts now)


def _with_metric(task: object, result: object) -> object:
    """``result`` with ``history["metric"]``, which train recorded before (and the new API
    does not promise to): the task's noiseless metric of the mean after each update,
    computed here and stored under the old key so that compare.py still compares it. If
    the loop did record a ``metric`` column, it must be the same numbers bit for bit."""
    metric = np.array([task.noiseless_metric(th) for th in result.thetas[1:]], dtype=float)
    recorded = result.history.get("metric")
    if recorded is not None and not np.array_equal(recorded, metric, equal_nan=True):
        raise RuntimeError("the recorded history['metric'] is not noiseless_metric(thetas[1:])")
    result.history["metric"] = metric
    return result


@case(
    "train_fe_linesearch",
    "train(FreeEnergy(rho=1, rho_scale='range'), via_point_task(), "
    "zeros(10), max_rollouts=120, seed=3), default step LineSearch()",
)
def _():
    task = via_point_task()
    return _with_metric(
        task, train(FreeEnergy(**FE), task, np.zeros(task.n_params), max_rollouts=120, seed=3)
    )


@case(
    "train_fe_fixedstep",
    "train(FreeEnergy(rho=1, rho_scale='range'), via_point_task(), "
    "zeros(10), max_rollouts=120, seed=3, step=FixedStep(15.0, decay=0.1))",
)
def _():
    task = via_point_task()
    return _with_metric(
        task,
        train(
            FreeEnergy(**FE),
            task,
            np.zeros(task.n_params),
            max_rollouts=120,
            seed=3,
            step=FixedStep(15.0, decay=0.1),
        ),
    )


@case(
    "train_lr_linesearch",
    "train(LikelihoodRatio(), via_point_task(), zeros(10), "
    "max_rollouts=120, seed=3), default step LineSearch()",
)
def _():
    task = via_point_task()
    return _with_metric(
        task, train(LikelihoodRatio(), task, np.zeros(task.n_params), max_rollouts=120, seed=3)
    )


@case(
    "train_fe_rhythmic",
    "train(FreeEnergy(rho=1, rho_scale='range'), rhythmic_task(), "
    "zeros(20), seed=3, max_rollouts=10**9, callback=lambda u, th, rec: u >= 5) "
    "(n_updates=5 before), default step LineSearch()",
)
def _():
    # n_updates=5 before: now a budget that does not bind and a callback stopping after
    # the 5th update
    task = rhythmic_task()
    result = train(
        FreeEnergy(**FE),
        task,
        np.zeros(task.n_params),
        max_rollouts=UNBOUNDED,
        seed=3,
        callback=lambda u, th, rec: u >= 5,
    )
    if result.n_updates != 5 or result.stopped != "callback":
        raise RuntimeError(f"train_fe_rhythmic: {result.n_updates} updates, {result.stopped!r}")
    return _with_metric(task, result)


# optimize on the via point (the harness's chosen settings, K = 10) ------------------------

VIA = "via_point_task(exploration=5.0), theta0 zeros(10); optimize(max_rollouts=100, seed=0)"


def _via(make: Callable) -> object:
    task = via_point_task(exploration=5.0)
    return optimize(make(np.zeros(task.n_params)), task, max_rollouts=100, seed=0)


@case("via_cem", f"CEM(theta0, 300.0, n_rollouts=10, elite_fraction=0.2, seed=0); {VIA}")
def _():
    return _via(lambda th: CEM(th, 300.0, n_rollouts=10, elite_fraction=0.2, seed=0))


@case("via_pibb", f"PIBB(theta0, 300.0, n_rollouts=10, covariance_update='decay', seed=0); {VIA}")
def _():
    return _via(lambda th: PIBB(th, 300.0, n_rollouts=10, covariance_update="decay", seed=0))


@case("via_reps", f"EpisodicREPS(theta0, 300.0, n_rollouts=10, epsilon=1.0, seed=0); {VIA}")
def _():
    return _via(lambda th: EpisodicREPS(th, 300.0, n_rollouts=10, epsilon=1.0, seed=0))


@case("via_power", f"PoWER(theta0, 300.0, n_rollouts=10, std_update='adapt', seed=0); {VIA}")
def _():
    return _via(lambda th: PoWER(th, 300.0, n_rollouts=10, std_update="adapt", seed=0))


@case("via_cmaes", f"CMAES(theta0, 100.0, n_rollouts=10, seed=0); {VIA}")
def _():
    return _via(lambda th: CMAES(th, 100.0, n_rollouts=10, seed=0))


@case(
    "via_pgpe",
    f"ParameterGradient(PGPE(), theta0, 100.0, step_size=3.0, n_rollouts=10, seed=0); {VIA}",
)
def _():
    return _via(
        lambda th: ParameterGradient(PGPE(), th, 100.0, step_size=3.0, n_rollouts=10, seed=0)
    )


@case(
    "via_gd_fe_fixedstep",
    "GradientDescent(FreeEnergy(rho=1, rho_scale='range'), theta0, "
    f"n_rollouts=10, step=FixedStep(15.0, decay=0.1)); {VIA}",
)
def _():
    return _via(
        lambda th: GradientDescent(
            FreeEnergy(**FE), th, n_rollouts=10, step=FixedStep(15.0, decay=0.1)
        )
    )


@case(
    "via_gd_fe_linesearch",
    "GradientDescent(FreeEnergy(rho=1, rho_scale='range'), theta0, "
    f"n_rollouts=10, step=LineSearch(30.0)); {VIA}",
)
def _():
    return _via(
        lambda th: GradientDescent(FreeEnergy(**FE), th, n_rollouts=10, step=LineSearch(30.0))
    )


@case(
    "via_gd_lr_fixedstep",
    "(extra) GradientDescent(LikelihoodRatio(), theta0, n_rollouts=10, "
    f"step=FixedStep(15.0, decay=0.1)); {VIA}",
)
def _():
    return _via(
        lambda th: GradientDescent(
            LikelihoodRatio(), th, n_rollouts=10, step=FixedStep(15.0, decay=0.1)
        )
    )


# optimize on the LQ task (tests/test_family_lq.py's methods at s = 3, with its convergence
# budgets and task seed 100 + s) ----------------------------------------------------------

LQ = "linear_quadratic_task(); optimize(max_rollouts={budget}, seed=103)"


def _lq(method: object, budget: int) -> object:
    return optimize(method, linear_quadratic_task(), max_rollouts=budget, seed=103)


@case(
    "lq_cem",
    "CEM([0.0], 1.0, n_rollouts=20, smoothing=0.05, extra_std=0.1, seed=3); "
    + LQ.format(budget=4000),
)
def _():
    return _lq(CEM([0.0], 1.0, n_rollouts=20, smoothing=0.05, extra_std=0.1, seed=3), 4000)


@case(
    "lq_pibb",
    "PIBB([0.0], 1.0, n_rollouts=100, covariance_update='adapt', min_std=0.4, "
    "seed=3); " + LQ.format(budget=6000),
)
def _():
    method = PIBB([0.0], 1.0, n_rollouts=100, covariance_update="adapt", min_std=0.4, seed=3)
    return _lq(method, 6000)


@case(
    "lq_reps",
    "EpisodicREPS([0.0], 1.0, n_rollouts=100, epsilon=0.1, min_std=0.4, seed=3); "
    + LQ.format(budget=6000),
)
def _():
    return _lq(EpisodicREPS([0.0], 1.0, n_rollouts=100, epsilon=0.1, min_std=0.4, seed=3), 6000)


@case(
    "lq_power",
    "PoWER([0.0], 1.0, n_rollouts=100, n_best=300, eliteness=3.0, memory=5, "
    "std_update='adapt', min_std=0.4, seed=3); " + LQ.format(budget=6000),
)
def _():
    return _lq(
        PoWER(
            [0.0],
            1.0,
            n_rollouts=100,
            n_best=300,
            eliteness=3.0,
            memory=5,
            std_update="adapt",
            min_std=0.4,
            seed=3,
        ),
        6000,
    )


@case("lq_cmaes", "CMAES([0.0], 1.0, n_rollouts=100, seed=3); " + LQ.format(budget=10000))
def _():
    return _lq(CMAES([0.0], 1.0, n_rollouts=100, seed=3), 10000)


@case(
    "lq_pgpe",
    "ParameterGradient(PGPE(symmetric=True), [-0.5], 0.2, step_size=0.01, "
    "n_rollouts=40, seed=3); " + LQ.format(budget=6000),
)
def _():
    return _lq(
        ParameterGradient(PGPE(symmetric=True), [-0.5], 0.2, step_size=0.01, n_rollouts=40, seed=3),
        6000,
    )


@case("lq_pi2", "PI2([0.0], 0.3, n_steps=20, n_rollouts=20, seed=3); " + LQ.format(budget=8000))
def _():
    task = linear_quadratic_task()
    return _lq(PI2([0.0], 0.3, task.n_steps, n_rollouts=20, seed=3), 8000)


@case(
    "lq_pi2_optimize_steps",
    "optimize(PI2([0.0], 0.3, n_steps=20, n_rollouts=20, "
    "seed=3), linear_quadratic_task(), max_rollouts=8000, seed=103) (optimize_steps before)",
)
def _():
    task = linear_quadratic_task()
    method = PI2([0.0], 0.3, task.n_steps, n_rollouts=20, seed=3)
    return optimize(method, task, max_rollouts=8000, seed=103)  # optimize_steps before


@case(
    "lq_gd_fe_fixedstep",
    "(extra) GradientDescent(FreeEnergy(rho=0.1), [-0.5], n_rollouts=20, "
    "step=FixedStep(0.03, decay=0.05)); "
    + LQ.format(budget=4000)
    + " (tests/test_family_interface.py)",
)
def _():
    return _lq(
        GradientDescent(
            FreeEnergy(rho=0.1), [-0.5], n_rollouts=20, step=FixedStep(0.03, decay=0.05)
        ),
        4000,
    )


# optimize on the arm's episodes (one 500-step lap each, the harness's arm settings) --------

ARM_EP = (
    "episodic_tracking(arm_tracking()) (one 500-step lap, K=10); "
    "optimize(max_rollouts=20, seed=0) = 2 updates"
)


@case(
    "arm_episodic_pibb",
    f"PIBB(task.theta0, 0.3, n_rollouts=10, covariance_update='adapt', seed=0); {ARM_EP}",
)
def _():
    task = episodic_tracking(arm_tracking())
    method = PIBB(task.theta0, 0.3, n_rollouts=10, covariance_update="adapt", seed=0)
    return optimize(method, task, max_rollouts=20, seed=0)


@case("arm_episodic_cmaes", f"CMAES(task.theta0, 1.0, n_rollouts=10, seed=0); {ARM_EP}")
def _():
    task = episodic_tracking(arm_tracking())
    return optimize(CMAES(task.theta0, 1.0, n_rollouts=10, seed=0), task, max_rollouts=20, seed=0)


# PGSD and the true gradient on tracking tasks ------------------------------------------


@case(
    "online_arm_pgsd",
    "run_online(task.signed_derivative(), arm_tracking(), task.theta0, "
    "step_size=0.4, n_steps=300, seed=0)",
)
def _():
    task = arm_tracking()
    return run_online(
        RecedingHorizon(task.signed_derivative(), step_size=0.4),
        task,
        task.theta0,
        n_steps=300,
        seed=0,
    )


@case(
    "online_arm_model_gradient",
    "run_online(task.model_gradient(), arm_tracking(), "
    "task.theta0, step_size=0.4, n_steps=300, seed=0)",
)
def _():
    task = arm_tracking()
    return run_online(
        RecedingHorizon(task.model_gradient(), step_size=0.4),
        task,
        task.theta0,
        n_steps=300,
        seed=0,
    )


@case(
    "online_arm_model_gradient_a400",
    "(extra) run_online(task.model_gradient(), "
    "arm_tracking(), task.theta0, step_size=400.0, n_steps=300, seed=0) (bench_pgsd_arm's "
    "chosen α)",
)
def _():
    task = arm_tracking()
    return run_online(
        RecedingHorizon(task.model_gradient(), step_size=400.0),
        task,
        task.theta0,
        n_steps=300,
        seed=0,
    )


@case(
    "online_car_pgsd",
    "run_online(task.signed_derivative(), car_tracking(), task.theta0, "
    "step_size=0.02, n_steps=300, seed=0) (bench_pgsd_car's chosen α)",
)
def _():
    task = car_tracking()
    return run_online(
        RecedingHorizon(task.signed_derivative(), step_size=0.02),
        task,
        task.theta0,
        n_steps=300,
        seed=0,
    )


@case(
    "episodic_arm_pgsd",
    "run_episodic(task.signed_derivative(), arm_tracking(), "
    "task.theta0, step_size=0.01, n_updates=2, episode_steps=100, seed=0)",
)
def _():
    task = arm_tracking()
    learner = EpisodeGradient(task.signed_derivative(), step_size=0.01, episode_steps=100)
    return run_online(learner, task, task.theta0, n_steps=200, seed=0)


# parameter-space REINFORCE on the arm ----------------------------------------------------


@case(
    "reinforce_arm",
    "run_reinforce(LikelihoodRatio(), arm_tracking(), task.theta0, "
    "step_size=0.02, sigma=0.2, n_updates=2, episode_steps=100, seed=0), resets=False, "
    "n_rollouts=10 (default)",
)
def _():
    task = arm_tracking()
    learner = Reinforce(
        LikelihoodRatio(), step_size=0.02, exploration=0.2, episode_steps=100, resets=False
    )
    return run_online(learner, task, task.theta0, n_steps=2 * 11 * 100, seed=0)


@case(
    "reinforce_arm_resets",
    "run_reinforce(LikelihoodRatio(), arm_tracking(), task.theta0, "
    "step_size=0.02, sigma=0.2, n_updates=2, episode_steps=100, seed=0), resets=True, "
    "n_rollouts=10 (default)",
)
def _():
    task = arm_tracking()
    learner = Reinforce(
        LikelihoodRatio(), step_size=0.02, exploration=0.2, episode_steps=100, resets=True
    )
    return run_online(learner, task, task.theta0, n_steps=2 * 11 * 100, seed=0)


@case(
    "reinforce_online_arm",
    "run_reinforce_online(LikelihoodRatio(), arm_tracking(), "
    "task.theta0, step_size=0.02, sigma=0.2, n_steps=400, n_rollouts=4, episode_steps=50, "
    "seed=0) (2 updates)",
)
def _():
    task = arm_tracking()
    learner = OnlineReinforce(
        LikelihoodRatio(), step_size=0.02, exploration=0.2, n_rollouts=4, episode_steps=50
    )
    return run_online(learner, task, task.theta0, n_steps=400, seed=0)


@case(
    "reinforce_gradient_arm",
    "reinforce_gradient(LikelihoodRatio(), arm_tracking(), "
    "task.theta0, sigma=0.2, n_rollouts=8, episode_steps=50, seed=0) "
    "(a GradientEstimate)",
)
def _():
    task = arm_tracking()
    return reinforce_gradient(
        LikelihoodRatio(),
        task,
        task.theta0,
        exploration=0.2,
        n_rollouts=8,
        episode_steps=50,
        seed=0,
    )


# the quadruped jump --------------------------------------------------------------------


@case(
    "jump",
    "learn_jump(jump_task(), task.theta0, step_size=0.002, seed=100) (100 trials, "
    "tests/test_jump_toy.py)",
)
def _():
    task = jump_task()
    n = task.train_states.shape[0]
    return run_online(JumpSignRule(step_size=0.002), task, task.theta0, n_steps=n, seed=100)


# -- flattening and the run --------------------------------------------------------------

ESTIMATE_FIELDS = (
    "gradient",
    "stderr",
    "value",
    "value_stderr",
    "ess",
    "n_paths",
    "per_sample",
    "weights",
)


def check_per_update(name: str, result: object) -> None:
    """A learner's per-update ``costs``, ``tracking`` (and ``thetas``) are its per-step
    curves at the updates, bit for bit: for ``RecedingHorizon`` (with
    ``history["step_thetas"]``) the step costs from step H−1 on and θ at steps 0, H, ..., N;
    else (REINFORCE along one trajectory) the mean of each update's equal share of steps."""
    history = result.history
    step_costs, step_tracking = history["step_costs"], history["step_tracking"]
    u = len(result.costs)
    if "step_thetas" in history:
        h = len(step_costs) - u + 1  # updates from step H − 1 on
        steps = history["step_thetas"]
        same = (
            np.array_equal(result.costs, step_costs[h - 1 :])
            and np.array_equal(result.tracking, step_tracking[h - 1 :])
            and np.array_equal(result.costs, step_costs[history["step"].astype(int)])
            and np.array_equal(result.thetas, steps[[0, *range(h, len(steps))]])
        )
    else:
        costs = step_costs.reshape(u, -1).mean(1)
        tracking = step_tracking.reshape(u, -1).mean(1)
        same = np.array_equal(result.costs, costs) and np.array_equal(result.tracking, tracking)
    if not same:
        raise RuntimeError(
            f"{name}: the per-update costs, tracking or thetas are not the per-step curves'"
        )


def fields(result: object) -> dict[str, np.ndarray]:
    """The stored arrays of one result: ``thetas``, ``costs``, ``history/<column>``
    (no ``seconds``; the per-step curves ``history/step_*`` too), ``states``,
    ``controls``, ``tracking`` where present; the fields of a GradientEstimate."""
    if hasattr(result, "thetas"):
        out = {"thetas": result.thetas, "costs": result.costs}
        for name, column in result.history.items():
            if name not in EXCLUDED_HISTORY:
                out[f"history/{name}"] = column
        for name in ("states", "controls", "tracking"):
            value = getattr(result, name, None)
            if value is not None:
                out[name] = value
    else:
        out = {name: getattr(result, name) for name in ESTIMATE_FIELDS}
    return {k: np.array(v, dtype=float) for k, v in out.items()}


def source_commit(path: Path) -> str:
    try:
        return subprocess.run(
            ["git", "-C", str(path), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", help="the .npz to write (required unless --list)")
    parser.add_argument("--cases", help="comma-separated subset of the cases (default: all)")
    parser.add_argument("--list", action="store_true", help="print the cases and exit")
    args = parser.parse_args(argv)
    if args.list:
        for name, (settings, _) in CASES.items():
            print(f"{name}: {settings}")
        return 0
    if args.out is None:
        parser.error("--out is required")
    names = list(CASES) if args.cases is None else args.cases.split(",")
    unknown = [n for n in names if n not in CASES]
    if unknown:
        parser.error(f"unknown cases {unknown}; --list shows them")
    source = Path(fepg.__file__).resolve().parent.parent
    print(f"fepg from {fepg.__file__} (commit {source_commit(source)})", flush=True)
    arrays: dict[str, np.ndarray] = {}
    seconds: dict[str, float] = {}
    start = time.perf_counter()
    for name in names:
        settings, run = CASES[name]
        tic = time.perf_counter()
        result = run()
        seconds[name] = time.perf_counter() - tic
        if "step_costs" in getattr(result, "history", {}):
            check_per_update(name, result)
        stored = fields(result)
        for field, value in stored.items():
            arrays[f"{name}/{field}"] = value
        summary = ""
        if "costs" in stored and stored["costs"].size:
            c = stored["costs"]
            summary = f"costs[0] {c[0]:.6g} -> costs[-1] {c[-1]:.6g}"
        print(f"{seconds[name]:6.2f} s  {name:32s} {len(stored):2d} fields  {summary}", flush=True)
    total = time.perf_counter() - start
    import cma
    import scipy

    try:
        import casadi

        casadi_version = casadi.__version__
    except ImportError:
        casadi_version = None
    meta = {
        "fepg_file": fepg.__file__,
        "fepg_commit": source_commit(source),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "cma": cma.__version__,
        "casadi": casadi_version,
        "machine": platform.machine(),
        "cases": {n: CASES[n][0] for n in names},
        "seconds": {**seconds, "total": total},
    }
    arrays["_meta"] = np.array(json.dumps(meta, sort_keys=True))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, **arrays)
    print(
        f"{len(names)} cases, {len(arrays) - 1} arrays, {total:.1f} s; wrote {out} "
        f"({out.stat().st_size / 1e6:.3f} MB)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
