"""PGSD on the two-link arm (PGSD paper §IV-A): online learning against baselines.

Set-up: ``fepg.tasks.arm_tracking(start)``: ``TwoLinkArm()`` (two 1 kg, 1 m rods in the
vertical plane, torque noise σ = 0.5 N m √s, dt = 0.008 s); the end effector follows
``LissajousPath()`` (an ellipse, one lap = 500 steps = 4 s), converted to joint space by
IK; features ``ArmFeatures`` (14 parameters, θ of shape (7, 2)); cost per step
``C = eᵀ Q e`` with Q = diag(1, 1, 0.01, 0.01), R = 0; S = each joint's angle and
velocity rows to its own torque, + sign; H = 5.

Methods, each online over 2000 steps (4 laps) from the PD controller θ_PD = ``task.theta0``.
The paper initialises every learner from "an initial PD controller": ``--start pd``
(default) is that, ``arm_tracking("pd")`` (kp = 40, kd = 8 per joint, no feedforward:
gravity alone leaves it 0.3 rad off). ``--start pd+ff`` (``arm_tracking("pd+ff")``) adds
the least-squares fit of the inverse-dynamics feedforward: a much stronger start, whose
cost is already within 10x of TV-LQR's, so it measures the last stretch of learning.

- PGSD: ``run_online`` with ``RecedingHorizon(task.signed_derivative())``
  (``SignedDerivative(S, Q, R, 5)``);
- true-gradient PG: the same learner with ``task.model_gradient()`` (``ModelGradient(Q, R, 5)``:
  exact closed-loop CasADi Jacobians in place of S: the paper's, whose Jacobians are taken
  "assuming we are following the policy θ"); "(open loop)": ``closed_loop=False``, the
  open-loop ∂s/∂u;
- PD: θ_PD fixed (``task.rollout``);
- TV-LQR: ``tracking_lqr`` about the 4-lap reference ``task.targets(n_steps)`` and
  feedforward ``task.feedforward(times)`` with the exact linearisation (R_lqr = 1e-6 I):
  the model-based lower bound;
- REINFORCE with resets to observed states (``run_online`` with ``Reinforce(...,
  resets=True)``: parameter noise, K = 8 episodes of 50 steps per update, restarted from the
  ongoing nominal trajectory's current state);
- REINFORCE without resets (``run_online`` with ``OnlineReinforce``): the K = 8 episodes of
  50 steps are consecutive pieces of the one ongoing trajectory, each with its own perturbed θ.

Noise: each evaluation seed gives one torque-noise stream ξ, shared by every
method (common random numbers: none of them explores). Step sizes: a factor-2
grid per learner (and for REINFORCE also σ ∈ {0.05, 0.2}), 2000 steps on each of 3
tuning seeds (disjoint from the evaluation seeds); the chosen α has the lowest mean
final-lap cost over the tuning seeds among those that never diverged; the largest stable α is the
largest grid value that did not diverge on any tuning seed (divergence: a
non-finite state, a final-lap cost > 10x PD's, or a final θ that, frozen, costs
> 10x PD's on a fresh lap). Stability check: PGSD and
true-gradient PG at half the largest stable α on every evaluation seed.

Reported: cost per lap (mean ± 95% t-interval over seeds of the mean per-step cost
of the lap); per seed the reduction vs PD of the mean step cost over the 250 steps
ending at step 250 and at step 2000 (same noise); the frozen final θ's cost on 2
fresh laps (new noise) vs PD on the same laps; PGSD final-lap / true-gradient
final-lap (median, max over seeds); PGSD / LQR final lap; REINFORCE / PGSD final lap;
and the sign-matrix validation (Theorem 1: ∂s_{t+h+1}/∂u_t = D (S + E_{t,h})) along the PGSD runs'
real closed-loop trajectories, with where ‖E‖ grows: the fraction of S's entries whose
sign the exact Jacobian shares (the issue's "sign of S's dominant entry", target ≥ 99%)
and, stricter, the fraction of rows whose largest entry is S's.

Run:  python benchmarks/bench_pgsd_arm.py            (full: 10 seeds, ~2-4 min on 2 cores)
      python benchmarks/bench_pgsd_arm.py --quick    (3 seeds, 1 lap: a smoke run)
      python benchmarks/bench_pgsd_arm.py --start pd+ff  (from PD + fitted feedforward)
      python benchmarks/bench_pgsd_arm.py --plot DIR (also write learning-curve and
                                                      sign-validation PNGs to DIR)
"""

