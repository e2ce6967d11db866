"""Rollout speed of ``fepg.primitives.PointAttractor`` against movement_primitives and pydmps.

Setting, the same for all three: one DOF, 10 basis functions, start 0, goal 1,
execution time τ = 1 s, integration step dt = 1 ms (N = 1000 steps), spring-damper
gains α = 25, β = α/4 = 6.25, zero weights (θ = 0).

- fepg: ``primitive.rollout(t, K)``, the Euler scheme. Given the phase the
  transformation system is a linear filter, so ``rollout`` computes the batch without
  a loop over time steps (a product of cached responses; one ``lfilter`` of the
  exploration noise with exploration on). The step-by-step reference,
  ``rollout(t, K, use_filter=False)`` = ``fepg.sde.simulate``, is timed beside it;
- movement_primitives (``pip install movement-primitives``, which also needs
  ``pytransform3d``): one rollout, ``DMP.open_loop()`` with its default step
  function (compiled RK4, ``"rk4-cython"``, when the extension is built), and,
  for reference, its compiled Euler step (``"euler-cython"``);
- pydmps (``pip install pydmps``): one rollout, ``DMPs_discrete.rollout()``.

Reported: the time per rollout (fepg: batch time / K) and the ratios peer / fepg,
best of several interleaved repeats, against its targets: a single
fepg rollout (K = 1) >= 10x faster than each peer's default, and >= 3000x per rollout
at K = 1000. Before timing, the zero-weight rollouts are checked to end at the goal
alike, the filter is checked against the step-by-step reference, and all three are
fitted to the same demonstration.

Be aware what K = 1000 means here: with θ = 0 and no exploration, the 1000 rollouts
are identical, and the filter computes one and copies it into the (K, N+1, n) array.
So the table also times K = 1000 *distinct* rollouts, (a) with exploration noise
(σ = 50: every path its own noise, drawn and recorded as ``simulate`` does) and (b)
one θ_i per rollout (``deterministic_states_batch``, the parameter-space regime of
``PrimitiveTask.costs``); these are not targets, but they are the honest per-rollout
cost of a batch of different rollouts.

The peers are benchmark-only: they are not fepg dependencies. A missing peer is
reported as "skipped: not installed" and the rest still runs.

Conventions (why the zero-weight runs are comparable, and where the three differ):

- Transformation system. fepg: τ ż = α_z (β_z (g − y) − z) + f, τ ẏ = z.
  movement_primitives: ÿ = (α_y (β_y (g − y) − τ ẏ) + f) / τ². pydmps:
  ÿ = τ (α_y (β_y (g − y) − ẏ / τ) + f), time scaled by τ (1 here). With τ = 1 and
  the same gains these are one ODE; with f ≡ 0 (zero weights) it is the critically
  damped spring-damper y(t) = 1 − (1 + 12.5 t) e^(−12.5 t), y(1) = 0.9999497.
- Integration. fepg: explicit Euler of the whole state (x, z, y). movement_primitives:
  RK4 in its default (Euler with "euler-cython"). pydmps: semi-implicit Euler
  (ẏ first, then y with the new ẏ). So the final positions differ in the 5th
  decimal; the work per step is comparable (RK4 evaluates the forcing 3 times).
- Canonical system. fepg: τ ẋ = −α x, α = ln 100 (x(τ) = 0.01), integrated with
  the state. movement_primitives: the same decay (α_z = −ln 0.01) evaluated in
  closed form, z(t) = exp(−α_z t / τ). pydmps: ẋ = −a_x x by explicit Euler with
  a_x = 1 by default (x(1) = e^−1); here a_x = ln 100 is passed so the decays match.
- Forcing term. fepg: f = (g − y₀) x Σ K_i θ_i / Σ K_i, K_i = exp(−h_i (x − c_i)² / 2),
  neighbours crossing at 0.5. movement_primitives: f = z Σ K_i w_i / Σ K_i with no
  (g − y₀) factor, K_i = exp(−h_i (z − c_i)²) worth 0.8 at the next centre. pydmps:
  f = x (g − y₀) Σ ψ_i w_i / Σ ψ_i, h_i = B^1.5 / c_i / a_x. Centres are evenly
  spaced in time in all three. With zero weights f ≡ 0 in all three, yet each still
  evaluates its basis on every step, so the timed work is the real rollout work.
- Samples. fepg and movement_primitives return the N + 1 states including t = 0;
  pydmps returns the N states after each step.

Run:  python benchmarks/bench_primitives.py            (full, ~30 s on 2 cores)
      python benchmarks/bench_primitives.py --quick    (smoke run, a few seconds)
      python benchmarks/bench_primitives.py --profile  (also cProfile fepg's rollouts)
(the profile is printed anyway when a target is missed in a full run).
"""

