"""PGSD on the RC car (PGSD paper §IV-B): online learning from a PD controller.

Set-up: ``fepg.tasks.car_tracking()``: ``RCCar()`` (dynamic bicycle, linear tyres, 1.5 kg,
dt = 0.02 s, additive acceleration noise σ = (0.05, 0.05, 0.2)) on ``FigureEightTrack()``
(lap 8.91 s ≈ 445 steps, 2 m/s on the large loop, 1.5 m/s on the small one), in the error
state e = (e_lon, e_lat, e_ψ, ė_lon, ė_lat, ė_ψ); features ``CarFeatures`` (12 features,
θ of shape (12, 2) with the 16 free entries of ``CarFeatures.mask()``); costs per step
``C = eᵀ Q e + c(u)`` with Q = diag(1, 1, 0.1, 0, 0, 0) [per m², m², rad²] (the paper's
longitudinal, lateral and angular deviation; the angle weighs less because the body
slip angle of a car cornering on real tyres, ≈ 0.05–0.09 rad here, cannot be
removed by any controller) and ``ControlCost.for_car`` (controls out of the valid
ranges, and changes above 0.05 throttle / 0.02 rad per step; weights 10), R = 0;
S = ``CAR_SIGN_MATRIX`` (throttle → e_lon, ė_lon; steering → e_lat, e_ψ, ė_lat, ė_ψ;
all +); H = 25.

Methods, each online over 4 laps (1780 steps) from the PD controller θ_PD = ``task.theta0``
(``CarFeatures.pd_theta``: kinematic feedforward + PD on the deviations):

- PGSD: ``run_online`` with ``RecedingHorizon(task.signed_derivative())``
  (``SignedDerivative(S, Q, R, 25)``) and the task's mask and control cost;
- true-gradient PG: the same learner with ``task.model_gradient()`` (``ModelGradient(Q, R, 25)``:
  exact closed-loop CasADi Jacobians, including ∂φ/∂s of the policy, in place of S);
- PD: θ_PD fixed (``task.rollout``);
- TV-LQR (ref): ``tracking_lqr`` about the reference (e = 0, u = the kinematic
  feedforward ``task.feedforward(times)``) with the exact linearisation, Q as above and
  R_lqr = 0.01 I. It is *not* a lower bound here: that reference is not a trajectory of
  the car (cornering needs tyre slip, which the kinematic feedforward ignores), so the
  LQR pulls towards an infeasible point;
- iLQR (``fepg.systems.iterative_lqr``): Gauss–Newton iterations of TV-LQR (exact
  A_k, B_k) about a feasible, noise-free nominal (s̄, ū) minimising the same
  eᵀQe + (u − u_ff)ᵀ R_lqr (u − u_ff), then ``u = ū_k − K_k (s − s̄_k)`` on the noisy
  car: the model-based lower bound (its 1780 x 12 gains and 1780 x 2 feedforward are
  far outside the 16-parameter class).

Noise: each evaluation seed gives one noise stream ξ shared by every method (common
random numbers; nothing explores). Step sizes: a factor-2 grid per learner, 4 laps on
each of 3 tuning seeds (disjoint from the evaluation seeds); the chosen α has the lowest
mean final-lap cost (tracking + control) over the tuning seeds among the grid values
that never diverged (divergence: a non-finite state or control, or a final-lap cost
> 10x PD's).

Target: PGSD beats the PD controller's tracking cost eᵀQe by ≥ 30% within
about three laps, on every evaluation seed (reported: the reduction over lap 3 and over
the final lap, min/median over seeds). Also reported: cost per lap (mean ± 95% t-interval
over seeds), the sign-matrix validation (Theorem 1: ∂s_{t+h+1}/∂u_t = D (S + E_{t,h})
with open-loop exact Jacobians, H = 25) along the PD and the learned closed-loop
trajectories, and the sign matrix of the dominant entries.

Run:  python benchmarks/bench_pgsd_car.py            (full: 10 seeds, 4 laps, ~3-5 min on 2 cores)
      python benchmarks/bench_pgsd_car.py --quick    (3 seeds, 2 laps, a smaller grid)
      python benchmarks/bench_pgsd_car.py --plot DIR (also learning curves and a top-down
                                                      trajectory plot, PNGs in DIR)
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from _common import met, source_fingerprint, t_interval  # noqa: E402

from fepg.gradients import dominant_sign_matrix, validate_sign_matrix  # noqa: E402
from fepg.systems import (  # noqa: E402
    closed_loop_rollout,
    iterative_lqr,
    multi_step_jacobians,
    tracking_lqr,
)
from fepg.tasks import CAR_SIGN_MATRIX, CAR_STATE_WEIGHTS, car_tracking  # noqa: E402
from fepg.train import RecedingHorizon, run_online  # noqa: E402

S_CAR = CAR_SIGN_MATRIX
Q_CAR = CAR_STATE_WEIGHTS
R_LQR = np.full(2, 0.01)
H = 25
EVAL_SEEDS = tuple(range(10))
TUNE_SEEDS = (1001, 1002, 1003)
DIVERGE_FACTOR = 10.0
TARGET = 0.30
GRIDS = {
    "PGSD": 0.0025 * 2.0 ** np.arange(6),  # 0.0025 .. 0.08
    "true-gradient PG": 0.25 * 2.0 ** np.arange(6),  # 0.25 .. 8
}
QUICK_GRIDS = {"PGSD": 0.005 * 2.0 ** np.arange(3), "true-gradient PG": 0.5 * 2.0 ** np.arange(3)}
LEARNERS = ("PGSD", "true-gradient PG")

_SETUP: dict = {}


def setup() -> dict:
    """The car task ``car_tracking()`` (with mask and control cost), LQRs (cached per process)."""
    if not _SETUP:
        task = car_tracking()
        if task.horizon != H:
            raise RuntimeError(f"car_tracking has H = {task.horizon}; this benchmark uses H = {H}")
        _SETUP.update(task=task, lap=task.lap_steps, lqr={})
    return _SETUP


def estimator(method: str):
    task = setup()["task"]
    if method == "PGSD":
        return task.signed_derivative()
    if method == "true-gradient PG":
        return task.model_gradient()
    raise ValueError(method)


def costs_of(states, controls):
    """(tracking, total) per-step costs (n_steps,) of a trajectory."""
    task = setup()["task"]
    return (
        task.step_costs(states, controls, tracking=True),
        task.step_costs(states, controls),
    )


def pd_run(n_steps: int, seed: int):
    task = setup()["task"]
    traj = task.rollout(task.theta0, n_steps, seed=seed)
    return traj.states, traj.controls


def lqr_run(n_steps: int, seed: int):
    st = setup()
    task = st["task"]
    if n_steps not in st["lqr"]:
        ff = task.feedforward(task.dt * np.arange(n_steps))
        st["lqr"][n_steps] = tracking_lqr(task.system, task.targets(n_steps), ff, Q_CAR, R_LQR)
    traj = closed_loop_rollout(task.system, st["lqr"][n_steps], task.s0, n_steps, seed=seed)
    return traj.states, traj.controls


def ilqr(n_steps: int):
    """Noise-free iLQR about the reference (``iterative_lqr``) from the kinematic feedforward.

    Minimises Σ_k s_kᵀ Q s_k + (u_k − u_ff,k)ᵀ R_lqr (u_k − u_ff,k) (+ s_Tᵀ Q s_T); the
    result is the TV-LQR about that feasible nominal.
    """
    task = setup()["task"]
    ff = task.feedforward(task.dt * np.arange(n_steps))
    return iterative_lqr(task.system, task.s0, task.targets(n_steps), ff, Q_CAR, R_LQR, u_ref=ff)


def ilqr_run(n_steps: int, seed: int):
    st = setup()
    task = st["task"]
    key = ("ilqr", n_steps)
    if key not in st["lqr"]:
        st["lqr"][key] = ilqr(n_steps)
    traj = closed_loop_rollout(task.system, st["lqr"][key], task.s0, n_steps, seed=seed)
    return traj.states, traj.controls


def learn(method: str, alpha: float, n_steps: int, seed: int):
    """One online run; None if it diverged (non-finite state or controls)."""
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


# == jobs (worker processes) ================================================================
def tune_job(args):
    method, alpha, seed, n_steps = args
    lap = setup()["lap"]
    pd_final = costs_of(*pd_run(n_steps, seed))[1][-lap:].mean()
    rec = learn(method, alpha, n_steps, seed)
    if rec is None:
        return method, alpha, seed, np.inf, True
    final = rec.history["step_costs"][-lap:].mean()  # per step: the final lap
    diverged = not np.isfinite(final) or final > DIVERGE_FACTOR * pd_final
    return method, alpha, seed, float(final), bool(diverged)


def eval_job(args):
    seed, n_steps, alphas = args
    out = {"seed": seed, "tracking": {}, "total": {}, "traj": {}, "theta": {}, "seconds": {}}
    baselines = (
        ("PD", pd_run(n_steps, seed)),
        ("TV-LQR (ref)", lqr_run(n_steps, seed)),
        ("iLQR", ilqr_run(n_steps, seed)),
    )
    for name, (states, controls) in baselines:
        out["tracking"][name], out["total"][name] = costs_of(states, controls)
        out["traj"][name] = (states, controls)
    for method in LEARNERS:
        tic = time.perf_counter()
        rec = learn(method, alphas[method], n_steps, seed)
        out["seconds"][method] = time.perf_counter() - tic
        if rec is None:
            out["tracking"][method] = out["total"][method] = np.full(n_steps, np.nan)
            continue
        # the learning curves, per step of the trajectory
        out["tracking"][method] = rec.history["step_tracking"]
        out["total"][method] = rec.history["step_costs"]
        out["traj"][method] = (rec.states, rec.controls)
        out["theta"][method] = rec.theta
    return out


# == sign-matrix validation =================================================================
def jacobian_stack(results, method: str, n_steps: int):
    """Open-loop ∂s_(t+h+1)/∂u_t (T, H, 6, 2) along the `method` runs' trajectories."""
    car = setup()["task"].system
    jacs = []
    for r in results:
        if method not in r["traj"]:
            continue
        states, controls = r["traj"][method]
        xi = np.random.default_rng(r["seed"]).standard_normal((n_steps, car.n_noise))
        if method == "PD":  # the same noise as the run (checks the ξ reconstruction)
            again = car.rollout(states[0], controls, xi)
            assert np.allclose(again, states, atol=1e-9), "noise reconstruction failed"
        a, b = car.jacobians(states[:-1], controls, xi, 0.0)
        jacs.append(multi_step_jacobians(a, b, H))
    return np.concatenate(jacs)


