"""Learning speed and wall time of ``fepg.train`` on the free-energy paper's via-point task.

Task: ``fepg.tasks.via_point_task()`` with its defaults: a point attractor (10 kernels,
start 0, goal 1, τ = 1 s, dt = 0.01 s, parameter noise σ = 50) must pass through
p* = 0.2 at t* = 0.3 s; L = 1e4 (y(t*) − p*)² + 1e-7 · ½ θᵀθ · T; K = 10 rollouts per
update, θ₀ = 0, the causal score (truncated at t*).

(i) Learning speed, over 10 seeds (3 with --quick): the rollouts needed until the
    noiseless rollout's via-point error |y(t*) − p*| is 1% of its value at θ₀, and the
    error ratio after 1000 rollouts (300 with --quick). Rollouts are counted as train
    counts them (its history["rollouts"]): the K noisy rollouts of each update, every
    noiseless evaluation of the line search and the starting cost; the monitoring
    rollout that records the learning curve is not counted. The error after an
    update is that monitoring rollout's. Targets (default estimator and line search):
    median ≤ 60 rollouts, and every seed below 1e-3 of the initial error after 1000.
    Compared: free energy with and without score centring, ρ scaled by the batch's
    cost range or fixed, the likelihood ratio, each with the default line search and
    with FixedStep(step_size=100, decay=0.1, normalize=True) (the step size in parameter
    units, |θ*| ≈ 430; the best of step_size ∈ {10, 30, 100, 300} × decay ∈ {0, 0.1} on
    seeds 0–4 in development).

(ii) Wall time of 1000 rollouts of training (the default estimator and line search,
    monitor=False) through fepg.train against a plain numpy loop written here: the
    Euler recursion of the point attractor for K paths, the score Σ_k Φ_k Φ_kᵀ Δw_k /
    (σ |Φ_k|²) (the primitive's Girsanov score), the same free-energy weights and the
    same line search.
    The loop draws its Brownian increments from the streams fepg uses (see
    ``reference_noise``), so both see the same noise; θ and the rollout counts are
    compared before timing. Target: fepg ≤ 1.3x the loop. Best of
    interleaved rounds. fepg rolls the primitive out by its linear filter
    (``MovementPrimitive.rollout``, no loop over time steps) and computes the causal
    score in closed form (``PrimitiveTask.score``); the loop here steps through time.

Run:  python benchmarks/bench_train.py            (full: a few minutes on 2 cores)
      python benchmarks/bench_train.py --quick    (smoke run, well under a minute)
      python benchmarks/bench_train.py --jobs 1   (part (i) in one process)
"""

from __future__ import annotations

import argparse
import cProfile
import datetime
import io
import os
import platform
import pstats
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from _common import source_fingerprint
from scipy.special import logsumexp

from fepg.gradients import FreeEnergy, LikelihoodRatio
from fepg.tasks import via_point_task
from fepg.train import FixedStep, LineSearch, train

K = 10
TARGET_MEDIAN_ROLLOUTS = 60
TARGET_RATIO = 1e-3
TARGET_SLOWDOWN = 1.3
FIXED = FixedStep(step_size=100.0, decay=0.1, normalize=True)
ENV_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")

ESTIMATORS = {
    "FE centred, ρ=1/range (default)": FreeEnergy(rho=1.0, rho_scale="range"),
    "FE not centred, ρ=1/range": FreeEnergy(rho=1.0, rho_scale="range", center_score=False),
    "FE centred, fixed ρ=1": FreeEnergy(rho=1.0),
    "FE centred, fixed ρ=1e-3": FreeEnergy(rho=1e-3),
    "FE not centred, fixed ρ=1e-3": FreeEnergy(rho=1e-3, center_score=False),
    "LR, leave-one-out mean baseline": LikelihoodRatio("leave_one_out"),
}
STEPS = {"line search": LineSearch(), "FixedStep(100, 0.1, norm)": FIXED}