from __future__ import annotations

import argparse
import cProfile
import datetime
import importlib.metadata
import io
import os
import platform
import pstats
from collections.abc import Callable

import numpy as np
from _common import best_of_interleaved, cpu_model, source_fingerprint

from fepg.primitives import ALPHA_ONE_PERCENT, PointAttractor

N_BASIS = 10
TAU = 1.0  # execution time, s
DT = 1e-3  # integration step, s
START, GOAL = 0.0, 1.0
ALPHA_Y = 25.0
BETA_Y = ALPHA_Y / 4.0
TARGET_SINGLE = 10.0  # one fepg rollout (K = 1) >= 10x faster than each peer's default
TARGET_BATCH = 3000.0  # per rollout at K = 1000
SIGMA = 50.0  # exploration of the noisy batch (the via-point task's σ)
EXACT_FINAL = 1.0 - (1.0 + ALPHA_Y / 2 * TAU) * np.exp(-ALPHA_Y / 2 * TAU)  # y(τ), f ≡ 0


def time_grid() -> np.ndarray:
    return np.linspace(0.0, TAU, round(TAU / DT) + 1)


def demonstration() -> tuple[np.ndarray, np.ndarray]:
    """A minimum-jerk reach from 0 to 1 with a dip, 1001 samples over τ = 1 s."""
    t = time_grid()
    s = t / TAU
    y = 10 * s**3 - 15 * s**4 + 6 * s**5 + 0.4 * np.sin(2 * np.pi * s) * np.sin(np.pi * s) ** 2
    return t, y


# -- the three implementations ---------------------------------------------------
def make_fepg() -> PointAttractor:
    return PointAttractor(N_BASIS, tau=TAU, goal=GOAL, start=START, alpha_z=ALPHA_Y, beta_z=BETA_Y)


class Peer:
    """One peer implementation: how to build it, roll it out and fit it."""

    def __init__(self, name: str, version: str, build, rollout, fit, variants=None):
        self.name, self.version = name, version
        self.build, self.rollout, self.fit = build, rollout, fit
        self.variants = variants or {}  # label -> rollout(obj) timed in addition


def load_movement_primitives() -> Peer | None:
    try:
        from movement_primitives.dmp import DMP
        from movement_primitives.dmp import _dmp as mp_dmp
    except ImportError as exc:
        print(f"movement_primitives: skipped: not installed ({exc})")
        return None

    def build():
        dmp = DMP(n_dims=1, execution_time=TAU, dt=DT, n_weights_per_dim=N_BASIS, int_dt=DT)
        dmp.configure(start_y=np.array([START]), goal_y=np.array([GOAL]))
        return dmp

    def rollout(dmp):
        t, y = dmp.open_loop()  # default step function
        return t, y[:, 0]

    def fit(dmp, t, y):
        dmp.imitate(t, y[:, None])
        return dmp

    steps = getattr(mp_dmp, "DMP_STEP_FUNCTIONS", {})
    default = getattr(mp_dmp, "DEFAULT_DMP_STEP_FUNCTION", "?")
    variants = {}
    if "euler-cython" in steps and default != "euler-cython":
        variants["euler-cython"] = lambda dmp: dmp.open_loop(step_function="euler-cython")
    return Peer(
        f"movement_primitives DMP.open_loop ({default})",
        importlib.metadata.version("movement-primitives"),
        build,
        rollout,
        fit,
        variants,
    )


def load_pydmps() -> Peer | None:
    try:
        from pydmps.dmp_discrete import DMPs_discrete
    except ImportError as exc:
        print(f"pydmps: skipped: not installed ({exc})")
        return None

    def build():
        return DMPs_discrete(
            n_dmps=1,
            n_bfs=N_BASIS,
            dt=DT,
            y0=START,
            goal=GOAL,
            ay=np.array([ALPHA_Y]),
            by=np.array([BETA_Y]),
            ax=ALPHA_ONE_PERCENT,  # pydmps' default a_x = 1 decays to e^-1, not 1%
        )

    def rollout(dmps):
        y, _, _ = dmps.rollout()
        n = y.shape[0]
        return np.arange(1, n + 1) * DT, y[:, 0]  # the states after each step

    def fit(dmps, t, y):
        dmps.imitate_path(y_des=y[None, :])
        return dmps

    return Peer(
        "pydmps DMPs_discrete.rollout",
        importlib.metadata.version("pydmps"),
        build,
        rollout,
        fit,
    )


# -- helpers ---------------------------------------------------------------------


