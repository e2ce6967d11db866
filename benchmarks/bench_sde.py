"""Speed and memory-per-path benchmark of ``fepg.sde.simulate`` (Euler, 3-d OU).

Model: ``dx = -A x dt + C dw`` with a full, non-symmetric 3x3 ``A`` and a full
3x3 ``C``, x0 = (1, 1, 1), t in [0, 1] on a uniform grid of N steps.

Compared in one run, at K = 1000 paths x N = 1000 steps:

- fepg ``simulate`` with ``C`` declared ``noise="additive"`` (constant matrix);
- fepg with ``C`` as a ``noise="general"`` callable ``(t, x) -> (K, 3, 3)``
  (``np.broadcast_to`` of the constant matrix, so no per-step allocation; one matrix
  for every path, which Euler applies with one matrix product);
- fepg with a general callable returning K separate matrices (a C-contiguous
  (K, 3, 3) array made once per K), which Euler applies with ``einsum``, the cost of
  a C that really differs from path to path;
- the three again on one thread (``background_draw=False``): by default fepg draws the
  increments on a second thread while it integrates (numpy's generators release the
  GIL), so the default figures use two cores and the one-thread figures one, like the
  floor;
- both again replaying the recorded noise (``noise=paths.noise``), i.e. the
  integration loop alone, as sdeint gets its dW for free;
- a hand-written 25-line numpy Euler loop for this one model, one thread
  (:func:`hand_written_loop`): what one thread can do with numpy calls per step;
- ``sdeint.itoEuler`` path by path, fed the same dW, timed on a subset of paths
  and scaled linearly to K;
- the floor: ``rng.standard_normal((K, N, 3))`` alone;
- at the end, in a group of their own (their thread pools keep spinning after each
  call and would take the core of fepg's draw thread), when importable
  (``pip install -e .[benchmarks]``), what a user would pick instead:
  diffrax (``jax.jit`` of ``jax.vmap`` over paths, ``UnsafeBrownianPath``, Euler,
  every step saved, float64) and torchsde (``sdeint``, Euler, batched, float64), both
  on the CPU, compiled/warmed up before timing, with their own random numbers.

The same comparison of fepg with the floor is repeated at K = 10^4 paths (ten
1024-path seed blocks). Before timing, fepg and sdeint are checked to agree
(1e-10) on the same dW.

Targets: fepg additive <= 1.5x the floor at K = 1000 and at K = 10^4, fepg with
a general callable diffusion <= 2x, both including drawing the noise (the general
verdict is printed for both general callables, and every verdict for the default and
for one thread).

Run:  python benchmarks/bench_sde.py            (full, ~1-2 min on 2 cores)
      python benchmarks/bench_sde.py --quick    (smoke run, a few seconds)
      python benchmarks/bench_sde.py --profile  (also cProfile + per-line timings)
      python benchmarks/bench_sde.py --no-others  (skip diffrax and torchsde)
"""

from __future__ import annotations

import argparse
import cProfile
import datetime
import importlib
import io
import os
import platform
import pstats
from collections.abc import Callable

import numpy as np
import sdeint
from _common import best_of, best_of_interleaved, cpu_model, source_fingerprint

import fepg.sde as fs
from fepg.sde import JumpDiffusion, simulate

# -- the model -------------------------------------------------------------------
A = np.array(
    [
        [1.0, 0.5, -0.3],
        [-0.2, 0.8, 0.4],
        [0.3, -0.6, 1.2],
    ]
)
C = np.array(
    [
        [0.5, 0.1, 0.0],
        [0.2, 0.4, -0.1],
        [-0.1, 0.3, 0.6],
    ]
)
AT = np.ascontiguousarray(A.T)
X0 = np.ones(3)
T_END = 1.0
SEED = 12345
ENV_VARS = ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")


def drift(t, x):
    """Batched OU drift -A x for x of shape (K, 3)."""
    return -(x @ AT)


def general_diffusion(t, x):
    """State-independent C as a general (K, 3, 3) diffusion (a broadcast view)."""
    return np.broadcast_to(C, (x.shape[0], 3, 3))


_PER_PATH: dict[int, np.ndarray] = {}


def per_path_diffusion(t, x):
    """The same C as K separate matrices, a C-contiguous (K, 3, 3) array (made once per K)."""
    c = _PER_PATH.get(x.shape[0])
    if c is None:
        c = _PER_PATH[x.shape[0]] = np.ascontiguousarray(np.broadcast_to(C, (x.shape[0], 3, 3)))
    return c