from __future__ import annotations

import argparse
import datetime
import functools
import itertools
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from _common import met, source_fingerprint, t_interval  # noqa: E402
from scipy import stats  # noqa: E402

from fepg.gradients import LikelihoodRatio, validate_sign_matrix  # noqa: E402
from fepg.systems import closed_loop_rollout, multi_step_jacobians, tracking_lqr  # noqa: E402
from fepg.tasks import ARM_SIGN_MATRIX, ARM_STARTS, arm_tracking  # noqa: E402
from fepg.train import OnlineReinforce, RecedingHorizon, Reinforce, run_online  # noqa: E402

S_ARM = ARM_SIGN_MATRIX
R_LQR = np.full(2, 1e-6)
H = 5
LAP = 500
WINDOW = 250  # the "reduction at step k" is over steps k - WINDOW .. k - 1
EVAL_SEEDS = tuple(range(10))
TUNE_SEEDS = (1001, 1002, 1003)
FRESH_OFFSET = 10_000  # fresh-noise seed = FRESH_OFFSET + evaluation seed
FRESH_LAPS = 2
DIVERGE_FACTOR = 10.0
REINFORCE_SIGMAS = (0.05, 0.2)
GRIDS = {  # (α, σ): σ is the parameter noise of REINFORCE, unused by the others
    "PGSD": [(a, None) for a in 0.025 * 2.0 ** np.arange(9)],  # 0.025 .. 6.4
    "true-gradient PG": [(a, None) for a in 25.0 * 2.0 ** np.arange(9)],  # 25 .. 6400
    "true-gradient PG (open loop)": [(a, None) for a in 25.0 * 2.0 ** np.arange(9)],
    "REINFORCE (resets)": [
        (a, sg) for sg in REINFORCE_SIGMAS for a in 0.0025 * 2.0 ** np.arange(8)
    ],  # α 0.0025 .. 0.32
    "REINFORCE (no resets)": [
        (a, sg) for sg in REINFORCE_SIGMAS for a in 0.0025 * 2.0 ** np.arange(8)
    ],
}
TARGETS = {
    "reduction_final": 0.90,
    "reduction_250": 0.50,
    "frozen_fresh": 0.85,
    "tg_median": 1.25,
    "tg_max": 1.5,
    "lqr": 10.0,
    "reinforce_resets": 1.5,
    "reinforce_no_resets": 10.0,
    "support_sign": 0.99,
}

_SETUP: dict = {}


# == set-up (built once per process) =========================================================
def setup(start: str = "pd") -> dict:
    """The arm task ``arm_tracking(start)`` and the LQR controllers (cached per process).

    ``start`` ("pd" or "pd+ff") picks θ_PD = ``task.theta0`` on the first call of a
    process; later calls return the cache.
    """
    if not _SETUP:
        task = arm_tracking(start)
        if task.lap_steps != LAP or task.horizon != H:
            raise RuntimeError(
                f"arm_tracking has a lap of {task.lap_steps} steps and H = {task.horizon}; "
                f"this benchmark reports on LAP = {LAP}, H = {H}"
            )
        _SETUP.update(task=task, start=start, lqr={})
    return _SETUP


def estimator(method: str):
    task = setup()["task"]
    if method == "PGSD":
        return task.signed_derivative()
    if method == "true-gradient PG":
        return task.model_gradient()
    if method == "true-gradient PG (open loop)":
        return task.model_gradient(closed_loop=False)
    raise ValueError(method)


def policy_costs(theta, n_steps: int, seed: int) -> np.ndarray:
    """Per-step cost of the fixed policy θ over n_steps on noise stream `seed` (inf: diverged)."""
    task = setup()["task"]
    try:
        with np.errstate(all="ignore"):
            traj = task.rollout(theta, n_steps, seed=seed)
    except FloatingPointError:  # the frozen policy diverged (non-finite state)
        return np.full(n_steps, np.inf)
    except ValueError as exc:  # non-finite θ or controls
        if "NaN or inf" not in str(exc):
            raise
        return np.full(n_steps, np.inf)
    return task.step_costs(traj.states, traj.controls)