def machine_report(peers: list[Peer]) -> None:
    print("== environment ==")
    print(f"date            : {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}")
    print(f"cpu             : {cpu_model()}, os.cpu_count() = {os.cpu_count()}")
    print(f"python / numpy  : {platform.python_version()} / {np.__version__}")
    print(f"fepg            : {importlib.metadata.version('fepg')}")
    print(f"fepg source     : sde + primitives {source_fingerprint('sde', 'primitives')}")
    for peer in peers:
        print(f"{peer.name.split()[0]:<16}: {peer.version}")
    print(f"load average    : {os.getloadavg()}")
    print()


# -- sections --------------------------------------------------------------------
def check_like_with_like(peers: list[Peer]) -> None:
    """Zero weights: all reach the goal alike. Fitted: all reproduce the same demonstration."""
    t = time_grid()
    print(f"== zero weights: final position y(τ = {TAU:g} s), goal {GOAL:g} ==")
    print(f"exact (f ≡ 0)                           : {EXACT_FINAL:.7f}")
    dmp = make_fepg()
    y_fepg = dmp.positions(dmp.rollout(t, 1))[0, :, 0]
    finals = {"fepg PointAttractor.rollout (euler)": y_fepg[-1]}
    for peer in peers:
        _, y = peer.rollout(peer.build())
        finals[peer.name] = y[-1]
    for name, y_end in finals.items():
        print(f"{name:<40}: {y_end:.7f}  (y − exact = {y_end - EXACT_FINAL:+.1e})")
    y_step = dmp.positions(dmp.rollout(t, 1, use_filter=False))[0, :, 0]
    print(f"fepg: filter vs step by step, max |Δy| = {np.abs(y_fepg - y_step).max():.1e}")
    spread = max(finals.values()) - min(finals.values())
    print(f"spread of the final positions: {spread:.1e}")
    assert spread < 1e-4 and all(abs(v - GOAL) < 1e-3 for v in finals.values()), finals
    print()

    t_demo, y_demo = demonstration()
    print("== the same demonstration fitted by each: max |y − y_demo| over the rollout ==")
    fitted = make_fepg().fit(t_demo, y_demo)
    y_rep = fitted.positions(fitted.rollout(t, 1))[0, :, 0]
    rows = {"fepg PointAttractor.fit + rollout": (t, y_rep)}
    for peer in peers:
        rows[peer.name] = peer.rollout(peer.fit(peer.build(), t_demo, y_demo))
    for name, (tt, yy) in rows.items():
        err = np.abs(yy - np.interp(tt, t_demo, y_demo)).max()
        print(f"{name:<40}: {err:.2e}  (final {yy[-1]:.5f})")
    print(
        "(fepg and movement_primitives fit θ by one least-squares problem; pydmps fits\n"
        " each weight by its own locally weighted regression, coarse with 10 kernels)"
    )
    print()


def fepg_cases(k: int) -> tuple[dict[str, Callable[[], object]], dict[str, int]]:
    """fepg's timed cases: name -> call, and the rollouts each call makes."""
    t = time_grid()
    dmp = make_fepg()
    noisy = make_fepg()
    noisy.exploration = SIGMA
    thetas = np.random.default_rng(0).normal(0.0, 50.0, (k, N_BASIS))
    cases = {
        "fepg rollout (filter), K = 1": lambda: dmp.rollout(t, 1),
        f"fepg rollout (filter), K = {k}": lambda: dmp.rollout(t, k),
        "fepg rollout (step by step: simulate), K = 1": lambda: dmp.rollout(t, 1, use_filter=False),
        f"fepg rollout (step by step: simulate), K = {k}": (
            lambda: dmp.rollout(t, k, use_filter=False)
        ),
        f"fepg {k} distinct: noisy (σ = {SIGMA:g}), filter": lambda: noisy.rollout(t, k, seed=1),
        f"fepg {k} distinct: one θ_i each, filter": lambda: dmp.deterministic_states_batch(
            t, thetas
        ),
    }
    counts = dict(zip(cases, [1, k, 1, k, k, k], strict=True))
    return cases, counts