MODELS = {
    "additive": JumpDiffusion(drift, C, noise="additive", name="OU additive"),
    "general": JumpDiffusion(drift, general_diffusion, noise="general", name="OU general"),
    "per-path": JumpDiffusion(drift, per_path_diffusion, noise="general", name="OU per-path C"),
}


def sde_f(y, t):
    """sdeint drift f(y, t), y of shape (3,)."""
    return -(A @ y)


def sde_g(y, t):
    """sdeint diffusion G(y, t), shape (3, 3)."""
    return C


def grid(n_steps: int) -> np.ndarray:
    return np.linspace(0.0, T_END, n_steps + 1)


def run_fepg(kind: str, k: int, n_steps: int, **kw) -> fs.Paths:
    return simulate(MODELS[kind], X0, grid(n_steps), k, seed=SEED, method="euler", **kw)


def run_sdeint(dw: np.ndarray, t: np.ndarray) -> list[np.ndarray]:
    """sdeint.itoEuler on each path of dw (P, N, 3); returns the P trajectories."""
    return [sdeint.itoEuler(sde_f, sde_g, X0, t, dW=dw[i]) for i in range(dw.shape[0])]


def hand_written_loop(k: int, n_steps: int) -> np.ndarray:
    """The shortest fast numpy Euler loop for this model, one thread: a reference.

    What fepg does on one thread, without its generality: states and increments
    time-major, normals drawn in place 22 steps at a time and scaled while in cache,
    ``C dW`` for 21 steps per matmul, the state of each step written in place. Not the
    same numbers as fepg (one stream, not one per 1024-path block).
    """
    rng = np.random.default_rng(SEED)
    dt = T_END / n_steps
    dw = np.empty((n_steps, k, 3))
    for lo in range(0, n_steps, 22):
        piece = dw[lo : lo + 22]
        rng.standard_normal(out=piece)
        piece *= np.sqrt(dt)
    xs = np.empty((n_steps + 1, k, 3))
    xs[0] = X0
    x, c_dw, c_t = xs[0], np.empty((21, k, 3)), np.ascontiguousarray(C.T)
    for lo in range(0, n_steps, 21):
        hi = min(lo + 21, n_steps)
        np.matmul(dw[lo:hi], c_t, out=c_dw[: hi - lo])
        for j in range(lo, hi):
            out = xs[j + 1]
            np.multiply(drift(0.0, x), dt, out=out)
            out += x
            out += c_dw[j - lo]
            x = out
    return xs.transpose(1, 0, 2)


# -- the same problem in the libraries a user would pick instead (when installed) --
def make_diffrax(k: int, n_steps: int) -> Callable[[], object] | None:
    """diffrax Euler on K paths: jit of vmap over PRNG keys, UnsafeBrownianPath, float64."""
    try:
        import diffrax
        import jax
        import jax.numpy as jnp
    except ImportError:
        return None
    jax.config.update("jax_enable_x64", True)
    a, c = jnp.asarray(A), jnp.asarray(C)
    drift_term = diffrax.ODETerm(lambda t, y, args: -(a @ y))

    def solve_one(key):
        bm = diffrax.UnsafeBrownianPath(shape=(3,), key=key)
        terms = diffrax.MultiTerm(drift_term, diffrax.ControlTerm(lambda t, y, args: c, bm))
        sol = diffrax.diffeqsolve(
            terms,
            diffrax.Euler(),
            0.0,
            T_END,
            dt0=T_END / n_steps,
            y0=jnp.asarray(X0),
            saveat=diffrax.SaveAt(t0=True, steps=True),
            max_steps=n_steps,
            adjoint=diffrax.ForwardMode(),  # UnsafeBrownianPath allows no checkpointing
        )
        return sol.ys

    solve = jax.jit(jax.vmap(solve_one))
    keys = jax.random.split(jax.random.PRNGKey(SEED), k)
    solve(keys).block_until_ready()  # compile outside the timing
    return lambda: solve(keys).block_until_ready()


def make_torchsde(k: int, n_steps: int) -> Callable[[], object] | None:
    """torchsde.sdeint Euler on a batch of K paths, general noise, float64, no autograd."""
    try:
        import torch
        import torchsde
    except ImportError:
        return None
    a, c = torch.tensor(A), torch.tensor(C)

    class OU(torch.nn.Module):
        noise_type, sde_type = "general", "ito"

        def f(self, t, y):
            return -(y @ a.T)

        def g(self, t, y):
            return c.expand(y.shape[0], 3, 3)

    sde, y0 = OU(), torch.tensor(X0).expand(k, 3).contiguous()
    ts = torch.tensor(grid(n_steps))

    def run():
        with torch.no_grad():
            return torchsde.sdeint(sde, y0, ts, method="euler", dt=T_END / n_steps)

    return run