@functools.cache
def pd_costs(n_steps: int, seed: int) -> np.ndarray:
    """policy_costs of θ_PD, once per process (every tuning job of a seed compares with it)."""
    out = policy_costs(setup()["task"].theta0, n_steps, seed)
    out.flags.writeable = False
    return out


def lqr_costs(n_steps: int, seed: int) -> np.ndarray:
    st = setup()
    task = st["task"]
    if n_steps not in st["lqr"]:
        ff = task.feedforward(task.dt * np.arange(n_steps))
        st["lqr"][n_steps] = tracking_lqr(task.system, task.targets(n_steps), ff, task.Q, R_LQR)
    traj = closed_loop_rollout(task.system, st["lqr"][n_steps], task.s0, n_steps, seed=seed)
    return task.step_costs(traj.states, traj.controls)


def learn(method: str, setting: tuple, n_steps: int, seed: int):
    """One online run with setting (α, σ); None if it diverged (non-finite state or controls)."""
    alpha, sigma = setting
    if method == "REINFORCE (resets)":
        return run_reinforce_resets(alpha, sigma, n_steps, seed)
    if method == "REINFORCE (no resets)":
        return run_reinforce_no_resets(alpha, sigma, n_steps, seed)
    task = setup()["task"]
    try:
        with np.errstate(all="ignore"):
            learner = RecedingHorizon(estimator(method), step_size=float(alpha))
            return run_online(learner, task, task.theta0, n_steps=n_steps, seed=seed)
    except FloatingPointError:
        return None
    except ValueError as exc:  # θ overflowed: the controls became non-finite
        if "NaN or inf" not in str(exc):
            raise
        return None


# == REINFORCE with resets ====================================================================
# The paper's comparator: Gaussian parameter noise, K perturbed episodes of L steps per
# update, each restarted from the current state of the ongoing nominal trajectory (the
# "resets to observed states" variant); the nominal trajectory then advances L steps with
# the updated θ. Its per-step cost is the nominal rollout's, so the time axis matches the
# online learners (REINFORCE additionally uses K·L simulated steps per update).
REINFORCE_ROLLOUTS, REINFORCE_STEPS = 8, 50


