"""Rollout speed of ``fepg.primitives.PointAttractor`` against movement_primitives and pydmps.

Setting, the same for all three: one DOF, 10 basis functions, start 0, goal 1,
execution time τ = 1 s, integration step dt = 1 ms (N = 1000 steps), spring-damper
gains α = 25, β = α/4 = 6.25, zero weights (θ = 0).

- fepg: K = 1000 rollouts at once, ``primitive.rollout(t, 1000)``, i.e.
  ``fepg.sde.simulate`` with the Euler scheme (the default), all paths batched;
- movement_primitives (``pip install movement-primitives``, which also needs
  ``pytransform3d``): one rollout, ``DMP.open_loop()`` with its default step
  function (compiled RK4, ``"rk4-cython"``, when the extension is built), and,
  for reference, its compiled Euler step (``"euler-cython"``);
- pydmps (``pip install pydmps``): one rollout, ``DMPs_discrete.rollout()``.

Reported: the time per rollout (fepg: batch time / K) and the ratios peer / fepg,
best of several interleaved repeats, against the target fepg >= 300x faster per
rollout than either peer. Before timing, the zero-weight rollouts are checked to
end at the goal alike, and all three are fitted to the same demonstration.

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

Run:  python benchmarks/bench_primitives.py            (full, ~20 s on 2 cores)
      python benchmarks/bench_primitives.py --quick    (smoke run, a few seconds)
      python benchmarks/bench_primitives.py --profile  (also cProfile fepg's rollout)
(the profile is printed anyway when the 300x target is missed in a full run).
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

from fepg.primitives import ALPHA_ONE_PERCENT, PointAttractor, gaussian_features

N_BASIS = 10
TAU = 1.0  # execution time, s
DT = 1e-3  # integration step, s
START, GOAL = 0.0, 1.0
ALPHA_Y = 25.0
BETA_Y = ALPHA_Y / 4.0
TARGET = 300.0  # fepg must be >= TARGET x faster per rollout than each peer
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


def timing_table(
    peers: list[Peer], k: int, repeats: int
) -> tuple[dict[str, float], bool, float | None]:
    """Time every case; print the table and the target check.

    Returns seconds per rollout of each case, whether the target was missed against
    a peer's default, and the seconds per rollout fepg would need for the target
    against the fastest peer case (None without peers).
    """
    t = time_grid()
    dmp = make_fepg()
    cases: dict[str, Callable[[], object]] = {
        f"fepg PointAttractor.rollout (euler), K = {k}": lambda: dmp.rollout(t, k),
    }
    per_call = {next(iter(cases)): k}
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
    fepg_name = next(iter(cases))
    f = per_rollout[fepg_name]

    print(f"== time per rollout, N = {round(TAU / DT)} steps (best of {repeats}, interleaved) ==")
    print(f"{'':<50}{'s/call':>10}{'ms/rollout':>12}{'this/fepg':>11}")
    for name, sec in best.items():
        ratio = per_rollout[name] / f
        print(f"{name:<50}{sec:>10.4f}{per_rollout[name] * 1e3:>12.4f}{ratio:>10.1f}x")
    print()
    print(f"target: fepg >= {TARGET:g}x faster per rollout than each peer")
    if len(cases) == 1:
        print("  no peer installed: nothing to compare against")
    for name in [n for n in per_rollout if n != fepg_name]:
        ratio = per_rollout[name] / f
        verdict = "MET" if ratio >= TARGET else f"MISSED by {TARGET / ratio:.2f}x"
        print(f"  vs {name:<46}: {ratio:7.1f}x  {verdict}")
    print()
    missed = any(per_rollout[n] / f < TARGET for n in defaults)
    peer_times = [v for n, v in per_rollout.items() if n != fepg_name]
    needed = min(peer_times) / TARGET if peer_times else None
    return per_rollout, missed, needed


def scaling_in_k(ks, repeats: int) -> None:
    t = time_grid()
    dmp = make_fepg()
    best = best_of_interleaved({k: lambda k=k: dmp.rollout(t, k) for k in ks}, repeats)
    print(f"== fepg: time per rollout against the batch size K (best of {repeats}) ==")
    print(f"{'K':>8}{'s/batch':>10}{'ms/rollout':>12}")
    for k, sec in best.items():
        print(f"{k:>8}{sec:>10.4f}{sec / k * 1e3:>12.4f}")
    print()


# -- what-if variants (benchmark-only subclasses, not fepg code) ---------------------
class SharedFeatures(PointAttractor):
    """What-if: Φ evaluated once per step when all paths share the phase.

    The canonical system is deterministic and independent of y and z, so paths
    started from one x₀ carry the same phase x on every step; Φ (K, B) is then one
    row broadcast. The paths are identical to PointAttractor's.
    """

    def features(self, xc):
        x = xc[:, 0]
        if x.size > 1 and np.all(x == x[0]):
            row = gaussian_features(x[:1], self.centres, self.widths) * x[0]
            return np.broadcast_to(row, (x.size, self.n_basis))
        return super().features(xc)


class AffineDrift(SharedFeatures):
    """What-if: as SharedFeatures, and F(s) as one affine map ``s Aᵀ + b`` (one matmul).

    For the point attractor F is linear in the state: τẋ = −αx,
    τż = α_z β_z g − α_z β_z y − α_z z, τẏ = z. Built once at construction (goal,
    τ and gains must not change afterwards: enough for a benchmark).
    """

    forcing_on = True

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        n, tau = self.n_state, self.tau
        a = np.zeros((n, n))
        b = np.zeros(n)
        a[0, 0] = -self.alpha / tau
        for d in range(self.n_dofs):
            zd, yd = self.n_canonical + d, self.n_canonical + self.n_dofs + d
            a[zd, zd] = -self.alpha_z / tau
            a[zd, yd] = -self.alpha_z * self.beta_z / tau
            a[yd, zd] = 1.0 / tau
            b[zd] = self.alpha_z * self.beta_z * self.goal[d] / tau
        self._a_t, self._b = np.ascontiguousarray(a.T), b

    def _drift(self, t, x):
        out = x @ self._a_t
        out += self._b
        if self.forcing_on:
            out[:, self.z_index] += self.forcing(x[:1]) / self.tau  # (1, D), shared phase
        return out


class AffineNoForcing(AffineDrift):
    """What-if floor: the affine drift alone, forcing skipped (the same paths only for θ = 0)."""

    forcing_on = False


class NoForcing(PointAttractor):
    """What-if floor: the shipped F, forcing skipped (the same paths only for θ = 0)."""

    def forcing(self, x):
        return np.zeros((x.shape[0], self.n_dofs))


WHAT_IFS = {
    "PointAttractor (as shipped)": PointAttractor,
    "what-if: Φ once per step (shared phase)": SharedFeatures,
    "what-if: ... + F as one affine map": AffineDrift,
    "floor: shipped F, no forcing (θ = 0)": NoForcing,
    "floor: affine F, no forcing (θ = 0)": AffineNoForcing,
}


def profile_fepg(k: int, repeats: int, needed: float | None = None) -> None:
    """cProfile of the shipped rollout; timings of what-if variants.

    ``needed``: seconds per rollout fepg must reach for the target (None: no peer).
    """
    t = time_grid()
    dmp = make_fepg()
    dmp.rollout(t, k)
    prof = cProfile.Profile()
    prof.enable()
    dmp.rollout(t, k)
    prof.disable()
    buf = io.StringIO()
    stats = pstats.Stats(prof, stream=buf)
    total = stats.total_tt
    stats.sort_stats("tottime").print_stats(14)
    print(f"== cProfile of fepg's rollout, K = {k}, N = {t.size - 1} (total {total:.3f} s) ==")
    lines = [ln for ln in buf.getvalue().splitlines() if ln.strip()]
    start = next(i for i, ln in enumerate(lines) if ln.lstrip().startswith("ncalls"))
    print("\n".join(lines[start:]))
    print()

    print("cumulative time of fepg's own functions (share of the profiled total):")
    rows = []
    for (file, line, func), (_, _, _, cum, _) in stats.stats.items():
        if "/fepg/" in file.replace("\\", "/"):
            rel = file.replace("\\", "/").split("/fepg/", 1)[1]
            rows.append((cum, f"fepg/{rel}:{line}({func})"))
    for cum, where in sorted(rows, reverse=True)[:10]:
        print(f"  {cum:8.3f} s {cum / total:6.1%}  {where}")
    print()

    kw = {"tau": TAU, "goal": GOAL, "start": START, "alpha_z": ALPHA_Y, "beta_z": BETA_Y}
    theta = np.random.default_rng(0).normal(0.0, 50.0, N_BASIS)
    ref = None
    for name, cls in WHAT_IFS.items():  # the what-ifs give the shipped paths
        if name.startswith("floor"):
            continue
        dmp = cls(N_BASIS, **kw)
        dmp.set_params(theta)
        x = dmp.rollout(t, 4).x
        ref = x if ref is None else ref
        assert np.allclose(x, ref, rtol=0, atol=1e-12), name
    models = {name: cls(N_BASIS, **kw) for name, cls in WHAT_IFS.items()}
    best = best_of_interleaved(
        {name: (lambda m=m: m.rollout(t, k)) for name, m in models.items()}, repeats
    )
    print(f"== what-if variants of fepg's rollout, K = {k} (best of {repeats}, interleaved) ==")
    print("(benchmark-only subclasses; the what-ifs reproduce the shipped paths to 1e-12)")
    for name, sec in best.items():
        print(f"  {name:<42}{sec:>9.4f} s  {sec / k * 1e3:8.4f} ms/rollout")
    if needed is not None:
        print(f"  {TARGET:g}x against the fastest peer needs <= {needed * 1e3:.4f} ms/rollout")
    print()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="K = 100, few repeats (smoke run)")
    ap.add_argument("--profile", action="store_true", help="also cProfile fepg's rollout")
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
    _, missed, needed = timing_table(peers, k, repeats)
    if not args.quick:
        scaling_in_k((1, 10, 100, 1000, 4000), max(2, repeats // 3))
    if args.profile or (missed and not args.quick):
        profile_fepg(k, max(2, repeats // 2), needed)
    print(f"load average at the end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