# -- helpers ---------------------------------------------------------------------


def fit_exponent(sizes, times) -> float:
    """Slope of log(time) against log(size)."""
    return float(np.polyfit(np.log(sizes), np.log(times), 1)[0])


def paths_nbytes(p: fs.Paths) -> dict[str, int]:
    """Bytes of each array held by a Paths (per-path arrays and shared ones)."""
    out = {"x": p.x.nbytes, "t": p.t.nbytes, "grid": p.grid.nbytes}
    if p.u is not None:
        out["u"] = p.u.nbytes
    if p.nonfinite_step is not None:
        out["nonfinite_step"] = p.nonfinite_step.nbytes
    for name, v in p.totals.items():
        out[f"totals/{name}"] = v.nbytes
    if p.noise is not None:
        out["noise.dW"] = p.noise.dW.nbytes
        out["noise.dN"] = p.noise.dN.nbytes
        if p.noise.I is not None:
            out["noise.I"] = p.noise.I.nbytes
    return out


def machine_report() -> None:
    print("== environment ==")
    print(f"date            : {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}")
    print(f"cpu             : {cpu_model()}, os.cpu_count() = {os.cpu_count()}")
    print(f"python / numpy  : {platform.python_version()} / {np.__version__}")
    try:
        blas = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
        print(f"blas            : {blas.get('name')} {blas.get('version')}")
    except Exception:  # purely informational
        pass
    print(f"sdeint          : {getattr(sdeint, '__version__', '?')}")
    for name in ("jax", "diffrax", "torch", "torchsde"):
        try:
            module = importlib.import_module(name)
        except ImportError:
            print(f"{name:<16}: not installed")
        else:
            print(f"{name:<16}: {getattr(module, '__version__', '?')}")
    for var in ENV_VARS:
        print(f"{var:<16}: {os.environ.get(var, '<not set>')}")
    print(f"fepg BLOCK_PATHS: {fs.BLOCK_PATHS}")
    print(f"fepg/sde source : {source_fingerprint('sde')}")
    print(f"load average    : {os.getloadavg()}")
    print()


# -- sections --------------------------------------------------------------------
def check_agreement(n_steps: int, n_check: int = 3) -> None:
    """fepg (both noise forms) and sdeint give the same paths for the same dW."""
    t = grid(n_steps)
    pa = run_fepg("additive", n_check, n_steps)
    pg = run_fepg("general", n_check, n_steps)
    pp = run_fepg("per-path", n_check, n_steps)
    ref = np.stack(run_sdeint(pa.dW, t))
    assert np.array_equal(pa.dW, pg.dW), "same seed must give the same dW"
    assert np.array_equal(pa.dW, pp.dW), "same seed must give the same dW"
    err_a = np.abs(pa.x - ref).max()
    err_g = np.abs(pg.x - ref).max()
    err_p = np.abs(pp.x - ref).max()
    print("== agreement on the same dW (max |x_fepg - x_sdeint|) ==")
    print(
        f"{n_check} paths x {n_steps} steps: additive {err_a:.2e}, general {err_g:.2e}, "
        f"per-path C {err_p:.2e}"
    )
    assert max(err_a, err_g, err_p) < 1e-10, (err_a, err_g, err_p)
    print()


def verdict(value: float, target: float) -> str:
    return "MET" if value <= target else f"MISSED by {value / target:.2f}x"


ONE_THREAD = {"background_draw": False}
FEPG_CASES = (
    ("fepg additive", "additive", {}),
    ("fepg general", "general", {}),
    ("fepg general, per-path C", "per-path", {}),
    ("additive, one thread", "additive", ONE_THREAD),
    ("general, one thread", "general", ONE_THREAD),
    ("per-path C, one thread", "per-path", ONE_THREAD),
)
"""fepg's three diffusions, with the default draw thread and on one thread."""


def fepg_cases(k: int, n_steps: int) -> dict[str, Callable[[], object]]:
    """The timed calls of :data:`FEPG_CASES` at K = k, N = n_steps."""
    return {
        name: lambda kind=kind, kw=kw: run_fepg(kind, k, n_steps, **kw)
        for name, kind, kw in FEPG_CASES
    }