def run_reinforce_resets(alpha: float, sigma: float, n_steps: int, seed: int):
    """The result, with per-step costs ``history["step_costs"]`` (n_steps,) and final θ, or
    None if it diverged."""
    task = setup()["task"]
    try:
        with np.errstate(all="ignore"):
            learner = Reinforce(
                LikelihoodRatio(), step_size=float(alpha), exploration=sigma,
                n_rollouts=REINFORCE_ROLLOUTS, episode_steps=REINFORCE_STEPS, resets=True,
            )  # fmt: skip
            # n_steps // L updates, each of K + 1 rollouts of L steps (every step counted)
            budget = (n_steps // REINFORCE_STEPS) * (REINFORCE_ROLLOUTS + 1) * REINFORCE_STEPS
            rec = run_online(learner, task, task.theta0, n_steps=budget, seed=seed)
    except FloatingPointError:
        return None
    except ValueError as exc:  # non-finite controls or episode costs
        if "NaN or inf" not in str(exc):
            raise
        return None
    return rec if np.all(np.isfinite(rec.history["step_costs"])) else None


# REINFORCE without resets: the same K and L, but the episodes are consecutive pieces of
# the one ongoing trajectory (no simulator, no restarts); its cost is that trajectory's.
def run_reinforce_no_resets(alpha: float, sigma: float, n_steps: int, seed: int):
    """The ongoing trajectory's result, or None if it diverged."""
    task = setup()["task"]
    try:
        with np.errstate(all="ignore"):
            learner = OnlineReinforce(
                LikelihoodRatio(), step_size=float(alpha), exploration=sigma,
                n_rollouts=REINFORCE_ROLLOUTS, episode_steps=REINFORCE_STEPS,
            )  # fmt: skip
            rec = run_online(learner, task, task.theta0, n_steps=n_steps, seed=seed)
    except FloatingPointError:
        return None
    except ValueError as exc:  # non-finite controls or episode costs
        if "NaN or inf" not in str(exc):
            raise
        return None
    return rec if np.all(np.isfinite(rec.history["step_costs"])) else None


LEARNERS = (
    "PGSD",
    "true-gradient PG",
    "true-gradient PG (open loop)",
    "REINFORCE (resets)",
    "REINFORCE (no resets)",
)
REINFORCES = LEARNERS[3:]


# == jobs (run in worker processes) ==========================================================
def tune_job(args):
    method, setting, seed, n_steps = args
    n_laps = n_steps // LAP
    pd_final = pd_costs(n_steps, seed)[-LAP:].mean()
    rec = learn(method, setting, n_steps, seed)
    if rec is None:
        return method, setting, seed, np.inf, True
    costs = rec.history["step_costs"]  # per step of the ongoing (nominal) trajectory
    final = costs[-LAP:].mean() if n_laps else costs.mean()
    diverged = not np.isfinite(final) or final > DIVERGE_FACTOR * pd_final
    # the learned θ must also hold up frozen, on a fresh lap from the lap start
    fresh_seed = FRESH_OFFSET + seed
    pd_fresh = pd_costs(LAP, fresh_seed).mean()
    frozen = policy_costs(rec.theta, LAP, fresh_seed).mean()
    diverged = diverged or not np.isfinite(frozen) or frozen > DIVERGE_FACTOR * pd_fresh
    return method, setting, seed, float(final), bool(diverged)


def eval_job(args):
    """Everything for one evaluation seed: per-step costs of each method, fresh laps, E."""
    seed, n_steps, alphas, half_alphas = args
    out = {"seed": seed, "costs": {}, "fresh": {}, "half": {}}
    fresh_seed = FRESH_OFFSET + seed
    n_fresh = FRESH_LAPS * LAP
    out["costs"]["PD"] = pd_costs(n_steps, seed)
    out["fresh"]["PD"] = pd_costs(n_fresh, fresh_seed).mean()
    out["costs"]["TV-LQR"] = lqr_costs(n_steps, seed)
    out["fresh"]["TV-LQR"] = lqr_costs(n_fresh, fresh_seed).mean()
    for method in LEARNERS:
        rec = learn(method, alphas[method], n_steps, seed)
        if rec is None:
            out["costs"][method] = np.full(n_steps, np.nan)
            out["fresh"][method] = np.nan
            continue
        out["costs"][method] = rec.history["step_costs"]  # the learning curve, per step
        out["fresh"][method] = policy_costs(rec.theta, n_fresh, fresh_seed).mean()
        if method == "PGSD":
            out["validation_traj"] = (rec.states, rec.controls)
        if method in REINFORCES:  # the stability target is PGSD's (and TG's) only
            continue
        half = learn(method, half_alphas[method], n_steps, seed)
        out["half"][method] = (
            np.nan if half is None else float(half.history["step_costs"][-LAP:].mean())
        )
        out["fresh"][method + " @ α_max/2"] = (
            np.nan if half is None else policy_costs(half.theta, n_fresh, fresh_seed).mean()
        )
    return out


# == statistics =============================================================================
def setting_label(setting: tuple) -> str:
    alpha, sigma = setting
    return f"α = {alpha:g}" + ("" if sigma is None else f", σ = {sigma:g}")


def window(costs: np.ndarray, end: int) -> float:
    return float(costs[max(end - WINDOW, 0) : end].mean())


def pct(x: float, width: int) -> str:
    """A reduction as a percentage; "diverged" when the cost is > 10x PD's (or not finite)."""
    if not np.isfinite(x) or x < 1 - DIVERGE_FACTOR:
        return f"{'diverged':>{width}s}"
    return f"{x:{width}.1%}"


# == sign-matrix validation =================================================================
def sign_validation(trajectories):
    """Theorem 1 along the PGSD runs' closed-loop trajectories (open-loop ∂s/∂u)."""
    arm = setup()["task"].system
    jacs, q2s, conds = [], [], []
    for states, controls in trajectories:
        a, b = arm.jacobians(states[:-1], controls)
        jacs.append(multi_step_jacobians(a, b, H))
        q2s.append(states[:-1, 1])
        mass = arm.mass_matrix(states[:-1, :2])
        conds.append(np.linalg.cond(mass))
    jac = np.concatenate(jacs)
    v = validate_sign_matrix(jac, S_ARM)
    vh = validate_sign_matrix(jac, S_ARM, per_horizon=True)
    q2, cond = np.concatenate(q2s), np.concatenate(conds)
    return jac, v, vh, q2, cond, jacs[0]


def report_validation(jac, v, vh, q2, cond, n_runs: int) -> None:
    print("\n## Sign-matrix validation along the PGSD runs' closed-loop trajectories")
    print(
        f"(open-loop ∂s_(t+h+1)/∂u_t from CasADi, H = {H}, {jac.shape[0]} steps of "
        f"{n_runs} run(s); one D for all h)"
    )
    print(f"  ε = max ‖E‖₂          {v.epsilon:.3f}")
    print(f"  median ‖E‖₂           {v.median:.3f}")
    print(f"  sign of S's entry right {v.support_sign_fraction:.4f}   per row (q1, q2, q̇1, q̇2): "
          f"{np.array2string(v.support_row_fraction, precision=4)}")  # fmt: skip
    print(f"  dominant-sign fraction {v.sign_fraction:.3f}   per row (q1, q2, q̇1, q̇2): "
          f"{np.array2string(v.row_fraction, precision=3)} (largest entry is S's)")  # fmt: skip
    print(f"  D                     {np.array2string(v.scale, precision=5)}")
    print(f"  ‖J − D S‖_F / ‖J‖_F   {v.relative_error:.3f}")
    print(f"  per-horizon D: ε = {vh.epsilon:.3f}, median ‖E‖₂ = {vh.median:.3f}")
    per_t = np.nanmax(v.norms, axis=1)  # ‖E_t‖ = max_h ‖E_{t,h}‖
    ok = np.isfinite(per_t)
    rho_q2 = stats.spearmanr(q2[ok], per_t[ok])[0]
    rho_cond = stats.spearmanr(cond[ok], per_t[ok])[0]
    rho_cos = stats.pearsonr(np.cos(q2[ok]), per_t[ok])[0]
    print(
        f"  where ‖E_t‖ = max_h ‖E_t,h‖ grows: Spearman ρ(‖E_t‖, q2) = {rho_q2:+.3f}, "
        f"ρ(‖E_t‖, cond M(q)) = {rho_cond:+.3f}; Pearson r(‖E_t‖, cos q2) = {rho_cos:+.3f}"
    )
    # dominant entry of the q̇1 row at h = 0 (B = dt M⁻¹ on the velocity rows)
    b0 = jac[:, 0]
    wrong_qd1 = np.abs(b0[:, 2, 1]) > np.abs(b0[:, 2, 0])
    edges = np.quantile(q2[ok], np.linspace(0, 1, 6))
    print("   q2 bin [rad]     cos q2   median ‖E_t‖  max ‖E_t‖  q̇1 row: u2 dominates  cond M")
    for lo, hi in itertools.pairwise(edges):
        sel = ok & (q2 >= lo) & (q2 <= hi)
        print(
            f"   [{lo:5.2f}, {hi:5.2f}]  {np.cos((lo + hi) / 2):+6.2f}   "
            f"{np.median(per_t[sel]):10.3f}  {per_t[sel].max():9.3f}  "
            f"{wrong_qd1[sel].mean():20.2f}  {np.median(cond[sel]):6.1f}"
        )


# == main ===================================================================================
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="3 seeds, 1 lap")
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument("--plot", metavar="DIR", help="write PNGs of the results to DIR")
    parser.add_argument(
        "--start", choices=ARM_STARTS, default="pd",
        help="initial controller: pure PD (the paper's) or PD + fitted feedforward",
    )  # fmt: skip
    args = parser.parse_args()
    n_laps = 1 if args.quick else 4
    n_steps = n_laps * LAP
    seeds = EVAL_SEEDS[:3] if args.quick else EVAL_SEEDS
    t_start = time.perf_counter()
    print("# PGSD arm benchmark (PGSD paper §IV-A)")
    print(
        f"date {datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')}, "
        f"Python {platform.python_version()}, numpy {np.__version__}, jobs {args.jobs}, "
        f"{'--quick' if args.quick else 'full'}: {len(seeds)} evaluation seeds {seeds}, "
        f"{n_steps} steps ({n_laps} lap(s) of {LAP}), H = {H}, start {args.start}"
    )
    print(f"fepg sources {source_fingerprint()}")

    with ProcessPoolExecutor(
        max_workers=args.jobs, initializer=setup, initargs=(args.start,)
    ) as pool:
        # -- step sizes ----------------------------------------------------------------
        jobs = [(m, a, s, n_steps) for m in LEARNERS for a in GRIDS[m] for s in TUNE_SEEDS]
        tune = list(pool.map(tune_job, jobs))
        alphas, half = {}, {}
        print(f"\n## Step-size tuning: tuning seeds {TUNE_SEEDS}, final-lap cost per step x1e4")
        for m in LEARNERS:
            rows = {a: [r for r in tune if r[0] == m and r[1] == a] for a in GRIDS[m]}
            mean_final = {a: np.mean([r[3] for r in rs]) for a, rs in rows.items()}
            stable = [a for a, rs in rows.items() if not any(r[4] for r in rs)]
            if not stable:
                raise SystemExit(f"{m}: every step size of the grid diverged")
            alphas[m] = min(stable, key=lambda a: mean_final[a])
            # the largest stable α at the chosen σ (the grid is ordered by α within σ)
            same_sigma = [a for a in GRIDS[m] if a[1] == alphas[m][1]]
            largest = max((a for a in stable if a[1] == alphas[m][1]), key=lambda a: a[0])
            half[m] = (largest[0] / 2, largest[1])
            for sg in sorted({a[1] for a in GRIDS[m]}, key=lambda x: -1 if x is None else x):
                cells = "  ".join(
                    f"{a[0]:g}:{'div' if a not in stable else f'{mean_final[a] * 1e4:.2f}'}"
                    for a in GRIDS[m]
                    if a[1] == sg
                )
                label = m if sg is None else f"{m}, σ = {sg:g}"
                print(f"  {label:36s} {cells}")
            top = (
                " (top of the grid: the true limit is higher)" if largest == same_sigma[-1] else ""
            )
            print(
                f"  {'':36s} chosen {setting_label(alphas[m])}; largest stable "
                f"α = {largest[0]:g}{top}"
            )

        # -- evaluation ---------------------------------------------------------------
        results = list(pool.map(eval_job, [(s, n_steps, alphas, half) for s in seeds]))

    methods = ("PD", *LEARNERS, "TV-LQR")
    costs = {m: np.stack([r["costs"][m] for r in results]) for m in methods}
    print(
        "\n## Cost per lap: mean per-step cost of the lap, mean ± 95% t-interval over seeds, x1e4"
    )
    print(f"  {'method':28s} " + "  ".join(f"{'lap ' + str(i + 1):>14s}" for i in range(n_laps)))
    for m in methods:
        per_lap = costs[m].reshape(len(seeds), n_laps, LAP).mean(-1)
        cells = []
        for i in range(n_laps):
            mu, hw = t_interval(per_lap[:, i])
            cells.append(f"{mu * 1e4:6.3f} ± {hw * 1e4:5.3f}")
        print(f"  {m:28s} " + "  ".join(cells))

    # -- per seed --------------------------------------------------------------------
    early, late = min(WINDOW, n_steps), n_steps
    print(
        f"\n## Per seed: reduction of the mean step cost vs PD (same noise) over steps "
        f"[{early - WINDOW}, {early}) and [{late - WINDOW}, {late}); frozen final θ on "
        f"{FRESH_LAPS} fresh laps vs PD; final-lap ratios"
    )
    header = (
        f"  {'seed':>4s}  {'PGSD@' + str(early):>9s} {'PGSD@' + str(late):>10s} "
        f"{'TG@' + str(early):>8s} {'TG@' + str(late):>8s}  {'PGSD frozen':>11s} "
        f"{'TG frozen':>9s}  {'PGSD/TG':>7s} {'PGSD/LQR':>8s} {'LQR@' + str(late):>9s}  "
        f"{'RF(resets)/PGSD':>15s} {'RF(none)/PGSD':>13s}"
    )
    print(header)
    keys = ("p_e", "p_l", "t_e", "t_l", "p_f", "t_f", "ptg", "plqr", "l_l", "rr", "rn")
    red = {k: [] for k in keys}
    for r in results:
        c = r["costs"]
        pd_e, pd_l = window(c["PD"], early), window(c["PD"], late)
        vals = {
            "p_e": 1 - window(c["PGSD"], early) / pd_e,
            "p_l": 1 - window(c["PGSD"], late) / pd_l,
            "t_e": 1 - window(c["true-gradient PG"], early) / pd_e,
            "t_l": 1 - window(c["true-gradient PG"], late) / pd_l,
            "p_f": 1 - r["fresh"]["PGSD"] / r["fresh"]["PD"],
            "t_f": 1 - r["fresh"]["true-gradient PG"] / r["fresh"]["PD"],
            "ptg": c["PGSD"][-LAP:].mean() / c["true-gradient PG"][-LAP:].mean(),
            "plqr": c["PGSD"][-LAP:].mean() / c["TV-LQR"][-LAP:].mean(),
            "l_l": 1 - window(c["TV-LQR"], late) / pd_l,
            # a diverged REINFORCE run (NaN costs) counts as infinitely worse
            "rr": np.nan_to_num(
                c["REINFORCE (resets)"][-LAP:].mean() / c["PGSD"][-LAP:].mean(), nan=np.inf
            ),
            "rn": np.nan_to_num(
                c["REINFORCE (no resets)"][-LAP:].mean() / c["PGSD"][-LAP:].mean(), nan=np.inf
            ),
        }
        for k, x in vals.items():
            red[k].append(x)
        print(
            f"  {r['seed']:4d}  {pct(vals['p_e'], 9)} {pct(vals['p_l'], 10)} {pct(vals['t_e'], 8)} "
            f"{pct(vals['t_l'], 8)}  {pct(vals['p_f'], 11)} {pct(vals['t_f'], 9)}  "
            f"{vals['ptg']:7.3f} {vals['plqr']:8.2f} {pct(vals['l_l'], 9)}  "
            f"{vals['rr']:15.1f} {vals['rn']:13.1f}"
        )
    red = {k: np.array(v) for k, v in red.items()}
    print(
        f"  {'min':>4s}  {pct(red['p_e'].min(), 9)} {pct(red['p_l'].min(), 10)} "
        f"{pct(red['t_e'].min(), 8)} {pct(red['t_l'].min(), 8)}  {pct(red['p_f'].min(), 11)} "
        f"{pct(red['t_f'].min(), 9)}  {'':7s} {'':8s} {pct(red['l_l'].min(), 9)}  "
        f"{red['rr'].min():15.1f} {red['rn'].min():13.1f}"
    )
    print(f"  PGSD final / true-gradient final: median {np.median(red['ptg']):.3f}, "
          f"max {red['ptg'].max():.3f}; PGSD / LQR final lap: median "
          f"{np.median(red['plqr']):.2f}, max {red['plqr'].max():.2f}")  # fmt: skip
    print(f"  frozen final θ on {FRESH_LAPS} fresh laps, mean step cost x1e4 (mean ± 95% CI):")
    stepped = [m for m in LEARNERS if m not in REINFORCES]
    for m in ("PD", *LEARNERS, *(f"{m} @ α_max/2" for m in stepped), "TV-LQR"):
        v = np.array([r["fresh"].get(m, np.nan) for r in results])
        pd_v = np.array([r["fresh"]["PD"] for r in results])
        bad = ~np.isfinite(v) | (v > DIVERGE_FACTOR * pd_v)
        mu, hw = t_interval(v[~bad]) if np.sum(~bad) > 1 else (np.nan, np.nan)
        print(
            f"    {m:40s} {mu * 1e4:8.3f} ± {hw * 1e4:6.3f} over {int((~bad).sum())} seeds; "
            f"diverged (> {DIVERGE_FACTOR:g}x PD or non-finite) on {int(bad.sum())}/{len(v)}"
        )

    # -- stability ---------------------------------------------------------------------
    print("\n## Stability at half the largest stable step size (every evaluation seed)")
    for m in stepped:
        finals = np.array([r["half"].get(m, np.nan) for r in results])
        pd_final = np.array([r["costs"]["PD"][-LAP:].mean() for r in results])
        bad = ~np.isfinite(finals) | (finals > DIVERGE_FACTOR * pd_final)
        print(
            f"  {m:28s} {setting_label(half[m])}: "
            f"diverged on {int(bad.sum())}/{len(finals)} seeds; "
            f"final-lap cost x1e4 median {np.nanmedian(finals) * 1e4:.3f}, "
            f"max {np.nanmax(finals) * 1e4:.3f} (PD {np.median(pd_final) * 1e4:.3f})"
        )

    # -- sign validation --------------------------------------------------------------
    trajectories = [r["validation_traj"] for r in results if "validation_traj" in r]
    jac, v, vh, q2, cond, jac0 = sign_validation(trajectories)
    report_validation(jac, v, vh, q2, cond, len(trajectories))

    # -- targets -----------------------------------------------------------------------
    print("\n## Targets (PGSD)")
    pl, pe, pf, ptg, plqr = red["p_l"], red["p_e"], red["p_f"], red["ptg"], red["plqr"]
    rows = [
        (
            f"≥ 90% below PD at step {late}, all seeds",
            pl.min() >= TARGETS["reduction_final"],
            f"min {pl.min():.1%}, median {np.median(pl):.1%}",
        ),
        (
            f"≥ 50% below PD by step {early}, all seeds",
            pe.min() >= TARGETS["reduction_250"],
            f"min {pe.min():.1%}, median {np.median(pe):.1%}",
        ),
        (
            "frozen final θ ≥ 85% below PD on fresh laps",
            pf.min() >= TARGETS["frozen_fresh"],
            f"min {pf.min():.1%}, median {np.median(pf):.1%}",
        ),
        (
            "PGSD final ≤ 1.25x true-gradient (median seed)",
            np.median(ptg) <= TARGETS["tg_median"],
            f"median {np.median(ptg):.3f}",
        ),
        (
            "PGSD final ≤ 1.5x true-gradient (every seed)",
            ptg.max() <= TARGETS["tg_max"],
            f"max {ptg.max():.3f}",
        ),
        (
            "PGSD final within 10x of TV-LQR",
            plqr.max() <= TARGETS["lqr"],
            f"max {plqr.max():.2f}, median {np.median(plqr):.2f}",
        ),
        (
            "REINFORCE with resets ends ≥ 1.5x PGSD (every seed)",
            red["rr"].min() >= TARGETS["reinforce_resets"],
            f"min {red['rr'].min():.1f}, median {np.median(red['rr']):.1f}",
        ),
        (
            "REINFORCE without resets ends ≥ 10x PGSD (every seed)",
            red["rn"].min() >= TARGETS["reinforce_no_resets"],
            f"min {red['rn'].min():.1f}, median {np.median(red['rn']):.1f}",
        ),
        (
            "sign of S's entry matches the exact Jacobian ≥ 99%",
            v.support_sign_fraction >= TARGETS["support_sign"],
            f"{v.support_sign_fraction:.4f} (rows {np.round(v.support_row_fraction, 4)})",
        ),
    ]
    for name, ok, detail in rows:
        print(f"  {met(bool(ok)):6s}  {name:54s} {detail}")

    print(f"\nwall time {time.perf_counter() - t_start:.1f} s")

    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        from fepg.plot import plot_learning_curves, plot_sign_validation

        os.makedirs(args.plot, exist_ok=True)
        records = {m: costs[m] for m in methods}
        fig = plot_learning_curves(records, bin_size=LAP // 10).figure
        fig.savefig(os.path.join(args.plot, "pgsd_arm_learning_curves.png"), dpi=100)
        n0 = jac0.shape[0]
        arm = setup(args.start)["task"].system
        fig = plot_sign_validation(
            validate_sign_matrix(jac0, S_ARM),
            jac0,
            S_ARM,
            t=arm.dt * np.arange(n0),
            state_names=arm.state_names,
            control_names=arm.control_names,
        )
        fig.savefig(os.path.join(args.plot, "pgsd_arm_sign_validation.png"), dpi=100)
        print(f"plots written to {args.plot}")


if __name__ == "__main__":
    main()