def report_validation(jac, label: str) -> None:
    v = validate_sign_matrix(jac, S_CAR)
    support = v.support_sign_fraction
    print(f"  {label}: {jac.shape[0]} steps, H = {H}, one D for all h")
    print(f"    ε = max ‖E‖₂ {v.epsilon:.3f}, median ‖E‖₂ {v.median:.3f}, "
          f"‖J − D S‖_F/‖J‖_F {v.relative_error:.3f}")  # fmt: skip
    per_h = np.nanmax(v.norms, axis=0)
    print(f"    max_t ‖E_t,h‖₂ at h = 0, 1, 5, 10, 24: "
          f"{np.array2string(per_h[[0, 1, 5, 10, H - 1]], precision=2)}")  # fmt: skip
    rows = np.array2string(v.row_fraction, precision=3)
    print(f"    dominant-sign fraction {v.sign_fraction:.3f}; per row "
          f"(e_lon, e_lat, e_ψ, ė_lon, ė_lat, ė_ψ) {rows}")  # fmt: skip
    print(f"    support-sign fraction (J at S's non-zero has S's sign) {support:.3f}; per row "
          f"{np.array2string(v.support_row_fraction, precision=3)}")  # fmt: skip
    print(f"    D {np.array2string(np.atleast_1d(v.scale), precision=4)}")
    for h_max in (5, 10, H):
        dom = dominant_sign_matrix(jac[:, :h_max])
        agree = np.all(dom == S_CAR, axis=1)
        rows = "all rows" if agree.all() else f"rows differing: {np.flatnonzero(~agree).tolist()}"
        print(f"    dominant_sign_matrix over h < {h_max:2d}: {dom.astype(int).tolist()}  ({rows})")