def timing_table(k: int, n_steps: int, n_subset: int, repeats: int) -> dict[str, float]:
    t = grid(n_steps)
    recorded = run_fepg("additive", k, n_steps).noise
    dw_subset = recorded.dW[:n_subset]
    rng = np.random.default_rng(SEED)
    cases: dict[str, Callable[[], object]] = {
        **fepg_cases(k, n_steps),
        "fepg additive, replay dW": lambda: simulate(MODELS["additive"], X0, t, k, noise=recorded),
        "fepg general, replay dW": lambda: simulate(MODELS["general"], X0, t, k, noise=recorded),
        "fepg per-path, replay dW": lambda: simulate(MODELS["per-path"], X0, t, k, noise=recorded),
        "numpy loop, 25 lines": lambda: hand_written_loop(k, n_steps),
        "sdeint itoEuler": lambda: run_sdeint(dw_subset, t),
        "floor: standard_normal": lambda: rng.standard_normal((k, n_steps, 3)),
    }
    res = best_of_interleaved(cases, repeats)
    sub = res["sdeint itoEuler"]
    res["sdeint itoEuler"] = sub * k / n_subset

    sd, floor = res["sdeint itoEuler"], res["floor: standard_normal"]
    fa = res["fepg additive"]
    print(f"== time, K = {k} paths x N = {n_steps} steps (best of {repeats}, interleaved) ==")
    print(f"sdeint timed on {n_subset} paths ({sub:.4f} s), scaled x{k / n_subset:g} to K")
    print(f"{'':<26}{'seconds':>10}{'sdeint/this':>13}{'this/floor':>12}{'this/fepg add':>15}")
    for name, sec in res.items():
        print(f"{name:<26}{sec:>10.4f}{sd / sec:>12.1f}x{sec / floor:>11.2f}x{sec / fa:>14.2f}x")
    print()
    print("targets (fepg, full simulate incl. drawing noise):")
    if (k, n_steps) != (1000, 1000):
        print("  (the targets are set for K = N = 1000; these sizes are a smoke run only)")
    speedup = sd / fa
    print(
        f"  >= 50x faster than sdeint        : {speedup:6.1f}x  "
        + ("MET" if speedup >= 50 else f"MISSED by {50 / speedup:.2f}x")
    )
    print_verdicts(res, floor)
    print()
    return res


TARGETS = (("additive", "fepg additive", 1.5), ("general", "fepg general", 2.0),
           ("per-path C", "fepg general, per-path C", 2.0))  # fmt: skip


def print_verdicts(res: dict[str, float], floor: float) -> None:
    """The floor targets, with the default background draw and on one thread."""
    for label, case, target in TARGETS:
        value = res[case] / floor
        line = f"  {label:<10} <= {target:g}x of the floor : {value:6.2f}x  "
        line += verdict(value, target)
        single = res.get(f"{label}, one thread")
        if single is not None:
            value = single / floor
            line += f"; one thread (background_draw=False): {value:.2f}x  {verdict(value, target)}"
        print(line)


def others_table(k: int, n_steps: int, repeats: int) -> None:
    """diffrax and torchsde, in a group of their own, against the floor and fepg additive.

    Apart from fepg's cases because their thread pools keep spinning after a call (XLA's
    Eigen pool, torch's OpenMP threads), which takes the core fepg's draw thread uses;
    fepg additive is timed again here so that the ratios are from one group.
    """
    rng = np.random.default_rng(SEED)
    cases: dict[str, Callable[[], object]] = {}
    missing = []
    for name, make in (("diffrax jit+vmap", make_diffrax), ("torchsde sdeint", make_torchsde)):
        fn = make(k, n_steps)
        if fn is None:
            missing.append(name.split()[0])
        else:
            cases[name] = fn
    print(f"== what a user would pick instead, K = {k}, N = {n_steps} (best of {repeats}, "
          "interleaved, a group of their own) ==")  # fmt: skip
    if missing:
        print(f"not installed, not timed: {', '.join(missing)} (pip install -e .[benchmarks])")
    if not cases:
        print()
        return
    cases["fepg additive"] = lambda: run_fepg("additive", k, n_steps)
    cases["additive, one thread"] = lambda: run_fepg("additive", k, n_steps, **ONE_THREAD)
    cases["floor: standard_normal"] = lambda: rng.standard_normal((k, n_steps, 3))
    res = best_of_interleaved(cases, repeats)
    floor, fa = res["floor: standard_normal"], res["fepg additive"]
    print(f"{'':<26}{'seconds':>10}{'this/floor':>12}{'this/fepg add':>15}")
    for name, sec in res.items():
        print(f"{name:<26}{sec:>10.4f}{sec / floor:>11.2f}x{sec / fa:>14.2f}x")
    print("(fepg's figures in this group are slowed by the others' spinning threads)")
    print()