# -- (i) learning speed -----------------------------------------------------------------------
def learning_run(args):
    """One training run: (rollouts to 1% error or inf, error ratio at the budget, ESS, over)."""
    est_name, step_name, seed, budget = args
    task = via_point_task(n_rollouts=K)
    theta0 = np.zeros(task.n_params)
    e0 = task.noiseless_metric(theta0)
    result = train(
        ESTIMATORS[est_name], task, theta0, max_rollouts=budget, step=STEPS[step_name], seed=seed
    )
    h = result.history
    ratio = h["metric"] / e0
    hit = np.flatnonzero(ratio <= 0.01)
    to_99 = float(h["rollouts"][hit[0]]) if hit.size else np.inf
    return to_99, float(ratio[-1]), float(np.median(h["ess"])), int(h["rollouts"][-1])


def learning_speed(seeds, budget, jobs):
    jobs_list = [(e, s, seed, budget) for s in STEPS for e in ESTIMATORS for seed in seeds]
    if jobs > 1:
        with ProcessPoolExecutor(jobs) as pool:
            out = list(pool.map(learning_run, jobs_list))
    else:
        out = [learning_run(j) for j in jobs_list]
    results = {}
    for (e, s, seed, _), r in zip(jobs_list, out, strict=True):
        results.setdefault((s, e), []).append((seed, *r))
    return results


def fmt_rollouts(values):
    finite = values[np.isfinite(values)]
    if finite.size < values.size:
        reached = f" ({finite.size}/{values.size} reached)"
        med = np.median(values)
        return ("—" if not np.isfinite(med) else f"{med:.0f}"), "not reached" + reached
    return f"{np.median(values):.0f}", f"{values.max():.0f}"


def report_learning(results, budget, n_seeds):
    print(f"== (i) via point, K = {K}, θ₀ = 0, {n_seeds} seeds, budget {budget} rollouts ==")
    print()
    print(
        f"| step | estimator | rollouts to 99%: median | max | error ratio at {budget}: median "
        "| max | median ESS |"
    )
    print("|---|---|---:|---:|---:|---:|---:|")
    for (step, est), rows in results.items():
        arr = np.array([r[1:] for r in rows])
        med, worst = fmt_rollouts(arr[:, 0])
        print(
            f"| {step} | {est} | {med} | {worst} | {np.median(arr[:, 1]):.2e} | "
            f"{arr[:, 1].max():.2e} | {np.median(arr[:, 2]):.1f} |"
        )
    print()
    print(f"error ratio after {budget} rollouts, per seed:")
    for (step, est), rows in results.items():
        print(f"  {step:<26} {est:<32} " + " ".join(f"{r[2]:.1e}" for r in rows))
    over = [r for rows in results.values() for r in rows if r[4] > budget]
    print(f"runs that used more than the budget: {len(over)}")
    default = np.array([r[1:] for r in results[("line search", next(iter(ESTIMATORS)))]])
    med = np.median(default[:, 0])
    print(
        f"target (default estimator, line search): median {med:.0f} <= "
        f"{TARGET_MEDIAN_ROLLOUTS}: {'MET' if med <= TARGET_MEDIAN_ROLLOUTS else 'MISSED'}; "
        f"max error ratio {default[:, 1].max():.1e} < {TARGET_RATIO:g}: "
        f"{'MET' if default[:, 1].max() < TARGET_RATIO else 'MISSED'}"
        + ("" if budget == 1000 else f" (budget {budget}, not 1000: --quick)")
    )
    print()