# == plots ==================================================================================
def plot_trajectories(results, path: str, n_laps: int) -> None:
    """Top-down view of the reference, PD and PGSD (final lap) of the first seed."""
    import matplotlib.pyplot as plt

    st = setup()
    car, lap = st["task"].system, st["lap"]
    r = results[0]
    t_fine = np.linspace(0, car.track.period, 600)
    ref = car.parameters(t_fine)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(ref[:, 0], ref[:, 1], "k--", lw=1.5, label="reference")
    start = (n_laps - 1) * lap
    for name, style in (("PD", "tab:red"), ("PGSD", "tab:blue")):
        if name not in r["traj"]:
            continue
        states = r["traj"][name][0][start:]
        t = car.dt * (start + np.arange(states.shape[0]))
        world = car.to_world(t, states)
        ax.plot(world[:, 0], world[:, 1], color=style, lw=1, label=f"{name} (lap {n_laps})")
    ax.set_aspect("equal")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_title(f"RC car, seed {r['seed']}: final lap")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


# == main ===================================================================================
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="3 seeds, 2 laps, small grids")
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument("--plot", metavar="DIR", help="write PNGs of the results to DIR")
    args = parser.parse_args()
    st = setup()
    task, lap = st["task"], st["lap"]
    cc = task.control_cost
    n_laps = 2 if args.quick else 4
    n_steps = n_laps * lap
    seeds = EVAL_SEEDS[:3] if args.quick else EVAL_SEEDS
    grids = QUICK_GRIDS if args.quick else GRIDS
    t_start = time.perf_counter()
    print("# PGSD RC-car benchmark (PGSD paper §IV-B)")
    print(
        f"date {datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')}, "
        f"Python {platform.python_version()}, numpy {np.__version__}, jobs {args.jobs}, "
        f"{'--quick' if args.quick else 'full'}: {len(seeds)} evaluation seeds {seeds}, "
        f"{n_steps} steps ({n_laps} laps of {lap}), H = {H}, Q = diag{tuple(Q_CAR.tolist())}, "
        f"control cost {cc.max_change.tolist()} max change/step, weights "
        f"{cc.range_weight.tolist()}/{cc.change_weight.tolist()}"
    )
    print(f"fepg sources {source_fingerprint()}")
    print(f"θ_PD (rows {task.features.names}):\n{np.array2string(task.theta0.T, precision=3)}")

    with ProcessPoolExecutor(max_workers=args.jobs, initializer=setup) as pool:
        jobs = [(m, a, s, n_steps) for m in LEARNERS for a in grids[m] for s in TUNE_SEEDS]
        tune = list(pool.map(tune_job, jobs))
        alphas = {}
        print(
            f"\n## Step-size tuning on seeds {TUNE_SEEDS} (disjoint from the evaluation seeds): "
            "factor-2 grid, mean final-lap cost per step x1e4; chosen = lowest among the "
            "values that never diverged"
        )
        for m in LEARNERS:
            rows = {a: [r for r in tune if r[0] == m and r[1] == a] for a in grids[m]}
            mean_final = {a: np.mean([r[3] for r in rs]) for a, rs in rows.items()}
            stable = [a for a, rs in rows.items() if not any(r[4] for r in rs)]
            if not stable:
                raise SystemExit(f"{m}: every step size of the grid diverged")
            alphas[m] = min(stable, key=lambda a: mean_final[a])
            cells = "  ".join(
                f"{a:g}:{'div' if a not in stable else f'{mean_final[a] * 1e4:.2f}'}"
                for a in grids[m]
            )
            edge = " (at the grid's edge)" if alphas[m] in (grids[m][0], grids[m][-1]) else ""
            print(f"  {m:17s} {cells}\n  {'':17s} chosen α = {alphas[m]:g}{edge}")
        results = list(pool.map(eval_job, [(s, n_steps, alphas) for s in seeds]))

    methods = ("PD", *LEARNERS, "TV-LQR (ref)", "iLQR")
    for kind in ("tracking", "total"):
        what = "eᵀQe" if kind == "tracking" else "eᵀQe + control cost"
        print(f"\n## {kind.capitalize()} cost ({what}) per lap: mean per-step cost of the lap, "
              "mean ± 95% t-interval over seeds, x1e4")  # fmt: skip
        print(
            f"  {'method':17s} " + "  ".join(f"{'lap ' + str(i + 1):>15s}" for i in range(n_laps))
        )
        for m in methods:
            arr = np.stack([r[kind][m] for r in results]).reshape(len(seeds), n_laps, lap)
            per_lap = arr.mean(-1)
            cells = []
            for i in range(n_laps):
                mu, hw = t_interval(per_lap[:, i])
                cells.append(f"{mu * 1e4:7.3f} ± {hw * 1e4:5.3f}")
            print(f"  {m:17s} " + "  ".join(cells))

    # -- per seed: reductions of the tracking cost vs PD --------------------------------
    print("\n## Per seed: reduction of the tracking cost eᵀQe vs PD (same noise), per lap")
    head = "  ".join(f"{'PGSD L' + str(i + 1):>8s}" for i in range(n_laps))
    head_tg = "  ".join(f"{'TG L' + str(i + 1):>7s}" for i in range(n_laps))
    print(f"  {'seed':>4s}  {head}  {head_tg}  {'LQR(ref)':>8s}  {'iLQR':>6s}")
    red = {m: [] for m in (*LEARNERS, "TV-LQR (ref)", "iLQR")}
    for r in results:
        pd_lap = r["tracking"]["PD"].reshape(n_laps, lap).mean(-1)
        for m in red:
            red[m].append(1 - r["tracking"][m].reshape(n_laps, lap).mean(-1) / pd_lap)
        cells = "  ".join(f"{x:8.1%}" for x in red["PGSD"][-1])
        cells_tg = "  ".join(f"{x:7.1%}" for x in red["true-gradient PG"][-1])
        print(f"  {r['seed']:4d}  {cells}  {cells_tg}  {red['TV-LQR (ref)'][-1][-1]:8.1%}  "
              f"{red['iLQR'][-1][-1]:6.1%}")  # fmt: skip
    red = {m: np.array(v) for m, v in red.items()}  # (seeds, laps)
    for label, fn in (("min", np.nanmin), ("median", np.nanmedian)):
        cells = "  ".join(f"{x:8.1%}" for x in fn(red["PGSD"], axis=0))
        cells_tg = "  ".join(f"{x:7.1%}" for x in fn(red["true-gradient PG"], axis=0))
        print(f"  {label:>6s}{cells}  {cells_tg}  {fn(red['TV-LQR (ref)'][:, -1]):8.1%}  "
              f"{fn(red['iLQR'][:, -1]):6.1%}")  # fmt: skip
    ratio = np.array([
        r["total"]["PGSD"][-lap:].mean() / r["total"]["true-gradient PG"][-lap:].mean()
        for r in results
    ])  # fmt: skip
    print(f"  PGSD / true-gradient PG final-lap total cost: median {np.nanmedian(ratio):.3f}, "
          f"max {np.nanmax(ratio):.3f}")  # fmt: skip
    thetas = np.stack([r["theta"]["PGSD"] for r in results if "PGSD" in r["theta"]])
    print(f"  PGSD final θ (median over seeds; rows {task.features.names}):\n"
          f"{np.array2string(np.median(thetas, 0).T, precision=3)}")  # fmt: skip
    for m in LEARNERS:
        secs = np.median([r["seconds"][m] for r in results])
        print(f"  {m}: median wall time of one {n_steps}-step online run {secs:.2f} s")
    masked_zero = bool(np.all(thetas[:, ~task.mask] == 0))
    print(f"  masked θ entries exactly zero after learning: {masked_zero}")

    # -- target ----------------------------------------------------------------------------
    print("\n## Target (PGSD, car)")
    lap3 = min(3, n_laps) - 1
    r3, rf = red["PGSD"][:, lap3], red["PGSD"][:, -1]
    print(
        f"  {met(bool(np.nanmin(r3) >= TARGET)):6s}  ≥ 30% below PD's tracking cost in lap "
        f"{lap3 + 1}, every seed: min {np.nanmin(r3):.1%}, median {np.nanmedian(r3):.1%}"
    )
    print(
        f"  {met(bool(np.nanmin(rf) >= TARGET)):6s}  ≥ 30% below PD's tracking cost in the final "
        f"lap ({n_laps}), every seed: min {np.nanmin(rf):.1%}, median {np.nanmedian(rf):.1%}"
    )
    for m in ("TV-LQR (ref)", "iLQR"):
        lq = red[m][:, -1]
        print(f"  ({m} is {np.median(lq):.1%} below PD on the final lap, median; min "
              f"{lq.min():.1%})")  # fmt: skip

    # -- sign validation ---------------------------------------------------------------------
    print("\n## Sign-matrix validation (open-loop exact Jacobians along real closed-loop runs)")
    print(f"  S = {S_CAR.astype(int).tolist()}")
    for method in ("PD", "PGSD"):
        report_validation(jacobian_stack(results, method, n_steps), f"{method} trajectories")
    print(f"\nwall time {time.perf_counter() - t_start:.1f} s")

    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        from fepg.plot import plot_learning_curves, plot_sign_validation

        os.makedirs(args.plot, exist_ok=True)
        records = {m: np.stack([r["tracking"][m] for r in results]) for m in methods}
        ax = plot_learning_curves(records, bin_size=lap // 5, dt=task.dt)
        ax.set_ylabel("tracking cost eᵀQe per step")
        ax.figure.savefig(os.path.join(args.plot, "pgsd_car_learning_curves.png"), dpi=100)
        plot_trajectories(results, os.path.join(args.plot, "pgsd_car_trajectories.png"), n_laps)
        # D⁻¹J against S along the last lap of the first seed's PGSD run
        jac = jacobian_stack(results[:1], "PGSD", n_steps)[-lap:]
        car = task.system
        fig = plot_sign_validation(
            validate_sign_matrix(jac, S_CAR), jac, S_CAR,
            t=car.dt * np.arange(n_steps - lap, n_steps),
            state_names=car.state_names, control_names=car.control_names,
        )  # fmt: skip
        fig.savefig(os.path.join(args.plot, "pgsd_car_sign_validation.png"), dpi=100)
        print(f"plots written to {args.plot}")


if __name__ == "__main__":
    main()