def large_batch(k: int, n_steps: int, repeats: int) -> None:
    """fepg against the floor at many paths (several 1024-path seed blocks in one chunk)."""
    rng = np.random.default_rng(SEED)
    res = best_of_interleaved(
        {
            **fepg_cases(k, n_steps),
            "floor: standard_normal": lambda: rng.standard_normal((k, n_steps, 3)),
        },
        repeats,
    )
    floor = res["floor: standard_normal"]
    print(f"== time, K = {k} paths x N = {n_steps} steps (best of {repeats}, interleaved) ==")
    print(f"{'':<26}{'seconds':>10}{'this/floor':>12}")
    for name, sec in res.items():
        print(f"{name:<26}{sec:>10.4f}{sec / floor:>11.2f}x")
    print_verdicts(res, floor)
    print()


def memory_per_path(k: int, n_steps: int) -> None:
    print(f"== memory of the returned Paths, K = {k}, N = {n_steps} ==")
    cases = {
        'save_at="all", record_noise=True': {},
        'save_at="final", record_noise=False': {"save_at": "final", "record_noise": False},
    }
    for label, kw in cases.items():
        p = run_fepg("additive", k, n_steps, **kw)
        parts = paths_nbytes(p)
        shared = parts.get("t", 0) + parts.get("grid", 0)
        per_path = (sum(parts.values()) - shared) / k
        detail = ", ".join(f"{n} {b / k:.0f}" for n, b in parts.items() if n not in ("t", "grid"))
        print(f"{label:<38}: {per_path:9.0f} B/path ({detail}); + {shared} B shared t/grid")
    print()


def scaling(ks, ns, k_fixed: int, n_fixed: int, repeats: int) -> None:
    rng = np.random.default_rng(SEED)
    for label, sizes, shape in (
        (f"K at N = {n_fixed}", ks, lambda s: (s, n_fixed)),
        (f"N at K = {k_fixed}", ns, lambda s: (k_fixed, s)),
    ):
        print(f"== scaling with {label} (best of {repeats}, interleaved) ==")
        rows = {"fepg additive": [], "fepg general": [], "floor": []}
        for s in sizes:
            kk, nn = shape(s)
            best = best_of_interleaved(
                {
                    "fepg additive": lambda kk=kk, nn=nn: run_fepg("additive", kk, nn),
                    "fepg general": lambda kk=kk, nn=nn: run_fepg("general", kk, nn),
                    "floor": lambda kk=kk, nn=nn: rng.standard_normal((kk, nn, 3)),
                },
                repeats,
            )
            for name, sec in best.items():
                rows[name].append(sec)
        header = "".join(f"{s:>10}" for s in sizes)
        print(f"{'':<16}{header}  exponent")
        for name, times in rows.items():
            cells = "".join(f"{x:>10.4f}" for x in times)
            print(f"{name:<16}{cells}  {fit_exponent(sizes, times):8.3f}")
        ratio = np.array(rows["fepg additive"]) / np.array(rows["floor"])
        print(f"{'additive/floor':<16}" + "".join(f"{r:>9.2f}x" for r in ratio))
        print()