# -- (ii) the hand-written loop -------------------------------------------------------------
class ReferenceViaPoint:
    """The via-point task and its training in plain numpy (no fepg).

    State per path (x, z, y): τ ẋ = −α x, τ ż = α_z(β_z(g − y) − z) + a Φ(x)ᵀ(θ + ε),
    τ ẏ = z with ε dt = σ dW; explicit Euler on the grid t_k = k dt. The phase x is the
    same for every path (no noise enters it), so Φ(x_k) is computed once.
    """

    def __init__(self, *, n_basis=10, dt=0.01, duration=1.0, p_star=0.2, t_star=0.3,
                 via_weight=1e4, control_weight=1e-7, sigma=50.0, n_rollouts=K):  # fmt: skip
        self.alpha, self.tau = np.log(100.0), duration
        self.alpha_z = 25.0
        self.beta_z = self.alpha_z / 4.0
        self.goal, self.start = 1.0, 0.0
        self.sigma, self.k = sigma, n_rollouts
        self.p_star, self.via_weight, self.control_weight = p_star, via_weight, control_weight
        self.n = round(duration / dt)
        self.t = np.arange(self.n + 1) * dt
        self.dt = float(np.diff(self.t)[0])
        self.duration = float(self.t[-1] - self.t[0])
        self.index = round(t_star / dt)
        centres = np.exp(-self.alpha * np.linspace(0.0, 1.0, n_basis))
        gaps = np.abs(np.diff(centres))
        widths = -8.0 * np.log(0.5) / np.append(gaps, gaps[-1]) ** 2
        x = np.empty(self.n)
        x[0] = 1.0
        for j in range(self.n - 1):
            x[j + 1] = x[j] - self.dt * self.alpha * x[j] / self.tau
        log_k = -0.5 * widths * (x[:, None] - centres) ** 2
        kern = np.exp(log_k - log_k.max(axis=1, keepdims=True))
        phi = kern / kern.sum(axis=1, keepdims=True) * x[:, None]  # Φ(x_k), (N, B)
        self.forcing = (self.goal - self.start) * phi / self.tau  # ∂ż/∂θ per step
        # causal score projector of the steps before t*: Φ Φᵀ / (σ |Φ|²)
        phi_c = phi[: self.index]
        self.proj = phi_c / (self.sigma * (phi_c**2).sum(axis=1, keepdims=True))
        self.phi_c = phi_c
        self.n_params = n_basis

    def y_at_t_star(self, theta, dw):
        """Euler over the whole duration for the paths of dw (N, K, P); y(t*) (K,)."""
        k = dw.shape[1]
        drive = self.forcing @ theta  # (N,)
        kick = self.sigma * np.einsum("nkp,np->nk", dw, self.forcing)  # (N, K)
        z, y = np.zeros(k), np.full(k, self.start)
        a, b, c = self.alpha_z / self.tau, self.alpha_z * self.beta_z / self.tau, 1.0 / self.tau
        y_star = None
        for j in range(self.n):
            if j == self.index:
                y_star = y.copy()
            z, y = (
                z + self.dt * (b * (self.goal - y) - a * z + drive[j]) + kick[j],
                y + (self.dt * c) * z,
            )
        return y if y_star is None else y_star

    def control_cost(self, theta):
        return 0.5 * self.control_weight * float(theta @ theta) * self.duration

    def via_error(self, theta):
        return abs(self.y_at_t_star(theta, np.zeros((self.n, 1, self.n_params)))[0] - self.p_star)

    def noiseless_cost(self, theta):
        y = self.y_at_t_star(theta, np.zeros((self.n, 1, self.n_params)))
        return float(self.via_weight * (y[0] - self.p_star) ** 2) + self.control_cost(theta)

    def reference_noise(self, seed, update):
        """The Brownian increments fepg's simulate draws for update ``update`` of ``train``.

        train seeds update i with SeedSequence(seed, spawn_key=(i,)); simulate draws
        block 0, kind 0 (dW) of that root time-major, N(0, dt), shape (N, K, P).
        """
        ss = np.random.SeedSequence(seed, spawn_key=(update, 0, 0))
        rng = np.random.Generator(np.random.PCG64(ss))
        return rng.normal(0.0, np.sqrt(self.dt), (self.n, self.k, self.n_params))

    def gradient(self, theta, dw):
        """Free-energy gradient, ρ = 1 / cost range, centred score."""
        y = self.y_at_t_star(theta, dw)
        cost = self.via_weight * (y - self.p_star) ** 2 + self.control_cost(theta)
        score = np.einsum("nkp,np,nq->kq", dw[: self.index], self.phi_c, self.proj)
        spread = cost.max() - cost.min()
        rho = 1.0 / spread if spread > 0 else 1.0
        a = -rho * cost
        w = np.exp(a - logsumexp(a))
        terms = self.control_weight * self.duration * theta - (score - score.mean(0)) / rho
        return w @ terms

    def line_search(self, step_size, theta, gradient, cost, evaluate):
        """fepg.train.LineSearch() (step_size 1, shrink 1/4, 4 tries), written out."""
        norm = np.linalg.norm(gradient)
        if not np.isfinite(norm) or norm == 0:
            return theta, step_size, cost
        d = -gradient / norm
        for _ in range(4):
            c1, c2 = evaluate(theta + step_size * d), evaluate(theta + 2 * step_size * d)
            trials = [(step_size, c1), (2 * step_size, c2)]
            curvature = cost - 2 * c1 + c2
            if curvature > 0:
                star = step_size * (3 * cost - 4 * c1 + c2) / (2 * curvature)
                if np.isfinite(star) and star > 0:
                    trials.append((star, evaluate(theta + star * d)))
            best_step, best_cost = min(trials, key=lambda p: p[1])
            if best_cost < cost:
                return theta + best_step * d, best_step, best_cost
            step_size *= 0.25
        return theta, step_size, cost

    def train(self, seed, max_rollouts):
        theta, step_size = np.zeros(self.n_params), 1.0
        cost, used, update, counts = self.noiseless_cost(theta), 1, 0, []
        while used + self.k <= max_rollouts:
            dw = self.reference_noise(seed, update)
            g = self.gradient(theta, dw)
            used += self.k
            spent, remaining = [0], max_rollouts - used

            def evaluate(candidate, spent=spent, remaining=remaining):
                if spent[0] >= remaining:
                    return np.inf
                spent[0] += 1
                return self.noiseless_cost(candidate)

            theta, step_size, cost = self.line_search(step_size, theta, g, cost, evaluate)
            used += spent[0]
            counts.append(used)
            update += 1
        return theta, np.array(counts)