def timing_table(peers: list[Peer], k: int, repeats: int) -> bool:
    """Time every case; print the table and the target checks. Returns: a target missed."""
    cases, per_call = fepg_cases(k)
    names = list(cases)
    single, batch = names[0], names[1]
    defaults = []
    for peer in peers:
        obj = peer.build()
        cases[peer.name] = lambda peer=peer, obj=obj: peer.rollout(obj)
        per_call[peer.name] = 1
        defaults.append(peer.name)
        for label, fn in peer.variants.items():
            name = f"{peer.name.split()[0]} {label}"
            cases[name] = lambda fn=fn, obj=obj: fn(obj)
            per_call[name] = 1
    best = best_of_interleaved(cases, repeats)
    per_rollout = {name: sec / per_call[name] for name, sec in best.items()}

    print(f"== time per rollout, N = {round(TAU / DT)} steps (best of {repeats}, interleaved) ==")
    print(
        f"{'':<56}{'s/call':>10}{'ms/rollout':>12}{'/ filter K=1':>13}{'/ filter K=' + str(k):>15}"
    )
    for name, sec in best.items():
        r1 = per_rollout[name] / per_rollout[single]
        rk = per_rollout[name] / per_rollout[batch]
        print(f"{name:<56}{sec:>10.5f}{per_rollout[name] * 1e3:>12.5f}{r1:>12.1f}x{rk:>14.1f}x")
    print()
    missed = False
    if not defaults:
        print("no peer installed: nothing to compare against")
    for label, name, target in [("a single rollout (K = 1)", single, TARGET_SINGLE),
                                (f"per rollout at K = {k}", batch, TARGET_BATCH)]:  # fmt: skip
        print(f"target: {label}, fepg >= {target:g}x faster than each peer's default")
        for peer in defaults:
            ratio = per_rollout[peer] / per_rollout[name]
            ok = ratio >= target
            missed |= not ok
            verdict = "MET" if ok else f"MISSED by {target / ratio:.2f}x"
            print(f"  vs {peer:<50}: {ratio:9.1f}x  {verdict}")
        for variant in [n for n in per_rollout if n not in defaults and not n.startswith("fepg")]:
            print(f"  (vs {variant:<48}: {per_rollout[variant] / per_rollout[name]:9.1f}x)")
    if defaults:
        print("not targets (distinct rollouts, and the step-by-step reference), per rollout:")
        for name in names[2:]:
            ratios = ", ".join(
                f"{per_rollout[p] / per_rollout[name]:.1f}x vs {p.split()[0]}" for p in defaults
            )
            print(f"  {name:<54}: {ratios}")
    print()
    return missed


def scaling_in_k(ks, repeats: int) -> None:
    t = time_grid()
    dmp = make_fepg()
    noisy = make_fepg()
    noisy.exploration = SIGMA
    cases = {}
    for k in ks:
        cases[("filter", k)] = lambda k=k: dmp.rollout(t, k)
        cases[("noisy", k)] = lambda k=k: noisy.rollout(t, k, seed=1)
        cases[("step", k)] = lambda k=k: dmp.rollout(t, k, use_filter=False)
    best = best_of_interleaved(cases, repeats)
    print(f"== fepg: ms per rollout against the batch size K (best of {repeats}, interleaved) ==")
    print(f"{'K':>8}{'filter (θ = 0)':>16}{f'filter, σ = {SIGMA:g}':>18}{'step by step':>14}")
    for k in ks:
        row = [best[(kind, k)] / k * 1e3 for kind in ("filter", "noisy", "step")]
        print(f"{k:>8}{row[0]:>16.5f}{row[1]:>18.5f}{row[2]:>14.5f}")
    print()


def profile_fepg(k: int) -> None:
    """cProfile of the filter rollouts: K = 1, and K = k with exploration noise."""
    t = time_grid()
    dmp = make_fepg()
    noisy = make_fepg()
    noisy.exploration = SIGMA
    runs = {
        "200 x K = 1, θ = 0": lambda: [dmp.rollout(t, 1) for _ in range(200)],
        f"K = {k}, σ = {SIGMA:g}": lambda: noisy.rollout(t, k, seed=1),
    }
    for label, fn in runs.items():
        fn()
        prof = cProfile.Profile()
        prof.enable()
        fn()
        prof.disable()
        buf = io.StringIO()
        stats = pstats.Stats(prof, stream=buf)
        stats.sort_stats("tottime").print_stats(10)
        print(f"== cProfile of fepg's filter rollout, {label} (total {stats.total_tt:.4f} s) ==")
        lines = [ln for ln in buf.getvalue().splitlines() if ln.strip()]
        start = next(i for i, ln in enumerate(lines) if ln.lstrip().startswith("ncalls"))
        print("\n".join(lines[start:]))
        print()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="K = 100, few repeats (smoke run)")
    ap.add_argument("--profile", action="store_true", help="also cProfile fepg's rollouts")
    ap.add_argument("--repeats", type=int, default=None, help="best-of repeats (default 9)")
    args = ap.parse_args(argv)
    if args.quick:
        k, repeats = 100, args.repeats or 2
    else:
        k, repeats = 1000, args.repeats or 9

    peers = [p for p in (load_movement_primitives(), load_pydmps()) if p is not None]
    print()
    machine_report(peers)
    check_like_with_like(peers)
    missed = timing_table(peers, k, repeats)
    if not args.quick:
        scaling_in_k((1, 10, 100, 1000, 4000), max(2, repeats // 3))
    if args.profile or (missed and not args.quick):
        profile_fepg(k)
    print(f"load average at the end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