def profile_fepg(k: int, n_steps: int) -> None:
    """cProfile of fepg (drawing and replaying) and timings of the step's numpy operations."""
    t = grid(n_steps)
    recorded = run_fepg("additive", k, n_steps).noise

    def replay(kind):
        return lambda: simulate(MODELS[kind], X0, t, k, noise=recorded)

    for label, fn in (
        ("fepg additive, draws noise", lambda: run_fepg("additive", k, n_steps)),
        ("fepg additive, replay dW", replay("additive")),
        ("fepg general, replay dW", replay("general")),
        ("fepg per-path C, replay dW", replay("per-path")),
    ):
        fn()
        print(f"== cProfile, {label}, K = {k}, N = {n_steps} ==")
        prof = cProfile.Profile()
        prof.enable()
        fn()
        prof.disable()
        buf = io.StringIO()
        pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(10)
        lines = [ln for ln in buf.getvalue().splitlines() if ln.strip()]
        print("\n".join(lines[2:]))
        print()

    # The same operations on arrays of the same shapes, outside fepg: what each costs.
    reps = 5
    rng = np.random.default_rng(SEED)
    dt = np.diff(t)
    z = rng.standard_normal((k, n_steps, 3))
    z_tm = np.ascontiguousarray(z.transpose(1, 0, 2))
    x = np.ones((k, 3))
    xs = np.empty((n_steps + 1, k, 3))
    cg = np.broadcast_to(C, (k, 3, 3))
    ct = np.ascontiguousarray(C.T)
    out = np.empty((k, 3))

    def per_step(body):
        return lambda: [body(j) for j in range(n_steps)]

    ops = {
        "whole arrays (once per chunk):": None,
        "standard_normal((K, N, 3))": lambda: rng.standard_normal((k, n_steps, 3)),
        "standard_normal((N, K, 3))": lambda: rng.standard_normal((n_steps, k, 3)),
        "z *= scalar sqrt(dt)": lambda: z_tm.__imul__(1.0),
        "z *= sqrt(dt)[None, :, None]": lambda: z.__imul__(np.ones(n_steps)[None, :, None]),
        "transpose copy (K,N,3)->(N,K,3)": lambda: np.ascontiguousarray(z.transpose(1, 0, 2)),
        f"per step, summed over N = {n_steps} steps:": None,
        "python loop, 1 trivial numpy call": per_step(lambda j: dt[j]),
        "drift: -(x @ AT)": per_step(lambda j: drift(0.0, x)),
        "F * dt[j]": per_step(lambda j: x * dt[j]),
        "x + y (new array)": per_step(lambda j: x + x),
        "np.add(x, y, out=)": per_step(lambda j: np.add(x, x, out=out)),
        "dW[j] @ C.T, time-major (contig.)": per_step(lambda j: z_tm[j] @ ct),
        "dW[:, j] @ C.T, path-major (strided)": per_step(lambda j: z[:, j] @ ct),
        "general: broadcast_to (the callable)": per_step(lambda j: general_diffusion(0.0, x)),
        "general: einsum knm,km->kn": per_step(lambda j: np.einsum("knm,km->kn", cg, z_tm[j])),
        "general, one matrix: dW @ asc(C[0].T)": per_step(
            lambda j: z_tm[j] @ np.ascontiguousarray(cg[0].T)
        ),
        "general: matmul(C, dW[..., None])": per_step(lambda j: np.matmul(cg, z_tm[j][..., None])),
        "dW @ C.T, C.T not contiguous": per_step(lambda j: z_tm[j] @ C.T),
        "isfinite(add.reduce(x))": per_step(lambda j: np.isfinite(np.add.reduce(x, axis=None))),
        "xs[j + 1] = x (store)": per_step(lambda j: xs.__setitem__(j + 1, x)),
    }
    print(f"== numpy operations of the Euler step, K = {k}, N = {n_steps} (best of {reps}) ==")
    for name, fn in ops.items():
        if fn is None:
            print(name)
            continue
        print(f"  {name:<40}{best_of(fn, reps):>9.4f} s")
    print()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small sizes, few repeats (smoke run)")
    ap.add_argument("--profile", action="store_true", help="also profile fepg's loop")
    ap.add_argument("--no-scaling", action="store_true", help="skip the K and N scaling runs")
    ap.add_argument("--repeats", type=int, default=None, help="best-of repeats (default 7)")
    ap.add_argument("--no-others", action="store_true", help="skip diffrax and torchsde")
    ap.add_argument("--no-large", action="store_true", help="skip the K = 10^4 comparison")
    args = ap.parse_args(argv)
    if args.quick:
        k, n, n_subset, repeats = 200, 200, 5, args.repeats or 2
        ks, ns, k_large = (100, 200, 400), (100, 200, 400), 2500
    else:
        k, n, n_subset, repeats = 1000, 1000, 20, args.repeats or 7
        ks, ns, k_large = (250, 1000, 4000), (250, 1000, 4000), 10_000

    machine_report()
    check_agreement(n)
    timing_table(k, n, n_subset, repeats)
    if not args.no_large:
        large_batch(k_large, n, max(3, repeats // 2))
    memory_per_path(k, n)
    if not args.no_scaling:
        scaling(ks, ns, k, n, max(2, repeats // 2))
    if args.profile:
        profile_fepg(k, n)
    if not args.no_others:  # last: their thread pools spin after each call
        others_table(k, n, repeats)
    print(f"load average at the end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