def fepg_run(seed, budget, monitor=False):
    task = via_point_task(n_rollouts=K)
    return train(
        FreeEnergy(rho=1.0, rho_scale="range"), task, np.zeros(task.n_params),
        max_rollouts=budget, seed=seed, monitor=monitor,
    )  # fmt: skip


def check_reference(seeds, budget):
    print(f"== (ii) agreement: the numpy loop and fepg.train, same noise, {budget} rollouts ==")
    ref = ReferenceViaPoint()
    task = via_point_task(n_rollouts=K)
    print(
        "noiseless cost at θ₀: fepg "
        f"{task.noiseless_cost(np.zeros(10)):.12g}, loop {ref.noiseless_cost(np.zeros(10)):.12g}"
    )
    batch = task.rollouts(np.zeros(10), np.random.SeedSequence(0, spawn_key=(0,)))
    dw = ref.reference_noise(0, 0)
    same_noise = np.array_equal(batch.paths.dW, dw.transpose(1, 0, 2))
    score = np.einsum("nkp,np,nq->kq", dw[: ref.index], ref.phi_c, ref.proj)
    print(f"update 0: same dW {same_noise}; max |Δscore| {np.abs(score - batch.score).max():.1e}")
    for seed in seeds:
        a = fepg_run(seed, budget)
        theta, counts = ref.train(seed, budget)
        rel = np.abs(theta - a.theta).max() / np.abs(a.theta).max()
        n = min(counts.size, a.history["rollouts"].size)
        differ = np.flatnonzero(counts[:n] != a.history["rollouts"][:n])
        first = f"first differ at update {differ[0]} (0-based)" if differ.size else "identical"
        print(
            f"seed {seed}: max |Δθ| / max |θ| = {rel:.1e}; updates {a.history['update'].size} "
            f"vs {counts.size}; rollout counts {first}; via error fepg "
            f"{task.noiseless_metric(a.theta):.2e}, loop {ref.via_error(theta):.2e}"
        )
    print(
        "(counts part once learning has converged: the line search's step size has shrunk\n"
        " to ~1e-7 there, the parabola's curvature c - 2 c1 + c2 is ~1e-16, at the rounding\n"
        " level of the cost (~1e-2), and whether the parabola step is tried is decided by\n"
        " rounding, which the two implementations do in different orders)"
    )
    print()


def time_both(budget, rounds):
    ref = ReferenceViaPoint()
    cases = {
        "fepg.train (monitor=False)": lambda: fepg_run(0, budget),
        "fepg.train (monitor=True, default)": lambda: fepg_run(0, budget, monitor=True),
        "numpy loop": lambda: ref.train(0, budget),
    }
    for fn in cases.values():  # warm up
        fn()
    best = dict.fromkeys(cases, np.inf)
    for _ in range(rounds):
        for name, fn in cases.items():
            tic = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - tic)
    print(f"== (ii) wall time, {budget} rollouts of training, seed 0, best of {rounds} rounds ==")
    print()
    print("| case | seconds | / numpy loop |")
    print("|---|---:|---:|")
    for name, sec in best.items():
        print(f"| {name} | {sec:.3f} | {sec / best['numpy loop']:.2f}x |")
    ratio = best["fepg.train (monitor=False)"] / best["numpy loop"]
    print()
    print(
        f"fepg / numpy loop = {ratio:.2f}x (target <= {TARGET_SLOWDOWN:g}x: "
        f"{'MET' if ratio <= TARGET_SLOWDOWN else 'MISSED'})"
    )
    return ratio


def profile_fepg(budget):
    prof = cProfile.Profile()
    prof.enable()
    fepg_run(0, budget)
    prof.disable()
    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(14)
    print("cProfile of fepg.train (tottime):")
    print("\n".join(line for line in out.getvalue().splitlines() if line.strip())[:4000])


# -- environment ------------------------------------------------------------------------------


def environment() -> None:
    print("== environment ==")
    print(f"date          : {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}")
    print(f"machine       : {platform.machine()}, os.cpu_count() = {os.cpu_count()}")
    print(f"python/numpy  : {platform.python_version()} / {np.__version__}")
    print(f"fepg source   : {source_fingerprint()}")
    threads = ", ".join(f"{v}={os.environ.get(v, 'unset')}" for v in ENV_VARS)
    print(f"thread env    : {threads}")
    print(f"load average  : {tuple(round(x, 2) for x in os.getloadavg())}")
    print()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--quick", action="store_true", help="3 seeds, 300 rollouts: smoke run")
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                        help="processes for part (i)")  # fmt: skip
    parser.add_argument("--profile", action="store_true", help="cProfile fepg.train anyway")
    args = parser.parse_args()
    seeds = range(3) if args.quick else range(10)
    budget = 300 if args.quick else 1000
    environment()
    tic = time.perf_counter()
    report_learning(learning_speed(seeds, budget, args.jobs), budget, len(seeds))
    print(f"(part (i) took {time.perf_counter() - tic:.0f} s)\n")
    check_reference(range(2) if args.quick else range(3), budget)
    ratio = time_both(budget, 2 if args.quick else 5)
    if args.profile or (ratio > TARGET_SLOWDOWN and not args.quick):
        print()
        profile_fepg(budget)


if __name__ == "__main__":
    main()
